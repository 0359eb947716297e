"""One training loop for every method x exploration mode x seed (the study's runs).

The loop is the common layer (SB3-style); each learner implements the
:class:`~rlbam.agents.base.Learner` contract (``select(obs, epsilon)``,
``observe(obs, action, reward, next_obs, terminated)``, ``end_episode()``, ``act``,
``q_values``, ``training_totals``, ``save``/``load``); the registry
(:mod:`rlbam.agents.registry`) says which class learns a method. Per run::

    for each episode:
        obs = env.reset(); exploration.begin_episode()
        until terminated (goal) or truncated (T_max):
            action = agent.select(obs, exploration.epsilon)
            next_obs, reward, terminated, truncated = env.step(action)
            exploration.after_step(steps, goal_reached=terminated)
            agent.observe(obs, action, reward, next_obs, terminated)   # truncation bootstraps
        agent.end_episode(); exploration.end_episode(goal_reached=terminated)

There is one loop, the lockstep loop: every live run is a row of a
:class:`~rlbam.agents.base.LearnerBatch` and takes one env step per iteration. A run alone
(:func:`train`) is the loop with one row. :func:`train_many` puts the runs whose learners stack
(numpy-backend DQL differing only in seed and exploration mode: the registry's ``batches_with``)
into one stacked batch (:class:`~rlbam.agents.dql.DQLBatch`); every other run is a one-row
:class:`~rlbam.agents.base.OneByOne`. Every run comes out identical to what :func:`train` gives
it alone, and to the readable loop above (tested).

DQL and VQL train on :class:`~rlbam.envs.GazeEnv` (scalar reward), MOL on
:class:`~rlbam.envs.GazeMOEnv` (six-objective vector reward), the set network on
:class:`~rlbam.envs.crowd.CrowdGazeEnv`. Every episode records epsilon (at its start), steps,
success, habituation resets, whether its scene was one of the 51 test states or a fresh
simulator frame (the reset split of docs/design.md#metrics) and its return on the scalar reward
(for MOL too, computed beside the vector reward, so that curves compare across methods).

Results (docs/design.md#run-records): a :class:`TrainResult` in memory; :func:`save_run`
writes it into a run store (:mod:`rlbam.files.run_store`, what a study writes too): the checkpoint,
the per-episode CSV, then the run record (:class:`~rlbam.files.run_record.RunRecord`), each
atomically, the record last, so an interrupted run never looks complete (:func:`is_complete`).
Same config -> identical record except its ``"timing"`` part (wall time, peak memory).
"""

from __future__ import annotations

import copy
import math
import operator
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from rlbam.agents.base import Learner, LearnerBatch
from rlbam.agents.replay import limit_threads
from rlbam.agents.registry import METHODS, learner_spec
from rlbam.envs import GazeEnv, scalar_reward
from rlbam.envs.rows import GazeRows
from rlbam.world.training_distribution import pool_states
from rlbam.learning.exploration import make_exploration
from rlbam.reporting.provenance import peak_memory_mb, run_provenance
from rlbam.files.run_record import Evaluation, RunRecord, Timing, TrainingRecord
from rlbam.files.run_store import RunSpec, RunStore
from rlbam.learning.train_config import PROTOCOLS, TrainConfig
from rlbam.world.training_scenes import check_run_scenes, run_env_settings, training_distribution

#: Passes over the test set when ``rlbam train`` scores its run (the study sets its own).
TRAIN_ITERATIONS = 20
RECENT = 100  # episodes in the "recent success rate" window


# ------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------
@dataclass
class Progress:
    """What a progress callback sees after every episode."""

    run: int  # index of the config (0 for train)
    name: str
    episode: int  # episodes done
    episodes: int  # episodes planned
    steps: int  # env steps so far
    epsilon: float  # epsilon for the next episode
    reset_episodes: int  # episodes with a habituation reset so far
    recent_success: float  # success rate over the last RECENT episodes
    elapsed: float  # seconds since the run started
    # Of the last RECENT episodes: how often the first decision was the goal (what success says
    # little about early on, when even random play reaches the goal within 50 steps), and the
    # mean steps per episode.
    recent_first_correct: float = 0.0
    recent_steps: float = 0.0


