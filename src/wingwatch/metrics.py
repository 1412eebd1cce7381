"""Fault-estimation metrics of a results Dataset.

Definitions (e_f = f - f_hat, per agent and fault channel, with f the
equivalent fault where actuator failures act (:func:`fault_reference`); the *window* is
t >= onset + settle, with the onset that of the agent's fault on that
channel, or t >= settle for a channel without a fault, and ends
when the agent leaves the formation (``departure_time``: its estimate is no
longer the formation's), or at the end of the run):

- ``rmse``: sqrt(mean(e_f^2)) over the window;
- ``max_abs_error``, ``mean_abs_error``: max and mean of |e_f| over the window;
- ``mean_error``: the signed mean of e_f over the window (the estimator's bias);
- ``fault_scale``: max |f| over the window, the normalisation of relative errors;
- ``fault_mean_abs``: mean |f| over the window: next to ``fault_scale``, whether
  the fault persists there (a step's is its max) or has decayed to near zero;
- ``relative_mean_abs_error_pct`` = 100 mean|e_f| / fault_scale;
- ``relative_mean_error_pct`` = 100 |mean e_f| / fault_scale: the relative
  *average* error. This is the definition used for the paper's "maximum
  average fault estimation error" of follower 1 (0.26 % / 0.51 %): averaging
  the signed error cancels the zero-mean random part of the disturbance, and
  it is the only one of these definitions that can be as small as the
  paper's numbers with the paper's disturbance levels (see docs/metrics.md);
- ``convergence_time``: time after the channel's onset (t = 0 without a
  fault) until |e_f| stays below
  ``tolerance`` (absolute, default 5 % of fault_scale) up to the window's
  end; NaN if it never does, or if it does for less than ``hold`` seconds
  (default 5 s) before the window ends: a noisy error that happens to be
  inside the band in the last samples has not converged.

An agent that leaves before its window starts has no window: NaN.
"""

from __future__ import annotations

import math
import warnings

import numba
import numpy as np
import xarray as xr

from wingwatch.errors import SimulationError, caller_stacklevel, require_variables, seconds
from wingwatch.results import fault_onsets, recorded_agents_view, require_dataset, window_ends
from wingwatch.values import is_number
from wingwatch.timing import ShortRunWarning, elapsed_time

__all__ = ["fault_estimation_metrics", "fault_metrics_of_arrays", "fault_metrics_of_runs", "disturbance_ratio",
           "disturbance_ratio_of_arrays", "disturbance_ratios_of_runs", "finite_runs", "non_finite_message",
           "fault_estimation_spread", "fault_reference", "time_major", "window_starts", "window_ends",
           "late_windows", "spread_statistics", "REQUIRED_VARIABLES"]

REQUIRED_VARIABLES = ("f", "f_hat", "fault_onset")


def non_finite_message(name: str) -> str:
    """The error raised for a results variable holding NaN or infinite values."""
    return f"results variable {name} contains NaN or infinite values"


def fault_estimation_metrics(ds: xr.Dataset, settle: float = 5.0, tolerance_fraction: float = 0.05,
                             hold: float = 5.0) -> dict:
    """Per-agent, per-fault-channel metrics of a single-run Dataset (see module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :meth:`Simulation.run` for one run.
    settle : float
        Seconds after a fault's onset excluded from the window (transient).
    tolerance_fraction : float
        Convergence band as a fraction of the fault scale (0.05 = 5 %).
    hold : float
        Seconds the error must stay in the band before the record ends for
        a convergence time (else NaN).

    Returns
    -------
    dict
        ``{agent_label: {fault_label: {metric: value}}}`` with plain floats, of the UAVs whose
        trajectories are recorded (``[simulation] record_agents``: :func:`~wingwatch.results.recorded_agents_view`).
    """
    require_dataset(ds, "fault_estimation_metrics: ds")
    ds = recorded_agents_view(ds)
    require_variables(ds, REQUIRED_VARIABLES, "fault_estimation_metrics")
    if "run" in ds.dims:
        raise SimulationError("fault_estimation_metrics takes one run; select one with ds.isel(run=k)")
    return fault_metrics_of_arrays(ds["time"].values, fault_reference(ds).values, ds["f_hat"].values,
                                   fault_onsets(ds).values,
                                   ds["agent"].values.tolist(), ds["fault"].values.tolist(), settle,
                                   tolerance_fraction, hold, window_ends(ds))


