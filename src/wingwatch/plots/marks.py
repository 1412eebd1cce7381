"""The marks of instants on the time axes: a vertical line at each fault onset, detection and event, a label
beside it (or a number and its key in the legend), a tick for an event whose label is dropped, and the shading
of a UAV's panels from its departure on.

Each event is labelled once, on its UAV's panel (a formation event on the first panel), by one rule
(:func:`_label_marks`): just after its line, else just before it where it would run past the axes, or where
another mark's line (even one a fraction of a second away) would lie between the label and its line or nearer
to the label than its own, else as a number at its line whose key ("① F3 link restored (140 s)") ends the
legend; labels that would overlap are moved down a row. Of more than :data:`MAX_EVENT_LABELS` instants, the most
important keep their labels. On the health timeline, a UAV's own marks (onset, detection) lie over its row's bar
with a white edge, and their labels beside the detection's triangle, in the gap above the row.

Apart from which events there are (:mod:`wingwatch.plots.events`): this is how they are drawn, the same in the
paper figures, the health timeline and the flight figures (:func:`mark_times`).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace

import xarray as xr
from matplotlib import patheffects
from matplotlib.axes import Axes

from wingwatch.formatting import counted
from wingwatch.plots.appearance import EVENT_FONT_SIZE, LABEL_BOX, LABEL_PAD, OKABE_ITO
from wingwatch.plots.data import time_values
from wingwatch.plots.drawing import floor_spans, shared_y_groups
from wingwatch.plots.events import EventMark, departure_times, event_label, figure_marks

__all__ = ["MARK_STYLE", "LEFT_LABEL", "LEFT_STYLE", "MARK_ORDER", "MAX_EVENT_LABELS", "EVENT_RANK", "MINOR_TICK",
           "MARK_HALO", "ONSET_RAISE", "EVENT_KEY", "unlabelled_note", "mark_times",
           "BAR_HALF_HEIGHT", "MarkedPanel", "decorate_panels", "mark_events", "LineHalo"]


#: Vertical marks on the time axes, in their fixed legend order after the plotted data. A
#: detection has its own colour and a triangle at the top, apart from the fault onset before it.
MARK_STYLE = {
    "fault onset": {"color": "#555555", "linestyle": "--", "linewidth": 0.9},
    "detection": {"color": OKABE_ITO[3], "linestyle": "-.", "linewidth": 1.0, "marker": "v", "markevery": [1],
                  "markersize": 4.5},
    "event": {"color": "#888888", "linestyle": ":", "linewidth": 0.9},
}

#: Legend label and look of the shading over a UAV's panels from its departure on.
LEFT_LABEL = "left the formation"
LEFT_STYLE = {"facecolor": "#BDBDBD", "alpha": 0.55, "linewidth": 0.0, "zorder": 4.0}

#: Legend order of the marks, after the plotted data.
MARK_ORDER = (*MARK_STYLE, LEFT_LABEL)

_EVENT_ROW_HEIGHT = 9.0  # points between staggered rows of event labels


@dataclass(frozen=True)
class MarkedPanel:
    """An axes and the UAV it shows (None: all of them, one row each as given by ``rows``).

    ``labelled``: whether event labels go on it (the top row of a grid of panels).
    """

    ax: Axes
    agent: str | None
    labelled: bool = True
    rows: Mapping[str, int] = field(default_factory=dict)

    def shows(self, mark: EventMark) -> bool:
        return not mark.own_panel or self.agent is None or mark.agent == self.agent


def decorate_panels(panels: Sequence[MarkedPanel], ds: xr.Dataset, marks: Sequence[EventMark] | None = None,
                    departures: Mapping[str, float] | None = None, floor: bool = True) -> None:
    """Finish the data panels: a minimum y-span (with ``floor``), the marks (default: those of ``ds``), and
    each departed UAV's panels shaded from its departure on, labelled "left"."""
    if floor:
        floor_spans([panel.ax for panel in panels])
    agents = [panel.agent for panel in panels if panel.agent is not None]
    departures = departure_times(ds) if departures is None else departures
    start, end = (float(t) for t in time_values(ds)[[0, -1]])
    left = [EventMark(t, "event", "left", agent, own_panel=True, joins=False) for agent, t in departures.items()
            if agent in agents and start <= t < end]  # a departure before a window's start: shaded, not marked
    mark_events(panels, [*(figure_marks(ds, agents) if marks is None else marks), *left])
    _shade_departures(panels, departures, start, end)


