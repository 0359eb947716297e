"""Seeing it learn: learning curves, `rlbam plot`, the report's wall time and paper markers,
and plain text when the output is not a terminal."""

import json
import re

import numpy as np
import pytest
from matplotlib.figure import Figure
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.study import figures, report, stats
from rlbam.learning.training import TrainConfig, train_and_save
from run_records import make_record
from test_study_report import BASELINES, CONFIG, synthetic_study

runner = CliRunner()
BOX_DRAWING = re.compile("[\u2500-\u257f]")
PNG = b"\x89PNG\r\n\x1a\n"


def _run(method, mode, seed, success, steps):
    return make_record(method, mode, seed, training={"success": success, "steps": steps, "epsilons": [1.0] * len(steps)})


def test_learning_curves_are_trailing_means_over_seeds():
    # seed 0: the first decision is right from episode 3 on; seed 1: never (two steps each)
    a = _run("dql", "eps", 0, [False, True, True, True], [50, 3, 1, 1])
    b = _run("dql", "eps", 1, [True] * 4, [2, 2, 2, 2])
    data = figures.learning_curve_data([a, b], window=2)
    first = data[("dql", "eps")]["first_correct"]
    # trailing means (window 2) per seed: a = 0, 0, .5, 1; b = 0, 0, 0, 0; mean over seeds
    assert first["mean"].tolist() == pytest.approx([0.0, 0.0, 0.25, 0.5])
    assert first["sd"].tolist() == pytest.approx([0.0, 0.0, np.std([0.5, 0], ddof=1), np.std([1, 0], ddof=1)])
    steps = data[("dql", "eps")]["steps"]
    assert steps["mean"].tolist() == pytest.approx([26.0, 14.25, 2.0, 1.5])


def test_a_v1_study_run_file_gives_the_same_series_as_its_v2_record():
    from rlbam.files.run_record import RunRecord, from_v1

    record = make_record("vql", "hab", 0, training={"success": [True, True], "steps": [1, 4], "epsilons": [1.0, 0.5]})
    data = record.to_dict()
    v1_training = ("episodes", "steps_total", "mean_steps", "success_rate", "test_scene_episodes", "stress_in_pool",
                   "reset_episodes", "reset_episodes_test", "reset_episodes_fresh", "total_resets", "epsilons",
                   "thresholds", "steps", "success")
    v1 = {**{k: v for k, v in data.items() if k not in ("name", "scoring")}, "format": "rlbam-run/1",
          "training": {k: data["training"][k] for k in v1_training}}
    for run in (record, RunRecord.from_dict(from_v1(v1, "v1.json"), "v1.json")):
        series = figures.run_series(run)
        assert series["first_correct"].tolist() == [1.0, 0.0] and series["epsilons"].tolist() == [1.0, 0.5]
        assert set(figures.learning_curve_data([run])) == {("vql", "hab")}


def test_plot_of_a_run_record_file_reads_it_as_a_record(tmp_path):
    record = make_record("vql", "hab", 0, training={"success": [True, False], "steps": [1, 50], "epsilons": [1.0, 0.5]})
    good = tmp_path / "good.json"
    good.write_text(json.dumps(record.to_dict()))
    result = runner.invoke(app, ["plot", str(good)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "good.learning_curves.png").read_bytes()[:8] == PNG
    data = record.to_dict()
    del data["training"]["steps"]  # a record missing a field is refused, naming it
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    result = runner.invoke(app, ["plot", str(bad)])
    assert result.exit_code == 2 and "no field training.steps" in " ".join(result.output.split())


def test_plot_draws_a_run_and_a_study(tmp_path):
    run_dir = tmp_path / "run"
    train_and_save(TrainConfig(method="vql", episodes=120), run_dir, evaluate=False)
    result = runner.invoke(app, ["plot", str(run_dir)])
    assert result.exit_code == 0, result.output
    assert (run_dir / "learning_curves.png").read_bytes()[:8] == PNG
    csv = next((run_dir / "runs").glob("*.csv")).read_text().splitlines()
    assert len(csv) == 121 and csv[0].split(",")[:5] == ["episode", "epsilons", "steps", "success", "first_correct"]
    result = runner.invoke(app, ["plot", str(next((run_dir / "agents").glob("*.npz")))])
    assert result.exit_code == 2 and "run directory it belongs to" in " ".join(result.output.split())


def test_the_report_reads_wall_time_from_timing_and_has_learning_curves(tmp_path):
    runs = synthetic_study(seeds=3, episodes=200)
    for r in runs:  # as the runner stores them: wall time under "timing"
        r.timing.wall_time_s = 12.0
    md, _ = report.write_report(tmp_path, runs, BASELINES, CONFIG)
    text = md.read_text()
    assert re.search(r"\| Training wall time \| 216\.0 s in total, 12\.0 s per run \|", text)
    assert "learning_curves.png" in text and (tmp_path / "figures" / "learning_curves.png").is_file()


@pytest.mark.parametrize("key, has_paper", [("success_rate", True), ("avg_steps", True), ("confidence", True),
                                            ("q_margin", True), ("certainty", False)])
def test_bars_mark_the_papers_value_where_it_has_one(key, has_paper):
    groups = stats.group_runs(synthetic_study(seeds=2, episodes=10))
    ax = Figure().subplots()
    assert bool(figures._bars(ax, groups, key, fmt="{:.2f}").marks) is has_paper
    diamonds = [c for c in ax.collections if len(c.get_offsets()) == 1 and len(c.get_facecolor())
                and c.get_facecolor()[0][:3].tolist() == [1, 1, 1]]
    assert len(diamonds) == (6 if has_paper else 0)


def test_plain_text_when_not_a_terminal(tmp_path):
    result = runner.invoke(app, ["baselines", "--iterations", "1", "--heldout", "0", "--out", str(tmp_path / "b.json")])
    assert result.exit_code == 0, result.output
    assert not BOX_DRAWING.search(result.output)
    assert "| policy" in result.output
    # long lines stay whole: the table title and the notes are not wrapped at 80 columns
    assert any(len(line) > 100 for line in result.output.splitlines())
    result = runner.invoke(app, ["train", "--episodes", "30", "--no-evaluate", "--out", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    assert not BOX_DRAWING.search(result.output) and "30/30" in result.output  # the bar: a percentage


def test_the_training_bar_sees_first_decisions_and_steps_of_recent_episodes():
    from rlbam.learning.training import RECENT, train

    seen = []
    result = train(TrainConfig(method="dql", episodes=RECENT + 30), progress=seen.append)
    last = seen[-1]
    success = np.asarray(result.training.success[-RECENT:])
    steps = np.asarray(result.training.steps[-RECENT:])
    assert last.recent_first_correct == pytest.approx(np.mean(success & (steps == 1)))
    assert last.recent_steps == pytest.approx(steps.mean())
    assert last.recent_first_correct < last.recent_success or last.recent_success == 1.0
