"""MOL: multi-objective tabular Q-learning with a vector Q-table over the six objectives of docs/design.md#mols-objectives.

The objectives (``rlbam.envs.gaze.OBJECTIVES``): task success, proximity to target, gaze
direction alignment, social appropriateness, movement smoothness, energy efficiency. The
table is keyed like VQL's; each row is an (8, 6) array, Q_i(s, a) for action a, objective i.

Acting scalarises with the weights w (default equal): the greedy action is
argmax_a w . Q(s, a), ties at random.

Update, for one transition (s, a, r, s') with the vector reward r in [-1, 0]^6:

    a* = argmax_a' w . Q(s', a')                                 (ties at random)
    Q_i(s, a) <- Q_i(s, a) + alpha [r_i + gamma Q_i(s', a*) - Q_i(s, a)]   for i = 1..6

with the same a* for every objective -- the scalarised greedy next action -- so the vector Q
estimates the per-objective returns of the scalarised-greedy policy (rather than six
independent maxima, which no single policy attains). When the step terminated (success)
there is no bootstrap: Q_i(s, a) <- Q_i(s, a) + alpha [r_i - Q_i(s, a)]. A truncation is not
terminal. ``alpha`` defaults to VQL's 0.1 (the paper gives none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from rlbam.agents.tabular import TabularAgent, validate_common
from rlbam.envs.gaze import N_OBJECTIVES
from rlbam.world.scene import N_ACTIONS


@dataclass
class MOLConfig:
    """MOL's settings: VQL's, plus the scalarisation weights of the six objectives."""

    alpha: float = 0.1
    gamma: float = 0.988
    weights: tuple[float, ...] = field(default_factory=lambda: (1.0 / N_OBJECTIVES,) * N_OBJECTIVES)
    init_q: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        validate_common(self)
        try:
            weights = tuple(float(w) for w in self.weights)
        except (TypeError, ValueError):
            raise ValueError(f"weights: must be {N_OBJECTIVES} numbers (got {self.weights!r})") from None
        if len(weights) != N_OBJECTIVES:
            raise ValueError(f"weights: must be {N_OBJECTIVES} numbers, one per objective (got {self.weights!r})")
        if not all(math.isfinite(w) and w >= 0.0 for w in weights) or sum(weights) <= 0.0:
            raise ValueError(f"weights: must be finite, >= 0 and not all 0 (got {self.weights!r})")
        self.weights = weights  # a tuple, also after a JSON round trip gave a list


class MOLAgent(TabularAgent):
    """Vector Q-learning over six objectives, acting on the scalarised Q (see module docstring)."""

    name: ClassVar[str] = "mol"
    config_class: ClassVar[type] = MOLConfig
    row_shape: ClassVar[tuple[int, ...]] = (N_ACTIONS, N_OBJECTIVES)

    def __init__(self, config: MOLConfig | None = None) -> None:
        super().__init__(config)
        self.weights = np.asarray(self.config.weights, dtype=np.float64)
        # every unseen state's scalarised Q (most states a greedy evaluation meets): computed once
        self._default_scalar = self.scalarise(np.full(self.row_shape, self.config.init_q, dtype=np.float64))
        self._default_scalar.flags.writeable = False

    def scalar_q(self, key: int) -> np.ndarray:
        row = self.table.get(key)
        return self._default_scalar.copy() if row is None else self.scalarise(row)

    def scalarise(self, q: np.ndarray) -> np.ndarray:
        """w . Q(s, a) for each action of the (8, 6) vector Q: elementwise products summed in
        objective order, never a BLAS product (whose last bits depend on the BLAS kernel, and
        ties and argmaxes with them: docs/design.md#identical-numbers)."""
        return (q * self.weights).sum(axis=1)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """The scalarised Q, w . Q(s, a) for the 8 actions (float64) -- what acting and the
        confidence metrics read."""
        return self.scalar_q(self.key(obs))

    def vector_q(self, obs: np.ndarray) -> np.ndarray:
        """The (8, 6) vector Q of ``obs`` (a copy)."""
        return self.row(self.key(obs)).copy()

    def observe(
        self,
        obs: np.ndarray,
        action: int,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: bool,
    ) -> np.ndarray:
        """One vector update of Q(obs, action) with the scalarised greedy a*; returns the TD errors."""
        r = np.asarray(reward, dtype=np.float64)
        if r.shape != (N_OBJECTIVES,):
            raise ValueError(f"reward: must be a vector of {N_OBJECTIVES} objectives (got shape {r.shape})")
        row = self.row_for_update(self.key(obs))
        if terminated:
            target = r
        else:
            nxt = self.row(self.key(next_obs))
            a_star = self.greedy(self.scalarise(nxt))
            target = r + self.config.gamma * nxt[a_star]
        td = target - row[action]
        row[action] += self.config.alpha * td
        return td


__all__ = ["MOLAgent", "MOLConfig"]
