"""Fault detection thresholds and residual evaluation for the health monitor.

The intermediate estimator tracks the fault, so the output error zeta1 goes
back to zero after a fault; the *fault estimate* f_hat is the residual that
carries the fault. With no fault, f_hat = -e_f is driven only by the
disturbance w = [d; df/dt] (df/dt = 0), so a bound on w gives a threshold:

- ``rms`` (default): the windowed RMS J(t) = sqrt(mean of f_hat^2 over the
  last T seconds) against J_th = gamma * w_rms, where gamma is the
  H-infinity norm (L2 gain) of the error system from w to e_f and w_rms a
  bound on the disturbance's RMS. This is the classical L2 residual
  evaluation with an H-infinity threshold (Ding, *Model-based Fault
  Diagnosis Techniques*, 2nd ed., Springer 2013, ch. 9); it neglects the
  transient of the initial estimation error and windows shorter than the
  error system's memory, hence ``margin``.
- ``peak``: |f_hat(t)| against J_th = ||h||_1 * w_peak, with ||h||_1 the
  peak-to-peak gain (L1 norm of the impulse response) of the worst mode.
  It is a guaranteed bound for |d| <= w_peak after the initial transient,
  and conservative.
- ``empirical``: a quantile of J in fault-free calibration runs, times ``margin``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from wingwatch.errors import DesignError
from wingwatch.estimator import ErrorSystem

__all__ = ["peak_to_peak_gain", "DetectionThreshold", "windowed_rms"]


def peak_to_peak_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, decay_to: float = 1e-9) -> np.ndarray:
    """Peak-to-peak (L-infinity induced) gains of a stable LTI system, per input.

    Returns, for each output row and input column, the integral over t >= 0
    of |h_ij(t)| with h(t) = C e^(A t) B. The time grid adapts to the
    slowest and fastest poles and runs until e^(A t) has decayed to
    ``decay_to`` of its start.
    """
    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    poles = np.linalg.eigvals(A)
    if np.max(poles.real) >= 0:
        raise DesignError("peak-to-peak gain needs a Hurwitz error system")
    slowest = -np.max(poles.real)
    fastest = np.max(np.abs(poles))
    horizon = np.log(1.0 / decay_to) / slowest
    dt = min(0.05 / fastest, horizon / 2000)
    step = scipy.linalg.expm(A * dt)
    n_steps = int(np.ceil(horizon / dt))
    state = B.copy()
    values = np.empty((n_steps + 1, C.shape[0], B.shape[1]))
    for k in range(n_steps + 1):
        values[k] = C @ state
        state = step @ state
    return np.trapezoid(np.abs(values), dx=dt, axis=0)


def windowed_rms(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing RMS over ``window`` samples along axis 0 (shorter at the start)."""
    squares = np.cumsum(np.concatenate([np.zeros((1,) + values.shape[1:]), values ** 2]), axis=0)
    index = np.arange(1, values.shape[0] + 1)
    start = np.maximum(index - window, 0)
    counts = (index - start).reshape((-1,) + (1,) * (values.ndim - 1))
    return np.sqrt(np.maximum(squares[index] - squares[start], 0.0) / counts)


@dataclass(frozen=True)
class DetectionThreshold:
    """A detection threshold with the reasoning behind it.

    Attributes
    ----------
    value : float
        J_th, in fault units.
    method : {"rms", "peak", "empirical"}
    window : float
        Evaluation window T in seconds (RMS methods).
    explanation : str
        How the value was obtained, for reports.
    """

    value: float
    method: Literal["rms", "peak", "empirical"]
    window: float
    explanation: str

    @classmethod
    def from_error_system(cls, errors: ErrorSystem, disturbance_bound: float, method: str = "rms",
                          window: float = 2.0, margin: float = 1.2) -> "DetectionThreshold":
        """Threshold from the error system's gain and a disturbance bound (m/s).

        ``disturbance_bound`` is the RMS bound of d for ``rms`` and its peak
        bound for ``peak``.
        """
        if not disturbance_bound > 0:
            raise DesignError(f"disturbance bound must be > 0, got {disturbance_bound}")
        if not errors.is_hurwitz():
            raise DesignError("the error system is not Hurwitz; no threshold exists")
        est = errors.estimator
        n_d = est.model.n_disturbances
        if method == "rms":
            gains = [max_column_gain(errors, lam, n_d) for lam in errors.eigenvalues]
            gamma = max(gains)
            return cls(margin * gamma * disturbance_bound, "rms", window,
                       f"{margin} x gamma_d {gamma:.4g} (H-infinity norm d -> e_f, worst mode) x RMS bound "
                       f"{disturbance_bound:g} of d")
        if method == "peak":
            gains = [peak_to_peak_gain(est.mode_matrix(lam).real, est.E1[:, :n_d], est.Cf).max()
                     for lam in errors.eigenvalues]
            l1 = max(gains)
            return cls(margin * l1 * disturbance_bound, "peak", 0.0,
                       f"{margin} x ||h||_1 {l1:.4g} (peak-to-peak gain d -> e_f, worst mode) x peak bound "
                       f"{disturbance_bound:g} of d")
        raise DesignError(f"unknown threshold method {method!r}; use rms or peak (or DetectionThreshold.empirical)")

    @classmethod
    def empirical(cls, fault_free_f_hat: np.ndarray, sample_period: float, window: float = 2.0,
                  quantile: float = 0.999, margin: float = 1.2) -> "DetectionThreshold":
        """Threshold from fault-free calibration: the ``quantile`` of windowed RMS of f_hat, times ``margin``."""
        values = np.asarray(fault_free_f_hat, dtype=float)
        if values.size == 0 or not np.all(np.isfinite(values)):
            raise DesignError("calibration data must be non-empty and finite")
        samples = max(1, int(round(window / sample_period)))
        j = windowed_rms(values, samples)[samples:]
        level = float(np.quantile(np.abs(j), quantile))
        return cls(margin * level, "empirical", window,
                   f"{margin} x {quantile:.3%} quantile {level:.4g} of the windowed RMS of f_hat in fault-free runs")


def max_column_gain(errors: ErrorSystem, eigenvalue: complex, n_disturbances: int) -> float:
    """H-infinity norm from the disturbance part d of w to e_f for one mode."""
    from wingwatch.systems import hinf_norm

    est = errors.estimator
    norm, _ = hinf_norm(est.mode_matrix(eigenvalue), est.E1[:, :n_disturbances], est.Cf)
    return norm
