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


def _laid_out_then_saved(fig, path, dpi):
    """The readable reference of ``save_legible``: lay the figure out to find its smallest font,
    then let savefig write the PNG with both text entries."""
    from rlbam.files.atomic_io import atomic_savefig
    from rlbam.reporting import legibility

    smallest = legibility.smallest_font_pt(fig)
    return atomic_savefig(fig, path, dpi=dpi, bbox_inches="tight",
                          metadata={legibility.KEY: f"{smallest:g}", "Software": "rlbam"})


@pytest.mark.parametrize("name", list(figures.FIGURES))
def test_every_figure_saved_with_a_layout_fewer_is_the_png_saved_after_laying_it_out(tmp_path, monkeypatch, name):
    from rlbam.reporting.legibility import shown_text_px

    runs = synthetic_study(seeds=2, episodes=120)
    fast = figures.draw(name, runs, tmp_path / "fast", BASELINES)
    monkeypatch.setattr(figures, "save_legible", _laid_out_then_saved)
    reference = figures.draw(name, runs, tmp_path / "reference", BASELINES)
    assert fast.read_bytes() == reference.read_bytes()
    assert shown_text_px(fast) > 0  # the font's text chunk is there and read back


def test_a_text_chunk_goes_after_the_pngs_last_one_and_a_png_without_one_is_refused():
    import struct
    import zlib

    from rlbam.reporting.legibility import with_text_chunk

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    head, text, idat = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", bytes(13)), chunk(b"tEXt", b"a\x00b"), chunk(b"IDAT", b"x")
    tail = chunk(b"pHYs", bytes(9)) + idat + chunk(b"IEND", b"")
    assert with_text_chunk(head + text + tail, "k", "1.5") == head + text + chunk(b"tEXt", b"k\x001.5") + tail
    with pytest.raises(ValueError, match="no text chunk"):
        with_text_chunk(head + tail, "k", "1")


def test_a_process_told_to_exit_without_collecting_freezes_its_objects_once_at_exit():
    import subprocess
    import sys

    code = ("import atexit, gc\n"
            "atexit.register(lambda: print('frozen at exit:', gc.get_freeze_count() > 0))  # runs after those registered later\n"
            "from rlbam.study.parallel import exit_without_collecting\n"
            "exit_without_collecting(); exit_without_collecting()\n"
            "print('frozen before:', gc.get_freeze_count() > 0)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:2] == ["frozen before: False", "frozen at exit: True"]
