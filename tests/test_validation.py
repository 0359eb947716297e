"""rlbam.validation: the paper's validation protocol (Sec. VI.C) and the sim-to-real gap."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats
from statsmodels.stats.proportion import proportion_confint
from typer.testing import CliRunner

from rlbam.reporting import paper
from rlbam import validation as v
from rlbam.cli import app
from rlbam.world.observation import OBS_DIM
from rlbam.world.perception import NOISE_FREE, PerceptionNoise
from rlbam.agents.policy_file import MLPPolicy
from rlbam.world.saliency import ground_truth
from rlbam.world.scene import TARGETS

runner = CliRunner()
PNG = b"\x89PNG\r\n\x1a\n"


def random_mlp(seed: int = 0) -> MLPPolicy:
    rng = np.random.default_rng(seed)
    sizes = [OBS_DIM, 128, 64, 8]
    return MLPPolicy([rng.normal(0, 1 / math.sqrt(a), (a, b)) for a, b in zip(sizes[:-1], sizes[1:])],
                     [rng.normal(0, 0.1, b) for b in sizes[1:]])


@pytest.fixture(scope="module")
def config() -> v.ValidationConfig:
    return v.ValidationConfig()


@pytest.fixture(scope="module")
def trials(config) -> list[v.Trial]:
    return v.draw_trials(config)


@pytest.fixture(scope="module")
def oracle_gap(config, trials) -> dict:
    return v.gap_decomposition(v.OraclePolicy(), config, trials=trials)


def result(truth: str, target: str, confidence: float | None = 0.8, margin: float | None = 2.0, oversight: bool = False,
           category: str = v.SINGLE, index: int = 0) -> v.TrialResult:
    return v.TrialResult(index, category, truth, target, confidence, margin, oversight)


# ----------------------------------------------------------------------------- trials


def test_trial_counts_are_the_papers(trials, config):
    counts = {c: sum(t.category == c for t in trials) for c in v.CATEGORIES}
    assert counts == {"Single experimenter": 112, "Two experimenters": 157, "Three experimenters": 112, "Low Saliency": 67}
    assert len(trials) == config.n_trials == 448
    assert [t.index for t in trials] == list(range(448))
    for t in trials:
        assert len(t.true_scene.persons) == v.CATEGORY_PERSONS[t.category]
    assert {t.scenario for t in trials if t.category == v.LOW_SALIENCY} == {"empty_room"}
    assert len({t.scenario for t in trials}) == 6  # the whole protocol is used


def test_trials_are_deterministic_per_seed(trials, config):
    again = v.draw_trials(config)
    assert [(t.true_scene, t.perceived_scene, t.truth, t.initial_gaze) for t in again] == \
           [(t.true_scene, t.perceived_scene, t.truth, t.initial_gaze) for t in trials]
    small = v.ValidationConfig(one=6, two=6, three=6, low_saliency=2)
    a, b = v.draw_trials(small), v.draw_trials(replace(small, seed=1))
    assert [t.true_scene for t in a] != [t.true_scene for t in b]


def test_ground_truth_is_the_noise_free_ea_argmax(trials):
    for t in trials:
        assert t.truth == ground_truth(t.true_scene)
        assert t.true_scene.gaze == TARGETS[t.initial_gaze] == t.perceived_scene.gaze
    assert {t.truth_target for t in trials if t.category == v.LOW_SALIENCY} == {"environment"}
    assert len({t.initial_gaze for t in trials}) == 8  # random initial gaze over all targets


def test_perceived_scenes_differ_under_noise_and_not_without(trials, config):
    assert config.noise == v.DEFAULT_NOISE and not config.noise.is_zero
    differ = sum(t.perceived_scene != t.true_scene for t in trials)
    assert differ > 0.5 * sum(t.category != v.LOW_SALIENCY for t in trials)
    clean = v.perceive_trials(trials, NOISE_FREE, config.seed)
    assert all(t.perceived_scene == t.true_scene for t in clean)
    # the same trials, the same truths: only the perception changes
    assert [t.truth for t in clean] == [t.truth for t in trials]
    assert all(t.perceived_scene == t.true_scene for t in trials if t.category == v.LOW_SALIENCY)  # nobody to perturb


def test_config_validates():
    with pytest.raises(ValueError, match="initial_gaze"):
        v.ValidationConfig(initial_gaze="left")
    with pytest.raises(ValueError, match="one"):
        v.ValidationConfig(one=-1)
    with pytest.raises(ValueError, match="min_confidence"):
        v.ValidationConfig(min_confidence=1.5)


# --------------------------------------------------------------------------- analysis


def test_wilson_ci_matches_statsmodels_and_the_formula():
    lo, hi = v.wilson(9, 10)
    assert (lo, hi) == pytest.approx(proportion_confint(9, 10, alpha=0.05, method="wilson"))
    z, p, n = 1.959963984540054, 0.9, 10
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert (lo, hi) == pytest.approx((centre - half, centre + half))
    assert v.wilson(0, 0) == (None, None)
    rs = [result("person1", "person1")] * 9 + [result("person1", "person2")]
    row = v.analyse(rs)["table_vi"]["overall"]
    assert row["accuracy"] == 0.9 and row["ci"] == pytest.approx([lo, hi])
    # the paper's overall CI is the Wilson interval of 426 / 448
    assert v.wilson(426, 448) == pytest.approx(paper.TABLE_VI["Overall"]["ci"], abs=6e-4)


def test_table_vi_by_category():
    rs = [result("person1", "person1", category=v.SINGLE), result("person1", "person2", category=v.SINGLE),
          result("environment", "environment", category=v.LOW_SALIENCY), result("object", "object", category="my lab")]
    t6 = v.table_vi(rs)
    assert [r["category"] for r in t6["rows"]] == [v.SINGLE, v.LOW_SALIENCY, "my lab"]
    assert [r["accuracy"] for r in t6["rows"]] == [0.5, 1.0, 1.0]
    assert t6["rows"][0]["paper"]["accuracy"] == 0.938 and t6["rows"][2]["paper"] is None
    assert t6["overall"]["n"] == 4 and t6["overall"]["correct"] == 3


def test_per_class_metrics_on_a_hand_made_set():
    rs = [result("person1", "person1"), result("person1", "person2"), result("person2", "person2"),
          result("environment", "person1")]
    t7 = v.table_vii(rs)
    rows = {r["class"]: r for r in t7["rows"]}
    assert len(rows) == 8
    assert (rows["person1"]["precision"], rows["person1"]["recall"], rows["person1"]["support"]) == (0.5, 0.5, 2)
    assert (rows["person2"]["precision"], rows["person2"]["recall"]) == (0.5, 1.0)
    assert rows["person2"]["f1"] == pytest.approx(2 * 0.5 * 1.0 / 1.5)
    assert (rows["environment"]["precision"], rows["environment"]["recall"], rows["environment"]["support"]) == (0.0, 0.0, 1)
    # never the truth nor a decision: shown as 0.000 with support 0 (like the paper's object row), not in the macro
    assert rows["object"] == {**rows["object"], "precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 0, "in_macro": False}
    assert t7["macro"]["classes"] == ["person1", "person2", "environment"]
    assert t7["macro"]["precision"] == pytest.approx((0.5 + 0.5 + 0.0) / 3)
    assert t7["macro"]["recall"] == pytest.approx((0.5 + 1.0 + 0.0) / 3)
    conf = v.confusion(rs)["matrix"]
    assert conf[0][0] == 1 and conf[0][1] == 1 and conf[1][1] == 1 and conf[7][0] == 1 and sum(map(sum, conf)) == 4


def test_confidence_analysis_on_hand_made_results():
    good = [0.9, 0.8, 0.95, 0.85, 0.7]
    bad = [0.5, 0.65, 0.4]
    rs = [result("person1", "person1", c, margin=3.0) for c in good] + [result("person1", "person2", c, margin=1.0) for c in bad]
    c = v.confidence_analysis(rs)
    welch = stats.ttest_ind(good, bad, equal_var=False)
    assert c["t"] == pytest.approx(welch.statistic) and c["p"] == pytest.approx(welch.pvalue)
    # Welch by hand
    g, b = np.array(good), np.array(bad)
    t = (g.mean() - b.mean()) / math.sqrt(g.var(ddof=1) / len(g) + b.var(ddof=1) / len(b))
    assert c["t"] == pytest.approx(t)
    assert c["correct"]["mean"] == pytest.approx(g.mean()) and c["correct"]["sd"] == pytest.approx(g.std(ddof=1))
    assert c["spearman_rho"] > 0 and c["spearman_rho"] == pytest.approx(stats.spearmanr(good + bad, [1] * 5 + [0] * 3)[0])
    assert c["margin_ratio"] == pytest.approx(3.0)
    assert c["share_above_070"] == pytest.approx(4 / 8)  # 0.70 itself is not above
    assert c["share_040_060"] == pytest.approx(2 / 8)
    # confident errors turn the correlation negative
    flipped = [result("person1", "person1", c) for c in bad] + [result("person1", "person2", c) for c in good]
    assert v.confidence_analysis(flipped)["spearman_rho"] < 0


def test_oversight_catch_and_cost_arithmetic():
    rs = ([result("person1", "person1", oversight=False)] * 6 + [result("person1", "person1", oversight=True)] * 2
          + [result("person1", "object", oversight=True)] * 3 + [result("person1", "object", oversight=False)] * 1)
    o = v.oversight_analysis(rs)
    assert (o["n"], o["flagged"], o["errors"], o["caught"], o["missed"], o["cost"]) == (12, 5, 4, 3, 1, 2)
    assert o["recall_on_errors"] == pytest.approx(3 / 4)
    assert o["cost_share"] == pytest.approx(2 / 8)
    assert o["precision"] == pytest.approx(3 / 5)
    assert o["unflagged_accuracy"] == pytest.approx(6 / 7)


def test_degenerate_cases_do_not_crash_and_say_why():
    perfect = [result("person1", "person1", 0.74, 3.0), result("environment", "environment", 0.74, 3.0)]
    a = v.analyse(perfect)
    assert a["table_vi"]["overall"]["accuracy"] == 1.0
    c = a["confidence"]
    assert c["t"] is None and c["spearman_rho"] is None and c["margin_ratio"] is None
    assert any("no incorrect decisions" in n for n in c["notes"])
    assert any("every decision is correct" in n for n in c["notes"])
    assert a["oversight"]["recall_on_errors"] is None and any("no errors" in n for n in a["oversight"]["notes"])
    one_class = [result("environment", "environment"), result("environment", "person1")]
    assert any("one class only" in n for n in v.analyse(one_class)["table_vii"]["notes"])
    constant = [result("person1", "person1", 0.7415, 3.0)] * 3 + [result("person1", "person2", 0.7415, 3.0)] * 3
    c = v.confidence_analysis(constant)
    assert c["t"] is None and c["spearman_rho"] is None and any("constant" in n for n in c["notes"])
    empty = v.analyse([])
    assert empty["n"] == 0 and empty["table_vi"]["overall"]["accuracy"] is None and empty["notes"]
    no_q = v.confidence_analysis([result("person1", "environment", None, None)])
    assert no_q["n"] == 0 and no_q["without_confidence"] == 1
    json.dumps(v.analyse(perfect))  # JSON-ready


# --------------------------------------------------------------------- policies and gap


def test_oracle_is_perfect_noise_free_and_loses_under_noise(trials, config):
    oracle = v.OraclePolicy()
    free = v.run_trials(oracle, v.perceive_trials(trials, NOISE_FREE, config.seed), config)
    assert all(r.correct for r in free)
    assert {round(r.confidence, 4) for r in free} == {0.7416} and {r.margin for r in free} == {3.0}
    noisy = v.run_trials(oracle, trials, config)
    acc = sum(r.correct for r in noisy) / len(noisy)
    assert 0.8 < acc < 1.0


def test_random_mlp_runs_through_the_gaze_decider(trials, config):
    results = v.run_trials(random_mlp(), trials[:40], config)
    assert len(results) == 40 and all(0 < r.confidence < 1 and r.margin >= 0 for r in results)
    assert all(r.oversight == (r.confidence < 0.6 or r.margin < 1.5) for r in results)
    with pytest.raises(ValueError, match="inputs"):
        v.run_trials(MLPPolicy([np.zeros((5, 8))], [np.zeros(8)]), trials[:1], config)


def test_gap_decomposition_runs_and_reports_its_parts(oracle_gap):
    g = oracle_gap
    names = [s["setting"] for s in g["settings"]]
    assert names == ["noise-free", "miss_rate", "distance_sigma_m", "activity_confusion", "orientation_sigma_deg", "all sources"]
    assert g["settings"][0]["accuracy"] == 1.0 and g["settings"][0]["drop_points"] == 0.0
    a = g["attribution"]
    assert a["policy_limitations"] == 0.0
    assert a["sensor_noise"] > 0 and a["total"] == pytest.approx(a["sensor_noise"] + a["policy_limitations"])
    assert a["distribution_shift"] is None and "not modelled" in g["mapping"]["distribution_shift"]
    assert set(a["per_source"]) == {"miss_rate", "distance_sigma_m", "activity_confusion", "orientation_sigma_deg"}
    assert all(d >= 0 for d in a["per_source"].values())  # a perfect policy can only lose to noise
    assert a["interaction"] == pytest.approx(a["sensor_noise"] - a["sum_of_single_sources"])
    assert g["paper"] == {"total": 4.9, "sensor_noise": 2.5, "distribution_shift": 1.5, "policy_limitations": 0.9}
    # a noise model with one source on: noise-free, that source, all
    one = v.gap_settings(PerceptionNoise(miss_rate=0.1))
    assert [n for n, _ in one] == ["noise-free", "miss_rate", "all sources"]



def test_validate_reuses_its_own_run_as_the_all_sources_setting(config, trials, oracle_gap):
    policy = random_mlp(3)
    results = v.run_trials(policy, trials, config)
    reused = v.gap_decomposition(policy, config, trials=trials, all_sources=results)
    rerun = v.gap_decomposition(policy, config, trials=trials)
    assert reused["settings"] == rerun["settings"]
    assert reused["settings"][-1]["accuracy"] == v.analyse(results)["table_vi"]["overall"]["accuracy"]


# ----------------------------------------------------------------------------- report


def test_report_puts_the_papers_figures_beside_ours(tmp_path, trials, config, oracle_gap):
    results = v.run_trials(v.OraclePolicy(), trials, config)
    analysis = v.analyse(results)
    md, html_path = v.write_validation_report(tmp_path, analysis, oracle_gap, config, source="oracle")
    text = md.read_text()
    ours = analysis["table_vi"]["overall"]
    for quoted in ("95.1 %", "[92.7, 96.7] %", "98.1 %", "[94.5, 99.3] %", "88.1 %", "0.752 ± 0.221", "0.562 ± 0.318",
                   "t = 3.21, p = 0.002", "2.906", "0.867", "3.35x", "0.42, p < 0.001", "62 %", "0.784", "0.549"):
        assert quoted in text, quoted
    assert f"{100 * ours['accuracy']:.1f} %" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("| Overall |"))
    assert f"{100 * ours['accuracy']:.1f} %" in line and "95.1 %" in line  # ours beside the paper's, one row
    for part in ("Sensor noise and perception errors | 2.5", "| 1.5 | not modelled", "Genuine policy limitations | 0.9 | 0.0",
                 "Total gap from 100 % | 4.9"):
        assert part in text, part
    assert "295 correct of 448" in text  # the note on Table VII's own arithmetic
    html = html_path.read_text()
    assert "data:image/png;base64," in html and 'src="fig8.png"' not in html
    assert (tmp_path / "fig8.png").read_bytes().startswith(PNG)
    data = json.loads((tmp_path / "validation.json").read_text())
    assert data["analysis"]["n"] == 448 and data["paper"]["table_vi"]["Overall"]["accuracy"] == 0.951
    assert data["gap"]["attribution"]["policy_limitations"] == 0.0 and data["config"]["noise"]["miss_rate"] == 0.03


def test_fig8_png(tmp_path):
    rs = [result("person1", "person1"), result("person2", "person1"), result("environment", "environment")]
    path = v.fig8_confusion(rs, tmp_path / "f.png")
    assert path.read_bytes().startswith(PNG)


# ----------------------------------------------------------------------- a lab's trials


def write_lines(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


GOOD = [
    '{"target": "person1", "confidence": 0.9, "margin": 3.1, "truth": "person1", "category": "Single experimenter"}',
    '{"target": "person2", "confidence": 0.55, "margin": 0.4, "truth": "person1"}',
    '',
    '{"t": 1.5, "target": "environment", "action": 7, "look_at": [3, 0, 1.5], "confidence": null, "margin": null, '
    '"oversight": false, "truth": "environment", "scene": {"persons": []}}',
]


def test_load_trials_jsonl(tmp_path):
    rs = v.load_trials_jsonl(write_lines(tmp_path / "t.jsonl", GOOD))
    assert [(r.target, r.truth, r.line) for r in rs] == [("person1", "person1", 1), ("person2", "person1", 2),
                                                         ("environment", "environment", 4)]
    assert rs[1].oversight is True and rs[0].oversight is False  # computed from the thresholds
    assert [r.category for r in rs] == [v.SINGLE, v.UNSPECIFIED, v.LOW_SALIENCY]  # from the scene's person count
    a = v.analyse(rs)
    assert a["table_vi"]["overall"]["correct"] == 2 and a["confidence"]["without_confidence"] == 1


def test_malformed_lines_are_reported_with_number_and_field(tmp_path):
    lines = GOOD + ['{"target": "person1", "confidence": "high", "margin": 1, "truth": "person1"}',
                    'not json',
                    '{"target": "person1", "confidence": 0.9, "margin": 1, "truth": "person7"}',
                    '{"target": "person1", "confidence": 0.9, "margin": 1, "truht": "person1"}',
                    '{"target": "person1", "action": 3, "confidence": 0.9, "margin": 1, "truth": "person1"}',
                    '{"target": "person1", "confidence": 0.9, "margin": 1, "truth": "person1", "scene": {"persons": [{"slot": 9}]}}']
    path = write_lines(tmp_path / "bad.jsonl", lines)
    with pytest.raises(v.TrialsFileError) as err:
        v.load_trials_jsonl(path)
    got = [(p.line, p.field) for p in err.value.problems]
    assert got == [(5, "confidence"), (6, "line"), (7, "truth"), (8, "truht"), (9, "action"), (10, "scene.persons[0].slot")]
    assert "line 5: confidence" in str(err.value)
    with pytest.warns(UserWarning) as caught:
        rs = v.load_trials_jsonl(path, skip_malformed=True)
    assert len(rs) == 3
    assert [str(w.message).split("skipped ")[1].split(":")[0] for w in caught] == [f"line {n}" for n in range(5, 11)]


def test_trials_round_trip(tmp_path, trials, config):
    results = v.run_trials(random_mlp(1), trials[::20], config)
    path = v.write_trials_jsonl(results, tmp_path / "trials.jsonl")
    back = v.load_trials_jsonl(path)
    assert [(r.category, r.truth, r.target, r.confidence, r.margin, r.oversight) for r in back] == \
           [(r.category, r.truth, r.target, r.confidence, r.margin, r.oversight) for r in results]
    assert v.analyse(back)["table_vii"] == v.analyse(results)["table_vii"]


# ----------------------------------------------------------------------------- the CLI


def test_cli_validate_trials(tmp_path):
    path = write_lines(tmp_path / "t.jsonl", GOOD)
    out = tmp_path / "out"
    res = runner.invoke(app, ["validate", "--trials", str(path), "--out", str(out)], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    assert "Table VI" in res.output and "95.1 %" in res.output and "0.752 ± 0.221" in res.output
    assert (out / "report.md").is_file() and (out / "report.html").is_file() and (out / "fig8.png").is_file()
    assert json.loads((out / "validation.json").read_text())["analysis"]["n"] == 3


def test_cli_validate_reports_a_malformed_line(tmp_path):
    path = write_lines(tmp_path / "t.jsonl", GOOD + ['{"target": "person1", "confidence": 0.9, "margin": 1}'])
    res = runner.invoke(app, ["validate", "--trials", str(path), "--out", str(tmp_path / "o")], env={"COLUMNS": "200"})
    assert res.exit_code == 2
    assert "line 5: truth: required field is missing" in res.output
    res = runner.invoke(app, ["validate", "--trials", str(path), "--out", str(tmp_path / "o"), "--skip-malformed"],
                        env={"COLUMNS": "200"})
    assert res.exit_code == 0 and "line 5" in res.output


def test_cli_validate_a_line_over_the_limit_names_the_option_that_raises_it(tmp_path):
    """A trial line longer than --max-line-bytes (1 MiB by default) is a malformed line read past
    without being held; the refusal says how to score it (a larger --max-line-bytes), and with
    one the line is a trial like any other."""
    long = json.dumps({"target": "person1", "confidence": 0.9, "margin": 3.0, "truth": "person1", "note": "x" * 3000})
    path = write_lines(tmp_path / "t.jsonl", GOOD + [long])
    base = ["validate", "--trials", str(path), "--out", str(tmp_path / "o")]
    res = runner.invoke(app, base + ["--max-line-bytes", "2000"], env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "line 5: line: line longer than 2000 bytes" in res.output
    assert "raise --max-line-bytes (now 2,000)" in res.output
    res = runner.invoke(app, base + ["--max-line-bytes", "2000", "--skip-malformed"], env={"COLUMNS": "200"})
    assert res.exit_code == 0 and "3 trials from" in res.output
    res = runner.invoke(app, base + ["--max-line-bytes", "4000"], env={"COLUMNS": "200"})
    assert res.exit_code == 0 and "4 trials from" in res.output
    res = runner.invoke(app, base + ["--max-line-bytes", "0"], env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "--max-line-bytes: must be an integer >= 1 (got 0)" in res.output
    res = runner.invoke(app, ["validate", "--trials", str(path), "--out", str(tmp_path / "o")], env={"COLUMNS": "200"})
    assert res.exit_code == 0 and "4 trials from" in res.output  # 3 kB is well under the default 1 MiB
    policy = random_mlp().save(tmp_path / "p.npz")
    res = runner.invoke(app, ["validate", "--policy", str(policy), "--max-line-bytes", "4000"], env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "--max-line-bytes: applies to --trials only" in res.output


def test_an_rlbam_run_log_is_scored_as_a_robot_log(tmp_path):
    """The engineer's first day without ROS: a recorded stream through ``rlbam run --log``, then
    ``rlbam validate --trials`` on that log. Its decision events are the ticks (their truth the EA
    target of the scene decided on), its start, skipped and stats events the run's own record."""
    policy = random_mlp().save(tmp_path / "p.npz")
    stream = tmp_path / "mp.jsonl"
    env = {"COLUMNS": "200"}
    res = runner.invoke(app, ["simulate", "-s", "multiparty", "--seconds", "8", "--seed", "3", "--out", str(stream)], env=env)
    assert res.exit_code == 0, res.output
    with stream.open("a") as f:
        f.write("not a scene\n")  # a skipped frame: a "skipped" event in the log
    log = tmp_path / "run.log.jsonl"
    res = runner.invoke(app, ["run", "--policy", str(policy), "--source", str(stream), "--lockstep", "--log", str(log)], env=env)
    assert res.exit_code == 0, res.output
    events = [json.loads(line) for line in log.read_text().splitlines()]
    assert {e["event"] for e in events} == {"start", "decision", "skipped", "stats"}
    res = runner.invoke(app, ["validate", "--trials", str(log), "--out", str(tmp_path / "v")], env=env)
    assert res.exit_code == 0, res.output
    ticks = sum(e["event"] == "decision" for e in events)
    assert f"{ticks} ticks grouped into" in res.output
    report = json.loads((tmp_path / "v" / "validation.json").read_text())
    assert report["robot_ticks"]["ticks"] == ticks and report["robot_ticks"]["no_truth"] == 0
    # a line that claims to be a run log's but names no event of one is malformed, not skipped
    lines = log.read_text().splitlines()
    write_lines(tmp_path / "odd.jsonl", lines[:5] + ['{"event": "decisoin", "t": 0.0}'])
    res = runner.invoke(app, ["validate", "--trials", str(tmp_path / "odd.jsonl"), "--out", str(tmp_path / "v2")], env=env)
    assert res.exit_code == 2 and "line 6: event: must be one of start, decision, skipped, gap, stats" in res.output


