"""`rlbam compare`: two studies' numbers identical or not, timing and provenance aside
(docs/design.md#identical-numbers)."""

from __future__ import annotations

from dataclasses import replace

from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.files.run_store import RunStore
from run_records import make_record, spec_for

RUNS = [("dql", "eps", 0), ("dql", "hab", 0), ("vql", "eps", 1)]


def write_study(path, *, first_gaze=0.9, wall=1.0, kernel="Haswell", only=None):
    store = RunStore(path)
    for method, mode, seed in only or RUNS:
        spec = spec_for(method, mode, seed)
        record = make_record(method, mode, seed, metrics={"first_gaze": first_gaze if method == "vql" else 0.5},
                             timing={"wall_time_s": wall})
        record = replace(record, provenance={"numerics": {"blas": [{"library": "openblas", "kernel": kernel}]}})
        store.write(spec, record)
    return path


def compare(a, b):
    return CliRunner().invoke(app, ["compare", str(a), str(b)])


def test_the_same_numbers_computed_twice_are_identical_whatever_the_timing_and_provenance(tmp_path):
    a = write_study(tmp_path / "a")
    b = write_study(tmp_path / "b", wall=7.5, kernel="Sandybridge")
    result = compare(a, b)
    assert result.exit_code == 0, result.output
    assert "3 of 3 common runs identical" in result.output


def test_a_changed_number_or_a_missing_run_is_named(tmp_path):
    a = write_study(tmp_path / "a")
    b = write_study(tmp_path / "b", first_gaze=0.8999999)
    result = compare(a, b)
    assert result.exit_code == 1
    assert "vql-eps-s1-held-out" in result.output and ".metrics.first_gaze: 0.9 against 0.8999999" in result.output
    assert "2 of 3 common runs identical" in result.output
    c = write_study(tmp_path / "c", only=RUNS[:2])
    result = compare(a, c)
    assert result.exit_code == 1 and "only in" in result.output and "vql-eps-s1" in result.output


def test_not_a_study_is_a_clear_error(tmp_path):
    result = compare(tmp_path, tmp_path)
    assert result.exit_code != 0 and "no runs/ directory" in result.output
