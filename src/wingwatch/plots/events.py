"""The events a figure marks, read from the results: the rows of the simulator's event table and the entries of
the ``events`` attribute, each UAV's fault onsets and departure, and one label for the events of one instant.

What is marked, when and with which text, for one run or for what all the runs of a band share (and, for its
caption, what they do not); apart from how the marks are drawn (:mod:`wingwatch.plots.marks`), which reads
them from here.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import xarray as xr

from wingwatch.errors import ScenarioError
from wingwatch.events import FORMATION_AGENT, FORMATION_EVENT_KINDS, collided_with
from wingwatch.plots.data import selected_run, time_values
from wingwatch.results import fault_onsets, recorded_agents_view

__all__ = ["event_times", "event_label", "LABEL_AGENTS", "MARKED_EVENTS", "FORMATION_EVENTS", "OWN_PANEL_EVENTS",
           "event_table", "marked_events",
           "EventMark", "band_events_note", "case_marks", "departure_times", "fault_onset_times", "figure_marks"]


def event_times(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str]]:
    """Formation-wide event times (s) and labels from ``attrs["events"]`` and the event table.

    The event table is the simulator's (``event_time``, ``event_kind``,
    ``event_agent``, ``event_run``); fault onsets and routine gain checks are
    left out (fault onsets are per agent and come from ``fault_onset``).
    ``run`` selects one run's events (default: the selected run of a batch,
    else, for a whole batch, the events common to all its runs, else the
    one run whose events the table holds: :func:`event_table`).
    An attribute that was turned into text by a netCDF round trip (as
    :func:`wingwatch.results.write_results` does with lists) is read back.
    Events of the whole formation (:data:`FORMATION_EVENTS`) are labelled
    with their kind, the others with their agent and kind; the events of
    one instant share a label (:func:`event_label`).

    Examples
    --------
    >>> ds = xr.Dataset(attrs={"events": [12.5, (30.0, "link F1-F2 lost")]})
    >>> event_times(ds)
    [(12.5, ''), (30.0, 'link F1-F2 lost')]
    >>> event_times(xr.Dataset(attrs={"events": "[12.5, (30.0, 'link F1-F2 lost')]"})) == event_times(ds)
    True
    """
    merged: dict[float, list[tuple[str | None, str]]] = {}
    for time, agent, text in marked_events(ds, run):
        merged.setdefault(time, []).append((agent, text))
    return [(t, event_label(events)) for t, events in merged.items()]


def event_label(events: Iterable[tuple[str | None, str]]) -> str:
    """One label for the (agent, what) events of one instant, as every figure module writes it.

    The agent is written once when it is the same for all ("F2 link loss,
    departure"), else before each kind, and once for the agents with the
    same kind ("F1, F3 fault, F2 link loss"; of more than :data:`LABEL_AGENTS`
    agents, the first and how many more); an event of no agent (None,
    the whole formation) is its text alone. Events without text are left out.

    Parameters
    ----------
    events : iterable of (str or None, str)
        Agent label (or None) and what happened; the kinds are written in
        the order they first appear, each with its agents.

    Examples
    --------
    >>> event_label([("F2", "link loss"), ("F2", "departure")])
    'F2 link loss, departure'
    >>> event_label([("F1", "fault"), ("F3", "fault"), ("F2", "link loss"), (None, "redesign")])
    'F1, F3 fault, F2 link loss, redesign'
    >>> event_label([(f"F{k}", "departure") for k in range(1, 19)] + [("F40", "collision")])
    'F1, F2, F3 and 15 more departure, F40 collision'
    """
    events = list(dict.fromkeys((agent or None, text) for agent, text in events if text))
    agents = {agent for agent, _ in events}
    if len(agents) == 1 and None not in agents:
        return f"{events[0][0]} {', '.join(text for _, text in events)}"
    by_text: dict[str, list[str]] = {}
    for agent, text in events:
        by_text.setdefault(text, []).extend([agent] if agent else [])
    return ", ".join(f"{_some_agents(names)} {text}" if names else text for text, names in by_text.items())


#: Most agents an event label names for one kind of event ("F1, F2, F3 and 15 more departure").
LABEL_AGENTS = 4


def _some_agents(names: Sequence[str]) -> str:
    """``names`` joined, or the first of more than :data:`LABEL_AGENTS` and how many more: 18 UAVs that left at
    one instant made a label wider than the figure."""
    if len(names) <= LABEL_AGENTS:
        return ", ".join(names)
    return f"{', '.join(names[:LABEL_AGENTS - 1])} and {len(names) - LABEL_AGENTS + 1} more"


#: Event kinds drawn as vertical lines (fault onsets have their own per-agent marks;
#: isolation, reconfiguration and routine gain checks coincide with the events listed).
MARKED_EVENTS = frozenset({"link_loss", "link_restored", "departure", "collision", "detection", "redesign",
                           "gains_uncertified"})

#: Event kinds of the whole formation (``event_agent`` FORMATION_AGENT; earlier files put them under the leader,
#: which :func:`wingwatch.results.load_results` mends).
FORMATION_EVENTS = FORMATION_EVENT_KINDS

#: Event kinds that concern only their own UAV's estimate, drawn on its panel alone; the
#: others change the communication graph, hence every UAV's estimate, and are drawn on every panel.
OWN_PANEL_EVENTS = frozenset({"detection", "collision"})


@dataclass(frozen=True)
class EventMark:
    """One instant marked on a time axis: a fault onset, a detection or another event."""

    time: float
    kind: str  # a key of MARK_STYLE
    text: str  # what happened ('' for an unlabelled mark)
    agent: str | None = None  # the UAV it concerns; None for the whole formation
    own_panel: bool = False  # drawn only on the panel (or row) of its agent
    joins: bool = True  # its label joins the other labels at the same instant
    partner: str | None = None  # the other UAV of a collision, recorded as two rows: one for each UAV

    @property
    def label(self) -> str:
        return f"{self.agent} {self.text}" if self.agent and self.text else self.text


def event_table(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str, str]]:
    """(time s, kind, agent) of the rows of the simulator's event table for one run, in order.

    The run is ``run`` (a run number, as in ``event_run``), else the selected
    one (:func:`selected_run`); for a whole batch (a ``run`` dimension, drawn
    as a band), the rows that all its runs share (same time, kind and agent);
    else the table's first run (a single run's results).

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``event_time``, ``event_kind``, ``event_agent`` and
        optionally ``event_run``; none without them.
    run : int, optional
        Run number.

    Examples
    --------
    >>> table = {"event_time": ("event", [5.0, 5.0, 9.0]), "event_kind": ("event", ["link_loss"] * 3),
    ...          "event_agent": ("event", ["F2", "F2", "F3"]), "event_run": ("event", [0, 1, 1])}
    >>> event_table(xr.Dataset(table, coords={"run": [0, 1]}))
    [(5.0, 'link_loss', 'F2')]
    """
    return [row[:3] for row in _run_rows(ds, run)]


def _run_rows(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str, str, str]]:
    """(time s, kind, agent, detail) of the rows of the run :func:`event_table` chooses; of a whole batch, the rows
    all its runs share, each with its first run's detail."""
    rows = _table_rows(ds)
    if not rows:
        return []
    chosen = next((r for r in (run, selected_run(ds)) if r is not None), None)
    if chosen is None and "run" in ds.dims:
        return _common_rows(rows, [int(r) for r in ds["run"].values])
    if chosen is None:
        held = sorted({row[3] for row in rows})
        if len(held) > 1:  # a run taken from a batch without its run coordinate (isel(run=k, drop=True))
            raise ScenarioError(f"the results hold the events of runs {', '.join(map(str, held))} but no run "
                                "is selected: take a run with ds.isel(run=k), which keeps its run number, or pass "
                                "the run's position to the figure")
        chosen = held[0]
    return [(t, kind, agent, detail) for t, kind, agent, r, detail in rows if r == chosen]


