"""DQL with the paper's network on training pools of several sizes (docs/design.md#what-limits-dql).

    python benchmarks/dql_pool_size.py [--frames 2000,10000,20000,100000] [--modes eps,hab]
        [--seeds 0] [--episodes 10000] [--root DIR] [--out dql_pool_size.json]
    python benchmarks/dql_pool_size.py --summarize A.json B.json ...

Only the pool's size changes (``rlbam train --sim-frames N``): the learner, its
hyperparameters, the episode budget and the pool's composition are the paper's and the study's.
For each size and seed, the pool is built here once and its CPU time measured (the simulator
frames and their trials, then the held-out check every held-out run does). Each run is trained
by ``rlbam train`` in a process of its own (kept in ``ROOT/dql-MODE-sSEED-fN``; a complete one is
reused), its CPU time taken from the OS. Every number comes from the run's record (the test
set x 20, the K further draws, the stress set, the training distribution, the training and
scoring wall time) or is computed here: first-gaze accuracy on :data:`FRESH` fresh simulator
frames of one held-out seed (the same frames for every run), by person count and for three or
more persons.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.world.training_distribution import FACTORS

#: Fresh simulator frames scored per run (one pass; frames with nobody dropped, as the
#: generalisation score does), all from held-out seed FRESH_SEED: drawn by no training pool.
FRESH = 3000
FRESH_SEED = 0
STRESS_FACTORS = ("ea", "priority", "eam", "orientation", "distance")


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def pool_cost(frames: int, seed: int) -> dict[str, float]:
    """CPU seconds to build a run's stratified pool of ``frames`` (scenes and trials) and to
    check it against the held-out states, as a held-out run does before training."""
    from rlbam.envs.gaze import GazeEnv
    from rlbam.world.training_scenes import check_held_out_scenes, held_out_index

    held_out_index()  # built once per process whatever the pool: not the pool's cost
    t0 = time.process_time()
    env = GazeEnv("sim", sim_frames=frames, sim_seed=seed)
    t1 = time.process_time()
    check_held_out_scenes([t.scene for t in env.trials])
    t2 = time.process_time()
    return {"build_cpu_s": t1 - t0, "check_cpu_s": t2 - t1, "frames": len(env.trials)}


def train(mode: str, seed: int, frames: int, episodes: int, root: Path) -> Path:
    """``rlbam train`` of DQL-``mode`` seed ``seed`` on ``frames`` frames (kept when complete)."""
    from rlbam.learning.training import is_complete

    out = root / f"dql-{mode}-s{seed}-f{frames}"
    cpu_file = out.parent / f"{out.name}.cpu.json"
    if is_complete(out) and cpu_file.is_file():
        return out
    cmd = [sys.executable, "-m", "rlbam", "train", "--method", "dql", "--mode", mode, "--seed", str(seed),
           "--episodes", str(episodes), "--sim-frames", str(frames), "--out", str(out), "--force"]
    print("rlbam " + " ".join(cmd[3:]), file=sys.stderr, flush=True)
    before, w0 = _children_cpu(), time.perf_counter()
    log = out.parent / f"{out.name}.log"
    out.parent.mkdir(parents=True, exist_ok=True)
    with log.open("w", encoding="utf-8") as fh:
        done = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env={**os.environ, "COLUMNS": "160"})
    if done.returncode != 0:
        raise SystemExit(f"rlbam train failed ({log})")
    cpu_file.write_text(json.dumps({"process_cpu_s": _children_cpu() - before,
                                    "process_wall_s": time.perf_counter() - w0}), encoding="utf-8")
    return out


def fresh_scores(store: Path) -> dict[str, Any]:
    """First-gaze accuracy of the exported policy on the fresh frames, by person count and 3+."""
    from typer.testing import CliRunner

    import rlbam.cli  # noqa: F401  (registers every command on the app)
    from rlbam.agents.policy_file import load_policy
    from rlbam.cli.common import app
    from rlbam.envs.gaze import GazeEnv
    from rlbam.learning.crowd_evaluation import run_pool_once

    path = store.parent / f"{store.name}-policy.npz"
    result = CliRunner().invoke(app, ["export", str(store), "--out", str(path)])
    if result.exit_code != 0:
        raise SystemExit(f"rlbam export {store} failed: {result.output}")
    episodes = run_pool_once(load_policy(path), GazeEnv("heldout", sim_frames=FRESH, sim_seed=FRESH_SEED),
                             seed=FRESH_SEED)
    by: dict[str, list[bool]] = defaultdict(list)
    for e in episodes:
        by[e.persons].append(bool(e.first_correct))
    three_up = [c for p, v in by.items() if int(p) >= 3 for c in v]
    return {"frames": len(episodes), "overall": float(np.mean([e.first_correct for e in episodes])),
            "by_persons": {p: {"n": len(v), "accuracy": float(np.mean(v))} for p, v in sorted(by.items(), key=lambda x: int(x[0]))},
            "three_or_more": {"n": len(three_up), "accuracy": float(np.mean(three_up))}}


def run_row(store: Path) -> dict[str, Any]:
    """What one run's record says, with the fresh frames and the CPU time beside it."""
    record = json.loads(next((store / "runs").glob("*.json")).read_text(encoding="utf-8"))
    draws = record["draws"]
    stress = record["stress"]
    dist = record["training"]["distribution"]
    cpu = json.loads((store.parent / f"{store.name}.cpu.json").read_text(encoding="utf-8"))
    return {
        "run": record["name"], "hash": record["hash"],
        "test": record["metrics"]["first_gaze_accuracy"],
        "test_by_persons": {b: v["first_gaze_accuracy"] for b, v in record["by_persons"].items()},
        "draws": draws["first_gaze_accuracy"],
        "draws_by_factor": {f: draws["by_factor"][f] for f in FACTORS if f in draws["by_factor"]},
        "stress": stress["overall"]["first_gaze_accuracy"],
        "stress_by_factor": {f: stress["by_decided_by"][f]["first_gaze_accuracy"] for f in STRESS_FACTORS
                             if f in stress["by_decided_by"]},
        "distribution": {k: dist[k] for k in ("pool_frames", "distinct_frames", "distinct_observations",
                                               "largest_frame_share", "largest_observation_share") if k in dist},
        "train_wall_s": record["timing"]["wall_time_s"], "evaluation_wall_s": record["timing"].get("evaluation_s"),
        "peak_memory_mb": record["timing"].get("peak_memory_mb"),
        **cpu, "fresh": fresh_scores(store),
    }


