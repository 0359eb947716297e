"""How large a figure's text shows in the HTML report (docs/design.md#the-reports-summary).

A figure's text is ``points x dpi / 72`` pixels tall in its PNG, and the page shows the PNG at
``min(1, CONTENT_WIDTH_PX / PNG width)`` of that at 100 % zoom (``max-width:100%`` in a body of
:data:`rlbam.reporting.document.CONTENT_WIDTH_PX`). :func:`save_legible` records the smallest font
of a figure in its PNG (a ``tEXt`` chunk, read back by :func:`shown_text_px`), so a test, or a
reader, can check any figure the report embeds without drawing it again.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.text import Text
from PIL import Image

from rlbam.files.atomic_io import atomic_savefig
from rlbam.reporting.document import CONTENT_WIDTH_PX

MIN_TEXT_PX = 11.0  # the smallest text the report shows at 100 % zoom
KEY = "rlbam:smallest-text-pt"  # the PNG text chunk holding the smallest font size, in points


def smallest_font_pt(fig: Any) -> float:
    """The smallest font size (points) of any visible, non-empty text of ``fig`` once drawn."""
    # lays out (constrained layout, tick labels) as the PNG will have it, without rasterising
    # (the PNG is drawn by savefig: the same layout, the same bytes, one raster fewer)
    fig.draw_without_rendering()
    sizes = [t.get_fontsize() for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip() and _shown(t)]
    return float(min(sizes)) if sizes else float("inf")


def _shown(text: Text) -> bool:
    axes = text.axes
    return axes is None or axes.get_visible()


def save_legible(fig: Any, path: str | Path, dpi: float) -> Path:
    """Save ``fig`` as a PNG (atomically, cropped to its content) with its smallest font recorded."""
    smallest = smallest_font_pt(fig)
    return atomic_savefig(fig, Path(path), dpi=dpi, bbox_inches="tight",
                          metadata={KEY: f"{smallest:g}", "Software": "rlbam"})


def text_px(points: float, dpi: float, png_width: int, page_width: float = CONTENT_WIDTH_PX) -> float:
    """Pixels on the page, at 100 % zoom, of ``points`` of text in a PNG ``png_width`` wide at ``dpi``."""
    return points * dpi / 72.0 * min(1.0, page_width / png_width)


def shown_text_px(path: str | Path, page_width: float = CONTENT_WIDTH_PX) -> float:
    """The smallest text of a PNG written by :func:`save_legible`, in pixels on the report's page."""
    with Image.open(path) as image:
        width = image.size[0]
        info = image.info
        recorded = info.get(KEY)
        dpi = info.get("dpi", (72.0, 72.0))[0]
    if recorded is None:
        raise ValueError(f"{path}: no {KEY} text chunk (not written by save_legible)")
    return text_px(float(recorded), float(dpi), width, page_width)


__all__ = ["KEY", "MIN_TEXT_PX", "save_legible", "shown_text_px", "smallest_font_pt", "text_px"]
