"""CPU time of the compiled kernels' first call on a cold numba cache (right after an install) and
on a warm one, against another checkout's code in the same run (issue 23, the first run).

    python benchmarks/kernel_compile.py [--rounds 2] [--previous /tmp/old/src]

Each figure is a fresh process's ``time.process_time`` around one kernel's first call, with
``NUMBA_CACHE_DIR`` an empty directory (cold: numba compiles, and writes the cache) and then the
same directory again (warm: numba loads it). numba's own start (its first compile of anything)
is paid before, by a trivial function, and printed apart. The inputs are tiny arrays of the types
the real callers pass (those of ``rlbam.learning.kernels.warm``), so the figure is the compile.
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
from rlbam.agents import tabular_kernel as tk
from rlbam.learning import walk_kernel as wk

def tabular():
    rng = np.random.default_rng(0)
    table, i1 = np.zeros((1, 8)), lambda: np.zeros(1, dtype=np.int64)
    tk.train_run(tk.pack_generator(rng), tk.pack_generator(rng), 1, 8, 0, 0,
                 i1(), table, table, table, table, table, i1(), 1, 0, 0.5, 8, 1.0, 0.0, 1.0, 1.0, True,
                 np.zeros((9, 8, 6)), np.zeros((1, 8), dtype=np.int64), np.full(9, -1, dtype=np.int64), 0.1, 0.9,
                 np.ones(6), np.array([0.0, 1.0]), np.array([3, 0, 0, 0, 0], dtype=np.int64), np.array([0.05, 0.9]),
                 np.array([2, 0, 1, 0], dtype=np.int64), i1(), np.full(9, 3, dtype=np.int64),
                 np.zeros(1), i1(), i1(), i1(), np.zeros(1, dtype=bool), i1(), np.zeros(1),
                 np.array([0, 0, 0, 1, 0], dtype=np.int64))

def walks():
    i1 = lambda: np.zeros(1, dtype=np.int64)
    walk = np.full((1, 8), -1, dtype=np.int64)
    walk[0, 1] = 0
    wk.play_walks(0, i1(), np.ones(1, dtype=np.int64), i1(), walk, np.zeros(1, dtype=bool), i1(), i1(),
                  np.zeros((1, 8), dtype=np.int64), np.zeros((1, 8)), np.zeros(1), np.zeros(1), 5, True,
                  np.zeros(4, dtype=np.uint64), np.zeros(3, dtype=np.int64), np.zeros(1, dtype=np.uint64),
                  np.zeros((1, 7)), np.zeros((3, 5)), np.zeros(5, dtype=np.int64))
    wk.sum_returns(i1(), np.ones(1, dtype=np.int64), np.ones(1), np.zeros(1))

got = {"numba start": start}
for name, f in (("tabular", tabular), ("walks", walks)):
    s = time.process_time()
    f()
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
