"""Training speed: stable-baselines3's DQN against rlbam's DQL on the same gaze env.

Every contender trains on ``GazeEnv("mix")`` for the same number of env steps with the same
gamma (0.988), learning rate (0.0016), batch (64), replay buffer (10,000), warm-up (128
steps), one gradient step per env step, an MLP 131-128-64-8 with ReLU, Huber loss, Adam and
no gradient clipping:

  (a) stable-baselines3 ``DQN`` (``policy_kwargs=dict(net_arch=[128, 64])``, ``train_freq=1``,
      ``gradient_steps=1``, ``learning_starts`` = our warm-up, ``target_update_interval`` = our
      10 episodes in steps, ``exploration_fraction`` set so its linear epsilon reaches 0.01
      when ours does, ``max_grad_norm=inf``);
  (b) rlbam DQL, one run (numpy backend, the default), and the torch reference backend;
  (c) rlbam DQL as the study runs it: several runs in one process, in lockstep with stacked
      weights (``rlbam.learning.training.train_many``, which batches every compatible DQL run it is
      given). ``rlbam study`` spreads its 18 DQL runs over its workers, 9 each on two cores;
      here seeds 0..N-1, all EPS like (a) and (b).

Each contender runs in its own subprocess (one after another, never at the same time), with
one torch thread and one BLAS thread, so that its peak memory (ru_maxrss) is its own. Env
construction and imports are outside the timed part for everyone. Steps/s are given on wall
time and on the process's CPU time; on a shared machine the CPU-time figure is the steadier.

    python benchmarks/train_speed.py                    # 20,000 steps, 9 runs batched
    python benchmarks/train_speed.py --steps 5000 --seeds 4 --no-torch
    python benchmarks/train_speed.py --previous /tmp/old/src   # also (b) and (c) of another checkout

Last, the DQL update's FLOP rate (from the layer shapes, batch and passes: flops_per_step) beside
this machine's float32 matrix-product rate at those shapes and at 1024 x 1024, measured in the same
run, and their ratio: how far from the hardware the learner is.

With ``--previous SRC`` (the ``src/`` of another checkout, e.g. ``git worktree add /tmp/old
HEAD~1``), (b) and (c) are also run on that code, in the same run, and the ratio of this code's
CPU rates to the previous code's is printed; ``--repeat N`` runs both N times, alternately, and
keeps each one's least CPU time (on a shared machine other processes only ever slow a run down).
``--paper-job eps`` (or ``hab``) times instead what a paper study's worker trains, its 9 DQL runs
of one mode at 10,000 episodes (the study's configs), on both codes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _peak_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _train_config(steps: int, seed: int, backend: str = "numpy"):
    from rlbam.agents.dql import DQLConfig
    from rlbam.learning.training import TrainConfig

    return TrainConfig(method="dql", mode="eps", seed=seed, episodes=10**9, max_steps=steps,
                       agent=DQLConfig(backend=backend))


def stage_ours(steps: int, seeds: int, backend: str) -> dict:
    try:  # outside the timing, as for SB3 (the torch backend needs it; code before 0.1.0's numpy
        import torch  # noqa: F401  # Adam imported it for its fused kernel); absent without [torch]
    except ImportError:
        pass

    try:
        from rlbam.agents.replay import limit_threads
    except ImportError:  # --previous code from before the replay layer left agents/dql
        from rlbam.agents.dql import limit_threads
    from rlbam.learning.training import make_env, train, train_many

    limit_threads(1)
    configs = [_train_config(steps, s, backend) for s in range(seeds)]
    for config in configs:  # build every seed's scene pool outside the timing (each seed has its own)
        make_env(config)
    wall, cpu = time.perf_counter(), time.process_time()
    if seeds == 1:
        results = [train(configs[0])]
    else:
        results = train_many(configs)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    total = sum(r.training.steps_total for r in results)
    first = results[0]
    eps = first.training.epsilons
    steps_per_episode = [int(x) for x in first.training.steps]
    floor_episode = next((i for i, e in enumerate(eps) if e <= 0.01), len(eps))
    return {
        "steps": total, "runs": len(results), "wall_s": wall, "cpu_s": cpu, "peak_mb": _peak_mb(),
        "episodes": first.training.episodes,
        "mean_episode_steps": first.training.steps_total / max(1, first.training.episodes),
        "steps_until_epsilon_floor": sum(steps_per_episode[:floor_episode]),
        "warmup": first.config.agent.warmup_steps,
        "target_every_episodes": first.config.agent.target_every_episodes,
    }


def stage_paper_job(mode: str) -> dict:
    """What a paper-scale study's worker trains: its 9 DQL runs of one mode (10,000 episodes
    each, the study's own configs), in lockstep; every seed's pool built outside the timing."""
    from rlbam.agents.replay import limit_threads
    from rlbam.learning.train_config import TrainConfig
    from rlbam.learning.training import make_env, train_many
    from rlbam.study.grid import build_config

    limit_threads(1)
    specs = [s for s in build_config("paper").specs() if s.method == "dql" and s.mode == mode]
    configs = [TrainConfig.from_dict(s.config["train"]) for s in specs]
    for config in configs:
        make_env(config)
    wall, cpu = time.perf_counter(), time.process_time()
    results = train_many(configs)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"steps": sum(r.training.steps_total for r in results), "runs": len(results), "wall_s": wall, "cpu_s": cpu}


def stage_sb3(steps: int, warmup: int, target_interval: int, exploration_fraction: float) -> dict:
    import torch

    torch.set_num_threads(1)
    from stable_baselines3 import DQN

    from rlbam.agents.replay import limit_threads
    from rlbam.envs import GazeEnv

    limit_threads(1)
    env = GazeEnv("mix")
    model = DQN(
        "MlpPolicy", env, learning_rate=0.0016, gamma=0.988, buffer_size=10_000, batch_size=64,
        learning_starts=warmup, train_freq=1, gradient_steps=1, target_update_interval=target_interval,
        exploration_fraction=exploration_fraction, exploration_initial_eps=1.0, exploration_final_eps=0.01,
        max_grad_norm=float("inf"), policy_kwargs=dict(net_arch=[128, 64]), seed=0, device="cpu", verbose=0,
    )
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"steps": steps, "runs": 1, "wall_s": wall, "cpu_s": cpu, "peak_mb": _peak_mb(),
            "target_update_interval": target_interval, "exploration_fraction": exploration_fraction}


def _layers() -> list[tuple[int, int]]:
    """(inputs, outputs) of the DQL network's three layers, from the learner's own config."""
    from rlbam.agents.dql import DQLConfig
    from rlbam.world.observation import OBS_DIM
    from rlbam.world.scene import N_ACTIONS

    h1, h2 = DQLConfig().hidden
    return [(OBS_DIM, h1), (h1, h2), (h2, N_ACTIONS)]


def flops_per_step() -> dict:
    """Floating-point operations of one env step of DQL after warm-up, from the layer shapes:
    acting (a forward pass on 1 row), then one update on a batch of B: the online network's
    forward pass, the target network's (counted on all B rows: an upper bound, terminal rows
    skip it), and the backward pass (the weight gradients of every layer, the input gradients
    of all but the first). A multiply-add counts 2; the elementwise work (ReLU, Huber, Adam) is
    left out, being a few per parameter against B per parameter."""
    from rlbam.agents.dql import DQLConfig

    batch = DQLConfig().batch_size
    layers = _layers()
    mac = sum(i * o for i, o in layers)
    acting = 2 * mac
    forward = 2 * batch * mac
    backward = 2 * batch * mac + 2 * batch * sum(i * o for i, o in layers[1:])
    return {"batch": batch, "layers": layers, "per_step": acting + 2 * forward + backward}


def stage_matmul(runs: int) -> dict:
    """This machine's float32 matrix-product rate, one thread: at the DQL update's shapes (B x
    in @ in x out for each layer, stacked over ``runs`` as the batched learner multiplies) and
    at a large square (1024 x 1024), each the best of several timed repeats."""
    import numpy as np

    from rlbam.agents.replay import limit_threads

    limit_threads(1)
    rng = np.random.default_rng(0)
    batch = flops_per_step()["batch"]

    def rate(shapes: list[tuple[tuple[int, ...], tuple[int, ...]]], repeats: int) -> float:
        pairs = [(rng.standard_normal(a, dtype=np.float32), rng.standard_normal(b, dtype=np.float32)) for a, b in shapes]
        flops = sum(2 * x.size * y.shape[-1] for x, y in pairs)
        best = float("inf")
        for _ in range(5):
            t = time.perf_counter()
            for _ in range(repeats):
                for x, y in pairs:
                    np.matmul(x, y)
            best = min(best, (time.perf_counter() - t) / repeats)
        return flops / best

    layer_shapes = [((runs, batch, i), (runs, i, o)) if runs > 1 else ((batch, i), (i, o)) for i, o in _layers()]
    return {"runs": runs, "update_shapes": rate(layer_shapes, 200), "square_1024": rate([((1024, 1024), (1024, 1024))], 3)}


def _run_stage(args: list[str], src: str | None = None) -> dict:
    env = dict(os.environ)
    if src is not None:  # another checkout's code (--previous)
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    out = subprocess.run([sys.executable, __file__, "--stage", *args], capture_output=True, text=True, check=False,
                         env=env)
    if out.returncode != 0:
        sys.stderr.write(out.stderr)
        raise SystemExit(f"stage {args} failed (exit {out.returncode})")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per run (default 20,000)")
    parser.add_argument("--seeds", type=int, default=9,
                        help="runs trained together in (c) (default 9: what each of the study's two local "
                             "workers trains of its 18 DQL runs)")
    parser.add_argument("--no-torch", action="store_true", help="skip rlbam's torch reference backend")
    parser.add_argument("--no-sb3", action="store_true", help="skip stable-baselines3")
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--previous", metavar="SRC",
                        help="the src/ directory of another checkout: run (b) and (c) on it too, and print the ratios")
    parser.add_argument("--repeat", type=int, default=1,
                        help="with --previous: run this code's and the previous code's (b) and (c) alternately N "
                             "times and keep each one's least CPU time (a shared machine's load only slows a run)")
    parser.add_argument("--paper-job", metavar="MODE",
                        help="instead: time what a paper study's worker trains, its 9 DQL runs of MODE (eps or hab) "
                             "at 10,000 episodes, on this code and (with --previous) the previous code, alternately")
    parser.add_argument("--stage", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()

    if args.stage:
        kind = args.stage[0]
        if kind == "ours":
            result = stage_ours(int(args.stage[1]), int(args.stage[2]), args.stage[3])
        elif kind == "paper":
            result = stage_paper_job(args.stage[1])
        elif kind == "matmul":
            result = stage_matmul(int(args.stage[1]))
        else:
            result = stage_sb3(int(args.stage[1]), int(args.stage[2]), int(args.stage[3]), float(args.stage[4]))
        print(json.dumps(result))
        return

    if args.paper_job:
        _paper_job(args.paper_job, args.previous, args.repeat)
        return
    if args.steps < 1 or args.seeds < 1:
        parser.error(f"--steps and --seeds must be >= 1 (got {args.steps}, {args.seeds})")
    print(f"training speed on GazeEnv('mix'), {args.steps} env steps per run, one thread "
          f"(python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f})", flush=True)
    rows: dict[str, dict] = {}
    rows["(b) rlbam DQL, 1 run, numpy"] = single = _run_stage(["ours", str(args.steps), "1", "numpy"])
    # match SB3's step-based settings to what our episode-based ones came to in (b)
    target_interval = max(1, round(single["target_every_episodes"] * single["mean_episode_steps"]))
    fraction = min(1.0, max(1e-3, single["steps_until_epsilon_floor"] / args.steps))
    if not args.no_sb3:
        rows["(a) stable-baselines3 DQN"] = _run_stage(
            ["sb3", str(args.steps), str(single["warmup"]), str(target_interval), f"{fraction:.6f}"])
    if not args.no_torch:
        rows["(b) rlbam DQL, 1 run, torch"] = _run_stage(["ours", str(args.steps), "1", "torch"])
    if args.seeds > 1:
        rows[f"(c) rlbam DQL, {args.seeds} runs batched"] = _run_stage(["ours", str(args.steps), str(args.seeds), "numpy"])

    if args.previous:
        rows["(b) previous code, 1 run, numpy"] = _run_stage(["ours", str(args.steps), "1", "numpy"], args.previous)
        if args.seeds > 1:
            rows[f"(c) previous code, {args.seeds} runs batched"] = _run_stage(
                ["ours", str(args.steps), str(args.seeds), "numpy"], args.previous)
        for _ in range(args.repeat - 1):  # alternately, each keeping its least CPU time
            for name, runs, src in (("(b) rlbam DQL, 1 run, numpy", 1, None), ("(b) previous code, 1 run, numpy", 1, args.previous),
                                    (f"(c) rlbam DQL, {args.seeds} runs batched", args.seeds, None),
                                    (f"(c) previous code, {args.seeds} runs batched", args.seeds, args.previous)):
                if name in rows:
                    again = _run_stage(["ours", str(args.steps), str(runs), "numpy"], src)
                    if again["cpu_s"] < rows[name]["cpu_s"]:
                        rows[name] = again

    base = rows.get("(a) stable-baselines3 DQN")
    order = sorted(rows, key=lambda k: (k[:3], "torch" in k, "previous" in k))
    header = f"{'contender':34s} {'runs':>4s} {'env steps':>10s} {'wall s':>8s} {'steps/s':>9s} {'x SB3':>6s} " \
             f"{'cpu steps/s':>11s} {'x SB3':>6s} {'peak MB':>8s}"
    print(header)
    print("-" * len(header))
    for name in order:
        r = rows[name]
        r["steps_per_s"] = r["steps"] / r["wall_s"]
        r["cpu_steps_per_s"] = r["steps"] / r["cpu_s"]
        ratio = f"{r['steps_per_s'] / base['steps_per_s']:6.1f}" if base else "     -"
        cratio = f"{r['cpu_steps_per_s'] / base['cpu_steps_per_s']:6.1f}" if base else "     -"
        print(f"{name:34s} {r['runs']:4d} {r['steps']:10d} {r['wall_s']:8.1f} {r['steps_per_s']:9.0f} {ratio} "
              f"{r['cpu_steps_per_s']:11.0f} {cratio} {r['peak_mb']:8.0f}")
    print(f"SB3 settings matched to (b): target_update_interval={target_interval} steps "
          f"(10 episodes x {single['mean_episode_steps']:.2f} steps), exploration_fraction={fraction:.3f} "
          f"(epsilon floor after {single['steps_until_epsilon_floor']} steps), learning_starts={single['warmup']}")
    if args.previous:
        for now, before in (("(b) rlbam DQL, 1 run, numpy", "(b) previous code, 1 run, numpy"),
                            (f"(c) rlbam DQL, {args.seeds} runs batched", f"(c) previous code, {args.seeds} runs batched")):
            if now in rows and before in rows:
                print(f"{now[:3]} this code / previous code: {rows[now]['cpu_steps_per_s'] / rows[before]['cpu_steps_per_s']:.2f}x "
                      f"(CPU steps/s), {rows[now]['steps_per_s'] / rows[before]['steps_per_s']:.2f}x (wall)")
    machine = _flop_rates(rows, args.seeds)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"steps": args.steps, "seeds": args.seeds, "results": rows, "flops": machine}, handle, indent=2)


def _paper_job(mode: str, previous: str | None, repeat: int) -> None:
    print(f"a paper study worker's DQL job: 9 DQL-{mode.upper()} runs x 10,000 episodes in lockstep "
          f"(load {os.getloadavg()[0]:.2f}); least CPU time of {repeat}", flush=True)
    best: dict[str, dict] = {}
    for _ in range(repeat):
        for name, src in (("this code", None), ("previous code", previous)):
            if name == "previous code" and previous is None:
                continue
            r = _run_stage(["paper", mode], src)
            if name not in best or r["cpu_s"] < best[name]["cpu_s"]:
                best[name] = r
    for name, r in best.items():
        print(f"{name:14s} {r['steps']:8d} env steps  CPU {r['cpu_s']:6.1f} s ({r['steps'] / r['cpu_s']:6.0f} steps/s)  "
              f"wall {r['wall_s']:6.1f} s")
    if len(best) == 2:
        now, before = best["this code"]["cpu_s"], best["previous code"]["cpu_s"]
        print(f"this code / previous code: {now / before:.2f}x the CPU time ({1 - now / before:.0%} less)")


def _flop_rates(rows: dict[str, dict], seeds: int) -> dict:
    """How far the DQL update is from this machine's own matrix-product limit, measured now."""
    count = flops_per_step()
    shapes = " ".join(f"{i}x{o}" for i, o in count["layers"])
    print(f"\nDQL FLOPs per env step (layers {shapes}, batch {count['batch']}: acting, online and target "
          f"forward, backward): {count['per_step'] / 1e6:.2f} MFLOP")
    out: dict = {"per_step": count["per_step"]}
    for name, runs in (("(b) rlbam DQL, 1 run, numpy", 1), (f"(c) rlbam DQL, {seeds} runs batched", seeds)):
        if name not in rows:
            continue
        m = _run_stage(["matmul", str(runs)])
        ours = rows[name]["cpu_steps_per_s"] * count["per_step"]
        out[name] = {"ours_gflops": ours / 1e9, "machine_update_shapes_gflops": m["update_shapes"] / 1e9,
                     "machine_square_gflops": m["square_1024"] / 1e9}
        print(f"{name[:3]} {runs} run(s): DQL {ours / 1e9:.2f} GFLOP/s (CPU); float32 matmul at the update's forward shapes "
              f"{m['update_shapes'] / 1e9:.2f} GFLOP/s, at 1024x1024 {m['square_1024'] / 1e9:.2f} GFLOP/s; "
              f"ratio {ours / m['update_shapes']:.0%} of the shapes' rate, {ours / m['square_1024']:.0%} of the square's")
    return out


if __name__ == "__main__":
    main()