def _table_rows(ds: xr.Dataset) -> list[tuple[float, str, str, int, str]]:
    """(time s, kind, agent, run number, detail) of every row of the event table ("" details without
    ``event_detail``)."""
    if "event_time" not in ds.variables or not ds["event_time"].size:
        return []
    kinds = ds["event_kind"].values.astype(str).tolist()
    runs = ds["event_run"].values if "event_run" in ds.variables else np.zeros(len(kinds), dtype=int)
    details = ds["event_detail"].values.astype(str).tolist() if "event_detail" in ds.variables else [""] * len(kinds)
    return [(float(t), kind, agent, int(r), detail) for t, kind, agent, r, detail in
            zip(ds["event_time"].values, kinds, ds["event_agent"].values.astype(str).tolist(), runs, details)]


def _common_rows(rows: Sequence[tuple[float, str, str, int, str]], runs: Sequence[int]
                 ) -> list[tuple[float, str, str, str]]:
    """The (time, kind, agent) rows that every run of ``runs`` has, in the order of the first run's, each once and
    with the first run's detail: (time, kind, agent, detail)."""
    per_run = [[row for row in rows if row[3] == r] for r in runs]
    if not per_run:
        return []
    shared = set.intersection(*({row[:3] for row in found} for found in per_run))
    first: dict[tuple, tuple[float, str, str, str]] = {}
    for t, kind, agent, _, detail in per_run[0]:
        first.setdefault((t, kind, agent), (t, kind, agent, detail))
    return [row for key, row in first.items() if key in shared]


