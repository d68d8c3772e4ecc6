"""Text that collides on a figure: the check every figure kind's test makes."""

from __future__ import annotations

from typing import Any


def texts_overlap(figure: Any) -> list[tuple[str, str]]:
    """Pairs of drawn text boxes of a figure that overlap by more than a pixel: titles, axis
    labels, legend entries and notes (tick labels aside: matplotlib's locators space those
    within an axis, and the constrained layout keeps the axes apart)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    renderer = canvas.get_renderer()
    from matplotlib.axis import Axis

    # every axis's tick labels, a secondary (degrees) axis's included: its ticks outside
    # the view are kept as undrawn labels at stale places
    ticks = {id(t) for axis in figure.findobj(Axis) for t in axis.get_ticklabels(which="both")}
    boxes = [
        (t.get_text(), t.get_window_extent(renderer))
        for t in figure.findobj(Text)
        if t.get_visible()
        and t.get_text().strip()
        and id(t) not in ticks
        and (t.axes is None or t.axes.get_visible())
    ]
    bad = []
    for i, (ta, a) in enumerate(boxes):
        for tb, b in boxes[i + 1 :]:
            w = min(a.x1, b.x1) - max(a.x0, b.x0)
            h = min(a.y1, b.y1) - max(a.y0, b.y0)
            if w > 1 and h > 1:
                bad.append((ta, tb))
    return bad
