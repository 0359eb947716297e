"""What limits DQL with the paper's network and hyperparameters (docs/design.md#what-limits-dql).

    python benchmarks/dql_limits.py --study-store DIR [--parts seeds,misses,capacity,curve]
        [--curve 2500,5000,10000,20000,40000] [--out dql_limits.json]

Nothing here changes the learner; every number is computed in this run:

* ``seeds``: the study's DQL runs (held-out protocol, stratified pool; EPS and HAB, every
  seed) from their records: the test set by person count, the K further draws and the stress
  set per deciding factor, mean over the seeds;
* ``misses``: DQL-HAB seed 0 of the study on the K draws: first-gaze accuracy by person count
  and deciding factor, and for each cell the share of its states whose tabular key (the
  discretised scene, docs/design.md#tabular-key) occurs among the run's 2,000 training frames;
* ``capacity``: the paper's network (131-128-64-8, ReLU) fitted by supervised learning
  (cross-entropy to the ground-truth target, every gaze of every training frame of seed 0's
  stratified pool, of 2,000 frames or of each size of ``--capacity-frames``) and scored greedily
  on the test set, the K draws and the stress set: what the network learns from those frames
  when the reward's credit assignment and exploration are taken away;
* ``curve``: DQL-HAB seed 0 trained for each episode budget of ``--curve`` (the paper's
  hyperparameters; a run of N episodes is the first N episodes of a longer one), each scored on
  the test set (x 20), the stress set and the K draws.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.files.run_record import Evaluation
from rlbam.files.run_store import RunStore
from rlbam.world.training_distribution import FACTORS

MODES = ("eps", "hab")


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _study_runs(store: Path) -> list[tuple[Any, Evaluation]]:
    """(spec, evaluation) of the store's scored DQL runs of the main grid."""
    rs = RunStore(store)
    return [(spec, record.evaluation) for spec, record in rs.finished()
            if spec.method == "dql" and spec.protocol == "held-out" and not spec.variant
            and record.evaluation is not None]


def part_seeds(store: Path) -> dict[str, Any]:
    """Mean over the seeds of each mode: test by persons, K draws and stress per factor."""
    out: dict[str, Any] = {}
    runs = _study_runs(store)
    for mode in MODES:
        rows = [d for s, d in runs if s.mode == mode]
        if not rows:
            continue

        def mean(values: list[float | None]) -> float | None:
            vals = [v for v in values if v is not None]
            return float(np.mean(vals)) if vals else None

        buckets = sorted({b for d in rows for b in d.by_persons})
        draws = [d.draws or {} for d in rows]
        stress = [d.stress or {} for d in rows]
        out[mode] = {
            "seeds": len(rows),
            "test": mean([d.metrics["first_gaze_accuracy"] for d in rows]),
            "test_by_persons": {b: mean([d.by_persons.get(b, {}).get("first_gaze_accuracy") for d in rows])
                                for b in buckets},
            "draws": mean([d["first_gaze_accuracy"]["mean"] for d in draws]),
            "draws_by_factor": {f: mean([d["by_factor"].get(f, {}).get("mean") for d in draws])
                                for f in FACTORS if any(f in d["by_factor"] for d in draws)},
            "stress": mean([d["overall"]["first_gaze_accuracy"] for d in stress]),
            "stress_by_factor": {f: mean([d["by_decided_by"].get(f, {}).get("first_gaze_accuracy")
                                          for d in stress])
                                 for f in ("ea", "priority", "eam", "orientation", "distance")},
        }
    return out


def _pool_env(seed: int = 0, frames: int | None = None) -> Any:
    """The env of DQL-HAB ``seed``'s run (its stratified pool; ``frames``: a pool of that size instead)."""
    from rlbam.learning.train_config import TrainConfig
    from rlbam.learning.training import make_env

    env = {"sim_frames": frames} if frames else {}
    return make_env(TrainConfig(method="dql", mode="hab", seed=seed, env=env))