@dataclass
class TrainResult:
    """A finished run in memory: its config, training record, timing, the trained agent, the
    exploration schedule's end state and (once scored, :func:`evaluate_run`) its evaluation."""

    config: TrainConfig
    training: TrainingRecord
    timing: Timing
    agent: Learner
    exploration: Any
    evaluation: Evaluation | None = None

    def record(self, spec: RunSpec) -> RunRecord:
        """The run record of this result as the run ``spec`` (its name and hash)."""
        return RunRecord(name=spec.name, hash=spec.hash, method=spec.method, mode=spec.mode, seed=spec.seed,
                         protocol=spec.protocol, variant=spec.variant, config=spec.config, training=self.training,
                         timing=self.timing, evaluation=self.evaluation, provenance=run_provenance())


# ------------------------------------------------------------------------------------------
# the loop
# ------------------------------------------------------------------------------------------
def make_agent(config: TrainConfig) -> Learner:
    return learner_spec(config.method).agent(config.agent)


def make_env(config: TrainConfig) -> GazeEnv:
    """The run's env, as its learner's registry entry builds it (``LearnerSpec.env``: GazeMOEnv
    for MOL's vector reward, CrowdGazeEnv for the set network, GazeEnv otherwise), with
    ``config.env``'s arguments and the run's own simulator pool (``pool_seed``).

    Under the ``held-out`` protocol the pool is checked to hold no test state (raises if it
    does). The scene pools (2,000 simulator frames analysed) are built once per process and
    shared by every env that asks for the same pool (see ``rlbam.envs.gaze``).
    """
    assert config.scenes is not None and config.pool_seed is not None  # TrainConfig.__post_init__ resolves both
    env: GazeEnv = learner_spec(config.method).env(config.scenes, config.agent, sim_seed=config.pool_seed,
                                                   **run_env_settings(config), **config.env)
    check_run_scenes(config, env)  # no held-out state among the training scenes (docs/design.md#training-scenes)
    return env


_EPSILON = operator.attrgetter("exploration.epsilon")  # a run's epsilon for its next step


