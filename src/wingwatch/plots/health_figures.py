"""The health monitor's figures: the health state of every UAV over time (a timeline of bars, or one image of a
whole large formation) and the detection statistic J against its threshold J_th.

They draw the monitor's ``health`` variable at its evaluation instants (``health_time``), and J recomputed from
the estimates (:func:`wingwatch.plots.readback.detection_statistic`); apart from the figures of the estimation
(:mod:`wingwatch.plots.estimation_figures`).
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MaxNLocator

from wingwatch.plots.appearance import ESTIMATE_COLOUR, EVENT_FONT_SIZE, TIME_LABEL, current_settings, style
from wingwatch.plots.data import (TimeWindow, agent_title, axis_unit, cut_to_window, keep_shown_agents, one_run,
                                  require_figure_variables, shown_agents)
from wingwatch.plots.drawing import agent_axes, agent_figure, in_first_column, new_figure, report_data
from wingwatch.plots.events import figure_marks
from wingwatch.plots.finishing import finish_figure
from wingwatch.plots.marks import BAR_HALF_HEIGHT, LEFT_STYLE, MarkedPanel, decorate_panels, mark_events
from wingwatch.plots.readback import detection_statistic, evaluations_within
from wingwatch.results import agent_fault_onsets

__all__ = ["HEALTH_STYLE", "OVERVIEW_COLOURS", "plot_health_timeline", "plot_health_overview",
           "plot_detection_statistic"]


#: Health states of the timeline, by the ``flag_meanings`` of the health variable: light to dark
#: (nominal, degraded, faulty; apart in grayscale and for colour-vision deficiencies), and
#: hatched for a UAV that left.
HEALTH_STYLE = {
    "nominal": {"facecolor": "#C6DBEF"},
    "degraded": {"facecolor": "#E08214"},
    "faulty": {"facecolor": "#7F3B08"},
    "left": {"facecolor": "white", "edgecolor": "#777777", "hatch": "////", "linewidth": 0.0},
}


def plot_health_timeline(ds: xr.Dataset, *, title: str = "Health timeline", run: int = 0,
                         window: TimeWindow | None = None) -> Figure:
    """The health state of every UAV over time (nominal, degraded, faulty, left), with events.

    Needs the ``health`` variable written by the health monitor. Each UAV's
    row is a bar in the colour of its state (:data:`HEALTH_STYLE`), each
    evaluation's over the period it judges, from the evaluation before it to
    its own instant (the bars span the run, from 0 to its end); its fault
    onset and detection are marked on its own row. The legend lists every
    state.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``health`` over (health_time, agent).
    title : str
        Figure title, e.g. "Health timeline without wind".
    run : int
        Batch only: run position.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    ds, caption, period, meanings = _health_of_one_run(ds, "plot_health_timeline", run, window)
    ds, caption = keep_shown_agents(ds, caption, shown_agents(ds))
    health = ds["health"]
    agents = [str(a) for a in ds["agent"].values]
    t = np.asarray(ds["health_time"].values, dtype=float)
    with style():
        fig = new_figure((7.0, 1.2 + 0.55 * len(agents)), column=(current_settings().width, 1.5 + 0.5 * len(agents)))
        ax = fig.subplots()
        for row, agent in enumerate(agents):
            for code, spans in _state_spans(t, health.sel(agent=agent).values.astype(int), period).items():
                meaning = meanings[code] if 0 <= code < len(meanings) else str(code)
                ax.broken_barh(spans, (row - BAR_HALF_HEIGHT, 2 * BAR_HALF_HEIGHT), zorder=1.0,
                               **HEALTH_STYLE.get(meaning, {"facecolor": "#999999"}))
        ax.set_yticks(range(len(agents)), [agent_title(a) for a in agents])
        ax.set_ylim(len(agents) - 0.5, -0.75)  # room above the first row for its labels
        ax.set_xlabel(TIME_LABEL)
        ax.grid(False, axis="y")
        mark_events([MarkedPanel(ax, None, rows={agent: row for row, agent in enumerate(agents)})],
                    figure_marks(ds, agents, (t[0] - period, t[-1])))
        states = [Patch(**HEALTH_STYLE.get(meaning, {"facecolor": "#999999"}), label=_health_label(meaning, health))
                  for meaning in meanings]
        return finish_figure(fig, [ax], title, caption, states)


def _health_of_one_run(ds: xr.Dataset, figure: str, run: int, window: TimeWindow | None
                       ) -> tuple[xr.Dataset, str, float, list[str]]:
    """What both health figures draw: run ``run`` of ``ds`` within ``window``, its caption, the monitor's
    evaluation period (s, from the whole record) and the meaning of each ``health`` code (``flag_meanings``)."""
    require_figure_variables(ds, ("health",), figure, time_dim="health_time")
    period = _evaluation_period(np.asarray(ds["health_time"].values, dtype=float))
    ds, caption = one_run(ds, run)
    ds = cut_to_window(ds, window)
    if window is not None:
        ds = evaluations_within(ds, ds, window)
    meanings = str(ds["health"].attrs.get("flag_meanings", " ".join(HEALTH_STYLE))).split()
    return ds, caption, period, meanings


