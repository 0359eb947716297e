"""The paper's two non-learning baselines (Sec. V; SPEC 4).

* :class:`RandomPolicy`: uniform over the eight gaze targets (chance level 12.5 %).
* :class:`RuleBasedController`: Eq. 4's S = F + P(d) per present person (no orientation, no
  elicited-attention memory), the object by its joint-attention value, the environment at its
  constant; argmax, ties to the lower slot. It reads the same observation a learner does, so
  under perception noise it sees what the robot perceives.
"""

from __future__ import annotations

import numpy as np

from rlbam.observation import ACT, OBJECT_OFFSET, SLOT_DIM, ZONE
from rlbam.saliency import PAPER, ZONES, SaliencyProfile
from rlbam.scene import ACTIVITIES, MAX_PERSONS, N_ACTIONS, OBJECT

_PASSIVE = ACTIVITIES.index("passive")


class RandomPolicy:
    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> int:
        return int(self.rng.integers(N_ACTIONS))


class RuleBasedController:
    name = "rule-based"

    def __init__(self, profile: SaliencyProfile = PAPER) -> None:
        self.profile = profile
        self._f = np.array([profile.gcs[a] for a in ACTIVITIES])
        self._p = np.array([profile.proxemics[z] for z in ZONES])

    def scores(self, obs: np.ndarray) -> np.ndarray:
        """The controller's weighted saliency of each action (empty slot: -inf)."""
        slots = obs[:OBJECT_OFFSET].reshape(MAX_PERSONS, SLOT_DIM)
        present = slots[:, 0] > 0.5
        act = slots[:, ACT].argmax(axis=1)
        p = self._p[slots[:, ZONE].argmax(axis=1)]
        scores = np.full(N_ACTIONS, -np.inf)
        scores[:MAX_PERSONS] = np.where(present, self._f[act] + p, -np.inf)
        if obs[OBJECT_OFFSET] > 0.5:
            watching = present & (act == _PASSIVE)
            scores[OBJECT] = float(np.sum(p[watching] + self.profile.joint_attention_bonus))
        scores[-1] = self.profile.environment
        return scores

    def act(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.scores(obs)))  # argmax takes the first: ties to the lower slot
