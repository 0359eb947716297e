"""``rlbam run`` stops cleanly on every path (issue 18): at --seconds with a quiet stdin, on
SIGINT, SIGTERM and SIGHUP; each writes its stats line last, as whole JSON, exit code 0, and the
stats are counted after the last write."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rlbam.agents.policy_file import MLPPolicy

from polling import wait_for


@pytest.fixture(scope="module")
def policy(tmp_path_factory) -> Path:
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("policy") / "p.npz"
    MLPPolicy([rng.normal(size=(131, 16)), rng.normal(size=(16, 8))], [np.zeros(16), np.zeros(8)]).save(path)
    return path


def _rlbam(*args: str) -> list[str]:
    return [sys.executable, "-m", "rlbam.cli", *args]



def _records(log: Path) -> list[dict]:
    text = log.read_text()
    assert text.endswith("\n"), "the last log line must be complete"
    return [json.loads(line) for line in text.splitlines()]  # every line is whole JSON


def _check_log(log: Path, sink: Path | None = None) -> dict:
    records = _records(log)
    stats = records[-1]
    assert stats["event"] == "stats"
    decisions = [r for r in records if r["event"] == "decision"]
    assert stats["ticks"] == len(decisions) > 0  # counted after the last write
    if sink is not None:
        assert len(sink.read_text().splitlines()) == stats["ticks"]
    return stats


def test_a_quiet_stdin_at_seconds_ends_cleanly(policy, tmp_path):
    log, sink = tmp_path / "run.jsonl", tmp_path / "decisions.jsonl"
    # stdin stays open and silent past the end of the run: the reader thread is waiting in it
    proc = subprocess.Popen(_rlbam("run", "--policy", str(policy), "--source", "-", "--seconds", "1",
                                   "--sink", str(sink), "--log", str(log)),
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, err = proc.communicate(timeout=120)  # communicate closes stdin: only after the run ended
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err.decode()
    assert b"Fatal Python error" not in err
    stats = _check_log(log, sink)
    assert stats["interrupted"] is False and stats["stopped_by"] is None


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_writes_the_stats_line_last_and_exits_0(policy, tmp_path, sig):
    log, sink = tmp_path / "run.jsonl", tmp_path / "decisions.jsonl"
    read, write = os.pipe()  # a quiet stdin, held open by us until the end
    proc = subprocess.Popen(_rlbam("run", "--policy", str(policy), "--source", "-", "--sink", str(sink),
                                   "--log", str(log)),
                            stdin=read, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    os.close(read)
    try:
        assert wait_for(lambda: log.exists() and log.read_text().count('"decision"') >= 10, 120)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        os.close(write)
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err.decode()
    assert b"Fatal Python error" not in err and b"Traceback" not in err
    stats = _check_log(log, sink)
    assert stats["interrupted"] is True and stats["stopped_by"] == sig.name


def test_decisions_lost_to_a_full_disk_are_in_the_logged_stats(policy, tmp_path):
    if not Path("/dev/full").exists():
        pytest.skip("needs /dev/full")
    log = tmp_path / "run.jsonl"
    result = subprocess.run(_rlbam("run", "--policy", str(policy), "--source", "sim:departure_reentry", "--lockstep",
                                   "--sink", "/dev/full", "--log", str(log)), capture_output=True, timeout=300)
    assert result.returncode == 0, result.stderr.decode()
    stats = _check_log(log)
    assert stats["sink_lost"] == stats["ticks"] and stats["sink_error"]
