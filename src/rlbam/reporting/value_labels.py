"""Value labels above bars, placed where a reader can read them: clear of each other and of the
paper's diamonds (the study's Figs. 2-4, :mod:`rlbam.study.figures`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.markers import MarkerStyle
from matplotlib.transforms import Bbox

LABEL_PAD_PT = 2.0  # the air a value label keeps from a diamond or another label


@dataclass
class ValueLabels:
    """One panel's value labels and the paper's diamonds, to be placed once the figure's layout is
    known (:func:`place_labels`)."""

    ax: Any
    texts: list[Any] = field(default_factory=list)
    marks: list[Any] = field(default_factory=list)


def place_labels(fig: Figure, panels: Sequence[ValueLabels], marker: Mapping[str, Any]) -> None:
    """Raise each value label, the least it takes, until its box stands clear (by ``LABEL_PAD_PT``)
    of every diamond and every other label of its panel; ``marker``: the diamonds' scatter style
    (its ``marker``, size ``s`` and ``linewidth``).

    Measured on the figure as it will be drawn: its layout is computed first (a constrained
    layout moves the axes, so data units before it are not the points a reader sees), and the
    labels and diamonds are left out of it. The labels are taken from the lowest up, each
    lifted above whatever it would touch among the diamonds and the labels already placed: in
    Fig. 4's narrow panels two equal means side by side used to print as one ("0.1260.126"),
    and a label just under the paper's diamond ran into it."""
    engine = fig.get_layout_engine()
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)  # the report draws with Agg
    renderer = canvas.get_renderer()
    if engine is not None:
        engine.execute(fig)
    px = fig.dpi / 72  # pixels per point
    pad = LABEL_PAD_PT * px
    style = MarkerStyle(marker["marker"])  # a diamond's half size: its path's at sqrt(s) points, and half its edge
    half = (style.get_path().transformed(style.get_transform()).get_extents().x1 * marker["s"] ** 0.5
            + marker["linewidth"] / 2) * px
    for panel in panels:
        centres = [panel.ax.transData.transform(mark.get_offsets()[0]) for mark in panel.marks]
        placed = [Bbox.from_extents(x - half, y - half, x + half, y + half) for x, y in centres]
        for text in sorted(panel.texts, key=lambda t: (t.get_position()[1], t.get_position()[0])):
            box = text.get_window_extent(renderer)
            lift, moved = 0.0, True
            while moved:  # each move clears one obstacle for good (lift only grows): it ends
                moved = False
                for other in placed:
                    if (box.x0 - pad < other.x1 and other.x0 < box.x1 + pad
                            and box.y0 + lift - pad < other.y1 and other.y0 < box.y1 + lift + pad):
                        lift, moved = other.y1 + pad - box.y0, True
            if lift:
                to_data = panel.ax.transData
                x, y = text.get_position()
                x_px, y_px = to_data.transform((x, y))
                text.set_y(to_data.inverted().transform((x_px, y_px + lift))[1])
            placed.append(box.translated(0, lift))
