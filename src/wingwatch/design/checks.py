"""Checks made before solving, each explaining a failure in words.

- detectability of the augmented pair (A1, C1) of eq. 16, which is what the
  intermediate estimator needs; it holds exactly when (A, C) is detectable
  and rank [[A, F], [C, 0]] = n + q (the Rosenbrock matrix at s = 0: a
  constant fault must leave a trace in the outputs);
- the graph: every follower must receive the leader's information, directly
  or through others;
- a rank-deficient C: some output combination is identically zero, so a gain
  along it does nothing. The design then works with independent output
  combinations and says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from wingwatch.design.errors import UndetectableModelError
from wingwatch.errors import DesignError, TopologyError
from wingwatch.formatting import complex_number, number
from wingwatch.model import LinearModel, unobservable_eigenvalues
from wingwatch.systems import marginal_band
from wingwatch.topology import Topology

__all__ = ["require_model", "check_detectable", "check_graph", "fault_augmented_pair", "OutputReduction",
           "reduce_outputs", "mu_free_coordinates", "unstable_unobservable_modes"]


def require_model(model) -> None:
    """Raise :class:`~wingwatch.errors.DesignError` unless ``model`` is a :class:`~wingwatch.model.LinearModel`."""
    if not isinstance(model, LinearModel):
        raise DesignError(f"model must be a LinearModel, got {type(model).__name__}"
                          + (f" {model!r}" if isinstance(model, str) else ""))


def unstable_unobservable_modes(A: np.ndarray, C: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Eigenvalues s of A that fail the PBH test rank [A - sI; C] = n with Re(s) >= 0 up to rounding.

    A mode at -1e-16 is marginal, not stable (:func:`~wingwatch.systems.marginal_band`).
    """
    unobservable = unobservable_eigenvalues(A, C, tol)
    return unobservable[unobservable.real >= -marginal_band(A)] if unobservable.size else unobservable


def fault_augmented_pair(model: LinearModel) -> tuple[np.ndarray, np.ndarray]:
    """The mu-free pair ([[A, F], [0, 0]], [C, 0]) similar to (A1, C1) of eq. 16 for every mu.

    With S = mu F^T and T = [[I, 0], [S, I]], A1 = T^-1 [[A, F], [0, 0]] T
    and C1 = [C, 0] T, so both pairs have the same (un)detectable modes.
    """
    n, q, p = model.n_states, model.n_faults, model.n_outputs
    A_aug = np.block([[model.A, model.F], [np.zeros((q, n)), np.zeros((q, q))]])
    return A_aug, np.hstack([model.C, np.zeros((p, q))])


def mu_free_coordinates(model: LinearModel, mu: float) -> np.ndarray:
    """T = [[I_n, 0], [mu F^T, I_q]]: zeta = T xi takes the error system of eq. 16 to the mu-free one.

    In zeta = [e_x; e_f] (state and fault estimation errors, the model's units)
    A1 = T^-1 [[A, F], [0, 0]] T, E1 = T^-1 blockdiag(E, I) and Cf = [0, I] T:
    the design LMIs written there hold no term in mu (:func:`fault_augmented_pair`).
    """
    n, q = model.n_states, model.n_faults
    return np.block([[np.eye(n), np.zeros((n, q))], [mu * model.F.T, np.eye(q)]])


