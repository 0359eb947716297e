"""R plain gaze envs stepped at once (:class:`GazeRows`, the DQL lockstep's envs), its step
compiled by numba (docs/design.md#dqls-step-overhead): every row's gaze flag moved, its scalar
reward, success, truncation and counters, and the rows a step must be told to, in one pass
instead of a dozen numpy calls on (R,) arrays. The reward is
:func:`rlbam.envs.gaze.scalar_reward`'s IEEE operations in float64, compiled without fast-math,
so the same bits (tests/test_dql_kernels.py holds it to the numpy step, :meth:`GazeRows.step_reference`).

Compiled on first use and cached on disk by numba (:mod:`rlbam.agents.dql.adam` says why not at import).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import cast

import numpy as np

from rlbam.envs.gaze import GazeEnv
from rlbam.world.observation import OBS_DIM

_KERNEL: list[Callable[..., int]] = []


def _compile() -> Callable[..., int]:
    import numba

    @numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
    def step_rows(obs, new, flags, gaze, goal, ea, ea_scale, penalty, t_max, steps, total, returns, tau,  # type: ignore[no-untyped-def]
                  max_steps, actions, reward, success, truncated, told):
        """Row r gazes at actions[r]: new = obs with the flag of gaze[r] cleared and that of the
        action set; reward (EA(a) - EA(goal)) / ea_scale - penalty, 0 on success; the counters
        advanced, the return summed in step order; truncated past t_max without success. The
        rows to tell (past tau, an episode's end, the run's last step) go into told, in order;
        returns how many."""
        R, dim = obs.shape
        n = 0
        for r in range(R):
            a = actions[r]
            for j in range(dim):
                new[r, j] = obs[r, j]
            new[r, flags[r, gaze[r]]] = 0.0
            new[r, flags[r, a]] = 1.0
            g = goal[r]
            hit = a == g
            rw = 0.0 if hit else (ea[r, a] - ea[r, g]) / ea_scale[r] - penalty[r]
            gaze[r] = a
            steps[r] += 1
            total[r] += 1
            returns[r] += rw
            reward[r] = rw
            success[r] = hit
            cut = (not hit) and steps[r] >= t_max[r]
            truncated[r] = cut
            if steps[r] > tau[r] or hit or cut or total[r] >= max_steps[r]:
                told[n] = r
                n += 1
        return n

    return cast(Callable[..., int], step_rows)


def step_rows() -> Callable[..., int]:
    """The compiled step (compiled, or loaded from numba's cache, on the first call)."""
    if not _KERNEL:
        _KERNEL.append(_compile())
    return _KERNEL[0]


class GazeRows:
    """R plain :class:`GazeEnv` s stepped at once, observations included: the DQL lockstep's
    envs (docs/design.md#dqls-step-overhead). A row's env still draws its own scenes (its
    ``reset``); between resets ``step`` moves every row's gaze flag in one (R, obs) array and
    computes rewards, success and truncation elementwise, the IEEE operations of
    :meth:`GazeEnv.step` and :func:`scalar_reward` (so the same bits; tested). The envs are not
    stepped: their gaze and step counter stay as the reset left them (their trial is current;
    without perception noise their own observation is not even built, :meth:`begin`).

    Per row it also keeps the steps of the episode (``steps``), the episode's return
    (``returns``, the scalar rewards summed in step order) and the steps since the first reset
    (``total``), and says which rows a step must be told to (:attr:`last_told`).
    """

    def __init__(self, envs: Sequence[GazeEnv], max_steps: Sequence[float]) -> None:
        if any(type(env) is not GazeEnv for env in envs):
            raise TypeError("envs: GazeRows steps plain GazeEnv rows only")
        self.envs = list(envs)
        R = len(self.envs)
        self.obs = np.zeros((R, OBS_DIM), dtype=np.float32)
        self.flags = np.array([[env.gaze_flag(a) for a in range(env.n_actions)] for env in self.envs], dtype=np.intp)
        self.ea = np.zeros((R, self.flags.shape[1]))
        self.t_max = np.array([env.t_max for env in self.envs], dtype=np.int64)
        self.ea_scale = np.array([env.ea_scale for env in self.envs])
        self.penalty = np.array([env.mis_gaze_penalty for env in self.envs])
        self.max_steps = np.array(max_steps, dtype=np.float64)  # inf: never stopped mid-episode
        self.tau = np.zeros(R, dtype=np.int64)  # the habituation threshold of each row's episode
        self.gaze, self.goal = np.zeros(R, dtype=np.intp), np.zeros(R, dtype=np.intp)
        self.steps, self.total = np.zeros(R, dtype=np.int64), np.zeros(R, dtype=np.int64)
        self.returns = np.zeros(R)
        self._rows = np.arange(R)
        self.last_told = np.zeros(0, dtype=np.intp)  # the rows the last step must be told to

    def resetter(self, row: int, tau: int) -> Callable[[int | None], np.ndarray]:
        """``reset(seed)`` of row ``row`` (for :meth:`rlbam.learning.training._Run.begin`), its
        episode under the habituation threshold ``tau``: :meth:`begin`."""
        return lambda seed: self.begin(row, seed, tau)

    def begin(self, row: int, seed: int | None, tau: int) -> np.ndarray:
        """Reset row ``row``'s env (seeded with ``seed``), its episode under the habituation
        threshold ``tau``; its first observation (a copy). Without perception noise only the
        reset's draws are made (:meth:`GazeEnv.begin_trial`) and the observation is built here,
        as :meth:`GazeEnv.reset` builds it (the trial's scene, the gaze flag set)."""
        env = self.envs[row]
        trial = env.begin_trial(seed)
        if trial is None:  # perception noise: the observation is a draw too
            self.obs[row] = env.reset(seed=seed)[0]
            trial = env.trial
        else:
            self.obs[row] = trial.base_obs
            self.obs[row, self.flags[row, env.gaze]] = 1.0
        self.gaze[row], self.goal[row], self.ea[row] = env.gaze, trial.goal, trial.ea
        self.steps[row], self.returns[row], self.tau[row] = 0, 0.0, tau
        return self.obs[row].copy()

    def step(self, actions: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every row gazes at its action: (next observations (R, obs), rewards, terminated, truncated).
        The next observations become :attr:`obs` (a new array: the previous one is left as it was).
        One compiled pass (:func:`step_rows`; :meth:`step_reference` is the numpy it replaced);
        the rows to tell are then :attr:`last_told`."""
        R = len(self.envs)
        obs = np.empty_like(self.obs)
        reward, success, truncated = np.empty(R), np.empty(R, dtype=bool), np.empty(R, dtype=bool)
        told = np.empty(R, dtype=np.intp)
        n = step_rows()(self.obs, obs, self.flags, self.gaze, self.goal, self.ea, self.ea_scale, self.penalty,
                        self.t_max, self.steps, self.total, self.returns, self.tau, self.max_steps,
                        np.asarray(actions, dtype=np.intp), reward, success, truncated, told)
        self.obs, self.last_told = obs, told[:n]
        return obs, reward, success, truncated

    def step_reference(self, actions: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` in numpy, the readable reference (the tests compare)."""
        rows, a, previous, goal, ea = self._rows, np.asarray(actions, dtype=np.intp), self.gaze, self.goal, self.ea
        obs = self.obs.copy()
        obs[rows, self.flags[rows, previous]] = 0.0
        obs[rows, self.flags[rows, a]] = 1.0
        success = a == goal
        # scalar_reward: (EA(a) - EA(goal)) / ea_scale - penalty, 0 on success
        reward = np.where(success, 0.0, (ea[rows, a] - ea[rows, goal]) / self.ea_scale - self.penalty)
        self.obs, self.gaze = obs, a
        self.steps += 1
        self.total += 1
        self.returns += reward  # elementwise: each row's own running sum, as alone
        truncated = ~success & (self.steps >= self.t_max)
        self.last_told = self.told(success, truncated)
        return obs, reward, success, truncated

    def told(self, terminated: np.ndarray, truncated: np.ndarray) -> np.ndarray:
        """The rows whose exploration schedule must hear of the last step: past the threshold
        (dishabituation can fire), at an episode's end, or at the run's last step (max_steps)."""
        return np.flatnonzero((self.steps > self.tau) | terminated | truncated | (self.total >= self.max_steps))

    def counts(self, row: int) -> tuple[int, int, float]:
        """Row ``row``'s steps in its episode, steps in all and the episode's return so far."""
        return int(self.steps[row]), int(self.total[row]), float(self.returns[row])

    def keep(self, rows: Sequence[int]) -> None:
        """Drop every row not in ``rows`` (finished runs), keeping their order."""
        keep = list(rows)
        self.envs = [self.envs[r] for r in keep]
        for name in ("obs", "flags", "ea", "t_max", "ea_scale", "penalty", "max_steps", "tau", "gaze", "goal",
                     "steps", "total", "returns"):
            setattr(self, name, getattr(self, name)[keep])
        self._rows = np.arange(len(keep))
        self.last_told = np.zeros(0, dtype=np.intp)


__all__ = ["GazeRows", "step_rows"]
