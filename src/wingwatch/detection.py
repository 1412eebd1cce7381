"""Fault-detection metrics of a results Dataset: detection delays, missed detections, false alarms, isolation.

They read the events a health monitor records (``detection``, ``recovery``
and ``isolation`` in the results' ``event_*`` variables), each UAV's fault
onsets per channel (``fault_onset``; actuator failures set them too) and the
time it left the formation (``departure_time``). Per run and UAV, with t0 its
earliest onset (inf: no fault) and only the events while the UAV is in the
formation (before its ``departure_time``):

- ``detected``: a detection at or after t0, or the alarm of an earlier one
  still in force at t0 (no ``recovery`` at or before t0); ``detection_delay``:
  the first such detection's time minus t0, 0 for an alarm in force (s, NaN
  when there is none); ``crosstalk_hold``: how much of that delay the
  crosstalk rule held the detection back, from the evaluation at which the
  detection test alone (J > J_th at ``confirm`` consecutive evaluations)
  would have confirmed it, or t0 if later, to the detection (s, as its
  event's detail says it; 0: not held, NaN: no detection);
- ``false_alarms``: the detections before t0 (every detection of a UAV
  without a fault), and ``first_false_alarm`` the first one's time (s, NaN:
  none); an alarm in force at t0 is a false alarm and the fault's detection;
- ``isolated``: the isolation events of that first detection name exactly
  the fault channels whose onset has come by its time (by t0 for an alarm
  in force); ``wrong_isolations``: the fault's detections whose isolation
  names a channel without a fault by then;
- ``faulty``: the UAV has a fault to detect: t0 before it left and no later
  than the monitor's last evaluation (the end of ``health_time``; for a
  monitor of one's own that records no health timeline, only ``detection``
  events, the end of the run).

Per run: ``faulty_agents``, ``missed_detections`` (faulty UAVs not
detected), ``false_alarms`` and ``wrong_isolations`` (over the UAVs). See
docs/metrics.md.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from wingwatch.errors import SimulationError
from wingwatch.events import crosstalk_hold, isolated_channel
from wingwatch.metrics import spread_statistics
from wingwatch.results import fault_onsets, formation_view, window_ends
from wingwatch.timing import elapsed_time

__all__ = ["detection_metrics", "detection_spread", "detection_metrics_over_runs", "detection_metrics_of_events",
           "detection_rates",
           "DETECTION_METRICS", "FORMATION_DETECTION_METRICS", "RATE_METRICS"]

#: Per-run, per-UAV detection metrics, in the order reports list them.
DETECTION_METRICS = ("faulty", "detected", "detection_delay", "crosstalk_hold", "isolated", "wrong_isolations",
                     "false_alarms", "first_false_alarm")

#: Per-run counts over the formation's UAVs.
FORMATION_DETECTION_METRICS = ("faulty_agents", "missed_detections", "false_alarms", "wrong_isolations")

#: The metrics of :func:`detection_rates`, those a campaign keeps per run (``[metrics] detection``).
RATE_METRICS = ("detection_delay", "crosstalk_hold", "missed_detection", "false_alarms", "first_false_alarm",
                "isolated", "wrong_isolations")

_EVENT_VARIABLES = ("event_time", "event_run", "event_agent", "event_kind", "event_detail")
_TEXT_VARIABLES = ("event_agent", "event_kind", "event_detail")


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
    return _plain_runs(detection_metrics_over_runs(ds))[0]


def detection_spread(ds: xr.Dataset) -> dict:
    """The detection metrics of every run of a batch, and their rates over the runs, as plain Python values.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with a ``run`` dimension (or of one run), with a health monitor.

    Returns
    -------
    dict
        ``{"runs": [{"run": index, "agents": ..., "formation": ...}], "rates": {"agents": {agent: {metric:
        statistics}}, "formation": {metric: statistics}}}``: each run as :func:`detection_metrics` gives it, and
        for each UAV the :data:`RATE_METRICS` (:func:`detection_rates`), for the formation its counts, as
        :func:`~wingwatch.metrics.spread_statistics` over the runs (the mean of ``missed_detection`` is the
        fraction of runs with a missed detection, that of ``false_alarms`` the false alarms per run).
    """
    metrics = detection_metrics_over_runs(ds)
    rates = detection_rates(metrics)
    runs = [{"run": run, **values} for run, values in zip(metrics["run"].values.tolist(), _plain_runs(metrics))]
    agents = {agent: {name: spread_statistics(rates[name][:, i]) for name in RATE_METRICS}
              for i, agent in enumerate(metrics["agent"].values.tolist())}
    formation = {name: spread_statistics(metrics[f"formation_{name}"].values) for name in FORMATION_DETECTION_METRICS}
    return {"runs": runs, "rates": {"agents": agents, "formation": formation}}


def _plain_runs(metrics: xr.Dataset) -> list[dict]:
    """Each run of :func:`detection_metrics_over_runs` as ``{"agents": {agent: {metric: value}}, "formation":
    {metric: count}}`` of Python bools, ints and floats."""
    agents = metrics["agent"].values.tolist()
    columns = {name: metrics[name].transpose("run", "agent").values.tolist() for name in DETECTION_METRICS}
    counts = {name: metrics[f"formation_{name}"].values.tolist() for name in FORMATION_DETECTION_METRICS}
    return [{"agents": {agent: {name: columns[name][r][i] for name in DETECTION_METRICS}
                        for i, agent in enumerate(agents)},
             "formation": {name: counts[name][r] for name in FORMATION_DETECTION_METRICS}}
            for r in range(metrics.sizes["run"])]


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
        :data:`FORMATION_DETECTION_METRICS`; of every UAV, also in results whose trajectories are of some
        (``[simulation] record_agents``: :func:`~wingwatch.results.formation_view`).

    Raises
    ------
    SimulationError
        Event variables missing; neither a health timeline (``health_time``) nor a detection event in
        ``ds``; a detection, recovery or isolation event naming no UAV of the results.
    """
    ds = formation_view(ds)  # the monitor judged every UAV, whichever were recorded ([simulation] record_agents)
    missing = [name for name in _EVENT_VARIABLES if name not in ds]
    if missing:
        raise SimulationError(f"results lack the event variable(s) {', '.join(missing)}")
    last_evaluation = _last_evaluation(ds)
    agents = ds["agent"].values.tolist()
    runs = _runs_of(ds)
    departures = window_ends(ds)
    ends = np.full((runs.size, len(agents)), math.inf) if departures is None else np.broadcast_to(
        departures, (runs.size, len(agents)))
    onsets = fault_onsets(ds)
    per_run = detection_metrics_of_events(
        *(ds[name].values.astype(str) if name in _TEXT_VARIABLES else ds[name].values for name in _EVENT_VARIABLES),
        runs, agents, onsets["fault"].values.tolist(), onsets.values, ends, last_evaluation)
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


