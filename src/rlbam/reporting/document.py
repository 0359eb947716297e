"""The document model of a report and its two renderings.

A report is a :class:`Doc`: a list of blocks (headings, paragraphs, bullet lists, tables,
figures). :func:`render_markdown` and :func:`render_html` write the same blocks, so the Markdown
and the HTML report hold the same tables; the HTML page embeds its figures and needs no other
file. Text may use ``**bold**`` and ``*italic*``.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rlbam.files.atomic_io import atomic_write_text


@dataclass
class Heading:
    level: int
    text: str


@dataclass
class Para:
    text: str


@dataclass
class Banner:
    """A warning the reader must not miss (the report's scale banner): a boxed paragraph in
    HTML, a quoted one in Markdown."""

    text: str


@dataclass
class Bullets:
    items: list[str]


@dataclass
class Table:
    headers: list[str]
    rows: list[list[str]]
    caption: str | None = None


@dataclass
class Image:
    """A figure: the PNG at ``path``, linked as ``rel`` from the Markdown report."""

    path: Path
    rel: str
    caption: str


@dataclass
class Doc:
    blocks: list[Any] = field(default_factory=list)

    def add(self, *blocks: Any) -> None:
        self.blocks.extend(blocks)


def relative_image(path: str | Path, base: Path, caption: str) -> Image:
    """A figure linked relative to ``base`` (the report's directory) when it lies inside it."""
    resolved, root = Path(path).resolve(), base.resolve()
    rel = resolved.relative_to(root).as_posix() if resolved.is_relative_to(root) else str(path)
    return Image(Path(path), rel, caption)


# ----------------------------------------------------------------------------- Markdown


def _md_inline(text: str) -> str:
    return text.replace("\n", " ")


def _md_cell(text: str) -> str:
    return _md_inline(str(text)).replace("|", "\\|") or " "


def render_markdown(doc: Doc, title: str) -> str:
    out = [f"# {title}", ""]
    for b in doc.blocks:
        if isinstance(b, Heading):
            out += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, Para):
            out += [_md_inline(b.text), ""]
        elif isinstance(b, Banner):
            out += [f"> {_md_inline(b.text)}", ""]
        elif isinstance(b, Bullets):
            out += [f"- {_md_inline(i)}" for i in b.items] + [""]
        elif isinstance(b, Table):
            if b.caption:
                out += [f"*{b.caption}*", ""]
            out.append("| " + " | ".join(_md_cell(h) for h in b.headers) + " |")
            out.append("|" + "|".join(" --- " for _ in b.headers) + "|")
            out += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
            out.append("")
        elif isinstance(b, Image):
            out += [f"![{b.caption}]({b.rel})", "", f"*{b.caption}*", ""]
    return "\n".join(out).rstrip() + "\n"


# ----------------------------------------------------------------------------- HTML


def _html_inline(text: str) -> str:
    t = html.escape(str(text))
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
    return re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"<em>\1</em>", t)


#: The page's layout, which decides how large a figure shows: the body is at most MAX_WIDTH_PX
#: wide with PADDING_EM of padding each side at the browser's default BASE_FONT_PX, and a figure
#: fills that width at most (``max-width:100%``), so a wider PNG is scaled down to CONTENT_WIDTH_PX.
MAX_WIDTH_PX = 1200
PADDING_EM = 1.2
BASE_FONT_PX = 16
CONTENT_WIDTH_PX = MAX_WIDTH_PX - 2 * PADDING_EM * BASE_FONT_PX

CSS = f"""
body{{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;max-width:{MAX_WIDTH_PX}px;
box-sizing:border-box;margin:2em auto;padding:0 {PADDING_EM}em;color:#1d1d1f;line-height:1.45}}
.banner{{background:#fff4d6;border:1px solid #e0b44c;border-left:6px solid #d99a00;padding:.6em .9em;border-radius:3px}}
""" + """
h1{font-size:1.7em;border-bottom:2px solid #ddd;padding-bottom:.3em}h2{margin-top:2em;border-bottom:1px solid #eee}
table{border-collapse:collapse;margin:.8em 0 1.4em;font-size:.86em;display:block;overflow-x:auto}
th,td{border:1px solid #d5d5d5;padding:.3em .55em;text-align:left;vertical-align:top}
th{background:#f2f4f7}tr:nth-child(even) td{background:#fafbfc}caption{caption-side:top;text-align:left;
font-style:italic;padding:.3em 0;color:#555}figure{margin:1.2em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{color:#555;font-style:italic}li{margin:.2em 0}
"""


def render_html(doc: Doc, title: str) -> str:
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{html.escape(title)}</title>", f"<style>{CSS}</style></head><body>", f"<h1>{html.escape(title)}</h1>"]
    for b in doc.blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{_html_inline(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            out.append(f"<p>{_html_inline(b.text)}</p>")
        elif isinstance(b, Banner):
            out.append(f'<p class="banner" role="note">{_html_inline(b.text)}</p>')
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{_html_inline(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Table):
            cap = f"<caption>{_html_inline(b.caption)}</caption>" if b.caption else ""
            head = "<tr>" + "".join(f"<th>{_html_inline(h)}</th>" for h in b.headers) + "</tr>"
            body = "".join("<tr>" + "".join(f"<td>{_html_inline(c)}</td>" for c in row) + "</tr>" for row in b.rows)
            out.append(f"<table>{cap}<thead>{head}</thead><tbody>{body}</tbody></table>")
        elif isinstance(b, Image):
            data = base64.b64encode(Path(b.path).read_bytes()).decode("ascii")
            out.append(f'<figure><img alt="{html.escape(b.caption)}" src="data:image/png;base64,{data}">'
                       f"<figcaption>{_html_inline(b.caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_documents(doc: Doc, title: str, out_dir: Path) -> tuple[Path, Path]:
    """``report.md`` and ``report.html`` of ``doc`` in ``out_dir`` (each written atomically)."""
    md = atomic_write_text(out_dir / "report.md", render_markdown(doc, title))
    page = atomic_write_text(out_dir / "report.html", render_html(doc, title))
    return md, page
