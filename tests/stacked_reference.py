"""Independent reference for the simulator: the stacked closed-loop LTI system.

Built directly from the paper's equations (plant eq. 3, estimator eq. 9,
output errors eq. 10) with Kronecker products over the whole formation, not
from :meth:`IntermediateEstimator.local_dynamics` or the numba kernel, so
that ``scipy.signal.lsim`` of this system checks the simulator by a different
route. The distributed output error zeta2 = (L kron I_p) zeta1 acts
continuously here, whereas the simulator holds it over each step.

Used by ``tests/test_simulate.py`` and, as the throughput baseline, by
``benchmarks/bench_simulator.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from wingwatch.estimator import EstimatorGains
from wingwatch.presets import paper_gains


def scaled_gains(distributed_scale: float) -> EstimatorGains:
    """The paper's centralized gains K1, K3 with K2 = s K1, K4 = s K3.

    The printed K2, K4 satisfy K2 C = K4 C = 0 (derived outside wingwatch), so they cannot
    exercise the distributed term; these do whenever s != 0 (and switch it
    off exactly for s = 0).
    """
    g = paper_gains()
    return EstimatorGains(g.K1, distributed_scale * g.K1, g.K3, distributed_scale * g.K3,
                          rho1=g.rho1, rho2=g.rho2, mu=g.mu)


@dataclass(frozen=True)
class StackedClosedLoop:
    """Plants and estimators of all N agents as one LTI system.

    State ``[x_1..x_N, xhat_1..xhat_N, etahat_1..etahat_N]``; input
    ``[u_applied (N m), u_estimator (N m), f (N q), d (N r)]``, each block
    agent-major.
    """

    A: np.ndarray
    B: np.ndarray
    n_agents: int
    n: int
    q: int

    def split(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, xhat, etahat) of shape (K, N, n), (K, N, n), (K, N, q) from (K, states)."""
        N, n, q = self.n_agents, self.n, self.q
        x = states[:, :N * n].reshape(-1, N, n)
        xhat = states[:, N * n:2 * N * n].reshape(-1, N, n)
        etahat = states[:, 2 * N * n:].reshape(-1, N, q)
        return x, xhat, etahat

    def lsim(self, inputs: np.ndarray, times: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Zero-order-hold response (``interp=False``): states at ``times``, shape (K, states)."""
        nx = self.A.shape[0]
        system = (self.A, self.B, np.eye(nx), np.zeros((nx, self.B.shape[1])))
        _, _, states = scipy.signal.lsim(system, inputs, times, X0=x0, interp=False)
        return states


def stacked_closed_loop(model, gains, laplacian: np.ndarray) -> StackedClosedLoop:
    """Assemble eq. 3 + eq. 9 + eq. 10 for every agent of a graph with Laplacian ``laplacian``."""
    A, B, C, E, F = model.A, model.B, model.C, model.E, model.F
    n, m, q, r = A.shape[0], B.shape[1], F.shape[1], E.shape[1]
    N = laplacian.shape[0]
    S = gains.mu * F.T

    def each(M):
        return np.kron(np.eye(N), M)

    Z = np.zeros
    # zeta1 = y - yhat = C x - C xhat for every agent; zeta2 = (L kron I_p) zeta1
    zeta1 = np.hstack([each(C), -each(C), Z((N * C.shape[0], N * q))])
    zeta2 = np.kron(laplacian, np.eye(C.shape[0])) @ zeta1
    # fhat = etahat + S xhat
    fhat = np.hstack([Z((N * q, N * n)), each(S), np.eye(N * q)])
    xhat_rows = (np.hstack([Z((N * n, N * n)), each(A), Z((N * n, N * q))]) + each(F) @ fhat
                 + gains.rho1 * each(gains.K1) @ zeta1 + gains.rho2 * each(gains.K2) @ zeta2)
    etahat_rows = (np.hstack([Z((N * q, N * n)), -each(S @ A + S @ F @ S), -each(S @ F)])
                   + gains.rho1 * each(gains.K3) @ zeta1 + gains.rho2 * each(gains.K4) @ zeta2)
    x_rows = np.hstack([each(A), Z((N * n, N * n + N * q))])
    A_cl = np.vstack([x_rows, xhat_rows, etahat_rows])

    B_cl = np.zeros((A_cl.shape[0], N * (2 * m + q + r)))
    rows_x, rows_xhat, rows_eta = slice(0, N * n), slice(N * n, 2 * N * n), slice(2 * N * n, None)
    cols_u, cols_uest = slice(0, N * m), slice(N * m, 2 * N * m)
    cols_f, cols_d = slice(2 * N * m, 2 * N * m + N * q), slice(2 * N * m + N * q, None)
    B_cl[rows_x, cols_u] = each(B)
    B_cl[rows_x, cols_f] = each(F)
    B_cl[rows_x, cols_d] = each(E)
    B_cl[rows_xhat, cols_uest] = each(B)
    B_cl[rows_eta, cols_uest] = -each(S @ B)
    return StackedClosedLoop(A_cl, B_cl, N, n, q)


def stacked_inputs(u: np.ndarray, u_est: np.ndarray, f: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Input rows for :class:`StackedClosedLoop` from per-agent arrays of shape (K, N, channels)."""
    return np.hstack([a.reshape(a.shape[0], -1) for a in (u, u_est, f, d)])
