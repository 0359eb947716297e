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

from rlbam.files.checks import check_int
from rlbam.world.data import TEST_SETS, load_test_states
from rlbam.world.data.draw import RUN_SEED_LIMIT
from rlbam.envs.gaze import HELDOUT_SIM_SEED, GazeEnv, Trial
from rlbam.world.saliency import PROFILES, SaliencyProfile
from rlbam.world.scene import CROWD_MAX_PERSONS, MAX_PERSONS, Scene, check_max_persons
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
        # GazeEnv checks the shared settings, builds its pools through trial_pools and sizes its
        # actions and observations through the hooks below; reset and step are GazeEnv's.
        super().__init__(scenes, mix_fraction=crowd_fraction, sim_frames=sim_frames, sim_seed=sim_seed, **kwargs)

    # -- GazeEnv's hooks: N slots, tokens --------------------------------------------------
    def person_slots(self) -> int:
        return self.max_persons

    def observation_size(self) -> int:
        return n_tokens(self.max_persons) * TOKEN_DIM

    def encode(self, scene: Scene) -> np.ndarray:
        return encode_tokens(scene, self.max_persons, self.profile).reshape(-1)

    def make_trial(self, scene: Scene, source: str = "given") -> Trial:
        return crowd_trial(scene, self.max_persons, self.profile, source)

    def gaze_flag(self, action: int) -> int:
        return action * TOKEN_DIM + GAZED  # the gazed column of the action's token

    def draw_trial(self) -> Trial:
        # GazeEnv's draw with the crowd pool first: mix_fraction is crowd_fraction here
        return self.draw_between(self.sim_trials, self.test_trials)

    def trial_pools(self, scenes: Any, sim_frames: int, sim_seed: int) -> tuple[list[Trial], list[Trial]]:
        if not isinstance(scenes, str):  # a Scene or a sequence: GazeEnv's checks, our make_trial
            return super().trial_pools(scenes, sim_frames, sim_seed)
        n, profile = self.max_persons, self.profile
        frames, crowd_frames, seed = self._crowd_args
        if scenes == "sim":  # the paper's pool (the run's scene pool) and the crowd pool; draw_trial mixes them
            hard = tuple(sorted(self.hard_scenes.items()))
            return (list(_crowd_pool("sim", frames, seed, n, profile, self.scene_pool, hard)),
                    list(_crowd_pool("crowd", crowd_frames, seed, n, profile)) if n > MAX_PERSONS else [])
        size = {"crowd": crowd_frames, "crowd-heldout": crowd_frames}.get(scenes, frames)
        return list(_crowd_pool(scenes, size, seed, n, profile)), []
