"""CPU time of the paper-scale study's 36 tabular runs (VQL and MOL x eps, hab x 9 seeds), trained
as a study's workers train them, against another checkout's code in the same run (issue 23).

    python benchmarks/tabular_speed.py [--seeds 9] [--episodes 10000] [--previous /tmp/old/src]

Each code trains the runs in one process, in the jobs its own ``plan_jobs`` makes for two
workers (``train_many`` per job), after building the scene pools (timed apart). The figure is
the process's CPU time (``time.process_time``), which a loaded machine inflates less than wall
time; the ratio is what to read. With ``--previous SRC`` (the ``src/`` of another checkout, e.g.
``git worktree add /tmp/old COMMIT``, or the flatter layout of commits before issue 23, e.g.
7f46496) both codes run one after the other and the ratio is printed. Every run's training record
and Q-table are compared between the two: equal, unless the other code's study trains other runs
(7f46496's paper-scale runs are not today's: 1.27 million env steps against 1.72).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

CHILD = """
import hashlib, json, sys, time
import numpy as np
from rlbam.study.grid import build_config
from rlbam.study.runner import plan_jobs
try:
    from rlbam.learning.training import TrainConfig, make_env, train_many
except ImportError:  # the flatter layout of older commits (e.g. 7f46496, before issue 23)
    from rlbam.training import TrainConfig, make_env, train_many
seeds, episodes = int(sys.argv[1]), int(sys.argv[2])
config = build_config("paper")
specs = [s for s in config.specs() if s.method in ("vql", "mol") and s.seed < seeds]
jobs = plan_jobs(specs, 2)
t0 = time.process_time()
for s in specs:
    make_env(TrainConfig.from_dict({**s.config["train"], "episodes": episodes}))
t1 = time.process_time()
digests, steps = {}, 0
for job in jobs:
    results = train_many([TrainConfig.from_dict({**s.config["train"], "episodes": episodes}) for s in job])
    for s, r in zip(job, results):
        state = r.agent.state_dict()
        h = hashlib.sha256(json.dumps(r.training.steps).encode() + state["q"].tobytes()
                           + "".join(state["keys"].tolist()).encode())
        digests[s.name] = h.hexdigest()
        steps += r.training.steps_total
t2 = time.process_time()
print(json.dumps({"pools": t1 - t0, "train": t2 - t1, "steps": steps, "runs": len(specs), "jobs": len(jobs),
                  "digests": digests}))
"""


def measure(src: Path, seeds: int, episodes: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(seeds), str(episodes)], env=env, check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=9)
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--previous", type=Path, default=None, help="the src/ of another checkout to time beside this one")
    args = parser.parse_args()
    here = Path(__file__).resolve().parents[1] / "src"
    codes = [("this", here)] + ([("previous", args.previous)] if args.previous else [])
    got = {}
    for name, src in codes:
        got[name] = m = measure(src, args.seeds, args.episodes)
        print(f"{name:9s} {src}: {m['runs']} tabular runs in {m['jobs']} jobs, {m['steps']:,} env steps; "
              f"CPU: training {m['train']:.1f} s ({m['train'] / m['steps'] * 1e6:.1f} us per step), pools {m['pools']:.1f} s")
    if args.previous:
        ratio = got["this"]["train"] / got["previous"]["train"]
        same = got["this"]["digests"] == got["previous"]["digests"]
        print(f"ratio     training CPU {ratio:.2f}x of the previous code's ({1 / ratio:.1f}x faster; "
              f"target <= 0.10x); every run's steps and Q-table {'identical' if same else 'DIFFERENT'}")
    print(f"load      {os.getloadavg()[0]:.2f} (1-minute; {os.cpu_count()} cores)")
    digest = hashlib.sha256(json.dumps(got["this"]["digests"], sort_keys=True).encode()).hexdigest()[:12]
    print(f"digest    {digest} (this code's runs)")


if __name__ == "__main__":
    main()
