"""Outputs never destroy data (issue 18): a sink that is the log, a log another live run holds, a
lock file that is a symbolic link, temp-file cleanup through a symlinked folder, and the temp
files a killed `rlbam train` left."""

from __future__ import annotations

import fcntl
import os

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.agents.policy_file import MLPPolicy
from rlbam.study.lock import StudyLockedError, remove_stale_parts, study_lock

runner = CliRunner()


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("policy") / "p.npz"
    MLPPolicy([rng.normal(size=(131, 16)), rng.normal(size=(16, 8))], [np.zeros(16), np.zeros(8)]).save(path)
    return path


def _run(policy, *extra):
    return runner.invoke(app, ["run", "--policy", str(policy), "--source", "sim:departure_reentry", "--lockstep",
                               "--seconds", "1", *extra])


def test_a_sink_that_is_the_log_is_refused(policy, tmp_path):
    target = tmp_path / "out.jsonl"
    target.write_text("precious\n")
    (tmp_path / "sub").mkdir()
    for sink, log in ((target, target), (tmp_path / "sub" / ".." / "out.jsonl", target)):
        result = _run(policy, "--sink", str(sink), "--log", str(log))
        assert result.exit_code == 2 and "is the --sink file" in result.output
    assert target.read_text() == "precious\n"


def test_a_log_another_live_run_holds_is_refused_and_left_whole(policy, tmp_path):
    log = tmp_path / "run.jsonl"
    log.write_text('{"event":"start"}\n')
    with open(log, "a") as held:  # what a live `rlbam run --log` holds
        fcntl.flock(held.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        result = _run(policy, "--sink", str(tmp_path / "d.jsonl"), "--log", str(log))
    assert result.exit_code == 2 and "another live rlbam run is writing this run log" in result.output
    assert log.read_text() == '{"event":"start"}\n'
    assert _run(policy, "--sink", str(tmp_path / "d.jsonl"), "--log", str(log)).exit_code == 0  # free again


def test_a_lock_file_that_is_a_symlink_is_never_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    study = tmp_path / "study"
    study.mkdir()
    (study / ".lock").symlink_to(victim)
    with pytest.raises(StudyLockedError, match="is a symbolic link"):
        with study_lock(study):
            pass
    assert victim.read_text() == "precious\n"


def test_stale_part_cleanup_does_not_delete_through_a_symlinked_folder(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    theirs = elsewhere / ".their.json.x1.part"
    theirs.write_text("someone's live temp file")
    study = tmp_path / "study"
    (study / "agents").mkdir(parents=True)
    (study / "runs").symlink_to(elsewhere, target_is_directory=True)
    ours = study / "agents" / ".a.npz.x2.part"
    ours.write_text("left by a kill")
    assert remove_stale_parts(study) == [ours]
    assert theirs.exists() and not ours.exists()


def test_train_removes_the_temp_files_a_killed_train_left(tmp_path):
    out = tmp_path / "run"
    (out / "agents").mkdir(parents=True)
    (out / "runs").mkdir()
    left = [out / "agents" / ".vql-eps-s0.npz.abc123.part", out / "runs" / ".vql-eps-s0.json.def456.part"]
    for path in left:
        path.write_bytes(b"half a write")
    result = runner.invoke(app, ["train", "--method", "vql", "--episodes", "5", "--no-evaluate", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert not any(p.exists() for p in left)
    assert not list(out.rglob("*.part"))


def test_train_into_a_folder_another_train_holds_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.pwrite(fd, b"4242\n", 0)
        result = runner.invoke(app, ["train", "--method", "vql", "--episodes", "5", "--no-evaluate", "--out", str(out)])
    finally:
        os.close(fd)
    assert result.exit_code == 2 and "being written by process 4242" in result.output
