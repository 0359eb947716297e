"""The learner contract: what training, evaluation, the study and export may use of a learner.

A learner is a thin piece on top of one common layer (as in Stable-Baselines3): the training
loop (``rlbam.learning.training``) owns episodes, exploration and records; the learner only picks
actions and learns from transitions. Every learner (DQL, VQL, MOL, the crowd set network)
implements :class:`Learner`; the lockstep loop drives them through :class:`LearnerBatch`
(DQL stacks the weights of its rows, the others run their rows one after another in
:class:`OneByOne`). Which class serves which method is the registry's
(:mod:`rlbam.agents.registry`); nothing outside ``rlbam.agents`` names a learner class.

The baselines (random, the rule-based controllers) are :class:`~rlbam.agents.policy.Policy`
objects: they act, they do not learn.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Learner(Protocol):
    """A gaze learner: the verbs the training loop calls (docs/design.md#learners).

    ``select`` explores (epsilon-greedy under the schedule the loop owns), ``act`` and
    ``q_values`` are greedy, ``greedy(q)`` is the action ``act`` takes for those Q-values (ties
    at random), ``observe`` learns from one transition (truncation bootstraps, so
    ``terminated`` is the goal only), ``end_episode`` closes an episode.
    ``training_totals`` adds the learner's own counters to a run's totals (DQL and the set
    network: ``{"gradient_steps": n}``; the tabular learners: nothing).

    ``save`` writes one ``rlbam-checkpoint/1`` file (docs/design.md#checkpoints) that ``load``
    restores exactly: the same Q-values and the same next actions (the generator's state is
    in it). With ``include_replay=True`` the replay buffer is in it too (learners without one
    ignore the flag), and training continues exactly as the saved learner's would: the same
    updates. ``state_dict`` / ``load_state_dict`` are the same state in memory (numpy arrays
    and plain Python, the learner's name under ``"agent"`` and its config under ``"config"``).
    """

    name: ClassVar[str]
    config_class: ClassVar[type]
    config: Any

    def select(self, obs: np.ndarray, epsilon: float) -> int: ...

    def observe(self, obs: np.ndarray, action: int, reward: Any, next_obs: np.ndarray, terminated: bool) -> Any: ...

    def end_episode(self) -> None: ...

    def act(self, obs: np.ndarray) -> int: ...

    def q_values(self, obs: np.ndarray) -> np.ndarray: ...

    def greedy(self, q: np.ndarray) -> int: ...

    def training_totals(self) -> dict[str, Any]: ...

    def state_dict(self, include_replay: bool = False) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def save(self, path: str | Path, include_replay: bool = False) -> Path: ...

    @classmethod
    def load(cls, path: str | Path) -> Learner: ...


class LearnerBatch(Protocol):
    """R learners advanced together, one row each (the lockstep loop's view of them)."""

    @property
    def R(self) -> int: ...

    def select(self, obs: np.ndarray, epsilons: Sequence[float]) -> list[int]: ...

    def observe(self, obs: np.ndarray, actions: Sequence[int], rewards: Sequence[Any], next_obs: np.ndarray,
                dones: Sequence[bool]) -> Any: ...

    def end_episode(self, r: int) -> None: ...

    def pop(self, rows: Sequence[int]) -> list[Learner]: ...


class OneByOne:
    """The batch of learners that do not share weights: each row is its own learner, stepped in
    row order (the same calls, in the same order, as training each alone)."""

    def __init__(self, learners: Sequence[Learner]) -> None:
        self.learners = list(learners)

    @property
    def R(self) -> int:
        return len(self.learners)

    # One row is the common case (every tabular run trains alone) and a tabular step costs
    # ~17 us, so it skips the zips.
    def select(self, obs: np.ndarray, epsilons: Sequence[float]) -> list[int]:
        if len(self.learners) == 1:
            return [self.learners[0].select(obs[0], epsilons[0])]
        return [lr.select(o, e) for lr, o, e in zip(self.learners, obs, epsilons)]

    def observe(self, obs: np.ndarray, actions: Sequence[int], rewards: Sequence[Any], next_obs: np.ndarray,
                dones: Sequence[bool]) -> None:
        if len(self.learners) == 1:
            self.learners[0].observe(obs[0], actions[0], rewards[0], next_obs[0], dones[0])
            return
        for lr, o, a, r, n, d in zip(self.learners, obs, actions, rewards, next_obs, dones):
            lr.observe(o, a, r, n, d)

    def end_episode(self, r: int) -> None:
        self.learners[r].end_episode()

    def pop(self, rows: Sequence[int]) -> list[Learner]:
        out = [self.learners[r] for r in rows]
        self.learners = [lr for i, lr in enumerate(self.learners) if i not in set(rows)]
        return out


__all__ = ["Learner", "LearnerBatch", "OneByOne"]
