"""The geometry, text and axis helpers of the campaign summary figures (:mod:`~wingwatch.campaign.summary_figures`).

Sizes in inches (a journal column, a page, a row of panels), the grid of
panels and the row or spare panel that holds the legend, the width of text
in the current style and its wrapping, the grey notes and the reason of an
empty panel, and axis ticks whose labels stay apart (logarithmic and linear
locators measured at every draw). None of it knows a campaign: it is kept
apart from the figures so that they read as what they draw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["COLUMN_WIDTH", "LABEL_MARGIN", "NOTE_FONT_SIZE", "page_width", "panel_row_height", "panel_columns",
           "width_for_panels", "needed_figure_width", "text_width", "wrapped_lines", "panel_layout", "finish_layout",
           "add_note", "report_panel_data", "empty_panel", "spans_decades", "set_log_axis", "fitting_linear_locator",
           "tick_font_size"]

COLUMN_WIDTH = 3.5  # in: figure width of one journal column (a page's: that of the figure size, page_width())
_PANEL_HEIGHT, _TITLE_HEIGHT, _LEGEND_LINE = 2.3, 0.5, 0.19  # in
_COLUMN_PANEL_HEIGHT = 1.9  # in: a panel's height in a single-column figure (wingwatch.plots.figure_settings)
_MIN_PANEL_WIDTH, LABEL_MARGIN = 2.0, 0.4  # in: a panel's data at the least, y ticks and figure edge


@dataclass
class _Layout:
    """A figure's panels and the axes that holds its legend (a spare panel or a row below)."""

    figure: Figure
    axes: list
    legend_host: object | None
    legend_columns: int


def _single_column() -> bool:
    """Whether single-column figures are drawn (:func:`wingwatch.plots.figure_settings`)."""
    from wingwatch.plots import current_settings

    return current_settings().column


def page_width() -> float:
    """The widest figure (in): a double-column page, or a column for single-column figures."""
    from wingwatch.plots import current_settings

    return current_settings().width


def panel_row_height() -> float:
    """Height (in) of a row of panels: less in a single-column figure, whose text is smaller."""
    return _COLUMN_PANEL_HEIGHT if _single_column() else _PANEL_HEIGHT


def panel_columns(n_panels: int) -> int:
    """Panel columns: one for one panel, 2 up to 4 panels, else 3; one in a single-column figure."""
    return 1 if n_panels == 1 or _single_column() else 2 if n_panels <= 4 else 3


def width_for_panels(n_panels: int, label_width: float = 0.0, columns: int | None = None) -> float:
    """Figure width: a column for one panel, a page for more (or ``columns`` of panels); wider, up to a page,
    when y tick labels ``label_width`` in wide (of the first column's panels) would leave the data less than
    ``_MIN_PANEL_WIDTH`` (long point labels of box rows), rounded up to a quarter inch."""
    cols = columns or panel_columns(n_panels)
    need = np.ceil(4 * needed_figure_width(label_width, cols)) / 4 if label_width else 0.0
    return float(min(page_width(), max(COLUMN_WIDTH if cols == 1 and n_panels == 1 else page_width(), need)))


def needed_figure_width(label_width: float, columns: int) -> float:
    """Figure width (in) giving ``columns`` panels ``_MIN_PANEL_WIDTH`` of data beside labels ``label_width`` wide."""
    return label_width + LABEL_MARGIN + columns * _MIN_PANEL_WIDTH


