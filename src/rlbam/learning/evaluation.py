"""Scoring a gaze policy on the 51 test states x 20 iterations (docs/design.md#metrics).

The states are those of a named test set (docs/design.md#test-sets): ``test``, drawn from the
simulator (the default, the headline), or ``stress``, the hand-built hard cases. Every test episode is one trial with a random initial gaze; the policy acts greedily. The
headline is first-gaze accuracy (the first decision is the goal: the sense of the paper's
baselines and of its 448-trial accuracy); success rate (goal reached within T_max) and stuck
episodes (truncated) are reported beside it, overall and per category. Each set says which env
and which labels; :mod:`rlbam.learning.episode_runner` plays its episodes (docs/design.md#the-episode-runner).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.agents.policy import Policy
from rlbam.envs.gaze import GazeEnv
from rlbam.learning.episode_runner import DecisionCache, Episode, Label, mean_as_numpy, run_episodes, scene_labels
from rlbam.learning.walk_tables import keep_rewards
from rlbam.world.data import DEFAULT_SET, check_set, load_test_states
from rlbam.world.scene import TARGETS

ITERATIONS = 20


def run_test_episodes(
    policy: Policy,
    *,
    iterations: int = ITERATIONS,
    seed: int = 0,
    env: GazeEnv | None = None,
    progress: Callable[[int], None] | None = None,
    test_set: str = DEFAULT_SET,
    cache: DecisionCache | None = None,
) -> list[Episode]:
    """Run ``iterations`` passes over the states of ``test_set``; the same seed gives the same episodes.

    A given ``env`` must hold the states of ``test_set`` (e.g. a noisy ``GazeEnv("test", noise=...)``).
    """
    states = load_test_states(name=check_set(test_set))
    labels = [Label(s.id, s.persons, s.decided_by) for s in states]
    return run_episodes(policy, env if env is not None else own_env(test_set), labels, passes=iterations, seed=seed,
                        cache=cache, progress=progress)


@lru_cache(maxsize=16)
def own_env(source: str, sim_frames: int = 0, sim_seed: int = 0) -> GazeEnv:
    """Evaluation's own env of a test set (or of ``sim_frames`` held-out frames drawn with
    ``sim_seed``), under the paper's profile: kept for the next run's scoring, with the rewards
    its walks met (:func:`~rlbam.learning.walk_tables.keep_rewards`; it is never handed out, so
    never changed, and each run's episodes start from its own ``reset(seed=...)``)."""
    env = GazeEnv(source, sim_frames=sim_frames, sim_seed=sim_seed) if sim_frames else GazeEnv(source)
    return keep_rewards(env)


def run_heldout_episodes(
    policy: Policy, *, scenes: int = 1020, seed: int = 0, progress: Callable[[int], None] | None = None,
    profile: Any = "paper", cache: DecisionCache | None = None,
) -> list[Episode]:
    """One episode on each fresh simulator scene never used in training (generalisation)."""
    from rlbam.world.data import person_bucket

    paper = isinstance(profile, str) and profile == "paper"
    env = own_env("heldout", scenes, seed) if paper else GazeEnv("heldout", sim_frames=scenes, sim_seed=seed,
                                                                  profile=profile)
    if not env.trials:  # a short stream can begin with empty rooms only (seed 0's first 10 frames are)
        raise ValueError(f"heldout: the {scenes} fresh simulator frames of seed {seed} hold no scene with a person, and "
                         "generalisation is scored on scenes with somebody in them; ask for more (20 or more) or 0 for none")
    labels = [Label(f"heldout-{k}", person_bucket(len(t.scene.persons)), "-") for k, t in enumerate(env.trials)]
    return run_episodes(policy, env, labels, seed=seed, cache=cache, progress=progress)


#: Passes over each K-draw state (a random initial gaze each): docs/design.md#further-draws.
#: The spread that matters is between draws of 51 states, not between a state's initial gazes,
#: so 2 passes (1,020 episodes over 10 draws, one test-set evaluation's worth) are enough.
DRAW_PASSES = 2


@lru_cache(maxsize=4)
def draws_env(k: int, crowd: bool = False) -> tuple[GazeEnv, tuple[tuple[int, str, str, str], ...]]:
    """An env holding the first ``k`` draws' states (``crowd``: as tokens, for the set network, in
    six slots), and each state's (draw, id, persons, factor); kept for the next run's scoring."""
    from rlbam.world.data.draws import load_draws
    from rlbam.world.training_distribution import factor_of_state

    draws = load_draws()
    if not 1 <= k <= len(draws):
        raise ValueError(f"draws: must be 1..{len(draws)}, the shipped draws (got {k!r})")
    states = [(d, s) for d, draw in enumerate(draws[:k]) for s in draw]
    if crowd:
        from rlbam.envs.crowd import CrowdGazeEnv
        from rlbam.world.scene import MAX_PERSONS

        env: GazeEnv = CrowdGazeEnv([s.scene for _, s in states], max_persons=MAX_PERSONS)
    else:
        env = GazeEnv([s.scene for _, s in states])
    keep_rewards(env)  # never handed out but to the runner: its rewards are kept with it
    return env, tuple((d, s.id, s.persons, factor_of_state(s.decided_by, s.expected)) for d, s in states)


def run_draw_episodes(policy: Policy, *, draws: int, seed: int = 0, passes: int = DRAW_PASSES,
                      crowd: bool = False, cache: DecisionCache | None = None) -> list[tuple[int, Episode]]:
    """``passes`` greedy episodes on each state of the first ``draws`` K draws, as (draw, episode);
    an episode's ``decided_by`` is its state's factor (the object and environment targets apart).
    ``crowd``: the policy reads tokens (the set network)."""
    env, states = draws_env(draws, crowd)
    labels = [Label(sid, persons, factor) for _, sid, persons, factor in states]
    episodes = run_episodes(policy, env, labels, passes=passes, seed=seed, cache=cache)
    return [(states[k % len(states)][0], e) for k, e in enumerate(episodes)]


def draws_summary(pairs: list[tuple[int, Episode]]) -> dict[str, Any]:
    """First-gaze accuracy on each draw, overall and per factor, and their mean and SE over the draws."""
    from rlbam.world.training_distribution import FACTORS

    by_draw: dict[int, list[Episode]] = defaultdict(list)
    for d, e in pairs:
        by_draw[d].append(e)
    per_draw: list[dict[str, Any]] = []
    for d in sorted(by_draw):
        eps = by_draw[d]
        factors = {f: float(np.mean([e.first_correct for e in eps if e.decided_by == f]))
                   for f in FACTORS if any(e.decided_by == f for e in eps)}
        per_draw.append({"draw": d + 1, "first_gaze_accuracy": float(np.mean([e.first_correct for e in eps])),
                         "success_rate": float(np.mean([e.success for e in eps])), "by_factor": factors})

    def mean_se(values: list[float]) -> dict[str, Any]:
        n = len(values)
        return {"mean": float(np.mean(values)), "se": float(np.std(values, ddof=1) / np.sqrt(n)) if n > 1 else None,
                "n": n}

    by_factor = {f: mean_se([r["by_factor"][f] for r in per_draw if f in r["by_factor"]])
                 for f in FACTORS if any(f in r["by_factor"] for r in per_draw)}
    return {"draws": len(per_draw), "episodes": len(pairs),
            "first_gaze_accuracy": mean_se([r["first_gaze_accuracy"] for r in per_draw]),
            "success_rate": mean_se([r["success_rate"] for r in per_draw]), "by_factor": by_factor, "per_draw": per_draw}


def _mean_of_counts(values: list[int]) -> float:
    """``float(np.mean(values))`` of integers: numpy sums them as float64 (in one buffer up to
    8,192), so up to 128 they are mean_as_numpy's floats."""
    return mean_as_numpy([float(v) for v in values]) if len(values) <= 128 else float(np.mean(values))


def _mean(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return mean_as_numpy(vals) if vals else None


def episode_rates(episodes: list[Episode], t_max: int = 50) -> dict[str, Any]:
    """The metrics of docs/design.md#metrics over ``episodes``.

    ``avg_steps`` (the headline) counts every episode, a failure as ``t_max`` steps: a greedy
    policy either reaches the goal at once or cycles to the cut, so leaving failures out hides
    them. ``avg_steps_success`` is the mean over the successful episodes only (the earlier
    headline; None when none succeeded). Our count is the decisions made: 1 for a policy right
    at once; the paper's appears to be one more (docs/design.md#step-counts).
    """
    n = len(episodes)
    successes = [e.steps for e in episodes if e.success]
    # mean_as_numpy: float(np.mean(values)) to the bit, without an array for a state's 20 episodes
    return {
        "episodes": n,
        "first_gaze_accuracy": sum(e.first_correct for e in episodes) / n,
        "success_rate": len(successes) / n,
        "stuck": sum(not e.success for e in episodes),
        "avg_steps": _mean_of_counts([e.steps if e.success else t_max for e in episodes]),
        "avg_steps_success": _mean_of_counts(successes) if successes else None,
        # a failed episode has efficiency 0; with every episode a success this is 1 - steps/50
        "efficiency": mean_as_numpy([max(0.0, 1.0 - e.steps / t_max) if e.success else 0.0 for e in episodes]),
        "avg_return": mean_as_numpy([e.ret for e in episodes]),
        "confidence": _mean([e.confidence for e in episodes]),
        "q_margin": _mean([e.margin for e in episodes]),
        "certainty": _mean([e.certainty for e in episodes]),
    }


def _grouped(episodes: list[Episode], key: Callable[[Episode], str], order: Iterable[str]) -> dict[str, Any]:
    groups: dict[str, list[Episode]] = defaultdict(list)
    for e in episodes:
        groups[key(e)].append(e)
    return {name: episode_rates(groups[name]) for name in order if name in groups}


def summarize(episodes: list[Episode]) -> dict[str, Any]:
    """Overall, per person bucket, per deciding factor and per state."""
    from rlbam.world.data import DECIDERS, PERSON_BUCKETS

    state_order = list(dict.fromkeys(e.state for e in episodes))
    per_state = _grouped(episodes, lambda e: e.state, state_order)
    firsts: dict[str, list[int]] = defaultdict(list)
    for e in episodes:  # name the goal and the policy's usual first choice of each state
        per_state[e.state].setdefault("goal", TARGETS[e.goal])
        per_state[e.state].setdefault("decided_by", e.decided_by)
        firsts[e.state].append(e.first_action)
    for name, rows in per_state.items():  # the most frequent first action; ties to the lower index
        rows["first_choice"] = TARGETS[int(np.bincount(firsts[name], minlength=len(TARGETS)).argmax())]
    return {
        "overall": episode_rates(episodes),
        "by_persons": _grouped(episodes, lambda e: e.persons, PERSON_BUCKETS),
        "by_decided_by": _grouped(episodes, lambda e: e.decided_by, DECIDERS),
        "per_state": per_state,
    }


TRANSFER_WEIGHTS = {"success_rate": 0.4, "efficiency": 0.3, "confidence": 0.2, "normalised_reward": 0.1}


@lru_cache(maxsize=16)
def random_return(iterations: int = ITERATIONS, seed: int = 0, test_set: str = DEFAULT_SET) -> float:
    """Total return of the random policy on the same test episodes (same initial gazes)."""
    from rlbam.agents.baselines import RandomPolicy

    episodes = run_test_episodes(RandomPolicy(seed), iterations=iterations, seed=seed, test_set=test_set)
    return float(sum(e.ret for e in episodes))


def normalised_reward(episodes: list[Episode], random_total: float, optimal_total: float = 0.0) -> float:
    """(return - random's) / (optimal - random's), clipped to [0, 1] (docs/design.md#metrics).

    The optimal return of a trial is 0: the first decision lands on the goal.
    """
    total = sum(e.ret for e in episodes)
    span = optimal_total - random_total
    return float(np.clip((total - random_total) / span, 0.0, 1.0)) if span else 1.0


def transfer_score(metrics: dict[str, Any]) -> float:
    """0.4 success + 0.3 efficiency + 0.2 confidence + 0.1 normalised reward (paper, Sec. V).

    A policy without Q-values (a baseline) has no confidence and scores 0 on that term.
    """
    return float(sum(w * (metrics.get(k) or 0.0) for k, w in TRANSFER_WEIGHTS.items()))


def evaluate(
    policy: Policy,
    *,
    iterations: int = ITERATIONS,
    seed: int = 0,
    heldout: int = 0,
    env: GazeEnv | None = None,
    progress: Callable[[int], None] | None = None,
    test_set: str = DEFAULT_SET,
    stress: bool = False,
    draws: int = 0,
) -> dict[str, Any]:
    """Score a greedy policy on a test set (and, with ``heldout`` > 0, on fresh scenes).

    Returns the overall metrics (with normalised reward and transfer score), per person
    bucket, per deciding factor and per state; ``generalisation`` holds the same overall
    metrics on held-out simulator scenes with at least one person; with ``stress``, ``stress``
    holds the same summary on the hand-built stress set (``iterations`` passes too); with
    ``draws`` > 0, ``draws`` holds the first ``draws`` K draws' :func:`draws_summary`
    (:data:`DRAW_PASSES` passes each).
    """
    cache = DecisionCache()  # one policy's decisions, met again across the sets
    episodes = run_test_episodes(policy, iterations=iterations, seed=seed, env=env, progress=progress,
                                 test_set=test_set, cache=cache)
    out = {"policy": policy.name, "test_set": test_set, "iterations": iterations, "seed": seed, **summarize(episodes)}
    overall = out["overall"]
    overall["normalised_reward"] = normalised_reward(episodes, random_return(iterations, seed, test_set))
    overall["transfer_score"] = transfer_score(overall)
    if stress:
        hard = run_test_episodes(policy, iterations=iterations, seed=seed, progress=progress, test_set="stress",
                                 cache=cache)
        out["stress"] = summarize(hard)
    if draws:
        out["draws"] = draws_summary(run_draw_episodes(policy, draws=draws, seed=seed, cache=cache))
    if heldout:
        held = run_heldout_episodes(policy, scenes=heldout, seed=seed, progress=progress, cache=cache)
        from rlbam.world.data import PERSON_BUCKETS

        out["generalisation"] = {**episode_rates(held), "by_persons": _grouped(held, lambda e: e.persons, PERSON_BUCKETS)}
    return out


def evaluate_for(
    policy: Policy,
    *,
    profile: Any = "paper",
    scene_file: dict[str, Any] | None = None,
    scene_part: str = "test",
    iterations: int = ITERATIONS,
    seed: int = 0,
    heldout: int = 0,
    progress: Callable[[int], None] | None = None,
    stress: bool = False,
    draws: int = 0,
) -> dict[str, Any]:
    """:func:`evaluate` under a run's own profile and scenes (docs/design.md#own-scenes).

    With a ``scene_file`` (a run's recorded file) the scored set is its held-out test part
    (``scene_part="all"``: every scene, for a file the policy was not trained on);
    otherwise the 51 test states, their targets the EA argmax under ``profile``. Generalisation
    (``heldout``) is on fresh simulator scenes under the same profile. The paper's profile and
    no file give exactly :func:`evaluate`. The K draws (``draws``) are scored under the paper's
    profile only (their labels are the paper's): elsewhere they are left out.
    """
    from rlbam.agents.baselines import RandomPolicy
    from rlbam.world.profile_file import resolve_profile, same_tables
    from rlbam.world.saliency import PAPER

    prof = resolve_profile(profile)
    if scene_file is None and same_tables(prof, PAPER):
        return {**evaluate(policy, iterations=iterations, seed=seed, heldout=heldout, progress=progress, stress=stress,
                           draws=draws),
                "scenes": "test states", "profile": prof.name}
    if scene_file is not None:
        from rlbam.world.user_scenes import load_part

        test_scenes = load_part(scene_file, scene_part)

        def run(p: Policy, report: Callable[[int], None] | None) -> list[Episode]:
            env = GazeEnv(test_scenes, profile=prof)
            return run_episodes(p, env, scene_labels(env), passes=iterations, seed=seed, progress=report)
        which = "every scene" if scene_part == "all" else f"{scene_part} part"
        label = f"{which} of {Path(scene_file['path']).name} ({len(test_scenes)} scenes)"
    else:
        def run(p: Policy, report: Callable[[int], None] | None) -> list[Episode]:
            return run_test_episodes(p, iterations=iterations, seed=seed, env=GazeEnv("test", profile=prof),
                                     progress=report)
        label = "test states"
    episodes = run(policy, progress)
    random_total = float(sum((e.ret for e in run(RandomPolicy(seed), None)), 0.0))
    out = {"policy": policy.name, "iterations": iterations, "seed": seed, "scenes": label, "profile": prof.name,
           **summarize(episodes)}
    overall = out["overall"]
    overall["normalised_reward"] = normalised_reward(episodes, random_total)
    overall["transfer_score"] = transfer_score(overall)
    if stress:  # the hand-built stress states, their targets under the same profile
        out["stress"] = summarize(run_test_episodes(policy, iterations=iterations, seed=seed, progress=progress,
                                                    env=GazeEnv("stress", profile=prof), test_set="stress"))
    if heldout:
        from rlbam.world.data import PERSON_BUCKETS

        held = run_heldout_episodes(policy, scenes=heldout, seed=seed, progress=progress, profile=prof)
        out["generalisation"] = {**episode_rates(held), "by_persons": _grouped(held, lambda e: e.persons, PERSON_BUCKETS)}
    return out


def evaluate_run_config(policy: Policy, train_config: dict[str, Any], **kwargs: Any) -> dict[str, Any]:
    """:func:`evaluate_for` with the profile and scene file a run was trained with."""
    from rlbam.world.profile_file import profile_of_env

    env = train_config.get("env") or {}
    scene_file = env.get("scene_file") if train_config.get("scenes") == "file" else None
    return evaluate_for(policy, profile=profile_of_env(env), scene_file=scene_file, **kwargs)


def baselines(
    *, iterations: int = ITERATIONS, seed: int = 0, heldout: int = 1020, progress: Callable[[int], None] | None = None,
    profile: Any = "paper", scene_file: dict[str, Any] | None = None, draws: int = 0,
) -> dict[str, Any]:
    """Score the random policy and both rule-based controllers; list the controllers' misses.

    Each is scored on the test set, on the stress set, on the first ``draws`` K further draws
    and on ``heldout`` fresh simulator frames (those with somebody in them). The paper's figures (random 12.5 %, rule-based 94.2 %) are
    quoted beside ours.
    """
    from rlbam.reporting import paper
    from rlbam.agents.baselines import RandomPolicy, RuleBasedController, SOnlyController

    from rlbam.world.profile_file import resolve_profile

    prof = resolve_profile(profile)  # a lab's profile and scenes score the baselines too (docs/design.md#own-scenes)
    results = {}
    for policy in (RandomPolicy(seed), RuleBasedController(prof), SOnlyController(prof)):
        results[policy.name] = evaluate_for(policy, profile=prof, scene_file=scene_file, iterations=iterations,
                                            seed=seed, heldout=heldout, progress=progress, stress=True, draws=draws)
    misses = {
        name: {
            test_set: [
                {"state": state, "decided_by": row["decided_by"], "goal": row["goal"], "chose": row["first_choice"]}
                for state, row in (results[name] if test_set == DEFAULT_SET else results[name]["stress"])["per_state"].items()
                if row["first_gaze_accuracy"] < 1.0
            ]
            for test_set in (DEFAULT_SET, "stress")
        }
        for name in ("rule-based", "rule-based-s")
    }
    return {
        "iterations": iterations,
        "seed": seed,
        "heldout_frames": heldout,
        "policies": results,
        "controller_misses": misses,
        "paper": {"random": paper.RANDOM_ACCURACY, "rule-based": paper.RULE_BASED_ACCURACY},
    }
