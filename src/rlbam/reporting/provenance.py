"""What a run or a report was made with: rlbam's version and commit, and the numeric libraries
that computed its numbers (numpy, the BLAS library and the kernel it ran, torch), whose bits a
run's numbers depend on (docs/design.md#identical-numbers)."""

from __future__ import annotations

import functools
import os
import platform
import resource
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import rlbam


def code_version() -> dict[str, Any]:
    """rlbam's version and, when the package sits in a git work tree, its commit."""
    info: dict[str, Any] = {"version": getattr(rlbam, "__version__", None), "commit": None, "dirty": None}
    info["commit"], info["dirty"] = git_state(Path(rlbam.__file__).resolve().parent)
    return info


def git_state(path: Path) -> tuple[str | None, bool | None]:
    """The commit checked out where ``path`` lies and whether tracked files differ from it (None,
    None outside a git work tree or without git).

    Read without taking git's optional locks (``--no-optional-locks``): a plain ``git status``
    refreshes the index and writes it back under ``.git/index.lock``, and a study killed in that
    instant (SIGKILL, as a user's ``kill -9`` or the fuzzer's) left the lock behind, so the
    user's next ``git commit`` in their checkout failed ("index.lock: File exists")."""
    git = ["git", "--no-optional-locks", "-C", str(path)]
    try:
        out = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if out.returncode != 0 or not out.stdout.strip():
            return None, None
        st = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True,
                            timeout=10)
        return out.stdout.strip(), (bool(st.stdout.strip()) if st.returncode == 0 else None)
    except (OSError, subprocess.SubprocessError):
        return None, None


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def blas_libraries() -> list[dict[str, Any]]:
    """numpy's BLAS libraries (threadpoolctl): library, version, the kernel it runs (OpenBLAS's
    core type, e.g. Haswell) and its threading layer.

    Only numpy's: a run's numbers are computed by numpy's BLAS, and other BLAS libraries come and
    go with what else the process imported (scipy's OpenBLAS is loaded once anything imports
    scipy, numba does), so listing every loaded one made a run's provenance depend on what ran
    before it in its worker. numpy's are the ones in its wheel (``numpy.libs``, or its package);
    a numpy built against a system BLAS has none there, and then every loaded BLAS is named, in
    file-name order."""
    import numpy
    import threadpoolctl

    home = Path(numpy.__file__).resolve().parent
    mine = (home, home.parent / "numpy.libs")
    loaded = sorted((info for info in threadpoolctl.threadpool_info() if info.get("user_api") == "blas"),
                    key=lambda info: Path(str(info.get("filepath", ""))).name)
    own = [info for info in loaded
           if any(Path(str(info.get("filepath", ""))).resolve().is_relative_to(d) for d in mine)]
    return [{"library": info.get("internal_api"), "version": info.get("version"),
             "kernel": info.get("architecture"), "threading": info.get("threading_layer"),
             "file": Path(str(info.get("filepath", ""))).name or None}
            for info in (own or loaded)]


def numerics() -> dict[str, Any]:
    """The numeric stack of this process: Python, numpy, scipy, torch (installed version; torch is
    not imported for this), the BLAS libraries with their kernels, the CPU, and
    ``OPENBLAS_CORETYPE`` when it forces a kernel."""
    import numpy

    return {"python": platform.python_version(), "numpy": numpy.__version__, "scipy": _version("scipy"),
            "torch": _version("torch"), "blas": blas_libraries(), "machine": platform.machine(),
            "cpu": _cpu_model(), "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE")}


@functools.lru_cache(maxsize=1)
def run_provenance() -> dict[str, Any]:
    """A run record's provenance (computed once per process: the git calls cost ~10 ms)."""
    return {"code": code_version(), "numerics": numerics()}


def describe_numerics(numerics: dict[str, Any]) -> str:
    """One line: ``numpy 2.4.6, OpenBLAS 0.3.31 (Haswell kernel), torch 2.13.0, on AMD EPYC``."""
    parts = [f"numpy {numerics.get('numpy')}"]
    for lib in numerics.get("blas") or []:
        name = {"openblas": "OpenBLAS", "mkl": "MKL", "blis": "BLIS"}.get(str(lib.get("library")), str(lib.get("library")))
        parts.append(f"{name} {lib.get('version')}" + (f" ({lib['kernel']} kernel)" if lib.get("kernel") else ""))
    if numerics.get("torch"):
        parts.append(f"torch {numerics['torch']}")
    text = ", ".join(parts)
    return text + (f", on {numerics['cpu']}" if numerics.get("cpu") else "")


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far (ru_maxrss), in MB (a run's ``timing``)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if sys.platform == "darwin" else rss / 1024.0
