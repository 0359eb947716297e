"""One metric table (rlbam.reporting.metrics) read by the statistics, the adaptive-habituation
comparison, the figures, the differences and the paper comparison: none keeps its own list, and
every row points at a real place of a run record and a real column of the paper's Table II."""

from __future__ import annotations

import dataclasses

import pytest

from rlbam.files.run_record import Evaluation, TrainingRecord, value_at
from rlbam.reporting import metrics, paper
from rlbam.study import adaptive, differences, stats
from run_records import make_record


def test_every_module_reads_the_one_table():
    assert stats.METRICS == {m.key: m.label for m in metrics.TABLE if m.family == metrics.TABLE_IV}
    assert stats.DECIMALS is metrics.DECIMALS and adaptive.DECIMALS is metrics.DECIMALS
    assert stats.LOWER_IS_BETTER is metrics.LOWER_IS_BETTER and adaptive.LOWER_IS_BETTER is metrics.LOWER_IS_BETTER
    assert stats.PAPER_TABLE_II_KEYS is metrics.PAPER_KEYS and differences.PAPER_KEYS is metrics.PAPER_KEYS
    assert list(adaptive.KEYS) == [m.key for m in metrics.TABLE]
    # fewer steps are better wherever steps are compared (adaptive once said otherwise of avg_steps_success)
    assert {"avg_steps", "avg_steps_success", "train_mean_steps", "reset_episodes"} == set(metrics.LOWER_IS_BETTER)


def test_every_row_points_at_a_run_record_field_and_a_paper_column():
    evaluation_fields = {f.name for f in dataclasses.fields(Evaluation)}
    training_fields = {f.name for f in dataclasses.fields(TrainingRecord)}
    paper_columns = {k for row in paper.TABLE_II.values() for k in row}
    for m in metrics.TABLE:
        part, *rest = m.source.split(".")
        # a field path of the RunRecord: evaluation.<block>.<key> or training.<field>
        assert (part == "evaluation" and len(rest) == 2 and rest[0] in evaluation_fields
                or part == "training" and rest and rest[0] in training_fields and len(rest) == 1), m
        assert m.paper_key is None or m.paper_key in paper_columns, m
        assert m.decimals >= 0 and m.label


def test_a_run_value_is_read_where_the_table_says():
    run = make_record("dql", "eps", 0, metrics={"success_rate": 0.5}, generalisation={"first_gaze_accuracy": 0.25},
                      training={"mean_steps": 3.0, "success_rate": 0.75, "reset_episodes": 4})
    assert stats.metric_value(run, "success_rate") == 0.5
    assert stats.metric_value(run, "gen_first_gaze_accuracy") == 0.25
    assert stats.metric_value(run, "train_mean_steps") == 3.0
    assert adaptive.value(run, "train_success_rate") == 0.75 and adaptive.value(run, "reset_episodes") == 4.0
    # an unscored run (no evaluation) has no test value, but still its training's
    unscored = make_record("dql", "eps", 0, metrics=None, training={"mean_steps": 3.0})
    assert stats.metric_value(unscored, "success_rate") is None and stats.metric_value(unscored, "train_mean_steps") == 3.0


def test_a_field_path_reads_record_fields_and_block_entries_only():
    run = make_record("dql", "eps", 0, metrics={"success_rate": 0.5}, stress={"overall": {"first_gaze_accuracy": 0.5}})
    assert value_at(run, "evaluation.stress.overall.first_gaze_accuracy") == 0.5
    assert value_at(run, "training.steps") == run.training.steps and value_at(run, "method") == "dql"
    # a missing step, a method of a record part or an entry below a number: None, never an error
    for path in ("evaluation.generalisation.first_gaze_accuracy", "evaluation.nope", "training.csv", "training.steps.x",
                 "evaluation.metrics.success_rate.x", "to_dict"):
        assert value_at(run, path) is None, path


def test_a_bad_row_or_key_is_refused_by_name():
    with pytest.raises(ValueError, match="better: must be 'higher' or 'lower'.*'x'"):
        metrics.Metric("x", "X", 2, "more")  # type: ignore[arg-type]
    with pytest.raises(KeyError, match="no metric 'nope'"):
        metrics.metric("nope")
