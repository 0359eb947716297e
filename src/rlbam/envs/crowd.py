"""The gaze trial for scenes of up to N persons, seen as tokens (docs/design.md#crowds-beyond-six).

:class:`CrowdGazeEnv` is :class:`~rlbam.envs.gaze.GazeEnv`'s trial (a fixed scene, a random
initial gaze, success on the elicited-attention target, truncation after ``t_max``, the same
scalar reward) with N + 2 actions -- persons by slot 1..N, the object (action N), the
environment (N + 1) -- and a token observation (:mod:`rlbam.world.tokens`), flattened to
``(N + 2) * TOKEN_DIM`` values so that a replay buffer stores it like any vector.

Scene sources (every scene is given N slots, so actions mean the same in all of them):

* ``"sim"`` (training): the paper's simulator pool (``sample_frames``, 0-6 persons) and a
  crowd pool (``sample_crowd_frames``, 7..N persons), drawn from in the ratio
  ``crowd_fraction``; both from ``sim_seed``, the run's pool seed.
* ``"crowd"``: the crowd pool alone.
* ``"heldout"``: the paper's held-out simulator frames (with somebody present), 1-6 persons.
* ``"crowd-heldout"``: crowd frames from seeds ``CROWD_HELDOUT_SEED + sim_seed``, a seed space
  no training pool uses (run and pool seeds are below ``RUN_SEED_LIMIT``; the paper's held-out
  frames start at ``HELDOUT_SIM_SEED``).
* ``"test"`` / ``"stress"``: the 51 test states of that set.

With ``max_persons=6`` the env's actions are the paper's eight and its initial gazes are drawn
exactly as GazeEnv draws them, so the set network is scored on the test sets beside the MLP.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from gymnasium import spaces

from rlbam.files.checks import check_int
from rlbam.world.data import TEST_SETS, load_test_states
from rlbam.world.data.draw import RUN_SEED_LIMIT
from rlbam.envs.gaze import HELDOUT_SIM_SEED, GazeEnv, Trial
from rlbam.world.saliency import PROFILES, SaliencyProfile
from rlbam.world.scene import CROWD_MAX_PERSONS, MAX_PERSONS, Scene, check_max_persons, target_index
from rlbam.world.tokens import GAZED, TOKEN_DIM, encode_tokens, n_tokens

CROWD_SOURCES: tuple[str, ...] = ("sim", "crowd", "heldout", "crowd-heldout", "test", "stress")
#: Held-out crowd scenes: seeds from here on (above every training and held-out pool seed).
CROWD_HELDOUT_SEED = 4_000_037  # apart from the test set draw's seed too (rlbam.world.data.draw.TEST_SET_SEED)
assert CROWD_HELDOUT_SEED > HELDOUT_SIM_SEED + RUN_SEED_LIMIT


def crowd_trial(scene: Scene, max_persons: int, profile: SaliencyProfile, source: str = "given") -> Trial:
    """The trial of ``scene`` given ``max_persons`` slots, its base observation the tokens."""
    scene = scene.with_capacity(max_persons)
    return Trial.of(scene, profile, source, encode=lambda s, p: encode_tokens(s, max_persons, p).reshape(-1))


def _crowd_pool(source: str, frames: int, seed: int, max_persons: int, profile: SaliencyProfile,
                scene_pool: str = "pool-2000", hard: tuple[tuple[str, float], ...] = ()) -> tuple[Trial, ...]:
    if PROFILES.get(profile.name) is profile:
        return _cached_crowd_pool(source, frames, seed, max_persons, profile.name, scene_pool, hard)
    return _build_crowd_pool(source, frames, seed, max_persons, profile, scene_pool, hard)


@lru_cache(maxsize=16)
def _cached_crowd_pool(source: str, frames: int, seed: int, max_persons: int, profile_name: str,
                       scene_pool: str = "pool-2000", hard: tuple[tuple[str, float], ...] = ()) -> tuple[Trial, ...]:
    return _build_crowd_pool(source, frames, seed, max_persons, PROFILES[profile_name], scene_pool, hard)


def _build_crowd_pool(source: str, frames: int, seed: int, max_persons: int, profile: SaliencyProfile,
                      scene_pool: str = "pool-2000", hard: tuple[tuple[str, float], ...] = ()) -> tuple[Trial, ...]:
    from rlbam.world.simulator import sample_crowd_frames, sample_frames

    if source in TEST_SETS:
        scenes = [s.scene for s in load_test_states(name=source)]
    elif source == "sim" and scene_pool != "pool-2000":  # the run's training frames (docs/design.md#training-scenes)
        from rlbam.world.training_scenes import pool_scenes

        scenes = pool_scenes(scene_pool, frames, seed, profile, dict(hard))
    elif source in ("sim", "heldout"):  # the paper's pools, exactly as GazeEnv draws them
        scenes = sample_frames(frames, seed=HELDOUT_SIM_SEED + seed if source == "heldout" else seed, profile=profile)
        if source == "heldout":
            scenes = [s for s in scenes if s.persons]
    else:  # "crowd" (training) or "crowd-heldout"
        base = CROWD_HELDOUT_SEED + seed if source == "crowd-heldout" else seed
        scenes = sample_crowd_frames(frames, base, max_persons=max_persons, profile=profile)
    return tuple(crowd_trial(s, max_persons, profile, source) for s in scenes)


class CrowdGazeEnv(GazeEnv):
    """Choose where to look among N + 2 targets; the observation is the scene's tokens.

    Args (besides GazeEnv's ``noise``, ``t_max``, ``mis_gaze_penalty``, ``ea_scale``, ``profile``):
        scenes: one of :data:`CROWD_SOURCES`, a Scene or a sequence of scenes.
        max_persons: N, the slots of every scene (default 12).
        crowd_fraction: ``"sim"`` only: the share of episodes drawn from the crowd pool.
        sim_frames, crowd_frames: sizes of the paper-style and the crowd pools.
        sim_seed: seed of the pools (held-out pools have their own seed spaces).
    """

    def __init__(
        self,
        scenes: str | Scene | Sequence[Scene] = "sim",
        *,
        max_persons: int = CROWD_MAX_PERSONS,
        crowd_fraction: float = 0.5,
        sim_frames: int = 2000,
        crowd_frames: int = 2000,
        sim_seed: int = 0,
        **kwargs: Any,
    ) -> None:
        self.max_persons = check_max_persons(max_persons)
        if max_persons < MAX_PERSONS:
            raise ValueError(f"max_persons: must be at least the paper's {MAX_PERSONS} (got {max_persons!r})")
        for name, value in (("sim_frames", sim_frames), ("crowd_frames", crowd_frames)):
            check_int(name, value, 1)
        if isinstance(scenes, str) and scenes not in CROWD_SOURCES:
            raise ValueError(f"scenes: unknown crowd source {scenes!r}; expected one of {', '.join(CROWD_SOURCES)}")
        self._crowd_args = (sim_frames, crowd_frames, sim_seed)
        # GazeEnv checks the shared settings and builds its pools through trial_pools (below).
        super().__init__(scenes, mix_fraction=crowd_fraction, sim_frames=sim_frames, sim_seed=sim_seed, **kwargs)
        self.source = scenes if isinstance(scenes, str) else "given"
        self.n_actions = n_tokens(self.max_persons)
        self.targets = Scene(max_persons=self.max_persons).targets
        self.observation_space = spaces.Box(0.0, 1.0, shape=(self.n_actions * TOKEN_DIM,), dtype=np.float32)
        self.action_space = spaces.Discrete(self.n_actions)
        self._obs = np.zeros(self.n_actions * TOKEN_DIM, dtype=np.float32)
        self._gaze = self.n_actions - 1

    def trial_pools(self, scenes: Any, sim_frames: int, sim_seed: int) -> tuple[list[Trial], list[Trial]]:
        n, profile = self.max_persons, self.profile
        if isinstance(scenes, Scene):
            return [crowd_trial(scenes, n, profile)], []
        if isinstance(scenes, str):
            frames, crowd_frames, seed = self._crowd_args
            if scenes == "sim":  # the paper's pool (the run's scene pool) and the crowd pool; _draw mixes them
                hard = tuple(sorted(self.hard_scenes.items()))
                return (list(_crowd_pool("sim", frames, seed, n, profile, self.scene_pool, hard)),
                        list(_crowd_pool("crowd", crowd_frames, seed, n, profile)) if n > MAX_PERSONS else [])
            size = {"crowd": crowd_frames, "crowd-heldout": crowd_frames}.get(scenes, frames)
            return list(_crowd_pool(scenes, size, seed, n, profile)), []
        scenes = list(scenes)
        if not scenes or not all(isinstance(s, Scene) for s in scenes):
            raise ValueError("scenes: a given sequence must hold at least one Scene, and only scenes")
        return [crowd_trial(s, n, profile) for s in scenes], []

    def _draw(self) -> Trial:
        # GazeEnv's draw with the crowd pool first: mix_fraction is crowd_fraction here
        return self._draw_from(self._sim, self._test)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super(GazeEnv, self).reset(seed=seed)
        options = options or {}
        if "scene" in options:
            trial = crowd_trial(options["scene"], self.max_persons, self.profile)
        elif "index" in options:
            trials = self.trials
            trial = trials[int(options["index"]) % len(trials)]
        else:
            trial = self._draw()
        gaze = options.get("gaze")
        if gaze is None:  # uniform over every action, as GazeEnv (the same draw when N = 6)
            self._gaze = int(self.np_random.integers(self.n_actions))
        else:
            self._gaze = target_index(gaze, self.max_persons) if isinstance(gaze, str) else int(gaze)
            if not 0 <= self._gaze < self.n_actions:
                raise ValueError(f"options.gaze: must be 0..{self.n_actions - 1} or a target name (got {gaze!r})")
        self._trial = trial
        self._steps = 0
        base = trial.base_obs
        if not self.noise.is_zero:
            perceived = self.noise.perceive(trial.scene, self.np_random)
            base = encode_tokens(perceived, self.max_persons, self.profile).reshape(-1)
        self._obs = base.copy()
        self._obs[self._gaze * TOKEN_DIM + GAZED] = 1.0
        return self._obs.copy(), {"gaze": self.targets[self._gaze], "source": trial.source}

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict]:
        trial = self.trial
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action: must be 0..{self.n_actions - 1} (got {action!r})")
        previous = self._gaze
        self._obs[previous * TOKEN_DIM + GAZED] = 0.0
        self._obs[a * TOKEN_DIM + GAZED] = 1.0
        self._gaze = a
        self._steps += 1
        success = a == trial.goal
        reward = self._reward(trial, previous, a)
        truncated = not success and self._steps >= self.t_max
        info = {"gaze": self.targets[a], "success": success, "steps": self._steps}
        return self._obs.copy(), reward, success, truncated, info
