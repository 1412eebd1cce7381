"""Estimator gains by pole placement: a non-LMI baseline beside :func:`~wingwatch.design.synthesize_gains`.

:func:`place_estimator_poles` puts the poles of one agent's error dynamics
A1 - rho1 Kb1 C1 (eq. 16, Kb1 = [K1; K3]) where the user asks, with
scipy's :func:`scipy.signal.place_poles` on the dual pair (A1^T, C1^T):
the eigenvalues of A1^T - C1^T G are those of A1 - G^T C1, so
rho1 Kb1 = G^T. It gives the decentralised estimator (rho2 = 0), whose
every graph mode is that one matrix. Nothing is optimised: the poles are
the design, and the H-infinity norm from w = [d; df/dt] to e_f is whatever
they give (docs/design.md, "Pole placement").
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
import scipy.linalg
import scipy.signal

from wingwatch.design.checks import fault_augmented_pair, reduce_outputs, require_model
from wingwatch.design.errors import UnobservableModelError
from wingwatch.design.options import DesignOptions
from wingwatch.design.synthesis import error_data
from wingwatch.errors import DesignError, ModelError
from wingwatch.estimator import EstimatorGains, IntermediateEstimator
from wingwatch.formatting import complex_number, counted, number
from wingwatch.model import LinearModel, unobservable_eigenvalues

__all__ = ["place_estimator_poles", "check_observable", "PLACEMENT_RTOL"]

#: Relative distance (to the largest requested |pole|) within which each computed pole of A1 - rho1 Kb1 C1 must
#: lie of the pole it was asked to be: place_poles' own placement is exact to rounding, and an ill-conditioned one
#: (a pole nearly repeated more times than the outputs allow) is refused rather than returned.
PLACEMENT_RTOL = 1e-6


def place_estimator_poles(model: LinearModel, poles, rho1: float = 0.5, mu: float = 1.2) -> EstimatorGains:
    """Gains K1, K3 that put the poles of A1 - rho1 [K1; K3] C1 (eq. 16) at ``poles``; K2 = K4 = 0, rho2 = 0.

    The estimator is the *decentralised* one (rho2 = 0): a pole placement
    fixes the spectrum of one matrix, and the distributed estimator has one
    per graph mode, A1 - rho1 Kb1 C1 - rho2 lambda_k Kb2 C1, which depends
    on the Laplacian's eigenvalues lambda_k: the placed matrix is only the
    mode of lambda = 0, and the other modes' poles would be whatever the
    graph makes them. With rho2 = 0 every mode is the placed matrix, so the
    poles hold on every graph, and the gains compare with an LMI design for
    ``rho2=0`` (:class:`~wingwatch.design.DesignOptions`), or with the
    distributed one as a baseline.

    The placement is made by :func:`scipy.signal.place_poles` (method
    ``"YT"``, which also maximises the robustness of the eigenvectors) on
    the dual pair (A1^T, (T C1)^T), T the independent output combinations
    of :func:`~wingwatch.design.reduce_outputs` (the paper's C has rank 2
    of 3 outputs), and checked: each eigenvalue of A1 - rho1 Kb1 C1
    computed with numpy lies within :data:`PLACEMENT_RTOL` (relative) of
    the pole it was asked to be.

    Parameters
    ----------
    model : LinearModel
    poles : array_like of complex, shape (n + q,)
        The poles (1/s, rad/s) of one agent's error dynamics: n + q values
        (n states, q faults), each in the open left half-plane; a complex
        pole comes with its conjugate, and no pole is repeated more times
        than rank C, the number of independent outputs (place_poles' limit:
        each output places one eigenvector of a repeated pole).
    rho1 : float
        Weight of zeta1 (eq. 9), positive: the gains returned include
        1 / rho1, so that rho1 Kb1 is the placing gain.
    mu : float
        S = mu F^T (eq. 13), positive; A1 depends on it, and so do K3 and
        the poles' eigenvectors, not the poles themselves.

    Returns
    -------
    EstimatorGains
        K1 (n x p), K3 (q x p), K2 = K4 = 0, with ``rho1``, rho2 = 0 and ``mu``.

    Raises
    ------
    UnobservableModelError
        (A1, C1) is not observable: the message names each unobservable
        mode (its eigenvalue and direction in x and f), which stays a pole
        whatever the gains.
    DesignError
        ``poles`` is not n + q finite numbers in the open left half-plane, a
        complex pole lacks its conjugate, a pole is repeated more than rank C
        times, or (a weight) rho1 or mu is not a positive finite number; or
        the poles need a gain entry above 1e12
        (:data:`~wingwatch.values.MAX_MAGNITUDE`), or place_poles placed
        them inaccurately (a pole nearly repeated more than rank C times).

    Examples
    --------
    >>> import numpy as np
    >>> from wingwatch.estimator import IntermediateEstimator
    >>> from wingwatch.presets import paper_model
    >>> gains = place_estimator_poles(paper_model(), [-10, -12, -15, -8 + 6j, -8 - 6j])
    >>> gains.rho2, bool(np.all(gains.K2 == 0))
    (0.0, True)
    >>> estimator = IntermediateEstimator(paper_model(), gains)
    >>> np.round(np.sort_complex(np.linalg.eigvals(estimator.mode_matrix(0.0))), 6)
    array([-15.+0.j, -12.+0.j, -10.+0.j,  -8.-6.j,  -8.+6.j])
    """
    require_model(model)
    options = DesignOptions(rho1=rho1, rho2=0.0, mu=mu)  # refuses a weight that is not a positive finite number
    outputs = reduce_outputs(model)
    data, _ = error_data(model, options, outputs.T)
    wanted = _requested_poles(poles, data.n_xi, outputs.T.shape[0], model)
    check_observable(model)
    placing = _placing_gain(data.A1, data.C1, wanted)  # (n + q) x rank C, on the output combinations T y
    Kbar1 = placing @ outputs.T / options.rho1
    try:
        gains = EstimatorGains.from_stacked(Kbar1, np.zeros_like(Kbar1), model.n_states, rho1=options.rho1,
                                            rho2=0.0, mu=options.mu)
    except ModelError as exc:  # a gain entry above MAX_MAGNITUDE
        raise DesignError(f"poles {_poles_text(wanted)} need gains too large for the estimator: {exc}; place the "
                          "poles nearer the model's own") from None
    _check_placed(IntermediateEstimator(model, gains).mode_matrix(0.0), wanted)
    return gains


def check_observable(model: LinearModel) -> None:
    """Raise :class:`UnobservableModelError` unless (A1, C1) of eq. 16 is observable, naming each hidden mode.

    The PBH test is made on the mu-free pair ([[A, F], [0, 0]], [C, 0]),
    similar to (A1, C1) for every mu (:func:`~wingwatch.design.checks.fault_augmented_pair`):
    an eigenvalue s whose eigenvector v = [x; f] has C x = 0 is a pole of
    the error dynamics whatever the gains. Such a mode may be stable (the
    pair is then detectable, and :func:`~wingwatch.design.synthesize_gains`
    designs gains that leave it where it is); pole placement needs none.
    """
    A_aug, C_aug = fault_augmented_pair(model)
    hidden = unobservable_eigenvalues(A_aug, C_aug)
    if not hidden.size:
        return
    names = model.state_names + model.fault_names
    modes = "; ".join(_mode_text(s, v, names) for s, v in _hidden_modes(A_aug, C_aug, hidden))
    stable = bool(np.all(hidden.real < 0))
    remedy = (" Every such mode is stable, so the pair is detectable: synthesize_gains designs gains that "
              "leave it in place" if stable else " A mode with Re >= 0 among them makes the pair undetectable: "
              "no gains make the estimation error converge")
    raise UnobservableModelError(
        f"the poles cannot be placed: (A1, C1) of eq. 16 is not observable; {modes}. An unobservable mode "
        "does not appear in the outputs y = C x, so it stays a pole of A1 - rho1 [K1; K3] C1 whatever the "
        f"gains.{remedy}")


def _requested_poles(poles, n_xi: int, rank: int, model: LinearModel) -> np.ndarray:
    """The poles as a complex array, or a :class:`DesignError` naming what is wrong with them."""
    if np.ndim(poles) > 1:
        raise DesignError(f"poles must be a list of numbers, got an array of shape {np.shape(poles)}")
    values = np.asarray(poles, dtype=object).reshape(-1)
    bad = [v for v in values if isinstance(v, bool) or not isinstance(v, numbers.Number)
           or not np.isfinite(complex(v))]
    if bad:
        raise DesignError(f"poles must be finite numbers (complex allowed), got {bad[0]!r}")
    wanted = values.astype(complex)
    if wanted.size != n_xi:
        raise DesignError(f"poles: {wanted.size} given, but the error dynamics A1 - rho1 [K1; K3] C1 have n + q = "
                          f"{n_xi} poles ({counted(model.n_states, 'state')} and {counted(model.n_faults, 'fault')})")
    _check_placeable(wanted, rank, model.n_outputs)
    return wanted


def _check_placeable(poles: np.ndarray, rank: int, n_outputs: int) -> None:
    """Raise :class:`DesignError` for a pole with Re >= 0, a complex pole without as many conjugates, or a pole
    repeated more than ``rank`` (rank C) times, naming the first."""
    right = poles[poles.real >= 0]
    if right.size:
        raise DesignError(f"{'pole' if right.size == 1 else 'poles'} {_poles_text(right)} "
                          f"{'is' if right.size == 1 else 'are'} not in the open left "
                          "half-plane (Re < 0): the estimation error would not decay")
    lonely = [z for z in poles if z.imag != 0 and np.sum(poles == z) != np.sum(poles == np.conj(z))]
    if lonely:
        raise DesignError(f"poles: {_poles_text(lonely[:1])} comes without its conjugate "
                          f"{_poles_text([np.conj(lonely[0])])} as often as itself; the gains are real, so "
                          "complex poles come in conjugate pairs")
    repeated = [z for z in poles if np.sum(poles == z) > rank]
    if repeated:
        independent = (f"{rank} of the {n_outputs} outputs are independent" if rank < n_outputs
                       else "the number of outputs")
        raise DesignError(f"poles: {_poles_text(repeated[:1])} is repeated {np.sum(poles == repeated[0])} times, "
                          f"more than rank C = {rank} ({independent}): each output places one eigenvector of a "
                          "repeated pole, so spread the poles a little")


def _placing_gain(A1: np.ndarray, C1: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """G^T from place_poles on (A1^T, C1^T): A1 - G^T C1 has ``poles``; shape (n + q, rows of C1)."""
    with warnings.catch_warnings():  # its convergence warning concerns the eigenvectors' robustness, not the poles
        warnings.filterwarnings("ignore", message="Convergence was not reached", category=UserWarning)
        try:
            placed = scipy.signal.place_poles(A1.T, C1.T, poles, method="YT")
        except ValueError as exc:
            raise DesignError(f"scipy.signal.place_poles refused the poles {_poles_text(poles)}: {exc}") from None
    return placed.gain_matrix.T


def _check_placed(mode: np.ndarray, wanted: np.ndarray) -> None:
    """Raise :class:`DesignError` unless every eigenvalue of ``mode`` lies within :data:`PLACEMENT_RTOL` of a
    requested pole, each pole matched once (the closest pairing, by the Hungarian method)."""
    from scipy.optimize import linear_sum_assignment

    got = np.linalg.eigvals(mode)
    distance = np.abs(got[:, None] - wanted[None, :])
    rows, cols = linear_sum_assignment(distance)
    error = float(distance[rows, cols].max())
    scale = float(np.abs(wanted).max())
    if error > PLACEMENT_RTOL * scale:
        raise DesignError(f"the placement is inaccurate: A1 - rho1 [K1; K3] C1 has poles {_poles_text(got)}, one "
                          f"of them {number(error, '.3g')} from the pole asked for (more than {number(PLACEMENT_RTOL)} "
                          f"of the largest |pole|, {number(scale, '.4g')}); poles nearly repeated more than rank C "
                          "times place badly, so spread them")


def _hidden_modes(A_aug: np.ndarray, C_aug: np.ndarray, eigenvalues: np.ndarray, tol: float = 1e-9):
    """(s, v) for each distinct unobservable eigenvalue s and each direction v with A_aug v = s v, C_aug v = 0.

    The directions span the null space of [A_aug - s I; C_aug] (singular values below ``tol`` of its largest
    entry, as :func:`~wingwatch.model.unobservable_eigenvalues` counts rank), each scaled so that its largest
    entry is 1. A repeated eigenvalue is one s, with as many directions as it hides.
    """
    distinct = []
    for s in eigenvalues:
        if not any(np.isclose(s, seen, rtol=1e-6, atol=1e-12) for seen in distinct):
            distinct.append(s)
    for s in distinct:
        pencil = np.vstack([A_aug - s * np.eye(A_aug.shape[0]), C_aug])
        _, values, vh = scipy.linalg.svd(pencil)
        values = np.concatenate([values, np.zeros(vh.shape[0] - values.size)])
        for v in np.conj(vh[values <= tol * max(1.0, np.abs(pencil).max())]):
            yield s, v / v[np.argmax(np.abs(v))]


def _mode_text(s: complex, direction: np.ndarray, names) -> str:
    """``the mode s = -2 (along x2) is unobservable``: the eigenvalue and the channels its eigenvector moves.

    The direction reads as a sum, ``x2 - 1j x3``: a part of a coefficient below 1e-9 of the largest is
    rounding (an eigenvector's -7.9e-17+1j reads 1j).
    """
    scale = float(np.abs(direction).max())
    text = ""
    for c, name in zip(direction, names):
        c = complex(c.real if abs(c.real) > 1e-9 * scale else 0.0, c.imag if abs(c.imag) > 1e-9 * scale else 0.0)
        if c == 0:
            continue
        negative = (c.real or c.imag) < 0 and not (c.real and c.imag)  # -2 or -1j, not -1+2j
        c = -c if negative else c
        value = "" if c == 1 else f"({complex_number(c)}) " if c.real and c.imag else \
            f"{number(c.imag, '.4g')}j " if c.imag else f"{number(c.real, '.4g')} "
        text += (" - " if negative else " + ") * bool(text) + ("-" if negative and not text else "") + value + name
    return f"the mode s = {complex_number(s, real_alone=True)} (along {text}) is unobservable"


def _poles_text(poles) -> str:
    """Poles for a message: ``-1, -2+3j``."""
    return ", ".join(complex_number(z, real_alone=True) for z in poles)
