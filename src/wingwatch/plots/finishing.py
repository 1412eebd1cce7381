"""The end of every figure (:func:`finish_figure`): one legend for the whole figure, fitted under its panels, panel
titles wrapped to fit their panels, and the title with the provenance of its data, which the writers also put
into the files' metadata.

Apart from the drawing, so that every figure module (:mod:`wingwatch.flight.plots`, the campaign summary too) ends
its figures alike.
"""

from __future__ import annotations

import textwrap
import weakref
from collections.abc import Sequence

import matplotlib
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties

from wingwatch.plots.appearance import BASE_STYLE, current_settings
from wingwatch.plots.marks import EVENT_KEY, MARK_ORDER

__all__ = ["TITLE_CHARACTERS_PER_INCH", "LEGEND_SHARE", "finish_figure", "title_characters",
           "FIGURE_TITLES", "figure_title_text"]


#: Characters of the figure title (the page style's figure.titlesize) across one inch of figure width.
TITLE_CHARACTERS_PER_INCH = 12


def finish_figure(fig: Figure, axes: Sequence[Axes], title: str, caption: str = "", extra: Sequence = (), *,
                  legend_axes: Axes | None = None, columns: int = 5,
                  mark_order: Sequence[str] = MARK_ORDER) -> Figure:
    """One legend for the whole figure and a title with the provenance of its data; every figure module's end.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (:func:`~wingwatch.plots.new_figure`).
    axes : sequence of Axes
        The panels whose labelled artists the legend lists, each label once:
        the plotted data in an order that keeps every panel's, then the
        ``extra`` handles, then the marks of times in the fixed order ``mark_order``.
    title : str
        What the figure shows.
    caption : str
        Where the data come from ("seed 3, run 2 of 5", :func:`~wingwatch.plots.one_run`);
        the title reads "title (caption)", wrapped to the figure's width
        (title lines, then the caption's) when longer.
    extra : sequence of Artist
        Legend entries drawn nowhere (a status marker, a definition), by their labels.
    legend_axes : Axes, optional
        A spare panel to centre the legend in; default under the panels.
    columns : int
        Most legend columns; fewer when the legend would be wider than the
        figure (or than ``legend_axes``).
    mark_order : sequence of str
        Labels of the marks of times, listed last in this order.

    Returns
    -------
    matplotlib.figure.Figure
        ``fig``.
    """
    _fitted_panel_titles(fig, axes)
    labels, handles = _legend_entries(axes, extra, mark_order)
    if labels:
        _fitted_legend(fig, legend_axes, handles, labels, min(len(labels), columns))
    FIGURE_TITLES[fig] = (title, caption)
    if current_settings().titles:
        fig.suptitle(figure_title_text(title, caption, title_characters(fig.get_figwidth())))
    return fig


#: The title and caption of each finished figure (:func:`finish_figure`), which
#: :func:`~wingwatch.plots.save_figure` writes into the files' metadata (and, for a figure without its title, beside
#: it).
FIGURE_TITLES: weakref.WeakKeyDictionary[Figure, tuple[str, str]] = weakref.WeakKeyDictionary()


def title_characters(width: float) -> int:
    """Characters of a figure title in the current style's font (figure.titlesize) across ``width`` inches.

    Examples
    --------
    >>> from wingwatch.plots.appearance import style
    >>> with style():
    ...     title_characters(7.0)
    84
    """
    size = FontProperties(size=matplotlib.rcParams["figure.titlesize"]).get_size_in_points()
    return int(TITLE_CHARACTERS_PER_INCH * width * BASE_STYLE["figure.titlesize"] / size)


def _fitted_legend(fig: Figure, legend_axes: Axes | None, handles: list, labels: list[str], ncols: int) -> None:
    """The legend with the most columns, up to ``ncols``, that fits under the panels (or in its panel), measured.

    A figure's legend is centred under the figure; it must not reach past the panels' left or right edge (the
    y labels make the panels sit off centre), where an entry would read as belonging to no panel. A legend
    taller than :data:`LEGEND_SHARE` of the figure makes the figure taller by the rest.
    """
    renderer = fig.canvas.get_renderer()
    room = legend_axes.bbox.width if legend_axes is not None else _room_under_panels(fig)
    for columns in range(ncols, 0, -1):
        legend = (fig.legend(handles, labels, loc="outside lower center", ncols=columns) if legend_axes is None
                  else legend_axes.legend(handles, labels, loc="center", ncols=columns))
        if columns == 1 or legend.get_window_extent(renderer).width <= room:
            break
        legend.remove()
    if legend_axes is None:  # a legend taller than the figure left for it: the figure grows by the rest
        extra = legend.get_window_extent(renderer).height / fig.dpi - LEGEND_SHARE * fig.get_figheight()
        if extra > 0:
            fig.set_figheight(fig.get_figheight() + extra)