def fault_estimation_spread(ds: xr.Dataset, settle: float = 5.0, tolerance_fraction: float = 0.05,
                            hold: float = 5.0) -> dict:
    """The metrics of :func:`fault_estimation_metrics` over the runs of a batch: their mean, spread and range.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :meth:`Simulation.run` with a ``run`` dimension.
    settle, tolerance_fraction, hold : float
        As for :func:`fault_estimation_metrics`.

    Returns
    -------
    dict
        ``{agent_label: {fault_label: {metric: {"mean", "std", "min", "max", "runs"}}}}``: statistics over
        the runs where the metric has a value (``runs`` of them; a convergence time, for one, can be
        NaN in some runs), with the sample standard deviation (NaN for fewer than two values); of the UAVs
        recorded, as :func:`fault_estimation_metrics`.
    """
    require_dataset(ds, "fault_estimation_spread: ds")
    ds = recorded_agents_view(ds)
    require_variables(ds, REQUIRED_VARIABLES, "fault_estimation_spread")
    if "run" not in ds.dims:
        raise SimulationError("fault_estimation_spread takes a batch of runs (a 'run' dimension)")
    per_run = fault_metrics_of_runs(ds["time"].values, fault_reference(ds).transpose("run", "time", ...).values,
                                    ds["f_hat"].transpose("run", "time", ...).values, fault_onsets(ds).values,
                                    settle, tolerance_fraction, hold, ds["agent"].values.tolist(), window_ends(ds))
    out: dict = {}
    for i, agent in enumerate(ds["agent"].values.tolist()):
        for k, fault in enumerate(ds["fault"].values.tolist()):
            cell = out.setdefault(agent, {}).setdefault(fault, {})
            for name, values in per_run.items():
                cell[name] = spread_statistics(values[:, i, k])
    return out


def spread_statistics(values: np.ndarray) -> dict:
    """Mean, sample standard deviation, minimum and maximum of a metric over runs (``values`` (R,)), and the
    number of runs where it has a value: ``{"mean", "std", "min", "max", "runs"}``.

    NaN values (no value in that run) are left out; the statistics are NaN without values, the standard
    deviation also with one.
    """
    found = np.asarray(values, dtype=float)
    found = found[np.isfinite(found)]
    return {"mean": float(found.mean()) if found.size else math.nan,
            "std": float(found.std(ddof=1)) if found.size > 1 else math.nan,
            "min": float(found.min()) if found.size else math.nan,
            "max": float(found.max()) if found.size else math.nan, "runs": int(found.size)}


def fault_reference(ds: xr.Dataset) -> xr.DataArray:
    """The fault f_hat is scored against: ``f_equivalent`` where the results hold it, else ``f``.

    The simulator records ``f_equivalent`` = f + F^+ B (u - u_cmd) when an
    actuator failure makes the applied input differ from the one the
    estimator is told and B lies in the range of F: the estimator then
    estimates that equivalent fault, and measuring it against f alone would
    score a correct estimate of an actuator failure as a large error. Where
    B reaches outside the range of F (the paper's model), no fault of F's
    equals the input error, the results hold no ``f_equivalent``, and f is
    the reference.
    """
    return ds["f_equivalent"] if "f_equivalent" in ds.data_vars else ds["f"]


def fault_metrics_of_arrays(t: np.ndarray, f: np.ndarray, f_hat: np.ndarray, onsets: np.ndarray, agents: list,
                            faults: list, settle: float = 5.0, tolerance_fraction: float = 0.05,
                            hold: float = 5.0, ends: np.ndarray | None = None) -> dict:
    """:func:`fault_estimation_metrics` of plain arrays of one run.

    ``t`` (T,) record times (s); ``f`` and ``f_hat`` (T, N, q) injected and
    estimated faults; ``onsets`` (N, q) earliest fault onset per agent and
    channel, or (N,) one for all the channels of an agent (s, inf: none);
    ``agents`` and ``faults`` the N and q labels; ``ends`` (N,) where
    each agent's window ends (s: its departure; inf or None: the run's end).
    """
    ends = None if ends is None else np.asarray(ends, dtype=float)[None]
    per_run = fault_metrics_of_runs(t, np.asarray(f)[None], np.asarray(f_hat)[None], onsets, settle,
                                    tolerance_fraction, hold, agents, ends)
    if len(faults) != (n_faults := per_run["rmse"].shape[2]):
        raise SimulationError(f"faults must be one label per fault channel of f ({n_faults}); got "
                              f"{len(faults)}: {faults!r:.80}")
    return {agent: {fault: {name: float(values[0, a, c]) for name, values in per_run.items()}
                    for c, fault in enumerate(faults)}
            for a, agent in enumerate(agents)}


