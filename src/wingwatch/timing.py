"""A run's time grid: the times it labels, and what it leaves out (starts at or after its end, signals and hold
periods its step misses, records too coarse for the estimation error's fastest mode: :class:`CoarseRecordWarning`,
which the simulation raises).

:func:`decimal_multiples` gives the record times and the supervisor instants
as the decimals they are written as (0.3 s, not 0.30000000000000004 s).

A :class:`~wingwatch.simulate.Simulation` built in Python and a scenario
file (:meth:`~wingwatch.scenario.Scenario.check_run_length`) warn of the
same things with the functions here; each names the items in its user's
terms, the objects built (``F1: Step(amplitude=2.0, onset=500.0) on fault
channel 0``) or the file's keys (``faults[0].onset = 500 s``).
"""

from __future__ import annotations

import math
import warnings
from fractions import Fraction
from typing import Iterable

import numpy as np

from wingwatch.errors import WingwatchWarning, caller_stacklevel

__all__ = ["ShortRunWarning", "AliasedSignalWarning", "SamplePeriodWarning", "CoarseRecordWarning", "NYQUIST_RATES",
           "whole_multiple", "decimal_multiples", "supervisor_instants", "elapsed_time",
           "warn_of_late_starts", "warn_if_aliased", "warn_of_sample_period", "fastest_oscillation",
           "warn_if_records_miss_the_error"]


class ShortRunWarning(WingwatchWarning):
    """The run ends before something scheduled: a fault onset at or after its end, a scenario's longer RMS window.

    A warning, not an error: a campaign that sweeps ``simulation.duration``
    over a base scenario produces such points legitimately.
    """


class AliasedSignalWarning(WingwatchWarning):
    """A sinusoidal fault or the wind's gust at or above the Nyquist rate of the integration step (pi / dt rad/s,
    1 / (2 dt) Hz): the run samples an alias."""


class SamplePeriodWarning(WingwatchWarning):
    """A held random factor's ``sample_period`` shorter than the step dt, or no whole number of steps.

    The run reads the held samples at its steps: a shorter period skips
    samples (each is held for one step), one between steps holds them for
    unequal numbers of steps.
    """


class CoarseRecordWarning(WingwatchWarning):
    """Records too coarse for the fault-estimation metrics: the records' Nyquist rate pi / record_dt (rad/s) is at
    or below the fastest oscillatory mode of the estimation error (eq. 14), so its peaks fall between the records
    and the metrics computed on them (docs/metrics.md) understate the error."""


def whole_multiple(period: float, step: float) -> bool:
    """Whether ``period`` is a whole number >= 1 of ``step`` (to 1e-6 of a step, as the simulation's own checks)."""
    ratio = period / step
    return ratio > 1 - 1e-9 and abs(ratio - round(ratio)) <= 1e-6


def supervisor_instants(duration: float, period: float) -> int:
    """The instants a supervisor called every ``period`` s, from t = ``period`` on, acts at in a run of ``duration``
    s (the health monitor's evaluations)."""
    return int(math.floor(duration / period + 1e-9))


def decimal_multiples(counts, period: float) -> np.ndarray:
    """The times k ``period`` (s) for the whole numbers k of ``counts``, each the float nearest to k times the
    decimal ``period`` is written as.

    k ``period`` in floats is rounded twice (``period`` is not the decimal, the product is rounded): 3 x 0.1 is
    0.30000000000000004, the time 0.3. With ``period`` = m / q, the shortest decimal that reads back as it
    (``repr``), k m / q divides two integers, which Python rounds correctly; numpy does too while both are exact
    in floats (below 2**53).

    Examples
    --------
    >>> decimal_multiples([3, 7], 0.1).tolist(), (np.arange(8) * 0.1)[[3, 7]].tolist()
    ([0.3, 0.7], [0.30000000000000004, 0.7000000000000001])
    """
    exact = Fraction(repr(float(period)))
    m, q = exact.numerator, exact.denominator
    counts = np.asarray(counts, dtype=np.int64)
    if q < 2 ** 53 and m * int(np.abs(counts).max(initial=1)) < 2 ** 53:
        return counts * m / q
    return np.array([k * m / q for k in counts.reshape(-1).tolist()], dtype=float).reshape(counts.shape)


def elapsed_time(later, earlier) -> np.ndarray:
    """``later - earlier`` (s, arrays alike or numbers), to the decimals the times are written in.

    A time such as 11.9 s (a recorded sample, :func:`decimal_multiples`) is the float nearest the decimal, off by
    up to eps / 2 times itself; the difference of two carries both errors, larger than its own rounding:
    11.9 - 10.0 is 1.9000000000000004. It is rounded to the power of ten above 16 eps times the larger time
    (1e-13 s here), far below any step dt, and so given as the float nearest 1.9. NaN and inf are kept.

    Examples
    --------
    >>> float(elapsed_time(11.9, 10.0)), 11.9 - 10.0
    (1.9, 1.9000000000000004)
    """
    later, earlier = np.asarray(later, dtype=float), np.asarray(earlier, dtype=float)
    difference = later - earlier
    with np.errstate(all="ignore"):  # inf and NaN times: kept as the difference
        size = np.maximum(np.maximum(np.abs(later), np.abs(earlier)), 1.0)
        scale = 10.0 ** -np.ceil(np.log10(16 * np.finfo(float).eps * size))  # a power of ten, exact up to 1e22
        rounded = np.round(difference * scale) / scale
    return np.where(np.isfinite(rounded), rounded, difference)


