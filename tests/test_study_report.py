"""rlbam.study.figures and rlbam.study.report on a synthetic study."""

from __future__ import annotations

import html
import json
import re
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.collections import PathCollection
from matplotlib.transforms import Affine2D, Bbox

from rlbam.reporting import paper
from rlbam.study import claims, figures, report
from run_records import make_record

PNG = b"\x89PNG\r\n\x1a\n"

# (mean, sd) per configuration for the synthetic study
PROFILE = {
    ("dql", "eps"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.97, 0.01), avg_steps=(2.3, 0.5), confidence=(0.85, 0.05),
                         q_margin=(4.9, 1.0), certainty=(0.7, 0.05), transfer_score=(0.956, 0.02), normalised_reward=(0.95, 0.02),
                         gen=(0.9, 0.03), resets=(0, 0)),
    ("dql", "hab"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.97, 0.01), avg_steps=(2.1, 0.5), confidence=(0.88, 0.04),
                         q_margin=(5.0, 1.0), certainty=(0.72, 0.05), transfer_score=(0.963, 0.01), normalised_reward=(0.96, 0.02),
                         gen=(0.9, 0.03), resets=(45, 9)),
    ("vql", "eps"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.8, 0.03), avg_steps=(3.7, 0.2), confidence=(0.23, 0.05),
                         q_margin=(0.3, 0.2), certainty=(0.1, 0.03), transfer_score=(0.748, 0.018), normalised_reward=(0.8, 0.03),
                         gen=(0.5, 0.05), resets=(0, 0)),
    ("vql", "hab"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.8, 0.03), avg_steps=(3.7, 0.1), confidence=(0.22, 0.03),
                         q_margin=(0.25, 0.2), certainty=(0.1, 0.03), transfer_score=(0.747, 0.008), normalised_reward=(0.8, 0.03),
                         gen=(0.5, 0.05), resets=(93, 7)),
    ("mol", "eps"): dict(success_rate=(0.999, 0.001), first_gaze_accuracy=(0.6, 0.05), avg_steps=(7.8, 1.5), confidence=(0.2, 0.0),
                         q_margin=(0.001, 0.001), certainty=(0.01, 0.005), transfer_score=(0.717, 0.005), normalised_reward=(0.6, 0.05),
                         gen=(0.4, 0.05), resets=(0, 0)),
    ("mol", "hab"): dict(success_rate=(0.978, 0.013), first_gaze_accuracy=(0.5, 0.05), avg_steps=(3.0, 0.3), confidence=(0.2, 0.0),
                         q_margin=(0.0, 0.0), certainty=(0.01, 0.005), transfer_score=(0.684, 0.02), normalised_reward=(0.5, 0.05),
                         gen=(0.4, 0.05), resets=(7368, 28)),
}
BASELINES = {
    "random": {"overall": {"episodes": 1020, "first_gaze_accuracy": 0.124, "success_rate": 0.999, "stuck": 1, "avg_steps": 7.9}},
    "rule-based": {"overall": {"episodes": 1020, "first_gaze_accuracy": 0.95, "success_rate": 0.95, "stuck": 51, "avg_steps": 1.0}},
}
CONFIG = {"study": {"methods": ["dql", "vql", "mol"], "modes": ["eps", "hab"], "seeds": 9}, "training": {"episodes": 10000}}


def synthetic_study(seeds=9, episodes=400, configs=None, rng_seed=0):
    """Run records (built by run_records); HAB epsilons jump back to 1.0 at random resets."""
    rng = np.random.default_rng(rng_seed)
    runs = []
    for method, mode in configs or PROFILE:
        for seed in range(seeds):
            v = {}
            for k, (m, sd) in PROFILE[(method, mode)].items():
                x = float(rng.normal(m, sd)) if sd else m
                v[k] = min(1.0, max(0.0, x)) if k not in ("avg_steps", "q_margin", "resets") else max(0.0, x)
            eps, e = [], 1.0
            resets_here = rng.random(episodes) < v["resets"] / 10000
            for t in range(episodes):
                e = 1.0 if resets_here[t] else e
                eps.append(e)
                e = max(0.01, e * 0.995)
            metrics = {"episodes": 1020, "first_gaze_accuracy": v["first_gaze_accuracy"], "success_rate": v["success_rate"],
                       "stuck": int(round((1 - v["success_rate"]) * 1020)), "avg_steps": v["avg_steps"],
                       "avg_steps_success": v["avg_steps"], "efficiency": 0.9,
                       "avg_return": -1.0, "confidence": v["confidence"], "q_margin": v["q_margin"], "certainty": v["certainty"],
                       "normalised_reward": v["normalised_reward"], "transfer_score": v["transfer_score"]}
            gen = {k: x for k, x in metrics.items() if k not in ("normalised_reward", "transfer_score")}
            gen["first_gaze_accuracy"] = v["gen"]
            r = int(round(v["resets"]))
            runs.append(make_record(method, mode, seed, metrics=metrics, generalisation=gen,
                                 training={"episodes": 10000, "reset_episodes": r, "reset_episodes_test": r // 2,
                                           "reset_episodes_fresh": r - r // 2, "total_resets": r, "epsilons": eps,
                                           "steps": [2] * episodes, "success": [True] * episodes, "mean_steps": 2.0},
                                 timing={"wall_time_s": 30.0}))
    return runs


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    md, html_path = report.write_report(out, synthetic_study(), BASELINES, CONFIG)
    return out, md, html_path, md.read_text(), html_path.read_text()


