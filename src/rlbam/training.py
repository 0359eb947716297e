"""One training loop for every method x exploration mode x seed (the study's runs).

The loop is the common layer (SB3-style); each learner is a thin piece with the same verbs
(``select(obs, epsilon)``, ``observe(obs, action, reward, next_obs, terminated)``,
``end_episode()``, ``act``, ``q_values``, ``save``/``load``)::

    for each episode:
        obs = env.reset(); exploration.begin_episode()
        until terminated (goal) or truncated (T_max):
            action = agent.select(obs, exploration.epsilon)
            next_obs, reward, terminated, truncated = env.step(action)
            exploration.after_step(steps, goal_reached=terminated)
            agent.observe(obs, action, reward, next_obs, terminated)   # truncation bootstraps
        agent.end_episode(); exploration.end_episode(goal_reached=terminated)

DQL and VQL train on :class:`~rlbam.envs.GazeEnv` (scalar reward), MOL on
:class:`~rlbam.envs.GazeMOEnv` (six-objective vector reward). Every episode records epsilon
(at its start), steps, success, habituation resets, whether its scene was one of the 51 test
states or a fresh simulator frame (the reset split of docs/design.md#metrics) and its return on the scalar reward
(for MOL too, computed beside the vector reward, so that curves compare across methods).

:func:`train_many` runs several configs; numpy-backend DQL runs that differ only in seed and
exploration mode are trained in lockstep with stacked weights (:class:`~rlbam.agents.dql.DQLBatch`),
and every run comes out identical to what :func:`train` gives it alone.

Results: :func:`save_run` writes the checkpoint, then the run record (JSON), then a ``DONE``
marker, each atomically (temp file + ``os.replace``), after removing an old marker first, so
an interrupted run never looks complete (:func:`is_complete`). Same config -> identical
record except its ``"timing"`` part (wall time, peak memory).
"""

from __future__ import annotations

import copy
import json
import resource
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig, limit_threads
from rlbam.agents.mol import MOLAgent, MOLConfig
from rlbam.agents.set_q import SetQAgent, SetQConfig
from rlbam.agents.vql import VQLAgent, VQLConfig
from rlbam import jsonio
from rlbam.atomic_io import atomic_write_text
from rlbam.data.draw import RUN_SEED_LIMIT
from rlbam.envs import SOURCES, GazeEnv, GazeMOEnv, scalar_reward
from rlbam.envs.gaze import check_held_out, states_in_pool
from rlbam.exploration import MODES, ExplorationConfig, make_exploration

#: ``set`` is the crowd extension's set network (docs/design.md#crowds-beyond-six), not in the study.
METHODS: tuple[str, ...] = ("dql", "vql", "mol", "set")
#: The study protocols (docs/design.md#study-protocols): the training scenes each allows, the
#: first its default. ``held-out`` never trains on a test state; ``seen`` is the earlier mix.
PROTOCOLS: dict[str, tuple[str, ...]] = {"held-out": ("sim", "file"), "seen": ("mix", "test", "stress", "sim", "file")}
AGENTS: dict[str, tuple[type, type]] = {
    "dql": (DQLAgent, DQLConfig),
    "vql": (VQLAgent, VQLConfig),
    "mol": (MOLAgent, MOLConfig),
    "set": (SetQAgent, SetQConfig),
}
RECORD_FORMAT = "rlbam-run/1"
RECORD_FILE = "run.json"
CHECKPOINT_FILE = "agent.npz"
EPISODES_CSV = "episodes.csv"  # the per-episode series as CSV, beside the record (for plotting elsewhere)
DONE_FILE = "DONE"
RECENT = 100  # episodes in the "recent success rate" window