def check_detectable(model: LinearModel) -> list[str]:
    """Raise :class:`UndetectableModelError` unless (A1, C1) of eq. 16 is detectable.

    The PBH test is made on the similar pair of :func:`fault_augmented_pair`,
    not on A1 itself: detectability is invariant under the similarity, so
    the verdict cannot depend on mu, but a numerical rank test of A1 does.
    The entries of A1 grow like mu^2 ||F||^2, and with them the rank
    tolerance and the marginal band, until stable modes (and the fault
    integrator at -1e-9 for mu = 100 on the paper's model) count as
    unobservable and unstable. The mu-free pair has the model's own scale.
    The message explains a failure in terms of the model: an unstable mode
    of A invisible in y, or a fault that a constant state offset can hide
    (rank [[A, F], [C, 0]] < n + q). Returns the model's structure messages
    when it passes.
    """
    structure = model.structure()
    bad = unstable_unobservable_modes(*fault_augmented_pair(model))
    if bad.size == 0:
        return list(structure.messages)
    reasons = []
    hidden = unstable_unobservable_modes(model.A, model.C)
    if hidden.size:
        reasons.append("(A, C) is not detectable: the modes "
                       f"{', '.join(complex_number(z, real_alone=True) for z in hidden)} of A are not "
                       "asymptotically stable (Re >= 0) and do not appear in the outputs y = C x")
    n, q, p = model.n_states, model.n_faults, model.n_outputs
    rosenbrock = np.block([[model.A, model.F], [model.C, np.zeros((p, q))]])
    rank = int(np.linalg.matrix_rank(rosenbrock))
    if rank < n + q:
        reasons.append(f"rank [[A, F], [C, 0]] = {rank} < n + q = {n + q}: a constant fault can be "
                       "balanced by a constant state offset that leaves y unchanged, so no "
                       "estimator can tell the fault from that offset")
    if not reasons:
        reasons.append(f"([[A, F], [0, 0]], [C, 0]) has undetectable modes {bad.tolist()}")
    raise UndetectableModelError(
        "no estimator gains exist: (A1, C1) of eq. 16 is not detectable, because "
        + "; and ".join(reasons))


def check_graph(topology: Topology, pinned: bool) -> None:
    """Raise :class:`TopologyError` if some follower cannot get the leader's information.

    A follower cut off from the leader adds a zero eigenvalue to L + G and a
    second zero eigenvalue to L: its estimate is no longer tied to the rest
    of the formation, and a design for the formation does not describe it.
    """
    lost = topology.unreachable_from_leader()
    if lost:
        names = ", ".join(topology.labels[k] for k in lost)
        how = "no directed path of links brings the leader's information to" if topology.directed \
            else "the graph is disconnected: there is no chain of links from the leader to"
        raise TopologyError(
            f"cannot design for this graph: {how} {names}; "
            "add links (or remove those agents) so that every follower is reachable from the leader")
    if pinned and not np.any(np.asarray(topology.pinning) > 0):
        raise TopologyError("pinned design needs at least one agent with a pinning gain g_i > 0")


@dataclass(frozen=True)
class OutputReduction:
    """Independent output combinations y_r = T y of a rank-deficient C.

    Attributes
    ----------
    T : ndarray, shape (rank C, p)
        Orthonormal rows spanning the row space seen by C (range of C).
    null : ndarray, shape (p - rank C, p)
        Output combinations v with v C = 0, scaled so the smallest nonzero
        entry has magnitude 1 (readable, like the paper's [1, -2, 4]).
    message : str
        What was done, for the report.
    """

    T: np.ndarray
    null: np.ndarray
    message: str

    @property
    def reduced(self) -> bool:
        """True when some outputs were redundant."""
        return self.null.shape[0] > 0


def reduce_outputs(model: LinearModel, enabled: bool = True, tol: float = 1e-9) -> OutputReduction:
    """Find redundant outputs; with ``enabled``, return the reducing map T."""
    C = model.C
    p = C.shape[0]
    U, s, _ = np.linalg.svd(C)
    rank = int(np.sum(s > tol * max(s[0], 1e-300)))
    null = scipy.linalg.null_space(C.T, rcond=tol).T
    readable = []
    for v in null:
        nonzero = np.abs(v[np.abs(v) > 1e-6 * np.abs(v).max()])
        v = v / nonzero.min()
        readable.append(v * np.sign(v[np.argmax(np.abs(v) > 0)]))
    readable = np.array(readable).reshape(-1, p)
    if rank == p:
        return OutputReduction(np.eye(p), readable, f"C has full row rank {p}")
    combos = "; ".join(" ".join(f"{number(c, '+.4g')} {name}" for c, name in zip(v, model.output_names)
                                if abs(c) > 1e-9) + " = 0" for v in readable)
    if enabled:
        message = (f"C has rank {rank} < {p} outputs ({combos} for every state), so the design "
                   f"uses {rank} independent output combinations; the gains have no component "
                   "along the redundant combination")
        return OutputReduction(U[:, :rank].T, readable, message)
    message = (f"C has rank {rank} < {p} outputs ({combos}); reduce_outputs is off, so gain "
               "components along that combination are arbitrary and do nothing")
    return OutputReduction(np.eye(p), readable, message)
