"""Perception noise: what a Kinect would report of a true scene (docs/design.md#perception-noise).

The paper attributes about 2.5 of the 4.9 points lost from simulation to the real robot to
"sensor noise and perception errors" (Sec. VI.C). This model makes those errors explicit and
settable, one source at a time: missed detections, noisy distance, confused social cues and
noisy body orientation. All are zero by default: the noise-free setting returns the true
scene. :meth:`PerceptionNoise.with_only` isolates one source, for decomposing the sim-to-real
gap.

What is *not* perturbed: the elicited-attention memory (EAM) of a person passes through as
it is, and so do the object, the gaze and the time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from rlbam.files.checks import check_number
from rlbam.world.scene import ACTIVITIES, Person, Scene, wrap_deg

#: The noise sources, in the order their random numbers are drawn for each person.
NOISE_SOURCES: tuple[str, ...] = ("miss_rate", "distance_sigma_m", "activity_confusion", "orientation_sigma_deg")
_RATES = ("miss_rate", "activity_confusion")
#: A noisy distance never puts a person closer than this (nor behind the robot).
MIN_DISTANCE_M = 0.05


def _wrap_deg(deg: float) -> float:
    """Into [-180, 180), in 1/64-degree steps so that the scene parser's own wrap leaves the
    value exactly as it is (a JSON round trip gives the same theta)."""
    return wrap_deg(round(deg * 64.0) / 64.0)


@dataclass(frozen=True)
class PerceptionNoise:
    """A Kinect-like perception model.

    * ``miss_rate``: probability that a present person is not detected in a frame;
    * ``distance_sigma_m``: SD of Gaussian noise on a person's radial distance (the direction
      from the robot is kept, so the proxemic zone may change but not the bearing);
    * ``activity_confusion``: probability that the social cue is read as another one, drawn
      uniformly from the rest (``passive`` only when the scene has an object, since joint
      attention needs something to attend to);
    * ``orientation_sigma_deg``: SD of Gaussian noise on theta (re-wrapped into [-180, 180)).
    """

    miss_rate: float = 0.0
    distance_sigma_m: float = 0.0
    activity_confusion: float = 0.0
    orientation_sigma_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in NOISE_SOURCES:
            value = getattr(self, name)
            check_number(name, value, numpy=True)
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite (got {value!r})")
            if name in _RATES and not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}: must be a probability in [0, 1] (got {value!r})")
            if name not in _RATES and value < 0.0:
                raise ValueError(f"{name}: must be >= 0 (got {value!r})")
            object.__setattr__(self, name, float(value))

    @property
    def is_zero(self) -> bool:
        """True for the noise-free setting (every source off)."""
        return all(getattr(self, name) == 0.0 for name in NOISE_SOURCES)

    def with_only(self, name: str) -> PerceptionNoise:
        """A copy keeping source ``name`` and setting every other source to zero."""
        if name not in NOISE_SOURCES:
            raise ValueError(f"name: unknown noise source {name!r}; valid: {', '.join(NOISE_SOURCES)}")
        return PerceptionNoise(**{name: getattr(self, name)})

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PerceptionNoise:
        """Build from a mapping; missing sources are zero, unknown keys are rejected."""
        if not isinstance(data, Mapping):
            raise ValueError(f"perception noise: must be a mapping of {', '.join(NOISE_SOURCES)} (got {data!r})")
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ValueError(f"{key}: unknown noise source; valid: {', '.join(NOISE_SOURCES)}")
        return cls(**dict(data))

    def describe(self) -> str:
        """A short text such as ``miss_rate=0.1, orientation_sigma_deg=15`` ('none' if zero)."""
        on = [f"{name}={getattr(self, name):g}" for name in NOISE_SOURCES if getattr(self, name) != 0.0]
        return ", ".join(on) if on else "none"

    def perceive(self, scene: Scene, rng: np.random.Generator) -> Scene:
        """The scene as perceived: a new :class:`Scene` (the zero model returns ``scene`` itself
        and draws no random numbers, so noise-free runs are unaffected by this call)."""
        if self.is_zero:
            return scene
        confusable = ACTIVITIES if scene.object is not None else tuple(a for a in ACTIVITIES if a != "passive")
        perceived: list[Person] = []
        for person in scene.persons:
            # Each source draws only when it is on, so one source's draws do not depend on
            # whether another is enabled (beyond the shared generator's position).
            if self.miss_rate > 0.0 and rng.random() < self.miss_rate:
                continue
            x, y = person.x, person.y
            if self.distance_sigma_m > 0.0:
                d = person.distance
                noisy = max(MIN_DISTANCE_M, d + rng.normal(0.0, self.distance_sigma_m))
                if d > 0.0:
                    x, y = x * noisy / d, y * noisy / d
                else:  # no direction to keep: the person is put straight ahead
                    x, y = noisy, 0.0
            activity = person.activity
            if self.activity_confusion > 0.0 and rng.random() < self.activity_confusion:
                others = [a for a in confusable if a != activity]
                activity = others[int(rng.integers(len(others)))]
            theta = person.theta_deg
            if self.orientation_sigma_deg > 0.0:
                theta = _wrap_deg(theta + rng.normal(0.0, self.orientation_sigma_deg))
            perceived.append(replace(person, x=float(x), y=float(y), activity=activity, theta_deg=float(theta)))
        return Scene(persons=tuple(perceived), object=scene.object, gaze=scene.gaze, t=scene.t,
                     max_persons=scene.max_persons)


NOISE_FREE = PerceptionNoise()
