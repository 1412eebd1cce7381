"""Round-off of the estimates on a growing plant: when the plant state swamps the fault estimate.

The error of eq. 14 does not depend on the plant state x in exact arithmetic,
but the simulator integrates x and x_hat in absolute coordinates and forms
f_hat = eta_hat + S x_hat, and zeta1 = y - C x_hat, from numbers as large as x.
Each step rounds them to about eps |x| (eps = 2.2e-16, double precision), and
that absolute round-off reaches the estimates. An open-loop unstable plant
(A not Hurwitz, no state feedback) grows like exp(alpha t), so the estimates
lose their digits after a while however good the gains: with A's eigenvalue
0.5 1/s and |x(0)| = 0.1, eps |x| reaches 1e-3 of a unit fault after about
a minute (docs/math.md, "Round-off on a growing plant").

The rule, the same at build time (a prediction) and during a run (the
measured state): the estimates have lost their digits once eps |x| exceeds
:data:`ROUNDOFF_FRACTION` of the fault scale, the largest |f| of the schedule
(1 in the units of f without a fault), that is once |x| exceeds
:func:`state_limit`.
"""

from __future__ import annotations

import math

import numpy as np

from wingwatch.errors import WingwatchWarning
from wingwatch.formatting import complex_number
from wingwatch.model import LinearModel
from wingwatch.signals import FaultSchedule
from wingwatch.systems import marginal_band

__all__ = ["RoundOffWarning", "ROUNDOFF_FRACTION", "EPS", "SCALE_CHUNK_VALUES", "largest_fault", "scale_times",
           "scale_chunk", "fault_scale", "state_limit", "unstable_open_loop", "predicted_swamp_time",
           "open_loop_message", "swamped_message"]

#: Machine epsilon of the float64 states: their relative round-off per operation.
EPS = float(np.finfo(float).eps)

#: The round-off eps |x| the estimates tolerate, as a fraction of the fault scale (0.1 %: well inside the metrics'
#: 5 % convergence band, so a verdict of convergence is not yet the round-off's).
ROUNDOFF_FRACTION = 1e-3

#: Times at which :func:`largest_fault` samples the fault schedule besides its events (onsets, kinks).
_SCALE_SAMPLES = 1001

#: Most fault values (time x agent x channel) :func:`largest_fault` holds at once (8 MB of float64): it samples the
#: schedule a chunk of times at a time, so that what it holds stays bounded however large the formation (all
#: :data:`_SCALE_SAMPLES` times of 20,000 UAVs at once would be 0.16 GB a fault channel).
SCALE_CHUNK_VALUES = 1_000_000


class RoundOffWarning(WingwatchWarning):
    """The plant state grows so large (an open-loop unstable plant) that round-off swamps the fault estimates."""


def scale_times(faults: FaultSchedule, duration: float) -> np.ndarray:
    """The times (s) at which :func:`largest_fault` samples ``faults`` over [0, ``duration``]: :data:`_SCALE_SAMPLES`
    even times and the schedule's events."""
    return np.union1d(np.linspace(0.0, duration, _SCALE_SAMPLES),
                      [t for t in faults.event_times() if t <= duration])