def _is_png(path, min_bytes=5000):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > min_bytes


# --------------------------------------------------------------------------- figures


def test_every_figure_is_a_valid_png(written):
    out = written[0]
    assert set(figures.FIGURES) == {"fig2_success", "fig3_steps", "fig4_confidence", "fig5_epsilon", "fig6_resets",
                                    "fig7_transfer", "learning_curves"}
    for name in figures.FIGURES:
        assert _is_png(out / "figures" / f"{name}.png"), name


def test_zero_resets_are_plotted_plus_one(tmp_path):
    runs = synthetic_study(configs=[("dql", "hab"), ("vql", "hab")])
    for r in runs:
        if r.method == "dql":
            r.training.reset_episodes = 0
    assert _is_png(figures.fig6_resets(runs, tmp_path / "f6.png"))


def _diamond_boxes(ax):
    """The paper's diamonds of a drawn panel, in pixels: each scatter's marker path as matplotlib
    scaled it for the draw, at its offset."""
    boxes = []
    for coll in ax.collections:
        if not isinstance(coll, PathCollection) or not len(coll.get_offsets()):
            continue
        x, y = coll.get_offset_transform().transform(coll.get_offsets()[0])
        ext = coll.get_paths()[0].transformed(Affine2D(coll.get_transforms()[0])).get_extents()
        boxes.append(Bbox.from_extents(x + ext.x0, y + ext.y0, x + ext.x1, y + ext.y1))
    return boxes


def _apart(a, b, gap=2):
    """Two boxes with a gap a reader sees (2 px at 150 dpi) on one axis at least, not merely not overlapping."""
    return max(b.x0 - a.x1, a.x0 - b.x1, b.y0 - a.y1, a.y0 - b.y1) >= gap


def test_fig4_value_labels_stand_clear_of_each_other_and_of_the_diamonds(tmp_path, monkeypatch):
    """Two equal means side by side (MOL's confidence, 0.200 and 0.200) used to print as one
    "0.2000.200" in Fig. 4's narrow panels, and a mean just under the paper's (VQL-EPS 0.138
    against 0.227, as in the quick study) wrote its label into the diamond: every value label's
    box must stand clear of the other labels and of every diamond."""
    runs = synthetic_study(seeds=3)
    for r in runs:
        if (r.method, r.mode) == ("vql", "eps"):
            r.evaluation.metrics["confidence"] = 0.138 + 0.0005 * r.seed
    drawn = []
    save = figures.save_figure
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: (drawn.append(fig), save(fig, path))[1])
    figures.fig4_confidence(runs, tmp_path / "f4.png")
    (fig,) = drawn
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        boxes = [t.get_window_extent(renderer) for t in ax.texts if re.fullmatch(r"\d+\.\d+", t.get_text())]
        assert len(boxes) == 6, ax.get_title()  # 3 methods x 2 modes
        diamonds = _diamond_boxes(ax)
        assert len(diamonds) == (6 if "no paper value" not in ax.get_title() else 0), ax.get_title()
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:] + diamonds:
                assert _apart(a, b), (ax.get_title(), a, b)


def test_epsilon_curves_are_downsampled():
    runs = synthetic_study(seeds=3, episodes=2400, configs=[("dql", "eps"), ("dql", "hab")])
    curves = figures.epsilon_curves(runs)
    c = curves[("dql", "eps")]
    assert len(c["mean"]) <= figures.MAX_POINTS and c["runs"] == 3 and c["length"] == 2400
    assert c["sd"].max() == pytest.approx(0.0)  # EPS is deterministic
    assert c["mean"][0] == pytest.approx(np.mean(0.995 ** np.arange(c["block"])))


