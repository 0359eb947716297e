"""The report's summary (rlbam.study.overview), its scale banner, its wording by the study's sources,
and the legibility of its figures at the page's width (computed, and measured in chromium)."""

from __future__ import annotations

import copy
import importlib.util
import os
from pathlib import Path

import pytest

from rlbam.reporting import paper
from rlbam.reporting.document import CONTENT_WIDTH_PX, render_markdown
from rlbam.reporting.legibility import MIN_TEXT_PX, shown_text_px, text_px
from rlbam.study import overview, report
from rlbam.study.summary import summary
from test_study_report import BASELINES, CONFIG, synthetic_study

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def paper_runs():
    return synthetic_study(seeds=9)


@pytest.fixture(scope="module")
def small_runs():
    return synthetic_study(seeds=3)


def _markdown(tmp_path, runs, config=CONFIG):
    doc = report.build(tmp_path, runs, BASELINES, config, {"held-out": summary(runs, BASELINES)}, {})
    return render_markdown(doc, "report")


def _own(runs):
    out = copy.deepcopy(runs)
    for r in out:
        r.config["train"]["env"] = {
            "scene_file": {"path": "/lab/data/lab_scenes.jsonl", "sha256": "0" * 64, "test_fraction": 0.2,
                           "split_seed": 0, "split": "group"},
            "profile": {"name": "lab-tokyo"}}
    return out


def test_the_report_opens_with_its_summary(tmp_path, paper_runs):
    md = _markdown(tmp_path, paper_runs)
    headings = [line for line in md.splitlines() if line.startswith("## ")]
    assert headings[0] == "## Summary" and headings[1].startswith("## 1.")
    top = md[:md.index("## 1.")]
    for what in ("**Scale**: 9 seeds x 10,000 training episodes per run, 1,020 test episodes per run (the paper's).",
                 "**Protocol**: held-out", "**Scenes**: simulator scenes", "**Saliency profile**: the paper's tables"):
        assert what in top, what
    assert "Indicative only" not in md  # paper scale: no banner anywhere


def test_the_summary_numbers_are_the_tables_numbers(paper_runs):
    results = summary(paper_runs, BASELINES)
    ov = overview.overview(paper_runs, results, CONFIG)
    for row, t2 in zip(ov["headline"], results["table_ii"]["rows"]):
        assert row["label"] == t2["label"]
        for key in overview.HEADLINE_KEYS:
            assert row["values"][key]["mean"] == t2["values"][key]["mean"]
            assert row["values"][key]["paper"] == t2["values"][key]["paper"]
        assert row["values"]["avg_steps"]["paper_count"] == pytest.approx(t2["values"]["avg_steps"]["mean"] + 1)
    counts = ov["claims"]
    assert sum(counts.values()) == ov["claims_total"] == len(results["claims"])
    verdicts = [c["verdict"] for c in results["claims"]]
    assert counts["holds"] + counts["equivalent"] == verdicts.count("holds")
    largest = ov["largest_differences"]
    assert len(largest) == min(3, len(results["differences"])) and all(d["reasons"] for d in largest)
    sizes = [d["relative"] for d in largest if d["relative"] is not None]
    assert sizes == sorted(sizes, reverse=True)
    every = [abs(d["ours"] - d["paper"]) / abs(d["paper"]) for d in results["differences"] if d.get("ours") is not None
             and d.get("paper")]
    assert sizes[0] == max(every)  # the largest is the largest of all


def test_below_paper_scale_a_banner_on_the_summary_and_the_claims(tmp_path, small_runs):
    md = _markdown(tmp_path, small_runs)
    banner = next(line for line in md.splitlines() if line.startswith("> **Indicative only"))
    assert "3 seeds" in banner and f"{paper.SEEDS} seeds x {paper.TRAINING_EPISODES:,} training episodes" in banner
    assert f"{paper.TEST_EPISODES:,} test episodes" in banner and "--scale paper" in banner
    summary_part = md[:md.index("## 1.")]
    claims_part = md[md.index("## 7."):md.index("## 8.")]
    assert banner in summary_part and banner in claims_part
    assert "Indicative only at this scale." in summary_part


