"""Identical numbers under every BLAS kernel this CPU runs (docs/design.md#identical-numbers).

OpenBLAS picks a kernel for the CPU at load time (Haswell on most AMD and recent Intel
machines); ``OPENBLAS_CORETYPE`` forces another. A run's numbers may differ between kernels
(their summation orders differ), but on one kernel they must not depend on what the run was
batched with, on a resume or on the backend. Each kernel below reruns the tests marked
``blas_equality`` (batch = single, resume = uninterrupted, local = Ray) in a subprocess with
the kernel forced, and checks that OpenBLAS really ran it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).parent

#: kernel -> the CPU flags (/proc/cpuinfo) its code needs
KERNELS: dict[str, frozenset[str]] = {
    "Haswell": frozenset({"avx2", "fma"}),
    "Sandybridge": frozenset({"avx"}),
    "Zen": frozenset({"avx2", "fma"}),
    "SkylakeX": frozenset({"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}),
}

PROBE = "import json, numpy, threadpoolctl; print(json.dumps([i for i in threadpoolctl.threadpool_info() if i['internal_api'] == 'openblas']))"


def cpu_flags() -> frozenset[str] | None:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def forced(kernel: str) -> dict[str, str]:
    env = dict(os.environ)
    env["OPENBLAS_CORETYPE"] = kernel
    return env


@pytest.mark.parametrize("kernel", list(KERNELS))
def test_identical_numbers_under_the_kernel(kernel):
    flags = cpu_flags()
    if flags is None:
        pytest.skip(f"{kernel}: no /proc/cpuinfo to tell which kernels this CPU runs")
    missing = sorted(KERNELS[kernel] - flags)
    if missing:
        pytest.skip(f"{kernel}: this CPU cannot run it (no {', '.join(missing)})")
    probe = subprocess.run([sys.executable, "-c", PROBE], env=forced(kernel), capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    libs = json.loads(probe.stdout)
    if not libs:
        pytest.skip(f"{kernel}: numpy is not linked against OpenBLAS here, OPENBLAS_CORETYPE does nothing")
    ran = {lib["architecture"] for lib in libs}
    if ran != {kernel}:
        pytest.skip(f"{kernel}: this OpenBLAS build ({libs[0]['version']}) runs its {', '.join(sorted(ran))} kernel "
                    f"for it, already covered")
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "blas_equality",
                             str(TESTS / "test_dql.py"), str(TESTS / "test_training.py"),
                             str(TESTS / "test_study_runner.py")],
                            env=forced(kernel), cwd=TESTS.parent, capture_output=True, text=True, timeout=1200)
    tail = result.stdout[-4000:] + result.stderr[-2000:]
    assert result.returncode == 0, f"under OPENBLAS_CORETYPE={kernel}:\n{tail}"
    assert " passed" in result.stdout and "skipped" not in result.stdout.splitlines()[-1], tail