def test_transfer_ranking_best_first_with_ci():
    ranking = figures.transfer_ranking(synthetic_study())
    means = [r["mean"] for r in ranking]
    assert means == sorted(means, reverse=True)
    assert ranking[0]["label"].startswith("DQL") and all(r["lo"] <= r["mean"] <= r["hi"] for r in ranking)


# --------------------------------------------------------------------------- report


def test_the_configuration_reads_as_settings_not_python(tmp_path):
    """The report's configuration table: lists as ``a, b``, an empty one as ``none``, an unset
    setting as a dash, not Python's ``['a', 'b']`` / ``None`` / ``True``."""
    config = {"study": {"methods": ["dql", "vql"], "tau_sweep": [], "scenes": None, "stress": True}}
    md, _ = report.write_report(tmp_path, synthetic_study(seeds=2, configs=[("dql", "eps"), ("vql", "eps")]), BASELINES, config)
    text = md.read_text()
    for row in ("| study.methods | dql, vql |", "| study.tau_sweep | none |", "| study.scenes | — (default) |",
                "| study.stress | yes |"):
        assert row in text, row
    table = text.split("Configuration of the study:", 1)[1].split("\n\n", 2)[1]
    assert "None" not in table and "[" not in table and "True" not in table


def test_claim_counts_are_written_in_english():
    assert [claims.verdict_count(claims.HOLDS, n) for n in (1, 6)] == ["1 holds", "6 hold"]
    assert [claims.verdict_count(claims.FAILS, n) for n in (1, 2)] == ["1 does not hold", "2 do not hold"]
    assert claims.verdict_count(claims.NOT_SIGNIFICANT, 2) == "2 not significant"


def test_report_files_exist(written):
    out, md, html_path, _, _ = written
    assert md == out / "report.md" and html_path == out / "report.html"
    assert (out / "statistics.json").exists()
    summary = json.loads((out / "statistics.json").read_text())
    assert {"table_ii", "table_iii", "table_iv", "table_v", "claims", "differences"} <= set(summary)


def test_html_embeds_every_figure_and_every_table(written):
    out, _, _, md_text, html_text = written
    assert html_text.count("data:image/png;base64,") == len(figures.FIGURES)
    assert 'src="figures/' not in html_text  # self-contained
    for caption in ("Table II (the paper's metrics; protocol held-out)", "Table II, continued", "Table III", "Table IV",
                    "Table V", "Baselines", "Stress set (protocol held-out)", "Claims"):
        assert f"<caption>{html.escape(caption)}" in html_text, caption
    n_md_tables = len(re.findall(r"^\|( --- \|)+$", md_text, flags=re.M))
    assert html_text.count("<table>") == n_md_tables >= 8
    assert html_text.startswith("<!DOCTYPE html>") and html_text.rstrip().endswith("</html>")


def test_markdown_has_the_papers_numbers_beside_ours(written):
    _, _, _, md, _ = written
    for quoted in ("2.31", "2.08", "16.14", "0.848", "0.963", "4.89", "7368.2", "44.9", "93.3", "12.5 %", "94.2 %",
                   "292.33", "1580.88", "0.573"):
        assert quoted in md, quoted
    table_ii = md[md.index("## 2. Table II"):]  # the summary above holds a shorter table of the same rows
    dql_eps = next(line for line in table_ii.splitlines() if line.startswith("| DQL-EPS | 9 | 1.000"))
    cells = [c.strip() for c in dql_eps.strip("|").split("|")]
    assert cells[6] == f"{paper.TABLE_II[('dql', 'eps')]['steps']:.2f}"  # the paper's steps right after ours
    assert "±" in cells[5] and cells[3] == "1.000"
    assert cells[4] == "0.999"  # the random policy's success beside the success column
    assert "±" in cells[7]  # then the success-only mean, named
    assert "Avg steps (all episodes, a failure as 50)" in md and "Avg steps (successful episodes only)" in md


def test_markdown_tables_are_well_formed(written):
    _, _, _, md, _ = written
    lines = md.splitlines()
    seps = [i for i, line in enumerate(lines) if re.fullmatch(r"\|( --- \|)+", line)]
    assert len(seps) >= 8
    for i in seps:
        ncols = lines[i].count("---")
        j = i + 1
        table = [lines[i - 1]]
        while j < len(lines) and lines[j].startswith("|"):
            table.append(lines[j])
            j += 1
        assert len(table) >= 2
        for line in table:
            cells = re.split(r"(?<!\\)\|", line.strip())[1:-1]
            assert len(cells) == ncols, line


