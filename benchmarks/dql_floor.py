"""How low the study's CPU time can go with the same numbers: the floor set by DQL's products.

    python benchmarks/dql_floor.py [--modes eps,hab] [--study [--out DIR]] [--before SRC]

A DQL run's numbers are a function of its BLAS calls: one float32 GEMM per run with the run's
own shapes (docs/design.md#identical-numbers). Whatever else is made faster, those calls stay,
so their CPU time is a floor under DQL training, and with it under the whole study. This
measures it rather than estimating it from FLOP counts:

1. Train a paper-scale study worker's DQL job (its 9 runs of one mode, 10,000 episodes each, the
   study's own configs, in lockstep as ``rlbam study`` trains them) for each mode of ``--modes``,
   recording every product the learner asks for: each acting forward (the stacked runs, one row
   each) and each update (the stacked batch's forward and backward, and the target network on
   each run's own live rows, M = max(n, 2)). The job's CPU time is measured at the same time.
2. Play exactly those products again, with the learner's own buffers (a ``NumpyLearner`` of the
   same number of runs) and every result written into a buffer allocated once (``out=``), so
   nothing but numpy's call into OpenBLAS and the GEMM itself is timed: the products' CPU time.
3. With ``--study``, run the paper-scale study (``benchmarks/study_wall.py``'s ``timed_study``)
   and take its CPU by part: the floor of the study's CPU is the products of its DQL jobs plus
   every part that is not DQL training at its measured cost (optimistic: those parts can shrink
   too, and the report's count is left out as study_wall leaves it out of "CPU time, runs").
   With ``--before SRC`` (another checkout's ``src``), that code's study_wall runs first in a
   subprocess and the floor is printed as a share of its CPU time: issue 23 asks for at most 50 %.

The products are timed with random weights and inputs of the recorded shapes: a GEMM's time
does not depend on its values (no denormals in a standard normal draw). ``play`` lists the
products as ``NumpyLearner.update``, ``_add_target`` and ``q_best`` make them: a change there is
a change here (``benchmarks/blas_calls.py`` traces the learner's real calls to compare).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent


def record_job(mode: str) -> tuple[dict[str, float], list[tuple[Any, ...]]]:
    """Train one paper study worker's DQL job of ``mode``; its CPU time and every product call.

    A record is ("q", R) for an acting forward of R stacked runs, or ("u", R, counts) for an
    update, counts the live (not terminated) rows of each run's sampled batch."""
    from rlbam.agents.dql.fast import NumpyLearner
    from rlbam.agents.replay import limit_threads
    from rlbam.learning.train_config import TrainConfig
    from rlbam.learning.training import make_env, train_many
    from rlbam.study.grid import build_config

    limit_threads(1)
    calls: list[tuple[Any, ...]] = []
    update, q, q_best = NumpyLearner.update, NumpyLearner.q, NumpyLearner.q_best

    def recording_update(self: NumpyLearner, X: Any, A: Any, Rw: Any, Xn: Any, D: Any) -> None:
        calls.append(("u", A.shape[0], tuple(np.count_nonzero(D == 0, axis=1).tolist())))
        update(self, X, A, Rw, Xn, D)

    def recording_q(self: NumpyLearner, X: Any) -> Any:
        calls.append(("q", X.shape[0], X.shape[1]))
        return q(self, X)

    def recording_q_best(self: NumpyLearner, X: Any) -> Any:  # acting's forward
        calls.append(("q", X.shape[0], X.shape[1]))
        return q_best(self, X)

    specs = [s for s in build_config("paper").specs() if s.method == "dql" and s.mode == mode]
    configs = [TrainConfig.from_dict(s.config["train"]) for s in specs]
    for config in configs:
        make_env(config)  # the pools, outside the timing as in the study's "pools" part
    NumpyLearner.update, NumpyLearner.q, NumpyLearner.q_best = (  # type: ignore[method-assign]
        recording_update, recording_q, recording_q_best)
    try:
        cpu = time.process_time()
        results = train_many(configs)
        cpu = time.process_time() - cpu
    finally:
        NumpyLearner.update, NumpyLearner.q, NumpyLearner.q_best = update, q, q_best  # type: ignore[method-assign]
    steps = sum(r.training.steps_total for r in results)
    return {"runs": len(results), "steps": steps, "cpu_s": cpu}, calls


