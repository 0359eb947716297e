"""A policy's first-gaze accuracy on the validation set (docs/design.md#validation-set).

The validation set (:mod:`rlbam.world.validation_scenes`) is what a recommended policy is chosen
on. Its per-factor accuracies are weighed by the test set's and the stress set's composition
(:func:`rlbam.world.validation_scenes.set_composition`: the share of each deciding factor among
their states' labels), giving a *test-like* and a *stress-like* score measured on other
states: the selection rule compares those with the rule-based controller's on the same states.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from rlbam.agents.policy import Policy
from rlbam.envs.gaze import GazeEnv
from rlbam.learning.episode_runner import Episode, Label, run_episodes
from rlbam.world.training_distribution import FACTORS
from rlbam.world.validation_scenes import DRAWS, HARD_PER_RULE, PARTS, set_composition, validation_states

#: Greedy episodes per validation state (a random initial gaze each), as the K draws' passes.
PASSES = 2


@lru_cache(maxsize=4)
def _env(crowd: bool, draws: int, hard_per_rule: int) -> GazeEnv:
    scenes = [s.scene for s in validation_states(draws, hard_per_rule)]
    if crowd:  # the set network reads tokens, here in six slots (as on the test sets)
        from rlbam.envs.crowd import CrowdGazeEnv
        from rlbam.world.scene import MAX_PERSONS

        return CrowdGazeEnv(scenes, max_persons=MAX_PERSONS)
    return GazeEnv(scenes)


def is_set_policy(policy: Any) -> bool:
    """Whether ``policy`` reads tokens (the set network, as agent or policy file) rather than the 131 values."""
    from rlbam.agents.policy_file import SetPolicy
    from rlbam.agents.set_q import SetQAgent

    return isinstance(policy, SetPolicy | SetQAgent)


def validation_episodes(policy: Policy, *, seed: int = 0, passes: int = PASSES, draws: int = DRAWS,
                        hard_per_rule: int = HARD_PER_RULE) -> list[tuple[str, Episode]]:
    """``passes`` greedy episodes on every validation state, as (part, episode); an episode's
    ``decided_by`` is its state's factor. The same seed gives the same initial gazes."""
    states = validation_states(draws, hard_per_rule)
    env = _env(is_set_policy(policy), draws, hard_per_rule)
    episodes = run_episodes(policy, env, [Label(s.id, str(s.persons), s.factor) for s in states], passes=passes,
                            seed=seed)
    return [(states[k % len(states)].part, e) for k, e in enumerate(episodes)]


def _acc(episodes: list[Episode]) -> dict[str, Any]:
    return {"n": len(episodes), "first_gaze_accuracy": float(np.mean([e.first_correct for e in episodes]))}


def weighted(by_factor: dict[str, dict[str, Any]], weights: dict[str, float]) -> float:
    """The per-factor accuracies weighed by ``weights`` (a set's composition); a factor the
    validation set lacks would be an error, not a silent zero."""
    missing = [f for f in weights if f not in by_factor]
    if missing:
        raise ValueError(f"validation: no state decided by {', '.join(missing)}; cannot weigh by that composition")
    return float(sum(w * by_factor[f]["first_gaze_accuracy"] for f, w in weights.items()))


def validation_summary(pairs: list[tuple[str, Episode]]) -> dict[str, Any]:
    """Overall, per part and per factor first-gaze accuracy, and the test-like and stress-like
    scores (per-factor accuracy over both parts, weighed by each set's composition)."""
    episodes = [e for _, e in pairs]
    by_factor = {f: _acc([e for e in episodes if e.decided_by == f]) for f in FACTORS
                 if any(e.decided_by == f for e in episodes)}
    by_part = {p: _acc([e for q, e in pairs if q == p]) for p in PARTS if any(q == p for q, _ in pairs)}
    return {"episodes": len(episodes), "overall": _acc(episodes), "by_part": by_part, "by_factor": by_factor,
            "test_like": weighted(by_factor, set_composition("test")),
            "stress_like": weighted(by_factor, set_composition("stress"))}


def validation_scores(policy: Policy, *, seed: int = 0, passes: int = PASSES, draws: int = DRAWS,
                      hard_per_rule: int = HARD_PER_RULE) -> dict[str, Any]:
    """:func:`validation_summary` of :func:`validation_episodes`."""
    return validation_summary(validation_episodes(policy, seed=seed, passes=passes, draws=draws,
                                                  hard_per_rule=hard_per_rule))


__all__ = ["PASSES", "is_set_policy", "validation_episodes", "validation_scores", "validation_summary", "weighted"]