def mark_events(panels: Sequence[MarkedPanel], marks: Sequence[EventMark], drawn_agents: Collection[str] = ()) -> None:
    """Draw the marks on the panels that show them, and label each event once.

    An agent's fault onset and detection go on its own panel only (its own
    row of a timeline); the other events on every panel. An event is
    labelled on its agent's panel, or, for one of the whole formation or of
    an agent without a panel, on the first labelled panel, by the one rule
    of :func:`_label_marks`; the plot gets headroom for the labels. Of more
    than :data:`MAX_EVENT_LABELS` instants to label, the most important keep
    their labels and lines (:func:`_most_important`: those of the UAVs drawn,
    the panels' and the rows' and any in ``drawn_agents``, first), the others
    are ticks at the top (:func:`_minor_tick`), which the legend counts.
    """
    shown = {panel.agent for panel in panels}
    first = next((panel for panel in panels if panel.labelled), None)
    drawn = {panel.ax: [mark for mark in marks if panel.shows(mark)] for panel in panels}
    labelled = {panel.ax: [mark for mark in drawn[panel.ax] if mark.text and panel.labelled and (
        panel.agent is None or mark.agent == panel.agent or (mark.agent not in shown and panel is first))]
        for panel in panels}
    drawn_agents = {*drawn_agents, *(agent for panel in panels for agent in (panel.agent, *panel.rows) if agent)}
    dropped, unlabelled = _most_important(labelled, drawn_agents)
    lines = {}
    for panel in panels:
        at: dict[tuple, list[EventMark]] = {}
        for mark in drawn[panel.ax]:
            at.setdefault((mark.time, mark.kind, panel.rows.get(mark.agent)), []).append(mark)
        minor = {key for key, group in at.items() if all(_event_key(mark) in dropped for mark in group)}
        for key, group in at.items():  # one line for the events of a kind at one instant
            (_minor_tick if key in minor else _mark_line)(panel, group[0])
        lines[panel.ax] = sorted({(key[0], _mark_row(panel, group[0])) for key, group in at.items()
                                  if key not in minor}, key=lambda line: (line[0], -1 if line[1] is None else line[1]))
    if any(labelled.values()):  # lay the figure out first: the labels are placed by the panels' drawn widths
        panels[0].ax.get_figure().get_layout_engine().execute(panels[0].ax.get_figure())
    _add_headroom({panel.ax: _label_marks(panel, labelled[panel.ax], lines[panel.ax]) for panel in panels})
    if dropped:  # after the numbered marks' keys, the last entry of the legend (_legend_entries)
        panels[-1].ax.plot([], [], linestyle="none", gid=EVENT_KEY, label=unlabelled_note(unlabelled),
                           **_MINOR_KEY)


#: Most instants a figure labels (beside their lines, or numbered with a key in the legend): a run of 200 UAVs
#: with 68 collisions and 48 departures numbered 48 of them, a legend taller than the figure, whose layout then
#: collapsed; the others' lines are drawn unlabelled (:func:`_most_important`).
MAX_EVENT_LABELS = 8

#: Rank of the events that keep their labels where there are more than :data:`MAX_EVENT_LABELS` (lowest first, then
#: the earliest), by their text; a fault onset and a detection come first, by their kind, and an event of
#: ``attrs["events"]`` (a text of its own) after the gain redesigns.
EVENT_RANK = {"redesign": 1, "gains uncertified": 1, "link loss": 3, "link restored": 3, "left": 4, "departure": 5,
              "collision": 6}


