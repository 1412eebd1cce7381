"""Check that a figure's texts lie inside the figure as drawn, and that no two of them overlap."""

from __future__ import annotations

from matplotlib.text import Text


def titles_outside(fig) -> list[str]:
    """The titles of ``fig`` (its suptitle, and each panel's centre, left and right title) whose rendered box
    reaches past the figure's edges, drawn at the figure's size."""
    titles = [fig._suptitle] if fig._suptitle is not None else []  # matplotlib keeps no public handle on it
    titles += [text for ax in fig.axes for text in (ax.title, ax._left_title, ax._right_title)]
    return texts_outside(fig, titles)


def drawn_texts(fig) -> list[Text]:
    """Every text of ``fig`` drawn with some characters: titles, axis and tick labels, annotations, legend
    entries, notes (each artist of the figure's tree that is a visible Text, the axes' not cut off by them)."""
    fig.canvas.draw()
    hidden = {id(label) for ax in fig.axes for label in _undrawn_tick_labels(ax)}
    return [artist for artist in fig.findobj(Text)
            if artist.get_visible() and artist.get_text().strip() and id(artist) not in hidden]


def _undrawn_tick_labels(ax) -> list[Text]:
    """The tick labels of ``ax`` that matplotlib keeps but does not draw: those of ticks past the axis limits."""
    labels = []
    for axis in (ax.xaxis, ax.yaxis):
        low, high = sorted(axis.get_view_interval())
        margin = 1e-9 * max(high - low, 1e-300)
        for tick in [*axis.get_major_ticks(), *axis.get_minor_ticks()]:
            if not low - margin <= tick.get_loc() <= high + margin:
                labels += [tick.label1, tick.label2]
    return labels


def texts_outside(fig, texts=None) -> list[str]:
    """The texts (default :func:`drawn_texts`) whose rendered box reaches past the edges of ``fig``."""
    fig.canvas.draw()
    renderer, bounds = fig.canvas.get_renderer(), fig.bbox
    outside = []
    for text in drawn_texts(fig) if texts is None else texts:
        if not (text.get_visible() and text.get_text()):
            continue
        box = text.get_window_extent(renderer)
        if box.x0 < bounds.x0 or box.x1 > bounds.x1 or box.y0 < bounds.y0 or box.y1 > bounds.y1:
            outside.append(text.get_text())
    return outside


def overlapping_texts(fig, slack: float = 0.5) -> list[tuple[str, str]]:
    """The pairs of :func:`drawn_texts` of ``fig`` whose rendered boxes overlap by more than ``slack`` pixels each
    way (boxes that only touch, as the lines of a legend do, are not counted)."""
    texts = drawn_texts(fig)
    renderer = fig.canvas.get_renderer()
    boxes = [text.get_window_extent(renderer) for text in texts]
    pairs = []
    for i, (first, a) in enumerate(zip(texts, boxes)):
        for second, b in zip(texts[i + 1:], boxes[i + 1:]):
            if min(a.x1, b.x1) - max(a.x0, b.x0) > slack and min(a.y1, b.y1) - max(a.y0, b.y0) > slack:
                pairs.append((first.get_text(), second.get_text()))
    return pairs


def y_label_clashes(fig, gap: float = 2.0) -> list[str]:
    """The y labels of the panels of ``fig``, as drawn, that run past the height of their own panel (towards a
    neighbour's) or come within ``gap`` points of another panel's y label: what a reader would see run into
    each other. Each as ``'LABEL' past its panel (y0..y1 px of y0..y1 px)`` or ``'A' and 'B' k px apart``."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    labelled = [(ax, ax.yaxis.label) for ax in fig.axes if ax.yaxis.label.get_visible() and ax.get_ylabel()]
    boxes = [(label.get_text(), label.get_window_extent(renderer), ax.get_window_extent(renderer))
             for ax, label in labelled]
    margin = gap * fig.dpi / 72.0
    clashes = [f"{text!r} past its panel ({box.y0:.0f}..{box.y1:.0f} px of {frame.y0:.0f}..{frame.y1:.0f} px)"
               for text, box, frame in boxes if box.y0 < frame.y0 or box.y1 > frame.y1]
    for k, (text, box, _) in enumerate(boxes):
        for other, other_box, _ in boxes[k + 1:]:
            apart = max(other_box.x0 - box.x1, box.x0 - other_box.x1, other_box.y0 - box.y1, box.y0 - other_box.y1)
            if apart < margin:
                clashes.append(f"{text!r} and {other!r} {apart:.1f} px apart")
    return clashes
