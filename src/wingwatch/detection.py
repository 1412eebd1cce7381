"""Fault-detection metrics of a results Dataset: detection delays, missed detections, false alarms.

They read the events a health monitor records (``detection`` and
``isolation`` in the results' ``event_*`` variables), each UAV's earliest
fault onset over its channels (``fault_onset``; actuator failures set it
too) and the time it left the formation (``departure_time``). Per run and
UAV, with the onset t0 (inf: no fault) and only the detections while the UAV
is in the formation (before its ``departure_time``):

- ``detected``: a detection at or after t0; ``detection_delay``: the first
  such detection's time minus t0 (s, NaN when there is none);
- ``false_alarms``: the detections before t0 (every detection of a UAV
  without a fault), and ``first_false_alarm`` the first one's time (s, NaN:
  none);
- ``isolated``: an isolation event names the UAV at its first detection at
  or after t0 (the isolation named the UAV that was detected);
- ``faulty``: the UAV has a fault to detect: t0 before it left and no later
  than the monitor's last evaluation (the end of ``health_time``; for a
  monitor of one's own that records no health timeline, only ``detection``
  events, the end of the run).

Per run: ``faulty_agents``, ``missed_detections`` (faulty UAVs not
detected) and ``false_alarms`` (over the UAVs). See docs/metrics.md.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from wingwatch.errors import SimulationError
from wingwatch.results import agent_fault_onsets, window_ends

__all__ = ["detection_metrics", "detection_metrics_over_runs", "detection_metrics_of_events", "detection_rates",
           "DETECTION_METRICS", "FORMATION_DETECTION_METRICS", "RATE_METRICS"]

#: Per-run, per-UAV detection metrics, in the order reports list them.
DETECTION_METRICS = ("faulty", "detected", "detection_delay", "isolated", "false_alarms", "first_false_alarm")

#: Per-run counts over the formation's UAVs.
FORMATION_DETECTION_METRICS = ("faulty_agents", "missed_detections", "false_alarms")

#: The metrics of :func:`detection_rates`, those a campaign keeps per run (``[metrics] detection``).
RATE_METRICS = ("detection_delay", "missed_detection", "false_alarms", "first_false_alarm")

_EVENT_VARIABLES = ("event_time", "event_run", "event_agent", "event_kind")


def detection_metrics(ds: xr.Dataset) -> dict:
    """The detection metrics of a single-run Dataset (see module docstring), as plain Python values.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :meth:`Simulation.run` for one run, with a health monitor
        (``[health] enabled = true``, or a supervisor of one's own that emits
        ``detection`` events); of a batch, select one with ``ds.isel(run=k)``.

    Returns
    -------
    dict
        ``{"agents": {agent_label: {metric: value}}, "formation": {metric: count}}``: times and delays in s
        (NaN: none), ``faulty``, ``detected`` and ``isolated`` as bool, counts as int.

    Raises
    ------
    SimulationError
        ``ds`` has a ``run`` dimension, or holds neither a health timeline nor a detection event (no monitor ran).
    """
    if "run" in ds.dims:
        raise SimulationError("detection_metrics takes one run; select one with ds.isel(run=k), or use "
                              "detection_metrics_over_runs")
    values = detection_metrics_over_runs(ds).isel(run=0)
    agents = {agent: {name: _plain(values[name].sel(agent=agent)) for name in DETECTION_METRICS}
              for agent in values["agent"].values.tolist()}
    formation = {name: _plain(values[f"formation_{name}"]) for name in FORMATION_DETECTION_METRICS}
    return {"agents": agents, "formation": formation}


def _plain(value: xr.DataArray):
    """A 0-d metric as a Python bool, int or float."""
    return value.values.item()


def detection_metrics_over_runs(ds: xr.Dataset) -> xr.Dataset:
    """The detection metrics of every run of ``ds`` at once (see module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        Results with a ``run`` dimension, or of one run (its scalar ``run``
        coordinate, or none: then every event is taken to be of that run), with a
        health monitor (``[health] enabled = true``, or a supervisor of one's
        own that emits ``detection`` events).

    Returns
    -------
    xarray.Dataset
        :data:`DETECTION_METRICS` over (run, agent) and, over (run,), ``formation_<name>`` for each of
        :data:`FORMATION_DETECTION_METRICS`.

    Raises
    ------
    SimulationError
        Event variables missing; neither a health timeline (``health_time``) nor a detection event in
        ``ds``; a detection or isolation event naming no UAV of the results.
    """
    missing = [name for name in _EVENT_VARIABLES if name not in ds]
    if missing:
        raise SimulationError(f"results lack the event variable(s) {', '.join(missing)}")
    last_evaluation = _last_evaluation(ds)
    agents = ds["agent"].values.tolist()
    runs = _runs_of(ds)
    departures = window_ends(ds)
    ends = np.full((runs.size, len(agents)), math.inf) if departures is None else np.broadcast_to(
        departures, (runs.size, len(agents)))
    per_run = detection_metrics_of_events(
        ds["event_time"].values, ds["event_run"].values, ds["event_agent"].values.astype(str),
        ds["event_kind"].values.astype(str), runs, agents, agent_fault_onsets(ds).values, ends, last_evaluation)
    variables = {name: (("run", "agent"), per_run[name]) for name in DETECTION_METRICS}
    variables |= {f"formation_{name}": (("run",), per_run[f"formation_{name}"])
                  for name in FORMATION_DETECTION_METRICS}
    return xr.Dataset(variables, coords={"run": runs, "agent": agents})


def _last_evaluation(ds: xr.Dataset) -> float:
    """The monitor's last evaluation (s), after which a fault has nothing to detect.

    The end of the health timeline (``health_time``); for a monitor of
    one's own that records only ``detection`` events, the end of the run
    (``simulated_until`` of partial results, else ``duration``; inf when the
    results say neither). Results with neither a timeline nor a detection
    event are refused (SimulationError): no monitor ran, and every fault
    would count as missed.
    """
    if "health_time" in ds:
        times = ds["health_time"].values
        return float(times[-1]) if times.size else -math.inf
    if not np.any(ds["event_kind"].values.astype(str) == "detection"):
        raise SimulationError("the results hold no health timeline (health, health_time) and no detection event: "
                              "detection metrics score a health monitor's detection events; enable it with [health] "
                              "enabled = true in the scenario, or, for a monitor of your own, emit 'detection' events "
                              "(SupervisorView.emit) or give its events to detection_metrics_of_events")
    return float(ds.attrs.get("simulated_until", ds.attrs.get("duration", math.inf)))


def _runs_of(ds: xr.Dataset) -> np.ndarray:
    """The run indices of ``ds`` (R,): its ``run`` coordinate, or the one run its events are of."""
    if "run" in ds.coords:
        return np.atleast_1d(ds["run"].values).astype(np.int64)
    found = np.unique(ds["event_run"].values)
    if found.size > 1:
        raise SimulationError(f"the results have no run coordinate but hold events of runs {found.tolist()}: give "
                              "them a run dimension")
    return found.astype(np.int64) if found.size else np.zeros(1, dtype=np.int64)


def detection_metrics_of_events(times, event_runs, event_agents, kinds, runs, agents: list, onsets, ends,
                                last_evaluation: float) -> dict[str, np.ndarray]:
    """The detection metrics of R runs from an event table (see module docstring).

    Parameters
    ----------
    times, event_runs, event_agents, kinds : array_like
        The events (E,): time (s), run index, UAV label (or ``formation``), kind.
    runs : array_like of int
        The R run indices reported on.
    agents : list of str
        The N UAV labels.
    onsets : array_like
        (N,) each UAV's earliest fault onset (s, inf: no fault), the same in every run.
    ends : array_like
        (R, N) when each UAV left the formation in each run (s, inf: never).
    last_evaluation : float
        The health monitor's last evaluation (s): a fault starting later has nothing to detect.

    Returns
    -------
    dict
        :data:`DETECTION_METRICS` -> (R, N) arrays and ``formation_<name>`` -> (R,) arrays.
    """
    runs = np.asarray(runs, dtype=np.int64)
    onsets, ends = np.asarray(onsets, dtype=float), np.asarray(ends, dtype=float)
    row = {int(run): k for k, run in enumerate(runs)}
    column = {agent: i for i, agent in enumerate(agents)}
    detections = _events_of_kind("detection", times, event_runs, event_agents, kinds, row, column, ends)
    isolations = set(_events_of_kind("isolation", times, event_runs, event_agents, kinds, row, column, ends))
    shape = (runs.size, len(agents))
    delay, first_false = np.full(shape, math.nan), np.full(shape, math.nan)
    false_alarms, isolated = np.zeros(shape, dtype=np.int64), np.zeros(shape, dtype=bool)
    for t, r, i in detections:  # in time order: the first of each kind is met first
        if t < onsets[i]:
            false_alarms[r, i] += 1
            first_false[r, i] = t if false_alarms[r, i] == 1 else first_false[r, i]
        elif math.isnan(delay[r, i]):
            delay[r, i] = t - onsets[i]
            isolated[r, i] = (t, r, i) in isolations
    faulty = (onsets[None] < ends) & (onsets[None] <= last_evaluation)
    detected = ~np.isnan(delay)
    return {"faulty": faulty, "detected": detected, "detection_delay": delay, "isolated": isolated,
            "false_alarms": false_alarms, "first_false_alarm": first_false,
            "formation_faulty_agents": faulty.sum(axis=1),
            "formation_missed_detections": (faulty & ~detected).sum(axis=1),
            "formation_false_alarms": false_alarms.sum(axis=1)}


def _events_of_kind(kind: str, times, event_runs, event_agents, kinds, row: dict, column: dict, ends) -> list:
    """(time, run row, agent column) of the events of ``kind`` of the reported runs while their UAV was in the
    formation (before its end), in time order.

    Raises SimulationError for such an event naming no UAV of ``column``.
    """
    chosen = np.flatnonzero(np.asarray(kinds) == kind)
    found = []
    for e in chosen[np.argsort(np.asarray(times, dtype=float)[chosen], kind="stable")]:
        r = row.get(int(event_runs[e]))
        if r is None:
            continue
        agent = str(event_agents[e])
        if agent not in column:
            raise SimulationError(f"a {kind} event of run {int(event_runs[e])} at t = {float(times[e]):.6g} s names "
                                  f"{agent!r}, no UAV of the results ({', '.join(column)})")
        t, i = float(times[e]), column[agent]
        if t < ends[r, i]:
            found.append((t, r, i))
    return found


def detection_rates(metrics: xr.Dataset) -> dict[str, np.ndarray]:
    """Of :func:`detection_metrics_over_runs`, the :data:`RATE_METRICS` as floats (R, N) whose mean over runs is a
    rate, NaN where a run has no value.

    ``detection_delay`` and ``first_false_alarm`` (s) as they are (NaN: no detection, no false alarm): their
    mean is over the runs with one; ``missed_detection`` 1 for a missed detection, 0 for a detected fault, NaN
    for a UAV without a fault to detect: its mean is the fraction of missed detections; ``false_alarms`` the
    count: its mean is the false-alarm rate per run.
    """
    faulty, detected = metrics["faulty"].values, metrics["detected"].values
    return {"detection_delay": metrics["detection_delay"].values.astype(float),
            "missed_detection": np.where(faulty, (~detected).astype(float), math.nan),
            "false_alarms": metrics["false_alarms"].values.astype(float),
            "first_false_alarm": metrics["first_false_alarm"].values.astype(float)}
