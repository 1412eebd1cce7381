"""Figures and animation of a formation flight, from the results Dataset.

The functions read the flight variables (``pos_x``, ``pos_y``, ``heading``,
``slot_error_x``, ``slot_error_y``, time x agent; with collision handling on
also ``nearest_distance`` and ``reward``), ``fault_onset`` and
``departure_time`` (agent, s, inf for none) and the simulator's event table
(link loss and restoration, departures, detections). Agent names come from
the ``agent`` coordinate (L, F1, ... in the paper's notation). A batch
Dataset (with ``run``) is drawn for one run. The figures use the project's
style (:func:`wingwatch.plots.style`) and an explicit Agg canvas (no pyplot
state), so the functions are safe in worker processes.

Figure files
------------
:func:`write_flight_figures` (and :func:`flight_figure_jobs`) write, as PNG and PDF:

=======================  =============================================================
``flight_trajectories``  ground tracks, and the formation in the leader's frame at
                         snapshot times (every panel on the same axes; an arrow at
                         the edge points to a UAV off view)
``flight_slot_errors``   slot error abs(e_F) against time, linear and logarithmic
``flight_separation``    distance to the nearest UAV and the collision reward (eq. 22),
                         with r_min, r_desire, r_max and the contact distance; only
                         when collision handling was on
=======================  =============================================================

The control inputs are the paper figures' (Figs. 17-18,
:func:`wingwatch.plots.plot_control_inputs`: one panel per UAV, the command
drawn where an actuator failure makes it differ from the applied input).

Marks
-----
A UAV has the same colour and dash pattern in every flight figure of a run
(:func:`wingwatch.plots.agent_colour`, :func:`wingwatch.plots.agent_dash`, by its place among the UAVs
shown, :func:`wingwatch.plots.shown_agents`: the leader black, the next seven in seven colours of Paul Tol's
muted scheme, none of them those of the estimate and the detection mark; from the eighth on a colour comes
back with another dash pattern, so that the 12 shown all differ). The UAVs beyond those shown are grey points
in the formation panels and the animation. A marker's shape tells a status
(:data:`STATUS_MARKERS`): on the ground tracks, where the status begins (start,
link lost, fault onset, departure; a hollow square where a link is restored);
in the formation panels and the animation, each UAV's status at that time
(:func:`uav_status`). The ground axes are the flight layer's ground frame
(``pos_x``, ``pos_y``; the heading is measured from +x towards +y), not the
states X, Y of the linearised model of the paper's Figs. 9-10. The time
plots mark fault onsets, detections and the other events with the paper
figures' lines and labels (:func:`wingwatch.plots.mark_times`).
"""

from __future__ import annotations

import functools
import math
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.transforms import Affine2D

from wingwatch.errors import ScenarioError
from wingwatch.flight.metrics import require_flight_variables
from wingwatch.results import FORMATION_AGENT_DIM, agent_fault_onsets, completed_file, recorded_agents_view
from wingwatch.plots import (NUMERICAL_ZERO, FigureJob, agent_colour, agent_dash, current_settings, event_table,
                             finish_figure, mark_times, new_figure, note_round_off, one_run, scenario_section,
                             shown_agents, shown_note, style, without_round_off, write_figures)
from wingwatch.plots.appearance import TIME_LABEL

__all__ = ["plot_trajectories", "plot_slot_errors", "plot_separation", "uav_status", "collision_distances",
           "write_flight_figures", "flight_figure_jobs", "animate", "spread_apart",
           "SEPARATION_GAPS"]

#: Marker of each shown UAV's lines in the time plots and tracks, by its place among the UAVs shown (the
#: leader's none), sparse and staggered between the lines.
AGENT_MARKERS = ("", "v", "D", "P", "h", "<", ">", "*")

#: Colour of the UAVs a formation panel or the animation draws beyond those shown (:func:`_shown`), as small
#: points without link, slot or name: 300 UAVs in their colours and links were a solid black V.
UNSHOWN_COLOUR = "#A8A8A8"

#: Marker shape of each status of a UAV, in rising precedence (the code of :func:`uav_status`).
STATUS_MARKERS = {"in formation": "o", "link lost": "s", "faulty": "X", "departed": "^"}

#: Colour of the marks of times (fault onsets dashed, other events dotted) and distance levels.
NEUTRAL = "#555555"

#: Resolution of the animation frames (dots per inch).
ANIMATION_DPI = 120

GROUND_X, GROUND_Y = "ground position x (m)", "ground position y (m)"
_STATUS = list(STATUS_MARKERS)
#: The event each (status, hollow) marker marks on the tracks, and its legend entry (tracks / panels).
_TRACK_MARKS = {("in formation", False): ("start", "start / in formation"),
                ("link lost", False): ("link lost", "link lost"),
                ("link lost", True): ("link restored", "link restored"),
                ("faulty", False): ("fault onset", "fault onset / faulty"),
                ("departed", False): ("departure", "departure / departed")}
_FLIGHT = ("pos_x", "pos_y", "heading", "slot_error_x", "slot_error_y")
SLOT_ERROR_VARIABLES = ("pos_x", "pos_y", "slot_error_x", "slot_error_y")  # of plot_slot_errors
SEPARATION_VARIABLES = ("nearest_distance", "reward")  # of plot_separation


# ---------------------------------------------------------------------------
# reading the results
# ---------------------------------------------------------------------------
def _one_run(ds: xr.Dataset, run: int, names: Sequence[str] = _FLIGHT,
             needs_leader: str | None = None) -> tuple[xr.Dataset, str]:
    """Run ``run`` of a batch (:func:`wingwatch.plots.one_run`), checked for ``names``, as a run of the UAVs whose
    trajectories it holds (:func:`~wingwatch.results.recorded_agents_view`); and the caption.

    The caption names the scenario before the run's provenance: "collision,
    seed 0, run 2 of 5" (the flight figures' titles do not name the case),
    then how many UAVs ``[simulation] record_agents`` recorded, if not all.
    ``needs_leader``: what the caller draws in the leader's frame, refused
    (ScenarioError) when the leader's trajectories were not recorded.
    """
    require_flight_variables(ds, names)
    if needs_leader is not None and not _leader_recorded(ds):
        raise ScenarioError(f"{needs_leader} need the leader's trajectories, which [simulation] record_agents "
                            f"left out (it recorded {', '.join(map(str, ds['agent'].values))}): add "
                            f"{str(ds[FORMATION_AGENT_DIM].values[0])!r} to record_agents")
    one, caption = one_run(ds, run)
    if FORMATION_AGENT_DIM in one.dims:
        caption = f"{caption}; {one.sizes['agent']} of {one.sizes[FORMATION_AGENT_DIM]} UAVs recorded"
    return recorded_agents_view(one), caption


def _leader_recorded(ds: xr.Dataset) -> bool:
    """Whether results ``ds`` hold the leader's trajectories (all but those of a ``record_agents`` leaving it out)."""
    return FORMATION_AGENT_DIM not in ds.dims or ds["agent"].values[0] == ds[FORMATION_AGENT_DIM].values[0]


def _names(ds: xr.Dataset) -> list[str]:
    return [str(name) for name in ds["agent"].values]


def _times(ds: xr.Dataset) -> np.ndarray:
    return np.asarray(ds["time"].values, dtype=float)


def _series(ds: xr.Dataset, name: str) -> np.ndarray:
    return np.asarray(ds[name].transpose("time", "agent").values, dtype=float)