class _Run:
    """The episode bookkeeping of one run: env, exploration, the per-episode series."""

    def __init__(self, config: TrainConfig, index: int = 0) -> None:
        self.config = config
        self.index = index
        self.env = make_env(config)
        self.vector = learner_spec(config.method).vector_reward
        self.exploration = make_exploration(config.exploration)
        self.series: dict[str, list] = {k: [] for k in ("epsilons", "thresholds", "steps", "success", "resets",
                                                          "test_scene", "returns")}
        self.total_steps = 0
        self.obs: np.ndarray | None = None
        self._ep_steps = 0
        self._ep_return = 0.0
        self._recent: deque[int] = deque(maxlen=RECENT)
        self._recent_first: deque[int] = deque(maxlen=RECENT)
        self._recent_steps: deque[int] = deque(maxlen=RECENT)
        self._reset_episodes = 0
        self._first = True
        self.trained: dict[int, list] = {}  # id(trial) -> [trial, episodes]: the training distribution
        #: env steps after which the run stops, even mid-episode (config.max_steps, else never)
        self.max_steps: float = config.max_steps if config.max_steps is not None else math.inf
        self.start = time.perf_counter()

    @property
    def done(self) -> bool:
        c = self.config
        return len(self.series["steps"]) >= c.episodes or (c.max_steps is not None and self.total_steps >= c.max_steps)

    def begin(self, reset: Callable[[int | None], Any] | None = None) -> Any:
        """Start an episode: the env's reset, its first observation (or ``reset(seed)``'s
        result: a batched env's reset of this run's row)."""
        seed = self.config.seed if self._first else None
        obs = self.env.reset(seed=seed)[0] if reset is None else reset(seed)
        self._first = False
        self.exploration.begin_episode()
        self._ep_steps = 0
        self._ep_return = 0.0
        self.obs = obs
        return obs

    def step(self, action: int) -> tuple[np.ndarray, Any, bool, bool]:
        env = self.env
        next_obs, reward, terminated, truncated, _ = env.step(action)
        self._ep_steps += 1
        self.total_steps += 1
        if self.vector:
            self._ep_return += scalar_reward(env.trial, action, env.ea_scale, env.mis_gaze_penalty)
        else:
            self._ep_return += reward
        terminated, truncated = bool(terminated), bool(truncated)
        self.exploration.after_step(self._ep_steps, terminated)  # goal_reached
        return next_obs, reward, terminated, truncated

    def end(self, terminated: bool) -> None:
        expl = self.exploration
        expl.end_episode(goal_reached=terminated)
        rec = self.series
        rec["epsilons"].append(expl.epsilons[-1])  # epsilon at the start of the episode
        rec["thresholds"].append(expl.thresholds[-1])  # the habituation threshold in force
        rec["steps"].append(self._ep_steps)
        rec["success"].append(bool(terminated))
        resets = expl.resets_per_episode[-1]
        rec["resets"].append(resets)
        self._reset_episodes += resets > 0
        trial = self.env.trial
        rec["test_scene"].append(trial.source == "test")
        seen = self.trained.get(id(trial))
        if seen is None:
            self.trained[id(trial)] = [trial, 1]
        else:
            seen[1] += 1
        rec["returns"].append(float(self._ep_return))
        self._recent.append(1 if terminated else 0)
        self._recent_first.append(1 if terminated and self._ep_steps == 1 else 0)  # success at step 1
        self._recent_steps.append(self._ep_steps)

    def progress(self) -> Progress:
        expl = self.exploration
        return Progress(
            run=self.index, name=self.config.name, episode=len(self.series["steps"]),
            episodes=self.config.episodes, steps=self.total_steps, epsilon=expl.epsilon,
            reset_episodes=self._reset_episodes,
            recent_success=sum(self._recent) / len(self._recent) if self._recent else 0.0,
            elapsed=time.perf_counter() - self.start,
            recent_first_correct=sum(self._recent_first) / len(self._recent_first) if self._recent_first else 0.0,
            recent_steps=sum(self._recent_steps) / len(self._recent_steps) if self._recent_steps else 0.0,
        )

    def result(self, agent: Learner, wall: float, batched_with: int = 1) -> TrainResult:
        rec = self.series
        n = len(rec["steps"])
        resets = np.asarray(rec["resets"], dtype=np.int64)
        test = np.asarray(rec["test_scene"], dtype=bool)
        success = np.asarray(rec["success"], dtype=bool)
        training = TrainingRecord(
            episodes=n,
            steps_total=self.total_steps,
            successes=int(success.sum()),
            success_rate=float(success.mean()) if n else 0.0,
            recent_success_rate=float(success[-RECENT:].mean()) if n else 0.0,
            mean_steps=float(np.mean(rec["steps"])) if n else 0.0,
            test_scene_episodes=int(test.sum()),
            # hand-built stress states that are also training scenes (the empty room without
            # an object is in every pool): docs/design.md#study-protocols
            stress_in_pool=pool_states(self.env.trials, "stress", self.env.profile),
            reset_episodes=int((resets > 0).sum()),
            reset_episodes_test=int(((resets > 0) & test).sum()),
            reset_episodes_fresh=int(((resets > 0) & ~test).sum()),
            total_resets=int(resets.sum()),
            final_epsilon=float(self.exploration.epsilon),
            final_tau=int(self.exploration.threshold()),  # AHAB's adapted tau; else the fixed one
            learner=dict(agent.training_totals()),
            epsilons=rec["epsilons"],
            # tau per episode where it adapts (AHAB: docs/design.md#adaptive-habituation); else fixed
            thresholds=rec["thresholds"] if self.config.mode == "ahab" else None,
            steps=rec["steps"], success=rec["success"], resets=rec["resets"], test_scene=rec["test_scene"],
            returns=rec["returns"],
            distribution=training_distribution(self.config, self.env, self.trained.values()),
        )
        timing = Timing(wall_time_s=wall, steps_per_s=self.total_steps / wall if wall > 0 else None,
                        episodes_per_s=n / wall if wall > 0 else None, peak_memory_mb=peak_memory_mb(),
                        batched_with=batched_with)
        return TrainResult(self.config, training, timing, agent, self.exploration)


