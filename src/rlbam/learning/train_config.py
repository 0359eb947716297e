"""A training run's settings: :class:`TrainConfig` (method, exploration mode, seed, episodes, the
study protocol and its training scenes, the scene pool, the learner's and the exploration's
configs, the env's arguments), checked when made, each error naming the field and the value.
What :mod:`rlbam.learning.training` trains and every run record carries (docs/design.md#run-records)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from rlbam.agents.registry import learner_spec
from rlbam.files.checks import check_int
from rlbam.world.data.draw import RUN_SEED_LIMIT
from rlbam.envs import SOURCES
from rlbam.learning.exploration import MODES, ExplorationConfig
from rlbam.files.run_record import run_name
from rlbam.world.training_scenes import HELD_OUT_PROTOCOLS, check_hard_shares, check_pool

#: The study protocols (docs/design.md#study-protocols): the training scenes each allows, the
#: first its default. ``held-out`` never trains on a test state; ``seen`` is the earlier mix;
#: ``held-out-2000`` is ``held-out`` on the earlier 2,000-frame pool (docs/design.md#training-scenes).
PROTOCOLS: dict[str, tuple[str, ...]] = {"held-out": ("sim", "file"), "seen": ("mix", "test", "stress", "sim", "file"),
                                         "held-out-2000": ("sim", "file")}
#: The scene pool each protocol trains on unless told (rlbam.world.training_scenes.SCENE_POOLS).
PROTOCOL_POOLS: dict[str, str] = {"held-out": "stratified", "seen": "stratified", "held-out-2000": "pool-2000"}


@dataclass
class TrainConfig:
    """One training run.

    Attributes:
        method: a learner of the registry (``rlbam.agents.registry``): ``"dql"``, ``"vql"``,
            ``"mol"`` or ``"set"`` (the set network on scenes of up to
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
        scene_pool: the simulator frames trained on (docs/design.md#training-scenes):
            ``"stratified"`` (the default; person counts at the test set's shares, distinct
            frames, hard-rule scenes) or ``"pool-2000"`` (the earlier pool; the default, and the
            only choice, of protocol ``held-out-2000``).
        hard_scenes: with ``"stratified"``: the share of each hard-rule scene, e.g.
            ``{"priority": 0.04, "memory": 0.04, ...}`` (default
            :data:`rlbam.world.training_scenes.HARD_SHARES`; a rule left out gets none).
        max_steps: stop after this many env steps even if episodes remain (``None``: no
            limit; benchmarks use it to train for a fixed number of steps).
        agent: the method's config (:class:`DQLConfig`, :class:`VQLConfig` or
            :class:`MOLConfig`; default: that class's defaults).
        exploration: the :class:`ExplorationConfig` (its ``mode`` is always set to ``mode``).
        env: keyword arguments for the env (``mix_fraction``, ``sim_frames``, ``noise``,
            ``t_max``, ...), JSON-serialisable. ``sim_frames`` is the size of the simulator
            pool trained on (default 2,000; ``rlbam train --sim-frames``,
            docs/design.md#what-limits-dql).
    """

    method: str = "dql"
    mode: str = "eps"
    seed: int = 0
    episodes: int = 10_000
    protocol: str = "held-out"
    scenes: str | None = None
    pool_seed: int | None = None
    scene_pool: str | None = None
    hard_scenes: dict[str, float] | None = None
    max_steps: int | None = None
    agent: Any = None
    exploration: ExplorationConfig | None = None
    env: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        spec = learner_spec(self.method)  # ValueError naming the method and the choices
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)} (got {self.mode!r})")
        if self.pool_seed is None:
            self.pool_seed = self.seed
        for name, lo, hi in (("seed", 0, RUN_SEED_LIMIT), ("pool_seed", 0, RUN_SEED_LIMIT), ("episodes", 1, None)):
            bound = f" and < {hi:,}" if hi else ""
            value = check_int(name, getattr(self, name), lo=lo, hi=hi - 1 if hi else None, numpy=True,
                              expected=f"an integer >= {lo}{bound}")
            setattr(self, name, int(value))
        if self.max_steps is not None:
            self.max_steps = int(check_int("max_steps", self.max_steps, lo=1, numpy=True, expected="an integer >= 1 or None"))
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
        if self.scene_pool is None:
            self.scene_pool = PROTOCOL_POOLS[self.protocol]
        self.scene_pool = check_pool(self.scene_pool)
        if self.protocol == "held-out-2000" and self.scene_pool != "pool-2000":
            raise ValueError(f"scene_pool: protocol 'held-out-2000' trains on 'pool-2000' (got {self.scene_pool!r}); "
                             "use protocol 'held-out' for another pool")
        if self.scene_pool == "stratified":
            self.hard_scenes = check_hard_shares(self.hard_scenes)
        elif self.hard_scenes:
            raise ValueError(f"hard_scenes: only the 'stratified' pool holds hard-rule scenes (got {self.hard_scenes!r} "
                             f"with scene_pool {self.scene_pool!r})")
        else:
            self.hard_scenes = None
        if not isinstance(self.env, dict):
            raise ValueError(f"env: must be a dict of env keyword arguments (got {self.env!r})")
        for key in ("scene_pool", "hard_scenes"):
            if key in self.env:
                raise ValueError(f"env.{key}: set it as the run's {key} (TrainConfig.{key})")
        if "sim_frames" in self.env:  # the training pool's size: part of the config, so of its hash
            self.env = {**self.env, "sim_frames": int(check_int("env.sim_frames", self.env["sim_frames"], lo=1, numpy=True,
                                                                 expected="an integer >= 1 (frames in the training pool)"))}
        if "sim_seed" in self.env:
            raise ValueError("env.sim_seed: set the pool's seed with pool_seed (default: the run seed)")
        if "profile" in self.env:  # a profile object or a TOML file travels as its data (docs/design.md#own-saliency-profile)
            from rlbam.world.profile_file import env_settings, resolve_profile

            try:
                profile = resolve_profile(self.env["profile"])
            except ValueError as exc:
                raise ValueError(f"env.{exc}" if str(exc).startswith("profile") else f"env.profile: {exc}") from None
            self.env = {**{k: v for k, v in self.env.items() if k != "profile"}, **env_settings(profile)}
        try:
            json.dumps(self.env)
        except (TypeError, ValueError):
            raise ValueError(f"env: must be JSON data, e.g. noise as a dict (got {self.env!r})") from None
        config_class = spec.config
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
        """The run's name, as its record and the study name it (``dql-hab-s0-held-out``)."""
        return run_name(self.method, self.mode, self.seed, self.protocol)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain JSON data (tuples as lists), what the run record holds."""
        assert self.exploration is not None  # __post_init__ always sets it
        return json.loads(json.dumps({
            "method": self.method, "mode": self.mode, "seed": self.seed, "episodes": self.episodes,
            "protocol": self.protocol, "scenes": self.scenes, "pool_seed": self.pool_seed,
            "scene_pool": self.scene_pool, "hard_scenes": self.hard_scenes, "max_steps": self.max_steps, "agent": asdict(self.agent),
            "exploration": self.exploration.to_dict(), "env": self.env,
        }))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        if "scene_pool" not in data:  # a record from before the stratified pool trained on the earlier one
            data = {**data, "scene_pool": "pool-2000"}
        return cls(**data)


__all__ = ["HELD_OUT_PROTOCOLS", "PROTOCOLS", "PROTOCOL_POOLS", "TrainConfig"]