def _f(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def table(rows: list[dict[str, Any]], pools: dict[str, Any]) -> str:
    draw_f = ("priority", "memory", "orientation", "distance")
    out = ["| run | pool | distinct frames met | test | 3 / 4-6 persons (test) | K draws (mean ± SE) | "
           "draws: " + " / ".join(draw_f) + " | stress | stress: " + " / ".join(STRESS_FACTORS)
           + " | fresh 3+ persons | train wall s | run CPU s | pool build + check CPU s |",
           "| --- " * 13 + "|"]
    for r in rows:
        d, pool = r["draws"], pools[f"{r['seed']}-{r['frames']}"]
        out.append(
            f"| {r['mode']} s{r['seed']} | {r['frames']:,} | {r['distribution'].get('distinct_frames', 0):,} | "
            f"{_f(r['test'])} | {_f(r['test_by_persons'].get('3'), 2)} / {_f(r['test_by_persons'].get('4-6'), 2)} | "
            f"{d['mean']:.3f} ± {d['se']:.3f} | "
            + " / ".join(_f(r["draws_by_factor"].get(f, {}).get("mean"), 2) for f in draw_f)
            + f" | {_f(r['stress'])} | " + " / ".join(_f(r["stress_by_factor"].get(f), 2) for f in STRESS_FACTORS)
            + f" | {_f(r['fresh']['three_or_more']['accuracy'])} (n {r['fresh']['three_or_more']['n']}) | "
            f"{r['train_wall_s']:.0f} | {r['process_cpu_s']:.0f} | {pool['build_cpu_s']:.1f} + {pool['check_cpu_s']:.1f} |")
    return "\n".join(out)


def mean_table(rows: list[dict[str, Any]]) -> str:
    """Per mode and pool size: the mean over the seeds (and the seeds' range of the K-draw mean),
    and the change from the 2,000-frame pool of the same seeds with a paired t-test (scipy)."""
    groups: dict[tuple[str, int], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["mode"], r["frames"])].append(r)
    out = ["| mode | pool | seeds | test | K draws (range over seeds) | draws: priority / memory / orientation / distance | "
           "stress | stress: " + " / ".join(STRESS_FACTORS) + " | fresh 3+ persons | run CPU s | K draws against 2,000 (paired) | fresh 3+ against 2,000 (paired) |",
           "| --- " * 12 + "|"]

    def m(values: list[float | None]) -> float | None:
        vals = [v for v in values if v is not None]
        return float(np.mean(vals)) if vals else None

    def paired(mode: str, frames: int, get: Any) -> str:
        """Mean change from the 2,000-frame pool over the seeds both hold, and a paired t-test's p."""
        from scipy import stats

        base = {r["seed"]: get(r) for r in groups.get((mode, 2000), [])}
        big = {r["seed"]: get(r) for r in groups[(mode, frames)]}
        seeds = sorted(set(base) & set(big))
        if frames == 2000 or len(seeds) < 2:
            return "—"
        a, b = [big[k] for k in seeds], [base[k] for k in seeds]
        return f"{np.mean(a) - np.mean(b):+.3f} (p {stats.ttest_rel(a, b).pvalue:.3f})"

    for (mode, frames), rs in sorted(groups.items()):
        draws = [r["draws"]["mean"] for r in rs]
        out.append(
            f"| {mode} | {frames:,} | {len(rs)} | {_f(m([r['test'] for r in rs]))} | {_f(m(draws))} "
            f"({min(draws):.3f}-{max(draws):.3f}) | "
            + " / ".join(_f(m([r["draws_by_factor"].get(f, {}).get("mean") for r in rs]), 2)
                         for f in ("priority", "memory", "orientation", "distance"))
            + f" | {_f(m([r['stress'] for r in rs]))} | "
            + " / ".join(_f(m([r["stress_by_factor"].get(f) for r in rs]), 2) for f in STRESS_FACTORS)
            + f" | {_f(m([r['fresh']['three_or_more']['accuracy'] for r in rs]))} | "
            f"{m([r['process_cpu_s'] for r in rs]):.0f} | {paired(mode, frames, lambda r: r['draws']['mean'])} | "
            f"{paired(mode, frames, lambda r: r['fresh']['three_or_more']['accuracy'])} |")
    return "\n".join(out)