def detection_metrics_of_events(times, event_runs, event_agents, kinds, details, runs, agents: list, faults: list,
                                onsets, ends, last_evaluation: float) -> dict[str, np.ndarray]:
    """The detection metrics of R runs from an event table (see module docstring).

    Parameters
    ----------
    times, event_runs, event_agents, kinds, details : array_like
        The events (E,): time (s), run index, UAV label (or ``formation``), kind, detail.
    runs : array_like of int
        The R run indices reported on.
    agents, faults : list of str
        The N UAV labels and the q fault channel names (an isolation event's detail names one of them).
    onsets : array_like
        (N, q) each UAV's fault onset per channel (s, inf: no fault on it), the same in every run.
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
    onsets, ends = np.asarray(onsets, dtype=float).reshape(len(agents), len(faults)), np.asarray(ends, dtype=float)
    first_onsets = onsets.min(axis=1, initial=math.inf)
    row = {int(run): k for k, run in enumerate(runs)}
    column = {agent: i for i, agent in enumerate(agents)}
    table = (times, event_runs, event_agents, kinds)
    detections = _events_of_kind("detection", *table, row, column, ends, with_index=True)
    alarms = _alarms_by_uav([event[:3] for event in detections], _events_of_kind("recovery", *table, row, column, ends))
    holds = _holds(detections, details)
    named = _isolations(_events_of_kind("isolation", *table, row, column, ends, with_index=True), details, faults)
    shape = (runs.size, len(agents))
    faulty = (first_onsets[None] < ends) & (first_onsets[None] <= last_evaluation)
    per_uav = {name: np.zeros(shape, dtype=dtype) for name, dtype in (("false_alarms", np.int64), (
        "isolated", bool), ("wrong_isolations", np.int64))}
    per_uav |= {name: np.full(shape, math.nan) for name in ("detection_delay", "crosstalk_hold", "first_false_alarm")}
    for (r, i), sequence in alarms.items():
        scores = _scored_alarms(sequence, first_onsets[i], bool(faulty[r, i]), onsets[i], named.get((r, i), {}),
                                holds.get((r, i), {}))
        for name, value in scores.items():
            per_uav[name][r, i] = value
    detected = ~np.isnan(per_uav["detection_delay"])
    return {"faulty": faulty, "detected": detected, **per_uav,
            "formation_faulty_agents": faulty.sum(axis=1),
            "formation_missed_detections": (faulty & ~detected).sum(axis=1),
            "formation_false_alarms": per_uav["false_alarms"].sum(axis=1),
            "formation_wrong_isolations": per_uav["wrong_isolations"].sum(axis=1)}


def _alarms_by_uav(detections: list, recoveries: list) -> dict[tuple[int, int], list[tuple[float, bool]]]:
    """(run row, agent column) -> its (time, raised) alarm transitions in time order: a detection raises an alarm
    (True), a recovery ends it (False)."""
    found: dict[tuple[int, int], list[tuple[float, bool]]] = {}
    for raised, events in ((True, detections), (False, recoveries)):
        for t, r, i in events:
            found.setdefault((r, i), []).append((t, raised))
    for sequence in found.values():
        sequence.sort(key=lambda item: item[0])  # stable: a UAV cannot detect and recover at one instant
    return found


def _holds(detections: list, details) -> dict[tuple[int, int], dict[float, float]]:
    """(run row, agent column) -> {detection time: how long (s) the crosstalk rule held it back}, read from the
    details of the ``detections`` (time, run row, agent column, event index)
    (:func:`~wingwatch.events.crosstalk_hold`)."""
    found: dict[tuple[int, int], dict[float, float]] = {}
    for t, r, i, e in detections:
        found.setdefault((r, i), {})[t] = crosstalk_hold(str(details[e]))
    return found


def _isolations(isolations: list, details, faults: list) -> dict[tuple[int, int], dict[float, set[int]]]:
    """(run row, agent column) -> {detection time: the fault channels (indices) its isolation events name}.

    An isolation event whose detail names no channel of ``faults`` names none.
    """
    position = {fault: k for k, fault in enumerate(faults)}
    found: dict[tuple[int, int], dict[float, set[int]]] = {}
    for t, r, i, e in isolations:
        channel = position.get(isolated_channel(str(details[e])))
        channels = found.setdefault((r, i), {}).setdefault(t, set())
        if channel is not None:
            channels.add(channel)
    return found


def _scored_alarms(sequence: list[tuple[float, bool]], first_onset: float, faulty: bool, onsets: np.ndarray,
                   named: dict[float, set[int]], holds: dict[float, float]) -> dict[str, float]:
    """The metrics of one UAV of one run from its alarm transitions ``sequence`` (time s, raised), in time order.

    Detections before ``first_onset`` are false alarms. The fault's detections are those at or after it and,
    when the UAV is ``faulty``, the false alarm still in force at the onset (no recovery at or before it), at
    delay 0. Each is judged at its time (the alarm in force, at the onset): its isolation is right when the
    channels it names (``named``) are those whose onset (``onsets``, (q,)) has come, and wrong when it names
    another. Of the delay of the first, the crosstalk hold (``holds``: by detection time) is the part after
    the onset: none for the alarm in force.
    """
    false_alarms = [t for t, raised in sequence if raised and t < first_onset]
    in_force = None  # the detection whose alarm stands at the onset
    for t, raised in sequence:
        if t < first_onset or (t == first_onset and not raised):
            in_force = t if raised else None
    judged = ([(in_force, first_onset)] if in_force is not None and faulty else []) + [
        (t, t) for t, raised in sequence if raised and t >= first_onset]
    verdicts = [_isolation_verdict(named.get(t, set()), set(np.flatnonzero(onsets <= at).tolist()))
                for t, at in judged]
    delay = float(elapsed_time(judged[0][1], first_onset)) if judged else math.nan
    hold = min(holds.get(judged[0][0], 0.0), delay) if judged and judged[0][0] >= first_onset else 0.0
    return {"false_alarms": len(false_alarms), "first_false_alarm": false_alarms[0] if false_alarms else math.nan,
            "detection_delay": delay, "crosstalk_hold": hold if judged else math.nan,
            "isolated": bool(verdicts) and verdicts[0] == "right",
            "wrong_isolations": sum(verdict == "wrong" for verdict in verdicts)}


def _isolation_verdict(named: set[int], started: set[int]) -> str:
    """"right" when the channels ``named`` are those ``started``, "wrong" when one named has no fault, else
    "partial" (a channel with a fault left out, or none named)."""
    if named - started:
        return "wrong"
    return "right" if named and named == started else "partial"


def _events_of_kind(kind: str, times, event_runs, event_agents, kinds, row: dict, column: dict, ends,
                    with_index: bool = False) -> list:
    """(time, run row, agent column) of the events of ``kind`` of the reported runs while their UAV was in the
    formation (before its end), in time order; with the event's position in the table last if ``with_index``.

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
            found.append((t, r, i, int(e)) if with_index else (t, r, i))
    return found