def window_starts(onsets, settle: float = 5.0) -> np.ndarray:
    """Where each error window begins (s): onset + settle, or settle without a fault; the shape of ``onsets``."""
    onsets = np.asarray(onsets, dtype=float)
    return np.where(np.isfinite(onsets), onsets, 0.0) + settle


def time_major(values: np.ndarray) -> np.ndarray:
    """Per-run values (R, T, ...) as a C-contiguous (T, R, M) array, M the other axes flattened.

    No copy for trajectories stored time-major, as :meth:`Simulation.run` stores them.
    """
    n_runs, n_times = values.shape[:2]
    return np.ascontiguousarray(np.moveaxis(values, 1, 0)).reshape(n_times, n_runs, -1)


def finite_runs(values: np.ndarray) -> np.ndarray:
    """(R,) bool: which runs of ``values`` (R, T, ...) hold only finite numbers."""
    return _finite_runs(time_major(np.asarray(values, dtype=float)))


def fault_metrics_of_runs(t: np.ndarray, f: np.ndarray, f_hat: np.ndarray, onsets: np.ndarray, settle: float = 5.0,
                          tolerance_fraction: float = 0.05, hold: float = 5.0, agents: list | None = None,
                          ends: np.ndarray | None = None, *, known_finite: bool = False) -> dict[str, np.ndarray]:
    """The metrics of :func:`fault_estimation_metrics` for many runs at once, as arrays.

    ``t`` (T,) record times (s, finite, strictly increasing, T >= 1); ``f``
    and ``f_hat`` (R, T, N, q) injected and estimated faults of R runs (finite:
    a run that is not raises; callers that want to keep the others select them
    with :func:`finite_runs`); ``onsets`` (N, q) earliest fault onset per agent
    and channel (s, finite, or +inf: none), the same for every run, or (N,)
    one for all the channels of an agent; ``agents`` the N labels
    that errors name (default: the indices); ``ends`` (R, N) where each
    agent's window ends in each run (s: its departure, not NaN; +inf or None:
    the run's end), records at or after it left out. ``known_finite``: the
    caller kept only runs that :func:`finite_runs` passed, so that the check
    is not made twice (a pass over each array; a campaign batch's does it).
    Returns metric name -> (R, N, q) array, NaN for a channel whose window
    holds no record (its UAV left before it began, or it begins after the
    last record: :func:`late_windows`, warned of as a
    :class:`~wingwatch.timing.ShortRunWarning`). A run's values do not depend on the
    other runs, bit for bit: each sum runs over time in order, one (run, agent,
    fault) at a time.
    """
    _check_window_settings(settle, tolerance_fraction, hold)
    t = _record_times(t)
    f = _runs_array("f", f, t, ndim=4, known_finite=known_finite)
    f_hat = _runs_array("f_hat", f_hat, t, f.shape, known_finite=known_finite)
    n_runs, n_times, n_agents, n_faults = f.shape
    if agents is not None and len(agents) != n_agents:
        raise SimulationError(f"agents must be one label per agent of f ({n_agents}); got "
                              f"{len(agents)}: {agents!r:.80}")
    onsets = _channel_onsets(onsets, n_agents, n_faults, agents)
    reference = window_starts(onsets, 0.0)  # (N, q) where the convergence time counts from
    start = window_starts(onsets, settle)
    late = late_windows(onsets, settle, float(t[-1]), agents)
    if late:
        warnings.warn(late, ShortRunWarning, stacklevel=caller_stacklevel())
    last = _last_records(t, ends, n_runs, n_agents)  # (R, N) the last record of each window, -1: none
    count = np.maximum(last[..., None] + 1 - np.searchsorted(t, start)[None], 0)  # (R, N, q) records in it
    shape = (n_times, n_runs, n_agents, n_faults)
    total, total_abs, total_squares, largest, scale, fault_abs, tolerance, last_outside = _fault_error_sums(
        t, time_major(f).reshape(shape), time_major(f_hat).reshape(shape), start.reshape(-1),
        reference.reshape(-1), last, tolerance_fraction)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_abs = total_abs / count
        relative_abs = np.where(scale > 0, 100.0 * mean_abs / scale, math.nan)
        relative_mean = np.where(scale > 0, 100.0 * np.abs(total / count) / scale, math.nan)
        rmse, mean_error, fault_mean_abs = np.sqrt(total_squares / count), total / count, fault_abs / count
    last = last[..., None]  # (R, N, 1), against the (R, N, q) channels
    window_end = t[np.maximum(last, 0)]
    converged_at = np.where(last_outside < 0, reference, t[np.minimum(last_outside + 1, n_times - 1)])
    held = window_end - converged_at >= hold - 1e-9 * max(1.0, abs(float(t[-1])))  # (1e-9: the grid's rounding)
    ends_outside = last_outside >= last
    no_window = count == 0
    return {
        "window_start": np.broadcast_to(start[None], scale.shape).copy(),
        "rmse": rmse,
        "max_abs_error": np.where(no_window, math.nan, largest),
        "mean_abs_error": mean_abs,
        "mean_error": mean_error,
        "fault_scale": np.where(no_window, math.nan, scale),
        "fault_mean_abs": fault_mean_abs,
        "relative_mean_abs_error_pct": relative_abs,
        "relative_mean_error_pct": relative_mean,
        "convergence_tolerance": np.where(no_window, math.nan, tolerance),
        "convergence_time": np.where(held & ~ends_outside & ~no_window, elapsed_time(converged_at, reference),
                                     math.nan),
    }


