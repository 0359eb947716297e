"""The training scenes of a run: which simulator frames a learner trains on (docs/design.md#training-scenes).

Two named pools:

* ``stratified`` (the default): frames stratified by person count at the test set's shares
  (:data:`PERSON_SHARES`, derived from the paper's Table VI as the test set's are), every
  frame's content distinct, the one empty room without an object at :data:`EMPTY_ROOM_SHARE`,
  plus scenes where a hard rule decides (:mod:`rlbam.world.hard_scenes`) at :data:`HARD_SHARES`.
* ``pool-2000``: the earlier pool, ``sample_frames(2000)`` (scenarios drawn uniformly), kept
  for comparison.

Neither holds a state of the test set, of the stress set (but the empty room, which is in
every pool, see docs/design.md#study-protocols) or of the K further draws
(:mod:`rlbam.world.data.draws`): :class:`HeldOutIndex` compares scene content *and* observations
with a tolerance (:data:`TOLERANCE`), so a state moved by 1e-9 m is still caught.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from rlbam.files.checks import check_number
from rlbam.world.observation import encode_scene
from rlbam.world.saliency import PAPER, SaliencyProfile
from rlbam.world.scene import ACTIVITIES, MAX_PERSONS, Scene

SCENE_POOLS: tuple[str, ...] = ("stratified", "pool-2000")
#: Study protocols whose training scenes may hold no held-out state (checked when a run's env
#: is made; rlbam.learning.train_config.PROTOCOLS).
HELD_OUT_PROTOCOLS: tuple[str, ...] = ("held-out", "held-out-2000")
DEFAULT_POOL = "stratified"
#: The person-count shares of training frames: those of the 51 test states (7 / 11 / 16 / 11
#: of 45 for 0-3 persons, Table VI's 15 / 25 / 35 / 25 %, and 2 of 51 each for 4, 5, 6, the
#: counts the paper's simulation spans; rlbam.world.data.draw.PERSON_COUNTS).
PERSON_SHARES: dict[int, float] = {0: 7 / 51, 1: 11 / 51, 2: 16 / 51, 3: 11 / 51, 4: 2 / 51, 5: 2 / 51, 6: 2 / 51}
#: Shares of hard-rule scenes in the stratified pool (docs/design.md#training-scenes): 4 % each,
#: 20 % in all, so that each rule is met about 400 times in 10,000 episodes while four fifths
#: of training stay natural simulator frames at the test set's person counts.
HARD_SHARES: dict[str, float] = {"priority": 0.04, "memory": 0.04, "orientation": 0.04, "distance": 0.04, "object": 0.04}
#: The single empty room without an object: this share of the pool (under 1 %, and enough that
#: scanning an empty room is learnt: 50 episodes of 10,000).
EMPTY_ROOM_SHARE = 0.005
#: Two scenes closer than this in every number of their content (metres, degrees, EAM) or of
#: their observation count as the same state.
TOLERANCE = 1e-6
_STRATIFIED_SALT = 0x57A71F


def check_pool(name: Any) -> str:
    if name not in SCENE_POOLS:
        raise ValueError(f"scene_pool: must be one of {', '.join(SCENE_POOLS)} (got {name!r})")
    return str(name)


def check_hard_shares(shares: Any) -> dict[str, float]:
    """The hard-rule shares as a dict (None: the defaults); each 0..1, their sum at most 0.9."""
    from rlbam.world.hard_scenes import HARD_RULES

    if shares is None:
        return dict(HARD_SHARES)
    if not isinstance(shares, Mapping):
        raise ValueError(f"hard_scenes: must be a table of shares per rule ({', '.join(HARD_RULES)}) (got {shares!r})")
    out = {}
    for rule, share in shares.items():
        if rule not in HARD_RULES:
            raise ValueError(f"hard_scenes.{rule}: unknown rule; expected one of {', '.join(HARD_RULES)}")
        out[rule] = float(check_number(f"hard_scenes.{rule}", share, 0.0, 1.0))
    if sum(out.values()) > 0.9:
        raise ValueError(f"hard_scenes: the shares add up to {sum(out.values()):.3g}; at most 0.9 "
                         "(the rest are simulator frames)")
    return {rule: out.get(rule, 0.0) for rule in HARD_RULES}


def _apportion(total: int, shares: Mapping[Any, float]) -> dict[Any, int]:
    """``total`` split by ``shares`` (largest remainder; ties to the earlier key)."""
    weight = sum(shares.values())
    raw = {k: total * v / weight for k, v in shares.items()} if weight else {k: 0.0 for k in shares}
    out = {k: int(np.floor(v)) for k, v in raw.items()}
    left = total - sum(out.values())
    for k in sorted(raw, key=lambda k: -(raw[k] - out[k]))[:left]:
        out[k] += 1
    return out


def stratified_scenes(n: int, seed: int, profile: SaliencyProfile = PAPER,
                      hard: Mapping[str, float] | None = None) -> list[Scene]:
    """The ``stratified`` pool's ``n`` scenes for pool seed ``seed`` (shuffled, deterministic).

    Hard-rule scenes take ``round(n * share)`` each; the rest are simulator frames at the
    person-count shares, the objectless empty room among the nobody frames at
    :data:`EMPTY_ROOM_SHARE` of ``n``. A scene that matches a held-out state is replaced.
    """
    from rlbam.world.hard_scenes import hard_scenes
    from rlbam.world.simulator import sample_frames_by_persons

    shares = check_hard_shares(hard)
    hard_counts = {rule: int(round(n * share)) for rule, share in shares.items()}
    natural = n - sum(hard_counts.values())
    counts = _apportion(natural, PERSON_SHARES)
    empty = min(counts[0], max(1, int(np.floor(EMPTY_ROOM_SHARE * n)))) if natural else 0
    counts[0] -= empty
    index = held_out_index(profile)
    scenes: list[Scene] = []
    want = dict(counts)
    for part in range(8):  # replace the (rare) frames that match a held-out state
        frames = sample_frames_by_persons(want, seed=seed, profile=profile, part=part)
        scenes.extend(s for s, bad in zip(frames, index.matches(frames)) if not bad)
        want = _apportion_missing(counts, scenes)
        if not any(want.values()):
            break
    rules = [s for _, s in hard_scenes(hard_counts, seed, PERSON_SHARES, profile)]
    rules = [s for s, bad in zip(rules, index.matches(rules)) if not bad]
    scenes.extend(Scene() for _ in range(empty))
    scenes.extend(rules)
    order = np.random.default_rng([seed, _STRATIFIED_SALT]).permutation(len(scenes))
    return [scenes[int(i)] for i in order]


def _apportion_missing(counts: Mapping[int, int], have: Sequence[Scene]) -> dict[int, int]:
    got: dict[int, int] = {}
    for s in have:
        got[len(s.persons)] = got.get(len(s.persons), 0) + 1
    return {c: max(0, n - got.get(c, 0)) for c, n in counts.items()}


def pool_scenes(name: str, n: int, seed: int, profile: SaliencyProfile = PAPER,
                hard: Mapping[str, float] | None = None) -> list[Scene]:
    """The scenes of pool ``name`` (:data:`SCENE_POOLS`) of ``n`` frames for pool seed ``seed``."""
    name = check_pool(name)
    if name == "pool-2000":
        from rlbam.world.simulator import sample_frames

        return sample_frames(n, seed=seed, profile=profile)
    return stratified_scenes(n, seed, profile, hard)


# ------------------------------------------------------------------------------- held-out states


def content_vector(scene: Scene) -> np.ndarray:
    """A scene's content as numbers: per slot 1..6 present, activity, x, y, theta, EAM; then
    the object's presence, x and y (what :attr:`Scene.content` holds, comparable with a tolerance)."""
    out = np.zeros(MAX_PERSONS * 6 + 3)
    for p in scene.persons:
        if p.slot <= MAX_PERSONS:
            out[(p.slot - 1) * 6:p.slot * 6] = (1.0, ACTIVITIES.index(p.activity) + 1.0, p.x, p.y, p.theta_deg, p.eam)
    if scene.object is not None:
        out[-3:] = (1.0, scene.object.x, scene.object.y)
    return out