def part_misses(store: Path) -> dict[str, Any]:
    """DQL-HAB s0 on the K draws by persons x factor, with the share of tabular keys in its pool."""
    from rlbam.agents.registry import learner_spec
    from rlbam.learning.evaluation import draws_env, run_draw_episodes
    from rlbam.world.data.draws import K
    from rlbam.world.observation import scene_key

    spec, _ = next((s, d) for s, d in _study_runs(store) if s.mode == "hab" and s.seed == 0)
    agent_class: Any = learner_spec("dql").agent
    agent = agent_class.load(RunStore(store).checkpoint_path(spec))
    pool_keys = {scene_key(t.base_obs) for t in _pool_env(0).trials}
    env, _ = draws_env(K)
    in_pool = [scene_key(t.base_obs) in pool_keys for t in env.trials]
    cells: dict[tuple[int, str], list[tuple[bool, bool]]] = defaultdict(list)
    for k, (_, e) in enumerate(run_draw_episodes(agent, draws=K, seed=0)):
        trial = env.trials[k % len(env.trials)]
        cells[(len(trial.scene.persons), e.decided_by)].append((e.first_correct, in_pool[k % len(env.trials)]))
    table = {f"{n}|{f}": {"episodes": len(v), "first_gaze_accuracy": float(np.mean([c for c, _ in v])),
                          "key_in_pool": float(np.mean([p for _, p in v])),
                          "accuracy_key_in_pool": (float(np.mean([c for c, p in v if p])) if any(p for _, p in v)
                                                   else None),
                          "accuracy_key_not_in_pool": (float(np.mean([c for c, p in v if not p]))
                                                       if any(not p for _, p in v) else None)}
             for (n, f), v in sorted(cells.items())}
    every = [x for v in cells.values() for x in v]
    return {"run": spec.name, "cells": table, "key_in_pool": float(np.mean([p for _, p in every])),
            "accuracy_key_in_pool": float(np.mean([c for c, p in every if p])),
            "accuracy_key_not_in_pool": float(np.mean([c for c, p in every if not p]))}


class _ArgmaxPolicy:
    """The fitted network, greedy (no Q-values: first-gaze accuracy only)."""

    name = "mlp-supervised"

    def __init__(self, net: Any) -> None:
        self.net = net

    def act(self, obs: np.ndarray) -> int:
        import torch

        with torch.no_grad():
            return int(self.net(torch.as_tensor(obs, dtype=torch.float32)[None]).argmax())