def _channel_onsets(onsets, n_agents: int, n_faults: int, agents: list | None) -> np.ndarray:
    """``onsets`` as an (N, q) float array: given (N, q), or (N,) for every channel of an agent; checked.

    Raises SimulationError for another shape, and for NaN or -inf (naming the agent and channel).
    """
    onsets = np.asarray(onsets, dtype=float)
    if onsets.shape == (n_agents,):
        onsets = np.repeat(onsets[:, None], n_faults, axis=1)
    if onsets.shape != (n_agents, n_faults):
        raise SimulationError(f"onsets must have one value per agent and fault channel, shape ({n_agents}, "
                              f"{n_faults}), or one per agent, ({n_agents},); got {onsets.shape}")
    bad = np.argwhere(np.isnan(onsets) | (onsets == -np.inf))
    if bad.size:
        agent, channel = bad[0]
        raise SimulationError(f"fault onset of {_channel_name(agents, agent, channel, n_faults)} is "
                              f"{onsets[agent, channel]}; an onset is a finite time, or inf for no fault")
    return onsets


def _channel_name(agents: list | None, agent: int, channel: int, n_faults: int) -> str:
    """'agent F2' (its label, or its index without ``agents``), with ', fault channel 1,' when there are several."""
    name = f"agent {agent if agents is None else agents[agent]}"
    return f"{name}, fault channel {channel}," if n_faults > 1 else name


def late_windows(onsets, settle: float, last_record: float, agents: list | None = None,
                 settle_name: str = "settle") -> str | None:
    """Why some metrics are NaN: the channels whose window t >= onset + settle starts after ``last_record`` (s).

    ``onsets`` (N, q) per agent and fault channel, or (N,) one per agent (s,
    inf: no fault); ``agents`` the N labels to name them by; ``settle_name``
    how the caller's user sets settle (``metrics.settle`` in a campaign file). None when every
    window holds a record. A channel whose window begins after the run has
    no value to score, as a UAV that leaves before its window begins: its
    metrics are NaN and the others are computed.

    Examples
    --------
    >>> print(late_windows([[10.0], [28.0]], 5.0, 29.9, ["F1", "F2"]))  # doctest: +NORMALIZE_WHITESPACE
    the fault metrics' window of agent F2 starts at 33 s (its fault onset 28 s + settle 5 s), after the end of
    the run (last record 29.9 s): its metrics are NaN; lengthen the run, or lower settle
    """
    onsets = np.asarray(onsets, dtype=float)
    onsets = onsets[:, None] if onsets.ndim == 1 else onsets
    start = window_starts(onsets, settle)
    late = np.argwhere(start > last_record)
    if not late.size:
        return None
    agent, channel = late[0]
    onset = onsets[agent, channel]
    cause = (f"its fault onset {seconds(onset)} + {settle_name} {seconds(settle)}" if np.isfinite(onset)
             else f"{settle_name} = {seconds(settle)}")
    more = f" (and of {len(late) - 1} other channel{'s' if len(late) > 2 else ''})" if len(late) > 1 else ""
    return (f"the fault metrics' window of {_channel_name(agents, agent, channel, onsets.shape[1])} starts at "
            f"{seconds(float(start[agent, channel]))} ({cause}){more}, after the end of the run (last record "
            f"{seconds(float(last_record))}): {'their' if more else 'its'} metrics are NaN; lengthen the run, or "
            f"lower {settle_name}")


