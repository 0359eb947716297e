"""The documents hold together: every ``docs/design.md#<section>`` (and guide section) named in the
code, the help texts, the tests and the README exists, nothing cites the team's brief instead, every
link and anchor of the README and docs/ resolves, design.md's map names only modules that exist,
and the README fits on a few screens."""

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


# ------------------------------------------------------------------ links, anchors, the map

DOCS = sorted(ROOT.joinpath("docs").glob("*.md"))
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set[str]:
    """Every heading anchor of a Markdown file, GitHub's way (a repeated heading gets -1, -2, ...)."""
    out: set[str] = set()
    in_code = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            in_code = not in_code
        m = None if in_code else re.match(r"#{1,6} (.+)", line)
        if m:
            base = _anchor(m.group(1).strip().replace("`", ""))
            anchor, k = base, 0
            while anchor in out:
                k += 1
                anchor = f"{base}-{k}"
            out.add(anchor)
    return out


def broken_links(path: Path) -> list[str]:
    """The links of a Markdown file whose file or anchor does not exist (web links aside)."""
    bad = []
    text = re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S)  # code blocks hold no links
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            bad.append(f"{target}: no file {dest}")
        elif anchor and (dest.suffix != ".md" or anchor not in _anchors(dest)):
            bad.append(f"{target}: no heading #{anchor} in {dest.name}")
    return bad


def test_every_link_and_anchor_of_the_readme_and_the_docs_resolves():
    assert len(DOCS) >= 4 and ROOT.joinpath("docs", "study.md") in DOCS
    bad = {p.relative_to(ROOT).as_posix(): b for p in [ROOT / "README.md", *DOCS] if (b := broken_links(p))}
    assert not bad, bad


def test_the_docs_cite_only_design_sections_that_exist():
    anchors = _anchors(ROOT / "docs" / "design.md")
    missing = {p.name: sorted(set(found) - anchors) for p in DOCS
               if (found := re.findall(r"design\.md#([\w\-]+)", p.read_text(encoding="utf-8"))) and set(found) - anchors}
    assert not missing, missing


def test_the_link_check_sees_a_broken_file_and_a_broken_anchor(tmp_path):
    (tmp_path / "other.md").write_text("# Title\n\n## A `code` section: here\n\n## A `code` section: here\n")
    page = tmp_path / "page.md"
    page.write_text("[ok](other.md#a-code-section-here) [twice](other.md#a-code-section-here-1) [web](https://x.org/y)\n"
                    "[in page](#top) [gone](missing.md) [no anchor](other.md#nowhere)\n\n# Top\n"
                    "```\n[not a link](inside-code.md)\n```\n")
    assert [b.split(":")[0] for b in broken_links(page)] == ["missing.md", "other.md#nowhere"]


def _map() -> str:
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    assert text.split("\n## ", 2)[1].startswith("The map of the code"), "design.md opens with the map of the code"
    return text.split("## The map of the code", 1)[1].split("\n## ", 1)[0]


def test_the_design_map_names_only_modules_that_exist_and_every_package():
    import test_imports  # the layer order and the module list come from the import test

    section = _map()
    named = set(re.findall(r"`(rlbam(?:\.\w+)*)`", section)) | set(re.findall(r"\((rlbam(?:\.\w+)+)", section))
    assert len(named) > 40
    assert not named - set(test_imports.MODULES), f"the map names modules that do not exist: {sorted(named - set(test_imports.MODULES))}"
    packages = {m for m, path in test_imports.MODULES.items() if path.name == "__init__.py" and m.count(".") == 1}
    table = {m for m in re.findall(r"^\| `(rlbam\.\w+)` \|", section, flags=re.M)}
    assert table == packages, f"the package table and src/rlbam differ: {sorted(table ^ packages)}"
    diagram = re.search(r"```text\n(.+?)\n```", section, flags=re.S).group(1)
    order = [p.split()[0] for p in diagram.split(" -> ")]
    assert order == [layer[0].removeprefix("rlbam.") for layer in test_imports.LAYERS], order


def test_the_readme_fits_on_a_few_screens():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250, len(lines)
    long = [i + 1 for i, line in enumerate(lines) if len(line) > 300]
    assert not long, f"README lines over 300 characters: {long}"
    for doc in ("docs/study.md", "docs/own-data.md", "docs/robot.md"):
        assert f"]({doc})" in "\n".join(lines), f"the README links {doc}"


def test_every_cited_guide_section_exists():
    # the code, the help texts and the scripts cite the guides by path and heading anchor too
    anchors = {p.name: _anchors(p) for p in DOCS}
    missing = {}
    for path in [*_sources(), *ROOT.joinpath("scripts").glob("*")]:
        for name, anchor in re.findall(r"docs/([\w\-]+\.md)(?:#([\w\-]+))?", path.read_text(encoding="utf-8")):
            if name not in anchors or (anchor and anchor not in anchors[name]):
                missing.setdefault(f"docs/{name}#{anchor}", []).append(path.relative_to(ROOT).as_posix())
    assert not missing, missing