#: The Nyquist rate of a step dt in each unit a frequency is given in: (rate, how it is written given the step's
#: name).
NYQUIST_RATES = {"rad/s": (lambda dt: math.pi / dt, "pi / {step}"),
                 "Hz": (lambda dt: 1 / (2 * dt), "1 / (2 {step})")}


def warn_of_late_starts(starts: Iterable[tuple[float, str]], duration: float, duration_name: str) -> None:
    """Warn (:class:`ShortRunWarning`) of the scheduled items that start at or after the end of the run.

    Such an item (a fault onset, an actuator failure onset, a radio
    failure's start) never acts.

    Parameters
    ----------
    starts : iterable of (float, str)
        Each item's start (s) and how its user gave it.
    duration : float
        The run's length (s).
    duration_name : str
        How the user gave the duration (``duration``, ``simulation.duration``).
    """
    late = [item for start, item in starts if start >= duration]
    if late:
        warnings.warn(f"{', '.join(late)}: at or after the end of the run ({duration_name} = {duration:g} s), so "
                      f"{'it never acts' if len(late) == 1 else 'they never act'}", ShortRunWarning,
                      stacklevel=caller_stacklevel())


def warn_if_aliased(setting: str, frequency: float, unit: str, signal: str, dt: float, step_name: str) -> None:
    """Warn (:class:`AliasedSignalWarning`) of a frequency at or above the Nyquist rate of the step ``dt``.

    Parameters
    ----------
    setting : str
        The frequency as its user gave it (``faults[0].angular_frequency``).
    frequency : float
        Its value, in ``unit``.
    unit : {"rad/s", "Hz"}
        The unit of ``frequency`` (a key of :data:`NYQUIST_RATES`).
    signal : str
        What oscillates at it (``sinusoid``, ``gust``).
    dt : float
        The integration step (s).
    step_name : str
        How the user gave the step (``dt``, ``simulation.dt``).
    """
    rate, written = NYQUIST_RATES[unit]
    if frequency >= rate(dt):
        warnings.warn(f"{setting} = {frequency:g} {unit} is at or above the Nyquist rate "
                      f"{written.format(step=step_name)} = {rate(dt):.4g} {unit}: steps of {dt:g} s cannot resolve "
                      f"the {signal}, and the run simulates a slower alias of it; shorten dt", AliasedSignalWarning,
                      stacklevel=caller_stacklevel())


def warn_of_sample_period(setting: str, period: float, dt: float, step_name: str) -> None:
    """Warn (:class:`SamplePeriodWarning`) of a hold period shorter than the step ``dt`` or between steps.

    ``setting``: the period (s) as its user gave it; ``step_name``: how the
    user gave the step (``dt``, ``simulation.dt``).
    """
    if period < dt * (1 - 1e-9):
        warnings.warn(f"{setting} = {period:g} s is shorter than {step_name} = {dt:g} s: the run reads one sample "
                      "per step and skips those in between, so each is held for one step, not for the sample period",
                      SamplePeriodWarning, stacklevel=caller_stacklevel())
    elif not whole_multiple(period, dt):
        steps = math.floor(period / dt)
        warnings.warn(f"{setting} = {period:g} s is no whole number of steps of {step_name} = {dt:g} s: at the "
                      f"step's resolution the samples are held for unequal times ({steps} or {steps + 1} steps); "
                      "give a multiple of dt", SamplePeriodWarning, stacklevel=caller_stacklevel())


def fastest_oscillation(poles) -> tuple[float, complex | None]:
    """The largest abs(imag) (rad/s) of ``poles`` (any shape, complex) and a pole with it; (0, None) when every
    pole is real (no oscillatory mode).

    >>> fastest_oscillation([-83.8, -6.67 + 33.24j, -6.67 - 33.24j])
    (33.24, (-6.67+33.24j))
    """
    values = np.asarray(poles, dtype=complex).reshape(-1)
    if not values.size or not np.any(values.imag):
        return 0.0, None
    pole = complex(values[int(np.argmax(np.abs(values.imag)))])
    return abs(pole.imag), complex(pole.real, abs(pole.imag))


def warn_if_records_miss_the_error(poles, record_dt: float, dt: float) -> None:
    """Warn (:class:`CoarseRecordWarning`) when records every ``record_dt`` s cannot resolve the estimation error.

    They cannot when ``record_dt`` is longer than the step ``dt`` and the
    records' Nyquist rate pi / record_dt (rad/s) is at or below the fastest
    oscillatory mode of the error dynamics, the largest abs(imag) of
    ``poles`` (the eigenvalues of eq. 14, 1/s): such a mode is aliased by the
    records, its peaks fall between them, and the metrics, computed on the
    records, understate the error. Records every step (``record_dt = dt``)
    are the simulation itself.
    """
    omega, pole = fastest_oscillation(poles)
    rate = math.pi / record_dt
    if record_dt > dt * (1 + 1e-9) and pole is not None and rate <= omega:
        warnings.warn(f"record_dt = {record_dt:g} s is too coarse for the fault-estimation metrics: the estimation "
                      f"error has a mode at {omega:.4g} rad/s (poles {pole.real:.3g} ± {omega:.4g}j of eq. 14), at "
                      f"or above the records' Nyquist rate pi / record_dt = {rate:.4g} rad/s, so its peaks fall "
                      "between the records and the metrics computed on them (rmse, max_abs_error, the relative "
                      f"errors) understate the error; record every step, record_dt = dt = {dt:g} s",
                      CoarseRecordWarning, stacklevel=caller_stacklevel())