def detection_rates(metrics: xr.Dataset) -> dict[str, np.ndarray]:
    """Of :func:`detection_metrics_over_runs`, the :data:`RATE_METRICS` as floats (R, N) whose mean over runs is a
    rate, NaN where a run has no value.

    ``detection_delay``, ``crosstalk_hold`` and ``first_false_alarm`` (s) as they are (NaN: no detection, no
    false alarm): their mean is over the runs with one; ``missed_detection`` 1 for a missed detection, 0 for a
    detected fault, NaN for a UAV without a fault to detect: its mean is the fraction of missed detections;
    ``false_alarms`` and ``wrong_isolations`` the counts: their mean is the rate per run; ``isolated`` 1 for a
    detection that named the right fault channels, 0 for one that did not, NaN without a detection: its mean is
    the fraction of detections isolated.
    """
    faulty, detected = metrics["faulty"].values, metrics["detected"].values
    return {"detection_delay": metrics["detection_delay"].values.astype(float),
            "crosstalk_hold": metrics["crosstalk_hold"].values.astype(float),
            "missed_detection": np.where(faulty, (~detected).astype(float), math.nan),
            "false_alarms": metrics["false_alarms"].values.astype(float),
            "first_false_alarm": metrics["first_false_alarm"].values.astype(float),
            "isolated": np.where(detected, metrics["isolated"].values.astype(float), math.nan),
            "wrong_isolations": metrics["wrong_isolations"].values.astype(float)}