def _per_agent(ds: xr.Dataset, name: str) -> np.ndarray:
    """Per-agent time (s) of ``name`` (``fault_onset``: the earliest of the agent's channels, ``departure_time``),
    inf where none or absent."""
    if name in ds:
        values = agent_fault_onsets(ds) if name == "fault_onset" else ds[name]
        return np.asarray(values.values, dtype=float).reshape(-1)
    return np.full(ds.sizes["agent"], np.inf)


def _agent_events(ds: xr.Dataset, kind: str) -> list[tuple[int, float]]:
    """(agent position, time s) of the run's events of ``kind`` (``link_loss``, ...) in the event table."""
    names = _names(ds)
    return [(names.index(agent), t) for t, k, agent in event_table(ds) if k == kind and agent in names]


def uav_status(ds: xr.Dataset, run: int = 0) -> xr.DataArray:
    """Status of every UAV at every record, as a position in :data:`STATUS_MARKERS`.

    A UAV is *departed* from its ``departure_time`` on, else *faulty* from its
    ``fault_onset`` on, else *link lost* from a ``link_loss`` event of the
    event table until the next ``link_restored`` one, else *in formation*.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of a run, or a batch.
    run : int
        Run of a batch.

    Returns
    -------
    xarray.DataArray
        int8 codes over (time, agent), with ``flag_values`` and ``flag_meanings``.
    """
    ds, _ = _one_run(ds, run, ())
    times = _times(ds)[:, None]
    code = np.zeros((times.size, ds.sizes["agent"]), dtype=np.int8)
    restored = _agent_events(ds, "link_restored")
    for j, start in _agent_events(ds, "link_loss"):
        end = min((t for k, t in restored if k == j and t >= start), default=math.inf)
        code[(times[:, 0] >= start) & (times[:, 0] < end), j] = _STATUS.index("link lost")
    for status, name in (("faulty", "fault_onset"), ("departed", "departure_time")):
        code = np.maximum(code, np.where(times >= _per_agent(ds, name), _STATUS.index(status), 0).astype(np.int8))
    return xr.DataArray(code, coords={"time": ds["time"].values, "agent": ds["agent"].values}, dims=("time", "agent"),
                        attrs={"flag_values": list(range(len(_STATUS))),
                               "flag_meanings": " ".join(s.replace(" ", "_") for s in _STATUS)})


def collision_distances(ds: xr.Dataset, collision=None) -> dict[str, float] | None:
    """The distances (m) of the run's collision handling: r_min, r_desire, r_max and the contact distance.

    Parameters
    ----------
    ds : xarray.Dataset
        Results; their ``scenario`` attribute (the scenario file's TOML text,
        or its TOML rendering; a JSON one in older files) is read when ``collision`` is not given.
    collision : CollisionConfig or mapping, optional
        The ``[flight.collision]`` settings, which take precedence: results of
        a Simulation built in Python carry no scenario.

    Returns
    -------
    dict or None
        ``r_min``, ``r_desire``, ``r_max`` and ``contact`` (twice the UAV
        radius); None when neither source has the settings.
    """
    table = collision if collision is not None else _scenario_collision_table(ds)
    if table is None:
        return None
    from wingwatch.flight.config import CollisionConfig, load_flight_config  # pydantic: only when drawn

    config = table if isinstance(table, CollisionConfig) else load_flight_config({"collision": dict(table)}).collision
    return {"r_min": config.r_min, "r_desire": config.r_desire, "r_max": config.r_max, "contact": 2.0 * config.radius}


def _scenario_collision_table(ds: xr.Dataset) -> Mapping | None:
    """The ``[flight.collision]`` table of the scenario stored in the results, or None.

    See :func:`wingwatch.plots.scenario_section`.
    """
    table = (scenario_section(ds, "flight") or {}).get("collision")
    return table if isinstance(table, Mapping) else None


# ---------------------------------------------------------------------------
# drawing primitives
# ---------------------------------------------------------------------------
def _shown(ds: xr.Dataset, max_agents: int) -> list[int]:
    """Positions of the agents drawn in line plots: those of :func:`wingwatch.plots.shown_agents` (all up to
    ``max_agents``; beyond, the leader and the UAVs with faults, departures or events first)."""
    names = _names(ds)
    return [names.index(name) for name in shown_agents(ds, max_agents)]


def _shown_names(ds: xr.Dataset, max_agents: int) -> list[str]:
    """The labels of the UAVs :func:`_shown` picks, which choose each one's style (its place among them)."""
    return [_names(ds)[j] for j in _shown(ds, max_agents)]


def _colours(names: Sequence[str], shown: Sequence[str]) -> np.ndarray:
    """The colour of each of the UAVs ``names``: a shown one's by its place among the ``shown``
    (:func:`wingwatch.plots.agent_colour`), the others :data:`UNSHOWN_COLOUR`."""
    return np.array([agent_colour(name, shown=shown) if name in shown else UNSHOWN_COLOUR for name in names])


def _dashes(names: Sequence[str], shown: Sequence[str]) -> list:
    """The dash pattern of each of the UAVs ``names`` (:func:`wingwatch.plots.agent_dash`; solid for one not
    ``shown``), which tells apart two UAVs of one colour where no other line style does (the formation panels,
    the animation)."""
    return [agent_dash(name, shown=shown) if name in shown else "-" for name in names]


def _line_style(name: str, shown: Sequence[str]) -> dict:
    """Colour, dash pattern and width of the lines of UAV ``name``, by its place among the ``shown`` UAVs (the
    leader first and thicker): the same in every flight figure of a run, which all show the same UAVs."""
    return {"color": agent_colour(name, shown=shown), "linestyle": agent_dash(name, shown=shown),
            "linewidth": 1.3 if name == shown[0] else 1.0}


