"""What a run trained on: its training distribution (docs/design.md#training-scenes).

Over the episodes a run actually trained: the share of each person count (0-6), of each
deciding factor (:data:`FACTORS`), the distinct frames and distinct observations met, and the
largest share of any one frame and of any one observation. The same summary of a test set
(each state once) is what the report puts beside it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol, cast

import numpy as np

from rlbam.world.data import TEST_SETS, load_test_states
from rlbam.world.saliency import PAPER, SaliencyProfile, deciding_factor
from rlbam.world.scene import MAX_PERSONS, Scene

#: The deciding factors of the distribution: the target's kind first (the object, the
#: environment), else what :func:`rlbam.world.saliency.deciding_factor` says, ``eam`` named ``memory``.
FACTORS: tuple[str, ...] = ("ea", "priority", "memory", "orientation", "distance", "slot", "object", "environment")


class TrialLike(Protocol):
    scene: Scene
    goal: int
    base_obs: np.ndarray


def factor_label(scene: Scene, goal: int, profile: SaliencyProfile = PAPER) -> str:
    """The deciding factor of a scene whose ground-truth action is ``goal`` (one of :data:`FACTORS`)."""
    if goal == scene.object_action:
        return "object"
    if goal == scene.environment_action:
        return "environment"
    factor = deciding_factor(scene, profile)
    return "memory" if factor == "eam" else factor


def trial_factor(trial: Any, profile: SaliencyProfile = PAPER) -> str:
    """:func:`factor_label` of an env trial (:class:`~rlbam.envs.gaze.Trial`) from the EA, F and
    P it holds: the same answer (tested) at a few percent of the cost, for the 2,000 trials a run meets."""
    scene, goal = trial.scene, int(trial.goal)
    obj_a, env_a = scene.object_action, scene.environment_action
    if goal == obj_a:
        return "object"
    if goal == env_a:
        return "environment"
    ea, social, prox = trial.ea.tolist(), trial.social.tolist(), trial.proxemics.tolist()  # the same floats, read once
    # the present targets: (rounded EA, cue rank, distance, action, rounded F + P, rounded F + P + EAM)
    rows = []
    for p in scene.persons:
        a = p.slot - 1
        core = social[a] + prox[a]
        rows.append((round(ea[a], 9), profile.cue_priority(p.activity), p.distance, a, round(core, 9),
                     round(core + p.eam, 9)))
    if scene.object is not None:
        v = round(ea[obj_a], 9)
        rows.append((v, profile.cue_priority("passive"), scene.object.distance, obj_a, v, v))
    v = round(ea[env_a], 9)
    rows.append((v, profile.cue_priority("environment"), float("inf"), env_a, v, v))
    rows.sort(key=lambda r: (-r[0], r[1], r[2], r[3]))
    if len(rows) > 1 and rows[0][0] == rows[1][0]:
        a, b = rows[0], rows[1]
        if a[1] != b[1]:
            return "priority"
        return "distance" if a[2] != b[2] else "slot"
    if min((-r[4], r[3]) for r in rows)[1] == goal:
        return "ea"
    if min((-r[5], r[3]) for r in rows)[1] == goal:
        return "memory"
    return "orientation"


def factor_of_state(decided_by: str, expected: str) -> str:
    """:func:`factor_label` of a test state from its labels."""
    if expected in ("object", "environment"):
        return expected
    return "memory" if decided_by == "eam" else decided_by


def summarize(trials: Sequence[TrialLike], counts: Sequence[int] | None = None,
              profile: SaliencyProfile = PAPER, labels: Mapping[int, str] | None = None) -> dict[str, Any]:
    """The distribution of ``trials`` weighted by ``counts`` (episodes per trial; default one each).

    ``labels`` may give trial index -> factor label already known (saves the tie analysis).
    """
    weights = [1] * len(trials) if counts is None else [int(c) for c in counts]
    total = sum(weights)
    persons = dict.fromkeys(range(MAX_PERSONS + 1), 0)
    factors = dict.fromkeys(FACTORS, 0)
    frames: dict[tuple, int] = {}
    observations: dict[bytes, int] = {}
    for i, (trial, w) in enumerate(zip(trials, weights)):
        if w <= 0:
            continue
        scene = trial.scene
        n = len(scene.persons)
        persons[n] = persons.get(n, 0) + w
        label = labels[i] if labels is not None and i in labels else trial_factor(trial, profile)
        factors[label] = factors.get(label, 0) + w
        key = scene.content
        frames[key] = frames.get(key, 0) + w
        obs = trial.base_obs.tobytes()
        observations[obs] = observations.get(obs, 0) + w

    return _distribution(total, persons, factors, frames, observations)


def _distribution(total: int, persons: Mapping[Any, int], factors: Mapping[Any, int], frames: Mapping[Any, int],
                  observations: Mapping[Any, int]) -> dict[str, Any]:
    """The record's ``training.distribution`` from the episode counts (shares of ``total``)."""

    def share(table: Mapping[Any, int]) -> dict[str, float]:
        return {str(k): (v / total if total else 0.0) for k, v in table.items()}

    return {
        "episodes": total,
        "persons": share(persons),
        "factors": share(factors),
        "distinct_frames": len(frames),
        "distinct_observations": len(observations),
        "largest_frame_share": max(frames.values()) / total if total else 0.0,
        "largest_observation_share": max(observations.values()) / total if total else 0.0,
    }


