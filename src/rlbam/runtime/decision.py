"""One gaze decision: the policy's target, where to look, and whether a human should check it.

The decision carries the two confidence signals the paper validates on ARI (Sec. VI.C):
softmax confidence at the chosen action and the Q-margin (best minus second best). A decision
is flagged for oversight when confidence < 0.60 or margin < 1.5 (both settable).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from rlbam.confidence import confidence_and_margin
from rlbam.observation import GAZE_OFFSET, encode_scene
from rlbam.saliency import PAPER, SaliencyProfile
from rlbam.scene import ENVIRONMENT, OBJECT, TARGETS, Scene


class QPolicy(Protocol):
    def q_values(self, obs: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class OversightConfig:
    """Flag a decision for human oversight below these (paper Sec. VI.C: 0.60 and 1.5)."""

    min_confidence: float = 0.60
    min_margin: float = 1.5

    def __post_init__(self) -> None:
        c, m = self.min_confidence, self.min_margin
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not 0.0 <= c <= 1.0:
            raise ValueError(f"min_confidence: must be a number in [0, 1] (got {c!r})")
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (math.isfinite(m) and m >= 0):
            raise ValueError(f"min_margin: must be a number >= 0 (got {m!r})")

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


def look_at_point(scene: Scene, action: int, config: LookAtConfig = LookAtConfig(), azimuth_deg: float = 0.0) -> tuple[float, float, float]:
    """The point in the robot frame that gazing at ``action`` means.

    A person's face, the object's top, or, for the environment (and an empty slot), a point
    ``environment_distance_m`` ahead at ``azimuth_deg`` (the scanning gaze).
    """
    if action < OBJECT:
        person = scene.person(action + 1)
        if person is not None:
            return (person.x, person.y, config.head_height_m)
    elif action == OBJECT and scene.object is not None:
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


def usable_q(q: np.ndarray) -> bool:
    """Q-values a decision can rest on: one real, finite value per target."""
    return q.shape == (len(TARGETS),) and np.isrealobj(q) and bool(np.isfinite(q).all())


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
        self.gaze = ENVIRONMENT

    def q_values(self, scene: Scene) -> np.ndarray:
        """The policy's Q-values on ``scene`` with the current gaze (as in training)."""
        obs = encode_scene(scene, self.profile)
        obs[GAZE_OFFSET + self.gaze] = 1.0
        return np.asarray(self.policy.q_values(obs))

    def decide(self, scene: Scene) -> Decision:
        q = self.q_values(scene)
        if not usable_q(q):
            return self.invalid_q(scene)
        return self.commit(scene, q, int(np.argmax(q)))

    def commit(self, scene: Scene, q: np.ndarray, action: int) -> Decision:
        """The decision to look at ``action`` (the policy's argmax of ``q``, or a held target)."""
        proposal = int(np.argmax(q))
        confidence, margin = confidence_and_margin(q, action)
        flagged = self.oversight.flags(confidence, margin)
        self.gaze = action
        return Decision(scene.t, TARGETS[action], action, look_at_point(scene, action, self.look_at),
                        confidence, margin, flagged, "policy" if action == proposal else "hold", TARGETS[proposal])

    def invalid_q(self, scene: Scene) -> Decision:
        """No usable Q-values (NaN, infinite, wrong shape): the scanning gaze, flagged for a human
        (docs/design.md#non-finite-q-values)."""
        self.gaze = ENVIRONMENT
        return Decision(scene.t, "environment", ENVIRONMENT, look_at_point(Scene(), ENVIRONMENT, self.look_at),
                        None, None, True, "invalid_q")

    def fallback(self, t: float, why: str, scan_azimuth_deg: float = 0.0, scene: Scene | None = None) -> Decision:
        """The environment/scanning gaze when there is nobody to look at or no fresh perception."""
        self.gaze = ENVIRONMENT
        point = look_at_point(scene or Scene(), ENVIRONMENT, self.look_at, scan_azimuth_deg)
        return Decision(t, "environment", ENVIRONMENT, point, None, None, False, why)
