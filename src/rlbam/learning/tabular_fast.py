"""A tabular run trained by the compiled kernel: its arrays in, its records, table and schedule out (docs/design.md#tabular-lockstep).

:func:`train_compiled` fills the arrays :func:`rlbam.agents.tabular_kernel.train_run` reads
from a run's env, learner and exploration schedule, runs it, and hands every object back in
the state training alone leaves it in: the learner's table (keys in the order it creates them)
and generator, the env's generator, the schedule's state (through ``load_state_dict``). It
sets the run's per-episode series and training distribution as its episodes would have.
What the kernel reads of a pool (goals, EA, proxemics, azimuth, social values, MOL's
gaze-alignment objective by ``math.cos``, the scene keys) is built once per pool and shared by
the runs that draw from it.

Only what the kernel reproduces goes there (:func:`compiles`): a plain GazeEnv (VQL) or
GazeMOEnv (MOL) without perception noise (whose observation is a draw of other
distributions), PCG64 generators, a learner and a schedule that have not begun. Every other run takes the
Python lockstep (``rlbam.learning.training``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from rlbam.agents.mol import MOLAgent
from rlbam.agents.tabular import TabularAgent
from rlbam.agents.tabular_batch import scene_keys
from rlbam.envs.batch import batchable
from rlbam.envs.buffered_draws import accepts
from rlbam.envs.gaze import GazeEnv, GazeMOEnv, Trial
from rlbam.learning.exploration import Exploration, adaptive_threshold
from rlbam.world.scene import N_ACTIONS

_NO_LIMIT = 2**62  # max_steps of a run without one
_POOLS_MAX = 64  # pools whose arrays are kept (a study worker trains up to 9 seeds' pools)


class _Pool:
    """What the kernel reads of each trial of a pool (the trials held, so their ids stay theirs)."""

    def __init__(self, trials: list[Trial]) -> None:
        self.trials = tuple(trials)
        self.index = {id(t): i for i, t in enumerate(trials)}
        self.goal = np.array([t.goal for t in trials], dtype=np.int64)
        self.ea = np.stack([t.ea for t in trials]).astype(np.float64)
        self.proxemics = np.stack([t.proxemics for t in trials]).astype(np.float64)
        self.azimuth = np.stack([t.azimuth for t in trials]).astype(np.float64)
        self.social = np.stack([t.social for t in trials]).astype(np.float64)
        self.test = np.array([t.source == "test" for t in trials], dtype=bool)
        keys = scene_keys(np.stack([t.base_obs for t in trials]))
        self.local: dict[int, int] = {}  # scene key -> its index among the pool's distinct scenes
        self.scene_of = np.array([self.local.setdefault(k, len(self.local)) for k in keys], dtype=np.int64)
        self.keys = list(self.local)
        #: the tabular key of (scene i, gaze g) at i * 8 + g, the kernel's code of a table row
        self.state_keys = [k * N_ACTIONS + g for k in self.keys for g in range(N_ACTIONS)]
        self._align: np.ndarray | None = None

    @property
    def alignment(self) -> np.ndarray:
        """MOL's gaze-alignment objective of each action, by ``math.cos`` as GazeMOEnv's reward
        takes it (numpy's cos may differ from libm's in the last bit)."""
        if self._align is None:
            rows = []
            for t in self.trials:
                az, g = t.azimuth.tolist(), t.goal
                rows.append([(math.cos(math.radians(az[a] - az[g])) - 1.0) / 2.0 for a in range(N_ACTIONS)])
            self._align = np.array(rows, dtype=np.float64)
        return self._align


_POOLS: dict[tuple[int, ...], _Pool] = {}


def _pool(trials: list[Trial]) -> _Pool:
    key = tuple(map(id, trials))
    pool = _POOLS.get(key)
    if pool is None:
        if len(_POOLS) >= _POOLS_MAX:
            _POOLS.pop(next(iter(_POOLS)))
        pool = _POOLS[key] = _Pool(trials)
    return pool


class TrainedOn(Mapping[int, list]):
    """A run's training distribution as ``_Run.end`` fills it, id(trial) -> [trial, episodes] in
    the order first met, read-only: the pairs made when read, not kept. (Kept, a list per trial
    met is some 70,000 long-lived objects for the 36 runs of a study, and cost a full garbage
    collection over the pools' objects: 0.15 s.)"""

    def __init__(self, trials: Sequence[Trial], met: list[int], counts: list[int]) -> None:
        self._trials, self._counts = trials, counts
        self._at = {id(trials[t]): t for t in met}

    def __getitem__(self, key: int) -> list:
        t = self._at[key]
        return [self._trials[t], self._counts[t]]

    def __iter__(self) -> Iterator[int]:
        return iter(self._at)

    def __len__(self) -> int:
        return len(self._at)


def compiles(env: Any, learner: Any, exploration: Exploration) -> bool:
    """Whether :func:`train_compiled` can train this run (else the Python lockstep does)."""
    vector = isinstance(learner, MOLAgent)
    return (batchable(env) and (type(env) is GazeMOEnv) == vector and env.noise.is_zero
            and isinstance(learner, TabularAgent) and not learner.table and accepts(learner.rng)
            and exploration.episodes == 0 and exploration.config.mode in ("eps", "hab", "ahab"))


def schedule_arrays(exploration: Exploration, t_max: int) -> tuple[np.ndarray, ...]:
    """The kernel's exploration arrays: state floats and ints, settings floats and ints, the
    AHAB window and its tau per percentile length (``adaptive_threshold`` itself)."""
    from rlbam.agents.tabular_kernel import MODE_CODES

    c = exploration.config
    ahab = c.mode == "ahab"
    xf = np.array([exploration.epsilon, float(getattr(exploration, "eps_prev", 1.0))])
    xi = np.array([exploration.threshold(), 0, 0, 0, 0], dtype=np.int64)
    pf = np.array([c.minimum, c.decay])
    # numpy's percentile (method="higher") of a full window of fixed size is its k-th smallest length
    rank = int(np.percentile(np.arange(c.window, dtype=float), c.percentile, method="higher")) if ahab else 0
    pi = np.array([MODE_CODES[c.mode], int(c.literal), c.window, rank], dtype=np.int64)
    top = max(t_max, c.tau_max, c.tau) + 1  # an episode is at most t_max steps long
    tau_table = np.array([adaptive_threshold([n], c) for n in range(top)] if ahab else [c.tau], dtype=np.int64)
    return xf, xi, pf, pi, np.zeros(c.window if ahab else 1, dtype=np.int64), tau_table


def train_compiled(run: Any, learner: TabularAgent) -> None:
    """Train ``run`` (a training run's bookkeeping, ``rlbam.learning.training``'s: its config,
    env, exploration and ``max_steps``; ``compiles`` must hold) with ``learner``: the env's
    seeded first reset here, then every episode in :func:`~rlbam.agents.tabular_kernel.train_run`.
    The run's ``series``, ``total_steps`` and ``trained`` are set as its episodes would have set them."""
    from rlbam.agents import tabular_kernel as kernel

    env: GazeEnv = run.env
    exploration: Exploration = run.exploration
    seed, episodes, max_steps = run.config.seed, run.config.episodes, run.max_steps

    if learner.table or episodes < 1:  # the kernel writes its records unchecked: one per episode
        raise ValueError("train_compiled: a learner that has not trained yet, and episodes >= 1 (see compiles)")
    trial0 = env.begin_trial(seed)  # the seeded reset: the env's own generator (and pool, if it follows the seed)
    if trial0 is None or not accepts(env.np_random):
        raise ValueError("train_compiled: a noise-free env on a PCG64 generator only (see compiles)")
    pool = _pool(env.trials)
    vector = isinstance(learner, MOLAgent)
    width = learner.row_shape[-1] if vector else 1
    cap = 1 + len(pool.keys) * N_ACTIONS  # the init_q row, then at most one row per (scene, gaze)
    q = np.empty((cap, N_ACTIONS, width))
    q[0] = learner.config.init_q
    slots = np.zeros((len(pool.keys), N_ACTIONS), dtype=np.int64)
    order = np.full(cap, -1, dtype=np.int64)
    xf, xi, pf, pi, lengths, tau_table = schedule_arrays(exploration, env.t_max)
    agent_gen, env_gen = kernel.pack_generator(learner.rng), kernel.pack_generator(env.np_random)
    n = episodes
    rec_epsilon, rec_return = np.zeros(n), np.zeros(n)
    rec_tau, rec_trial = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    rec_steps, rec_resets = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    rec_success = np.zeros(n, dtype=bool)
    out = np.array([0, 0, 0, 1, 0], dtype=np.int64)
    profile = env.profile
    kernel.train_run(
        agent_gen, env_gen, episodes, int(min(max_steps, _NO_LIMIT)), pool.index[id(trial0)], env.gaze,
        pool.goal, pool.ea, pool.proxemics, pool.azimuth, pool.social,
        pool.alignment if vector else pool.ea, pool.scene_of, len(env.test_trials), len(env.sim_trials),
        float(env.mix_fraction), int(env.t_max), float(env.ea_scale), float(env.mis_gaze_penalty),
        # proxemics_max and gcs_max are set in SaliencyProfile.__post_init__, undeclared
        float(profile.proxemics_max), float(profile.gcs_max), vector,  # type: ignore[attr-defined]
        q, slots, order, float(learner.config.alpha), float(learner.config.gamma),
        np.asarray(learner.weights if isinstance(learner, MOLAgent) else np.zeros(6), dtype=np.float64),
        xf, xi, pf, pi, lengths, tau_table,
        rec_epsilon, rec_tau, rec_trial, rec_steps, rec_success, rec_resets, rec_return, out)
    begun, ended, total, used, in_episode = out.tolist()

    # the learner: its keys in the order it created them, its rows views of one block, its generator
    keys = list(map(pool.state_keys.__getitem__, order[1:used].tolist()))
    block = np.ascontiguousarray(q[1:used] if vector else q[1:used, :, 0])
    learner.table = dict(zip(keys, block))
    kernel.unpack_generator(agent_gen, learner.rng)
    kernel.unpack_generator(env_gen, env.np_random)

    state = exploration.state_dict()
    state.update(epsilon=float(xf[0]), epsilons=rec_epsilon[:begun].tolist(), thresholds=rec_tau[:begun].tolist(),
                 resets_per_episode=rec_resets[:ended].tolist(), in_episode=bool(in_episode), steps=int(xi[4]),
                 resets=int(xi[1]))
    if "eps_prev" in state:
        state["eps_prev"] = float(xf[1])
    if "lengths" in state:  # AHAB's window, oldest first (a ring in the kernel)
        filled, head = int(xi[2]), int(xi[3])
        state["tau"] = int(xi[0])
        state["lengths"] = (lengths[:filled] if filled < len(lengths) else np.roll(lengths, -head)).tolist()
    exploration.load_state_dict(state)

    met = rec_trial[:ended]
    firsts, first_at = np.unique(met, return_index=True)
    counts, trials = np.bincount(met, minlength=len(pool.trials)).tolist(), pool.trials
    run.series = {"epsilons": rec_epsilon[:ended].tolist(), "thresholds": rec_tau[:ended].tolist(),
                  "steps": rec_steps[:ended].tolist(), "success": rec_success[:ended].tolist(),
                  "resets": rec_resets[:ended].tolist(), "test_scene": pool.test[met].tolist(),
                  "returns": rec_return[:ended].tolist()}
    run.total_steps = total
    run.trained = TrainedOn(trials, firsts[np.argsort(first_at)].tolist(), counts)

__all__ = ["TrainedOn", "compiles", "schedule_arrays", "train_compiled"]
