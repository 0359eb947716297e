"""One metric table (rlbam.reporting.metrics) read by the statistics, the adaptive-habituation
comparison, the figures, the differences and the paper comparison: none keeps its own list, and
every row points at a real place of a run record and a real column of the paper's Table II."""

from __future__ import annotations

import dataclasses

import pytest

from rlbam.files.run_record import EVALUATION_BLOCKS, TrainingRecord
from rlbam.reporting import metrics, paper
from rlbam.study import adaptive, differences, stats


def test_every_module_reads_the_one_table():
    assert stats.METRICS == {m.key: m.label for m in metrics.TABLE if m.family == metrics.TABLE_IV}
    assert stats.DECIMALS is metrics.DECIMALS and adaptive.DECIMALS is metrics.DECIMALS
    assert stats.LOWER_IS_BETTER is metrics.LOWER_IS_BETTER and adaptive.LOWER_IS_BETTER is metrics.LOWER_IS_BETTER
    assert stats.PAPER_TABLE_II_KEYS is metrics.PAPER_KEYS and differences.PAPER_KEYS is metrics.PAPER_KEYS
    assert list(adaptive.KEYS) == [m.key for m in metrics.TABLE]
    # fewer steps are better wherever steps are compared (adaptive once said otherwise of avg_steps_success)
    assert {"avg_steps", "avg_steps_success", "train_mean_steps", "reset_episodes"} == set(metrics.LOWER_IS_BETTER)


def test_every_row_points_at_a_run_record_field_and_a_paper_column():
    training_fields = {f.name for f in dataclasses.fields(TrainingRecord)}
    paper_columns = {k for row in paper.TABLE_II.values() for k in row}
    for m in metrics.TABLE:
        section, key = m.source
        assert section in EVALUATION_BLOCKS or (section == "training" and key in training_fields), m
        assert m.paper_key is None or m.paper_key in paper_columns, m
        assert m.decimals >= 0 and m.label


def test_a_run_value_is_read_where_the_table_says():
    run = {"metrics": {"success_rate": 0.5}, "generalisation": {"first_gaze_accuracy": 0.25},
           "training": {"mean_steps": 3.0, "success_rate": 0.75, "reset_episodes": 4}}
    assert stats.metric_value(run, "success_rate") == 0.5
    assert stats.metric_value(run, "gen_first_gaze_accuracy") == 0.25
    assert stats.metric_value(run, "train_mean_steps") == 3.0
    assert adaptive.value(run, "train_success_rate") == 0.75 and adaptive.value(run, "reset_episodes") == 4.0


def test_a_bad_row_or_key_is_refused_by_name():
    with pytest.raises(ValueError, match="better: must be 'higher' or 'lower'.*'x'"):
        metrics.Metric("x", "X", 2, "more")  # type: ignore[arg-type]
    with pytest.raises(KeyError, match="no metric 'nope'"):
        metrics.metric("nope")