# ------------------------------------------------------------------------------------------
# config
# ------------------------------------------------------------------------------------------
@dataclass
class TrainConfig:
    """One training run.

    Attributes:
        method: ``"dql"``, ``"vql"``, ``"mol"`` or ``"set"`` (the set network on scenes of up to
            N persons, trained on :class:`~rlbam.envs.crowd.CrowdGazeEnv`; N is its agent
            config's ``max_persons``: docs/design.md#crowds-beyond-six).
        mode: exploration mode, ``"eps"`` (epsilon decay), ``"hab"`` (habituation) or ``"ahab"``
            (adaptive habituation, docs/design.md#adaptive-habituation).
        seed: the run's seed: the env's scene and gaze draws and the agent's seed
            (``agent.seed`` is always set to it).
        episodes: training episodes (paper: 10,000).
        protocol: ``"held-out"`` (the default: simulator scenes only, and no state of the test
            set is a training scene, checked when the env is made) or ``"seen"`` (the earlier
            mix of test states and simulator frames, for comparison).
        scenes: scene source of the training env (default: the protocol's, ``"sim"`` or
            ``"mix"``; see :class:`~rlbam.envs.GazeEnv`).
        pool_seed: seed of the simulator scene pool (default: the run seed, so every seed
            draws its own scenes, as independent replications do).
        max_steps: stop after this many env steps even if episodes remain (``None``: no
            limit; benchmarks use it to train for a fixed number of steps).
        agent: the method's config (:class:`DQLConfig`, :class:`VQLConfig` or
            :class:`MOLConfig`; default: that class's defaults).
        exploration: the :class:`ExplorationConfig` (its ``mode`` is always set to ``mode``).
        env: keyword arguments for the env (``mix_fraction``, ``sim_frames``, ``noise``,
            ``t_max``, ...), JSON-serialisable.
    """

    method: str = "dql"
    mode: str = "eps"
    seed: int = 0
    episodes: int = 10_000
    protocol: str = "held-out"
    scenes: str | None = None
    pool_seed: int | None = None
    max_steps: int | None = None
    agent: Any = None
    exploration: ExplorationConfig | None = None
    env: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method: must be one of {', '.join(METHODS)} (got {self.method!r})")
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)} (got {self.mode!r})")
        if self.pool_seed is None:
            self.pool_seed = self.seed
        for name, lo, hi in (("seed", 0, RUN_SEED_LIMIT), ("pool_seed", 0, RUN_SEED_LIMIT), ("episodes", 1, None)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo or (hi and value >= hi):
                bound = f" and < {hi:,}" if hi else ""
                raise ValueError(f"{name}: must be an integer >= {lo}{bound} (got {value!r})")
            setattr(self, name, int(value))
        if self.max_steps is not None:
            if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
                raise ValueError(f"max_steps: must be an integer >= 1 or None (got {self.max_steps!r})")
            self.max_steps = int(self.max_steps)
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol: must be one of {', '.join(PROTOCOLS)} (got {self.protocol!r})")
        allowed = PROTOCOLS[self.protocol]
        if self.scenes is None:
            self.scenes = allowed[0]
        if self.scenes not in SOURCES:
            raise ValueError(f"scenes: must be one of {', '.join(SOURCES)} (got {self.scenes!r})")
        if self.scenes not in allowed:
            raise ValueError(f"scenes: protocol {self.protocol!r} trains on {' or '.join(allowed)} "
                             f"(got {self.scenes!r}); use protocol 'seen' to train on test states")
        if not isinstance(self.env, dict):
            raise ValueError(f"env: must be a dict of env keyword arguments (got {self.env!r})")
        if "sim_seed" in self.env:
            raise ValueError("env.sim_seed: set the pool's seed with pool_seed (default: the run seed)")
        if "profile" in self.env:  # a profile object or a TOML file travels as its data (docs/design.md#own-saliency-profile)
            from rlbam.profile_file import env_settings, resolve_profile

            try:
                profile = resolve_profile(self.env["profile"])
            except ValueError as exc:
                raise ValueError(f"env.{exc}" if str(exc).startswith("profile") else f"env.profile: {exc}") from None
            self.env = {**{k: v for k, v in self.env.items() if k != "profile"}, **env_settings(profile)}
        try:
            json.dumps(self.env)
        except (TypeError, ValueError):
            raise ValueError(f"env: must be JSON data, e.g. noise as a dict (got {self.env!r})") from None
        config_class = AGENTS[self.method][1]
        agent = self.agent
        if agent is None:
            agent = config_class()
        elif isinstance(agent, dict):
            agent = config_class(**agent)
        elif not isinstance(agent, config_class):
            raise ValueError(
                f"agent: method {self.method!r} needs a {config_class.__name__} (got {type(agent).__name__})"
            )
        self.agent = replace(agent, seed=self.seed)
        exploration = self.exploration
        if exploration is None:
            exploration = ExplorationConfig(mode=self.mode)
        elif isinstance(exploration, dict):
            exploration = ExplorationConfig(**{**exploration, "mode": self.mode})
        elif not isinstance(exploration, ExplorationConfig):
            raise ValueError(f"exploration: must be an ExplorationConfig (got {type(exploration).__name__})")
        self.exploration = replace(exploration, mode=self.mode)

    @property
    def name(self) -> str:
        return f"{self.method}-{self.mode}-{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """The config as plain JSON data (tuples as lists), what the run record holds."""
        return json.loads(json.dumps({
            "method": self.method, "mode": self.mode, "seed": self.seed, "episodes": self.episodes,
            "protocol": self.protocol, "scenes": self.scenes, "pool_seed": self.pool_seed, "max_steps": self.max_steps, "agent": asdict(self.agent),
            "exploration": self.exploration.to_dict(), "env": self.env,
        }))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return cls(**data)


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
    """A finished run: its config, per-episode records, totals, timing and the trained agent."""

    config: TrainConfig
    episodes: dict[str, list]
    totals: dict[str, Any]
    timing: dict[str, Any]
    agent: Any
    exploration: Any
    evaluation: dict[str, Any] | None = None

    def record(self) -> dict[str, Any]:
        """The run record (JSON-serialisable). Everything but ``"timing"`` is deterministic."""
        out = {
            "format": RECORD_FORMAT,
            "name": self.config.name,
            "config": self.config.to_dict(),
            "totals": self.totals,
            "episodes": self.episodes,
            # the schedule's end state; its per-episode lists are "episodes" epsilon and resets
            "exploration": {k: v for k, v in self.exploration.state_dict().items()
                            if k not in ("epsilons", "resets_per_episode", "thresholds")},
            "timing": self.timing,
        }
        if self.evaluation is not None:
            out["evaluation"] = self.evaluation
        return out


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far (ru_maxrss), in MB."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if sys.platform == "darwin" else rss / 1024.0


# ------------------------------------------------------------------------------------------
# the loop
# ------------------------------------------------------------------------------------------
def make_agent(config: TrainConfig) -> Any:
    return AGENTS[config.method][0](config.agent)


def make_env(config: TrainConfig) -> GazeEnv:
    """The run's env: GazeMOEnv for MOL, GazeEnv otherwise, with ``config.env``'s arguments and
    the run's own simulator pool (``pool_seed``).

    Under the ``held-out`` protocol the pool is checked to hold no test state (raises if it
    does). The scene pools (2,000 simulator frames analysed) are built once per process and
    shared by every env that asks for the same pool (see ``rlbam.envs.gaze``).
    """
    if config.method == "set":  # token observations of N-slot scenes, N from the agent's config
        from rlbam.envs.crowd import CrowdGazeEnv

        env: GazeEnv = CrowdGazeEnv(config.scenes, max_persons=config.agent.max_persons, sim_seed=config.pool_seed,
                                    **config.env)
    else:
        env_class = GazeMOEnv if config.method == "mol" else GazeEnv
        env = env_class(config.scenes, sim_seed=config.pool_seed, **config.env)
    if config.protocol == "held-out":
        check_held_out(env.trials)
    return env


class _Run:
    """The episode bookkeeping of one run: env, exploration, the records."""

    def __init__(self, config: TrainConfig, index: int = 0) -> None:
        self.config = config
        self.index = index
        self.env = make_env(config)
        self.vector = config.method == "mol"
        self.exploration = make_exploration(config.exploration)
        self.records: dict[str, list] = {k: [] for k in ("epsilon", "tau", "steps", "success", "resets", "test_scene", "return")}
        self.total_steps = 0
        self.obs: np.ndarray | None = None
        self._ep_steps = 0
        self._ep_return = 0.0
        self._recent: deque[int] = deque(maxlen=RECENT)
        self._recent_first: deque[int] = deque(maxlen=RECENT)
        self._recent_steps: deque[int] = deque(maxlen=RECENT)
        self._reset_episodes = 0
        self._first = True
        self.start = time.perf_counter()

    @property
    def done(self) -> bool:
        c = self.config
        return len(self.records["steps"]) >= c.episodes or (c.max_steps is not None and self.total_steps >= c.max_steps)

    def begin(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self.config.seed if self._first else None)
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
        self.exploration.after_step(self._ep_steps, goal_reached=bool(terminated))
        return next_obs, reward, bool(terminated), bool(truncated)

    def end(self, terminated: bool) -> None:
        expl = self.exploration
        expl.end_episode(goal_reached=terminated)
        rec = self.records
        rec["epsilon"].append(expl.epsilons[-1])  # epsilon at the start of the episode
        rec["tau"].append(expl.thresholds[-1])  # the habituation threshold in force
        rec["steps"].append(self._ep_steps)
        rec["success"].append(bool(terminated))
        resets = expl.resets_per_episode[-1]
        rec["resets"].append(resets)
        self._reset_episodes += resets > 0
        rec["test_scene"].append(self.env.trial.source == "test")
        rec["return"].append(float(self._ep_return))
        self._recent.append(1 if terminated else 0)
        self._recent_first.append(1 if terminated and self._ep_steps == 1 else 0)  # success at step 1
        self._recent_steps.append(self._ep_steps)

    def progress(self) -> Progress:
        expl = self.exploration
        return Progress(
            run=self.index, name=self.config.name, episode=len(self.records["steps"]),
            episodes=self.config.episodes, steps=self.total_steps, epsilon=expl.epsilon,
            reset_episodes=self._reset_episodes,
            recent_success=sum(self._recent) / len(self._recent) if self._recent else 0.0,
            elapsed=time.perf_counter() - self.start,
            recent_first_correct=sum(self._recent_first) / len(self._recent_first) if self._recent_first else 0.0,
            recent_steps=sum(self._recent_steps) / len(self._recent_steps) if self._recent_steps else 0.0,
        )

    def result(self, agent: Any, wall: float, batched_with: int = 1) -> TrainResult:
        rec = self.records
        n = len(rec["steps"])
        resets = np.asarray(rec["resets"], dtype=np.int64)
        test = np.asarray(rec["test_scene"], dtype=bool)
        success = np.asarray(rec["success"], dtype=bool)
        totals = {
            "episodes": n,
            "steps": self.total_steps,
            "successes": int(success.sum()),
            "success_rate": float(success.mean()) if n else 0.0,
            "recent_success_rate": float(success[-RECENT:].mean()) if n else 0.0,
            "mean_steps": float(np.mean(rec["steps"])) if n else 0.0,
            "reset_episodes": int((resets > 0).sum()),
            "reset_episodes_test": int(((resets > 0) & test).sum()),
            "reset_episodes_sim": int(((resets > 0) & ~test).sum()),
            "total_resets": int(resets.sum()),
            "test_scene_episodes": int(test.sum()),
            "final_epsilon": float(self.exploration.epsilon),
            "final_tau": int(self.exploration.threshold()),  # AHAB's adapted tau; else the fixed one
            # hand-built stress states that are also training scenes (the empty room without
            # an object is in every pool): docs/design.md#study-protocols
            "stress_in_pool": states_in_pool(self.env.trials, "stress"),
        }
        if isinstance(agent, (DQLAgent, SetQAgent)):
            totals["gradient_steps"] = agent.updates
        timing = {
            "wall_time_s": wall,
            "steps_per_s": self.total_steps / wall if wall > 0 else None,
            "episodes_per_s": n / wall if wall > 0 else None,
            "peak_memory_mb": peak_memory_mb(),
            "batched_with": batched_with,
        }
        return TrainResult(self.config, rec, totals, timing, agent, self.exploration)


def train(config: TrainConfig, progress: Callable[[Progress], None] | None = None) -> TrainResult:
    """Train one run; ``progress`` is called after every episode (it may raise to stop)."""
    limit_threads(1)
    run = _Run(config)
    agent = make_agent(config)
    expl = run.exploration
    start = time.perf_counter()
    while not run.done:
        obs = run.begin()
        while True:
            action = agent.select(obs, expl.epsilon)
            next_obs, reward, terminated, truncated = run.step(action)
            agent.observe(obs, action, reward, next_obs, terminated)
            obs = next_obs
            if terminated or truncated:
                break
            if run.done:  # max_steps reached mid-episode
                break
        if terminated or truncated:
            agent.end_episode()
            run.end(terminated)
            if progress is not None:
                progress(run.progress())
    return run.result(agent, time.perf_counter() - start)


def _batchable(config: TrainConfig) -> bool:
    return config.method == "dql" and config.agent.backend == "numpy"


def train_many(
    configs: Sequence[TrainConfig],
    progress: Callable[[Progress], None] | None = None,
    batch: bool = True,
    max_batch: int | None = None,
) -> list[TrainResult]:
    """Train several runs in this process; results in the order of ``configs``.

    With ``batch``, numpy-backend DQL runs whose agent configs differ only in seed are
    trained in lockstep (at most ``max_batch`` together), each run identical to what
    :func:`train` gives it; the other runs are trained one after another.
    """
    limit_threads(1)
    results: list[TrainResult | None] = [None] * len(configs)
    groups: list[list[int]] = []
    for i, c in enumerate(configs):
        if batch and _batchable(c):
            for g in groups:
                if configs[g[0]].agent.same_learner(c.agent) and (max_batch is None or len(g) < max_batch):
                    g.append(i)
                    break
            else:
                groups.append([i])
        else:
            groups.append([i])
    for g in groups:
        if len(g) == 1:
            wrapped = None
            if progress is not None:
                def wrapped(p: Progress, i: int = g[0]) -> None:
                    progress(replace(p, run=i))
            results[g[0]] = train(configs[g[0]], wrapped)
        else:
            for i, res in zip(g, _train_lockstep([configs[i] for i in g], g, progress)):
                results[i] = res
    return [r for r in results if r is not None]


def _train_lockstep(configs: list[TrainConfig], indices: list[int],
                    progress: Callable[[Progress], None] | None) -> list[TrainResult]:
    """Numpy DQL runs in lockstep: every live run takes one env step per iteration."""
    runs = [_Run(c, i) for c, i in zip(configs, indices)]
    batch = DQLBatch([DQLAgent(c.agent) for c in configs])
    live = list(range(len(runs)))  # run positions, in the batch's row order
    out: list[TrainResult | None] = [None] * len(runs)
    start = time.perf_counter()
    obs = np.stack([runs[k].begin() for k in live])
    while live:
        eps = [runs[k].exploration.epsilon for k in live]
        actions = batch.select(obs, eps)
        steps = [runs[k].step(a) for k, a in zip(live, actions)]
        next_obs = np.stack([s[0] for s in steps])
        batch.observe(obs, actions, [s[1] for s in steps], next_obs, [s[2] for s in steps])
        finished_rows = []
        for row, (k, (nxt, _, terminated, truncated)) in enumerate(zip(live, steps)):
            run = runs[k]
            if terminated or truncated:
                batch.end_episode(row)
                run.end(terminated)
                if progress is not None:
                    progress(run.progress())
                if run.done:
                    finished_rows.append(row)
                else:
                    next_obs[row] = run.begin()
            elif run.done:
                finished_rows.append(row)
        obs = next_obs
        if finished_rows:
            wall = time.perf_counter() - start
            for row, agent in zip(finished_rows, batch.pop(finished_rows)):
                k = live[row]
                out[k] = runs[k].result(agent, wall, batched_with=len(runs))
            keep = [row for row in range(len(live)) if row not in finished_rows]
            live = [live[row] for row in keep]
            obs = obs[keep]
    return [r for r in out if r is not None]


# ------------------------------------------------------------------------------------------
# evaluation and saving
# ------------------------------------------------------------------------------------------
def evaluate_run(result: TrainResult, iterations: int = 20, seed: int | None = None) -> dict[str, Any]:
    """Score the trained agent greedily on the 51 test states and the stress set; stored in the result.

    A copy of the agent is scored, so the agent (and its checkpoint) stay as training left them.
    """
    from rlbam.evaluation import evaluate_run_config

    if result.config.method == "set":
        from rlbam.crowd_evaluation import evaluate_set_run

        result.evaluation = evaluate_set_run(result.agent, iterations=iterations,
                                             seed=result.config.seed if seed is None else seed)
        return result.evaluation
    agent = copy.deepcopy(result.agent)
    # under the run's own profile and scenes (the paper's: the test set, as evaluate), and the stress set
    summary = evaluate_run_config(agent, result.config.to_dict(), iterations=iterations,
                                  seed=result.config.seed if seed is None else seed, stress=True)
    stress = summary["stress"]
    result.evaluation = {"iterations": iterations, "seed": summary["seed"], "scenes": summary["scenes"],
                         "profile": summary["profile"], "overall": summary["overall"],
                         "by_persons": summary["by_persons"], "by_decided_by": summary["by_decided_by"],
                         "stress": {"overall": stress["overall"], "by_decided_by": stress["by_decided_by"]}}
    return result.evaluation


def is_complete(out_dir: str | Path) -> bool:
    """True when ``out_dir`` holds a finished run (its ``DONE`` marker, record and checkpoint)."""
    out = Path(out_dir)
    return all((out / f).is_file() for f in (DONE_FILE, RECORD_FILE, CHECKPOINT_FILE))


def _write_record(path: Path, record: dict[str, Any]) -> None:
    """The run record as compact JSON (one line: ~0.4 MB per 10,000 episodes), atomically."""
    atomic_write_text(path, jsonio.dumps(record, separators=(",", ":")) + "\n")


def series_csv(episodes: dict[str, list]) -> str:
    """Per-episode series as CSV: an ``episode`` column (1-based), ``first_correct`` (the first
    decision was the goal: success in one step) after ``success``, then the series as recorded."""
    columns = dict(episodes)
    if "steps" in columns and "success" in columns:
        columns["first_correct"] = [bool(ok) and n == 1 for ok, n in zip(columns["success"], columns["steps"])]
    names = [k for k in ("epsilon", "steps", "success", "first_correct") if k in columns]
    names += [k for k in columns if k not in names]
    n = len(next(iter(columns.values()), []))

    def cell(v: Any) -> str:
        return str(int(v)) if isinstance(v, (bool, np.bool_)) else repr(float(v)) if isinstance(v, float) else str(v)

    rows = [",".join(["episode", *names])]
    rows += [",".join([str(i + 1), *(cell(columns[k][i]) for k in names)]) for i in range(n)]
    return "\n".join(rows) + "\n"


def save_run(result: TrainResult, out_dir: str | Path) -> Path:
    """Write ``agent.npz``, ``episodes.csv``, ``run.json`` and, last, ``DONE`` into ``out_dir`` (each atomic).

    An old ``DONE`` is removed first, so a run killed while saving never looks complete.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / DONE_FILE).unlink(missing_ok=True)
    result.agent.save(out / CHECKPOINT_FILE)
    atomic_write_text(out / EPISODES_CSV, series_csv(result.episodes))
    _write_record(out / RECORD_FILE, result.record())
    atomic_write_text(out / DONE_FILE, json.dumps({"record": RECORD_FILE, "checkpoint": CHECKPOINT_FILE,
                                                   "name": result.config.name}) + "\n")
    return out