def test_validate_given_a_scene_stream_says_how_to_score_one(tmp_path):
    """A first-day mistake: the recorded scenes given to --trials instead of the decisions made on
    them. The refusal says what the file is and the two commands that score it."""
    stream = tmp_path / "mp.jsonl"
    assert runner.invoke(app, ["simulate", "-s", "multiparty", "--seconds", "1", "--out", str(stream)]).exit_code == 0
    res = runner.invoke(app, ["validate", "--trials", str(stream), "--out", str(tmp_path / "v")], env={"COLUMNS": "300"})
    assert res.exit_code == 2 and "holds scenes (persons), not decisions" in res.output
    assert f"rlbam run --policy POLICY.npz --source {stream} --lockstep --log run.log.jsonl" in res.output
    # a trials file with one stray scene line among its trials keeps the line-by-line report
    path = write_lines(tmp_path / "t.jsonl", GOOD + [stream.read_text().splitlines()[0]])
    res = runner.invoke(app, ["validate", "--trials", str(path), "--out", str(tmp_path / "v2")], env={"COLUMNS": "300"})
    assert res.exit_code == 2 and "line 5: persons: unknown field" in res.output


def test_cli_validate_options(tmp_path):
    path = write_lines(tmp_path / "t.jsonl", GOOD)
    res = runner.invoke(app, ["validate"], env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "exactly one of --policy" in res.output
    res = runner.invoke(app, ["validate", "--trials", str(path), "--miss-rate", "0.1"], env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "--miss-rate: applies to --policy only" in res.output
    policy = random_mlp().save(tmp_path / "p.npz")
    res = runner.invoke(app, ["validate", "--policy", str(policy), "--miss-rate", "2"], env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "--miss-rate (miss_rate)" in res.output
    res = runner.invoke(app, ["validate", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0 and "448" in res.output and "--no-gap" in res.output and "0.03" in res.output


def test_cli_validate_policy(tmp_path):
    policy = random_mlp().save(tmp_path / "p.npz")
    out = tmp_path / "val"
    res = runner.invoke(app, ["validate", "--policy", str(policy), "--out", str(out), "--orientation-sigma", "0"],
                        env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    for text in ("Table VI", "Table VII", "Welch", "Sim-to-real gap", "missed detections only", "not modelled", "2.5", "0.9"):
        assert text in res.output, text
    assert "orientation noise only" not in res.output  # that source was turned off
    data = json.loads((out / "validation.json").read_text())
    assert data["config"]["noise"] == {"miss_rate": 0.03, "distance_sigma_m": 0.15, "activity_confusion": 0.05,
                                       "orientation_sigma_deg": 0.0}
    assert len((out / "trials.jsonl").read_text().splitlines()) == 448


def test_ros_decision_records_plus_truth_are_trials(tmp_path):
    """A /rlbam/decision message (the decision record of run and the ROS node) plus "truth" is a
    trial, as a JSON line and as `rostopic echo` prints it."""
    from rlbam.runtime.decision import DECISION_FIELDS, ROBOT_FIELDS

    record = {"t": 2.5, "target": "person2", "action": 1, "look_at": [2.0, -0.8, 1.6], "confidence": 0.8, "margin": 2.0,
              "oversight": False, "source": "hold", "proposal": "person1", "tick": 75, "stamp": 1797302785.9,
              "frame_id": "base_link", "target_id": "ben", "ids": {"anna": 1, "ben": 2}, "age_s": 0.03}
    assert set(record) == set(DECISION_FIELDS + ROBOT_FIELDS)
    line = json.dumps({**record, "truth": "person2"})
    rs = v.load_trials_jsonl(write_lines(tmp_path / "ros.jsonl", [line]))
    assert [(r.target, r.truth, r.oversight) for r in rs] == [("person2", "person2", False)]
    # rostopic echo /rlbam/decision: data: "<json>" and --- between messages
    echoed = ["data: " + json.dumps(line), "---", "data: " + json.dumps(json.dumps({**record, "truth": "person1"})), "---"]
    # two ticks, two truths: two trials when every change of the truth starts one
    rs = v.read_trials(write_lines(tmp_path / "echo.txt", echoed), min_trial_s=0).results
    assert [(r.target, r.truth, r.line) for r in rs] == [("person2", "person2", 1), ("person2", "person1", 3)]
    # a typo still fails, naming the field
    with pytest.raises(v.TrialsFileError, match="targt_id"):
        v.load_trials_jsonl(write_lines(tmp_path / "typo.jsonl", [json.dumps({**record, "targt_id": "x", "truth": "person2"})]))
