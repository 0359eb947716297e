"""A laptop robot session, measured: roscore + roslaunch rlbam gaze.launch + rlbam ros-sim +
rosbag record on 127.0.0.1, with perception killed halfway (ros-sim runs --sim-seconds of a
--listen-seconds session), then bag2jsonl and validate --trials.

Prints the /look_at rate and its interval SD while perception lived, the stale reaction time
(the last tracked-ids message received -> the first stale decision received, on one clock),
tick-level and trial-level accuracy with the stale ticks apart, and beside them main's former
scoring of the same bag (every tick a trial, stale ticks given the truth of the scene the node
kept). Needs ROS 1 (as tests/test_ros_sim.py, whose session it reuses) and a policy file.

    python benchmarks/ros_sim_session.py --policy dql.npz [--persons 3] [--sim-seconds 30] [--listen-seconds 60]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_ros_bridge import _ros_python  # noqa: E402
from test_ros_sim import measure, run_session  # noqa: E402

from rlbam.runtime.ros.bag_io import messages  # noqa: E402
from rlbam.world.saliency import ground_truth  # noqa: E402
from rlbam.world.scene import TARGETS, Scene  # noqa: E402
from rlbam.validation import read_trials, tick_rows  # noqa: E402
from rlbam.validation.analysis import wilson  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", type=Path, required=True)
    p.add_argument("--persons", default="3")
    p.add_argument("--seed", default="2")
    p.add_argument("--sim-seconds", type=float, default=30.0)
    p.add_argument("--listen-seconds", type=float, default=60.0)
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rlbam-ros-sim-session-"))
    noise = ["--miss-rate", "0.03", "--distance-sigma", "0.15", "--activity-confusion", "0.05", "--orientation-sigma", "15"]
    got = run_session(tmp, _ros_python(), args.policy.resolve(),
                      ["--scenario", "multiparty", "--persons", args.persons, "--seconds", f"{args.sim_seconds:g}",
                       "--seed", args.seed, *noise], listen_s=args.listen_seconds)
    m = measure(got)
    print(f"/look_at {m['look_at_hz']:.2f} Hz (interval SD {m['look_at_interval_sd_ms']:.2f} ms) over {m['live_s']:.1f} s "
          f"of perception; first stale decision {m['stale_reaction_s']:.3f} s after the last tracked ids")
    scenes, trials = tmp / "s.jsonl", tmp / "t.jsonl"
    start = time.perf_counter()
    conv = subprocess.run([sys.executable, "-m", "rlbam.runtime.ros.bag", str(got["bag"]), "--scenes", str(scenes),
                           "--trials", str(trials)], capture_output=True, text=True)
    print(f"bag2jsonl {time.perf_counter() - start:.2f} s: {conv.stderr.strip()}")
    report = read_trials(trials).ticks.to_dict()
    for row in tick_rows(report):
        print("  " + " | ".join(row))
    scene_of, decisions = {}, []
    for msg in messages(got["bag"]):
        if msg.topic == "/rlbam/world/scene":
            data = json.loads(msg.msg.data)
            scene_of[data["t"]] = data
        elif msg.topic == "/rlbam/decision":
            decisions.append(json.loads(msg.msg.data))
    old = [(d["target"], TARGETS[ground_truth(Scene.from_dict(scene_of[d["t"]]))]) for d in decisions if d["t"] in scene_of]
    k = sum(a == b for a, b in old)
    lo, hi = wilson(k, len(old))
    print(f"main's former scoring of the same bag (every tick a trial, the kept scene's truth): {k}/{len(old)} = "
          f"{k / len(old):.1%} (Wilson {lo:.1%}-{hi:.1%})")
    print(f"files in {tmp}")


if __name__ == "__main__":
    main()