def _event_rank(mark: EventMark) -> int:
    return {"fault onset": -1, "detection": 0}.get(mark.kind, EVENT_RANK.get(mark.text, 2))


def _most_important(labelled: dict[Axes, list[EventMark]], drawn_agents: Collection[str]) -> tuple[set[tuple], int]:
    """Keep in ``labelled`` (the marks to label on each panel) the labels of the :data:`MAX_EVENT_LABELS` most
    important instants of the figure, each the marks one label joins (:func:`_label_marks`).

    Those of the UAVs drawn (``drawn_agents``) and of the whole formation come first, then by
    :data:`EVENT_RANK`, then the earliest. Returns the events whose labels are dropped (:func:`_event_key`), drawn
    as ticks (:func:`_minor_tick`), and how many events they are (:func:`_one_event`: a collision's two rows
    are one), which the legend counts (:func:`unlabelled_note`).
    """
    groups: dict[tuple, list[EventMark]] = {}
    for ax, marks in labelled.items():
        for k, mark in enumerate(marks):
            groups.setdefault((ax, mark.time, -1 if mark.joins else k), []).append(mark)
    if len(groups) <= MAX_EVENT_LABELS:
        return set(), 0

    def importance(key) -> tuple:
        group = groups[key]
        drawn = any(mark.agent is None or mark.agent in drawn_agents for mark in group)
        return not drawn, min(map(_event_rank, group)), key[1]

    kept = {id(mark) for key in sorted(groups, key=importance)[:MAX_EVENT_LABELS] for mark in groups[key]}
    unlabelled = [mark for marks in labelled.values() for mark in marks if id(mark) not in kept]
    for ax, marks in labelled.items():
        labelled[ax] = [mark for mark in marks if id(mark) in kept]
    return {_event_key(mark) for mark in unlabelled}, len({_one_event(mark) for mark in unlabelled})


def _event_key(mark: EventMark) -> tuple:
    """One event row, whichever panels draw it: its time, agent and text."""
    return mark.time, mark.agent, mark.text


def _one_event(mark: EventMark) -> tuple:
    """What the legend counts as one event: :func:`_event_key`, but the two rows of a collision (one for each UAV,
    each naming the other) are one."""
    return _event_key(mark) if mark.partner is None else (mark.time, frozenset((mark.agent, mark.partner)),
                                                          mark.text)


#: An event whose label is dropped (:data:`MAX_EVENT_LABELS`): a tick this share of the axes' height down from its
#: top (of a timeline row: across the gap above the row), not a line across the data; and its legend entry's look.
MINOR_TICK = 0.035
_MINOR_KEY = {"marker": "|", "markersize": 6, "color": MARK_STYLE["event"]["color"]}


def _minor_tick(panel: MarkedPanel, mark: EventMark) -> None:
    """The tick of an event whose label is dropped: at the top of the axes, or in the gap above its timeline row."""
    row, look = _mark_row(panel, mark), {"color": _MINOR_KEY["color"], "linewidth": 0.9, "gid": "unlabelled event"}
    if row is None:
        panel.ax.plot([mark.time, mark.time], [1.0 - MINOR_TICK, 1.0], transform=panel.ax.get_xaxis_transform(),
                      zorder=_MARK_ZORDER, **look)
    else:
        panel.ax.plot([mark.time, mark.time], [row - BAR_HALF_HEIGHT, row - _LANE], zorder=_TIMELINE_MARK_ZORDER,
                      **look)


def unlabelled_note(count: int) -> str:
    """The legend's entry for the events whose lines a figure draws unlabelled (:data:`MAX_EVENT_LABELS`).

    Examples
    --------
    >>> unlabelled_note(38)
    '... and 38 more events, ticks at the top (see the event table in results.nc)'
    """
    return f"... and {counted(count, 'more event')}, ticks at the top (see the event table in results.nc)"


