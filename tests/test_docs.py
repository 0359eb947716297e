"""The design document the code cites: every ``docs/design.md#<section>`` named in the code, the
help texts, the tests and the README exists, and nothing cites the team's brief instead."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def _sources() -> list[Path]:
    files = [*ROOT.joinpath("src").rglob("*.py"), *ROOT.joinpath("tests").glob("*.py"),
             *ROOT.joinpath("benchmarks").glob("*.py"), ROOT / "README.md"]
    return [f for f in files if f.is_file()]


def test_every_cited_design_section_exists():
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    anchors = {_anchor(line[3:].strip()) for line in text.splitlines() if line.startswith("## ")}
    missing = {}
    for path in _sources():
        for m in re.finditer(r"design\.md#([\w\-]+)", path.read_text(encoding="utf-8")):
            if m.group(1) not in anchors:
                missing.setdefault(m.group(1), []).append(path.relative_to(ROOT).as_posix())
    assert not missing, missing


def test_nothing_cites_the_brief():
    pattern = re.compile(r"\bSPEC(\.md| \d)")
    hits = [p.relative_to(ROOT).as_posix() for p in _sources() if pattern.search(p.read_text(encoding="utf-8"))]
    hits += ["docs/design.md"] if pattern.search((ROOT / "docs" / "design.md").read_text(encoding="utf-8")) else []
    assert not hits, hits
