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
