"""One gaze decision: the policy's target, where to look, and whether a human should check it.

The decision carries the two confidence signals the paper validates on ARI (Sec. VI.C):
softmax confidence at the chosen action and the Q-margin (best minus second best). A decision
is flagged for oversight when confidence < :data:`MIN_CONFIDENCE` (0.60) or margin <
:data:`MIN_MARGIN` (1.5), the paper's thresholds; both settable.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from rlbam.files.checks import check_number
from rlbam.agents.confidence import confidence_and_margin
from rlbam.world.observation import GAZE_OFFSET, encode_scene
from rlbam.world.saliency import PAPER, SaliencyProfile
from rlbam.world.scene import MAX_PERSONS, TARGETS, Scene


class QPolicy(Protocol):
    def q_values(self, obs: np.ndarray) -> np.ndarray: ...


#: The paper's oversight thresholds (Sec. VI.C): a decision needs a human look below this
#: softmax confidence at the chosen target ...
MIN_CONFIDENCE = 0.60
#: ... or below this Q-margin (best minus second-best Q).
MIN_MARGIN = 1.5


@dataclass(frozen=True)
class OversightConfig:
    """Flag a decision for human oversight below these (default: the paper's, Sec. VI.C)."""

    min_confidence: float = MIN_CONFIDENCE
    min_margin: float = MIN_MARGIN

    def __post_init__(self) -> None:
        check_number("min_confidence", self.min_confidence, 0.0, 1.0)
        check_number("min_margin", self.min_margin, 0.0, finite=True)

    def flags(self, confidence: float | None, margin: float | None) -> bool:
        """True when a decision needs a human look; a decision without Q-values is never flagged."""
        if confidence is None:
            return False
        return confidence < self.min_confidence or (margin is not None and margin < self.min_margin)


@dataclass(frozen=True)
class LookAtConfig:
    """Heights of what the robot looks at, in the robot frame (metres above its base)."""

    head_height_m: float = 1.6  # a standing person's face
    object_height_m: float = 0.8  # a table top
    environment_distance_m: float = 3.0  # the scanning gaze looks this far ahead
    environment_height_m: float = 1.5


@dataclass(frozen=True)
class Decision:
    """What the runtime emits every tick."""

    t: float
    target: str
    action: int
    look_at: tuple[float, float, float]  # robot frame: x forward, y left, z up
    confidence: float | None
    margin: float | None
    oversight: bool
    #: "policy" (the policy's choice), "hold" (the policy prefers ``proposal`` but the gaze
    #: stability rule keeps the current target), why the policy was not asked: "empty",
    #: "stale" (docs/design.md#gaze-stability), or "invalid_q": its Q-values were not finite
    #: (docs/design.md#non-finite-q-values).
    source: str
    #: The policy's own choice (its Q argmax); None when it was not asked.
    proposal: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["look_at"] = [round(v, 4) for v in self.look_at]
        return out


def look_at_point(scene: Scene, action: int, config: LookAtConfig = LookAtConfig(), azimuth_deg: float = 0.0,
                  max_persons: int = MAX_PERSONS) -> tuple[float, float, float]:
    """The point in the robot frame that gazing at ``action`` means.

    A person's face, the object's top, or, for the environment (and an empty slot), a point
    ``environment_distance_m`` ahead at ``azimuth_deg`` (the scanning gaze). ``max_persons``:
    the policy's N, so that the object is action N (docs/design.md#crowds-beyond-six).
    """
    obj = max_persons  # OBJECT for the paper's six slots
    if action < obj:
        person = scene.person(action + 1)
        if person is not None:
            return (person.x, person.y, config.head_height_m)
    elif action == obj and scene.object is not None:
        return (scene.object.x, scene.object.y, config.object_height_m)
    a = math.radians(azimuth_deg)
    d = config.environment_distance_m
    return (d * math.cos(a), d * math.sin(a), config.environment_height_m)


#: Why a decision was made, in the order statistics list them.
DECISION_SOURCES: tuple[str, ...] = ("policy", "hold", "empty", "stale")
#: The decision record, one schema for ``rlbam run`` and the ROS node: :meth:`Decision.to_dict`'s
#: fields, then what only the ROS node knows (its tick count, the ROS time stamp, the robot frame
#: of ``look_at``, the ROS id of a person target, the id -> slot table and the age of the
#: perception in seconds).
DECISION_FIELDS: tuple[str, ...] = ("t", "target", "action", "look_at", "confidence", "margin", "oversight",
                                    "source", "proposal")
ROBOT_FIELDS: tuple[str, ...] = ("tick", "stamp", "frame_id", "target_id", "ids", "age_s")


def usable_q(q: np.ndarray, absent: np.ndarray | None = None) -> bool:
    """Q-values a decision can rest on: one real, finite value per target. ``absent`` (a
    masked policy, the set network: docs/design.md#crowds-beyond-six) marks the targets whose
    Q must be -inf instead; then there is one value per target of the policy (N + 2)."""
    if absent is None and type(q) is np.ndarray and q.dtype == np.float64:
        # every MLP decision: 8 floats, checked in Python at a fraction of numpy's per-call cost
        return q.shape == (len(TARGETS),) and all(map(math.isfinite, q.tolist()))
    n = len(TARGETS) if absent is None else len(absent)
    if q.shape != (n,) or not np.isrealobj(q):
        return False
    if absent is None:
        return bool(np.isfinite(q).all())
    return bool(np.where(absent, np.isneginf(q), np.isfinite(q)).all())


class GazeDecider:
    """Turns a perceived scene into a :class:`Decision` with an exported policy.

    The observation is the scene plus the current gaze (the previous decision), exactly as
    in training.
    """

    def __init__(
        self,
        policy: QPolicy,
        *,
        profile: SaliencyProfile = PAPER,
        oversight: OversightConfig = OversightConfig(),
        look_at: LookAtConfig = LookAtConfig(),
    ) -> None:
        self.policy = policy
        self.profile = profile
        self.oversight = oversight
        self.look_at = look_at
        # A policy with its own encoder (the set network, docs/design.md#crowds-beyond-six)
        # reads scenes of up to its N persons and names N + 2 targets; the MLP the paper's 8.
        self._encode = getattr(policy, "encode", None)
        self.targets: tuple[str, ...] = tuple(getattr(policy, "targets", TARGETS))
        self.max_persons = len(self.targets) - 2
        self.environment = len(self.targets) - 1
        self.gaze = self.environment

    def q_values(self, scene: Scene) -> np.ndarray:
        """The policy's Q-values on ``scene`` with the current gaze (as in training)."""
        if self._encode is not None:
            obs = self._encode(scene, self.gaze, self.profile)
        else:
            obs = encode_scene(scene, self.profile)
            obs[GAZE_OFFSET + self.gaze] = 1.0
        return np.asarray(self.policy.q_values(obs))

    def usable(self, q: np.ndarray, scene: Scene) -> bool:
        """:func:`usable_q` for this policy: a set network's absent targets are -inf."""
        if self._encode is None:
            return usable_q(q)
        absent = np.ones(len(self.targets), dtype=bool)
        absent[[p.slot - 1 for p in scene.persons]] = False
        absent[self.max_persons] = scene.object is None
        absent[self.environment] = False
        return usable_q(q, absent)

    def decide(self, scene: Scene) -> Decision:
        q = self.q_values(scene)
        if not self.usable(q, scene):
            return self.invalid_q(scene)
        proposal = int(q.argmax())
        return self.commit(scene, q, proposal, proposal)

    def commit(self, scene: Scene, q: np.ndarray, action: int, proposal: int | None = None) -> Decision:
        """The decision to look at ``action`` (the policy's argmax of ``q``, or a held target);
        ``proposal``: that argmax, when the caller has it already."""
        if proposal is None:
            proposal = int(q.argmax())
        confidence, margin = confidence_and_margin(q, action)
        flagged = self.oversight.flags(confidence, margin)
        self.gaze = action
        return Decision(scene.t, self.targets[action], action,
                        look_at_point(scene, action, self.look_at, max_persons=self.max_persons),
                        confidence, margin, flagged, "policy" if action == proposal else "hold",
                        self.targets[proposal])

    def invalid_q(self, scene: Scene, scan_azimuth_deg: float = 0.0) -> Decision:
        """No usable Q-values (NaN, infinite, wrong shape): the scanning gaze at the sweep's
        ``scan_azimuth_deg``, flagged for a human (docs/design.md#non-finite-q-values)."""
        self.gaze = self.environment
        return Decision(scene.t, "environment", self.environment,
                        look_at_point(Scene(), self.environment, self.look_at, scan_azimuth_deg, self.max_persons),
                        None, None, True, "invalid_q")

    def fallback(self, t: float, why: str, scan_azimuth_deg: float = 0.0, scene: Scene | None = None) -> Decision:
        """The environment/scanning gaze when there is nobody to look at or no fresh perception."""
        self.gaze = self.environment
        point = look_at_point(scene or Scene(), self.environment, self.look_at, scan_azimuth_deg, self.max_persons)
        return Decision(t, "environment", self.environment, point, None, None, False, why)
