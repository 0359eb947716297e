"""VQL: tabular Q-learning on the discretised state of docs/design.md#tabular-key (paper, Eq. 1; alpha 0.1, gamma 0.988).

    Q(s, a) <- Q(s, a) + alpha [r + gamma max_a' Q(s', a') - Q(s, a)]

with no bootstrap term when the step terminated (success). A truncation is not terminal:
the update bootstraps through it (docs/design.md#the-trial-and-its-reward).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rlbam.agents.tabular import TabularAgent, validate_common


@dataclass
class VQLConfig:
    """VQL's settings (paper: alpha 0.1, gamma 0.988); ``init_q`` for unseen states."""

    alpha: float = 0.1
    gamma: float = 0.988
    init_q: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        validate_common(self)


class VQLAgent(TabularAgent):
    """Tabular Q-learning (Eq. 1) with a Q-table keyed by ``tabular_key(obs)``."""

    name: ClassVar[str] = "vql"
    config_class: ClassVar[type] = VQLConfig

    def __init__(self, config: VQLConfig | None = None) -> None:
        super().__init__(config)

    def scalar_q(self, key: int) -> np.ndarray:
        return self.row(key)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(s, .) for the 8 gaze actions (float64, a copy)."""
        return self.row(self.key(obs)).copy()

    def observe(
        self,
        obs: np.ndarray,
        action: int,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
    ) -> float:
        """One Eq. 1 update of Q(obs, action); returns the TD error before the step."""
        row = self.row_for_update(self.key(obs))
        target = float(reward)
        if not terminated:
            target += self.config.gamma * float(self.row(self.key(next_obs)).max())
        td = target - row[action]
        row[action] += self.config.alpha * td
        return float(td)


__all__ = ["VQLAgent", "VQLConfig"]
