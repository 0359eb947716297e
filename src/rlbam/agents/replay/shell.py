"""The shell every replay-based deep Q learner shares (DQL, and the crowd set network):
experience replay, a target network refreshed every N episodes, epsilon-greedy acting with
ties at random, one gradient step per env step after warm-up, and the checkpoint.

A learner supplies the network: an object with ``q(X)`` ((R, n, obs_dim) -> (R, n, actions)),
``update(X, A, R, Xn, D)`` (one gradient step per run on a sampled batch), ``sync_target(r)``,
``t`` (gradient steps taken) and ``get_state(r)`` / ``set_state(r, state)`` (the weights, the
target weights and Adam's moments in the canonical layout, ``W`` as [in, out]: see
docs/design.md#checkpoints). :class:`ReplayAgent` wraps R = 1 of them as a
:class:`~rlbam.agents.base.Learner`; :class:`~rlbam.agents.dql.DQLBatch` drives R in lockstep.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import asdict
from typing import Any, ClassVar, Sequence

import numpy as np

from rlbam.agents.checkpoint import Checkpointed
from rlbam.agents.replay.buffer import Replay
from rlbam.agents.replay.threads import limit_threads
from rlbam.agents.policy import greedy_random_ties
from rlbam.world.scene import N_ACTIONS


# ------------------------------------------------------------------------------------------
# the lockstep core shared by the single agent and the batch
# ------------------------------------------------------------------------------------------
class Core:
    """R runs of a replay learner in lockstep: the learner, the replay, and per run a generator and
    an episode count."""

    def __init__(self, config: Any, learner: Any, replay: Replay, rngs: list[np.random.Generator],
                 episodes: list[int], steps: int, explore: Callable[[np.random.Generator, np.ndarray], int] | None = None) -> None:
        self.config = config
        self.learner = learner
        self.replay = replay
        self.rngs = rngs
        self.episodes = episodes
        self.steps = steps  # env steps observed per run (lockstep: the same for all)
        self.R = len(rngs)
        # the exploratory action (rng, obs row) -> action; None: uniform over the 8 gaze targets
        self.explore = explore

    def greedy(self, r: int, q: np.ndarray) -> int:
        """argmax with ties at random (the run's generator), never towards the lowest index."""
        return greedy_random_ties(q, self.rngs[r])

    def select(self, obs: np.ndarray, epsilons: Sequence[float]) -> list[int]:
        """Epsilon-greedy actions of the R runs for their observations obs (R, obs_dim)."""
        actions: list[int] = [0] * self.R
        greedy_rows = []
        for r, (rng, eps) in enumerate(zip(self.rngs, epsilons)):
            if rng.random() < eps:
                actions[r] = int(rng.integers(N_ACTIONS)) if self.explore is None else self.explore(rng, obs[r])
            else:
                greedy_rows.append(r)
        if greedy_rows:
            X = np.asarray(obs, dtype=self.replay.dtype)[:, None, :]
            q_best = getattr(self.learner, "q_best", None)  # the numpy DQL learner's compiled tail
            if q_best is not None:
                q, best_actions, tied = q_best(X)
            else:
                q = self.learner.q(X)[:, 0]
                best = q.argmax(axis=1)
                tied = (np.count_nonzero(q == q[np.arange(self.R), best][:, None], axis=1) > 1).tolist()
                best_actions = best.tolist()  # Python ints, read once
            for r in greedy_rows:
                actions[r] = self.greedy(r, q[r]) if tied[r] else best_actions[r]
        return actions

    def observe(self, obs: np.ndarray, actions: Any, rewards: Any, next_obs: np.ndarray, dones: Any) -> bool:
        """Store one transition per run; take a gradient step when due. True if one was taken."""
        self.replay.add(obs, actions, rewards, next_obs, dones)
        self.steps += 1
        cfg = self.config
        # warm-up counts what the buffer holds (the same as steps in a fresh run), so that an
        # agent reloaded without its replay refills the buffer before it trains again
        if self.replay.size >= cfg.warmup_steps and self.steps % cfg.train_every == 0:
            self.learner.update(*self.replay.sample(self.rngs, cfg.batch_size))
            return True
        return False

    def end_episode(self, r: int) -> None:
        self.episodes[r] += 1
        if self.episodes[r] % self.config.target_every_episodes == 0:
            self.learner.sync_target(r)

    def take(self, rows: Sequence[int]) -> Core:
        rows = list(rows)
        return Core(self.config, self.learner.take(rows), self.replay.take(rows),
                     [self.rngs[r] for r in rows], [self.episodes[r] for r in rows], self.steps, self.explore)

    def keep(self, rows: Sequence[int]) -> None:
        """Keep only the runs ``rows`` (ascending), in place: :meth:`take`'s runs without
        copying the replay buffers (:meth:`Replay.keep`)."""
        rows = list(rows)
        self.learner = self.learner.take(rows)
        self.replay.keep(rows)
        self.rngs = [self.rngs[r] for r in rows]
        self.episodes = [self.episodes[r] for r in rows]
        self.R = len(rows)

    @classmethod
    def concat(cls, cores: Sequence[Core]) -> Core:
        if len({c.steps for c in cores}) != 1:
            raise ValueError("agents: runs to batch must have observed the same number of steps")
        return cls(cores[0].config, type(cores[0].learner).concat([c.learner for c in cores]),
                   Replay.concat([c.replay for c in cores]),
                   [rng for c in cores for rng in c.rngs], [e for c in cores for e in c.episodes],
                   cores[0].steps)


# ------------------------------------------------------------------------------------------
# the agent shell
# ------------------------------------------------------------------------------------------
class ReplayAgent(Checkpointed):
    """One replay-based deep Q learner (R = 1 of :class:`Core`): the verbs of
    :class:`~rlbam.agents.base.Learner`.

    Verbs: :meth:`act` (greedy, ties at random), :meth:`q_values`, :meth:`select`
    (epsilon-greedy), :meth:`observe` (store a transition, train), :meth:`end_episode`
    (counts episodes, refreshes the target network every N), :meth:`state_dict` /
    :meth:`load_state_dict`, :meth:`save` / :meth:`load` (docs/design.md#checkpoints).

    A subclass sets ``name``, ``config_class`` and ``rng_salt`` (its generator is seeded with
    ``[seed, rng_salt]``) and implements :meth:`new_learner` and :attr:`obs_dim`; it may
    override :meth:`_explore` (the exploratory action; default uniform over the 8 targets).
    """

    name: ClassVar[str]
    config_class: ClassVar[type]
    rng_salt: ClassVar[int]
    #: config fields a checkpoint may be loaded with changed (DQL: the backend and the dtype)
    portable_fields: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: Any = None) -> None:
        self.config = config if config is not None else self.config_class()
        if not isinstance(self.config, self.config_class):
            raise TypeError(f"config: expected {self.config_class.__name__} (got {type(self.config).__name__})")
        limit_threads(1)
        config = self.config
        self.core = Core(config, self.new_learner(), self._new_replay(),
                           [np.random.default_rng([config.seed, self.rng_salt])], [0], 0, self.explorer())

    # -- what a subclass supplies ----------------------------------------------------------
    def new_learner(self) -> Any:
        """A fresh network of one run, at the config's initial weights."""
        raise NotImplementedError

    @property
    def obs_dim(self) -> int:
        raise NotImplementedError

    @property
    def _dtype(self) -> np.dtype:
        return np.dtype(getattr(self.config, "dtype", "float32"))

    def _new_replay(self) -> Replay:
        return Replay(self.config.buffer_size, 1, self._dtype, dim=self.obs_dim)

    def explorer(self) -> Callable[[np.random.Generator, np.ndarray], int] | None:
        """The exploratory action (generator, observation) -> action; None: uniform over the 8."""
        return None

    @classmethod
    def from_core(cls, core: Core) -> ReplayAgent:
        agent = cls.__new__(cls)
        agent.config = core.config
        agent.core = core
        return agent

    # -- introspection ---------------------------------------------------------------------
    @property
    def rng(self) -> np.random.Generator:
        return self.core.rngs[0]

    @property
    def steps(self) -> int:
        """Transitions observed."""
        return self.core.steps

    @property
    def episodes(self) -> int:
        """Episodes ended."""
        return self.core.episodes[0]

    @property
    def updates(self) -> int:
        """Gradient steps taken."""
        return self.core.learner.t

    def training_totals(self) -> dict[str, Any]:
        """What the run's totals record of this learner: its gradient steps."""
        return {"gradient_steps": self.updates}

    def params(self) -> dict[str, np.ndarray]:
        """The online network's weights (W as [in, out]), copies."""
        return self.core.learner.get_state(0)["params"]

    # -- acting ----------------------------------------------------------------------------
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) for the actions (float64)."""
        x = np.asarray(obs, dtype=self.core.replay.dtype).reshape(1, 1, self.obs_dim)
        return self.core.learner.q(x)[0, 0].astype(np.float64)

    def q_values_batch(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of many observations (n, obs_dim) -> (n, actions), float64."""
        x = np.asarray(obs, dtype=self.core.replay.dtype).reshape(1, -1, self.obs_dim)
        return self.core.learner.q(x)[0].astype(np.float64)

    def greedy(self, q: np.ndarray) -> int:
        """The greedy action for Q-values ``q`` (from :meth:`q_values`); ties at random."""
        return self.core.greedy(0, np.asarray(q))

    def act(self, obs: np.ndarray) -> int:
        """The greedy action; ties break at random with the agent's generator."""
        x = np.asarray(obs, dtype=self.core.replay.dtype).reshape(1, 1, self.obs_dim)
        return self.core.greedy(0, self.core.learner.q(x)[0, 0])

    def select(self, obs: np.ndarray, epsilon: float) -> int:
        """Epsilon-greedy: an exploratory action with probability ``epsilon``, else greedy."""
        return self.core.select(np.asarray(obs).reshape(1, self.obs_dim), (epsilon,))[0]

    # -- learning --------------------------------------------------------------------------
    def observe(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool) -> bool:
        """Store the transition; one gradient step per env step after warm-up. A truncated
        step is stored with ``terminated=False`` (it bootstraps). True if a step was taken."""
        return self.core.observe(
            np.asarray(obs).reshape(1, self.obs_dim), (int(action),), (float(reward),),
            np.asarray(next_obs).reshape(1, self.obs_dim), (1.0 if terminated else 0.0,),
        )

    def end_episode(self) -> None:
        """Count the episode; refresh the target network every ``target_every_episodes``."""
        self.core.end_episode(0)

    # -- checkpoints -----------------------------------------------------------------------
    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        """The agent as numpy arrays and plain Python (backend-independent layout).

        Without ``include_replay`` the replay buffer is left out (a checkpoint to act from
        and to evaluate; training resumed from it starts with an empty buffer).
        """
        core = self.core
        state: dict[str, Any] = {
            "agent": self.name,
            "config": asdict(self.config),
            **core.learner.get_state(0),
            "steps": core.steps,
            "episodes": core.episodes[0],
            "rng": copy.deepcopy(core.rngs[0].bit_generator.state),
        }
        if include_replay:
            state["replay"] = core.replay.get_state(0)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the fields of ``portable_fields`` may differ,
        the other settings must match)."""
        if state.get("agent") != self.name:
            raise ValueError(f"agent: the state is of {state.get('agent')!r}, not {self.name!r}")
        saved = self.config_class(**state["config"])
        mine = {k: v for k, v in asdict(self.config).items() if k not in self.portable_fields}
        theirs = {k: v for k, v in asdict(saved).items() if k not in self.portable_fields}
        if mine != theirs:
            raise ValueError(f"config: the saved agent's config {saved!r} differs from {self.config!r}")
        core = self.core
        core.learner.set_state(0, state)
        core.steps = int(state["steps"])
        core.episodes[0] = int(state["episodes"])
        core.rngs[0].bit_generator.state = copy.deepcopy(state["rng"])
        if "replay" in state:
            core.replay.set_state(0, state["replay"])
        else:
            core.replay = self._new_replay()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(seed={self.config.seed}, steps={self.steps}, episodes={self.episodes})"


__all__ = ["ReplayAgent"]