def _fitted_panel_titles(fig: Figure, axes: Sequence[Axes]) -> None:
    """Wrap each panel title wider than its panel onto as few lines as fit (up to three), measured.

    A long channel name ("Follower 1: elev_fault = 0.08 at onset (35 s)") ran past the right-hand panel's
    edge and out of the figure. Titles that clearly fit (under 0.8 of a grid cell's width) are not measured
    against the laid-out panels, which would solve the layout once more for every figure.
    """
    renderer = fig.canvas.get_renderer()
    long = [ax for ax in axes if ax.get_title() and ax.title.get_window_extent(renderer).width
            > 0.8 * fig.bbox.width / _grid_columns(ax)]
    if not long:
        return
    if fig.get_layout_engine() is not None:
        fig.get_layout_engine().execute(fig)
    for ax in long:
        text, room = ax.get_title(), ax.bbox.width
        for width in range(len(text), 9, -1):  # characters per line, fewer until every line fits
            lines = _wrap(text, width)
            ax.set_title(lines)
            if lines.count("\n") >= 2 or ax.title.get_window_extent(renderer).width <= room:
                break


def _grid_columns(ax: Axes) -> int:
    """Columns of the grid ``ax`` is a panel of (1 for a panel placed by hand)."""
    spec = ax.get_subplotspec()
    return spec.get_gridspec().ncols if spec is not None else 1


#: Share of a figure's height its legend takes before the figure grows (:func:`_fitted_legend`): the numbered
#: events' keys of a run of many events made a legend of 450 px in a figure of 540, whose layout collapsed.
LEGEND_SHARE = 0.2


def _room_under_panels(fig: Figure) -> float:
    """Width (pixels) of the widest box centred on the figure that stays within the panels' horizontal extent
    (the figure's width without panels), the figure laid out first."""
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    if not axes:
        return fig.bbox.width
    if fig.get_layout_engine() is not None:
        fig.get_layout_engine().execute(fig)
    left, right = min(ax.bbox.x0 for ax in axes), max(ax.bbox.x1 for ax in axes)
    centre = fig.bbox.width / 2
    return max(0.0, 2 * min(centre - left, right - centre))


def _legend_entries(axes: Sequence[Axes], extra: Sequence, mark_order: Sequence[str]) -> tuple[list[str], list]:
    """Labels and handles of a figure's legend: the data in merged panel order, ``extra``, the marks, then the
    key of the numbered marks (:func:`~wingwatch.plots.marks._label_marks`)."""
    handles, panels = {}, []
    for ax in axes:
        entries = dict(zip(*reversed(ax.get_legend_handles_labels())))
        handles.update({label: handle for label, handle in entries.items() if label not in handles})
        panels.append([label for label in entries if label not in mark_order and not _is_key(entries[label])])
    added = [handle.get_label() for handle in extra]
    for handle in extra:
        handles.setdefault(handle.get_label(), handle)
    keys = [label for label, handle in handles.items() if _is_key(handle)]
    order = list(dict.fromkeys([*_merged_order(panels), *(label for label in added if label not in mark_order),
                                *(label for label in mark_order if label in handles), *keys]))
    return order, [handles[label] for label in order]


def _is_key(handle) -> bool:
    """Whether a legend handle is the key of a numbered mark (containers, an errorbar's, have no gid)."""
    return getattr(handle, "get_gid", lambda: None)() == EVENT_KEY


def figure_title_text(title: str, caption: str, width: int) -> str:
    """The title line "title (caption)" if it fits in ``width`` characters, else the title's lines, then the caption's.

    Words are not broken, nor a TeX formula between $ signs.

    Examples
    --------
    >>> figure_title_text("Disturbance $d = d_D + d_w$", "seed 3, run 2 of 5", 30)
    'Disturbance $d = d_D + d_w$\\n(seed 3, run 2 of 5)'
    """
    line = f"{title} ({caption})" if caption else title
    if len(line) <= width:
        return line
    return "\n".join(_wrap(text, width) for text in (title, f"({caption})" if caption else "") if text)


def _wrap(text: str, width: int) -> str:
    """``text`` in lines of at most ``width`` characters (longer words alone), not breaking a formula in $ signs."""
    kept = "$".join(part.replace(" ", "\x00") if k % 2 else part for k, part in enumerate(text.split("$")))
    return "\n".join(textwrap.wrap(kept, width, break_long_words=False)).replace("\x00", " ")


def _merged_order(sequences: Sequence[Sequence[str]]) -> list[str]:
    """The labels of all ``sequences`` in an order that keeps each one's, whichever comes first.

    Examples
    --------
    >>> _merged_order([["f", "f_hat"], ["f", "f_eq", "f_hat"]])
    ['f', 'f_eq', 'f_hat']
    """
    before: dict[str, set[str]] = {}
    for sequence in sequences:
        for k, label in enumerate(sequence):
            before.setdefault(label, set()).update(sequence[:k])
    order: list[str] = []
    while len(order) < len(before):
        waiting = [label for label in before if label not in order]
        order.append(next((label for label in waiting if before[label] <= set(order)), waiting[0]))
    return order
