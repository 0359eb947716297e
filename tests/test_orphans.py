"""No orphaned workers: a study driver killed alone (SIGKILL, not its process group; or the SIGHUP
of a dropped ssh connection) takes its workers with it, and the same command then completes the
study (issue 18)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from polling import wait_for

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")


def _children(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited (it waits for init to reap it)



def _study(tmp_path: Path) -> list[str]:
    toml = tmp_path / "study.toml"
    toml.write_text("[study]\niterations = 1\nheldout = 0\n")
    return [sys.executable, "-m", "rlbam.cli", "study", "--scale", "quick", "--seeds", "0", "--episodes", "300",
            "--workers", "2", "--no-report", "--config", str(toml), "--out", str(tmp_path / "study")]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP], ids=["SIGKILL", "SIGHUP"])
def test_killing_the_driver_alone_leaves_no_worker_and_the_rerun_completes(tmp_path, sig):
    cmd = _study(tmp_path)
    driver = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    workers: set[int] = set()
    try:
        def two_workers() -> bool:
            workers.update(p for p in _children(driver.pid)
                           if "spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace"))
            return len(workers) >= 2
        assert wait_for(two_workers, 120), "the study should start two workers"
        assert wait_for(lambda: (tmp_path / "study" / "study.json").exists(), 60)
        os.kill(driver.pid, sig)  # the driver alone: its workers get no signal from us
        driver.wait(timeout=30)
        assert wait_for(lambda: not any(_alive(p) for p in workers), 10), \
            f"workers {sorted(p for p in workers if _alive(p))} outlived the driver by more than 10 s"
    finally:
        for p in workers:  # never leave a process behind, whatever failed
            if _alive(p):
                os.kill(p, signal.SIGKILL)
        if driver.poll() is None:
            driver.kill()
    runs = tmp_path / "study" / "runs"
    killed_with = len(list(runs.glob("*.json"))) if runs.exists() else 0
    assert killed_with < 6, "the kill should land mid-study"
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    files = sorted(p.name for p in runs.glob("*.json"))
    assert len(files) == 6 == len({f.rsplit("-", 1)[0] for f in files})
    assert not list((tmp_path / "study").rglob(".*.part"))


DRIVER_WITH_WARMUP = """
import sys, time
from rlbam.learning import kernels
kernels.warm = lambda names: time.sleep(120)  # a warm-up that outlasts the test (a cold cache's compile)
kernels.is_warm = lambda: False  # as after an install: the warm-up starts
from rlbam.study.parallel import warm_kernels_in_background
process = warm_kernels_in_background()
print(process.pid if process is not None else 0, flush=True)
time.sleep(120)
"""


def test_the_kernel_warm_up_of_rlbam_study_ends_with_its_driver():
    driver = subprocess.Popen([sys.executable, "-c", DRIVER_WITH_WARMUP], stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    warm = 0
    try:
        assert driver.stdout is not None
        warm = int(driver.stdout.readline())
        if warm == 0:
            pytest.skip("no fork here: rlbam study warms no kernels in the background")
        assert wait_for(lambda: _alive(warm), 30)
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(timeout=30)
        assert wait_for(lambda: not _alive(warm), 10), "the warm-up process outlived its driver by more than 10 s"
    finally:
        if warm and _alive(warm):
            os.kill(warm, signal.SIGKILL)
        if driver.poll() is None:
            driver.kill()