class _Near:
    """Points within a Chebyshev distance of any of a fixed set: a sort on one weighted sum
    finds the few candidates (every point within ``tol`` lies within ``tol * sum(w)`` on it),
    then they are compared value by value."""

    def __init__(self, points: np.ndarray) -> None:
        self.w = np.linspace(1.0, 2.0, points.shape[1])
        proj = points @ self.w
        self.order = np.argsort(proj, kind="stable")
        self.proj = proj[self.order]
        self.points = points[self.order]

    def query(self, points: np.ndarray, tol: float) -> list[list[int]]:
        proj = points @ self.w
        radius = tol * float(self.w.sum()) * (1 + 1e-9) + 1e-12
        lo = np.searchsorted(self.proj, proj - radius, side="left")
        hi = np.searchsorted(self.proj, proj + radius, side="right")
        out: list[list[int]] = [[] for _ in range(len(points))]
        for i in np.flatnonzero(hi > lo):
            cand = self.points[lo[i]:hi[i]]
            near = np.max(np.abs(cand - points[i]), axis=1) <= tol
            out[int(i)] = [int(self.order[lo[i] + j]) for j in np.flatnonzero(near)]
        return out


class HeldOutIndex:
    """Scenes that training may never show, searchable by content and by observation.

    A scene matches when every number of its :func:`content_vector` lies within ``tolerance``
    of a held-out scene's, or every value of its observation (:func:`rlbam.world.observation.encode_scene`)
    does: the second catches a state the learner cannot tell apart from a held-out one.
    """

    def __init__(self, named: Iterable[tuple[str, Scene]], profile: SaliencyProfile = PAPER,
                 tolerance: float = TOLERANCE) -> None:
        self.names: list[str] = []
        scenes: list[Scene] = []
        for name, scene in named:
            self.names.append(name)
            scenes.append(scene)
        self.profile, self.tolerance = profile, tolerance
        self._content = _Near(np.array([content_vector(s) for s in scenes]))
        self._obs = _Near(np.array([encode_scene(s, profile) for s in scenes], dtype=np.float64))

    def _hits(self, scenes: Sequence[Scene]) -> list[set[int]]:
        if not scenes:
            return []
        out: list[set[int]] = [set() for _ in scenes]
        content = np.array([content_vector(s) for s in scenes])
        obs = np.array([encode_scene(s, self.profile) for s in scenes], dtype=np.float64)
        for tree, points in ((self._content, content), (self._obs, obs)):
            for i, found in enumerate(tree.query(points, self.tolerance)):
                out[i].update(found)
        return out

    def matches(self, scenes: Sequence[Scene]) -> list[bool]:
        """For each scene: does it match any held-out scene?"""
        return [bool(h) for h in self._hits(scenes)]

    def matched_names(self, scenes: Sequence[Scene]) -> list[str]:
        """The held-out scenes (by name) that some of ``scenes`` match, in index order."""
        hit: set[int] = set().union(*self._hits(scenes)) if scenes else set()
        return [self.names[i] for i in sorted(hit)]