def test_a_labs_scenes_and_profile_are_named_and_differences_called_what_they_are(tmp_path, paper_runs):
    own = _markdown(tmp_path, _own(paper_runs))
    assert "simulator scenes only" not in own
    assert "findings of this reproduction" not in own
    assert "lab_scenes.jsonl" in own and "'lab-tokyo'" in own
    assert "the lab's scenes lab_scenes.jsonl and saliency profile 'lab-tokyo'" in own
    assert "not whether the paper reproduces" in own  # section 9 says these are differences of sources
    assert "on the train scenes of lab_scenes.jsonl" in own  # Table III's resets, where the training was
    ov = overview.overview(_own(paper_runs), summary(paper_runs, BASELINES))
    assert ov["own_sources"] and any("lab_scenes.jsonl" in r for d in ov["largest_differences"] for r in d["reasons"])
    plain = _markdown(tmp_path, paper_runs)
    assert "findings of this reproduction" in plain and "simulator scenes only" in plain


def test_text_px_is_points_by_dpi_by_the_pages_scale():
    assert text_px(11, 150, 1000) == pytest.approx(11 * 150 / 72)  # narrower than the page: shown at 100 %
    assert text_px(11, 150, 2267) == pytest.approx(11 * 150 / 72 * CONTENT_WIDTH_PX / 2267)
    assert text_px(9, 150, 2267) < MIN_TEXT_PX < text_px(11, 150, 2267)  # the 9 pt of before was too small
    assert CONTENT_WIDTH_PX == pytest.approx(1200 - 2 * 1.2 * 16)


@pytest.fixture(scope="module")
def small_report(tmp_path_factory, small_runs):
    out = tmp_path_factory.mktemp("small-study")
    md, page = report.write_report(out, small_runs, BASELINES, CONFIG)
    return out, page


def test_every_figure_shows_no_text_under_11_px(small_report):
    out, _ = small_report
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 7
    for png in pngs:
        assert shown_text_px(png) >= MIN_TEXT_PX, png.name


def _screenshot_module():
    spec = importlib.util.spec_from_file_location("report_screenshot", ROOT / "scripts" / "report_screenshot.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_summary_in_chromium_banner_in_view_and_figures_legible(small_report, tmp_path):
    shot = _screenshot_module()
    missing = [p for p in (shot.CHROMIUM, shot.CHROMEDRIVER) if not Path(p).exists()]
    if missing:
        if os.environ.get("RLBAM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"RLBAM_REQUIRE_BROWSER=1 but {missing} missing (apt-get install chromium chromium-driver)")
        pytest.skip(f"{missing} missing (apt-get install chromium chromium-driver)")
    _, page = small_report
    where = Path(os.environ.get("RLBAM_SCREENSHOT_DIR") or tmp_path)  # set it to keep the screenshot
    where.mkdir(parents=True, exist_ok=True)
    result = shot.screenshot(page, where / "report-summary-quick.png")
    assert (where / "report-summary-quick.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert result["body_width"] == pytest.approx(1200)  # the page at its default width
    banner = result["banner"]
    assert banner and banner["text"].startswith("Indicative only") and banner["bottom"] < banner["viewport"]
    assert len(result["figures"]) >= 7
    for f in result["figures"]:  # as the browser shows them
        assert f["smallest_text_px"] is not None and f["smallest_text_px"] >= MIN_TEXT_PX, f


def test_an_sd_of_float_rounding_shows_as_zero():
    from rlbam.reporting.numbers import fmt_mean_sd

    assert fmt_mean_sd({"mean": 0.928, "sd": 1.4e-16}, 3) == "0.928 ± 0.000"  # three equal seeds
    assert fmt_mean_sd({"mean": 0.126, "sd": 0.00013}, 3) == "0.126 ± 0.00013"  # a small SD stays