def train(config: TrainConfig, progress: Callable[[Progress], None] | None = None) -> TrainResult:
    """Train one run: the lockstep loop with one row. ``progress`` is called after every
    episode (it may raise to stop)."""
    limit_threads(1)
    return _train_lockstep([config], [0], progress)[0]


def _tabular(config: TrainConfig) -> bool:
    """Whether the run trains in the tabular lockstep (:func:`_train_tabular`): a tabular
    learner on a plain GazeEnv / GazeMOEnv."""
    from rlbam.agents.tabular import TabularAgent

    spec = learner_spec(config.method)
    return issubclass(spec.agent, TabularAgent) and not spec.crowd


def _groups(configs: Sequence[TrainConfig], batch: bool, max_batch: int | None) -> list[list[int]]:
    """Which configs are trained together: with ``batch``, those whose learners stack (the
    registry's ``batches_with``, e.g. numpy DQL differing only in seed) with a group's first,
    and the tabular runs of one method (any seeds and settings: :func:`_train_tabular`), at
    most ``max_batch``; every other config alone (a one-row batch)."""
    groups: list[list[int]] = []
    for i, c in enumerate(configs):
        batches_with = learner_spec(c.method).batches_with
        if batch and _tabular(c):
            for g in groups:
                if configs[g[0]].method == c.method and _tabular(configs[g[0]]) and (max_batch is None or len(g) < max_batch):
                    g.append(i)
                    break
            else:
                groups.append([i])
        elif batch and batches_with is not None:
            for g in groups:
                first = configs[g[0]]
                if (first.method == c.method and batches_with(first.agent, c.agent)
                        and (max_batch is None or len(g) < max_batch)):
                    g.append(i)
                    break
            else:
                groups.append([i])
        else:
            groups.append([i])
    return groups


def train_many(
    configs: Sequence[TrainConfig],
    progress: Callable[[Progress], None] | None = None,
    batch: bool = True,
    max_batch: int | None = None,
) -> list[TrainResult]:
    """Train several runs in this process; results in the order of ``configs``.

    With ``batch``, runs whose learners stack (numpy-backend DQL whose configs differ only in
    seed) are trained in lockstep (at most ``max_batch`` together), each run identical to what
    :func:`train` gives it; every other run is trained alone, one after another.
    """
    limit_threads(1)
    results: list[TrainResult | None] = [None] * len(configs)
    for g in _groups(configs, batch, max_batch):
        group = [configs[i] for i in g]
        loop = _train_tabular if batch and _tabular(group[0]) else _train_lockstep
        for i, res in zip(g, loop(group, g, progress)):
            results[i] = res
    return [r for r in results if r is not None]


def _batch(configs: list[TrainConfig]) -> tuple[LearnerBatch, bool]:
    """The learners of ``configs`` (a group of :func:`_groups`) as one batch, and whether it
    takes its rows stacked (one array): the registry's stacked ``batch`` when the learners
    batch, else :class:`~rlbam.agents.base.OneByOne`, which takes a list of rows."""
    from rlbam.agents.base import OneByOne

    agents = [make_agent(c) for c in configs]
    spec = learner_spec(configs[0].method)
    if spec.batches_with is not None and spec.batches_with(configs[0].agent, configs[0].agent):
        return spec.batch(agents), True
    return OneByOne(agents), False


