"""Drawing primitives: an empty figure on its own Agg canvas, a grid of one panel per UAV, a quantity's line in its
role (or a band's mean and spread), and the rules that keep round-off from being drawn as a signal.

Every figure module starts its figures with :func:`new_figure`. The helpers report whether they drew data
(:func:`report_data`), which the writers read (:func:`draws_data`) so as not to write a figure of empty panels.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Iterable, Sequence

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from wingwatch.plots.appearance import EVENT_FONT_SIZE, LABEL_BOX, ROLE, TIME_LABEL, current_settings

__all__ = ["NUMERICAL_ZERO", "MIN_RELATIVE_SPAN", "DENSE_REVERSALS", "DENSE_REFERENCE", "DENSE_ESTIMATE",
           "COLUMN_HEIGHT", "new_figure", "shows_signal", "report_data", "draws_data", "without_round_off",
           "note_round_off",
           "agent_axes", "agent_figure", "draw_role", "in_first_column", "floor_spans", "overlay_styles",
           "shared_y_groups"]


_AGENT_PANEL_SIZE = (7.0, 4.6)  # inches: a double-column figure with 2 x 2 panels
_COLUMN_PANEL_HEIGHT = 1.3  # inches: a panel of a single-column figure of one panel per agent, one above another

#: Values below this (in the variable's unit) are round-off: a panel of them is drawn as a flat zero.
NUMERICAL_ZERO = 1e-9

#: Smallest y-span of a panel, as a fraction of the largest span in its figure.
MIN_RELATIVE_SPAN = 1e-3

#: A line with more direction reversals than this is "dense": its reference is drawn thin, on top.
DENSE_REVERSALS = 100

#: Line properties replacing a role's for dense traces: a thin reference over a translucent estimate.
DENSE_REFERENCE = {"linewidth": 0.5, "zorder": 2.7}
DENSE_ESTIMATE = {"linewidth": 1.1, "alpha": 0.7}


def new_figure(size: tuple[float, float], layout: str = "constrained",
               column: tuple[float, float] | None = None) -> Figure:
    """An empty figure of ``size`` (width, height in inches) on its own Agg canvas; every figure module's start.

    No pyplot: nothing is displayed, the global backend is left alone and
    no registry keeps the figure alive, so that figures can be drawn in
    worker processes.

    Parameters
    ----------
    size : (float, float)
        Width and height in inches of the page-wide figure.
    layout : str
        matplotlib's layout engine: "none" for a fixed layout (an
        animation's, which would be solved again per frame).
    column : (float, float), optional
        Width and height of the figure when single-column figures are
        drawn (:func:`~wingwatch.plots.figure_settings`); default a column wide and
        :data:`COLUMN_HEIGHT` of ``size``'s height (the text shrinks less
        than the width).

    Returns
    -------
    matplotlib.figure.Figure
    """
    settings = current_settings()
    if settings.column:
        size = column or (settings.width, COLUMN_HEIGHT * size[1])
    fig = Figure(figsize=size, layout=layout)
    FigureCanvasAgg(fig)
    return fig


#: Height of a single-column figure, as a share of the page-wide one's, where its module gives none.
COLUMN_HEIGHT = 0.8


def agent_figure(n_agents: int) -> Figure:
    """An empty figure for one panel per agent (:func:`agent_axes`): 2 x 2 panels in ``_AGENT_PANEL_SIZE``,
    taller by as much per row beyond two, so that twelve panels (six rows) are not squeezed into one
    double-column height, where their y labels ran into each other; a column wide, ``_COLUMN_PANEL_HEIGHT``
    per row and the room of the title and legend."""
    rows, _ = _agent_grid(n_agents)
    width, height = _AGENT_PANEL_SIZE
    titles = 0.45 if current_settings().titles else 0.0
    return new_figure((width, height * max(rows, 2) / 2),
                      column=(current_settings().width, _COLUMN_PANEL_HEIGHT * rows + 0.75 + titles))


def _agent_grid(n_agents: int) -> tuple[int, int]:
    """Rows and columns of one panel per agent: two columns, one for a single agent, and for up to four in a
    single-column figure (panels 1.5 in wide left too little room beside their y labels)."""
    n_cols = 1 if n_agents == 1 or (current_settings().column and n_agents <= 4) else 2
    return math.ceil(n_agents / n_cols), n_cols


def agent_axes(fig: Figure, n_agents: int, share_y: bool = False) -> list[Axes]:
    """One panel per agent on a grid of :func:`_agent_grid`, sharing the time axis (and y with ``share_y``)."""
    n_rows, n_cols = _agent_grid(n_agents)
    grid = fig.subplots(n_rows, n_cols, sharex=True, sharey=share_y, squeeze=False)
    axes = list(grid.ravel())
    for ax in axes[n_agents:]:
        ax.remove()
    for ax in axes[:n_agents][-n_cols:]:
        ax.xaxis.set_tick_params(labelbottom=True)
        ax.set_xlabel(TIME_LABEL)
    return axes[:n_agents]


def in_first_column(ax: Axes) -> bool:
    """Whether ``ax`` is in the first column of its grid (where a shared y-axis is labelled)."""
    return ax.get_subplotspec().is_first_col()


def draw_role(ax: Axes, time: np.ndarray, da: xr.DataArray, role: str, label: str, data: bool = True,
              **overrides) -> bool:
    """Plot ``da`` over ``time`` with the ``role``'s line (``overrides`` replacing some): the line, or mean and band.

    Returns whether the line shows data (:func:`shows_signal`), as reported on ``ax`` (:func:`report_data`);
    never for a line that is no data (``data`` False: the zero fault of a UAV without one).
    """
    kw = {**ROLE[role], **overrides}
    if "run" in da.dims:
        values = da.transpose("run", "time").values
        low, high = np.percentile(values, [5.0, 95.0], axis=0)
        if not np.array_equal(low, high):  # no band for a signal equal in every run (the injected fault)
            ax.fill_between(time, low, high, color=kw["color"], alpha=0.22, linewidth=0, zorder=kw["zorder"] - 0.1,
                            label=f"{label}, 5-95 %")
        ax.plot(time, values.mean(axis=0), label=label, **kw)
    else:
        values = da.transpose("time").values
        ax.plot(time, values, label=label, **kw)
    return report_data(ax, data and shows_signal(values))


def shows_signal(values) -> bool:
    """Whether a line of ``values`` shows data: it has a finite value, and is not round-off (values all below
    :data:`NUMERICAL_ZERO` in magnitude, not all zero).

    An exact zero is a value: the input of a run without input, drawn in
    its inputs figure. Values of 1e-13 are the round-off of one (the fault
    estimates of the ``collision`` scenario), which :func:`floor_spans`
    draws as a flat zero, not as a signal.

    Examples
    --------
    >>> shows_signal(np.zeros(3)), shows_signal(np.array([0.0, -3e-13])), shows_signal(np.array([np.nan, 2.0]))
    (True, False, True)
    """
    values = np.asarray(values, dtype=float)
    finite = np.abs(values[np.isfinite(values)])
    return bool(finite.size) and bool(finite.max() >= NUMERICAL_ZERO or not finite.any())


#: What the plotting helpers reported of each axes (:func:`report_data`): whether they drew data on it.
_DATA_DRAWN: weakref.WeakKeyDictionary[Axes, bool] = weakref.WeakKeyDictionary()


def report_data(ax: Axes, drawn: bool) -> bool:
    """Record that a plotting helper drew data on ``ax`` (``drawn``: a line or points of the results), or drew
    none (an empty panel); return ``drawn``.

    An axes on which any helper drew data keeps it. :func:`draws_data` reads the records of a figure's axes;
    every figure module's helpers report here (a campaign panel without values, J below its axis: none).
    """
    _DATA_DRAWN[ax] = _DATA_DRAWN.get(ax, False) or bool(drawn)
    return drawn


def draws_data(fig: Figure) -> bool:
    """Whether ``fig`` shows data: False when its helpers reported on its axes (:func:`report_data`) and drew
    data on none.

    The writers do not save a figure that draws no data (:func:`~wingwatch.plots.save_drawn`): the fault figure of the
    ``collision`` scenario, which has no fault and whose estimates are round-off, was four empty panels. A
    figure whose helpers report nothing (the health timeline, the flight figures) draws data.
    """
    reports = [_DATA_DRAWN[ax] for ax in fig.get_axes() if ax in _DATA_DRAWN]
    return not reports or any(reports)


def overlay_styles(references: Iterable[xr.DataArray]) -> tuple[dict, dict]:
    """Line overrides (reference, estimate) for drawing estimates against ``references``: none unless one is dense.

    One figure's references (a quantity's line in every panel) share one
    style, the dense one if any of them is dense, so that the legend's
    single entry for the quantity shows how each panel draws it.
    """
    dense = any(_is_dense(reference) for reference in references)
    return (dict(DENSE_REFERENCE), dict(DENSE_ESTIMATE)) if dense else ({}, {})


def _is_dense(reference: xr.DataArray) -> bool:
    """Whether ``reference`` (the mean of a batch's runs) reverses its direction more than DENSE_REVERSALS times."""
    values = reference.mean("run") if "run" in reference.dims else reference
    steps = np.sign(np.diff(values.values))
    steps = steps[steps != 0]
    return np.count_nonzero(steps[1:] != steps[:-1]) > DENSE_REVERSALS


def shared_y_groups(axes: Sequence[Axes]) -> list[list[Axes]]:
    """The axes grouped by shared y-axis, in order (each axes alone when none is shared)."""
    groups: dict[frozenset, list[Axes]] = {}
    for ax in axes:
        key = frozenset(id(a) for a in ax.get_shared_y_axes().get_siblings(ax))
        groups.setdefault(key, []).append(ax)
    return list(groups.values())


def floor_spans(axes: Sequence[Axes]) -> None:
    """Give every panel a y-span of at least MIN_RELATIVE_SPAN of the figure's largest, and round-off a flat zero.

    A panel whose values all lie below NUMERICAL_ZERO (an estimate that is
    zero up to round-off) gets the figure's largest span around 0, or
    (-1, 1) when every panel is zero, and says so.
    """
    groups = [(group, _data_range(group)) for group in shared_y_groups(axes)]
    spans = [high - low for _, (low, high) in groups if math.isfinite(high - low)]
    largest = max(spans, default=0.0)
    for group, (low, high) in groups:
        if not math.isfinite(high - low):
            continue
        if max(abs(low), abs(high)) < NUMERICAL_ZERO:
            half = 0.5 * largest if largest >= NUMERICAL_ZERO else 1.0
            group[0].set_ylim(-half, half)
            for ax in group:
                note_round_off(ax)
        elif high - low < MIN_RELATIVE_SPAN * largest:
            centre = 0.5 * (low + high)
            group[0].set_ylim(centre - 0.5 * MIN_RELATIVE_SPAN * largest, centre + 0.5 * MIN_RELATIVE_SPAN * largest)


def without_round_off(values: np.ndarray, floor: float = NUMERICAL_ZERO) -> np.ndarray:
    """``values`` with those of magnitude below ``floor`` (round-off, default :data:`NUMERICAL_ZERO`) as NaN.

    The rule of the fault panels for a line of its own, on a logarithmic
    axis (the flight slot errors): round-off is not drawn as a signal.

    Examples
    --------
    >>> without_round_off(np.array([2.0, 3e-10, 0.0, -1e-3]))
    array([ 2.e+00,     nan,     nan, -1.e-03])
    """
    values = np.asarray(values, dtype=float)
    return np.where(np.abs(values) < floor, np.nan, values)


def note_round_off(ax: Axes, who: Sequence[str] = (), floor: float = NUMERICAL_ZERO) -> None:
    """Say at the bottom left of ``ax`` that its values (those of the lines ``who``, say "L") below ``floor`` are
    zero to round-off, and so not drawn as a signal (:func:`floor_spans`, :func:`without_round_off`).

    The note lies in the white box of the event labels, over the mark lines (of events at 10 and 20 s, say).
    """
    prefix = f"{', '.join(who)}: " if who else ""
    ax.text(0.01, 0.03, f"{prefix}zero to round-off (all |values| < {floor:.0e})",
            transform=ax.transAxes, fontsize=EVENT_FONT_SIZE, color="#555555", zorder=6, bbox=LABEL_BOX)


def _data_range(axes: Sequence[Axes]) -> tuple[float, float]:
    """Smallest and largest y of the data drawn on ``axes`` (inf, -inf for none)."""
    lows = [ax.dataLim.y0 for ax in axes if np.isfinite(ax.dataLim.y0)]
    highs = [ax.dataLim.y1 for ax in axes if np.isfinite(ax.dataLim.y1)]
    return min(lows, default=math.inf), max(highs, default=-math.inf)