class _Operands:
    """The buffers of R stacked runs: the learner's own parameter stacks and every activation,
    gradient and packed block the update multiplies, each allocated once."""

    def __init__(self, R: int, rng: np.random.Generator) -> None:
        from rlbam.agents.dql import DQLConfig
        from rlbam.agents.dql.fast import NumpyLearner
        from rlbam.world.observation import OBS_DIM
        from rlbam.world.scene import N_ACTIONS

        config = DQLConfig()
        self.learner = learner = NumpyLearner(config, R)
        for stack in (learner.params, learner.target):
            stack.flat[:] = rng.standard_normal(stack.flat.size).astype(stack.flat.dtype) * 0.1
        dt = learner.dtype
        B, (h1, h2) = config.batch_size, config.hidden
        self.B = B

        def normal(*shape: int) -> np.ndarray:
            return rng.standard_normal(shape).astype(dt)

        self.x1 = normal(R, 1, OBS_DIM)  # the acting rows
        self.a1, self.a2, self.a3 = np.empty((R, 1, h1), dt), np.empty((R, 1, h2), dt), np.empty((R, 1, N_ACTIONS), dt)
        self.X, self.packed = normal(R, B, OBS_DIM), normal(R, B, OBS_DIM)
        self.h1, self.h2, self.q = np.empty((R, B, h1), dt), np.empty((R, B, h2), dt), np.empty((R, B, N_ACTIONS), dt)
        self.t1, self.t2, self.t3 = np.empty((1, B, h1), dt), np.empty((1, B, h2), dt), np.empty((1, B, N_ACTIONS), dt)
        self.dq, self.dh2, self.dh1 = normal(R, B, N_ACTIONS), np.empty((R, B, h2), dt), np.empty((R, B, h1), dt)
        self.ones = np.ones((R, 1, B), dt)


