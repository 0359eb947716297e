"""A simulated scene as the ROS4HRI messages a robot's perception would publish (transport-free).

``rlbam ros-sim`` publishes these with rospy; the tests write them into ROS 1 and ROS 2 bags
with rosbags. One frame of the simulator (after the perception-noise model) becomes:

* the tracked ids (``hri_msgs/IdsList``): one id per simulated person, kept while the person is
  seen, a fresh id after the person was gone for more than ``forget_s`` (a tracker loses a
  track it does not see);
* ``is_speaking`` per voice (``std_msgs/Bool``; a state, published every frame),
  ``gesture`` WAVING while gesturing, ``expression`` HAPPY while showing an expression (the
  node's tracker derives *entering* and *leaving* from the ids and the motion, as on a robot);
* each person's TF frame ``<prefix><id>`` in the base frame: the person's position at head
  height, the frame's x axis out of the person's front (REP-155), and the object's frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rlbam.runtime.ros.scene import yaw_quaternion
from rlbam.world.scene import Scene

WAVING = 6  # hri_msgs/Gesture.WAVING
HAPPY = "happy"  # hri_msgs/Expression.HAPPY
HEAD_Z = 1.65


@dataclass(frozen=True)
class PerceptionFrame:
    t: float
    tracked: list[str]
    speaking: dict[str, bool]
    gestures: dict[str, int]
    expressions: dict[str, str]
    #: child frame -> (translation, quaternion x y z w), all in the base frame
    transforms: dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]


@dataclass
class SimPerception:
    """Turns simulated scenes, in order, into :class:`PerceptionFrame` s with stable ids."""

    frame_prefix: str = "body_"
    object_frame: str = ""
    forget_s: float = 1.0
    _ids: dict[int, str] = field(default_factory=dict)  # slot -> id
    _last_seen: dict[int, float] = field(default_factory=dict)
    _next: int = 1

    def _id(self, slot: int, t: float) -> str:
        seen = self._last_seen.get(slot)
        if slot not in self._ids or seen is None or t - seen > self.forget_s:
            self._ids[slot] = f"sim{self._next}"
            self._next += 1
        self._last_seen[slot] = t
        return self._ids[slot]

    def frame(self, scene: Scene) -> PerceptionFrame:
        tracked, speaking, gestures, expressions, transforms = [], {}, {}, {}, {}
        for p in sorted(scene.persons, key=lambda p: p.slot):
            pid = self._id(p.slot, scene.t)
            tracked.append(pid)
            speaking[pid] = p.activity == "speaking"
            if p.activity == "gesturing":
                gestures[pid] = WAVING
            if p.activity == "expression":
                expressions[pid] = HAPPY
            # facing the robot turned by theta (positive: the robot on the person's left)
            yaw = math.atan2(-p.y, -p.x) - math.radians(p.theta_deg)
            transforms[self.frame_prefix + pid] = ((p.x, p.y, HEAD_Z), yaw_quaternion(yaw))
        if self.object_frame and scene.object is not None:
            transforms[self.object_frame] = ((scene.object.x, scene.object.y, 0.8), (0.0, 0.0, 0.0, 1.0))
        return PerceptionFrame(scene.t, tracked, speaking, gestures, expressions, transforms)