def _last_records(t: np.ndarray, ends: np.ndarray | None, n_runs: int, n_agents: int) -> np.ndarray:
    """(R, N) int: the index of each agent's last record before its window's end (``ends``, s; None: the run's)."""
    if ends is None:
        return np.full((n_runs, n_agents), t.size - 1, dtype=np.int64)
    ends = np.asarray(ends, dtype=float)
    if ends.shape != (n_runs, n_agents) or np.isnan(ends).any():
        raise SimulationError(f"window ends must be (runs, agents) = ({n_runs}, {n_agents}) times in s (inf: the "
                              f"run's end), not NaN; got shape {ends.shape}")
    return np.searchsorted(t, ends, side="left").astype(np.int64) - 1


def _check_window_settings(settle: float, tolerance_fraction: float, hold: float) -> None:
    """Refuse settings that would make the metrics meaningless, naming them."""
    for name, value in (("settle", settle), ("hold", hold)):
        if not (is_number(value) and value >= 0):
            raise SimulationError(f"{name} must be a finite number of seconds >= 0, got {value!r}")
    if not (is_number(tolerance_fraction) and 0 < tolerance_fraction < 1):
        raise SimulationError(f"tolerance_fraction must be in (0, 1), got {tolerance_fraction!r}")


def _record_times(t) -> np.ndarray:
    """The record times ``t`` as a float array (T,), refused unless non-empty, finite and strictly increasing."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise SimulationError(f"the record times must be a non-empty 1-D array; got shape {t.shape}")
    good = np.isfinite(t)
    good[1:] &= np.diff(t) > 0
    if not good.all():
        raise SimulationError(f"the record times must be finite and strictly increasing (at record "
                              f"{np.flatnonzero(~good)[0]}: {seconds(t[~good][0])})")
    return t


def _runs_array(name: str, values, t: np.ndarray, shape: tuple | None = None, ndim: int | None = None,
                known_finite: bool = False) -> np.ndarray:
    """``values`` as a float array (R, T, ...) checked against the record times ``t`` (T,), ``shape`` and ``ndim``.

    Raises SimulationError naming the variable for a wrong shape, and for NaN
    or infinite values the runs that hold them (when there are several runs;
    not looked for if ``known_finite``).
    """
    values = np.asarray(values, dtype=float)
    if (values.ndim < 2 or values.shape[1] != np.shape(t)[0] or (shape is not None and values.shape != shape)
            or (ndim is not None and values.ndim != ndim)):
        expected = (f"{tuple(shape)}" if shape is not None
                    else f"(runs, {np.shape(t)[0]}{', agent, fault' if ndim == 4 else ', ...'})")
        raise SimulationError(f"results variable {name} must have shape {expected}; got {values.shape}")
    bad = np.empty(0, dtype=int) if known_finite else np.flatnonzero(~finite_runs(values))
    if bad.size:
        runs = f" (run(s) {', '.join(map(str, bad[:10].tolist()))})" if values.shape[0] > 1 else ""
        raise SimulationError(non_finite_message(name) + runs)
    return values


@numba.njit(cache=True, nogil=True)
def _finite_runs(values):
    """(R,) bool: which runs of the (T, R, M) array hold only finite numbers."""
    finite = np.ones(values.shape[1], dtype=np.bool_)
    for k in range(values.shape[0]):
        for r in range(values.shape[1]):
            for m in range(values.shape[2]):
                if not np.isfinite(values[k, r, m]):
                    finite[r] = False
    return finite


@numba.njit(cache=True, nogil=True)
def _fault_error_sums(t, f, f_hat, start, reference, last, tolerance_fraction):
    """Sums and extremes of e_f = f - f_hat over each agent's window, and the last record outside the band.

    ``f``, ``f_hat`` (T, R, N, q), finite; ``start`` (N q,) window starts and
    ``reference`` (N q,) convergence origins of the channels (s, agent-major);
    ``last`` (R, N) the index of
    each window's last record. Returns (R, N, q) arrays: sum e, sum |e|,
    sum e^2, max |e|, max |f| and sum |f| over the window, the convergence band and
    the index of the last record from the origin to the window's last with
    |e| >= band (-1: none). Records outside the window enter the sums as
    exact zeros (e times 0), so that the inner loop has no branch.
    """
    n_times, n_runs, n_agents, n_faults = f.shape
    channels = n_agents * n_faults
    f, f_hat = f.reshape(n_times, n_runs, channels), f_hat.reshape(n_times, n_runs, channels)
    total, total_abs, total_squares = np.zeros((n_runs, channels)), np.zeros((n_runs, channels)), np.zeros(
        (n_runs, channels))
    largest, scale, fault_abs = np.zeros((n_runs, channels)), np.zeros((n_runs, channels)), np.zeros(
        (n_runs, channels))
    inside, after = np.zeros(channels), np.zeros(channels, dtype=np.bool_)
    for k in range(n_times):
        for j in range(channels):
            inside[j] = 1.0 if t[k] >= start[j] else 0.0
        for r in range(n_runs):
            for j in range(channels):
                weight = inside[j] if k <= last[r, j // n_faults] else 0.0
                e = (f[k, r, j] - f_hat[k, r, j]) * weight
                total[r, j] += e
                total_abs[r, j] += abs(e)
                total_squares[r, j] += e * e
                largest[r, j] = max(largest[r, j], abs(e))
                scale[r, j] = max(scale[r, j], abs(f[k, r, j]) * weight)
                fault_abs[r, j] += abs(f[k, r, j]) * weight
    tolerance = np.where(scale > 0, tolerance_fraction * scale, tolerance_fraction)
    last_outside = np.full((n_runs, channels), -1, dtype=np.int64)
    for k in range(n_times):
        for j in range(channels):
            after[j] = t[k] >= reference[j]
        for r in range(n_runs):
            for j in range(channels):
                outside = after[j] and k <= last[r, j // n_faults] and abs(f[k, r, j] - f_hat[k, r, j]) >= \
                    tolerance[r, j]
                last_outside[r, j] = k if outside else last_outside[r, j]
    shape = (n_runs, n_agents, n_faults)
    return (total.reshape(shape), total_abs.reshape(shape), total_squares.reshape(shape), largest.reshape(shape),
            scale.reshape(shape), fault_abs.reshape(shape), tolerance.reshape(shape), last_outside.reshape(shape))


def disturbance_ratio(without_wind: xr.Dataset, with_wind: xr.Dataset, floor_fraction: float = 0.05) -> dict:
    """How much larger the disturbance is with wind than without (paper Fig. 13: "up to 60.99").

    Returns three readings of "amplitude ratio":

    - ``peak_ratio``: the largest over the agents (and channels) of each one's
      max|d_with| / max|d_without| over the run, as Fig. 13's panel titles
      give it per UAV: the paper's "up to" is a maximum (UAVs without a
      disturbance without wind are left out);
    - ``pointwise_max_ratio``: max over time and agents of |d_with| / |d_without|,
      counting only instants where |d_without| exceeds ``floor_fraction`` of
      the run's peak over all agents (otherwise the ratio is unbounded near
      zero crossings);
    - ``envelope_ratio_max``: max over 1 s windows of the ratio of the windows'
      peak |d| with and without wind.
    """
    require_dataset(without_wind, "disturbance_ratio: without_wind")
    require_dataset(with_wind, "disturbance_ratio: with_wind")
    require_variables(without_wind, ("d",), "disturbance_ratio (without wind)")
    require_variables(with_wind, ("d",), "disturbance_ratio (with wind)")
    return disturbance_ratio_of_arrays(without_wind["time"].values, without_wind["d"].values, with_wind["d"].values,
                                       floor_fraction)


def disturbance_ratio_of_arrays(t: np.ndarray, d_without: np.ndarray, d_with: np.ndarray,
                                floor_fraction: float = 0.05) -> dict:
    """:func:`disturbance_ratio` of plain arrays: record times ``t`` (T,) s and the two d, (T, ...) each."""
    if np.shape(d_without) != np.shape(d_with):
        raise SimulationError(f"the two runs have different shapes {np.shape(d_without)} and {np.shape(d_with)}")
    per_run = disturbance_ratios_of_runs(t, np.asarray(d_without)[None], np.asarray(d_with)[None], floor_fraction)
    return {name: float(values[0]) for name, values in per_run.items()} | {"floor_fraction": floor_fraction}


def disturbance_ratios_of_runs(t: np.ndarray, d_without: np.ndarray, d_with: np.ndarray,
                               floor_fraction: float = 0.05, *, known_finite: bool = False) -> dict[str, np.ndarray]:
    """The readings of :func:`disturbance_ratio` for R runs at once: d (R, T, ...) each, finite; name -> (R,).

    NaN where a reading is undefined (no instant or window above the floor, or
    a zero peak without wind). ``known_finite`` as for :func:`fault_metrics_of_runs`.
    """
    if not (is_number(floor_fraction) and 0 <= floor_fraction < 1):
        raise SimulationError(f"floor_fraction must be a number in [0, 1) (a fraction of the run's peak |d| without "
                              f"wind), got {floor_fraction!r}")
    t = _record_times(t)
    d_without = _runs_array("d", d_without, t, known_finite=known_finite)
    d_with = _runs_array("d", d_with, t, d_without.shape, known_finite=known_finite)
    width = max(1, int(round(1.0 / float(t[1] - t[0])))) if t.size > 1 else 1
    lane_without, lane_with, pointwise, envelope = _disturbance_readings(time_major(d_without), time_major(d_with),
                                                                         floor_fraction, width)
    with np.errstate(divide="ignore", invalid="ignore"):
        lane_ratios = np.where(lane_without > 0, lane_with / lane_without, -np.inf)
    peak = lane_ratios.max(axis=1, initial=-np.inf)
    return {"peak_ratio": np.where(np.isfinite(peak), peak, math.nan),
            "pointwise_max_ratio": np.where(np.isfinite(pointwise), pointwise, math.nan),
            "envelope_ratio_max": np.where(np.isfinite(envelope), envelope, math.nan)}


@numba.njit(cache=True, nogil=True)
def _disturbance_readings(d_without, d_with, floor_fraction, width):
    """Per run of the (T, R, M) arrays: both peaks of |d| of each lane (UAV and channel; (R, M) each), and the
    largest pointwise and 1 s envelope ratios.

    Ratios count only where |d| without wind (or its window's peak) exceeds
    ``floor_fraction`` of that run's peak over the lanes; -inf where nothing
    does. Windows are ``width`` records; a last partial window is left out.
    """
    n_times, n_runs, n_channels = d_without.shape
    lane_without, lane_with = np.zeros((n_runs, n_channels)), np.zeros((n_runs, n_channels))
    for k in range(n_times):
        for r in range(n_runs):
            for m in range(n_channels):
                lane_without[r, m] = max(lane_without[r, m], abs(d_without[k, r, m]))
                lane_with[r, m] = max(lane_with[r, m], abs(d_with[k, r, m]))
    floor = np.zeros(n_runs)
    for r in range(n_runs):
        for m in range(n_channels):
            floor[r] = max(floor[r], floor_fraction * lane_without[r, m])
    pointwise, envelope = np.full(n_runs, -np.inf), np.full(n_runs, -np.inf)
    window_without, window_with = np.zeros((n_runs, n_channels)), np.zeros((n_runs, n_channels))
    windowed = (n_times // width) * width
    for k in range(n_times):
        for r in range(n_runs):
            for m in range(n_channels):
                calm, windy = abs(d_without[k, r, m]), abs(d_with[k, r, m])
                if calm > floor[r]:
                    pointwise[r] = max(pointwise[r], windy / calm)
                if k < windowed:
                    first = k % width == 0
                    window_without[r, m] = calm if first else max(window_without[r, m], calm)
                    window_with[r, m] = windy if first else max(window_with[r, m], windy)
                    if k % width == width - 1 and window_without[r, m] > floor[r]:
                        envelope[r] = max(envelope[r], window_with[r, m] / window_without[r, m])
    return lane_without, lane_with, pointwise, envelope