def mark_times(axes: Sequence[Axes], ds: xr.Dataset, labelled: Sequence[Axes] = (), shown: Sequence[str] = ()
               ) -> None:
    """Mark one run's fault onsets and events on time axes that each show every UAV (a flight figure's panels).

    The lines and labels of the paper figures (:data:`MARK_STYLE`, labels
    placed by :func:`_label_marks`, headroom above the data); an onset is
    labelled "F1 fault", since no panel is a single UAV's. Labels go on the
    axes in ``labelled`` only.

    Parameters
    ----------
    axes : sequence of matplotlib Axes
        Panels with time (s) on x, of a figure with a layout engine.
    ds : xarray.Dataset
        Results of one run (:func:`~wingwatch.plots.one_run`).
    labelled : sequence of matplotlib Axes
        Those of ``axes`` that carry the labels (the top panel, say).
    shown : sequence of str
        The UAVs whose lines the panels draw, whose events keep their labels first where there are more
        than :data:`MAX_EVENT_LABELS` (:func:`_most_important`).
    """
    agents = [str(agent) for agent in ds["agent"].values] if "agent" in ds.coords else []
    marks = [replace(mark, text="fault") if mark.kind == "fault onset" else mark for mark in figure_marks(ds, agents)]
    mark_events([MarkedPanel(ax, None, labelled=any(ax is other for other in labelled)) for ax in axes], marks, shown)


def _mark_row(panel: MarkedPanel, mark: EventMark) -> int | None:
    """The timeline row a mark is drawn on (its agent's, for a mark of its own row), or None: across the axes."""
    return panel.rows.get(mark.agent) if mark.agent is not None else None


#: Points added to the width of a timeline's mark lines by their white edge (:class:`LineHalo`).
MARK_HALO = 1.4
_MARK_ZORDER = 2.0  # matplotlib's of a line: over the data lines drawn before at that zorder
_TIMELINE_MARK_ZORDER = 4.5  # above the bars (zorder 1) and the grid

#: Raise of a fault onset's line over the other marks: a detection follows its onset by tenths of a second, under a
#: pixel on a 400 s axis, and its line hid the onset's; the detection stays recognisable by its triangle.
ONSET_RAISE = 0.1


class LineHalo(patheffects.AbstractPathEffect):
    """A solid white edge under a (dashed) line and its markers, drawn first: the line stays visible on bars of any
    colour and along the border of two (a dashed white stroke, ``patheffects.withStroke``, frays the dashes)."""

    def __init__(self, width: float):
        super().__init__()
        self.width = width

    def draw_path(self, renderer, gc, tpath, affine, rgbFace=None):
        edge = renderer.new_gc()
        edge.copy_properties(gc)
        edge.set_dashes(0, None)
        edge.set_foreground("white")
        edge.set_linewidth(gc.get_linewidth() + self.width)
        renderer.draw_path(edge, tpath, affine, None if rgbFace is None else (1.0, 1.0, 1.0, 1.0))
        edge.restore()


def _mark_line(panel: MarkedPanel, mark: EventMark) -> None:
    """A vertical line at the mark: across the axes, or across its agent's row of a timeline, its detection
    triangle at the row's top, in the gap above the bar where its label goes (:func:`_label_marks`).

    On a timeline the lines lie over the bars, with a white edge: a state changes at an onset or a
    detection, so that its line runs along the border of two bars. A fault onset lies over the other marks
    (:data:`ONSET_RAISE`)."""
    style = dict(MARK_STYLE[mark.kind])
    row = _mark_row(panel, mark)
    zorder = _TIMELINE_MARK_ZORDER if panel.rows else _MARK_ZORDER
    style["zorder"] = zorder + (ONSET_RAISE if mark.kind == "fault onset" else 0.0)
    if panel.rows:
        style["path_effects"] = [LineHalo(MARK_HALO), patheffects.Normal()]
    if row is None:
        panel.ax.axvline(mark.time, label=mark.kind, clip_on=False, **style)
    else:  # the top of a row is its smaller y: timelines are drawn with the first row on top
        panel.ax.plot([mark.time, mark.time], [row + 0.45, row - _LANE], label=mark.kind, **style)


#: Half a timeline bar's height (rows are 1 apart), and where above its row's centre a row's labels go.
BAR_HALF_HEIGHT = 0.35
_LANE = 0.5

