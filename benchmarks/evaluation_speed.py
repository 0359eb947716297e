"""CPU time of scoring the paper-scale study's trained agents as a study's workers score them
(``evaluate_run``: the test set, the stress set, the K draws and the held-out scenes), against
another checkout's code in the same run (issue 23).

    python benchmarks/evaluation_speed.py [--runs /work/ref/paper] [--methods dql,vql,mol] [--seeds 9]
                                         [--previous /tmp/old/src] [--repeat 1] [--rounds 1]

The agents are the checkpoints of a finished paper-scale study (``RUNS/agents``), each scored with
its record's spec, one after the other in one process (as a worker scores its job's runs: the
test states, the K draws' env and the random policy's return are built once per process, and
timed with the rest). The figure is the process's CPU time (``time.process_time``) of the
scoring alone, per method; the ratio is what to read. numba's start-up (~0.6 s, once a process)
is paid before the timing and printed apart: a study's worker has paid it when it trained DQL
(Adam's compiled step). ``--rounds N`` measures the codes alternately N times and keeps each
code's least CPU (a shared machine's load inflates CPU time too). With ``--previous SRC`` (the ``src/`` of
another checkout, e.g. ``git archive 8b7c645 | tar -x -C /tmp/old``) both codes run one after the
other. Every run's evaluation is compared with its record's (``metrics``, ``by_persons``, ...,
``draws``, ``scoring``): they must be equal.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CHILD = """
import copy, dataclasses, json, sys, time
from pathlib import Path
from rlbam.agents.registry import learner_spec
from rlbam.learning.training import TrainConfig, evaluate_run, TrainResult
from rlbam.files.run_record import RunRecord, Timing
runs, methods, seeds, repeat = Path(sys.argv[1]), sys.argv[2].split(","), int(sys.argv[3]), int(sys.argv[4])
BLOCKS = ("metrics", "by_persons", "by_decided_by", "generalisation", "stress", "draws", "scoring")
records = []
for path in sorted((runs / "runs").glob("*.json")):
    rec = json.loads(path.read_text())
    if rec["method"] in methods and rec["seed"] < seeds:
        records.append((path.stem, rec))
t0 = time.process_time()
import numba  # numba's start-up, paid once a process (a study's worker: by DQL training's Adam), timed apart
import numpy as np
numba.njit(lambda a: (a * np.uint64(3) >> np.uint64(1)).sum() + np.exp(1.0))(np.zeros(2, np.uint64))
startup = time.process_time() - t0
cpu = {m: 0.0 for m in methods}
same, total = 0, 0
for _ in range(repeat):
    for stem, rec in records:
        agent = learner_spec(rec["method"]).agent.load(runs / "agents" / (stem + ".npz"))
        config = TrainConfig.from_dict(rec["config"]["train"])
        result = TrainResult(config=config, training=None, timing=Timing(0.0, None, None, 0.0, 0), agent=agent,
                             exploration=None)
        spec = rec["config"]
        t0 = time.process_time()
        evaluate_run(result, iterations=spec["iterations"], seed=rec["seed"], heldout=spec["heldout"],
                     stress=spec.get("stress", False), draws=spec.get("draws", 0))
        cpu[rec["method"]] += time.process_time() - t0
        fields = json.loads(json.dumps(dataclasses.asdict(result.evaluation)))
        total += 1
        same += all(fields[k] == rec.get(k) for k in BLOCKS)
print(json.dumps({"cpu": cpu, "runs": len(records), "same": same, "total": total, "numba": startup}))
"""


def measure(src: Path, runs: Path, methods: str, seeds: int, repeat: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(runs), methods, str(seeds), str(repeat)], env=env,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, default=Path("/work/ref/paper"), help="a finished paper-scale study")
    ap.add_argument("--methods", default="dql,vql,mol")
    ap.add_argument("--seeds", type=int, default=9)
    ap.add_argument("--repeat", type=int, default=1, help="score every run this many times")
    ap.add_argument("--previous", type=Path, default=None, help="the src/ of the code to compare with")
    ap.add_argument("--rounds", type=int, default=1,
                    help="measure the codes alternately this many times; each code's least CPU is kept")
    args = ap.parse_args()
    here = Path(__file__).resolve().parents[1] / "src"
    codes = ([("previous", args.previous)] if args.previous else []) + [("this", here)]
    results: dict[str, dict] = {}
    for _ in range(args.rounds):  # alternately, so that a neighbour's load falls on both
        for name, src in codes:
            r = measure(src, args.runs, args.methods, args.seeds, args.repeat)
            best = results.get(name)
            if best is None or sum(r["cpu"].values()) < sum(best["cpu"].values()):
                results[name] = r
            elif r["same"] < best["same"]:
                best["same"] = r["same"]
    for name, src in codes:
        r = results[name]
        split = ", ".join(f"{m} {s:.2f} s" for m, s in r["cpu"].items())
        print(f"{name:>8}: evaluation CPU {sum(r['cpu'].values()):.2f} s over {r['total']} scorings ({split}); "
              f"{r['same']} of {r['total']} evaluations equal to their records; numba start-up {r['numba']:.2f} s "
              f"(not counted)  [{src}]")
    if args.previous:
        before, after = (sum(results[n]["cpu"].values()) for n in ("previous", "this"))
        per = ", ".join(f"{m} {results['previous']['cpu'][m] / max(results['this']['cpu'][m], 1e-9):.2f}x"
                        for m in results["this"]["cpu"])
        print(f"   ratio: {before / max(after, 1e-9):.2f}x less evaluation CPU ({per})")
    if any(r["same"] != r["total"] for r in results.values()):
        sys.exit("evaluation_speed: an evaluation differs from its record")


if __name__ == "__main__":
    main()
