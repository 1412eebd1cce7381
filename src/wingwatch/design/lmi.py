"""The design LMIs, written once for cvxpy (synthesis) and numpy (checking).

For one graph eigenvalue lambda (real, or complex for directed graphs) let

    M(lambda) = P A1 - rho1 Y1 C1 - rho2 lambda Y2 C1 = P A(lambda),
    A(lambda) = A1 - rho1 Kb1 C1 - rho2 lambda Kb2 C1,   Kb = P^-1 Y,

with P = P^T > 0. The bounded real lemma (for a complex A(lambda) with a
Hermitian, here real, P) gives ||Cf (sI - A(lambda))^-1 E1||_inf < gamma and
A(lambda) Hurwitz from

    [[M + M^H, P E1, Cf^T], [E1^T P, -gamma I, 0], [Cf, 0, -gamma I]] < 0.

Pole regions (Chilali and Gahinet, IEEE TAC 41(3), 1996):

    Re(s) < -alpha:       M + M^H + 2 alpha P < 0
    |s + c| < r:          [[-r P, c P + M^H], [c P + M, -r P]] < 0

All three are affine in (Re lambda, Im lambda) for fixed variables, so they
hold on the convex hull of the points where they are imposed.

:func:`certified_bounds` recomputes what a Lyapunov matrix P proves from P
and the final gains alone (Schur complements and generalized eigenvalues,
no solver), so a design never rests on the solver's own status.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from wingwatch.errors import DesignError

__all__ = ["ErrorData", "mode_lmis", "certified_bounds", "transformed_data", "lyapunov_matrix"]

#: Relative asymmetry max |P - P^T| / max |P| of a Lyapunov matrix given to check, above rounding, that is refused.
_P_ASYMMETRY_TOL = 1e-9


@dataclass(frozen=True)
class ErrorData:
    """Matrices of the per-agent error system (eq. 16) that enter the LMIs.

    ``C1`` may be the reduced output matrix (independent output combinations).
    """

    A1: np.ndarray
    E1: np.ndarray
    C1: np.ndarray
    Cf: np.ndarray
    rho1: float
    rho2: float

    @property
    def n_xi(self) -> int:
        """Size n + q of one agent's error state."""
        return self.A1.shape[0]


def transformed_data(data: ErrorData, W: np.ndarray) -> ErrorData:
    """The error system in the coordinates zeta = W xi: (W A1 W^-1, W E1, C1 W^-1, Cf W^-1).

    With P = W^T P_w W and Y = W^T Y_w, M(lambda) = W^T M_w(lambda) W, so
    each LMI of :func:`mode_lmis` for (P, Y) is the congruence by
    blockdiag(W, I) of the one for (P_w, Y_w) on the transformed data:
    one holds exactly when the other does.
    """
    W_inv = np.linalg.inv(W)
    return ErrorData(W @ data.A1 @ W_inv, W @ data.E1, data.C1 @ W_inv, data.Cf @ W_inv, data.rho1, data.rho2)


def mode_lmis(P, Y1, Y2, gamma, data: ErrorData, eigenvalue: complex,
              decay_rate: float | None, disk: tuple[float, float] | None) -> dict[str, object]:
    """cvxpy matrices that must be negative definite for one eigenvalue, by name.

    For a complex eigenvalue each condition is a Hermitian matrix H = R + j I,
    written as the real symmetric [[R, -I], [I, R]] (negative definite
    exactly when H is); here M = M_R + j M_I with M_I = -rho2 Im(lambda) Y2 C1.
    """
    import cvxpy as cp  # imported lazily: cvxpy is slow to import

    lam = complex(eigenvalue)
    MR = P @ data.A1 - data.rho1 * Y1 @ data.C1 - (data.rho2 * lam.real) * (Y2 @ data.C1)
    MI = -(data.rho2 * lam.imag) * (Y2 @ data.C1) if lam.imag != 0 else None
    nx, nw, nz = data.n_xi, data.E1.shape[1], data.Cf.shape[0]
    Z = np.zeros
    real = {"hinf": cp.bmat([[MR + MR.T, P @ data.E1, data.Cf.T],
                             [data.E1.T @ P, -gamma * np.eye(nw), Z((nw, nz))],
                             [data.Cf, Z((nz, nw)), -gamma * np.eye(nz)]])}
    imag = {"hinf": cp.bmat([[MI - MI.T, Z((nx, nw)), Z((nx, nz))],
                             [Z((nw, nx)), Z((nw, nw)), Z((nw, nz))],
                             [Z((nz, nx)), Z((nz, nw)), Z((nz, nz))]])} if MI is not None else {}
    if decay_rate is not None:
        real["decay"] = MR + MR.T + 2.0 * decay_rate * P
        if MI is not None:
            imag["decay"] = MI - MI.T
    if disk is not None:
        centre, radius = disk
        real["disk"] = cp.bmat([[-radius * P, centre * P + MR.T], [centre * P + MR, -radius * P]])
        if MI is not None:
            imag["disk"] = cp.bmat([[Z((nx, nx)), -MI.T], [MI, Z((nx, nx))]])
    if MI is None:
        return real
    return {name: cp.bmat([[R, -imag[name]], [imag[name], R]]) for name, R in real.items()}


