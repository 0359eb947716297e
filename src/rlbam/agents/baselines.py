"""The paper's non-learning baselines (Sec. V; docs/design.md#rule-based-controllers).

* :class:`RandomPolicy`: uniform over the eight gaze targets (chance level 12.5 %).
* :class:`RuleBasedController` (``rule-based``): the paper's "deterministic weighted saliency
  function" that "cannot handle ... temporal reasoning": elicited attention without its memory
  term, F + P(d) + O(theta) per present person, the object by its joint-attention value, the
  environment at its constant; the ground truth's tie rules (earlier cue in Table I, then the
  nearer target, then the lower slot); immediate.
* :class:`SOnlyController` (``rule-based-s``): Eq. 4's S = F + P(d) alone (no orientation, no
  memory), argmax with ties to the lower slot: the project's first controller, kept for
  comparison.

Both controllers read the same observation a learner does, so under perception noise they see
what the robot perceives. :class:`CrowdRuleBasedController` is the paper's controller reading
the set network's tokens, for scenes of more than six persons (docs/design.md#crowds-beyond-six).

Every baseline is a :class:`~rlbam.agents.policy.Policy` (a ``name`` and ``act``); none is a
:class:`~rlbam.agents.base.Learner`: they do not learn, and they have no Q-values, so
evaluation gives them no confidence metrics (docs/design.md#learners).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from rlbam.world import tokens as tk
from rlbam.world.observation import ACT, D_MAX, DIST, OBJECT_OFFSET, ORIENT, SLOT_DIM, ZONE
from rlbam.world.saliency import ORIENTATION_LEVELS, PAPER, ZONES, SaliencyProfile
from rlbam.world.scene import ACTIVITIES, MAX_PERSONS, N_ACTIONS, OBJECT

_PASSIVE = ACTIVITIES.index("passive")


class RandomPolicy:
    """Uniform over the eight gaze targets, from its own seeded generator (chance: 12.5 %)."""

    name: ClassVar[str] = "random"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> int:
        return int(self.rng.integers(N_ACTIONS))


class _SaliencyTables:
    """The profile's saliency tables as arrays indexed like the observation's one-hots: the
    activity's GCS value F, the zone's proxemics P(d), the orientation's O(theta)."""

    def __init__(self, profile: SaliencyProfile = PAPER) -> None:
        self.profile = profile
        self._f = np.array([profile.gcs[a] for a in ACTIVITIES])
        self._p = np.array([profile.proxemics[z] for z in ZONES])
        self._o = np.array([profile.orientation[o] for o in ORIENTATION_LEVELS])


class SOnlyController(_SaliencyTables):
    """Eq. 4's S = F + P(d) per person, the object's joint attention, the environment; ties to
    the lower slot (``rule-based-s``)."""

    name: ClassVar[str] = "rule-based-s"
    use_orientation: ClassVar[bool] = False
    #: ``act`` is a function of the observation alone (Policy): evaluation asks it once per observation
    deterministic: ClassVar[bool] = True

    def scores(self, obs: np.ndarray) -> np.ndarray:
        """The controller's weighted saliency of each action (empty slot: -inf)."""
        slots = obs[:OBJECT_OFFSET].reshape(MAX_PERSONS, SLOT_DIM)
        present = slots[:, 0] > 0.5
        act = slots[:, ACT].argmax(axis=1)
        p = self._p[slots[:, ZONE].argmax(axis=1)]
        person = self._f[act] + p
        if self.use_orientation:
            person = person + self._o[slots[:, ORIENT].argmax(axis=1)]
        scores = np.full(N_ACTIONS, -np.inf)
        scores[:MAX_PERSONS] = np.where(present, person, -np.inf)
        if obs[OBJECT_OFFSET] > 0.5:
            watching = present & (act == _PASSIVE)
            scores[OBJECT] = float(np.sum(p[watching] + self.profile.joint_attention_bonus))
        scores[-1] = self.profile.environment
        return scores

    def act(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.scores(obs)))  # argmax takes the first: ties to the lower slot