def band_events_note(batch: xr.Dataset) -> str:
    """For a band over the runs of ``batch``: the marked events inside its time span that not every run shares.

    "" when the runs agree. Else, e.g. "not marked, as not shared by every
    run: F1 detection (at 2 different times, 10.3-10.6 s), F2 departure at
    60 s (in 1 of 3 runs)":
    what is left out, not which runs differ (when one run lacks an event, every
    other run differs from the shared set).
    """
    start, end = time_values(batch)[[0, -1]]
    rows = [row for row in _table_rows(batch) if row[1] in MARKED_EVENTS and start <= row[0] <= end]
    runs = [int(r) for r in batch["run"].values]
    common = {row[:3] for row in _common_rows(rows, runs)}
    left_out: dict[tuple[str, str], list[tuple[float, int]]] = {}
    for t, kind, agent, run, _ in rows:
        if (t, kind, agent) not in common:
            left_out.setdefault((agent, kind), []).append((t, run))
    items = []
    for (agent, kind), found in left_out.items():
        having, times = {run for _, run in found}, sorted({t for t, _ in found})
        what = " ".join(filter(None, ("" if agent == FORMATION_AGENT else agent, kind.replace("_", " "))))
        when = f" at {times[0]:g} s" if len(times) == 1 else ""
        share = f"in {len(having)} of {len(runs)} runs" if len(having) < len(runs) else ""
        spread = f"at {len(times)} different times, {times[0]:g}-{times[-1]:g} s" if len(times) > 1 else ""
        items.append(f"{what}{when} ({', '.join(filter(None, (share, spread)))})")
    if not items:
        return ""
    shown = items if len(items) <= 4 else [*items[:3], f"{len(items) - 3} more"]
    return f"not marked, as not shared by every run: {', '.join(shown)}"


def marked_events(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str | None, str]]:
    """(time s, agent, what) of the events the figures mark, for one run (:func:`event_table`), in order.

    The entries of ``attrs["events"]`` (no agent) and the rows of the event
    table of a kind in :data:`MARKED_EVENTS` (no agent for one of the whole
    formation, :data:`FORMATION_EVENTS`), with a finite time.

    Parameters
    ----------
    ds : xarray.Dataset
        Results.
    run : int, optional
        Run number.
    """
    return [(mark.time, mark.agent, mark.text) for mark in _event_rows(ds, run)]


def _event_rows(ds: xr.Dataset, run: int | None = None) -> list[EventMark]:
    """The events of ``attrs["events"]`` and of the event table's kinds in MARKED_EVENTS, for one run, in order."""
    found = [EventMark(time, "event", text)
             for time, text in map(_parse_event, _attribute_events(ds.attrs.get("events", [])))]
    found += [EventMark(t, "detection" if kind == "detection" else "event", kind.replace("_", " "),
                        None if kind in FORMATION_EVENTS or agent == FORMATION_AGENT else agent,
                        kind in OWN_PANEL_EVENTS, partner=collided_with(detail) if kind == "collision" else None)
              for t, kind, agent, detail in _run_rows(ds, run) if kind in MARKED_EVENTS]
    return [mark for mark in found if math.isfinite(mark.time)]