def lyapunov_matrix(P, size: int, strict: bool = True) -> np.ndarray:
    """``P`` as a real (size, size) array, or a :class:`~wingwatch.errors.DesignError` saying what is wrong.

    ``size`` is n + q, one agent's error state. ``strict`` also refuses non-finite entries and an asymmetric P
    (beyond rounding, :data:`_P_ASYMMETRY_TOL`): a Lyapunov matrix is symmetric; without it such a P is left to
    :func:`certified_bounds`, which finds that it proves nothing.
    """
    expected = f"a real symmetric matrix of shape ({size}, {size}) (n + q, one agent's error state)"
    try:
        array = np.asarray(P, dtype=float)
    except (TypeError, ValueError):
        raise DesignError(f"P must be {expected}, got {type(P).__name__}") from None
    if array.shape != (size, size):
        raise DesignError(f"P must be {expected}, got shape {array.shape}")
    if not strict:
        return array
    if not np.all(np.isfinite(array)):
        i, j = np.argwhere(~np.isfinite(array))[0]
        raise DesignError(f"P must be {expected} with finite entries, got P[{i}, {j}] = {array[i, j]}")
    asymmetry = float(np.abs(array - array.T).max())
    if asymmetry > _P_ASYMMETRY_TOL * float(np.abs(array).max()):
        raise DesignError(f"P must be {expected}, got max |P - P^T| = {asymmetry:.3g} "
                          f"(max |P| = {float(np.abs(array).max()):.3g})")
    return array


def certified_bounds(P: np.ndarray, mode_matrices, E1: np.ndarray, Cf: np.ndarray,
                     disk_center: float = 0.0) -> dict[str, float]:
    """What the Lyapunov matrix P proves, recomputed from P and the gains only.

    For each mode matrix A (one per region vertex), with X = P A + A^H P:

    - gamma: the smallest g with X + (P E1 E1^T P + Cf^T Cf) / g < 0 (the
      Schur complement of the bounded-real LMI), i.e. the largest
      generalized eigenvalue of (P E1 E1^T P + Cf^T Cf, -X);
    - decay: the largest alpha with X + 2 alpha P < 0, i.e. half the
      smallest generalized eigenvalue of (-X, P);
    - radius: the smallest r with (A + cI)^H P (A + cI) < r^2 P.

    The worst value over the modes is returned; by convexity it holds on the
    whole region whose corners the modes are. ``lyapunov`` is False (and the
    bounds infinite) when P is not positive definite or X is not negative
    definite at some corner. A P not of E1's row count square is a
    :class:`~wingwatch.errors.DesignError` (:func:`lyapunov_matrix`).
    """
    P = lyapunov_matrix(P, E1.shape[0], strict=False)
    out = {"gamma": 0.0, "decay": np.inf, "radius": 0.0, "lyapunov": True, "lmi_max_eig": -np.inf}
    if not np.all(np.isfinite(P)) or np.linalg.eigvalsh(0.5 * (P + P.T)).min() <= 0:
        out.update(gamma=np.inf, decay=-np.inf, radius=np.inf, lyapunov=False)
        return out
    Q = P @ E1 @ E1.T @ P + Cf.T @ Cf
    for A in mode_matrices:
        X = P @ A + np.conj(A).T @ P
        X = 0.5 * (X + np.conj(X).T)
        out["lmi_max_eig"] = max(out["lmi_max_eig"], float(np.linalg.eigvalsh(X).max()))
        try:
            gamma = float(scipy.linalg.eigh(Q, -X, eigvals_only=True).max())
            decay = 0.5 * float(scipy.linalg.eigh(-X, P, eigvals_only=True).min())
        except np.linalg.LinAlgError:
            out.update(gamma=np.inf, decay=-np.inf, radius=np.inf, lyapunov=False)
            return out
        shifted = A + disk_center * np.eye(A.shape[0])
        R = np.conj(shifted).T @ P @ shifted
        radius = float(np.sqrt(max(scipy.linalg.eigh(0.5 * (R + np.conj(R).T), P,
                                                     eigvals_only=True).max(), 0.0)))
        out["gamma"] = max(out["gamma"], gamma)
        out["decay"] = min(out["decay"], decay)
        out["radius"] = max(out["radius"], radius)
    return out