def train_and_save(
    config: TrainConfig,
    out_dir: str | Path,
    progress: Callable[[Progress], None] | None = None,
    evaluate: bool = True,
) -> TrainResult:
    """Train, score (``evaluate``), and save into ``out_dir``; what ``rlbam train`` does.

    A ``DONE`` marker already in ``out_dir`` is removed before training starts, so whatever
    interrupts the run (an exception, Ctrl-C, a kill) leaves nothing that looks complete.
    """
    out = Path(out_dir)
    (out / DONE_FILE).unlink(missing_ok=True)
    result = train(config, progress)
    if evaluate:
        evaluate_run(result)
    save_run(result, out)
    return result


def load_record(out_dir: str | Path) -> dict[str, Any]:
    """The run record of a complete run (raises if the run is not complete)."""
    out = Path(out_dir)
    if not is_complete(out):
        raise FileNotFoundError(f"out: {out} holds no complete run (no {DONE_FILE} marker)")
    return jsonio.load(out / RECORD_FILE)


def load_agent(out_dir: str | Path) -> Any:
    """The trained agent of a complete run."""
    record = load_record(out_dir)
    method = record["config"]["method"]
    return AGENTS[method][0].load(Path(out_dir) / CHECKPOINT_FILE)


__all__ = [
    "METHODS",
    "Progress",
    "TrainConfig",
    "TrainResult",
    "evaluate_run",
    "is_complete",
    "load_agent",
    "load_record",
    "make_agent",
    "make_env",
    "peak_memory_mb",
    "save_run",
    "train",
    "train_and_save",
    "train_many",
]