def _train_lockstep(configs: list[TrainConfig], indices: list[int],
                    progress: Callable[[Progress], None] | None) -> list[TrainResult]:
    """The training loop: every live run (a row of the batch) takes one env step per iteration;
    truncation bootstraps (``observe`` sees ``terminated``, the goal, only). Observations go to a
    stacked batch as one array (its plain GazeEnvs stepped together by :class:`~rlbam.envs.rows.GazeRows`,
    the runs told of the steps their exploration can act on: docs/design.md#dqls-step-overhead), to
    a one-by-one batch as a list (no copy: tabular runs are bound by this loop's overhead)."""
    runs = [_Run(c, i) for c, i in zip(configs, indices)]
    batch, stacked = _batch(configs)
    live = runs[:]  # the live runs, in the batch's row order
    limited = any(run.max_steps < math.inf for run in runs)
    out: dict[int, TrainResult] = {}
    start = time.perf_counter()
    rows = (GazeRows([run.env for run in runs], [run.max_steps for run in runs]) if stacked and all(
        type(run.env) is GazeEnv and not run.vector for run in runs) else None)

    def begin(row: int, run: _Run) -> Any:
        return run.begin(None if rows is None else rows.resetter(row, run.exploration.threshold()))

    obs: Any = list(map(begin, range(len(live)), live))
    next_obs: Any  # a tuple of the runs' observations, then their stack or a list
    if stacked:
        obs = np.stack(obs)
    # map and zip, not comprehensions: a tabular step costs ~17 us, so this loop's own work counts
    while live:
        actions = batch.select(obs, list(map(_EPSILON, live)))
        if rows is None:
            next_obs, rewards, terminated, truncated = cast(Any, zip(*map(_Run.step, live, actions)))  # or arrays
            if stacked:
                next_obs = np.stack(next_obs)
            # the rows to look at: all when an episode ended, or a run may hit max_steps
            told: Any = range(len(live)) if any(terminated) or any(truncated) or limited else ()
        else:
            next_obs, rewards, terminated, truncated = rows.step(actions)
            told = rows.last_told.tolist()  # every row that may have ended is told
            for row, run in ((row, live[row]) for row in told):
                run._ep_steps, run.total_steps, run._ep_return = rows.counts(row)
                run.exploration.after_step(run._ep_steps, bool(terminated[row]))
        batch.observe(obs, actions, rewards, next_obs, terminated)
        finished_rows = []
        if told:
            if not stacked:
                next_obs = list(next_obs)  # a new episode's first observation replaces its row
            for row, run in ((row, live[row]) for row in told):
                if terminated[row] or truncated[row]:
                    batch.end_episode(row)
                    run.end(bool(terminated[row]))
                    if progress is not None:
                        progress(run.progress())
                    if run.done:
                        finished_rows.append(row)
                    else:
                        next_obs[row] = begin(row, run)
                elif run.done:  # max_steps reached mid-episode
                    finished_rows.append(row)
        obs = next_obs
        if finished_rows:
            wall = time.perf_counter() - start
            for row, agent in zip(finished_rows, batch.pop(finished_rows)):
                out[id(live[row])] = live[row].result(agent, wall, batched_with=len(runs))
            keep = [row for row in range(len(live)) if row not in finished_rows]
            live = [live[row] for row in keep]
            obs = obs[keep] if stacked else [obs[row] for row in keep]
            if rows is not None:
                rows.keep(keep)
    return [out[id(run)] for run in runs]