def held_out_named(include_stress: bool = True) -> list[tuple[str, Scene]]:
    """Every state no training scene may be: the test set's, the K draws' and (but the empty
    room, which every pool holds) the stress set's, as ``(set:id, scene)``."""
    from rlbam.world.data import load_test_states
    from rlbam.world.data.draws import load_draws

    out = [(f"test:{s.id}", s.scene) for s in load_test_states(name="test")]
    out += [(f"draws:{s.id}", s.scene) for draw in load_draws() for s in draw]
    if include_stress:
        out += [(f"stress:{s.id}", s.scene) for s in load_test_states(name="stress") if s.scene.persons or s.scene.object]
    return out


@functools.lru_cache(maxsize=8)
def _index_for(profile_json: str) -> HeldOutIndex:
    from rlbam.world.saliency import profile_from_dict
    import json

    return HeldOutIndex(held_out_named(), profile_from_dict(json.loads(profile_json)))


def held_out_index(profile: SaliencyProfile = PAPER) -> HeldOutIndex:
    """The :class:`HeldOutIndex` of :func:`held_out_named` under ``profile`` (built once per profile)."""
    import json

    return _index_for(json.dumps(profile.to_dict(), sort_keys=True))


def check_held_out_scenes(scenes: Sequence[Scene], profile: SaliencyProfile = PAPER) -> None:
    """Raise when a training scene matches a test state, a K-draw state or a stress state
    (but the empty room): by content or observation within :data:`TOLERANCE`."""
    found = held_out_index(profile).matched_names(scenes)
    if found:
        shown = ", ".join(found[:5]) + (f" and {len(found) - 5} more" if len(found) > 5 else "")
        raise ValueError(f"held-out protocol: the training scenes hold held-out state(s) {shown} "
                         f"(same content or observation within {TOLERANCE:g}); no held-out state may be a training scene")