def play(calls: list[tuple[Any, ...]]) -> tuple[float, int]:
    """CPU seconds of the recorded products alone, and how many numpy products they are.

    Every product's operands and output are views made before the clock starts (cached by what
    they depend on: the stack's R, and for the target network the run and its M), so the timed
    loop is numpy's matmul call and the GEMMs under it, nothing else."""
    from rlbam.agents.dql import DQLConfig

    B = DQLConfig().batch_size
    rng = np.random.default_rng(0)
    operands: dict[int, _Operands] = {}
    triples: dict[tuple[Any, ...], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}

    def products(key: tuple[Any, ...]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        if key in triples:
            return triples[key]
        R = key[1]
        if R not in operands:
            operands[R] = _Operands(R, rng)
        o = operands[R]
        W1, b1, W2, b2, W3, b3 = o.learner.params.views
        if key[0] == "q":  # acting: the stacked forward on one row per run
            out = [(o.x1, W1, o.a1), (o.a1, W2, o.a2), (o.a2, W3, o.a3)]
        elif key[0] == "t":  # the target network on run r's own M live rows: np.dot of 2-D blocks, as the learner
            r, M = key[2], key[3]
            T1, _, T2, _, T3, _ = o.learner.target.views
            out = [(o.packed[r, :M], T1[r], o.t1[0, :M]), (o.t1[0, :M], T2[r], o.t2[0, :M]),
                   (o.t2[0, :M], T3[r], o.t3[0, :M])]
        else:  # the update's forward and backward, as NumpyLearner.update multiplies them
            gW1, gb1, gW2, gb2, gW3, gb3 = o.learner.grads.views
            out = [(o.X, W1, o.h1), (o.h1, W2, o.h2), (o.h2, W3, o.q),
                   (o.h2.transpose(0, 2, 1), o.dq, gW3), (o.ones, o.dq, gb3[:, None]),
                   (o.dq, W3.transpose(0, 2, 1), o.dh2), (o.h1.transpose(0, 2, 1), o.dh2, gW2),
                   (o.ones, o.dh2, gb2[:, None]), (o.dh2, W2.transpose(0, 2, 1), o.dh1),
                   (o.X.transpose(0, 2, 1), o.dh1, gW1), (o.ones, o.dh1, gb1[:, None])]
        triples[key] = out
        return out

    seq: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for call in calls:
        if call[0] == "q":
            seq += products(("q", call[1]))
            continue
        for r, n in enumerate(call[2]):
            if n:
                seq += products(("t", call[1], r, min(max(n, 2), B)))
        seq += products(("u", call[1]))
    matmul, dot = np.matmul, np.dot
    cpu = time.process_time()
    for a, b, out in seq:
        (dot if a.ndim == 2 else matmul)(a, b, out=out)
    return time.process_time() - cpu, len(seq)


def stage(mode: str) -> dict[str, float]:
    """One mode's job and its products, in this (fresh) process."""
    job, calls = record_job(mode)
    products, blas = play(calls)
    updates = sum(1 for c in calls if c[0] == "u")
    return {**job, "products_cpu_s": products, "matmuls": blas, "updates": updates}


def _study_cpu_runs(text: str) -> float:
    found = re.search(r"CPU time, runs\s+([0-9.]+) s", text)
    if found is None:
        raise SystemExit(f"--before: no 'CPU time, runs' line in its study_wall output:\n{text}")
    return float(found.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--modes", default="eps,hab", help="the DQL jobs to measure (default: eps,hab, the paper study's)")
    parser.add_argument("--study", action="store_true", help="also run the paper-scale study for its CPU by part")
    parser.add_argument("--out", type=Path, default=None, help="with --study: its (empty) study directory (default: a temp dir)")
    parser.add_argument("--before", metavar="SRC", default=None,
                        help="another checkout's src/: its study_wall's CPU time is the 'before' of the ratio")
    parser.add_argument("--stage", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.stage:
        print(json.dumps(stage(args.stage)))
        return

    before = None
    if args.before:
        src = Path(args.before).resolve()
        env = {**os.environ, "PYTHONPATH": str(src)}
        print(f"before: {src.parent / 'benchmarks/study_wall.py'} (PYTHONPATH={src}) ...", flush=True)
        out = subprocess.run([sys.executable, str(src.parent / "benchmarks/study_wall.py")], env=env,
                             capture_output=True, text=True, check=True)
        before = _study_cpu_runs(out.stdout)
        print(f"before: CPU time, runs {before:.1f} s")

    jobs = {}
    for mode in args.modes.split(","):
        # each job in its own process, as a study worker trains it
        out = subprocess.run([sys.executable, __file__, "--stage", mode], capture_output=True, text=True, check=True)
        jobs[mode] = json.loads(out.stdout.strip().splitlines()[-1])
        j = jobs[mode]
        print(f"DQL-{mode.upper()} job: {j['runs']} runs, {j['steps']:,} env steps, {j['updates']:,} lockstep updates; "
              f"CPU {j['cpu_s']:.1f} s; its {j['matmuls']:,} matrix products alone {j['products_cpu_s']:.1f} s "
              f"({j['products_cpu_s'] / j['cpu_s']:.0%}); the rest {j['cpu_s'] - j['products_cpu_s']:.1f} s")
    products = sum(j["products_cpu_s"] for j in jobs.values())
    trained = sum(j["cpu_s"] for j in jobs.values())
    print(f"DQL training: CPU {trained:.1f} s, of which the products {products:.1f} s ({products / trained:.0%}): "
          f"the floor of DQL training with the same numbers")
    if not args.study:
        return

    sys.path.insert(0, str(HERE))
    from study_wall import timed_study

    from rlbam.study.grid import build_config
    from rlbam.study.runner import default_workers

    print()
    t = timed_study(build_config("paper"), default_workers(), args.out)
    parts = t["parts"]
    dql = parts.get("DQL training", 0.0)
    others = t["cpu"] - dql
    floor = products + others
    print()
    print(f"study's CPU, runs        {t['cpu']:.1f} s: DQL training {dql:.1f} s, everything else {others:.1f} s")
    print(f"floor with the same numbers: the products {products:.1f} s + everything else at its cost {others:.1f} s "
          f"= {floor:.1f} s; with everything else at zero: {products:.1f} s")
    if before is not None:
        print(f"against before ({before:.1f} s): now {t['cpu'] / before:.2f}x; floor {floor / before:.2f}x, "
              f"products alone {products / before:.2f}x (issue 23's target: <= 0.50x)")


if __name__ == "__main__":
    main()