def _train_tabular(configs: list[TrainConfig], indices: list[int],
                   progress: Callable[[Progress], None] | None) -> list[TrainResult]:
    """The tabular runs (docs/design.md#tabular-lockstep), each as :func:`_train_lockstep` trains it alone, bit for bit
    (tested): whole in compiled code (:mod:`rlbam.learning.tabular_fast`), or (perception noise, a ``progress``) in a
    Python lockstep (:class:`~rlbam.envs.batch.GazeBatch`, :class:`~rlbam.agents.tabular_batch.TabularBatch`)."""
    from rlbam.agents.tabular import TabularAgent
    from rlbam.agents.tabular_batch import TabularBatch
    from rlbam.envs.batch import GazeBatch
    from rlbam.learning import tabular_fast as fast

    every = [_Run(c, i) for c, i in zip(configs, indices)]
    agents = {id(run): cast(TabularAgent, make_agent(run.config)) for run in every}
    out: dict[int, TrainResult] = {}
    for run, agent in zip(every, agents.values()):
        if progress is None and fast.compiles(run.env, agent, run.exploration):
            t0 = time.perf_counter()
            fast.train_compiled(run, agent)  # fills the run's series, steps and training distribution
            out[id(run)] = run.result(agent, time.perf_counter() - t0, batched_with=len(every))
    runs = [run for run in every if id(run) not in out]
    if not runs:
        return [out[id(run)] for run in every]
    batch = TabularBatch([agents[id(run)] for run in runs])
    envs = GazeBatch([run.env for run in runs])
    live, start = runs[:], time.perf_counter()
    max_steps = np.array([run.max_steps for run in runs])
    limited = bool(np.isfinite(max_steps).any())

    def begin(row: int) -> None:
        scene, trial = live[row].begin(lambda seed: envs.reset(row, seed))
        batch.begin(row, scene, None if trial is None else id(trial))
        tau[row] = live[row].exploration.threshold()  # fixed within an episode (AHAB adapts it between)
        ep_return[row] = 0.0

    tau, total, ep_return = np.zeros(len(runs), dtype=np.int64), np.zeros(len(runs), dtype=np.int64), np.zeros(len(runs))
    for trials in [run.env.trials for run in runs]:  # every scene of a pool keyed at once (trials live as long as pools)
        batch.prime([id(t) for t in trials], np.stack([t.base_obs for t in trials]))
    for row in range(len(live)):
        begin(row)
    epsilons = np.array([run.exploration.epsilon for run in live])
    while live:
        gaze = envs.gaze
        actions = batch.select(gaze, epsilons)
        previous, vector, scalar, terminated, truncated = envs.step(actions)
        batch.observe(previous, actions, vector if vector is not None and batch.vector else scalar, terminated)
        ep_return += scalar  # elementwise: each run's own running sum, as alone
        total += 1
        steps = envs.steps
        ended = terminated | truncated
        stop = total >= max_steps if limited else ended & False
        tell = ((steps > tau) & ~terminated) | ended | stop  # the steps after_step can act on
        if not tell.any():
            continue
        finished_rows, told = [], np.flatnonzero(tell)  # the told rows' values read out once, below
        told_steps, told_total = steps[told].tolist(), total[told].tolist()
        told_goal, told_ended, told_return = terminated[told].tolist(), ended[told].tolist(), ep_return[told].tolist()
        for k, row in enumerate(told.tolist()):
            run = live[row]
            run._ep_steps, run.total_steps = told_steps[k], told_total[k]
            run.exploration.after_step(run._ep_steps, told_goal[k])
            if told_ended[k]:
                run._ep_return = told_return[k]
                run.end(told_goal[k])
                if progress is not None:
                    progress(run.progress())
                if run.done:
                    finished_rows.append(row)
                else:
                    begin(row)
            elif run.done:  # max_steps reached mid-episode
                finished_rows.append(row)
            epsilons[row] = run.exploration.epsilon
        if finished_rows:
            wall = time.perf_counter() - start
            keep = [row for row in range(len(live)) if row not in finished_rows]
            for row, agent in zip(finished_rows, batch.keep(keep)):
                out[id(live[row])] = live[row].result(agent, wall, batched_with=len(every))
            live = [live[row] for row in keep]
            envs.keep(keep)
            epsilons = epsilons[keep]
            tau, ep_return, total, max_steps = tau[keep], ep_return[keep], total[keep], max_steps[keep]
    return [out[id(run)] for run in every]