# ------------------------------------------------------------------------------- a run's scenes


def run_env_settings(config: Any) -> dict[str, Any]:
    """The env keyword arguments of a run's training scenes (its ``scene_pool`` and ``hard_scenes``)."""
    return {"scene_pool": config.scene_pool, "hard_scenes": config.hard_scenes}


_CHECKED: set[str] = set()
#: Scene lists found clean, by the ids of their (frozen) scenes and the profile: every learner's
#: env of one pool holds the same scene objects (the process's pool cache), so a worker's VQL and
#: MOL runs do not check again the pools its DQL runs checked. The scenes are held, so that the
#: ids stay theirs.
_CLEAN: dict[tuple[Any, ...], list[Scene]] = {}
_CLEAN_KEPT = 64


def check_run_scenes(config: Any, env: Any) -> None:
    """Under a held-out protocol, raise when the run's training scenes hold a held-out state.

    A simulator pool is a function of its settings, so each is checked once per process (and
    the same scenes once, whichever learner's env holds them).
    """
    import json

    if config.protocol not in HELD_OUT_PROTOCOLS:
        return
    key = None
    if config.scenes == "sim":
        key = json.dumps([config.method, config.pool_seed, config.scene_pool, config.hard_scenes, config.env,
                          getattr(config.agent, "max_persons", None)], sort_keys=True, default=str)
        if key in _CHECKED:
            return
    scenes = [t.scene for t in env.trials if all(p.slot <= MAX_PERSONS for p in t.scene.persons)]
    same = (json.dumps(env.profile.to_dict(), sort_keys=True), *map(id, scenes))
    if same not in _CLEAN:
        check_held_out_scenes(scenes, env.profile)
        if len(_CLEAN) >= _CLEAN_KEPT:
            del _CLEAN[next(iter(_CLEAN))]  # the oldest
        _CLEAN[same] = scenes
    if key is not None:
        _CHECKED.add(key)


def training_distribution(config: Any, env: Any, trained: Iterable[Sequence[Any]]) -> dict[str, Any]:
    """The run record's training distribution: :func:`rlbam.world.training_distribution.summarize` of
    the (trial, episodes) pairs a run trained on, with the pool it drew them from."""
    from rlbam.world.training_distribution import summarize_pool

    out = summarize_pool(env.trials, trained, env.profile)  # the pool's per-trial facts kept for its next run
    return {"scene_pool": config.scene_pool if config.scenes in ("sim", "mix") else config.scenes,
            "hard_scenes": config.hard_scenes, "pool_frames": len(env.trials), **out}


__all__ = [
    "check_run_scenes",
    "run_env_settings",
    "training_distribution",
    "DEFAULT_POOL",
    "EMPTY_ROOM_SHARE",
    "HARD_SHARES",
    "HELD_OUT_PROTOCOLS",
    "HeldOutIndex",
    "PERSON_SHARES",
    "SCENE_POOLS",
    "TOLERANCE",
    "check_hard_shares",
    "check_held_out_scenes",
    "check_pool",
    "content_vector",
    "held_out_index",
    "held_out_named",
    "pool_scenes",
    "stratified_scenes",
]
