"""The gaze trial as Gymnasium environments: ``rlbam/Gaze-v0`` and ``rlbam/GazeMO-v0`` (docs/design.md#the-trial-and-its-reward).

One episode is one trial: a scene held fixed and the robot's gaze at a random initial target.
Each step the agent picks one of eight gaze targets (keeping the current one is a choice too).
The episode terminates with success when the chosen target is the elicited-attention ground
truth and is truncated after ``t_max`` steps (a failure that learners bootstrap through).

Scalar reward: ``r = (EA(a) - EA(goal)) / ea_scale - mis_gaze_penalty * [a != goal]``, 0 on
success and negative otherwise. The multi-objective variant returns the six objectives of docs/design.md#mols-objectives
as a vector in [-1, 0]^6 and declares ``reward_space`` (MO-Gymnasium's convention).

Scenes come from the 51 test states (``"test"``; the hand-built ``"stress"`` set), simulator
frames (``"sim"``, the default and what the ``held-out`` protocol trains on), a mix of test
states and simulator frames (``"mix"``, the ``seen`` protocol: ask for it by name), fresh frames never used in training
(``"heldout"``, for generalisation), the train part of a lab's own scene file (``"file"`` with
``scene_file``, see :mod:`rlbam.world.user_scenes`), or scenes you give (docs/design.md#study-protocols). A :class:`~rlbam.world.perception.PerceptionNoise` turns the
true scene into what the robot perceives; reward and goal always come from the true scene.

The registered ``rlbam/Gaze-v0`` and ``rlbam/GazeMO-v0`` follow the default protocol with no
arguments: simulator scenes only, with every frame equal to a state of the ``test`` or
``stress`` set dropped (``held_out_from``), and a pool seeded by ``reset(seed=...)``
(docs/design.md#gymnasium-env-defaults).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlbam.files.checks import check_int, check_number
from rlbam.world.data import TEST_SETS, load_test_states
from rlbam.world.observation import GAZE_OFFSET, OBS_DIM, encode_scene
from rlbam.world.perception import PerceptionNoise
from rlbam.world.saliency import PAPER, PROFILES, SaliencyProfile, best, get_profile, saliencies
from rlbam.world.scene import MAX_PERSONS, Scene, target_index, targets, wrap_deg_mod

SOURCES = ("test", "stress", "sim", "mix", "heldout", "file")  # "file": a lab's scene file (rlbam.world.user_scenes)
OBJECTIVES: tuple[str, ...] = (
    "task_success",
    "proximity",
    "gaze_alignment",
    "social_appropriateness",
    "movement_smoothness",
    "energy_efficiency",
)
N_OBJECTIVES = len(OBJECTIVES)
TRAIN_SIM_SEED = 0
# what the registered envs are built with when the caller gives nothing (rlbam/__init__.py):
# the default protocol's training scenes, held out from both evaluation sets
REGISTERED_DEFAULTS: dict[str, Any] = {"scenes": "sim", "sim_seed": None, "held_out_from": tuple(TEST_SETS)}
HELDOUT_SIM_SEED = 1_000_003  # far from any training seed: the held-out set is never trained on


@dataclass(frozen=True)
class Trial:
    """A scene with everything a step needs, computed once (the scene is fixed per trial)."""

    scene: Scene
    goal: int
    ea: np.ndarray  # (8,) EA of each action's target; 0 for an empty slot
    azimuth: np.ndarray  # (8,) direction of each target in degrees; empty slot / environment: 0
    proxemics: np.ndarray  # (8,) P(d) of each target; object from its own distance
    social: np.ndarray  # (8,) F of each target; NaN for an empty slot
    base_obs: np.ndarray  # the observation without the gaze one-hot
    source: str = "given"  # "test" / "stress" (a state of that set), "sim", "heldout" or "given"

    @classmethod
    def of(cls, scene: Scene, profile: SaliencyProfile = PAPER, source: str = "given",
           encode: Callable[[Scene, SaliencyProfile], np.ndarray] = encode_scene) -> Trial:
        """The trial of a scene; ``encode`` makes its base observation (the crowd env's tokens,
        docs/design.md#crowds-beyond-six). A crowd scene of N slots has N + 2 actions."""
        sal = saliencies(scene, profile)  # one pass: the goal, EA, P and F all come from it
        n_actions, obj, env = len(sal), scene.object_action, scene.environment_action  # 8, 6, 7: the paper's
        azimuth = np.zeros(n_actions)
        prox = np.zeros(n_actions)
        social = np.full(n_actions, np.nan)
        for p in scene.persons:
            s = sal[p.slot - 1]
            azimuth[s.action], prox[s.action], social[s.action] = p.azimuth_deg, s.p, s.f
        if scene.object is not None:
            azimuth[obj] = scene.object.azimuth_deg
            prox[obj] = profile.proxemics_value(scene.object.distance)
        social[obj] = 0.0 if scene.object is not None else np.nan
        social[env] = 0.0
        return cls(
            scene=scene,
            goal=best(sal, profile).action,
            ea=np.array([s.ea for s in sal], dtype=np.float64),
            azimuth=azimuth,
            proxemics=prox,
            social=social,
            base_obs=encode(scene, profile),
            source=source,
        )


def _pool(source: str, sim_frames: int, sim_seed: int, profile: SaliencyProfile, scene_pool: str = "pool-2000",
          hard: tuple[tuple[str, float], ...] = ()) -> tuple[Trial, ...]:
    """The trials of a named source. Building 2,000 simulator trials takes a fraction of a second,
    and training, evaluation and the study build the same pools over and over: those of a
    registered profile are kept (trials are never modified; every env copies what it changes).
    ``scene_pool`` and ``hard`` (the hard-rule shares) shape the training frames of ``"sim"``
    and ``"mix"`` (docs/design.md#training-scenes); held-out scenes stay ``sample_frames``'."""
    if PROFILES.get(profile.name) is profile:
        return _cached_pool(source, sim_frames, sim_seed, profile.name, scene_pool, hard)
    return _build_pool(source, sim_frames, sim_seed, profile, scene_pool, hard)


@lru_cache(maxsize=64)  # a worker trains up to 9 seeds in lockstep, each with its own pool
def _cached_pool(source: str, sim_frames: int, sim_seed: int, profile_name: str, scene_pool: str = "pool-2000",
                 hard: tuple[tuple[str, float], ...] = ()) -> tuple[Trial, ...]:
    return _build_pool(source, sim_frames, sim_seed, PROFILES[profile_name], scene_pool, hard)


def _build_pool(source: str, sim_frames: int, sim_seed: int, profile: SaliencyProfile, scene_pool: str = "pool-2000",
                hard: tuple[tuple[str, float], ...] = ()) -> tuple[Trial, ...]:
    if source in TEST_SETS:
        return tuple(Trial.of(s.scene, profile, source) for s in load_test_states(name=source))
    from rlbam.envs import pool_cache  # a study's processes share their simulator pools on disk

    key = pool_cache.pool_key(source, sim_frames, sim_seed, profile.to_dict(), scene_pool, hard)
    return pool_cache.cached(key, lambda: _simulate_pool(source, sim_frames, sim_seed, profile, scene_pool, hard), Trial)


def _simulate_pool(source: str, sim_frames: int, sim_seed: int, profile: SaliencyProfile, scene_pool: str,
                   hard: tuple[tuple[str, float], ...]) -> tuple[Trial, ...]:
    from rlbam.world.simulator import sample_frames

    seed = HELDOUT_SIM_SEED + sim_seed if source == "heldout" else sim_seed
    if source != "heldout" and scene_pool != "pool-2000":
        from rlbam.world.training_scenes import pool_scenes

        frames = pool_scenes(scene_pool, sim_frames, seed, profile, dict(hard))
        return tuple(Trial.of(f, profile, source) for f in frames)
    frames = sample_frames(sim_frames, seed=seed, profile=profile)
    if source == "heldout":  # generalisation is scored on scenes with somebody in them
        frames = [f for f in frames if f.persons]
    return tuple(Trial.of(f, profile, source) for f in frames)


def states_in_pool(trials: Sequence[Trial], name: str = "test") -> list[str]:
    """Ids of the states of test set ``name`` whose scene is also one of ``trials``
    (same persons and object; time and gaze aside: docs/design.md#study-protocols)."""
    pool = {t.scene.content for t in trials}
    return [s.id for s in load_test_states(name=name) if s.scene.content in pool]


def check_held_out(trials: Sequence[Trial]) -> None:
    """Raise when a training pool holds a state of the default test set (the held-out protocol)."""
    found = states_in_pool(trials, "test")
    if found:
        raise ValueError(f"held-out protocol: the training pool holds test state(s) {', '.join(found)}; "
                         "no test state may be a training scene")


def drop_states(trials: Sequence[Trial], names: Sequence[str]) -> list[Trial]:
    """``trials`` without those whose scene equals a state of the test sets ``names`` (by
    content, the rule of :func:`states_in_pool`)."""
    if not names:
        return list(trials)
    held = {s.scene.content for name in names for s in load_test_states(name=name)}
    return [t for t in trials if t.scene.content not in held]


def _angle_between(a: float, b: float) -> float:
    return abs(wrap_deg_mod(a - b))


class GazeEnv(gym.Env[np.ndarray, np.int64]):
    """Choose where to look; success when the gaze lands on the elicited-attention target.

    Args:
        scenes: ``"test"``, ``"stress"``, ``"sim"``, ``"mix"``, ``"heldout"``, a
            :class:`Scene`, or a sequence of scenes.
        mix_fraction: share of test states among the scenes of ``"mix"``.
        sim_frames: how many simulator frames the ``"sim"``/``"mix"``/``"heldout"`` pools hold.
        sim_seed: seed of the simulator pool (the held-out pool has its own). ``None`` (the
            default): the pool follows ``reset(seed=...)`` (seed 0 until a seeded reset), so
            each seeded env, e.g. each of a vector env's, trains on its own pool.
        held_out_from: names of test sets (``"test"``, ``"stress"``) whose states are dropped
            from the simulator pool; the registered envs drop both. Test states asked for by
            name (``"test"``, ``"mix"``) or given as scenes are never dropped.
        noise: a :class:`PerceptionNoise` (or its dict); none by default.
        t_max: steps before truncation (paper: 50).
        mis_gaze_penalty, ea_scale: the reward's constants (docs/design.md#the-trial-and-its-reward).
        profile: the saliency profile (name, object or its ``to_dict()`` data).
        scene_pool: the simulator frames of ``"sim"`` and ``"mix"``: ``"stratified"`` (the
            default: person counts at the test set's shares, distinct frames, hard-rule scenes)
            or ``"pool-2000"`` (the earlier ``sample_frames`` pool); docs/design.md#training-scenes.
        hard_scenes: with ``"stratified"``: the share of each hard-rule scene (default
            :data:`rlbam.world.training_scenes.HARD_SHARES`).
        scene_file: with ``scenes="file"``: the recorded scene file
            (:func:`rlbam.world.user_scenes.scene_file_spec`); the env draws from its train part.
    Reset options: ``scene`` (a Scene), ``index`` (into the pool, cycled), ``gaze`` (initial
    gaze, index or name). Without them the scene is drawn at random and the gaze uniformly.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenes: str | Scene | Sequence[Scene] = "sim",
        *,
        mix_fraction: float = 0.5,
        sim_frames: int = 2000,
        sim_seed: int | None = None,
        held_out_from: Sequence[str] = (),
        noise: PerceptionNoise | dict[str, float] | None = None,
        t_max: int = 50,
        mis_gaze_penalty: float = 3.0,
        ea_scale: float = 100.0,
        profile: str | SaliencyProfile | dict[str, Any] = "paper",
        scene_file: dict[str, Any] | None = None,
        scene_pool: str = "stratified",
        hard_scenes: dict[str, float] | None = None,
    ) -> None:
        super().__init__()
        from rlbam.world.training_scenes import check_hard_shares, check_pool

        self.scene_pool = check_pool(scene_pool)
        self.hard_scenes = check_hard_shares(hard_scenes)
        check_number("mix_fraction", mix_fraction, 0.0, 1.0)
        check_int("t_max", t_max, 1)
        check_number("ea_scale", ea_scale, 0.0, lo_open=True, finite=True)
        check_number("mis_gaze_penalty", mis_gaze_penalty, 0.0, finite=True)
        self.profile = get_profile(profile)
        self.noise = PerceptionNoise.from_dict(noise) if isinstance(noise, dict) else (noise or PerceptionNoise())
        self.t_max = t_max
        self.mis_gaze_penalty = float(mis_gaze_penalty)
        self.ea_scale = float(ea_scale)
        self.mix_fraction = mix_fraction
        self.source = scenes if isinstance(scenes, str) else "given"
        self.held_out_from = tuple(held_out_from)
        unknown = [n for n in self.held_out_from if n not in TEST_SETS]
        if unknown:
            raise ValueError(f"held_out_from: unknown test set(s) {', '.join(map(repr, unknown))}; "
                             f"expected names among {', '.join(TEST_SETS)}")
        # None: the pool follows reset(seed=...); until then the training pool's seed 0
        self._pool_follows_reset = sim_seed is None
        sim_seed = TRAIN_SIM_SEED if sim_seed is None else sim_seed
        self._sim_frames, self.sim_seed = sim_frames, sim_seed
        if (scenes == "file") != (scene_file is not None):
            raise ValueError("scene_file: give it with scenes='file', and only then")
        if scene_file is not None:
            from rlbam.world.user_scenes import check_file_held_out, load_part

            check_file_held_out(scene_file, self.profile)  # no test-part scene, or its near twin, is trained on
            scenes = load_part(scene_file, "train")
        self._test, self._sim = self.trial_pools(scenes, sim_frames, sim_seed)
        #: the gaze targets in action order: persons by slot, the object, the environment (last)
        self.targets: tuple[str, ...] = targets(self.person_slots())
        self.n_actions = len(self.targets)
        self._flags = tuple(self.gaze_flag(a) for a in range(self.n_actions))  # step reads them every step
        size = self.observation_size()
        self.observation_space = spaces.Box(0.0, 1.0, shape=(size,), dtype=np.float32)
        self.action_space = spaces.Discrete(self.n_actions)
        self._trial: Trial | None = None
        self._obs = np.zeros(size, dtype=np.float32)
        self._gaze = self.n_actions - 1  # the environment
        self._steps = 0

    # -- the hooks a subclass overrides (CrowdGazeEnv: N slots, tokens) ---------------------
    def person_slots(self) -> int:
        """The person slots of every scene: the paper's six (the actions are these, the object and the environment)."""
        return MAX_PERSONS

    def observation_size(self) -> int:
        """Length of an observation (the 131 values of docs/design.md#observation)."""
        return OBS_DIM

    def encode(self, scene: Scene) -> np.ndarray:
        """The observation of ``scene`` without its gaze flag (a perceived scene's, under noise)."""
        return encode_scene(scene, self.profile)

    def make_trial(self, scene: Scene, source: str = "given") -> Trial:
        """The trial of a scene given to the env (a reset's ``scene`` option, a given sequence)."""
        return Trial.of(scene, self.profile, source)

    def gaze_flag(self, action: int) -> int:
        """Index of the observation's value that says the gaze is on ``action`` (1.0 there, 0.0
        at every other action's flag)."""
        return GAZE_OFFSET + action

    def draw_trial(self) -> Trial:
        """The trial of a reset without options: from the test pool with probability
        ``mix_fraction`` (when both pools hold some), else from the simulated one."""
        return self.draw_between(self._test, self._sim)

    def reward(self, trial: Trial, previous: int, action: int) -> Any:
        """The reward of gazing at ``action`` from ``previous`` in ``trial``
        (docs/design.md#the-trial-and-its-reward); a step's, and the episode runner's."""
        return float(scalar_reward(trial, action, self.ea_scale, self.mis_gaze_penalty))

    # -- scene pools ----------------------------------------------------------------------
    def trial_pools(self, scenes: Any, sim_frames: int, sim_seed: int) -> tuple[list[Trial], list[Trial]]:
        """The (test, simulated) trial pools of ``scenes``, built once at construction: the hook a
        subclass overrides to build or re-encode its trials (crowds, cross-profile scoring)."""
        if isinstance(scenes, Scene):
            return [self.make_trial(scenes)], []
        if isinstance(scenes, str):
            if scenes not in SOURCES:
                raise ValueError(f"scenes: unknown source {scenes!r}; expected one of {', '.join(SOURCES)}")
            test: list[Trial] = []
            sim: list[Trial] = []
            if scenes in ("test", "stress", "mix"):
                test = list(_pool("stress" if scenes == "stress" else "test", 0, 0, self.profile))
            if scenes in ("sim", "mix", "heldout"):
                sim = self._sim_pool(scenes, sim_frames, sim_seed)
            return test, sim
        scenes = list(scenes)
        if not scenes or not all(isinstance(s, Scene) for s in scenes):
            raise ValueError("scenes: a given sequence must hold at least one Scene, and only scenes")
        source = "file" if self.source == "file" else "given"
        return [self.make_trial(s, source) for s in scenes], []

    def _sim_pool(self, scenes: str, sim_frames: int, sim_seed: int) -> list[Trial]:
        check_int("sim_frames", sim_frames, 1)
        check_int("sim_seed", sim_seed, 0)
        trials = _pool("heldout" if scenes == "heldout" else "sim", sim_frames, sim_seed, self.profile,
                       self.scene_pool, tuple(sorted(self.hard_scenes.items())))
        return drop_states(trials, self.held_out_from)

    def _reseed_pool(self, seed: int) -> None:
        """Rebuild the simulator pool from a reset's seed (``sim_seed=None``); the pools are
        cached per seed, so reseeding with a seed seen before costs nothing."""
        if seed == self.sim_seed or self.source not in ("sim", "mix", "heldout"):
            return
        self.sim_seed = seed
        self._sim = self._sim_pool(self.source, self._sim_frames, seed)

    @property
    def trials(self) -> list[Trial]:
        """Every trial the env can draw, test states first."""
        return self._test + self._sim

    @property
    def test_trials(self) -> list[Trial]:
        """The trials of test states (or given scenes): the first part of :attr:`trials`."""
        return self._test

    @property
    def sim_trials(self) -> list[Trial]:
        """The simulated trials (for a crowd env's ``"sim"``, the crowd pool): the rest of :attr:`trials`."""
        return self._sim

    def draw_between(self, first: list[Trial], second: list[Trial]) -> Trial:
        """A trial of ``first`` with probability ``mix_fraction`` (when both pools hold some), else
        of ``second``; then uniformly within the pool."""
        if first and second:
            pool = first if self.np_random.random() < self.mix_fraction else second
        else:
            pool = first or second
        return pool[int(self.np_random.integers(len(pool)))]

    # -- the Env API ----------------------------------------------------------------------
    @property
    def goal(self) -> int:
        """Action index of the current trial's ground-truth target."""
        if self._trial is None:
            raise RuntimeError("call reset() first")
        return self._trial.goal

    @property
    def trial(self) -> Trial:
        if self._trial is None:
            raise RuntimeError("call reset() first")
        return self._trial

    @property
    def gaze(self) -> int:
        return self._gaze

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        trial = self._start(seed, options or {})
        base = trial.base_obs
        if not self._noise_free():
            base = self.encode(self.noise.perceive(trial.scene, self.np_random))
        self._obs = base.copy()
        self._obs[self._flags[self._gaze]] = 1.0
        return self._obs.copy(), {"gaze": self.targets[self._gaze], "source": trial.source}

    def begin_trial(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Trial | None:
        """``reset(seed=seed, options=options)``'s draws and state without building the observation
        or the info dict, for a batched env that steps the trial itself (:class:`rlbam.envs.batch.GazeBatch`)
        and for the compiled walks (which read the trial and :attr:`gaze`): the drawn trial (its
        ``base_obs`` is the scene the robot sees), or ``None`` when perception noise makes the
        observation a draw too (then call :meth:`reset`; nothing was drawn)."""
        if not self._noise_free():
            return None
        return self._start(seed, options or {})

    def _start(self, seed: int | None, options: dict[str, Any]) -> Trial:
        """The draws of a reset: the trial and the initial gaze, set as the env's state."""
        super().reset(seed=seed)
        if seed is not None and self._pool_follows_reset:
            self._reseed_pool(int(seed))
        if "scene" in options:
            trial = self.make_trial(options["scene"])
        elif "index" in options:  # into test + sim, without building that list every reset
            test, sim = self._test, self._sim
            k = int(options["index"]) % (len(test) + len(sim))
            trial = test[k] if k < len(test) else sim[k - len(test)]
        else:
            trial = self.draw_trial()
        gaze = options.get("gaze")
        n = self.n_actions
        if gaze is None:  # uniform over every action
            self._gaze = int(self.np_random.integers(n))
        else:
            self._gaze = target_index(gaze, self.person_slots()) if isinstance(gaze, str) else int(gaze)
            if not 0 <= self._gaze < n:
                raise ValueError(f"options.gaze: must be 0..{n - 1} or a target name (got {gaze!r})")
        self._trial = trial
        self._steps = 0
        return trial

    def _noise_free(self) -> bool:
        """``self.noise.is_zero``, read once per noise setting (it is frozen) rather than every reset."""
        noise = self.noise
        known = getattr(self, "_noise_known", None)
        if known is None or known[0] is not noise:
            known = self._noise_known = (noise, noise.is_zero)
        return known[1]

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict]:
        trial = self._trial
        if trial is None:
            raise RuntimeError("call reset() first")
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action: must be 0..{self.n_actions - 1} (got {action!r})")
        previous = self._gaze
        flags = self._flags
        self._obs[flags[previous]] = 0.0
        self._obs[flags[a]] = 1.0
        self._gaze = a
        self._steps += 1
        success = a == trial.goal
        reward = self.reward(trial, previous, a)
        truncated = not success and self._steps >= self.t_max
        info = {"gaze": self.targets[a], "success": success, "steps": self._steps}
        return self._obs.copy(), reward, success, truncated, info


def scalar_reward(trial: Trial, a: int, ea_scale: float = 100.0, penalty: float = 3.0) -> float:
    """docs/design.md#the-trial-and-its-reward: (EA(a) - EA(goal)) / ea_scale - penalty * [a != goal]; 0 on success."""
    if a == trial.goal:
        return 0.0
    return (trial.ea[a] - trial.ea[trial.goal]) / ea_scale - penalty


def objective_rewards(trial: Trial, previous: int, a: int, profile: SaliencyProfile = PAPER) -> np.ndarray:
    """The six objectives of docs/design.md#mols-objectives, each in [-1, 0], all 0 on a step that stays on the goal."""
    g = trial.goal
    out = np.zeros(N_OBJECTIVES, dtype=np.float32)
    p_max, f_max = profile.proxemics_max, profile.gcs_max
    out[0] = 0.0 if a == g else -1.0
    out[1] = -min(abs(trial.proxemics[a] - trial.proxemics[g]) / p_max, 1.0)
    out[2] = (math.cos(math.radians(trial.azimuth[a] - trial.azimuth[g])) - 1.0) / 2.0
    out[3] = -1.0 if math.isnan(trial.social[a]) else -min(abs(trial.social[a] - trial.social[g]) / f_max, 1.0)
    out[4] = -_angle_between(trial.azimuth[a], trial.azimuth[previous]) / 180.0
    out[5] = 0.0 if a == previous else -1.0
    return out


class GazeMOEnv(GazeEnv):
    """The same trial with a vector reward over the six objectives (MO-Gymnasium convention).

    Scalarise with ``mo_gymnasium.wrappers.LinearReward`` for single-objective tools.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.reward_space = spaces.Box(-1.0, 0.0, shape=(N_OBJECTIVES,), dtype=np.float32)
        self.reward_dim = N_OBJECTIVES
        self._lists: tuple[Trial | None, Any] = (None, None)

    def reward(self, trial: Trial, previous: int, action: int) -> Any:
        a = action
        # objective_rewards on Python floats: the trial's arrays as lists once per trial
        # (the same IEEE operations as on numpy's scalars, so the same values; tested)
        if self._lists[0] is not trial:
            self._lists = (trial, (trial.proxemics.tolist(), trial.azimuth.tolist(), trial.social.tolist()))
        prox, azimuth, social = self._lists[1]
        g, profile = trial.goal, self.profile
        s_a = social[a]
        return np.array((
            0.0 if a == g else -1.0,
            -min(abs(prox[a] - prox[g]) / profile.proxemics_max, 1.0),
            (math.cos(math.radians(azimuth[a] - azimuth[g])) - 1.0) / 2.0,
            -1.0 if math.isnan(s_a) else -min(abs(s_a - social[g]) / profile.gcs_max, 1.0),
            -_angle_between(azimuth[a], azimuth[previous]) / 180.0,
            0.0 if a == previous else -1.0,
        ), dtype=np.float32)

