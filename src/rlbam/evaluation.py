"""Scoring a gaze policy on the 51 test states x 20 iterations (SPEC 5).

Every test episode is one trial with a random initial gaze; the policy acts greedily. The
headline is first-gaze accuracy (the first decision is the goal: the sense of the paper's
baselines and of its 448-trial accuracy); success rate (goal reached within T_max) and stuck
episodes (truncated) are reported beside it, overall and per category.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rlbam.agents.policy import Policy
from rlbam.data import load_test_states
from rlbam.envs.gaze import GazeEnv
from rlbam.scene import TARGETS

ITERATIONS = 20


@dataclass(frozen=True)
class Episode:
    """One greedy test episode."""

    state: str  # test-state id
    persons: str  # person bucket: nobody, 1, 2, 3, 4-6
    decided_by: str
    goal: int
    first_action: int
    success: bool
    steps: int
    ret: float

    @property
    def first_correct(self) -> bool:
        return self.first_action == self.goal


def run_test_episodes(
    policy: Policy,
    *,
    iterations: int = ITERATIONS,
    seed: int = 0,
    env: GazeEnv | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Episode]:
    """Run ``iterations`` passes over the test states; the same seed gives the same episodes."""
    if iterations < 1:
        raise ValueError(f"iterations: must be >= 1 (got {iterations!r})")
    states = load_test_states()
    env = env if env is not None else GazeEnv("test")
    env.reset(seed=seed)  # seeds the initial gazes; each pass then walks the states in order
    episodes: list[Episode] = []
    for _ in range(iterations):
        for k, state in enumerate(states):
            obs, _ = env.reset(options={"index": k})
            goal = env.goal
            first = -1
            ret = 0.0
            steps = 0
            success = False
            while True:
                action = int(policy.act(obs))
                if first < 0:
                    first = action
                obs, reward, terminated, truncated, info = env.step(action)
                ret += float(reward)
                steps += 1
                if terminated or truncated:
                    success = bool(terminated)
                    break
            episodes.append(Episode(state.id, state.persons, state.decided_by, goal, first, success, steps, ret))
            if progress is not None:
                progress(1)
    return episodes


def _rates(episodes: list[Episode]) -> dict[str, Any]:
    n = len(episodes)
    successes = [e.steps for e in episodes if e.success]
    return {
        "episodes": n,
        "first_gaze_accuracy": sum(e.first_correct for e in episodes) / n,
        "success_rate": len(successes) / n,
        "stuck": sum(not e.success for e in episodes),
        "avg_steps": float(np.mean(successes)) if successes else None,
        "avg_return": float(np.mean([e.ret for e in episodes])),
    }


def _grouped(episodes: list[Episode], key: Callable[[Episode], str], order: Iterable[str]) -> dict[str, Any]:
    groups: dict[str, list[Episode]] = defaultdict(list)
    for e in episodes:
        groups[key(e)].append(e)
    return {name: _rates(groups[name]) for name in order if name in groups}


def summarize(episodes: list[Episode]) -> dict[str, Any]:
    """Overall, per person bucket, per deciding factor and per state."""
    from rlbam.data import DECIDERS, PERSON_BUCKETS

    state_order = list(dict.fromkeys(e.state for e in episodes))
    per_state = _grouped(episodes, lambda e: e.state, state_order)
    for e in episodes:  # name the goal and the policy's usual first choice of each state
        per_state[e.state].setdefault("goal", TARGETS[e.goal])
        per_state[e.state].setdefault("decided_by", e.decided_by)
    for name, rows in per_state.items():
        firsts = [e.first_action for e in episodes if e.state == name]
        rows["first_choice"] = TARGETS[max(set(firsts), key=firsts.count)]
    return {
        "overall": _rates(episodes),
        "by_persons": _grouped(episodes, lambda e: e.persons, PERSON_BUCKETS),
        "by_decided_by": _grouped(episodes, lambda e: e.decided_by, DECIDERS),
        "per_state": per_state,
    }


def evaluate(policy: Policy, *, iterations: int = ITERATIONS, seed: int = 0, **kwargs: Any) -> dict[str, Any]:
    """Run the test episodes of a policy and summarise them."""
    episodes = run_test_episodes(policy, iterations=iterations, seed=seed, **kwargs)
    return {"policy": policy.name, "iterations": iterations, "seed": seed, **summarize(episodes)}


def episodes_to_dicts(episodes: list[Episode]) -> list[dict[str, Any]]:
    return [asdict(e) for e in episodes]


def baselines(*, iterations: int = ITERATIONS, seed: int = 0, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Score the random policy and the rule-based controller; list the rule-based misses.

    The paper's figures (random 12.5 %, rule-based 94.2 %) are quoted beside ours.
    """
    from rlbam import paper
    from rlbam.agents.baselines import RandomPolicy, RuleBasedController

    results = {}
    for policy in (RandomPolicy(seed), RuleBasedController()):
        results[policy.name] = evaluate(policy, iterations=iterations, seed=seed, progress=progress)
    misses = [
        {"state": name, "decided_by": row["decided_by"], "goal": row["goal"], "chose": row["first_choice"]}
        for name, row in results["rule-based"]["per_state"].items()
        if row["first_gaze_accuracy"] < 1.0
    ]
    return {
        "iterations": iterations,
        "seed": seed,
        "policies": results,
        "rule_based_misses": misses,
        "paper": {"random": paper.RANDOM_ACCURACY, "rule-based": paper.RULE_BASED_ACCURACY},
    }
