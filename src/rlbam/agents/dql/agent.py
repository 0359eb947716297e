"""The DQL agent (one run) and the lockstep batch (R runs with stacked weights), on the replay
learner shell (:mod:`rlbam.agents.replay.shell`) with the numpy fast path or the torch reference."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any, ClassVar, Sequence

import numpy as np

from rlbam.agents.dql.config import DQLConfig
from rlbam.agents.replay.shell import Core, ReplayAgent
from rlbam.agents.dql.fast import NumpyLearner
from rlbam.agents.dql.params import initial_params
from rlbam.agents.dql.reference import TorchLearner
from rlbam.world.observation import OBS_DIM


def _make_learner(config: DQLConfig, R: int = 1) -> NumpyLearner | TorchLearner:
    return NumpyLearner(config, R) if config.backend == "numpy" else TorchLearner(config, R)


class DQLAgent(ReplayAgent):
    """Deep Q-learning on the gaze task (see the package docstring); the verbs are
    :class:`~rlbam.agents.replay.shell.ReplayAgent`'s."""

    name: ClassVar[str] = "dql"
    config_class: ClassVar[type] = DQLConfig
    rng_salt: ClassVar[int] = 0xD01
    portable_fields: ClassVar[tuple[str, ...]] = ("backend", "dtype")
    obs_dim: ClassVar[int] = OBS_DIM  # type: ignore[misc]
    config: DQLConfig

    def __init__(self, config: DQLConfig | None = None) -> None:
        super().__init__(config)

    def new_learner(self) -> NumpyLearner | TorchLearner:
        learner = _make_learner(self.config, 1)
        learner.init_row(0, initial_params(self.config))
        return learner

    def to_policy(self) -> Any:
        """The greedy policy as an :class:`~rlbam.agents.policy_file.MLPPolicy` (numpy only, for the robot)."""
        from rlbam.agents.policy_file import MLPPolicy

        p = self.params()
        return MLPPolicy([p["W1"], p["W2"], p["W3"]], [p["b1"], p["b2"], p["b3"]],
                         meta={"source": "rlbam DQL", "config": asdict(self.config), "steps": self.steps})

    @classmethod
    def load(cls, path: str | Path, backend: str | None = None, **config: Any) -> DQLAgent:
        """An agent restored from :meth:`save`'s file (optionally on another backend; ``config``
        overrides other fields of the saved config)."""
        return super().load(path, **config, **({} if backend is None else {"backend": backend}))

    def __repr__(self) -> str:
        return f"DQLAgent(backend={self.config.backend!r}, seed={self.config.seed}, steps={self.steps}, episodes={self.episodes})"


class DQLBatch:
    """Several numpy-backend DQL runs trained in lockstep with stacked weights.

    Built from fresh (or equally advanced) :class:`DQLAgent` s whose configs differ only in
    the seed. Each run keeps its own generator, replay buffer, episode count and target
    refreshes; one call computes all runs' forward/backward passes and Adam steps. A run
    trained here equals the same run trained alone. The training loop
    (:func:`rlbam.learning.training.train_many`) drives it; :meth:`split` / :meth:`pop` hand back
    ordinary agents.
    """

    def __init__(self, agents: Sequence[DQLAgent]) -> None:
        agents = list(agents)
        if not agents:
            raise ValueError("agents: at least one agent is needed")
        first = agents[0].config
        for agent in agents:
            if agent.config.backend != "numpy":
                raise ValueError(f"backend: only the numpy backend batches runs (got {agent.config.backend!r})")
            if not first.same_learner(agent.config):
                raise ValueError("agents: configs to batch may differ only in seed")
        self.config = first
        self.configs = [a.config for a in agents]
        self.core = Core.concat([a.core for a in agents])
        self.core.config = first

    @property
    def R(self) -> int:
        return self.core.R

    def select(self, obs: np.ndarray, epsilons: Sequence[float]) -> list[int]:
        """Epsilon-greedy action of every run; obs is (R, obs_dim)."""
        return self.core.select(obs, epsilons)

    def observe(self, obs: np.ndarray, actions: Sequence[int], rewards: Sequence[float],
                next_obs: np.ndarray, terminated: Sequence[bool]) -> bool:
        # the flags as they are (bools, or a bool array): stored as 1.0 / 0.0 all the same
        return self.core.observe(obs, actions, rewards, next_obs, terminated)

    def end_episode(self, r: int) -> None:
        self.core.end_episode(r)

    def _agent(self, core: Core, config: DQLConfig) -> DQLAgent:
        core.config = config
        core.learner.config = config
        return DQLAgent.from_core(core)  # type: ignore[return-value]

    def split(self) -> list[DQLAgent]:
        """The runs as separate agents (copies; the batch stays usable)."""
        return [self._agent(self.core.take([r]), self.configs[r]) for r in range(self.R)]

    def pop(self, rows: Sequence[int]) -> list[DQLAgent]:
        """Take the runs ``rows`` out of the batch (as agents); the others go on."""
        rows = sorted(set(int(r) for r in rows))
        out = [self._agent(self.core.take([r]), self.configs[r]) for r in rows]
        keep = [r for r in range(self.R) if r not in rows]
        if keep:
            self.core.keep(keep)
            self.configs = [self.configs[r] for r in keep]
        else:
            self.configs = []
            self.core = None  # type: ignore[assignment]
        return out


__all__ = ["DQLAgent", "DQLBatch"]