def _marked_style(name: str, shown: Sequence[str], n_records: int, marks: int = 10) -> dict:
    """:func:`_line_style` with about ``marks`` sparse markers over the ``n_records`` records, staggered between
    the lines of the ``shown`` UAVs."""
    step, rank = max(1, n_records // marks), list(shown).index(name)
    return {**_line_style(name, shown), "marker": AGENT_MARKERS[rank % len(AGENT_MARKERS)], "markersize": 3.5,
            "markevery": (rank * step // len(shown), step)}


def _label(name: str, onset: float, what: str = "") -> str:
    """'F1: fault at 30 s', 'L: path error', or the name alone."""
    parts = [what] if what else []
    if np.isfinite(onset):
        parts.append(f"fault at {onset:g} s")
    return f"{name}: {', '.join(parts)}" if parts else name


def _mark_handle(status: str, hollow: bool, label: str) -> Line2D:
    """Legend entry of a status marker, in grey (the colour is the UAV's)."""
    return Line2D([], [], linestyle="none", marker=STATUS_MARKERS[status], markersize=7, label=label,
                  markerfacecolor="white" if hollow else "#9A9A9A", markeredgecolor="#333333")


def _record(times: np.ndarray, t: float) -> int:
    """Index of the record nearest to time ``t``."""
    return int(np.argmin(np.abs(times - t)))


def _status_marker(ax: Axes, x: float, y: float, status: str, colour: str, hollow: bool, gid: str) -> None:
    ax.plot(x, y, linestyle="none", marker=STATUS_MARKERS[status], markersize=7.5, gid=gid, zorder=4,
            markerfacecolor="white" if hollow else colour, markeredgecolor=colour if hollow else "k",
            markeredgewidth=1.1 if hollow else 0.6)


def _status_scatters(ax: Axes, size: float, clipped: bool = True) -> list[PathCollection]:
    """One empty scatter per status, with its marker shape; :func:`_show_status` fills them. ``clipped``: cut
    at the edge of the axes (not in the formation panels, whose UAVs in view are drawn whole)."""
    return [ax.scatter(np.empty(0), np.empty(0), marker=marker, s=size, edgecolors="k", linewidths=0.5, zorder=4,
                       gid=status, clip_on=clipped) for status, marker in STATUS_MARKERS.items()]


def _show_status(scatters: Sequence[PathCollection], xy: np.ndarray, codes: np.ndarray, colours: np.ndarray) -> None:
    """Put each UAV (a row of ``xy``) in the scatter of its status code, in its colour."""
    for code, scatter in enumerate(scatters):
        chosen = codes == code
        scatter.set_offsets(xy[chosen])
        scatter.set_facecolor(colours[chosen])


def _track_limits(x: np.ndarray, y: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """Limits round the tracks (8 % margin); the shorter side at least a quarter of the longer (to scale)."""
    low = np.array([np.nanmin(x), np.nanmin(y)])
    high = np.array([np.nanmax(x), np.nanmax(y)])
    return _limits_to_scale(low, high, np.maximum(high - low, 1.0) * 1.08)


def _limits_to_scale(low: np.ndarray, high: np.ndarray, span: np.ndarray
                     ) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y limits (m) of ``span`` centred on the box from ``low`` to ``high``, the shorter side widened to a
    quarter of the longer at least (a line of UAVs is not drawn as a sliver)."""
    span = np.maximum(span, span.max() / 4.0)
    centre = (low + high) / 2.0
    return (centre[0] - span[0] / 2, centre[0] + span[0] / 2), (centre[1] - span[1] / 2, centre[1] + span[1] / 2)


# ---------------------------------------------------------------------------
# ground tracks and formation
# ---------------------------------------------------------------------------
def plot_trajectories(ds: xr.Dataset, run: int = 0, max_agents: int = 12,
                      snapshots: int | Sequence[float] = 3) -> Figure:
    """Ground tracks of the UAVs, and the formation in the leader's frame at snapshot times.

    The tracks carry a marker where each status of a UAV begins (start, link
    lost and restored, fault onset, departure). A km-long track hides the
    formation's tens of metres, so the formation panels show, at each
    snapshot time (numbered on the leader's track), every UAV and its slot
    relative to the leader, forward up, all panels on the same axes (round
    the slots of every snapshot), so that the formations compare; a UAV outside
    them (one that left, say) is listed in the panel with its distance, and an
    arrow in its colour at the panel's edge points towards it.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with the flight variables.
    run : int
        Run of a batch.
    max_agents : int
        Tracks drawn: all UAVs up to this number, else the first ones and the
        faulty ones (:func:`wingwatch.plots.shown_agents`); the formation
        panels show every UAV, those not among them as grey points, and fit
        their axes to the slots with a margin (:data:`FORMATION_MARGIN`).
    snapshots : int or sequence of float
        Number of formation panels, evenly spaced after the start (the last at
        the end of the record), or their times in s.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ds, caption = _one_run(ds, run, needs_leader="the formation panels, in the leader's frame,")
    times = _times(ds)
    x, y = _series(ds, "pos_x"), _series(ds, "pos_y")
    picks = _snapshot_records(times, snapshots)
    status, shown = uav_status(ds).values, _shown_names(ds, max_agents)
    with style():
        xlim, ylim = _track_limits(x, y)
        fig, track, panels = _track_figure(xlim, ylim, len(picks))
        marks = _draw_tracks(track, ds, shown)
        view = _formation_view(ds, picks)
        for number, (ax, k) in enumerate(zip(panels, picks), start=1):
            marks |= {(_STATUS[code], False) for code in np.unique(status[k])}
            _draw_formation(ax, ds, k, status[k], shown, view=view)
            ax.set_title(f"({number}) t = {_record_time(times, k)} s")
            track.annotate(str(number), (x[k, 0], y[k, 0]), xytext=(0, 9), textcoords="offset points", ha="center",
                           fontsize=8, bbox={"boxstyle": "circle,pad=0.2", "fc": "white", "ec": NEUTRAL, "lw": 0.6})
        _name_lowest_x_axes(panels)
        track.set(xlim=xlim, ylim=ylim, xlabel=GROUND_X, ylabel=GROUND_Y)
        track.set_aspect("equal", adjustable="box")
        handles = [_mark_handle(s, hollow, legend) for (s, hollow), (_, legend) in _TRACK_MARKS.items()
                   if (s, hollow) in marks]
        handles.append(Line2D([], [], linestyle="none", marker="o", markersize=10, markerfacecolor="none",
                              markeredgecolor="#333333", label="slot (panels)"))
        if len(shown) < ds.sizes["agent"]:
            handles.append(Line2D([], [], linestyle="none", marker="o", markersize=3, color=UNSHOWN_COLOUR,
                                  label="UAV not shown (panels)"))
        return finish_figure(fig, [track], "Ground tracks and formation", _shown_caption(caption, ds, shown, "tracks"),
                             handles, columns=3)


def _name_lowest_x_axes(panels: Sequence[Axes]) -> None:
    """Leave the x label ("right of L (m)") to the lowest of the formation ``panels`` of each grid column, which
    all share one view: stacked beside a square track (100 UAVs of a V), each panel's ran into the title of the
    one below."""
    spans = [(ax.get_subplotspec().colspan, ax.get_subplotspec().rowspan.start) for ax in panels]
    for ax, (columns, row) in zip(panels, spans):
        if any(other == columns and below > row for other, below in spans):
            ax.set_xlabel("")


def _shown_caption(caption: str, ds: xr.Dataset, shown: Sequence[str], what: str = "") -> str:
    """``caption`` with what a figure drawing only the ``shown`` of the UAVs of ``ds`` says of them
    (:func:`wingwatch.plots.shown_note`, after ``what``: "tracks of 12 of 300 UAVs: ..."), as every figure does."""
    note = shown_note(len(shown), ds.sizes["agent"])
    note = f"{what} of {note}" if note and what else note
    return "; ".join(filter(None, (caption, note)))


def _snapshot_records(times: np.ndarray, snapshots: int | Sequence[float]) -> list[int]:
    """Record indices of the formation panels: ``snapshots`` evenly spaced after the start, or at given times."""
    if isinstance(snapshots, (int, np.integer)):
        if snapshots < 1:
            raise ScenarioError(f"need at least one formation snapshot, got {snapshots}")
        snapshots = np.linspace(times[0], times[-1], int(snapshots) + 1)[1:]
    picks = [_record(times, float(t)) for t in snapshots]
    if not picks:
        raise ScenarioError("need at least one formation snapshot time")
    return picks


def _record_time(times: np.ndarray, k: int) -> str:
    """The time of record ``k`` to the decimals of the record step, so that the snapshots' times read alike.

    Examples
    --------
    >>> times = np.arange(6000) * 0.01
    >>> [_record_time(times, k) for k in (2000, 3999, 5999)], _record_time(np.arange(5.0) * 0.5, 3)
    (['20.00', '39.99', '59.99'], '1.5')
    """
    step = float(np.median(np.diff(times))) if times.size > 1 else 1.0
    decimals = max(0, math.ceil(round(-math.log10(step), 6))) if step > 0 else 0
    return f"{times[k]:.{decimals}f}"


def _track_figure(xlim, ylim, n_panels: int) -> tuple[Figure, Axes, list[Axes]]:
    """Figure, track axes and formation axes: in a row under a wide track, else in a column beside it; in a
    single-column figure, in rows of up to three under the track.

    A track above the panels sits at the bottom of its cell (anchor "S"): drawn to scale, it is shorter than
    the cell, and centred in it its x label hung below the room the layout left it, over the panels' titles
    (``collision``: "ground position x (m)" ran into "(2) t = 39.99 s")."""
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    settings = current_settings()
    if settings.column:  # two panels a row: three left each about an inch, crowded by its tick labels
        columns = min(n_panels, 2)
        rows = -(-n_panels // columns)
        track_height = float(np.clip((settings.width - 0.6) * aspect + 0.6, 1.0, 3.2))  # the track's box and labels
        fig = new_figure((7.0, 7.0), column=(settings.width, track_height + 1.8 * rows + 1.2))
        grid = fig.add_gridspec(1 + rows, columns, height_ratios=(track_height, *[1.8] * rows))
        return fig, fig.add_subplot(grid[0, :], anchor="S"), [fig.add_subplot(grid[1 + k // columns, k % columns])
                                                              for k in range(n_panels)]
    if aspect < 0.6:
        track_height, panel_height = 6.6 * aspect, min(2.2, 6.6 / n_panels)
        fig = new_figure((7.0, track_height + panel_height + 2.0))
        grid = fig.add_gridspec(2, n_panels, height_ratios=(track_height, panel_height))
        return fig, fig.add_subplot(grid[0, :], anchor="S"), [fig.add_subplot(grid[1, k]) for k in range(n_panels)]
    track_height = float(np.clip(4.6 * aspect, 3.6, 6.5))
    fig = new_figure((7.0, track_height + 1.9))
    grid = fig.add_gridspec(n_panels, 2, width_ratios=(4.6, 2.0))
    return fig, fig.add_subplot(grid[:, 0]), [fig.add_subplot(grid[k, 1]) for k in range(n_panels)]


def _draw_tracks(ax: Axes, ds: xr.Dataset, shown: Sequence[str]) -> set[tuple[str, bool]]:
    """Each ``shown`` UAV's track, in its style with sparse markers (:func:`_marked_style`), and its status
    markers; return the (status, hollow) markers drawn."""
    times, names, onsets = _times(ds), _names(ds), _per_agent(ds, "fault_onset")
    x, y = _series(ds, "pos_x"), _series(ds, "pos_y")
    drawn = set()
    for j in map(names.index, shown):
        line = _marked_style(names[j], shown, times.size)
        ax.plot(x[:, j], y[:, j], label=_label(names[j], onsets[j]), **line)
        for t, status, hollow in _status_changes(ds, j):
            k = _record(times, t)
            _status_marker(ax, x[k, j], y[k, j], status, line["color"], hollow,
                           gid=f"{_TRACK_MARKS[status, hollow][0]} {names[j]}")
            drawn.add((status, hollow))
    return drawn


def _status_changes(ds: xr.Dataset, j: int) -> list[tuple[float, str, bool]]:
    """(time, status, hollow) where UAV ``j``'s statuses begin: start, link loss and restoration, fault, departure."""
    end = _times(ds)[-1]
    marks = [(float(ds["time"][0]), "in formation", False)]
    marks += [(t, "link lost", False) for k, t in _agent_events(ds, "link_loss") if k == j]
    marks += [(t, "link lost", True) for k, t in _agent_events(ds, "link_restored") if k == j]
    marks += [(float(_per_agent(ds, name)[j]), status, False)
              for name, status in (("fault_onset", "faulty"), ("departure_time", "departed"))]
    return [mark for mark in marks if mark[0] <= end]


def _leader_frame(px: np.ndarray, py: np.ndarray, origin: tuple, heading) -> np.ndarray:
    """Ground points (m) in the frame of a leader at ``origin`` flying ``heading`` (rad): (right, ahead), along
    a last axis; the arguments broadcast (a record per row: the leader's as columns of one)."""
    dx, dy = px - origin[0], py - origin[1]
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([s * dx - c * dy, c * dx + s * dy], axis=-1)


def _formation(ds: xr.Dataset, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The UAVs and their slots at record ``k`` in the leader's frame (right, ahead; m), and which have a slot
    (a follower in the formation: not the leader, whose slot is its path point, nor a UAV that left)."""
    x, y, psi, ex, ey = (_series(ds, name)[k] for name in _FLIGHT)
    frame = ((x[0], y[0]), float(psi[0]))
    here, slot = _leader_frame(x, y, *frame), _leader_frame(x + ex, y + ey, *frame)  # slot = P + e_F
    has_slot = np.isfinite(slot).all(axis=1) & (np.arange(x.size) > 0)
    return here, np.where(has_slot[:, None], slot, np.nan), has_slot


def _formation_view(ds: xr.Dataset, picks: Sequence[int]) -> tuple[tuple[float, float], tuple[float, float]]:
    """The one view (x and y limits, m) of every formation panel, so that they compare: round the slots at the
    records ``picks``; when no UAV has a slot at any of them (every follower has left), round the slots of the
    whole flight, the formation the UAVs flew (the panels showed 10 m round the leader, and only arrows)."""
    slots = np.vstack([_formation(ds, k)[1] for k in picks])
    if not np.isfinite(slots).any():
        x, y, psi, ex, ey = (_series(ds, name) for name in _FLIGHT)
        slots = _leader_frame(x + ex, y + ey, (x[:, :1], y[:, :1]), psi[:, :1])[:, 1:].reshape(-1, 2)
    return _formation_limits(slots)


def _draw_formation(ax: Axes, ds: xr.Dataset, k: int, codes: np.ndarray, shown: Sequence[str],
                    view: tuple[tuple[float, float], tuple[float, float]] | None = None) -> None:
    """The UAVs at record ``k`` in the leader's frame, in ``view`` (x and y limits, m; default round this record's
    slots): each ``shown`` UAV in its colour with its status marker, its slot (hollow) joined to it; the others
    as small grey points (:data:`UNSHOWN_COLOUR`), without slot or link. The UAVs are named where all are shown.

    A UAV is drawn whole where it lies in the view, even at its edge, and not at all outside it (its marker cut
    in half by the edge, beside the note listing it off view, read as neither).
    """
    names = _names(ds)
    here, slot, has_slot = _formation(ds, k)
    colours, dashes, labelled = _colours(names, shown), _dashes(names, shown), len(shown) == len(names)
    linked = has_slot & np.isin(names, shown)
    ax.add_collection(LineCollection(np.stack([here[linked], slot[linked]], axis=1), colors=colours[linked],
                                     linestyles=[dashes[j] for j in np.flatnonzero(linked)], linewidths=0.7,
                                     zorder=2))
    ax.scatter(slot[linked, 0], slot[linked, 1], s=120 if labelled else 30, facecolors="none",
               edgecolors=colours[linked], linewidths=0.9, zorder=3, gid="slots")
    xlim, ylim = _formation_limits(slot[has_slot]) if view is None else view
    inside = _in_view(here, xlim, ylim)
    others = inside & ~np.isin(names, shown)
    ax.scatter(here[others, 0], here[others, 1], s=2.0, color=UNSHOWN_COLOUR, linewidths=0.0, zorder=1.5,
               clip_on=False, gid="not shown")
    scatters = _status_scatters(ax, 36 if labelled else 16, clipped=False)
    _show_status(scatters, np.where((inside & ~others)[:, None], here, np.nan), codes, colours)
    _name_uavs(ax, here, inside, names, xlim, ylim, labelled, colours)
    ax.set(xlim=xlim, ylim=ylim, xlabel="right of L (m)", ylabel="ahead of L (m)")
    ax.set_aspect("equal", adjustable="box")


def _name_uavs(ax: Axes, here: np.ndarray, inside: np.ndarray, names: Sequence[str], xlim, ylim, labelled: bool,
               colours: np.ndarray) -> None:
    """Name the UAVs ``inside`` the limits (:func:`_in_view`; if ``labelled``); list up to four outside, with
    their distance from L, each with an arrow at the edge of the panel pointing towards it, in its colour."""
    for j in np.flatnonzero(inside) if labelled else ():
        ax.annotate(names[j], here[j], xytext=(4, 3), textcoords="offset points", fontsize=7.5)
    outside = np.flatnonzero(~inside & np.isfinite(here).all(axis=1))[:4]
    for j in outside:
        ax.annotate("", _edge_point(here[j], xlim, ylim, 0.0), xytext=_edge_point(here[j], xlim, ylim, 0.16),
                    arrowprops={"arrowstyle": "-|>", "color": colours[j], "linewidth": 1.2, "shrinkA": 0,
                                "shrinkB": 0}, gid=f"off view {names[j]}", annotation_clip=False)
    away = [f"{names[j]} {_distance_text(float(np.hypot(*here[j])))}" for j in outside]
    if away:
        size = 7.0 if current_settings().column else 7.5
        side = _panel_side(ax) * 72.0 / size  # the panel's side in ems of the note's font
        drawn = np.vstack([here[inside], [_edge_point(here[j], xlim, ylim, 0.08) for j in outside]])
        scaled = (drawn - [xlim[0], ylim[0]]) / [xlim[1] - xlim[0], ylim[1] - ylim[0]]
        for width in (int(0.9 * side / _EM_PER_CHARACTER), 0):  # as wide as the panel, else a UAV a line
            note = _off_view_note(away, width)
            lines = note.split("\n")
            box = (max(map(len, lines)) * _EM_PER_CHARACTER / side, 1.25 * len(lines) / side)
            (covered, _), ((x, ha), (y, va)) = _free_corner(scaled, box)
            if not covered:
                break
        ax.text(x, y, note, transform=ax.transAxes, fontsize=size, color=NEUTRAL, ha=ha, va=va,
                multialignment="left", gid="off view")


#: Width of a character of the notes, in ems (DejaVu Sans' digits and capitals: 0.6 to 0.7).
_EM_PER_CHARACTER = 0.62


def _panel_side(ax: Axes) -> float:
    """The side (inches) of the square panel ``ax`` once laid out, estimated before the layout: the shorter of its
    grid cell's width and height, less the room of its tick and axis labels."""
    fig, cell = ax.get_figure(), ax.get_position()
    return max(min(cell.width * fig.get_figwidth(), cell.height * fig.get_figheight()) - 0.45, 0.5)


def _free_corner(points: np.ndarray, box: tuple[float, float]) -> tuple[tuple[int, float], tuple]:
    """The corner of a panel for a note of ``box`` (width, height; axes fractions) that covers the fewest of the
    ``points`` (axes fractions: the UAVs in view with their names, the arrows; the note on the side of the first
    arrow covered the leader's name), of those the one farthest from them: (how many it covers, minus the
    clearance) and the corner, (axes fraction, alignment) along x and y."""
    corners = [((0.03, "left"), (0.97, "top")), ((0.97, "right"), (0.97, "top")),
               ((0.03, "left"), (0.03, "bottom")), ((0.97, "right"), (0.03, "bottom"))]
    margin = 0.1  # a UAV's name, right of and above its marker

    def score(corner) -> tuple[int, float]:
        (x, ha), (y, va) = corner
        x0, y0 = (x - box[0] if ha == "right" else x), (y - box[1] if va == "top" else y)
        covered = ((points[:, 0] > x0 - margin) & (points[:, 0] < x0 + box[0] + margin / 4)
                   & (points[:, 1] > y0 - margin) & (points[:, 1] < y0 + box[1] + margin / 4))
        clearance = float(np.min(np.hypot(points[:, 0] - x, points[:, 1] - y), initial=np.inf))
        return int(covered.sum()), -clearance

    return min((score(corner), corner) for corner in corners)


def _off_view_note(away: Sequence[str], width: int) -> str:
    """'off view: F1 44 m, F2 44 m' in lines of up to ``width`` characters, broken between UAVs (0: a UAV a line).

    Examples
    --------
    >>> print(_off_view_note(["F1 44 m", "F2 44 m", "F3 62 m"], 20))
    off view: F1 44 m,
    F2 44 m, F3 62 m
    >>> print(_off_view_note(["F1 44 m", "F2 44 m"], 0))
    off view:
    F1 44 m,
    F2 44 m
    """
    items = [f"{item}," for item in away[:-1]] + list(away[-1:])
    lines = ["off view:"] if width == 0 else ["off view: " + items.pop(0)]
    for item in items:
        if width and len(lines[-1]) + 1 + len(item) <= width:
            lines[-1] += " " + item
        else:
            lines.append(item)
    return "\n".join(lines)


def _in_view(points: np.ndarray, xlim, ylim) -> np.ndarray:
    """Which of the ``points`` (rows of x, y; m) lie within the limits, the border included."""
    return ((xlim[0] <= points[:, 0]) & (points[:, 0] <= xlim[1])
            & (ylim[0] <= points[:, 1]) & (points[:, 1] <= ylim[1]))


def _edge_point(point: np.ndarray, xlim, ylim, inset: float) -> tuple[float, float]:
    """Where the ray from the view's centre towards ``point`` (outside the view) meets its border, moved
    ``inset`` of the view's half-width back towards the centre (m)."""
    centre = np.array([np.mean(xlim), np.mean(ylim)])
    half = np.array([xlim[1] - xlim[0], ylim[1] - ylim[0]]) / 2.0
    direction = point - centre
    scale = 1.0 / max(float(np.max(np.abs(direction) / half)), 1e-12)
    return tuple(centre + direction * scale * (1.0 - inset))


#: Margin of the formation panels round the leader and the slots, each side: this fraction of the larger extent,
#: and at least FORMATION_MARGIN_M (room for a UAV's marker and name).
FORMATION_MARGIN, FORMATION_MARGIN_M = 0.08, 10.0


def _formation_limits(slots: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """Limits (m) fitted to the leader and the (finite) slots, with the margin of :data:`FORMATION_MARGIN` on each
    side (:func:`_limits_to_scale`). Square limits, a quarter of the extent beyond it, ran a V of 300 UAVs 3.2 km
    deep to -6 km."""
    points = np.vstack([np.zeros((1, 2)), slots[np.isfinite(slots).all(axis=1)]])
    low, high = points.min(axis=0), points.max(axis=0)
    margin = max(FORMATION_MARGIN_M, FORMATION_MARGIN * float(np.max(high - low)))
    return _limits_to_scale(low, high, high - low + 2.0 * margin)


def _distance_text(metres: float) -> str:
    return f"{metres / 1000:.1f} km" if metres >= 1000 else f"{metres:.0f} m"


# ---------------------------------------------------------------------------
# time plots
# ---------------------------------------------------------------------------
def plot_slot_errors(ds: xr.Dataset, run: int = 0, max_agents: int = 12, tolerance: float | None = None) -> Figure:
    """Slot error abs(e_F) (m) of every UAV against time, on a linear and a logarithmic scale.

    The leader's is its error from its path's reference point. Round-off
    is not drawn as a signal, by the rule of the fault panels: errors below
    the floor of :func:`_log_floor` (:data:`wingwatch.plots.NUMERICAL_ZERO`
    = 1e-9 m, or 10 times the round-off of the largest position if more),
    zero ones among them, are left out of the logarithmic panel (not
    clamped), which names the UAVs whose error is round-off throughout ("L:
    zero to round-off"); so are the NaN errors of a UAV that has left. The
    panel's axis starts at the floor when round-off is left out (an error
    above 0 and below the floor, or a UAV named), and else fits the errors
    drawn: the exact zero of a UAV starting in its slot gave it 5-6 decades
    of nothing. Fault onsets are dashed, the other events (link
    loss and restoration, departures, detections) dotted.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with the flight variables.
    run : int
        Run of a batch.
    max_agents : int
        All UAVs up to this number, else the first ones and the faulty ones.
    tolerance : float, optional
        A slot-error level to mark (m), e.g. the settling band of the metrics.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ds, caption = _one_run(ds, run, SLOT_ERROR_VARIABLES)
    error = np.hypot(_series(ds, "slot_error_x"), _series(ds, "slot_error_y"))
    times, names, onsets = _times(ds), _names(ds), _per_agent(ds, "fault_onset")
    shown, labels = _shown(ds, max_agents), _shown_names(ds, max_agents)
    with style():
        fig = new_figure((7.0, 5.4), column=(current_settings().width, 4.4))
        top, bottom = fig.subplots(2, 1, sharex=True)
        floor = _log_floor(ds)
        for j in shown:
            line = _marked_style(names[j], labels, times.size)
            top.plot(times, error[:, j], label=_label(names[j], onsets[j], "path error" if j == 0 else ""), **line)
            bottom.plot(times, without_round_off(error[:, j], floor), **line)
        bottom.set_yscale("log")
        zero = [names[j] for j in shown if not np.any(error[:, j] >= floor)]
        if zero or np.any((error[:, shown] > 0) & (error[:, shown] < floor)):  # round-off left out: shown down to it
            bottom.set_ylim(bottom=floor)
        if zero:
            note_round_off(bottom, zero, floor)
        for ax in (top, bottom):
            if tolerance is not None:
                ax.axhline(tolerance, color=NEUTRAL, linewidth=0.8, linestyle="-.", label=f"{tolerance:g} m")
        top.set_ylabel(r"slot error $|e_F|$ (m)")
        bottom.set_ylabel(r"$|e_F|$ (m), log scale")
        bottom.set_xlabel(TIME_LABEL)
        mark_times([top, bottom], ds, labelled=[top], shown=labels)
        return finish_figure(fig, [top, bottom], r"Slot error $|e_F|$", _shown_caption(caption, ds, labels))


def _log_floor(ds: xr.Dataset) -> float:
    """Smallest error a logarithmic error panel draws (m): NUMERICAL_ZERO, or 10 x the round-off of the largest
    position if more (an error of a position of 4 km is not resolved below about 1e-12 m; of 1e8 m, 2e-7 m)."""
    positions = np.abs(np.concatenate([_series(ds, "pos_x").ravel(), _series(ds, "pos_y").ravel()]))
    return max(NUMERICAL_ZERO, 10.0 * np.finfo(float).eps * max(float(np.nanmax(positions)), 1.0))


def plot_separation(ds: xr.Dataset, run: int = 0, max_agents: int = 12, collision=None) -> Figure:
    """Distance of every UAV to its nearest neighbour, and its collision reward (eq. 22), against time.

    The distance is the recorded ``nearest_distance``, over the neighbours
    within r_max (gaps: none in range); the reward, ``reward``, is the
    minimum over them. The distance panel marks r_min (reward -1 below),
    r_desire (reward 0), r_max and the contact distance (twice the UAV
    radius), from :func:`collision_distances`, their labels moved apart where
    two lie closer than a line of text; contacts and other formation
    events are dotted lines. A UAV that left is drawn up to its departure.
    The closest approach (over every UAV, those that left included: they
    still fly) is the top panel's title, or, without titles
    (:func:`wingwatch.plots.figure_settings`), part of the caption.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of a flight with collision handling on.
    run : int
        Run of a batch.
    max_agents : int
        All UAVs up to this number, else the first ones and the faulty ones.
    collision : CollisionConfig or mapping, optional
        The collision settings, if not those of the scenario stored in the results.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ds, caption = _one_run(ds, run, SEPARATION_VARIABLES)
    times, names, onsets = _times(ds), _names(ds), _per_agent(ds, "fault_onset")
    nearest = _series(ds, "nearest_distance")
    distance, reward = _until_departure(ds, nearest), _until_departure(ds, _series(ds, "reward"))
    levels, shown, labels = collision_distances(ds, collision), _shown(ds, max_agents), _shown_names(ds, max_agents)
    with style():
        fig = new_figure((7.0, 5.4), column=(current_settings().width, 4.6))
        top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
        for j in shown:
            line = _marked_style(names[j], labels, times.size)
            top.plot(times, distance[:, j], label=_label(names[j], onsets[j]), gid=f"distance {names[j]}", **line)
            bottom.plot(times, reward[:, j], gid=f"reward {names[j]}", **line)
        _distance_levels(top, levels)
        bottom.axhline(0.0, color=NEUTRAL, linewidth=0.6)
        top.set_ylim(0.0, None if levels is None else 1.12 * levels["r_max"])
        bottom.set_ylim(-1.1, 1.1)
        closest = _closest_approach(np.where(np.isfinite(nearest), nearest, np.nan), times, names)  # a UAV that
        # left still flies: its own line is not drawn, the distance of another UAV to it is
        if current_settings().titles:
            top.set_title(closest)
        else:  # a description, not a panel's name: the caption's, with the figure's title (name.txt)
            caption = f"{caption}; {closest}"
        top.set_ylabel(("\n" if current_settings().column else " ").join(_DISTANCE_LABEL))
        bottom.set_ylabel("collision reward")
        fig.align_ylabels([top, bottom])  # one column of labels, whatever the width of each panel's ticks
        bottom.set_xlabel(TIME_LABEL)
        mark_times([top, bottom], ds, labelled=[top], shown=labels)
        gaps = Line2D([], [], linestyle="none", label=SEPARATION_GAPS)
        finish_figure(fig, [top, bottom], "Separation and collision reward, eq. 22",
                      _shown_caption(caption, ds, labels), [gaps])
        _fit_label_to_panel(top)
        return fig


def _fit_label_to_panel(ax: Axes) -> None:
    """Break the distance label of ``ax`` onto two lines where, laid out, it is taller than its panel: the legend
    of 12 UAVs and the marks of big100 (100 UAVs) left the page-wide panel 166 px for a label of 183."""
    fig = ax.get_figure()
    fig.get_layout_engine().execute(fig)
    renderer = fig.canvas.get_renderer()
    if ax.yaxis.label.get_window_extent(renderer).height > ax.get_window_extent(renderer).height:
        ax.set_ylabel("\n".join(_DISTANCE_LABEL))


def _until_departure(ds: xr.Dataset, series: np.ndarray) -> np.ndarray:
    """A (time, agent) series with NaN where it is not finite and from each UAV's departure on: a UAV that has
    left is drawn no more (its reward read 1 for the rest of the run, as if it flew clear of every UAV)."""
    gone = _times(ds)[:, None] >= _per_agent(ds, "departure_time")[None, :]
    return np.where(np.isfinite(series) & ~gone, series, np.nan)


#: The y label of the separation figure's distance panel, taller on one line than the panel of a column-wide
#: figure (139 px of 123 at 100 dpi, down to 5 px above "collision reward" below it): there its two lines.
_DISTANCE_LABEL = ("distance to", "nearest UAV (m)")

#: The legend's entry saying what a gap in a distance line is (it followed the closest approach in the panel's
#: title, which ran past both edges of a column-wide figure).
SEPARATION_GAPS = r"gap in a line: no UAV within $r_\mathrm{max}$"


_LEVELS = (("contact", r"contact $2r$", "-", 1.3), ("r_min", r"$r_\mathrm{min}$", "--", 0.9),
           ("r_desire", r"$r_\mathrm{desire}$", "-.", 0.9), ("r_max", r"$r_\mathrm{max}$", ":", 1.0))


def _distance_levels(ax: Axes, levels: Mapping[str, float] | None) -> None:
    """Horizontal lines at the collision distances, labelled outside the axes at their right end, where no UAV's
    curve runs under the label (inside, "r_min = 10 m" covered the curves that settle near it); a note when the
    distances are unknown."""
    if levels is None:
        ax.text(0.99, 0.97, "collision distances unknown (no scenario in the results)", transform=ax.transAxes,
                ha="right", va="top", fontsize=7.5, color=NEUTRAL)
        return
    size = 7.0 if current_settings().column else 7.5
    places = _level_label_places(ax, [levels[key] for key, *_ in _LEVELS], size)
    for (key, symbol, dash, width), place in zip(_LEVELS, places):
        ax.axhline(levels[key], color=NEUTRAL, linestyle=dash, linewidth=width, gid=key, zorder=1.5)
        ax.annotate(f"{symbol} = {levels[key]:g} m", (0.0, 0.0), xycoords=place, ha="left", va="center",
                    fontsize=size, color=NEUTRAL, annotation_clip=False, gid=f"{key} label")


def _level_label_places(ax: Axes, values: Sequence[float], size: float) -> list:
    """Where the labels of the distance levels ``values`` (m) go, as the callables an annotation takes for its
    coordinates (each returns the translation to the label's place, evaluated when drawn, once the layout is
    known): 3 pt right of the axes, at the level's height, moved apart where two levels lie closer than a line
    of text of ``size`` pt (:func:`spread_apart`; r_min = 5 m printed over contact 2r = 3 m)."""
    def place(renderer, i: int) -> Affine2D:
        heights = ax.transData.transform(np.column_stack([np.zeros(len(values)), values]))[:, 1]
        spread = spread_apart(heights, 1.2 * renderer.points_to_pixels(size), ax.bbox.y1)
        return Affine2D().translate(ax.bbox.x1 + renderer.points_to_pixels(3.0), spread[i])

    return [functools.partial(place, i=i) for i in range(len(values))]


def spread_apart(heights: Sequence[float], gap: float, top: float = math.inf) -> np.ndarray:
    """Heights moved as little as it takes to lie ``gap`` apart, in their order: each pushed up past the one
    below it, then, if the highest went above ``top``, each pushed down under the one above it (as far as the
    gaps allow: the lowest may end below where it was).

    Examples
    --------
    >>> spread_apart([3.0, 5.0, 15.0, 40.0], 4.0).tolist()
    [3.0, 7.0, 15.0, 40.0]
    >>> spread_apart([0.0, 9.0, 10.0], 2.0, top=10.0).tolist()
    [0.0, 8.0, 10.0]
    """
    heights = np.asarray(heights, dtype=float)
    order = np.argsort(heights, kind="stable")
    placed = heights[order].copy()
    for k in range(1, placed.size):
        placed[k] = max(placed[k], placed[k - 1] + gap)
    if placed.size:
        placed[-1] = min(placed[-1], max(top, heights.max()))
    for k in range(placed.size - 2, -1, -1):
        placed[k] = min(placed[k], placed[k + 1] - gap)
    out = np.empty_like(placed)
    out[order] = placed
    return out


def _closest_approach(distance: np.ndarray, times: np.ndarray, names: Sequence[str]) -> str:
    """'closest approach 5.74 m at 3.71 s (F1, F2)' from the nearest-neighbour distances (NaN: none in range)."""
    if not np.isfinite(distance).any():
        return r"no UAV within $r_\mathrm{max}$ of another"
    k, j = np.unravel_index(np.nanargmin(distance), distance.shape)
    pair = [names[i] for i in np.flatnonzero(distance[k] == distance[k, j])]
    return f"closest approach {distance[k, j]:.2f} m at {times[k]:.2f} s ({', '.join(pair)})"


# ---------------------------------------------------------------------------
# writing files
# ---------------------------------------------------------------------------
def write_flight_figures(dataset: xr.Dataset, out_dir: str | Path, run: int = 0, workers: int = 1) -> list[Path]:
    """Write the flight figures (:func:`flight_figure_jobs`) as PNG and PDF, in ``workers`` processes.

    Parameters
    ----------
    dataset : xarray.Dataset
        Results with the flight variables.
    out_dir : str or Path
        Directory, created if needed.
    run : int
        Run of a batch.
    workers : int
        Processes drawing the figures (:func:`wingwatch.plots.write_figures`).

    Returns
    -------
    list of Path
        The files written, PNG and PDF for each figure.
    """
    return write_figures(flight_figure_jobs("flight", out_dir, run, dataset), {"flight": dataset}, workers)


def flight_figure_jobs(key: str, out_dir: str | Path, run: int = 0,
                       dataset: xr.Dataset | None = None) -> list[FigureJob]:
    """The jobs of :func:`write_flight_figures`, drawing the dataset found under ``key``.

    Parameters
    ----------
    key : str
        Key of the dataset in the mapping given to :func:`wingwatch.plots.write_figures`.
    out_dir : str or Path
        Directory of the files.
    run : int
        Run of a batch.
    dataset : xarray.Dataset, optional
        The dataset itself, to choose the figures its variables allow: with it,
        ``flight_separation`` is added when collision handling was on.

    Returns
    -------
    list of FigureJob
        ``flight_trajectories``, ``flight_slot_errors`` and possibly ``flight_separation``.
    """
    figures = [("flight_trajectories", plot_trajectories), ("flight_slot_errors", plot_slot_errors)]
    if dataset is not None and "nearest_distance" in dataset and "reward" in dataset:
        figures.append(("flight_separation", plot_separation))
    return [FigureJob(make, (key,), Path(out_dir), stem, {"run": run}, needs=FLIGHT_FIGURE_VARIABLES[make])
            for stem, make in figures]


#: The variables each flight figure draws (its :class:`~wingwatch.plots.FigureJob`'s ``needs``).
FLIGHT_FIGURE_VARIABLES = {plot_trajectories: _FLIGHT, plot_slot_errors: SLOT_ERROR_VARIABLES,
                           plot_separation: SEPARATION_VARIABLES}


# ---------------------------------------------------------------------------
# animation
# ---------------------------------------------------------------------------
def animate(dataset: xr.Dataset, out_path: str | Path, run: int = 0, fps: int = 15, max_frames: int = 200,
            trail: float = 20.0) -> Path:
    """Animate the formation to a GIF (Pillow) or MP4 (ffmpeg); each marker's shape shows the UAV's status.

    Every UAV keeps its colour of the flight figures; its marker is a circle
    in formation, a square while its link is lost, a cross once faulty and a
    triangle once departed (:func:`uav_status`), and the title lists them.
    Frames are 768 x 672 pixels (6.4 x 5.6 in at :data:`ANIMATION_DPI`).
    The file is written whole or not at all (:func:`~wingwatch.results.completed_file`):
    a Ctrl-C while the frames are drawn keeps an older file of that name.

    Parameters
    ----------
    dataset : xarray.Dataset
        Results with the flight variables.
    out_path : path
        Ending in ``.gif`` or ``.mp4`` (the latter needs ffmpeg on PATH).
    run : int
        Run of a batch to show.
    fps, max_frames : int
        Frame rate and the largest number of frames (samples are skipped evenly).
    trail : float
        Length of the track drawn behind each UAV, s.

    Returns
    -------
    Path
        The file written.
    """
    out = Path(out_path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ScenarioError(f"animation file must end in .gif or .mp4, got {out.name!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ScenarioError("writing .mp4 needs ffmpeg on PATH, which was not found; write a .gif instead")
    if fps < 1 or max_frames < 2 or not 0 <= trail < math.inf:  # (nan fails the comparison)
        raise ScenarioError(f"need fps >= 1, max_frames >= 2 and a finite trail >= 0 s, got fps {fps}, "
                            f"max_frames {max_frames}, trail {trail}")
    ds, caption = _one_run(dataset, run, ("pos_x", "pos_y"))
    times = _times(ds)
    frames = np.unique(np.linspace(0, times.size - 1, min(max_frames, times.size)).astype(int))
    with style():
        fig, draw = _animation_figure(ds, caption, trail, follow=_leader_recorded(dataset))
        animation = FuncAnimation(fig, draw, frames=frames, blit=False)
        out.parent.mkdir(parents=True, exist_ok=True)
        # written under a temporary name, whose suffix (.partial) says nothing of the format: the writers are told
        writer = _GifWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps, extra_args=["-f", "mp4"])
        with completed_file(out) as partial:  # a Ctrl-C mid-animation leaves no truncated file, an older one whole
            animation.save(partial, writer=writer, dpi=ANIMATION_DPI)
    return out


class _GifWriter(PillowWriter):
    """matplotlib's PillowWriter, saving a GIF whatever its file's name: :func:`animate` writes it under the
    temporary name of :func:`~wingwatch.results.completed_file` (``.NAME.gif.partial``), from whose suffix Pillow
    cannot tell the format."""

    def finish(self):
        """Save the frames grabbed as one GIF (``1000 / fps`` ms a frame, looping), none if none was (a Ctrl-C
        during the first frame: matplotlib calls this on the way out)."""
        if self._frames:
            self._frames[0].save(self.outfile, format="GIF", save_all=True, append_images=self._frames[1:],
                                 duration=int(1000 / self.fps), loop=0)


def _animation_figure(ds: xr.Dataset, caption: str, trail: float, follow: bool = True):
    """The animation's figure (fixed layout: re-solving it per frame is slow) and its frame-drawing function;
    ``follow``: whether the view may follow the formation (:func:`_camera`: the leader was recorded)."""
    x, y, times, names = _series(ds, "pos_x"), _series(ds, "pos_y"), _times(ds), np.array(_names(ds))
    heading = _series(ds, "heading") if "heading" in ds else None
    codes, shown = uav_status(ds).values, shown_agents(ds)
    colours = _colours(list(names), shown)
    n_trail = max(1, int(round(trail / max(times[1] - times[0], 1e-12)))) if times.size > 1 else 1
    labelled, camera = names.size <= 12, _camera(ds, x, y) if follow else None
    fig = new_figure((6.4, 5.6), layout="none", column=(6.4, 5.6))  # frames of a fixed size
    ax = fig.add_axes((0.12, 0.16, 0.84, 0.72))
    ax.set(xlabel=GROUND_X, ylabel=GROUND_Y)
    ax.set_aspect("equal", adjustable="box")
    if camera is None:
        xlim, ylim = _track_limits(x, y)
        ax.set(xlim=xlim, ylim=ylim)
    view = None if camera is None else _overview(ax, x, y, colours, labelled)
    trails = [ax.plot([], [], linewidth=0.9, color=c, linestyle=dash, alpha=0.8)[0]
              for c, dash in zip(colours, _dashes(list(names), shown))] if labelled else []
    scatters = _status_scatters(ax, 50 if labelled else 6)
    quiver = ax.quiver(x[0], y[0], np.cos(heading[0]), np.sin(heading[0]), angles="xy", scale=25, width=0.004,
                       color="0.25", zorder=3) if heading is not None and labelled else None
    texts = [ax.text(x[0, j], y[0, j], f"  {name}", fontsize=8.5, va="bottom", clip_on=True)
             for j, name in enumerate(names)] if labelled else []
    clock = ax.set_title("", fontsize=9, loc="left")
    statuses = [_mark_handle(status, False, status) for status in STATUS_MARKERS]
    finish_figure(fig, [], "Formation flight", caption, statuses, columns=len(statuses))

    def draw(k: int):
        xy = np.column_stack([x[k], y[k]])
        _show_status(scatters, xy, codes[k], colours)
        start = max(0, k - n_trail)
        for j, line in enumerate(trails):
            line.set_data(x[start:k + 1, j], y[start:k + 1, j])
        for j, text in enumerate(texts):
            text.set_position(xy[j])
        if quiver is not None:
            quiver.set_offsets(xy)
            quiver.set_UVC(np.cos(heading[k]), np.sin(heading[k]))
        if view is not None:
            _follow(ax, view, *camera[0][k], camera[1])
        clock.set_text(_status_line(times[k], codes[k], names))
        return [*scatters, clock, *trails, *texts]

    return fig, draw


def _camera(ds: xr.Dataset, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float] | None:
    """A view that follows the formation: its centre per record (K, 2) and its half-width (m).

    The centre is that of the box round the leader and the followers' slots
    (P + e_F; none once departed), the half-width 1.5 times the distance of
    the farthest slot from the leader (its 90th percentile over the records,
    so that a short stretch far out does not zoom out the whole animation;
    30 m at least). None (show the
    whole track) when the track is less than six times that wide, or the
    results have no slot errors to place the slots.
    """
    if "slot_error_x" not in ds or "slot_error_y" not in ds:
        return None
    slot_x, slot_y = x + _series(ds, "slot_error_x"), y + _series(ds, "slot_error_y")
    slot_x[:, 0], slot_y[:, 0] = x[:, 0], y[:, 0]  # the leader itself, not its path point
    reach = np.hypot(slot_x - x[:, :1], slot_y - y[:, :1])
    half = max(30.0, 1.5 * float(np.percentile(np.nanmax(reach, axis=1), 90.0)))  # the leader's reach is 0
    xlim, ylim = _track_limits(x, y)
    if max(np.ptp(xlim), np.ptp(ylim)) <= 6.0 * half:
        return None
    centre = [(np.nanmin(v, axis=1) + np.nanmax(v, axis=1)) / 2.0 for v in (slot_x, slot_y)]
    return np.column_stack(centre), half


def _overview(ax: Axes, x: np.ndarray, y: np.ndarray, colours: np.ndarray, every_track: bool) -> Rectangle:
    """An inset (top right) with the whole tracks and the rectangle of the view, which :func:`_follow` moves."""
    inset = ax.inset_axes((0.63, 0.63, 0.35, 0.35), zorder=5)
    for j in range(x.shape[1] if every_track else 1):
        inset.plot(x[:, j], y[:, j], color=colours[j], linewidth=0.6)
    xlim, ylim = _track_limits(x, y)
    inset.set(xlim=xlim, ylim=ylim, xticks=[], yticks=[], anchor="NE")
    inset.set_aspect("equal", adjustable="box")
    inset.grid(False)
    return inset.add_patch(Rectangle((x[0, 0], y[0, 0]), 0.0, 0.0, fill=False, edgecolor="k", linewidth=1.0))


def _follow(ax: Axes, view: Rectangle, cx: float, cy: float, half: float) -> None:
    """Centre the view on (cx, cy), ``half`` m each way, and move its rectangle in the overview."""
    ax.set(xlim=(cx - half, cx + half), ylim=(cy - half, cy + half))
    view.set_bounds(cx - half, cy - half, 2.0 * half, 2.0 * half)


def _status_line(t: float, codes: np.ndarray, names: np.ndarray) -> str:
    """'t = 42.0 s   faulty: F1   departed: F2' (at most five names per status)."""
    parts = [f"t = {t:.1f} s"]
    for code, status in enumerate(_STATUS[1:], start=1):
        chosen = names[codes == code]
        if chosen.size:
            more = f" +{chosen.size - 5}" if chosen.size > 5 else ""
            parts.append(f"{status}: {', '.join(chosen[:5])}{more}")
    return "   ".join(parts)