class PoolFacts:
    """What :func:`summarize` reads of each trial of one pool (person count, deciding factor,
    frame and observation), found once and shared by every run that trains on the pool: a
    study trains up to 2 x 9 runs per pool in one process, each on most of its 2,000 trials."""

    def __init__(self, trials: Sequence[TrialLike], profile: SaliencyProfile) -> None:
        self.trials = tuple(trials)  # held, so that the ids below stay theirs
        self.profile = profile
        self.index = {id(t): i for i, t in enumerate(self.trials)}
        self.persons = [len(t.scene.persons) for t in self.trials]
        self._crowd = any(n > MAX_PERSONS for n in self.persons)  # summarize adds counts past 6 as met
        self.labels: list[str | None] = [None] * len(self.trials)  # found when first met
        frames: dict[tuple, int] = {}
        observations: dict[bytes, int] = {}
        self.frame = [frames.setdefault(t.scene.content, len(frames)) for t in self.trials]
        # the test states among the pool's scenes, found while the contents are at hand (kept, the
        # 2,000 contents would be some 10^4 long-lived objects more for every collection to walk)
        self._states = {name: [s.id for s in load_test_states(name=name) if s.scene.content in frames] for name in TEST_SETS}
        self.observation = [observations.setdefault(t.base_obs.tobytes(), len(observations)) for t in self.trials]

    def states_in(self, name: str) -> list[str]:
        """Ids of the states of test set ``name`` whose scene is one of the pool's (by content:
        :func:`rlbam.envs.gaze.states_in_pool`'s rule and answer, from the frames found once)."""
        if name not in self._states:
            raise ValueError(f"name: one of {', '.join(TEST_SETS)} (got {name!r})")
        return list(self._states[name])

    def summarize(self, pairs: Sequence[tuple[TrialLike, int]]) -> dict[str, Any] | None:
        """:func:`summarize` of the (trial, episodes) ``pairs`` (the same numbers, integer sums),
        or None when one of the trials is not of this pool."""
        rows = [self.index.get(id(t)) for t, _ in pairs]
        if self._crowd or any(r is None for r in rows):
            return None
        total = 0
        persons = dict.fromkeys(range(MAX_PERSONS + 1), 0)
        factors = dict.fromkeys(FACTORS, 0)
        frames: dict[int, int] = {}
        observations: dict[int, int] = {}
        for (trial, w), r in zip(pairs, cast(list[int], rows)):
            w = int(w)
            total += w
            if w <= 0:
                continue
            label = self.labels[r]
            if label is None:
                label = self.labels[r] = trial_factor(trial, self.profile)
            persons[self.persons[r]] += w
            factors[label] = factors.get(label, 0) + w
            frames[self.frame[r]] = frames.get(self.frame[r], 0) + w
            observations[self.observation[r]] = observations.get(self.observation[r], 0) + w

        return _distribution(total, persons, factors, frames, observations)


_POOL_FACTS: dict[tuple, PoolFacts] = {}
_POOL_FACTS_MAX = 64  # pools whose facts are kept (a worker trains up to 9 seeds' pools)


def _facts(pool: Sequence[TrialLike], profile: SaliencyProfile) -> PoolFacts:
    """The :class:`PoolFacts` of ``pool``, found once and kept for the next run on it."""
    key = (id(profile), *map(id, pool))
    facts = _POOL_FACTS.get(key)
    if facts is None or facts.profile is not profile:
        if len(_POOL_FACTS) >= _POOL_FACTS_MAX:
            _POOL_FACTS.pop(next(iter(_POOL_FACTS)))
        facts = _POOL_FACTS[key] = PoolFacts(pool, profile)
    return facts


def summarize_pool(pool: Sequence[TrialLike], pairs: Iterable[Sequence[Any]],
                   profile: SaliencyProfile = PAPER) -> dict[str, Any]:
    """:func:`summarize` of the (trial, episodes) ``pairs`` of a run that drew them from
    ``pool``, with the pool's :class:`PoolFacts` kept for the next run on it."""
    rows: list[tuple[TrialLike, int]] = [(t, n) for t, n in pairs]
    out = _facts(pool, profile).summarize(rows)
    if out is None:
        return summarize([t for t, _ in rows], [n for _, n in rows], profile)
    return out


def pool_states(pool: Sequence[Any], name: str, profile: SaliencyProfile = PAPER) -> list[str]:
    """:func:`rlbam.envs.gaze.states_in_pool` of ``pool`` (the same ids, tested) from the pool's
    :class:`PoolFacts`, whose frames a run's record finds anyway: a run's record asks for its
    pool's stress states, and the 2,000 scenes' contents cost 8 ms each time."""
    return _facts(pool, profile).states_in(name)


def of_states(states: Iterable[Any], profile: SaliencyProfile = PAPER) -> dict[str, Any]:
    """The same summary of test states (each once), from their labels."""
    from rlbam.world.observation import encode_scene
    from rlbam.world.scene import TARGETS

    class _T:
        def __init__(self, s: Any) -> None:
            self.scene, self.goal = s.scene, TARGETS.index(s.expected)
            self.base_obs = encode_scene(s.scene, profile)

    rows = list(states)
    labels = {i: factor_of_state(s.decided_by, s.expected) for i, s in enumerate(rows)}
    return summarize([_T(s) for s in rows], profile=profile, labels=labels)


__all__ = ["FACTORS", "PoolFacts", "factor_label", "factor_of_state", "of_states", "pool_states", "summarize",
           "summarize_pool", "trial_factor"]
