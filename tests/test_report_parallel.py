"""The report's figures and training pools in forked workers (rlbam.study.parallel): the same files
as in one process, a job's error raised in the report's process, every job's CPU time counted."""

from __future__ import annotations

import os

import pytest

from rlbam.learning.train_config import TrainConfig
from rlbam.study import completeness, figures, report
from rlbam.study.parallel import ReportJobs, can_fork
from test_study_report import BASELINES, CONFIG, synthetic_study

needs_fork = pytest.mark.skipif(not can_fork(), reason="the report's workers are forked (Linux)")


def _runs():
    runs = synthetic_study(seeds=2, episodes=120)
    for r in runs:  # a train config per run: the completeness statistics rebuild its pool
        r.config = {"train": TrainConfig(method=r.method, seed=r.seed, episodes=10).to_dict()}
    return runs


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@needs_fork
def test_the_report_written_by_workers_is_the_report_written_in_one_process(tmp_path):
    runs = _runs()
    alone: dict[str, float] = {}
    completeness.forget_pool_keys()
    report.write_report(tmp_path / "one", runs, BASELINES, CONFIG, jobs=1, timings=alone)
    completeness.forget_pool_keys()  # the workers rebuild the pools themselves
    shared: dict[str, float] = {}
    report.write_report(tmp_path / "two", runs, BASELINES, CONFIG, jobs=2, timings=shared)
    one, two = _files(tmp_path / "one"), _files(tmp_path / "two")
    assert sorted(one) == sorted(two)
    assert {f"figures/{name}.png" for name in figures.FIGURES} <= set(one)
    for name in one:  # every PNG, report.md, report.html and statistics.json, byte for byte
        assert one[name] == two[name], name
    assert alone["workers"] == 0 and shared["workers"] == 2
    for t in (alone, shared):  # both pools (seeds 0 and 1) rebuilt and every figure drawn, somewhere
        assert t["cpu pools"] > 0 and t["cpu figures"] > 0
    assert b'"pools": 2' in one["statistics.json"]


def _fails(x: int) -> int:
    raise ValueError(f"job {x} failed")


def _pid(_: int) -> int:
    return os.getpid()


@pytest.mark.parametrize("jobs", [1, pytest.param(2, marks=needs_fork)])
def test_a_jobs_error_is_raised_by_its_result_and_cpu_is_counted_by_kind(jobs):
    with ReportJobs(jobs) as work:
        bad = work.submit("figures", _fails, 3)
        pids = {work.submit("pools", _pid, i).result() for i in range(4)}
        with pytest.raises(ValueError, match="job 3 failed"):
            bad.result()
        assert work.parallel is (jobs > 1)
    assert (os.getpid() in pids) is (jobs == 1)
    assert set(work.cpu) == {"pools"}  # the failed job counts nowhere


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True, "2"])
def test_jobs_must_be_a_positive_integer(jobs):
    with pytest.raises(ValueError, match="jobs: must be an integer >= 1"):
        ReportJobs(jobs)
