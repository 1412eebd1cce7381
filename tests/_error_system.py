"""The error system of eqs. 14-16 assembled by hand from the model, independently of wingwatch.estimator."""

import numpy as np


def mode_by_hand(model, gains, lam):
    """(A_lambda, E1, Cf): A1 - rho1 Kb1 C1 - rho2 lambda Kb2 C1 and E1, Cf of eqs. 14-16 for one graph mode."""
    A, C, E, F = model.A, model.C, model.E, model.F
    n, q = A.shape[0], F.shape[1]
    S = gains.mu * F.T
    A1 = np.block([[A + F @ S, F], [-S @ (A + F @ S), -S @ F]])
    C1 = np.hstack([C, np.zeros((C.shape[0], q))])
    Kb1, Kb2 = np.vstack([gains.K1, gains.K3]), np.vstack([gains.K2, gains.K4])
    E1 = np.block([[E, np.zeros((n, q))], [-S @ E, np.eye(q)]])
    Cf = np.hstack([S, np.eye(q)])
    return A1 - gains.rho1 * Kb1 @ C1 - gains.rho2 * lam * Kb2 @ C1, E1, Cf


def bounded_real_lmi(P, A, B, C, gamma):
    """The bounded-real lemma's matrix [[PA + A'P, PB, C'], [B'P, -gamma I, 0], [C, 0, -gamma I]] (< 0 proves
    the H-infinity norm of (A, B, C) below gamma)."""
    nw, nz = B.shape[1], C.shape[0]
    return np.block([[P @ A + A.T @ P, P @ B, C.T],
                     [B.T @ P, -gamma * np.eye(nw), np.zeros((nw, nz))],
                     [C, np.zeros((nz, nw)), -gamma * np.eye(nz)]])