def summarize(paths: list[Path]) -> int:
    """The per-run and the mean tables of earlier ``--out`` files (no training, no pool built)."""
    docs = [json.loads(p.read_text(encoding="utf-8")) for p in paths]
    pools = {k: v for d in docs for k, v in d["pools"].items()}
    rows = sorted((r for d in docs for r in d["runs"]), key=lambda r: (r["frames"], r["mode"], r["seed"]))
    print(table(rows, pools))
    print()
    print(mean_table(rows))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", default="2000,10000,20000,100000", help="pool sizes (comma-separated)")
    p.add_argument("--modes", default="eps,hab")
    p.add_argument("--seeds", default="0")
    p.add_argument("--episodes", type=int, default=10_000)
    p.add_argument("--root", type=Path, default=Path("runs/dql-pool-size"), help="where the runs are kept")
    p.add_argument("--out", type=Path, default=None, help="write every number as JSON here")
    p.add_argument("--summarize", type=Path, nargs="+", default=None, metavar="JSON",
                   help="print the tables of earlier --out files (per run, and the mean over seeds) instead")
    args = p.parse_args(argv)
    if args.summarize:
        return summarize(args.summarize)
    sizes = [int(x) for x in args.frames.split(",") if x.strip()]
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    pools = {}
    for seed in seeds:
        for frames in sizes:
            pools[f"{seed}-{frames}"] = pool_cost(frames, seed)
            print(f"pool seed {seed}, {frames:,} frames: {pools[f'{seed}-{frames}']}", file=sys.stderr, flush=True)
    rows = []
    for seed in seeds:
        for frames in sizes:
            for mode in modes:
                store = train(mode, seed, frames, args.episodes, args.root)
                rows.append({"mode": mode, "seed": seed, "frames": frames, **run_row(store)})
                print(table(rows[-1:], pools).splitlines()[-1], file=sys.stderr, flush=True)
    print(table(rows, pools))
    print()
    print(mean_table(rows))
    if args.out:
        args.out.write_text(json.dumps({"pools": pools, "runs": rows, "fresh": {"frames": FRESH, "seed": FRESH_SEED},
                                        "episodes": args.episodes}, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