#: Points between a mark (its line, or its detection triangle) and its label.
_LABEL_GAP = 1.5

_TAG_FONT_SIZE = 9.0  # the number of a numbered mark
_LABEL_SPACING = 6.0  # points between two labels of a row, so that each reads as its own

#: Tag of the key entries of numbered marks in the legend (:func:`_label_marks`).
EVENT_KEY = "event key"


def _label_marks(panel: MarkedPanel, marks: Sequence[EventMark], lines: Sequence[tuple[float, int | None]]) -> float:
    """Label the ``marks`` of a panel; return the share of its height the labels take at the top.

    The rule, the same in every figure: a label is written beside its
    mark, starting just after the line (left-aligned; after the detection
    triangle); where it would run past the right edge of the axes, or
    where another mark's line (of another instant, however close: an onset
    and its detection 0.3 s later) would lie between the label and its own
    line, under the label, or nearer to its far end than its own line is
    to its near end (:func:`_label_side`), it ends just before its line
    (right-aligned) instead; where that fails too, the line gets a number at its top and
    the label goes, numbered, into the figure's legend. Labels go at the
    top of the axes, staggered down a row where they would overlap, or,
    for a mark on one row of a timeline, in the gap above that row, beside
    its triangle. Marks at the same time share one label ("F2 link loss,
    departure").

    Parameters
    ----------
    panel : MarkedPanel
        The panel, laid out (the labels are measured).
    marks : sequence of EventMark
        Those to label.
    lines : sequence of (float, int or None)
        Every mark line drawn on the panel: its time and its timeline row (None: across the axes).
    """
    ax = panel.ax
    groups: dict[tuple[float, int], list[EventMark]] = {}
    for k, mark in enumerate(marks):
        groups.setdefault((mark.time, -1) if mark.joins else (mark.time, k), []).append(mark)
    if not groups:
        return 0.0
    x0, x1 = ax.get_xlim()
    renderer = ax.get_figure().canvas.get_renderer()
    box = ax.get_window_extent(renderer)
    pixels = renderer.points_to_pixels(1.0) / box.width  # one point in axes fraction
    rows: list[list[tuple[float, float]]] = []  # the labels' extents in each row at the top
    lanes: dict[int, list[tuple[float, float]]] = {}  # and in each timeline row's gap
    for key in sorted(groups):
        time, group = key[0], groups[key]
        text = event_label((mark.agent, mark.text) for mark in group)
        lane = _mark_row(panel, group[0]) if len({_mark_row(panel, mark) for mark in group}) == 1 else None
        x = (time - x0) / (x1 - x0)
        detection = all(mark.kind == "detection" for mark in group)
        colour = MARK_STYLE["detection"]["color"] if detection else "#444444"
        reach = (MARK_STYLE["detection"]["markersize"] if detection else MARK_STYLE[group[0].kind]["linewidth"]) / 2
        gap = (reach + _LABEL_GAP + LABEL_PAD * EVENT_FONT_SIZE) * pixels  # line centre to text
        size = EVENT_FONT_SIZE
        width = _text_width(ax, text, renderer) / box.width
        others = [(t - x0) / (x1 - x0) for t, row in lines if (row is None or row == lane) and t != time]
        side = _label_side(x, width, gap, others)
        if side is None:  # numbered, the number's key in the legend
            number = 1 + sum(line.get_gid() == EVENT_KEY for other in ax.get_figure().axes for line in other.lines)
            tag = chr(0x2460 + number - 1) if number <= 10 else f"({number})"  # circled digits: DejaVu Sans
            ax.plot([], [], linestyle="none", gid=EVENT_KEY, label=f"{tag} {text} ({time:g} s)")
            text, size, side = tag, _TAG_FONT_SIZE, 0
            width = _text_width(ax, tag, renderer, size) / box.width
        start = {1: x + gap, -1: x - gap - width, 0: x - width / 2}[side]
        margin = (LABEL_PAD * EVENT_FONT_SIZE + _LABEL_SPACING / 2) * pixels  # labels this far apart at least
        extent = (start - margin, start + width + margin)
        kw = {"ha": {1: "left", -1: "right", 0: "center"}[side], "fontsize": size, "zorder": 6,
              "color": colour, "annotation_clip": False, "textcoords": "offset points",
              "bbox": LABEL_BOX}
        offset = side * gap / pixels  # points from the line to the text
        if lane is not None:
            lanes.setdefault(lane, []).append(extent)
            ax.annotate(text, (time, lane - _LANE), xycoords="data",
                        xytext=(offset, 0.0), va="center", **kw)
            continue
        row = next((k for k, taken in enumerate(rows) if not any(a < extent[1] and extent[0] < b for a, b in taken)),
                   len(rows))
        rows[row:row + 1] = [[*(rows[row] if row < len(rows) else []), extent]]
        ax.annotate(text, (time, 1.0), xycoords=ax.get_xaxis_transform(),
                    xytext=(offset, -2.0 - _EVENT_ROW_HEIGHT * row), va="top", **kw)
    height_pt = box.height / renderer.points_to_pixels(1.0)
    return min(0.45, (len(rows) * _EVENT_ROW_HEIGHT + 4.0) / height_pt) if rows else 0.0


