"""A worker of ``benchmarks/runtime_latency.py --previous``: one code version's decision latency.

Imports only numpy and whatever ``rlbam`` is first on its path (this checkout's or another's,
in the layout by layer or the flat one before it), so the parent can time two code versions side
by side. Protocol: argv = SCENES.jsonl CORE; it prints one JSON line naming what its tick times,
then answers each stdin line ``MODE N`` (MODE: decide or tick) with the N times in ms (JSON).
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np


def main(scenes_path: str, core: int) -> None:
    """A worker of one code version (whatever ``rlbam`` is on its path): read the scenes, then
    for each line ``MODE N`` on stdin time N decisions and answer with their times (ms, JSON)."""
    try:
        from rlbam.world.observation import OBS_DIM as obs_dim
        from rlbam.world.scene import Scene
        from rlbam.agents.policy_file import MLPPolicy as Policy
    except ImportError:  # code before the re-layout by layer (issue 22): the flat package
        from rlbam.observation import OBS_DIM as obs_dim  # type: ignore[no-redef]
        from rlbam.scene import Scene  # type: ignore[no-redef]
        from rlbam.policy_file import MLPPolicy as Policy  # type: ignore[no-redef]
    from rlbam.runtime.decision import GazeDecider

    try:
        from rlbam.runtime.core import DecisionCore
    except ImportError:  # before the one decision core: the loop's tick was decide (on a scene with people)
        DecisionCore = None

    try:
        os.sched_setaffinity(0, {core})
    except (AttributeError, OSError):  # not Linux
        pass
    with open(scenes_path) as handle:
        scenes = [Scene.from_dict(json.loads(line)) for line in handle]
    rng = np.random.default_rng(0)
    sizes = [obs_dim, 128, 64, 8]
    policy = Policy([rng.normal(0.0, 0.3, (a, b)) for a, b in zip(sizes, sizes[1:])],
                    [rng.normal(0.0, 0.1, b) for b in sizes[1:]])
    decider = GazeDecider(policy)
    core_ = DecisionCore(policy) if DecisionCore is not None else None

    def tick(scene):
        if core_ is None:
            return decider.decide(scene)
        return core_.step(scene, clock_s=scene.t)

    calls = {"decide": decider.decide, "tick": tick}
    for scene in scenes[:500]:  # warm up
        decider.decide(scene)
        tick(scene)
    index = {"decide": 0, "tick": 0}
    perf = time.perf_counter
    print(json.dumps({"tick": "DecisionCore.step" if core_ is not None else "GazeDecider.decide (no DecisionCore)"}),
          flush=True)
    for line in sys.stdin:
        mode, count = line.split()
        call, n, i = calls[mode], int(count), index[mode]
        times = np.empty(n)
        for k in range(n):
            scene = scenes[(i + k) % len(scenes)]
            start = perf()
            call(scene)
            times[k] = perf() - start
        index[mode] = i + n
        print(json.dumps((times * 1000.0).tolist()), flush=True)


if __name__ == "__main__":
    if len(sys.argv) != 3 or not sys.argv[2].isdigit():  # -h included: it is run by runtime_latency.py, not by hand
        sys.exit(f"usage: latency_stage.py SCENES.jsonl CORE\n{__doc__}")
    main(sys.argv[1], int(sys.argv[2]))
