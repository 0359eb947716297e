"""CPU time of the compiled kernels' first call on a cold numba cache (right after an install) and
on a warm one, against another checkout's code in the same run (issue 23, the first run).

    python benchmarks/kernel_compile.py [--rounds 2] [--previous /tmp/old/src]

Each figure is a fresh process's ``time.process_time`` around one kernel's first call, with
``NUMBA_CACHE_DIR`` an empty directory (cold: numba compiles, and writes the cache) and then the
same directory again (warm: numba loads it). numba's own start (its first compile of anything)
is paid before, by a trivial function, and printed apart. Each kernel is called by ``rlbam.learning.kernels.warm([name])``,
on tiny arrays of the types the real callers pass, so the figure is the compile (and the benchmark
follows the kernels' signatures as they change; a ``--previous`` checkout needs that function too).
With ``--previous SRC`` the codes alternate, round after round, and the ratio of the medians is
printed; the machine's load changes what a compile costs, so read the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import json, time
t0 = time.process_time()
import numpy as np, numba
@numba.njit
def _trivial(x):
    return x + 1
_trivial(1)
start = time.process_time() - t0
from rlbam.agents import tabular_kernel  # noqa: F401  (imported before the timing: the figure is the compile)
from rlbam.learning import kernels, walk_kernel  # noqa: F401

got = {"numba start": start}
for name in ("tabular", "walks"):  # warm()'s own calls: the types the real callers pass
    s = time.process_time()
    kernels.warm([name])
    got[name] = time.process_time() - s
print(json.dumps(got))
"""


def measure(src: Path, cache: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": cache, "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--previous", type=Path, default=None, help="the src/ of another checkout to time beside this one")
    args = parser.parse_args()
    here = Path(__file__).resolve().parents[1] / "src"
    codes = [("this", here)] + ([("previous", args.previous)] if args.previous else [])
    runs: dict[str, dict[str, list[dict]]] = {name: {"cold": [], "warm": []} for name, _ in codes}
    for _ in range(args.rounds):
        for name, src in codes:
            with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
                runs[name]["cold"].append(measure(src, cache))
                runs[name]["warm"].append(measure(src, cache))
    medians: dict[str, dict[str, dict[str, float]]] = {}
    for name, src in codes:
        medians[name] = {kind: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for kind, rs in runs[name].items()}
        m = medians[name]
        print(f"{name:9s} {src}: cold cache: tabular kernel {m['cold']['tabular']:.2f} s, walks {m['cold']['walks']:.2f} s; "
              f"warm cache: {m['warm']['tabular']:.3f} s, {m['warm']['walks']:.3f} s; numba's start {m['cold']['numba start']:.2f} s "
              f"(CPU, median of {args.rounds})")
    if args.previous:
        for kernel in ("tabular", "walks"):
            ratio = medians["this"]["cold"][kernel] / medians["previous"]["cold"][kernel]
            print(f"ratio     {kernel:7s} cold compile CPU {ratio:.2f}x of the previous code's")
    print(f"load      {os.getloadavg()[0]:.2f} (1-minute; {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