# ------------------------------------------------------------------------------------------
# evaluation and saving
# ------------------------------------------------------------------------------------------
def evaluate_run(result: TrainResult, iterations: int = TRAIN_ITERATIONS, seed: int | None = None,
                 heldout: int = 0, stress: bool = True, draws: int = 0) -> Evaluation:
    """Score the trained agent greedily on the test set (``iterations`` passes), the stress set
    (``stress``), the first ``draws`` K draws of 51 and ``heldout`` fresh simulator scenes; stored
    in the result (with its time). A deep copy of the agent is scored (a tabular one's: its table
    row by row, ``TabularAgent.__deepcopy__``), so the agent and its checkpoint stay as trained.
    """
    from rlbam.learning.evaluation import evaluate_run_config

    seed = result.config.seed if seed is None else seed
    t0 = time.perf_counter()
    if learner_spec(result.config.method).crowd:  # the set network: its crowds too
        from rlbam.learning.crowd_evaluation import evaluate_set_run

        summary = evaluate_set_run(result.agent, iterations=iterations, seed=seed, draws=draws)
    else:
        # under the run's own profile and scenes (the paper's: the test set, as evaluate)
        summary = evaluate_run_config(copy.deepcopy(result.agent), result.config.to_dict(), iterations=iterations,
                                      seed=seed, heldout=heldout, stress=stress, draws=draws)
    result.evaluation = Evaluation.from_summary(summary, iterations)
    result.timing.evaluation_s = time.perf_counter() - t0
    return result.evaluation


def train_spec(config: TrainConfig, evaluate: bool = True) -> RunSpec:
    """The run spec of an ``rlbam train`` run: scored (``evaluate``) on the test set x
    ``TRAIN_ITERATIONS``, the stress set and the K further draws, no fresh scenes."""
    from rlbam.world.data.draws import K

    draws = K if evaluate else 0
    return RunSpec.of(config.to_dict(), iterations=TRAIN_ITERATIONS if evaluate else 0, heldout=0, stress=evaluate,
                      draws=draws)


def checkpoint_bytes(agent: Learner) -> bytes:
    """The agent's checkpoint file as bytes (what a study's worker hands to the driver)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return agent.save(Path(tmp) / "agent.npz").read_bytes()


def save_run(result: TrainResult, out_dir: str | Path, spec: RunSpec | None = None) -> Path:
    """Write the run into the run store ``out_dir``: its checkpoint, its series CSV and, last,
    its record (each atomic; the record is the completion mark). Returns the record's path.
    ``spec`` names the run (default: :func:`train_spec`, scored or not as the result is)."""
    spec = spec or train_spec(result.config, evaluate=result.evaluation is not None)
    return RunStore(out_dir).save(spec, result.record(spec), result.agent)


def train_and_save(
    config: TrainConfig,
    out_dir: str | Path,
    progress: Callable[[Progress], None] | None = None,
    evaluate: bool = True,
) -> TrainResult:
    """Train, score (``evaluate``), and save into the run store ``out_dir``; what ``rlbam train`` does.

    The run's old record, if any, is removed before training starts, so whatever interrupts the
    run (an exception, Ctrl-C, a kill) leaves nothing that looks complete.
    """
    spec = train_spec(config, evaluate)
    RunStore(out_dir).remove(spec)
    result = train(config, progress)
    if evaluate:
        evaluate_run(result, draws=spec.config.get("draws", 0))
    save_run(result, out_dir, spec)
    return result


# ------------------------------------------------------------------------------------------
# reading a training run's store
# ------------------------------------------------------------------------------------------
def is_complete(out_dir: str | Path) -> bool:
    """True when the store ``out_dir`` holds a finished run (a trusted record, its checkpoint beside it)."""
    return RunStore(out_dir).complete()


def load_record(out_dir: str | Path) -> RunRecord:
    """The run record of a training store's one finished run (:meth:`RunStore.only`)."""
    return RunStore(out_dir).only()[1]


def load_agent(out_dir: str | Path) -> Learner:
    """The trained agent of a training store's one finished run."""
    store = RunStore(out_dir)
    spec, _ = store.only()
    return learner_spec(spec.method).agent.load(store.checkpoint_path(spec))


__all__ = [
    "METHODS", "PROTOCOLS", "Progress", "TrainConfig", "TrainResult", "checkpoint_bytes", "evaluate_run",
    "is_complete", "load_agent", "load_record", "make_agent", "make_env", "peak_memory_mb", "save_run",
    "train", "train_and_save", "train_many", "train_spec",
]