#: What a health state of the monitor's timeline means, for the legend: ``{fraction}`` the ``degraded_fraction``
#: attribute of the ``health`` variable (wingwatch.health.HEALTH_STATE_RULES).
#: J and J_th in math text, as the detection statistic's legend writes them (a literal "J_th" read as TeX source).
_HEALTH_LABELS = {"degraded": "degraded: $J$ > {fraction:g} $J_{{th}}$ or radio lost",
                  "faulty": "faulty: detected or collided"}


def _health_label(meaning: str, health: xr.DataArray) -> str:
    """The legend's label of the health state ``meaning``: what puts a UAV in it, where the results say (results
    written before the ``degraded_fraction`` attribute give the state's name alone)."""
    if meaning not in _HEALTH_LABELS or "degraded_fraction" not in health.attrs:
        return meaning
    return _HEALTH_LABELS[meaning].format(fraction=float(health.attrs["degraded_fraction"]))


#: Colour of each health state in the formation's overview (:func:`plot_health_overview`), an image, which cannot
#: hatch a cell: those of :data:`HEALTH_STYLE`, and for "left" the grey that shades a departed UAV's panels.
OVERVIEW_COLOURS = {**{state: look["facecolor"] for state, look in HEALTH_STYLE.items()},
                    "left": LEFT_STYLE["facecolor"]}


def plot_health_overview(ds: xr.Dataset, *, title: str = "Health of every UAV", run: int = 0,
                         window: TimeWindow | None = None) -> Figure:
    """The health state of every UAV of the formation over time, as one image: a row per UAV, by index.

    The other figures draw 12 UAVs of a large formation (:func:`shown_agents`); this one draws all of them, the
    recorded ``health`` codes as they are (a cell per evaluation, over the period it judges, (t - period, t], as
    in :func:`plot_health_timeline`), in the colours of :data:`OVERVIEW_COLOURS`, with each UAV's fault onset
    marked on its row. ``wingwatch run`` writes it for more than :data:`~wingwatch.plots.MAX_AGENT_PANELS` UAVs.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``health`` over (health_time, agent).
    title : str
        Figure title, e.g. "Health of every UAV with wind".
    run : int
        Batch only: run position.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    ds, caption, period, meanings = _health_of_one_run(ds, "plot_health_overview", run, window)
    health = ds["health"].transpose("agent", "health_time")
    t, agents = np.asarray(ds["health_time"].values, dtype=float), [str(a) for a in ds["agent"].values]
    colours = ListedColormap([OVERVIEW_COLOURS.get(m, "#999999") for m in meanings])
    with style():
        fig = new_figure((7.0, 4.2), column=(current_settings().width, 3.4))
        ax = fig.subplots()
        ax.imshow(health.values.astype(int), cmap=colours, vmin=-0.5, vmax=len(meanings) - 0.5, aspect="auto",
                  interpolation="nearest", extent=(t[0] - period, t[-1], len(agents) - 0.5, -0.5), gid="health")
        _mark_onsets(ax, ds, t[0] - period, t[-1])
        ax.yaxis.set_major_locator(MaxNLocator(nbins=8, integer=True))
        ax.yaxis.set_major_formatter(FuncFormatter(
            lambda row, _: agents[int(row)] if 0 <= int(row) < len(agents) else ""))
        ax.set(xlabel=TIME_LABEL, ylabel=f"UAV ({len(agents)}, by index)")
        ax.grid(False)
        states = [Patch(facecolor=OVERVIEW_COLOURS.get(m, "#999999"), label=m) for m in meanings]
        onset = Line2D([], [], linestyle="none", marker="|", markersize=8, color="k", label="fault onset")
        return finish_figure(fig, [ax], title, caption, [*states, onset])


def _mark_onsets(ax: Axes, ds: xr.Dataset, start: float, end: float) -> None:
    """A tick on each UAV's row (its position in ``ds``) at its fault onset (the earliest of its channels,
    :func:`~wingwatch.results.agent_fault_onsets`) between ``start`` and ``end`` (s)."""
    onsets = np.asarray(agent_fault_onsets(ds).values if "fault_onset" in ds else [], dtype=float).reshape(-1)
    rows = np.flatnonzero((onsets >= start) & (onsets <= end))
    ax.scatter(onsets[rows], rows, marker="|", s=40, color="k", linewidths=1.2, zorder=3, gid="fault onsets")


def _evaluation_period(instants: np.ndarray) -> float:
    """The health monitor's period (s) from all its evaluation ``instants``: their spacing, or the first instant
    of a run it evaluated once (its first evaluation is at t = period)."""
    return float(np.median(np.diff(instants))) if instants.size > 1 else float(instants[0])


def _state_spans(t: np.ndarray, codes: np.ndarray, period: float) -> dict[int, list[tuple[float, float]]]:
    """(start, duration) in s of each stretch of equal state, by state.

    The monitor's evaluation at t judges the records up to t (J over the
    window ending at t), the last ``period`` s of them first: its state is
    drawn over (t - period, t], from the evaluation before it (the first from
    t - ``period``), so that the bars end with the run, not a period after.
    """
    starts = np.append(t[0] - period, t[:-1])
    change = np.flatnonzero(np.diff(codes)) + 1
    spans: dict[int, list[tuple[float, float]]] = {}
    for first, last in zip(np.append(0, change), np.append(change, codes.size) - 1):
        spans.setdefault(int(codes[first]), []).append((float(starts[first]), float(t[last] - starts[first])))
    return spans


def plot_detection_statistic(ds: xr.Dataset, *, title: str = "Detection statistic and threshold", run: int = 0,
                             window: TimeWindow | None = None) -> Figure:
    """The health monitor's detection statistic J(t) against its threshold J_th, one panel per UAV.

    J is recomputed from f_hat by :func:`detection_statistic` (the monitor
    does not record it) and drawn on a logarithmic axis, with each UAV's
    fault onset and detection marked and departed UAVs shaded.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``f_hat`` and the health monitor's ``health`` variable.
    title : str
        Figure title, e.g. "Detection statistic and threshold without wind".
    run : int
        Batch only: run position.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    require_figure_variables(ds, ("f_hat",), "plot_detection_statistic")
    require_figure_variables(ds, ("health",), "plot_detection_statistic", time_dim="health_time")
    records, caption = one_run(ds, run)
    records = cut_to_window(records, window)
    records, caption = keep_shown_agents(records, caption, shown_agents(records))
    shown = records["agent"].values
    statistic = detection_statistic(ds.sel(agent=shown), run)  # of the UAVs shown: J is each UAV's own
    ds = records
    statistic = evaluations_within(statistic, ds, window).sel(agent=shown)
    threshold = statistic.attrs["threshold"]
    agents = [str(a) for a in ds["agent"].values]
    times = np.asarray(statistic["health_time"].values, dtype=float)
    levels = _threshold_levels(ds, times)
    highest = threshold if levels is None else max(threshold, float(np.nanmax(levels)))
    with style():
        fig = agent_figure(len(agents))
        axes = agent_axes(fig, len(agents), share_y=True)
        for ax, agent in zip(axes, agents):
            ax.plot(times, statistic.sel(agent=agent).values, color=ESTIMATE_COLOUR, linewidth=0.9, zorder=2.5,
                    label=_statistic_label(statistic))
            _draw_threshold(ax, threshold, levels, times, statistic.attrs["threshold_method"])
            ax.set_yscale("log")
            ax.set_title(agent_title(agent))
            if in_first_column(ax):
                ax.set_ylabel(f"$J$ ({axis_unit(ds['f_hat'], 'model units')})")
        low = _log_floor(statistic.values, threshold if levels is None else float(np.nanmin(levels)))
        axes[0].set_ylim(0.7 * low, 1.6 * max(float(statistic.max()), highest))
        bottom = axes[0].get_ylim()[0]
        for ax, agent in zip(axes, agents):
            largest = float(statistic.sel(agent=agent).max())
            if not report_data(ax, largest >= bottom):  # the points of J at or above the axis' bottom are drawn
                ax.text(0.01, 0.03, f"J below the axis throughout (max {largest:.1e})", transform=ax.transAxes,
                        fontsize=EVENT_FONT_SIZE, color="#555555", zorder=6)
        decorate_panels([MarkedPanel(ax, agent) for ax, agent in zip(axes, agents)], ds, floor=False)
        return finish_figure(fig, axes, title, caption)


