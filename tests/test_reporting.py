"""rlbam.reporting: how the reports write numbers, and the document model's two renderings."""

from __future__ import annotations

import base64
import json
import os
import re
import subprocess
import sys

import rlbam
from rlbam.reporting.document import (
    Bullets, Doc, Heading, Image, Para, Table, relative_image, render_html, render_markdown, write_documents,
)
from rlbam.reporting.numbers import (
    DASH, NA, fmt_cell, fmt_mean_sd, fmt_num, fmt_p, fmt_pct, fmt_quoted, p_equals, p_text, paper_p, printed_decimals,
)
from rlbam.reporting.provenance import code_version, git_state

PNG = base64.b64decode(  # a 1x1 transparent PNG
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNkYPhfDwAChwGA60e6kgAAAABJRU5ErkJggg==")


def test_numbers_at_fixed_decimals_and_tiny_ones_with_two_significant_digits():
    assert fmt_num(0.12345) == "0.123"
    assert fmt_num(2.5, 2) == "2.50"
    assert fmt_num(7) == "7"
    assert fmt_num(0.00001234) == "0.000012"  # would print as 0.000
    # two significant digits, written out alike in one column (Python's .2g switches to 8.9e-05)
    assert [fmt_num(x) for x in (0.00011, 8.9e-05, 9.96e-05, -3.04e-05)] == ["0.00011", "0.000089", "0.00010", "-0.000030"]
    assert fmt_num(4.2e-8) == "4.2e-08" and fmt_num(0.0004999) == "0.00050"
    assert fmt_num(0.0) == "0.000"
    assert fmt_num(None) == NA


def test_table_cells_dash_the_undefined_and_spell_booleans():
    assert fmt_cell(None) == DASH
    assert fmt_cell(True) == "yes" and fmt_cell(False) == "no"
    assert fmt_cell(0.5, 1) == "0.5"
    assert fmt_mean_sd({"mean": 1.0, "sd": 0.25}, 2) == "1.00 ± 0.25"
    assert fmt_mean_sd({"mean": 1.0, "sd": None}, 2) == "1.00"
    assert fmt_mean_sd({"mean": None, "sd": None}, 2) == DASH
    assert fmt_pct(0.942) == "94.2 %" and fmt_pct(None) == DASH


def test_p_values_in_text_and_in_cells():
    assert p_text(0.0312) == "0.031" and p_text(0.0004) == "< 0.001" and p_text(None) == NA
    assert fmt_p(None) == DASH and fmt_p(0.5) == "0.500"
    assert p_equals(0.0312) == "p = 0.031"
    assert p_equals(0.0004, "Holm p") == "Holm p < 0.001"
    assert p_equals(None) == "p = n/a"
    assert p_equals(None, missing=DASH) == "p = —"
    assert paper_p("<0.001") == "p < 0.001" and paper_p("0.032") == "p = 0.032"


def test_the_papers_numbers_keep_the_precision_it_printed():
    assert printed_decimals(0.942) == 3 and printed_decimals(5.4) == 1 and printed_decimals(12.0) == 1
    assert fmt_quoted(0.942, 1) == "0.942"
    assert fmt_quoted(5.4, 2) == "5.40"
    assert fmt_quoted(None, 2) == DASH
    # a zero has no printed decimals as a float: the finest of its column (Table II's Q-margins)
    margins = [4.89, 5.00, 0.29, 0.25, 0.001, 0.000]
    assert [fmt_quoted(m, 2, margins) for m in margins] == ["4.89", "5.00", "0.29", "0.25", "0.001", "0.000"]
    assert fmt_quoted(0.0, 2) == "0.00"


def _doc(tmp_path):
    fig = tmp_path / "figures" / "fig.png"
    fig.parent.mkdir()
    fig.write_bytes(PNG)
    doc = Doc()
    doc.add(Heading(2, "1. Results"), Para("Ours beside *paper*, **bold** <b>"), Bullets(["one", "two"]),
            Table(["a", "b|c"], [["1 | 2", ""]], "A table"), relative_image(fig, tmp_path, "Fig. 1: a figure"))
    return doc


def test_markdown_holds_every_block(tmp_path):
    md = render_markdown(_doc(tmp_path), "Title")
    assert md.startswith("# Title\n\n## 1. Results\n")
    assert "- one\n- two" in md
    assert "*A table*\n\n| a | b\\|c |\n| --- | --- |\n| 1 \\| 2 |   |" in md
    assert "![Fig. 1: a figure](figures/fig.png)" in md


def test_html_is_one_self_contained_page(tmp_path):
    page = render_html(_doc(tmp_path), "Title <x>")
    assert "<title>Title &lt;x&gt;</title>" in page
    assert "<em>paper</em>" in page and "<strong>bold</strong>" in page and "&lt;b&gt;" in page
    assert "<caption>A table</caption>" in page and "<td>1 | 2</td>" in page
    src = re.search(r'<img alt="Fig. 1: a figure" src="([^"]+)"', page).group(1)
    assert src == "data:image/png;base64," + base64.b64encode(PNG).decode("ascii")


def test_a_figure_outside_the_report_keeps_its_path(tmp_path):
    outside = tmp_path / "elsewhere.png"
    inside = tmp_path / "report" / "figures" / "f.png"
    assert relative_image(outside, tmp_path / "report", "c").rel == str(outside)
    assert relative_image(inside, tmp_path / "report", "c") == Image(inside, "figures/f.png", "c")


def test_write_documents_writes_both_renderings(tmp_path):
    doc = _doc(tmp_path)
    md, page = write_documents(doc, "Title", tmp_path)
    assert md == tmp_path / "report.md" and page == tmp_path / "report.html"
    assert md.read_text(encoding="utf-8") == render_markdown(doc, "Title")
    assert page.read_text(encoding="utf-8") == render_html(doc, "Title")


def test_code_version_names_the_package_version_and_a_commit_or_none():
    info = code_version()
    assert info["version"] == rlbam.__version__
    assert info["commit"] is None or re.fullmatch(r"[0-9a-f]{40}", info["commit"])
    assert info["dirty"] in (None, True, False)


def test_reading_the_commit_leaves_the_checkouts_index_alone(tmp_path):
    """Provenance reads the commit and whether tracked files changed; a plain ``git status`` would
    rewrite a stale index under .git/index.lock, which a study killed at that instant left behind
    (the user's next commit failed). Here a tracked file's time stamp changed since it was staged,
    so plain git status rewrites the index (checked first); provenance's read must not."""
    def git(*args):
        return subprocess.run(["git", "-C", str(tmp_path), "-c", "user.email=t@t", "-c", "user.name=t", *args],
                              check=True, capture_output=True, text=True).stdout

    git("init", "-q")
    (tmp_path / "f.txt").write_text("a\n")
    git("add", "f.txt")
    git("commit", "-qm", "one")
    index = tmp_path / ".git" / "index"

    def stale(second: int) -> int:  # the file's stat no longer matches the index's record of it
        os.utime(tmp_path / "f.txt", ns=(second * 10**9, second * 10**9))
        os.utime(index, ns=((second + 1) * 10**9, (second + 1) * 10**9))
        return index.stat().st_mtime_ns

    before = stale(1)
    git("status", "--porcelain")
    assert index.stat().st_mtime_ns != before  # plain status writes the index (under its lock)
    before = stale(3)
    commit, dirty = git_state(tmp_path)
    assert commit == git("rev-parse", "HEAD").strip() and dirty is False
    assert index.stat().st_mtime_ns == before and not (tmp_path / ".git" / "index.lock").exists()
    (tmp_path / "f.txt").write_text("b\n")
    assert git_state(tmp_path)[1] is True
    assert git_state(tmp_path / "nowhere") == (None, None)


def test_a_runs_blas_provenance_does_not_depend_on_what_the_process_imported_before():
    """A run record names numpy's BLAS, whatever else is loaded: a worker that trained DQL has
    imported numba, which imports scipy and its own OpenBLAS; the next run in that worker must
    record the same provenance as in a fresh one (the resumed-study test compares them)."""
    script = ("import json; from rlbam.reporting.provenance import blas_libraries as b; first = b(); "
              "import scipy.linalg, numba; print(json.dumps([first, b()]))")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    before, after = json.loads(out.stdout)
    assert before == after and len(before) >= 1
    assert all(lib["library"] and lib["file"] for lib in before)
