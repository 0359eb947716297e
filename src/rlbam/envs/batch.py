"""R gaze trials stepped at once: the batched env of the tabular lockstep (docs/design.md#tabular-lockstep).

Each row is one run's :class:`~rlbam.envs.gaze.GazeEnv` (or :class:`~rlbam.envs.gaze.GazeMOEnv`).
A row's env still draws its scenes: :meth:`GazeBatch.reset` calls the row's own ``reset``, so
every random draw is the one that env makes alone. Between resets the batch owns the trial's
step state as numpy arrays over the rows (gaze, steps, goal, the trial's EA, proxemics,
azimuth and social values) and :meth:`GazeBatch.step` computes every row's reward,
termination and truncation with elementwise array operations, the same IEEE operations as
``GazeEnv.step`` on one row (so the same bits; tested). The rows' envs are not stepped: their
own gaze and step counter stay as the reset left them, and only :attr:`GazeEnv.trial` is read.

After a row's first reset its env draws from a :class:`~rlbam.envs.buffered_draws.BufferedDraws`
of its own generator (noise-free envs: perception noise draws other distributions), which
gives the same numbers for a fraction of a ``Generator`` call; :meth:`GazeBatch.keep` gives a
leaving row's env its generator back, in the state drawing alone leaves it in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from rlbam.envs.buffered_draws import BufferedDraws, accepts
from rlbam.envs.gaze import N_OBJECTIVES, GazeEnv, GazeMOEnv, Trial
from rlbam.world.scene import N_ACTIONS


class GazeBatch:
    """The rows' trials as arrays; ``step(actions)`` advances every row one gaze decision.

    Args:
        envs: one env per row, each a plain :class:`GazeEnv` or :class:`GazeMOEnv` (any
            scenes, noise, ``t_max``, reward constants and profile; rows may differ).
    """

    def __init__(self, envs: Sequence[GazeEnv]) -> None:
        for env in envs:
            if type(env) not in (GazeEnv, GazeMOEnv):
                raise TypeError(f"envs: GazeBatch steps GazeEnv and GazeMOEnv rows only (got {type(env).__name__})")
        self.envs = list(envs)
        n = len(self.envs)
        self.vector = np.array([isinstance(e, GazeMOEnv) for e in self.envs], dtype=bool)
        self.t_max = np.array([e.t_max for e in self.envs], dtype=np.int64)
        self.ea_scale = np.array([e.ea_scale for e in self.envs], dtype=np.float64)
        self.penalty = np.array([e.mis_gaze_penalty for e in self.envs], dtype=np.float64)
        # proxemics_max and gcs_max are set in SaliencyProfile.__post_init__, undeclared
        self.p_max = np.array([e.profile.proxemics_max for e in self.envs], dtype=np.float64)  # type: ignore[attr-defined]
        self.f_max = np.array([e.profile.gcs_max for e in self.envs], dtype=np.float64)  # type: ignore[attr-defined]
        self.gaze = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.goal = np.zeros(n, dtype=np.int64)
        self.ea = np.zeros((n, N_ACTIONS))
        self.proxemics = np.zeros((n, N_ACTIONS))
        self.azimuth = np.zeros((n, N_ACTIONS))
        self.social = np.zeros((n, N_ACTIONS))
        self.alignment = np.zeros((n, N_ACTIONS))  # the gaze-alignment objective of each action
        self._rows = np.arange(n)
        self._buffered: list[BufferedDraws | None] = [None] * n  # each row's env's draws, once taken over

    @property
    def R(self) -> int:
        return len(self.envs)

    def reset(self, row: int, seed: int | None = None) -> tuple[np.ndarray, Trial | None]:
        """Reset row ``row``'s env (its own draws) and take over its trial. Returns the scene the
        row sees (the observation without the gaze one-hot) and the trial when that scene is
        the trial's own (no perception noise; ``None`` otherwise)."""
        env = self.envs[row]
        if seed is not None:  # a seeded reset makes the env a new generator: hand back the old one
            self._release(row)
        trial = env.begin_trial(seed)
        if trial is None:  # perception noise: the observation is drawn too
            obs, _ = env.reset(seed=seed)
            trial, scene = env.trial, obs
        else:
            scene = trial.base_obs
        g = trial.goal
        self.gaze[row] = env.gaze
        self.steps[row] = 0
        self.goal[row] = g
        self.ea[row] = trial.ea
        if self.vector[row]:
            self.proxemics[row] = trial.proxemics
            self.azimuth[row] = trial.azimuth
            self.social[row] = trial.social
            # math.cos, as GazeMOEnv's reward: numpy's cos may differ from libm's in the last bit
            az = trial.azimuth.tolist()
            self.alignment[row] = [(math.cos(math.radians(az[a] - az[g])) - 1.0) / 2.0 for a in range(N_ACTIONS)]
        if self._buffered[row] is None and env.noise.is_zero and accepts(env.np_random):
            buffered = self._buffered[row] = BufferedDraws(env.np_random)
            env.np_random = cast(Any, buffered)  # the env's draws use random() and integers(n) only
        return scene, trial if scene is trial.base_obs else None

    def _release(self, row: int) -> None:
        """Row ``row``'s env draws from its own generator again, in the state the draws left it."""
        buffered = self._buffered[row]
        if buffered is not None:
            self.envs[row].np_random = buffered.release()
            self._buffered[row] = None

    def keep(self, rows: Sequence[int]) -> None:
        """Drop every row not in ``rows`` (finished runs), keeping their order."""
        keep = list(rows)
        for r in range(len(self.envs)):
            if r not in keep:
                self._release(r)
        self.envs = [self.envs[r] for r in keep]
        self._buffered = [self._buffered[r] for r in keep]
        for name in ("vector", "t_max", "ea_scale", "penalty", "p_max", "f_max", "gaze", "steps", "goal", "ea",
                     "proxemics", "azimuth", "social", "alignment"):
            setattr(self, name, getattr(self, name)[keep])
        self._rows = np.arange(len(keep))

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
        """Every row takes its action (an int array, one per row).

        Returns ``(previous, vector_rewards, scalar_rewards, terminated, truncated)``: the gaze
        before the step, the (R, 6) float32 objectives (``None`` when no row is a GazeMOEnv;
        rows of plain GazeEnvs hold zeros), the scalar reward of every row (what GazeEnv
        returns, and the return a GazeMOEnv run records), success, and truncation at ``t_max``.
        """
        rows = self._rows
        previous = self.gaze
        a = np.asarray(actions, dtype=np.int64)
        if a.shape != previous.shape or ((a < 0) | (a >= N_ACTIONS)).any():
            raise ValueError(f"actions: one of 0..{N_ACTIONS - 1} per row expected (got {actions!r})")
        goal = self.goal
        success = a == goal
        ea = self.ea
        # scalar_reward: (EA(a) - EA(goal)) / ea_scale - penalty, 0 on success
        scalar = np.where(success, 0.0, (ea[rows, a] - ea[rows, goal]) / self.ea_scale - self.penalty)
        vector = None
        if self.vector.any():
            vector = self._objectives(previous, a, success)
        self.gaze = a
        self.steps = self.steps + 1
        truncated = ~success & (self.steps >= self.t_max)
        return previous, vector, scalar, success, truncated

    def _objectives(self, previous: np.ndarray, a: np.ndarray, success: np.ndarray) -> np.ndarray:
        """GazeMOEnv's six objectives for every row, elementwise (the same operations)."""
        rows = self._rows
        goal = self.goal
        prox, az, social = self.proxemics, self.azimuth, self.social
        s_a = social[rows, a]
        with np.errstate(invalid="ignore"):  # an empty slot's social value is NaN, and scores -1
            social_term = np.where(np.isnan(s_a), -1.0,
                                   -np.minimum(np.abs(s_a - social[rows, goal]) / self.f_max, 1.0))
        turn = az[rows, a] - az[rows, previous]
        out = np.empty((len(rows), N_OBJECTIVES))
        out[:, 0] = np.where(success, 0.0, -1.0)
        out[:, 1] = -np.minimum(np.abs(prox[rows, a] - prox[rows, goal]) / self.p_max, 1.0)
        out[:, 2] = self.alignment[rows, a]
        out[:, 3] = social_term
        out[:, 4] = -np.abs((turn + 180.0) % 360.0 - 180.0) / 180.0  # wrap_deg_mod, as _angle_between
        out[:, 5] = np.where(a == previous, 0.0, -1.0)
        out[~self.vector] = 0.0
        return out.astype(np.float32)


def batchable(env: Any) -> bool:
    """Whether :class:`GazeBatch` can step ``env`` (a plain GazeEnv or GazeMOEnv)."""
    return type(env) in (GazeEnv, GazeMOEnv)


__all__ = ["GazeBatch", "batchable"]
