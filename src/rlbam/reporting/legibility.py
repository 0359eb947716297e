"""How large a figure's text shows in the HTML report (docs/design.md#the-reports-summary).

A figure's text is ``points x dpi / 72`` pixels tall in its PNG, and the page shows the PNG at
``min(1, CONTENT_WIDTH_PX / PNG width)`` of that at 100 % zoom (``max-width:100%`` in a body of
:data:`rlbam.reporting.document.CONTENT_WIDTH_PX`). :func:`save_legible` records the smallest font
of a figure in its PNG (a ``tEXt`` chunk, read back by :func:`shown_text_px`), so a test, or a
reader, can check any figure the report embeds without drawing it again.
"""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path
from typing import Any

from matplotlib.text import Text
from PIL import Image

from rlbam.files.atomic_io import atomic_savefig, atomic_write_bytes
from rlbam.reporting.document import CONTENT_WIDTH_PX

MIN_TEXT_PX = 11.0  # the smallest text the report shows at 100 % zoom
KEY = "rlbam:smallest-text-pt"  # the PNG text chunk holding the smallest font size, in points
SOFTWARE = {"Software": "rlbam"}  # the PNG's other text chunk


def smallest_font_pt(fig: Any) -> float:
    """The smallest font size (points) of any visible, non-empty text of ``fig`` once drawn."""
    # lays out (constrained layout, tick labels) as the PNG will have it, without rasterising
    # (the PNG is drawn by savefig: the same layout, the same bytes, one raster fewer)
    fig.draw_without_rendering()
    return _smallest_drawn(fig)


def _smallest_drawn(fig: Any) -> float:
    """:func:`smallest_font_pt` of a figure already drawn (laid out), without drawing it again."""
    sizes = [t.get_fontsize() for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip() and _shown(t)]
    return float(min(sizes)) if sizes else float("inf")


def _shown(text: Text) -> bool:
    axes = text.axes
    return axes is None or axes.get_visible()


def save_legible(fig: Any, path: str | Path, dpi: float) -> Path:
    """Save ``fig`` as a PNG (atomically, cropped to its content) with its smallest font recorded.

    The PNG is the one ``savefig`` writes with both text entries (``Software``, :data:`KEY`) once
    :func:`smallest_font_pt` has laid the figure out (``tests/test_report_parallel.py``), with one
    layout fewer where that first layout changes nothing: a figure without a layout engine is laid
    out by ``savefig`` alone, its font read after, its text chunk put after ``savefig``'s own,
    where PIL writes a second entry. A constrained layout moves again on a third pass, so such a
    figure is still laid out first (its PNG would differ in the last pixels otherwise)."""
    if fig.get_layout_engine() is not None:
        smallest = smallest_font_pt(fig)
        return atomic_savefig(fig, Path(path), dpi=dpi, bbox_inches="tight",
                              metadata={KEY: f"{smallest:g}", **SOFTWARE})
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight", metadata=SOFTWARE)
    png = with_text_chunk(buffer.getvalue(), KEY, f"{_smallest_drawn(fig):g}")
    return atomic_write_bytes(Path(path), png)


def with_text_chunk(png: bytes, key: str, text: str) -> bytes:
    """``png`` with a ``tEXt`` chunk ``key``: ``text`` (Latin-1, as PIL writes one) after its last
    text chunk before the image data."""
    pos, after_text = 8, None  # past the PNG signature
    while pos + 8 <= len(png):
        (length,) = struct.unpack(">I", png[pos:pos + 4])
        kind = png[pos + 4:pos + 8]
        if kind == b"IDAT":
            break
        pos += 12 + length  # length, type, data, CRC
        if kind == b"tEXt":
            after_text = pos
    if after_text is None:
        raise ValueError("PNG: no text chunk before the image data")
    body = b"tEXt" + key.encode("latin-1") + b"\0" + text.encode("latin-1")
    chunk = struct.pack(">I", len(body) - 4) + body + struct.pack(">I", zlib.crc32(body))
    return png[:after_text] + chunk + png[after_text:]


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


__all__ = ["KEY", "MIN_TEXT_PX", "save_legible", "shown_text_px", "smallest_font_pt", "text_px", "with_text_chunk"]