def text_width(texts: list[str], size: float) -> float:
    """Width in inches of the widest of ``texts`` at font ``size`` (points) in the current style's font."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    return max((TextPath((0, 0), text, size=size, prop=FontProperties()).get_extents().width
                for text in texts if text.strip()), default=0.0) / 72.0


def wrapped_lines(text: str, width: float, size: float, separator: str = " ") -> list[str]:
    """``text`` broken after ``separator`` into lines at most ``width`` in wide at font ``size`` (points);
    a part wider than that keeps a line of its own."""
    lines: list[str] = []
    for part in text.split(separator):
        if lines and text_width([lines[-1] + separator + part], size) <= width:
            lines[-1] += separator + part
        else:
            lines.append(part)
    return [line + separator.rstrip() if k < len(lines) - 1 else line for k, line in enumerate(lines)]


def panel_layout(n_panels: int, legend_entries: int, share_y: bool = False, panel_height: float | None = None,
            width: float | None = None, columns: int | None = None) -> _Layout:
    """A column-wide figure for one panel, a page-wide one with 2 (up to 4 panels) or 3 columns (or ``width``,
    ``columns``), ``panel_height`` per row of panels."""
    from wingwatch.plots import current_settings, new_figure

    cols = columns or panel_columns(n_panels)
    panel_height = panel_height or panel_row_height()
    rows = -(-n_panels // cols)
    spare = rows * cols - n_panels
    legend_columns = 1 if cols == 1 or spare else 2
    legend_row = bool(legend_entries) and not spare
    legend_height = (-(-legend_entries // legend_columns) * _LEGEND_LINE + 0.1) if legend_row else 0.0
    title_height = _TITLE_HEIGHT if current_settings().titles else 0.1
    size = (width or width_for_panels(n_panels, columns=cols), rows * panel_height + legend_height + title_height)
    figure = new_figure(size, column=size)  # sized for the figure size in force already
    grid = figure.add_gridspec(rows + legend_row, cols, height_ratios=[panel_height] * rows
                               + ([legend_height] if legend_row else []))
    axes = []
    for k in range(n_panels):
        axes.append(figure.add_subplot(grid[k // cols, k % cols], sharey=axes[0] if share_y and axes else None))
        if share_y and k % cols:
            axes[-1].tick_params(labelleft=False)
    host = None
    if legend_entries:
        host = figure.add_subplot(grid[rows, :] if legend_row else grid[rows - 1, cols - spare:])
        host.set_axis_off()
    return _Layout(figure, axes, host, legend_columns)


def finish_layout(layout: _Layout, title: str, caption: str) -> Figure:
    """The figure's legend in its host (none without one) and its title: what, then
    :func:`~wingwatch.campaign.summary_figures._caption` (:func:`wingwatch.plots.finish_figure`)."""
    from wingwatch.plots import finish_figure

    return finish_figure(layout.figure, layout.axes if layout.legend_host is not None else [], title, caption,
                         legend_axes=layout.legend_host, columns=layout.legend_columns, mark_order=())


NOTE_FONT_SIZE = 7.0  # pt: the least a journal prints


def add_note(ax, lines: list[str], width: float | None = None) -> None:
    """Remarks on a panel, in small grey type below its x label, each wrapped to ``width`` in (default: the
    panel's share of the figure's width less its y labels), so that it stays under its panel."""
    if lines:
        if width is None:
            width = ax.get_figure().get_figwidth() / ax.get_subplotspec().get_gridspec().ncols - 0.6
        lines = [wrapped for line in lines for wrapped in wrapped_lines(line, width, NOTE_FONT_SIZE)]
        ax.annotate("\n".join(lines), (0.5, 0.0), xycoords=ax.xaxis.label, xytext=(0, -2),
                    textcoords="offset points", ha="center", va="top", fontsize=NOTE_FONT_SIZE, color="#555555")


def report_panel_data(ax, drawn: bool) -> None:
    """:func:`wingwatch.plots.report_data`: whether a panel's helper drew data on it."""
    from wingwatch.plots import report_data

    report_data(ax, drawn)


_EMPTY_SIZE = 7.5  # pt


def empty_panel(ax, text: str, keep_y: bool = False) -> None:
    """A panel without any value: the reason in its middle, wrapped to the panel's width, no ticks (but the y
    ones with ``keep_y``).

    The ticks are hidden, not removed, so that panels sharing the axis keep
    theirs. (matplotlib's own wrapping, to the figure's width, let a long
    reason overflow its panel, and constrained layout then collapsed the
    axes to make room for it.) It draws no data
    (:func:`wingwatch.plots.report_data`): a figure of such panels only is not written.
    """
    report_panel_data(ax, False)
    width = ax.get_figure().get_figwidth() / ax.get_subplotspec().get_gridspec().ncols - 1.0  # less y labels
    lines = [wrapped for line in text.split("\n") for wrapped in wrapped_lines(line, width, _EMPTY_SIZE)]
    ax.text(0.5, 0.5, "\n".join(lines), transform=ax.transAxes, ha="center", va="center", fontsize=_EMPTY_SIZE,
            color="#555555")
    ax.tick_params(bottom=False, labelbottom=False)
    if not keep_y:
        ax.tick_params(left=False, labelleft=False)
    ax.grid(False)


def spans_decades(values: np.ndarray, decades: int = 1) -> bool:
    """Positive values over ``decades`` decades or more: drawn on a logarithmic axis."""
    return bool(values.size) and bool((values > 0).all()) and values.max() >= 10.0 ** decades * values.min()


def set_log_axis(ax, which: str, values: np.ndarray) -> None:
    """A base-10 logarithmic axis; over three decades or less its ticks are at 1, 2 and 5 times powers of 10,
    fewer where their labels would run together (:func:`_fitting_log_locator`).

    (matplotlib would label its minor ticks then, and their labels overlap.)
    """
    from matplotlib.ticker import FuncFormatter, NullFormatter

    getattr(ax, f"set_{which}scale")("log")
    axis = getattr(ax, f"{which}axis")
    if not spans_decades(values, decades=3):
        axis.set_major_locator(_fitting_log_locator(which, tick_font_size(which)))
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        axis.set_minor_formatter(NullFormatter())