def test_report_sections_and_claims(written):
    out, _, _, md, _ = written
    for heading in ("## 1. Study", "## 2. Table II", "## 3. Table III", "## 4. Table IV", "## 5. Table V",
                    "## 6. Baselines", "## 7. The paper's claims", "## 8. Figures", "## 9. Differences from the paper"):
        assert heading in md
    for name in figures.FIGURES:
        assert f"(figures/{name}.png)" in md and (out / "figures" / f"{name}.png").exists()
    cl = claims.claims(synthetic_study(), BASELINES)
    for c in cl:
        assert f"**({c['id']}) {c['claim']}: {c['verdict']}.**" in md
    assert "| training.episodes | 10000 |" in md and "| study.seeds | 9 |" in md  # the config, flattened
    assert "Runs | 54 of 54" in md


def test_differences_are_generated_from_the_data(written):
    _, _, _, md, _ = written
    section = md.split("## 9. Differences from the paper", 1)[1]
    # MOL-HAB's synthetic steps (3.0) are far below the paper's 16.14
    assert "MOL-HAB avg steps" in section and "16.14" in section and "lower than the paper reports" in section


def test_report_on_degenerate_run_sets(tmp_path):
    # one seed of DQL only: no SD, no CI, no test, four configurations missing; no baselines, no config
    runs = synthetic_study(seeds=1, episodes=50, configs=[("dql", "eps"), ("dql", "hab")])
    md, html_path = report.write_report(tmp_path, runs, None, None)
    text = md.read_text()
    assert "No study configuration was given." in text and "no baseline results" in text
    assert "no runs of VQL-EPS" in text and "not testable" in text and "one run: SD undefined" in text
    assert html_path.read_text().count("data:image/png;base64,") == len(figures.FIGURES)
    for name in figures.FIGURES:
        assert _is_png(tmp_path / "figures" / f"{name}.png", 1000), name
    # no runs at all
    md, html_path = report.write_report(tmp_path / "empty", [], None, None)
    assert "0 of 0" in md.read_text()
    assert html_path.read_text().count("data:image/png;base64,") == len(figures.FIGURES)


def test_code_version_names_the_package():
    info = report.code_version()
    assert info["version"] and (info["commit"] is None or re.fullmatch(r"[0-9a-f]{40}", info["commit"]))


def test_two_protocols_give_a_sensitivity_section_that_names_what_flips(tmp_path):
    held = synthetic_study(seeds=4, rng_seed=1)
    seen = []
    for run in synthetic_study(seeds=4, rng_seed=2):
        run = replace(run, protocol="seen", evaluation=replace(run.evaluation, metrics=dict(run.evaluation.metrics)))
        if run.method == "dql":  # under seen the test states are memorised: DQL succeeds always
            run.evaluation.metrics["success_rate"] = 1.0
        else:  # and the tabular learners look far better
            run.evaluation.metrics["first_gaze_accuracy"] = 0.99
        seen.append(run)
    for run in held:
        if run.method == "dql":
            run.evaluation.metrics["success_rate"] = 0.9
    config = {"protocol": ["held-out", "seen"]}
    md, _ = report.write_report(tmp_path, held + seen, BASELINES, config)
    text = md.read_text()
    assert "## 10. Protocol sensitivity" in text and "Sections 2 to 9 are for protocol held-out" in text
    data = json.loads((tmp_path / "statistics.json").read_text())
    assert data["protocol"] == "held-out" and set(data["protocols"]) == {"held-out", "seen"}
    sens = data["sensitivity"]
    verdicts = {c["id"]: c["verdicts"] for c in sens["claims"]}
    assert verdicts[1] == {"held-out": "does not hold", "seen": "holds"} and 1 in sens["flipped"]
    rows = {(r["label"], r["metric"]): r for r in sens["table_ii"]}
    assert rows[("VQL-EPS", "first_gaze_accuracy")]["changes"] is True
    assert rows[("VQL-EPS", "confidence")]["changes"] is False
    # the main tables are the held-out runs' alone
    t2 = {r["label"]: r for r in data["table_ii"]["rows"]}
    assert t2["DQL-EPS"]["values"]["success_rate"]["mean"] == 0.9
