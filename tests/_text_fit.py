"""Check that a figure's titles (its own and its panels') lie inside the figure as drawn."""

from __future__ import annotations


def titles_outside(fig) -> list[str]:
    """The titles of ``fig`` (its suptitle, and each panel's centre, left and right title) whose rendered box
    reaches past the figure's edges, drawn at the figure's size."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    titles = [fig._suptitle] if fig._suptitle is not None else []  # matplotlib keeps no public handle on it
    titles += [text for ax in fig.axes for text in (ax.title, ax._left_title, ax._right_title)]
    bounds = fig.bbox
    outside = []
    for text in titles:
        if not (text.get_visible() and text.get_text()):
            continue
        box = text.get_window_extent(renderer)
        if box.x0 < bounds.x0 or box.x1 > bounds.x1 or box.y0 < bounds.y0 or box.y1 > bounds.y1:
            outside.append(text.get_text())
    return outside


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
