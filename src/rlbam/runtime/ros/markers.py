"""What the ROS node shows in RViz, as plain data (``visualization_msgs/Marker`` fields).

Per tick, on ``/rlbam/markers`` (``visualization_msgs/MarkerArray``, frame ``--base-frame``):

* namespace ``persons``: a cylinder per tracked person (marker id = slot), grey, or orange for
  the chosen target;
* ``labels``: above each person, ``slot N (ros id)``, the cue and the EA the policy saw;
* ``proxemics``: the rings of Hall's zones around the robot (personal 1.2 m, social 3.6 m);
* ``look_at``: a sphere at the look-at point (green from the policy, blue while it holds the
  current target, grey when scanning).

The first marker of every array is a DELETEALL, so that people who left disappear. Numpy-free;
:mod:`rlbam.runtime.ros.bridge` turns each dict into a message.
"""

from __future__ import annotations

import math
from typing import Any

from rlbam.runtime.decision import Decision
from rlbam.world.saliency import PAPER, SaliencyProfile, person_saliency
from rlbam.world.scene import Scene

# visualization_msgs/Marker constants
CYLINDER, SPHERE, LINE_STRIP, TEXT_VIEW_FACING = 3, 2, 4, 9
ADD, DELETEALL = 0, 3

GREY = (0.6, 0.6, 0.6, 0.8)
TARGET = (1.0, 0.5, 0.0, 0.95)
SOURCE_COLOURS = {"policy": (0.1, 0.8, 0.2, 1.0), "hold": (0.2, 0.4, 1.0, 1.0)}
RING_POINTS = 72


def _marker(ns: str, mid: int, kind: int, position, scale, colour, **extra: Any) -> dict[str, Any]:
    return {"ns": ns, "id": mid, "type": kind, "action": ADD, "position": tuple(position), "scale": tuple(scale),
            "colour": tuple(colour), "text": extra.get("text", ""), "points": extra.get("points", [])}


def markers(scene: Scene, decision: Decision, ids: dict[str, int] | None = None,
            profile: SaliencyProfile = PAPER, head_height_m: float = 1.6) -> list[dict[str, Any]]:
    """The markers of one tick: ``scene`` is what the policy saw, ``ids`` the ROS id -> slot table."""
    by_slot = {slot: i for i, slot in (ids or {}).items()}
    out: list[dict[str, Any]] = [{"ns": "", "id": 0, "type": SPHERE, "action": DELETEALL, "position": (0.0, 0.0, 0.0),
                                  "scale": (1.0, 1.0, 1.0), "colour": GREY, "text": "", "points": []}]
    # the object is action scene.max_persons (MAX_PERSONS for the paper's scenes; N for a crowd)
    target_slot = decision.action + 1 if decision.action < scene.max_persons and decision.source in ("policy", "hold") else None
    for p in scene.persons:
        chosen = p.slot == target_slot
        out.append(_marker("persons", p.slot, CYLINDER, (p.x, p.y, head_height_m / 2), (0.4, 0.4, head_height_m),
                           TARGET if chosen else GREY))
        name = f"slot {p.slot}" + (f" ({by_slot[p.slot]})" if p.slot in by_slot else "")
        ea = person_saliency(p, profile).ea
        out.append(_marker("labels", p.slot, TEXT_VIEW_FACING, (p.x, p.y, head_height_m + 0.35), (0.0, 0.0, 0.18),
                           TARGET if chosen else (1.0, 1.0, 1.0, 1.0),
                           text=f"{name}{' <- gaze' if chosen else ''}\n{p.activity}  EA {ea:.0f}"))
    for k, (zone, radius) in enumerate((("personal", profile.personal_limit_m), ("social", profile.social_limit_m))):
        ring = [(radius * math.cos(a), radius * math.sin(a), 0.0)
                for a in (2 * math.pi * i / RING_POINTS for i in range(RING_POINTS + 1))]
        out.append(_marker("proxemics", k, LINE_STRIP, (0.0, 0.0, 0.0), (0.02, 0.0, 0.0),
                           (0.9, 0.9, 0.2, 0.6) if zone == "personal" else (0.2, 0.9, 0.9, 0.5), points=ring))
    out.append(_marker("look_at", 0, SPHERE, decision.look_at, (0.15, 0.15, 0.15),
                       SOURCE_COLOURS.get(decision.source, GREY)))
    return out