def part_capacity(seed: int = 0, frames: int = 2000, steps: int = 18_750) -> dict[str, Any]:
    """The paper's MLP fitted to the ground truth of seed ``seed``'s training frames (a stratified
    pool of ``frames``), ``steps`` minibatches of 256 whatever the pool's size."""
    import torch

    from rlbam.agents.dql import DQLConfig
    from rlbam.learning.evaluation import draws_summary, run_draw_episodes, run_test_episodes, summarize
    from rlbam.world.data.draws import K
    from rlbam.world.observation import OBS_DIM, with_gaze
    from rlbam.world.scene import N_ACTIONS

    torch.manual_seed(seed)
    trials = _pool_env(seed, frames).trials
    x = np.stack([with_gaze(t.base_obs, g) for t in trials for g in range(N_ACTIONS)]).astype(np.float32)
    y = np.repeat([int(t.goal) for t in trials], N_ACTIONS)
    hidden = DQLConfig().hidden
    layers: list[Any] = []
    width = OBS_DIM
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
        width = h
    net = torch.nn.Sequential(*layers, torch.nn.Linear(width, N_ACTIONS))
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    xt, yt = torch.as_tensor(x), torch.as_tensor(y)
    rng = np.random.default_rng(seed)
    epochs = max(1, round(steps / max(1, len(x) // 256)))
    t0 = time.process_time()
    for _ in range(epochs):
        for idx in np.array_split(rng.permutation(len(x)), max(1, len(x) // 256)):
            opt.zero_grad()
            loss = torch.nn.functional.cross_entropy(net(xt[idx]), yt[idx])
            loss.backward()
            opt.step()
    with torch.no_grad():
        train_acc = float((net(xt).argmax(1) == yt).float().mean())
    policy = _ArgmaxPolicy(net)
    test = summarize(run_test_episodes(policy, iterations=20, seed=0))
    stress = summarize(run_test_episodes(policy, iterations=20, seed=0, test_set="stress"))
    draws = draws_summary(run_draw_episodes(policy, draws=K, seed=0))
    return {"frames": len(trials), "hidden": list(hidden), "epochs": epochs, "samples": len(x), "fit_cpu_s": time.process_time() - t0,
            "train_accuracy": train_acc, "test": test["overall"]["first_gaze_accuracy"],
            "test_by_persons": {b: r["first_gaze_accuracy"] for b, r in test["by_persons"].items()},
            "stress": stress["overall"]["first_gaze_accuracy"],
            "stress_by_factor": {f: r["first_gaze_accuracy"] for f, r in stress["by_decided_by"].items()},
            "draws": draws["first_gaze_accuracy"]["mean"],
            "draws_by_factor": {f: r["mean"] for f, r in draws["by_factor"].items()}}


def part_curve(budgets: list[int], seed: int = 0) -> dict[str, Any]:
    """DQL-HAB ``seed`` at each budget, trained in lockstep (each as alone), then scored."""
    from rlbam.learning.evaluation import evaluate
    from rlbam.learning.train_config import TrainConfig
    from rlbam.learning.training import train_many
    from rlbam.world.data.draws import K

    configs = [TrainConfig(method="dql", mode="hab", seed=seed, episodes=n) for n in budgets]
    last = [0.0]

    def progress(p: Any) -> None:
        if p.elapsed - last[0] > 30 or p.episode == p.episodes:
            last[0] = p.elapsed
            print(f"  curve: run {p.run} episode {p.episode:,}/{p.episodes:,}, {p.elapsed:.0f} s", file=sys.stderr,
                  flush=True)

    t0 = time.process_time()
    results = train_many(configs, progress)
    train_cpu = time.process_time() - t0
    out = {}
    for n, res in zip(budgets, results):
        agent: Any = res.agent  # a Policy
        ev = evaluate(agent, iterations=20, seed=0, stress=True, draws=K)
        out[str(n)] = {"steps": res.training.steps_total,
                       "test": ev["overall"]["first_gaze_accuracy"],
                       "test_by_persons": {b: r["first_gaze_accuracy"] for b, r in ev["by_persons"].items()},
                       "stress": ev["stress"]["overall"]["first_gaze_accuracy"],
                       "stress_by_factor": {f: r["first_gaze_accuracy"] for f, r in ev["stress"]["by_decided_by"].items()},
                       "draws": ev["draws"]["first_gaze_accuracy"]["mean"],
                       "draws_se": ev["draws"]["first_gaze_accuracy"]["se"],
                       "draws_by_factor": {f: r["mean"] for f, r in ev["draws"]["by_factor"].items()}}
    return {"seed": seed, "train_cpu_s": train_cpu, "budgets": out}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study-store", type=Path, required=True, help="a paper-scale study's store (rlbam study --out)")
    p.add_argument("--parts", default="seeds,misses,capacity,curve")
    p.add_argument("--capacity-frames", default="2000", help="pool sizes of the supervised fit (comma-separated)")
    p.add_argument("--curve", default="2500,5000,10000,20000,40000", help="episode budgets of the learning curve")
    p.add_argument("--out", type=Path, default=None, help="write every number as JSON here")
    args = p.parse_args(argv)
    parts = [x.strip() for x in args.parts.split(",") if x.strip()]
    result: dict[str, Any] = {}
    for part in parts:
        print(f"{part} ...", file=sys.stderr, flush=True)
        if part == "seeds":
            result[part] = part_seeds(args.study_store)
        elif part == "misses":
            result[part] = part_misses(args.study_store)
        elif part == "capacity":
            result[part] = {n: part_capacity(frames=int(n)) for n in args.capacity_frames.split(",")}
        elif part == "curve":
            result[part] = part_curve([int(x) for x in args.curve.split(",")])
        else:
            raise SystemExit(f"--parts: unknown part {part!r} (seeds, misses, capacity, curve)")
        print(json.dumps({part: result[part]}, indent=1))
        if args.out:  # after every part: nothing lost if a later one is interrupted
            args.out.write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
