"""Small linear-systems toolkit: frequency response, H-infinity norm, ZOH.

These are the few LTI computations wingwatch needs and writes itself so that
the estimator analysis and the LMI design can be cross-checked against an
independent method (the H-infinity norm by a Hamiltonian iteration here, by a
frequency sweep or python-control in the tests).
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.linalg

from wingwatch.errors import ModelError
from wingwatch.values import checked_number, first_non_finite

__all__ = ["frequency_response", "hinf_norm", "is_hurwitz", "marginal_band", "zoh_discretize", "spectral_abscissa"]


#: Relative size below which a pole's real part counts as zero. Computed eigenvalues carry rounding errors
#: of order eps ||A||, so a pole at -1e-13 of a matrix of norm 10 lies on the imaginary axis up to rounding:
#: marginal, not stable.
MARGINAL_TOLERANCE = 1e-9


def _matrix(function: str, name: str, value) -> np.ndarray:
    """``value`` as a numeric array of at least 2 dimensions (a number is 1 x 1), or a ModelError naming
    ``function`` and ``name``. Real or complex, as given: the dtype is kept (eigvals of a real A stays real)."""
    try:
        array = np.atleast_2d(np.asarray(value))
        if array.dtype.kind not in "iufc":  # a list of Fractions, of strings, of bools
            if array.dtype.kind in "bSU":
                raise TypeError(f"entries of type {array.dtype}")
            array = array.astype(complex)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{function}: {name} must be a numeric matrix, got {value!r} ({exc})") from None
    if array.ndim != 2:
        raise ModelError(f"{function}: {name} must be a 2-D matrix, got an array of shape {array.shape}")
    if not np.isfinite(array).all():
        where = first_non_finite(array)
        raise ModelError(f"{function}: {name} contains NaN or infinite entries ({array[where]} at {list(where)})")
    return array


def _state_space(function: str, A, B=None, C=None, D=None) -> tuple[np.ndarray | None, ...]:
    """A, B, C, D checked for ``function`` (its name, for the messages), each as :func:`_matrix` returns it.

    A must be square and not empty (n >= 1), B have A's n rows, C A's n
    columns, D (where given with B and C) C's rows and B's columns; every entry
    finite. B without columns or C without rows is a system without inputs or
    outputs, whose transfer matrix is empty (norm 0). None stays None (not given).
    Raises :class:`~wingwatch.errors.ModelError` naming the function, the matrix and the shape expected.
    """
    A = _matrix(function, "A", A)
    n = A.shape[0]
    if A.shape != (n, n) or n == 0:
        raise ModelError(f"{function}: A must be a non-empty square matrix (n x n, n >= 1), got shape {A.shape}")
    checked = [A]
    for name, M, axis, want in (("B", B, 0, "rows"), ("C", C, 1, "columns")):
        if M is not None:
            M = _matrix(function, name, M)
            if M.shape[axis] != n:
                raise ModelError(f"{function}: {name} has shape {M.shape}; it must have A's {n} {want} "
                                 f"(A is {n} x {n})")
        checked.append(M)
    if D is not None:
        D = _matrix(function, "D", D)
        want = (checked[2].shape[0], checked[1].shape[1])
        if D.shape != want:
            raise ModelError(f"{function}: D has shape {D.shape}; it must be {want[0]} x {want[1]} "
                             "(C's rows x B's columns)")
    checked.append(D)
    return tuple(checked)


def _checked_number(function: str, name: str, value, unit: str = "", *, positive: bool = True,
                    error: type[Exception] = ModelError) -> float:
    """:func:`~wingwatch.values.checked_number` of a step or tolerance (``positive``; a margin may be any) given to
    ``function``, which the message names."""
    return checked_number(value, f"{function}: {name}", sign="positive" if positive else "any", unit=unit,
                          error=error)


def marginal_band(A: np.ndarray) -> float:
    """Real parts within this distance of zero (1/s) count as zero: ``MARGINAL_TOLERANCE`` x max(1, ||A||_2).

    A is checked (square, finite: :class:`~wingwatch.errors.ModelError` otherwise).
    """
    return _marginal_band(_state_space("marginal_band", A)[0])


def _marginal_band(A: np.ndarray) -> float:
    """:func:`marginal_band` of an A known to be square and finite (unchecked, for the loops)."""
    return MARGINAL_TOLERANCE * max(1.0, float(np.linalg.norm(np.asarray(A), 2)))


def spectral_abscissa(A: np.ndarray) -> float:
    """Largest real part of the eigenvalues of A (negative means Hurwitz).

    A must be a non-empty finite square matrix (:class:`~wingwatch.errors.ModelError` otherwise).
    """
    return _spectral_abscissa(_state_space("spectral_abscissa", A)[0])


def _spectral_abscissa(A: np.ndarray) -> float:
    """:func:`spectral_abscissa` of an A known to be square and finite (unchecked, for the loops)."""
    return float(np.max(np.linalg.eigvals(A).real))


def is_hurwitz(A: np.ndarray, margin: float = 0.0) -> bool:
    """True when every eigenvalue of A has real part below ``-margin``, by more than rounding (:func:`marginal_band`).

    Examples
    --------
    An integrator is marginal, even when rounding puts its pole just left of the axis:

    >>> is_hurwitz([[-1e-14]]), is_hurwitz([[-1e-3]])
    (False, True)

    A must be a non-empty finite square matrix and ``margin`` a finite number
    (:class:`~wingwatch.errors.ModelError` otherwise).
    """
    A = _state_space("is_hurwitz", A)[0]
    return _is_hurwitz(A, _checked_number("is_hurwitz", "margin", margin, " (1/s)", positive=False))


def _is_hurwitz(A: np.ndarray, margin: float = 0.0) -> bool:
    """:func:`is_hurwitz` of an A known to be square and finite (unchecked, for the loops)."""
    return _spectral_abscissa(A) < -(margin + _marginal_band(A))


def frequency_response(A, B, C, D=None, omega=(0.0,)) -> np.ndarray:
    """Transfer matrix G(j w) = C (j w I - A)^-1 B + D at each w (rad/s).

    Returns an array of shape (len(omega), p, m). The matrices are checked as
    :func:`hinf_norm`'s; ``omega`` must be a sequence of finite real
    frequencies (negative ones too: a complex system's gain is not even in w).
    :class:`~wingwatch.errors.ModelError` otherwise.
    """
    A, B, C, D = _state_space("frequency_response", A, B, C, D)
    frequencies = np.asarray(omega)
    if frequencies.ndim != 1 or frequencies.dtype.kind not in "iuf" or not np.all(np.isfinite(frequencies)):
        raise ModelError(f"frequency_response: omega must be a sequence of finite real frequencies (rad/s), "
                         f"got {omega!r}")
    return _frequency_response(A, B, C, D, frequencies)


def _frequency_response(A, B, C, D, omega) -> np.ndarray:
    """:func:`frequency_response` of checked matrices and frequencies (unchecked, for the loops)."""
    A, B, C = (np.asarray(M, dtype=complex) for M in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.asarray(D)
    n = A.shape[0]
    out = np.empty((len(omega), C.shape[0], B.shape[1]), dtype=complex)
    for k, w in enumerate(omega):
        out[k] = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
    return out


def _sigma_max(A, B, C, D, w: float) -> float:
    return float(np.linalg.norm(_frequency_response(A, B, C, D, [w])[0], 2))


def hinf_norm(A, B, C, D=None, rel_tol: float = 1e-8, max_iter: int = 100) -> tuple[float, float]:
    """H-infinity norm of a stable (possibly complex) LTI system and its peak frequency.

    Follows the iteration of N. A. Bruinsma and M. Steinbuch, "A fast
    algorithm to compute the H-infinity-norm of a transfer function matrix",
    Systems & Control Letters 14(4), 1990. Its test is that of S. Boyd,
    V. Balakrishnan and P. Kabamba, "A bisection method for computing the
    H-infinity norm of a transfer matrix and related problems", Mathematics
    of Control, Signals and Systems 2(3), 1989: gamma is below the norm
    exactly when the Hamiltonian matrix built for gamma has eigenvalues on the
    imaginary axis. Instead of bisecting on gamma, a lower bound is raised to
    the largest gain at the midpoints of those crossings until none is left.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices; A must be Hurwitz (a pole on the imaginary axis to rounding, or right of it,
        gives an infinite norm). D defaults to zero.
    rel_tol : float
        Relative accuracy of the returned norm, positive. (``max_iter``, an
        integer >= 0, caps the level iterations; 0 returns the initial lower bound.)

    Returns
    -------
    norm : float
        sup over w of the largest singular value of G(j w).
    peak_frequency : float
        A frequency (rad/s) where the supremum is attained (to ``rel_tol``);
        for a real system, whose gain is even in w, the one >= 0. A complex
        system (a mode of a directed graph) may peak at a negative frequency.
        ``inf`` when the supremum is the feedthrough norm ||D||, which the
        gain approaches as w -> inf without exceeding it at any finite w:
        no finite frequency attains it.

    Examples
    --------
    First-order lag 1/(s + 2): peak gain 1/2 at w = 0.

    >>> norm, w = hinf_norm([[-2.0]], [[1.0]], [[1.0]])
    >>> round(norm, 8), round(w, 6)
    (0.5, 0.0)

    High-pass -s/(s + 1) = -1 + 1/(s + 1): |G(jw)| = w / sqrt(1 + w^2) < 1, the supremum 1 at w -> inf.

    >>> hinf_norm([[-1.0]], [[1.0]], [[1.0]], [[-1.0]])
    (1.0, inf)

    Raises :class:`~wingwatch.errors.ModelError` for matrices that do not
    form a system (A not square or empty, B without A's rows, C without its
    columns, D not C's rows x B's columns), NaN or infinite entries, and a
    ``rel_tol`` that is not positive or a ``max_iter`` below 0.
    """
    A, B, C, D = _state_space("hinf_norm", A, B, C, D)
    rel_tol = _checked_number("hinf_norm", "rel_tol", rel_tol)
    if isinstance(max_iter, bool) or not isinstance(max_iter, numbers.Integral) or max_iter < 0:
        raise ModelError(f"hinf_norm: max_iter must be an integer >= 0, got {max_iter!r}")
    return _hinf_norm(A, B, C, D, rel_tol, int(max_iter))


def _hinf_norm(A, B, C, D=None, rel_tol: float = 1e-8, max_iter: int = 100) -> tuple[float, float]:
    """:func:`hinf_norm` of checked matrices (unchecked, for the loops: a norm per graph mode)."""
    A, B, C = (np.atleast_2d(np.asarray(M, dtype=complex)) for M in (A, B, C))
    m, p = B.shape[1], C.shape[0]
    D = np.zeros((p, m), dtype=complex) if D is None else np.atleast_2d(np.asarray(D, dtype=complex))
    norm, peak = _hinf_level_iteration(A, B, C, D, rel_tol, max_iter)
    real = not any(np.any(M.imag) for M in (A, B, C, D))
    return norm, abs(peak) if real else peak


def _hinf_level_iteration(A, B, C, D, rel_tol: float, max_iter: int) -> tuple[float, float]:
    """:func:`hinf_norm` of complex matrices: the norm and a frequency of the peak, of either sign."""
    poles = np.linalg.eigvals(A)
    if np.max(poles.real) >= -_marginal_band(A):  # on the axis to rounding: (j w I - A) is singular there, no norm
        return float("inf"), float(abs(poles[np.argmax(poles.real)].imag))
    # initial lower bound: gain at DC, at infinity and at the least damped pole
    candidates = [0.0, float(np.max(np.abs(poles.imag)))]
    pole = poles[np.argmax(np.abs(poles.imag) / np.maximum(np.abs(poles), 1e-300))]
    candidates.append(float(abs(pole)))
    for sign in (1.0, -1.0):
        candidates += [sign * c for c in candidates]
    gains = [_sigma_max(A, B, C, D, w) for w in candidates]
    feedthrough = float(np.linalg.norm(D, 2))  # the gain's limit as w -> inf
    lower, peak = (max(gains), candidates[int(np.argmax(gains))]) if max(gains) >= feedthrough \
        else (feedthrough, float("inf"))
    if lower == 0.0:
        return 0.0, 0.0
    for _ in range(max_iter):
        gamma = (1.0 + 2.0 * rel_tol) * lower
        crossings = _imaginary_axis_crossings(A, B, C, D, gamma)
        if crossings.size == 0:
            return lower, peak
        mids = 0.5 * (crossings[:-1] + crossings[1:]) if crossings.size > 1 else crossings
        gains = [_sigma_max(A, B, C, D, w) for w in mids]
        k = int(np.argmax(gains))
        if gains[k] <= lower:
            return lower, peak
        lower, peak = gains[k], float(mids[k])
    return lower, peak


def _imaginary_axis_crossings(A, B, C, D, gamma: float) -> np.ndarray:
    """Sorted frequencies w where sigma_max(G(jw)) = gamma (Hamiltonian eigenvalues jw)."""
    m = B.shape[1]
    R = gamma**2 * np.eye(m) - D.conj().T @ D
    Rinv = np.linalg.inv(R)
    Ah = A + B @ Rinv @ D.conj().T @ C
    H = np.block([
        [Ah, B @ Rinv @ B.conj().T],
        [-C.conj().T @ (np.eye(C.shape[0]) + D @ Rinv @ D.conj().T) @ C, -Ah.conj().T],
    ])
    eig = np.linalg.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(eig))))
    on_axis = eig[np.abs(eig.real) < 1e-7 * scale]
    return np.sort(on_axis.imag)


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: x[k+1] = Ad x[k] + Bd u[k].

    ``Ad = expm(A dt)``, ``Bd = int_0^dt expm(A s) ds B``, both from one
    matrix exponential of the augmented matrix [[A, B], [0, 0]] dt.

    A (n x n, n >= 1) and B (n rows) must be real and finite, and the step
    ``dt`` (s) a positive finite number: :class:`~wingwatch.errors.ModelError` otherwise.
    """
    A, B = _state_space("zoh_discretize", A, B)[:2]
    for name, M in (("A", A), ("B", B)):
        if np.iscomplexobj(M):
            raise ModelError(f"zoh_discretize: {name} has complex entries; the hold is of a real system")
    return _zoh_discretize(A, B, _checked_number("zoh_discretize", "dt", dt, " (s)"))


def _zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`zoh_discretize` of checked matrices and step (unchecked, for the loops: a step's bisection)."""
    n, m = A.shape[0], B.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A * dt
    block[:n, n:] = B * dt
    expm = scipy.linalg.expm(block)
    return expm[:n, :n], expm[:n, n:]