class RuleBasedController(SOnlyController):
    """The paper's rule-based controller: EA without the memory term, F + P(d) + O(theta), with
    the ground truth's tie rules (``rule-based``)."""

    name: ClassVar[str] = "rule-based"
    use_orientation: ClassVar[bool] = True

    def act(self, obs: np.ndarray) -> int:
        scores = self.scores(obs)
        slots = obs[:OBJECT_OFFSET].reshape(MAX_PERSONS, SLOT_DIM)
        act = slots[:, ACT].argmax(axis=1)
        prio = self.profile.cue_priority
        rest = prio("environment")  # every cue outside Table I's order ranks here
        keys = []
        for a in np.flatnonzero(np.isfinite(scores)):
            if a < MAX_PERSONS:
                cue, distance = prio(ACTIVITIES[act[a]]), float(slots[a, DIST]) * D_MAX
            elif a == OBJECT:
                cue, distance = prio("passive"), float(obs[OBJECT_OFFSET + 2]) * D_MAX
            else:
                cue, distance = rest, np.inf
            # the same order as rlbam.world.saliency's ground truth: EA, cue priority, distance, slot
            keys.append((-round(float(scores[a]), 9), cue, distance, int(a)))
        return min(keys)[3]


class CrowdRuleBasedController(_SaliencyTables):
    """The paper's rule-based controller (:class:`RuleBasedController`) reading token
    observations (:mod:`rlbam.world.tokens`) instead of the 131-vector, so that it scores scenes of
    any number of persons (docs/design.md#crowds-beyond-six): F + P(d) + O(theta) per present
    person, the object's joint attention, the environment's constant; the ground truth's tie
    rules with the slot order given by the token order. On the paper's 8 targets it chooses
    what :class:`RuleBasedController` chooses (a test checks it on the test sets)."""

    name: ClassVar[str] = "rule-based"
    deterministic: ClassVar[bool] = True  # as RuleBasedController's

    def __init__(self, profile: SaliencyProfile = PAPER) -> None:
        super().__init__(profile)

        def at(part: slice | int) -> slice | int:  # an observation-slot index -> its token index
            if isinstance(part, slice):
                return slice(tk.PERSON.start + part.start - 1, tk.PERSON.start + part.stop - 1)
            return tk.PERSON.start + part - 1

        self._act, self._zone, self._orient, self._dist = at(ACT), at(ZONE), at(ORIENT), at(DIST)

    def scores(self, obs: np.ndarray) -> np.ndarray:
        """The controller's weighted saliency of each target (absent: -inf)."""
        tokens = tk.as_tokens(obs)
        present = tk.present_mask(tokens)
        person = (tokens[:, tk.KIND_PERSON] > 0.5) & present
        act = tokens[:, self._act].argmax(axis=1)
        p = self._p[tokens[:, self._zone].argmax(axis=1)]
        scores = np.where(person, self._f[act] + p + self._o[tokens[:, self._orient].argmax(axis=1)], -np.inf)
        obj, env = len(tokens) - 2, len(tokens) - 1
        if present[obj]:
            watching = person & (act == _PASSIVE)
            scores[obj] = float(np.sum(p[watching] + self.profile.joint_attention_bonus))
        scores[env] = self.profile.environment
        return scores

    def act(self, obs: np.ndarray) -> int:
        scores = self.scores(obs)
        tokens = tk.as_tokens(obs)
        act = tokens[:, self._act].argmax(axis=1)
        prio = self.profile.cue_priority
        obj = len(tokens) - 2
        keys = []
        for a in np.flatnonzero(np.isfinite(scores)):
            if a < obj:
                cue, distance = prio(ACTIVITIES[act[a]]), float(tokens[a, self._dist]) * D_MAX
            elif a == obj:
                cue, distance = prio("passive"), float(tokens[a, tk.OBJECT_DIST]) * D_MAX
            else:
                cue, distance = prio("environment"), np.inf
            keys.append((-round(float(scores[a]), 9), cue, distance, int(a)))
        return min(keys)[3]