def _fitting_log_locator(which: str, size: float):
    """Ticks of a logarithmic axis at 1, 2 and 5 times powers of 10, or at 1 and 3 times, or at powers of 10
    (every one, every other, ...): the densest whose ``{value:g}`` labels (font ``size``, pt) stay apart along
    the ``which`` axis as drawn, so measured at every draw, after the layout.

    (Over 2.5 decades of a 2 in panel the 1-2-5 labels ran together: "1002000 5001000".)
    """
    from matplotlib.ticker import Locator

    class FittingLogLocator(Locator):
        _SUBS = ((1.0, 2.0, 5.0), (1.0, 3.0), (1.0,))

        def __init__(self, which: str, size: float):
            self.which, self.size = which, size  # the tick labels' font size (pt), of the style in force

        def __call__(self):
            return self.tick_values(*self.axis.get_view_interval())

        def tick_values(self, vmin, vmax):
            vmin, vmax = sorted((float(vmin), float(vmax)))
            if not vmin > 0:
                return np.array([])
            decades = np.arange(np.floor(np.log10(vmin)), np.ceil(np.log10(vmax)) + 1)
            candidates = [[s * 10.0 ** d for d in decades for s in subs] for subs in self._SUBS]
            candidates += [[10.0 ** d for d in decades if d % stride == 0] for stride in range(2, decades.size + 1)]
            ticks = []
            for ticks in ([t for t in c if vmin <= t * (1 + 1e-9) and t <= vmax * (1 + 1e-9)] for c in candidates):
                if self._apart(ticks, vmin, vmax):
                    break
            return np.array(ticks)

        def _apart(self, ticks: list[float], vmin: float, vmax: float) -> bool:
            """Whether the labels of ``ticks`` stay apart on the drawn axis: half their font size between
            neighbours along x, a fifth between lines (1.2 font sizes high) along y."""
            if len(ticks) < 2 or vmax <= vmin:
                return True
            box = self.axis.axes.bbox
            length = (box.width if self.which == "x" else box.height) * 72.0 / self.axis.axes.get_figure().dpi
            at = (np.log10(ticks) - np.log10(vmin)) / (np.log10(vmax) - np.log10(vmin)) * length  # points
            sizes = ([72.0 * text_width([f"{t:g}"], self.size) for t in ticks] if self.which == "x"
                     else [1.2 * self.size] * len(ticks))
            gap = (0.5 if self.which == "x" else 0.2) * self.size
            return all(a1 - a0 >= (s0 + s1) / 2 + gap
                       for a0, a1, s0, s1 in zip(at, at[1:], sizes, sizes[1:]))

    return FittingLogLocator(which, size)


def fitting_linear_locator(size: float):
    """Ticks of a linear x axis as matplotlib's (``MaxNLocator`` with its 1-2-2.5-5 steps), fewer where their
    labels, as the axis formats them (font ``size``, pt), would run together, measured at every draw.

    (matplotlib leaves room for labels of about three characters: the boxes of a leader's RMS error over 0.0417
    to 0.0435 were ticked every 0.00025, "0.041750.042000.04225" in a 2.9 in panel.)
    """
    from matplotlib.ticker import Locator, MaxNLocator

    class FittingLinearLocator(Locator):
        def __init__(self, size: float):
            self.size = size  # the tick labels' font size (pt), of the style in force

        def __call__(self):
            return self.tick_values(*self.axis.get_view_interval())

        def tick_values(self, vmin, vmax):
            vmin, vmax = sorted((float(vmin), float(vmax)))
            box = self.axis.axes.bbox
            length = box.width * 72.0 / self.axis.axes.get_figure().dpi  # points
            for nbins in range(9, 0, -1):
                ticks = MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10]).tick_values(vmin, vmax)
                shown = ticks[(ticks >= vmin - 1e-9 * (vmax - vmin)) & (ticks <= vmax + 1e-9 * (vmax - vmin))]
                if len(shown) < 2 or vmax <= vmin:
                    break
                texts = self.axis.get_major_formatter().format_ticks(shown)
                at = (shown - vmin) / (vmax - vmin) * length
                sizes = [72.0 * text_width([text], self.size) for text in texts]
                if all(a1 - a0 >= (s0 + s1) / 2 + 0.5 * self.size
                       for a0, a1, s0, s1 in zip(at, at[1:], sizes, sizes[1:])):
                    break
            return ticks

    return FittingLinearLocator(size)


def tick_font_size(axis: str) -> float:
    """Font size (points) of the current style's tick labels of ``axis`` ("x" or "y")."""
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties

    return FontProperties(size=rcParams[f"{axis}tick.labelsize"]).get_size_in_points()
