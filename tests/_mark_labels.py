"""Check the placement rule of the event labels (wingwatch.plots.marks._label_marks) on drawn axes."""

from __future__ import annotations

from matplotlib.text import Annotation


def assert_labels_beside_their_lines(ax) -> int:
    """Assert that each event label on ``ax`` (not a number centred on its line) lies beside its own mark line,
    on the side its alignment says (left-aligned: after the line), with no other mark line between the two or
    under the label, and no other line nearer to the label than its own; return how many labels were checked."""
    fig = ax.get_figure()
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    lines = {float(ln.get_xdata()[0]) for ln in ax.get_lines()
             if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1]}
    pixel = {t: ax.transData.transform((t, 0.0))[0] for t in lines}
    checked = 0
    for text in ax.texts:
        if not isinstance(text, Annotation) or text.get_ha() == "center":
            continue
        box, own = text.get_window_extent(renderer), pixel[float(text.xy[0])]
        others = [x for t, x in pixel.items() if t != float(text.xy[0])]
        if text.get_ha() == "left":
            assert box.x0 > own, (text.get_text(), "not after its line")
            gap, between = box.x0 - own, [x for x in others if own < x < box.x1]
            nearest = min((x - box.x1 for x in others if x >= box.x1), default=float("inf"))
        else:
            assert box.x1 < own, (text.get_text(), "not before its line")
            gap, between = own - box.x1, [x for x in others if box.x0 < x < own]
            nearest = min((box.x0 - x for x in others if x <= box.x0), default=float("inf"))
        assert not between, (text.get_text(), "another mark line between the label and its own, or under it")
        assert nearest >= gap - 0.5, (text.get_text(), "nearer to another line than to its own", nearest, gap)
        checked += 1
    return checked