def _label_side(x: float, width: float, gap: float, lines: Sequence[float]) -> int | None:
    """Where a label of ``width`` goes for its line at ``x`` (axes fractions): 1 after the line, -1 before it,
    None when neither fits inside the axes with its own line the nearest.

    A side fits when no other of ``lines`` (those of other instants; one
    just beside ``x`` counts) lies between the line and the label, under
    it, or within ``gap`` (the label's distance from its own line) of its
    far end: the label never reads as another line's.

    Examples
    --------
    >>> [_label_side(x, 0.3, 0.01, []) for x in (0.2, 0.9, 0.5)]
    [1, -1, 1]
    >>> _label_side(0.8, 0.3, 0.01, [0.6]), _label_side(0.5, 0.3, 0.01, [0.1, 0.7]), _label_side(0.5, 0.95, 0.01, [])
    (None, -1, None)
    >>> [_label_side(x, 0.05, 0.01, [line]) for x, line in ((0.1, 0.103), (0.103, 0.1), (0.1, 0.165))]
    [-1, 1, -1]
    """
    for side, start in ((1, x + gap), (-1, x - gap - width)):
        end = start + width
        near, far = (x, end + gap) if side == 1 else (start - gap, x)
        if start >= 0.0 and end <= 1.0 and not any(near < line < far for line in lines):
            return side
    return None


def _text_width(ax: Axes, text: str, renderer, size: float = EVENT_FONT_SIZE) -> float:
    """Width in pixels of ``text`` written in the event labels' font (of ``size`` points)."""
    probe = ax.text(0.0, 0.0, text, fontsize=size, transform=ax.transAxes)
    width = probe.get_window_extent(renderer).width
    probe.remove()
    return width


def _add_headroom(shares: Mapping[Axes, float]) -> None:
    """Raise the top of each (shared) y-axis so that the labels take ``shares`` of the height above the data."""
    for group in shared_y_groups(list(shares)):
        share = max(shares[ax] for ax in group)
        if share <= 0:
            continue
        ax = group[0]
        low, high = ax.get_ylim()
        if ax.get_yscale() == "log":
            ax.set_ylim(low, low * (high / low) ** (1.0 / (1.0 - share)))
        else:
            ax.set_ylim(low, low + (high - low) / (1.0 - share))


def _shade_departures(panels: Sequence[MarkedPanel], departures: Mapping[str, float], start: float, end: float) -> None:
    """Shade each departed UAV's panels from its departure (or ``start``, if later) to ``end`` (s)."""
    for panel in panels:
        departure = departures.get(panel.agent) if panel.agent is not None else None
        if departure is None or departure >= end:
            continue
        panel.ax.axvspan(max(departure, start), end, label=LEFT_LABEL, **LEFT_STYLE)