def scale_chunk(n_times: int, values_per_time: int) -> int:
    """Times per chunk :func:`largest_fault` samples at once, of ``n_times``, with ``values_per_time`` fault values
    (agents x channels) a time: as many as :data:`SCALE_CHUNK_VALUES` allows, one at least."""
    return max(1, min(n_times, SCALE_CHUNK_VALUES // max(values_per_time, 1)))


def largest_fault(faults: FaultSchedule, duration: float, values_per_time: int) -> float:
    """The largest |f| of ``faults`` over [0, ``duration``] s (units of f; 0 without a fault), sampled.

    Sampled at :func:`scale_times`, a chunk of :func:`scale_chunk` times
    at a time (``values_per_time``: agents x fault channels): the scale the
    estimates' round-off is compared with, not a metric. A non-finite
    value gives 0, as no fault does.
    """
    times = scale_times(faults, duration)
    chunk = scale_chunk(times.size, values_per_time)
    largest = 0.0
    for start in range(0, times.size, chunk):
        values = faults.values(times[start:start + chunk])
        if values.size:  # max and -min: no array of |f| besides the values
            peak = max(float(values.max()), -float(values.min()))  # NaN if any value is
            if not math.isfinite(peak):
                return 0.0
            largest = max(largest, peak)
    return largest


def fault_scale(largest: float) -> float:
    """The fault scale the round-off is compared with: the largest |f| (:func:`largest_fault`), or 1 in the units
    of f when there is no fault."""
    return largest if largest > 0 else 1.0


def state_limit(scale: float) -> float:
    """The |x| at which the round-off eps |x| reaches :data:`ROUNDOFF_FRACTION` of the fault ``scale``."""
    return ROUNDOFF_FRACTION * scale / EPS


def unstable_open_loop(model: LinearModel) -> np.ndarray:
    """The eigenvalues of A with a real part above rounding (:func:`~wingwatch.systems.marginal_band`), largest
    real part first: the modes an open-loop plant grows along exponentially (empty when A has none)."""
    eigenvalues = np.linalg.eigvals(model.A)
    unstable = eigenvalues[eigenvalues.real > marginal_band(model.A)]
    return unstable[np.argsort(-unstable.real, kind="stable")]


def predicted_swamp_time(growth_rate: float, start: float, limit: float) -> float:
    """About when (s) a state of magnitude ``start`` growing like exp(``growth_rate`` t) reaches ``limit``: 0 when
    it starts above it."""
    return max(0.0, math.log(limit / start) / growth_rate)


def open_loop_message(unstable: np.ndarray, source: str, start: float, scale: float, duration: float) -> str:
    """The build-time warning: the unstable eigenvalues, the growth and about when the estimates lose their digits.

    ``start`` is the magnitude the growth starts from (|x(0)| plus the
    largest fault: a fault excites the plant at about its size), ``scale`` the
    fault scale (:func:`fault_scale`), ``duration`` the run's length (s).
    """
    rate = float(unstable[0].real)
    limit = state_limit(scale)
    when = predicted_swamp_time(rate, start, limit)
    values = ", ".join(complex_number(complex(z), ".4g", real_alone=True) for z in unstable)
    verdict = "within" if when <= duration else "after"
    return (f"the plant is open-loop unstable (eigenvalues of A {values} 1/s) and the control source {source} feeds "
            f"no state back, so |x| grows like exp({rate:.4g} t) from about {start:.3g}. The estimates are computed "
            f"from x and x_hat in absolute coordinates (f_hat = eta_hat + S x_hat) and keep an absolute precision "
            f"of only about eps |x| (eps = {EPS:.2g}): that round-off reaches {ROUNDOFF_FRACTION:g} of the fault "
            f"scale {scale:.3g} (|x| = {limit:.2g}) at roughly t = {when:.3g} s, {verdict} the run of "
            f"{duration:g} s, and from then on swamps the fault estimates; stabilise the plant (a control source "
            "that feeds the state back) or keep the run shorter")


def swamped_message(time: float, variable: str, value: float, where: str, scale: float) -> str:
    """The run-time warning: ``variable`` (``x (state x1)``) of ``where`` (a UAV and run) reached |``value``| by
    ``time`` s, beyond :func:`state_limit` of the fault ``scale``."""
    return (f"by t = {time:.6g} s the plant state {variable} of {where} reached {value:.3g}: the estimates, computed "
            f"from x and x_hat in absolute coordinates (f_hat = eta_hat + S x_hat), now carry round-off of about "
            f"eps |x| = {EPS * abs(value):.2g}, beyond {ROUNDOFF_FRACTION:g} of the fault scale {scale:.3g}, and "
            "lose their digits from here on; the plant is growing unbounded: stabilise it (a control source that "
            "feeds the state back) or keep the run shorter")
