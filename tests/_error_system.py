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


def swept_norm(A, B, C, frequencies=np.logspace(-3, 3, 1200)):
    """sup over w of sigma_max(C (j w I - A)^-1 B) by a log-spaced sweep refined around its peak (scipy's bounded
    scalar search between the neighbouring grid points): the H-infinity norm of a stable (A, B, C), independently
    of wingwatch.systems (no Hamiltonian bisection)."""
    import scipy.optimize

    eye = np.eye(A.shape[0])

    def gain(w):
        return np.linalg.svd(C @ np.linalg.solve(1j * w * eye - A, B), compute_uv=False)[0]

    gains = [gain(w) for w in frequencies]
    k = int(np.argmax(gains))
    low, high = frequencies[max(k - 1, 0)], frequencies[min(k + 1, len(frequencies) - 1)]
    found = scipy.optimize.minimize_scalar(lambda w: -gain(w), bounds=(low, high), method="bounded",
                                           options={"xatol": 1e-10 * high})
    return max(gains[k], -found.fun, gain(0.0))
