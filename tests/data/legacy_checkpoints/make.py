"""Make the checkpoints of the layout before ``rlbam-checkpoint/1`` that tests/test_learners.py reads.

Run with the code that wrote that layout (rlbam at commit fe2b0f3 or earlier) on the path:

    git worktree add /tmp/old fe2b0f3
    PYTHONPATH=/tmp/old/src python tests/data/legacy_checkpoints/make.py tests/data/legacy_checkpoints

Each learner is trained by :func:`drive` (its own epsilon-greedy choices on a seeded env) and
saved; the test trains the same learner the same way with today's code and checks that the old
file loads to exactly that learner and that both continue identically.
"""

from __future__ import annotations

import sys
from pathlib import Path


#: method -> (config keyword arguments, env kind, steps driven before the save)
CASES: dict[str, tuple[dict, str, int]] = {
    "dql": ({"seed": 4, "hidden": (8, 8), "warmup_steps": 16, "batch_size": 8, "buffer_size": 200}, "scalar", 150),
    "vql": ({"seed": 4}, "scalar", 150),
    "mol": ({"seed": 4}, "vector", 150),
    "set": ({"seed": 4, "embed": (8, 8), "head": 8, "warmup_steps": 16, "batch_size": 8, "buffer_size": 200},
            "crowd", 150),
}


def make_env(kind: str):
    from rlbam.envs import GazeEnv, GazeMOEnv
    from rlbam.envs.crowd import CrowdGazeEnv

    if kind == "crowd":
        return CrowdGazeEnv("crowd", crowd_frames=40, sim_frames=40, sim_seed=1)
    # the pool they were made on (the earlier one; today's default is the stratified pool)
    return (GazeMOEnv if kind == "vector" else GazeEnv)("mix", sim_frames=40, sim_seed=1, scene_pool="pool-2000")


def drive(agent, env, steps: int, seed: int, epsilon: float = 0.5) -> list[int]:
    """``steps`` env steps of the agent's own epsilon-greedy choices; its actions."""
    obs, _ = env.reset(seed=seed)
    actions = []
    for _ in range(steps):
        a = agent.select(obs, epsilon)
        nxt, r, term, trunc, _ = env.step(a)
        agent.observe(obs, a, r, nxt, term)
        actions.append(int(a))
        obs = nxt
        if term or trunc:
            agent.end_episode()
            obs, _ = env.reset()
    return actions


def build(method: str):
    from rlbam.learning.training import AGENTS  # the old code's table

    agent_class, config_class = AGENTS[method]
    kwargs, kind, steps = CASES[method]
    agent = agent_class(config_class(**kwargs))
    drive(agent, make_env(kind), steps, seed=0)
    return agent


if __name__ == "__main__":
    out = Path(sys.argv[1])
    for method in CASES:
        build(method).save(out / f"{method}.npz")
        print(out / f"{method}.npz")