def _threshold_levels(ds: xr.Dataset, times: np.ndarray) -> np.ndarray | None:
    """J_th at each drawn evaluation instant ``times`` (s) where the monitor recomputed it after a change of the
    graph or gains (``health_threshold``), else None: the threshold is the ``health`` attribute throughout."""
    if "health_threshold" not in ds:
        return None
    return ds["health_threshold"].sel(health_time=times).values.astype(float)


def _draw_threshold(ax, threshold: float, levels: np.ndarray | None, times: np.ndarray, method: str) -> None:
    """J_th on a panel: a horizontal line, or the recomputed levels as steps from the instants they hold."""
    line = {"color": "#000000", "linestyle": (0, (5, 2)), "linewidth": 1.1, "zorder": 3.0}
    if levels is None:
        ax.axhline(threshold, label=f"threshold $J_{{th}}$ = {threshold:.3g} ({method})", **line)
    else:
        ax.step(times, levels, where="post", label=f"threshold $J_{{th}}$ ({method}; {threshold:.3g} at the start, "
                f"recomputed after graph changes)", **line)


def _log_floor(values: np.ndarray, threshold: float) -> float:
    """Bottom of J's log axis: its smallest positive value, but at most three decades below J_th."""
    positive = values[values > 0]
    return max(float(positive.min()) if positive.size else threshold, 1e-3 * threshold)


def _statistic_label(statistic: xr.DataArray) -> str:
    """Legend label of J: what it is, for the threshold method in force."""
    if statistic.attrs["threshold_method"] == "peak":
        what = r"$J = |\hat f|$"
    else:
        what = rf"$J$ = RMS of $\hat f$ over the last {statistic.attrs['window']:g} s"
    return what if statistic.attrs["window_source"] == "scenario" else f"{what} (default window)"
