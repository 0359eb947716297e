"""Scoring the set network: crowds of 7-12 beside the rule-based controller, 1-6 beside the MLP.

docs/design.md#crowds-beyond-six. Two comparisons, each on the same scenes with the same
initial gazes for every policy (their envs are reset with the same seed and draw alike):

* **crowds**: held-out crowd scenes (``CrowdGazeEnv("crowd-heldout")``, 7..N persons present,
  seeds no training pool uses), one greedy episode each: the set network and the paper's
  rule-based controller read from tokens (:class:`~rlbam.agents.baselines.CrowdRuleBasedController`).
  The MLP cannot take these scenes (it has six slots).
* **the paper's scenes**: the 51 test states x ``iterations`` and the held-out simulator frames
  (1-6 persons), the set network in an env of six slots (its 8 targets are the paper's), the
  MLP (DQL) in :class:`~rlbam.envs.GazeEnv`, and the rule-based controller.

The headline is first-gaze accuracy, as everywhere (rlbam.learning.evaluation).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from rlbam.agents.baselines import CrowdRuleBasedController, RuleBasedController
from rlbam.agents.policy import Policy
from rlbam.envs.crowd import CrowdGazeEnv
from rlbam.envs.gaze import GazeEnv
from rlbam.world.data import DECIDERS, PERSON_BUCKETS
from rlbam.learning.episode_runner import Episode, count_labels, run_episodes
from rlbam.learning.evaluation import ITERATIONS, episode_rates, run_test_episodes
from rlbam.world.scene import MAX_PERSONS

HELDOUT_SCENES = 1000


def _finite_rates(episodes: list[Episode]) -> dict[str, Any]:
    """:func:`rlbam.learning.evaluation.episode_rates`, with the Q-margin averaged over the episodes where it is
    finite: with one target present (nobody and no object) the set network has no second
    choice, and its margin is infinite."""
    rates = episode_rates(episodes)
    margins = [e.margin for e in episodes if e.margin is not None and math.isfinite(e.margin)]
    rates["q_margin"] = float(np.mean(margins)) if margins else None
    return rates


def _grouped(episodes: list[Episode], key: Callable[[Episode], str], order: list[str] | tuple[str, ...]) -> dict[str, Any]:
    groups: dict[str, list[Episode]] = {}
    for e in episodes:
        groups.setdefault(key(e), []).append(e)
    return {name: _finite_rates(groups[name]) for name in order if name in groups}


def summarize(episodes: list[Episode]) -> dict[str, Any]:
    """Overall, per person bucket and per deciding factor (as rlbam.learning.evaluation.summarize)."""
    return {"overall": _finite_rates(episodes), "by_persons": _grouped(episodes, lambda e: e.persons, PERSON_BUCKETS),
            "by_decided_by": _grouped(episodes, lambda e: e.decided_by, DECIDERS)}


def run_pool_once(policy: Policy, env: GazeEnv, *, seed: int = 0,
                  progress: Callable[[int], None] | None = None) -> list[Episode]:
    """One greedy episode on each scene of ``env``'s pool, labelled by its person count."""
    return run_episodes(policy, env, count_labels(env, env.source), seed=seed, progress=progress)


def _by_count(episodes: list[Episode]) -> dict[str, Any]:
    order = sorted({e.persons for e in episodes}, key=int)
    return {"overall": _finite_rates(episodes), "by_persons": _grouped(episodes, lambda e: e.persons, order)}


def crowd_scores(policy: Policy, *, max_persons: int, scenes: int = HELDOUT_SCENES, seed: int = 0,
                 progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """``policy`` on ``scenes`` held-out crowd scenes of ``max_persons`` slots (7+ persons present)."""
    env = CrowdGazeEnv("crowd-heldout", max_persons=max_persons, crowd_frames=scenes, sim_seed=seed)
    return _by_count(run_pool_once(policy, env, seed=seed, progress=progress))


def paper_scene_scores(policy: Policy, *, crowd: bool, iterations: int = ITERATIONS, scenes: int = HELDOUT_SCENES,
                       seed: int = 0, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """``policy`` on the 51 test states x ``iterations``, the stress set, and ``scenes`` held-out
    simulator frames (1-6 persons). ``crowd``: the policy reads tokens (an env of six slots)."""
    def env(source: str, **kw: Any) -> GazeEnv:
        return CrowdGazeEnv(source, max_persons=MAX_PERSONS, **kw) if crowd else GazeEnv(source, **kw)

    out: dict[str, Any] = {}
    for name in ("test", "stress"):
        episodes = run_test_episodes(policy, iterations=iterations, seed=seed, env=env(name), progress=progress,
                                     test_set=name)
        out[name] = summarize(episodes)
    if scenes:
        held = run_pool_once(policy, env("heldout", sim_frames=scenes, sim_seed=seed), seed=seed, progress=progress)
        out["heldout"] = _by_count(held)
    return out


def evaluate_set_run(agent: Any, *, iterations: int = ITERATIONS, seed: int = 0, scenes: int = 200,
                     draws: int = 0) -> dict[str, Any]:
    """What a set run's record stores: the test and stress sets (six slots), the first ``draws``
    K further draws and held-out crowd scenes. A copy of the agent is scored, so the agent stays
    as training left it."""
    import copy

    from rlbam.learning.evaluation import draws_summary, run_draw_episodes

    agent = copy.deepcopy(agent)
    paper = paper_scene_scores(agent, crowd=True, iterations=iterations, scenes=0, seed=seed)
    crowds = crowd_scores(agent, max_persons=agent.config.max_persons, scenes=scenes, seed=seed)
    extra = {"draws": draws_summary(run_draw_episodes(agent, draws=draws, seed=seed, crowd=True))} if draws else {}
    return {**extra, "iterations": iterations, "seed": seed, "overall": paper["test"]["overall"],
            "by_persons": paper["test"]["by_persons"], "by_decided_by": paper["test"]["by_decided_by"],
            "stress": {"overall": paper["stress"]["overall"], "by_decided_by": paper["stress"]["by_decided_by"]},
            "crowd": {"scenes": scenes, **crowds}}


def compare(set_policy: Any, mlp: Any | None = None, *, iterations: int = ITERATIONS, scenes: int = HELDOUT_SCENES,
            seed: int = 0, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """The set network beside the rule-based controller on held-out crowds, and beside the MLP
    (when given) and the rule-based controller on the paper's scenes. First-gaze accuracy
    and the rest, overall and per person count."""
    n = set_policy.config.max_persons if hasattr(set_policy, "config") else set_policy.max_persons
    crowds = {
        "set": crowd_scores(set_policy, max_persons=n, scenes=scenes, seed=seed, progress=progress),
        "rule-based": crowd_scores(CrowdRuleBasedController(), max_persons=n, scenes=scenes, seed=seed, progress=progress),
    }
    paper = {
        "set": paper_scene_scores(set_policy, crowd=True, iterations=iterations, scenes=scenes, seed=seed, progress=progress),
        "rule-based": paper_scene_scores(RuleBasedController(), crowd=False, iterations=iterations, scenes=scenes,
                                         seed=seed, progress=progress),
    }
    if mlp is not None:
        paper["mlp"] = paper_scene_scores(mlp, crowd=False, iterations=iterations, scenes=scenes, seed=seed,
                                          progress=progress)
    return {"max_persons": n, "iterations": iterations, "scenes": scenes, "seed": seed, "crowds": crowds,
            "paper_scenes": paper}