def _attribute_events(raw) -> list:
    """The entries of an ``events`` attribute: a sequence, one entry, or their text form."""
    if isinstance(raw, str):
        try:
            raw = ast.literal_eval(raw)
        except (ValueError, SyntaxError):  # numpy's text form, "[ 5.  12.5]"
            raw = raw.strip("[]").replace(",", " ").split()
    if isinstance(raw, (tuple, list)) and len(raw) == 2 and isinstance(raw[1], str):
        return [raw]
    if isinstance(raw, (Mapping, str)) or not isinstance(raw, (tuple, list, np.ndarray)):
        return [raw]
    return list(np.ravel(raw)) if isinstance(raw, np.ndarray) else list(raw)


def _parse_event(item) -> tuple[float, str]:
    try:
        if isinstance(item, Mapping):
            return float(item["time"]), str(item.get("label", ""))
        if isinstance(item, (tuple, list, np.ndarray)) and len(item) == 2:
            return float(item[0]), str(item[1])
        return float(item), ""
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(f"events entry {item!r} is not a time, (time, label) or {{'time', 'label'}}") from exc


def figure_marks(ds: xr.Dataset, agents: Sequence[str], span: tuple[float, float] | None = None,
                 channel: str | None = None) -> list[EventMark]:
    """Fault onsets of ``agents`` (on fault channel ``channel`` only, when given) and the events of ``ds``, inside
    ``span`` (s; default the records' time span)."""
    marks = [EventMark(onset, "fault onset", "", agent, own_panel=True) for agent in agents
             for onset in fault_onset_times(ds, agent, channel)]
    marks += _event_rows(ds)
    start, end = time_values(ds)[[0, -1]] if span is None else span
    return [mark for mark in marks if start <= mark.time <= end]


def fault_onset_times(ds: xr.Dataset, agent: str, channel: str | None = None) -> list[float]:
    """The distinct fault onsets of ``agent`` in ``ds`` (s, sorted; none without ``fault_onset``): those of fault
    channel ``channel`` (a label) when given, else of any of its channels.

    Results of older versions hold one onset per agent, the earliest of its channels: it serves every channel
    (:func:`wingwatch.results.fault_onsets`).
    """
    if "fault_onset" not in ds.variables:
        return []
    ds = recorded_agents_view(ds)  # of the UAVs whose trajectories are drawn ([simulation] record_agents)
    onset = (fault_onsets(ds) if "fault" in ds.dims else ds["fault_onset"]).sel(agent=agent)
    if channel is not None and "fault" in onset.dims:
        onset = onset.sel(fault=channel)
    return sorted({float(value) for value in np.ravel(onset.values) if math.isfinite(value)})


def case_marks(cases: Sequence[tuple[str, xr.Dataset, str]], agent: str, channel: str | None = None
               ) -> list[EventMark]:
    """The marks of ``agent`` (its onsets on fault channel ``channel``, when given) in every case; a mark found in
    only some cases names them, e.g. "(without wind)".

    For bands (batches) a case's marks are those all its runs share, so a
    mark of one case only reads "(every run without wind)": the other case's
    runs may have it at other times.
    """
    found: dict[EventMark, list[str]] = {}
    for role, ds, _ in cases:
        for mark in figure_marks(ds, [agent], channel=channel):
            found.setdefault(mark, []).append(role)
    every = "every run " if any("run" in ds.dims for _, ds, _ in cases) else ""
    return [mark if len(roles) == len(cases) else
            replace(mark, text=f"{mark.text or mark.kind} ({every}{', '.join(roles)})")
            for mark, roles in found.items()]


def departure_times(ds: xr.Dataset) -> dict[str, float]:
    """When each UAV left the formation (s), for those that did.

    For a batch (a band), only the UAVs that left in every run, from the
    time the last of them left: a band marks what all its runs share, and
    the band note names a departure that some runs lack.
    """
    if "departure_time" not in ds.variables:
        return {}
    ds = recorded_agents_view(ds)  # of the UAVs whose trajectories are drawn ([simulation] record_agents)
    times = ds["departure_time"]
    if "run" in times.dims:
        times = times.max("run")
    return {str(agent): float(t) for agent, t in zip(ds["agent"].values, times.values) if math.isfinite(t)}
