"""The BLAS calls of DQL's numpy learner, traced: the same calls as another checkout's?

    python benchmarks/blas_calls.py --previous /tmp/old/src     # needs gdb (Debian's gdb package)

DQL's numbers are bit-identical across speed changes only if every matrix product stays the
same BLAS call (docs/design.md#identical-numbers): the same routine, transposes, M, N, K, leading
dimensions, alpha and beta. This runs one update and one greedy selection of 5 stacked runs (one
without a live transition, one with a single one) under gdb, once per checkout, with
breakpoints on numpy's OpenBLAS ``cblas_sgemm`` and ``cblas_sgemv``, prints every call's
arguments less its addresses, and says whether the two lists hold the same calls (their order
may differ: independent single-threaded calls) and the runs end at the same weights.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: what gdb runs: one update and one greedy selection, fixed seeds
STAGE = """
import numpy as np
from rlbam.agents.replay import limit_threads
limit_threads(1)
from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig
R = 5
batch = DQLBatch([DQLAgent(DQLConfig(seed=s)) for s in range(R)])
core, rng = batch.core, np.random.default_rng(1)
for _ in range(300):
    core.replay.add(rng.random((R, 131)).astype(np.float32), rng.integers(8, size=R), -rng.random(R),
                    rng.random((R, 131)), (rng.random(R) < 0.7).astype(float))
X, A, Rw, Xn, D = core.replay.sample(core.rngs, 64)
D[1] = 1.0
D[2] = 1.0
D[2, 5] = 0.0
print("TRACE-START", flush=True)
core.learner.update(X, A, Rw, Xn, D)
batch.select(rng.random((R, 131)).astype(np.float32), [0.0] * R)
print("TRACE-END", core.learner.params.flat.tobytes().hex()[:64], flush=True)
"""

# System V x86-64: the integer arguments in rdi, rsi, rdx, rcx, r8, r9, then on the stack; the
# floats (alpha, beta) in xmm0, xmm1. cblas_sgemm(order, ta, tb, M, N, K, alpha, A, lda, B, ldb,
# beta, C, ldc) has A, lda, B, ldb, C, ldc on the stack, cblas_sgemv(order, t, M, N, alpha, A,
# lda, X, incx, beta, Y, incy) X, incx, Y, incy. gdb stops after the function's prologue, which
# may have pushed a word or two, so the stack's first words are printed and the leading
# dimensions and increments read back as the first small ones (the rest are addresses).
WORDS = " ".join("%ld" for _ in range(8))
STACK = ", ".join(f"*(long*)($rsp+{8 * k})" for k in range(1, 9))
ROUTINES = ("sgemm", "sgemv")
# one breakpoint per routine: its six integer registers, alpha and beta, then the stack's words
BREAK = ("break {{{name}}}\ncommands\nsilent\n"
         f'printf "{{name}} %ld %ld %ld %ld %ld %ld %g %g | {WORDS}\\n", '
         f"$rdi, $rsi, $rdx, $rcx, $r8, $r9, $xmm0.v4_float[0], $xmm1.v4_float[0], {STACK}\ncontinue\nend\n")
GDB = "set pagination off\nset breakpoint pending on\n" + "".join(BREAK.format(name=n) for n in ROUTINES) + "run\n"


def canonical(line: str) -> str:
    """A traced call without its addresses: the routine, its scalar arguments, alpha and beta."""
    head, words = line.split("|")
    name, *regs = head.split()
    small = [w for w in words.split() if 0 <= int(w) < 1 << 32]
    if name == "sgemm":
        order, ta, tb, m, n, k, alpha, beta = regs
        lda, ldb, ldc = small[:3]
        return f"sgemm order={order} ta={ta} tb={tb} M={m} N={n} K={k} lda={lda} ldb={ldb} ldc={ldc} alpha={alpha} beta={beta}"
    order, t, m, n, _, lda, alpha, beta = regs  # r8 is A
    incx, incy = small[:2]
    return f"sgemv order={order} t={t} M={m} N={n} lda={lda} incx={incx} incy={incy} alpha={alpha} beta={beta}"


def blas_symbols() -> tuple[str, str]:
    """The names numpy's OpenBLAS gives cblas_sgemm / cblas_sgemv (scipy-openblas prefixes them)."""
    import numpy as np

    config = np.show_config(mode="dicts") or {}
    blas = config.get("Build Dependencies", {}).get("blas", {})
    prefix = "scipy_" if "scipy" in blas.get("name", "") else ""
    suffix = "64_" if "USE64BITINT" in blas.get("openblas configuration", "") else ""
    return f"{prefix}cblas_sgemm{suffix}", f"{prefix}cblas_sgemv{suffix}"


def trace(src: str, gdb: str) -> tuple[list[str], str]:
    """The BLAS calls (sorted) and the weights' first bytes of the stage run on ``src``."""
    with tempfile.TemporaryDirectory() as tmp:
        stage, commands = Path(tmp) / "stage.py", Path(tmp) / "gdb.cmd"
        stage.write_text(STAGE)
        sgemm, sgemv = blas_symbols()
        commands.write_text(GDB.format(sgemm=sgemm, sgemv=sgemv))
        env = {**os.environ, "PYTHONPATH": src, "OPENBLAS_NUM_THREADS": "1"}
        out = subprocess.run([gdb, "-batch", "-x", str(commands), "--args", sys.executable, str(stage)],
                             env=env, capture_output=True, text=True, timeout=600).stdout
    inside = out.split("TRACE-START", 1)[-1].split("TRACE-END", 1)
    calls = sorted(canonical(line) for line in inside[0].splitlines() if re.match(r"\s*sgem[mv] ", line))
    weights = inside[1].split()[0] if len(inside) > 1 and inside[1].split() else "?"
    return calls, weights


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--previous", required=True, help="the src/ of another checkout")
    parser.add_argument("--gdb", default=shutil.which("gdb") or "gdb", help="gdb to run (default: on PATH)")
    args = parser.parse_args()
    here = str(Path(__file__).resolve().parents[1] / "src")
    mine, theirs = trace(here, args.gdb), trace(args.previous, args.gdb)
    for calls, weights, name in ((*mine, "this code"), (*theirs, "previous code")):
        print(f"{name}: {len(calls)} calls ({sum(c.startswith('sgemm') for c in calls)} sgemm), weights {weights}")
    for call, n in sorted(collections.Counter(mine[0]).items()):
        print(f"  {n:3d} x {call}")
    same = mine[0] == theirs[0] and bool(mine[0])
    print(f"same BLAS calls: {'yes' if same else 'NO'}; same weights after: {'yes' if mine[1] == theirs[1] else 'NO'}")
    if not same:
        print("only here:", sorted((collections.Counter(mine[0]) - collections.Counter(theirs[0])).elements()))
        print("only there:", sorted((collections.Counter(theirs[0]) - collections.Counter(mine[0])).elements()))
        sys.exit(1)


if __name__ == "__main__":
    main()
