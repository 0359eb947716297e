"""Elicited-Attention (EA) saliency: which target deserves the robot's gaze (paper Eq. 3-4).

EA = F + P(d) + O(theta) + EAM for a person, where

* F is the Gaze Control Score of the social cue (paper Table I),
* P(d) is the proxemics value of the person's zone (Hall: personal / social / public),
* O(theta) rewards a person who faces the robot,
* EAM is the elicited-attention memory of a cue that just ended.

The object's saliency is joint attention: P(d) + bonus for every person looking at it
(activity ``passive``). The environment is worth a constant. The ground-truth target is the
EA argmax with SPEC 2's tie rules. All numbers live in one :class:`SaliencyProfile` so that a
lab can swap the paper's tables for its own (e.g. another culture's gaze norms).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from rlbam.scene import ACTIVITIES, Person, Scene

ZONES: tuple[str, ...] = ("personal", "social", "public")
ORIENTATION_LEVELS: tuple[str, ...] = ("facing", "turned", "away")


def _frozen(mapping: Mapping[str, float]) -> Mapping[str, float]:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True)
class SaliencyProfile:
    """Every table of the EA model. The default is the paper's (SPEC 1-2)."""

    name: str = "paper"
    #: Gaze Control Score F per activity (paper Table I; idle and passive are ours).
    gcs: Mapping[str, float] = field(
        default_factory=lambda: _frozen(
            {
                "entering": 100.0,
                "speaking": 100.0,
                "gesturing": 65.0,
                "leaving": 55.0,
                "expression": 45.0,
                "idle": 0.0,
                "passive": 0.0,
            }
        )
    )
    #: Tie order of cues (paper Table I's priority column); the rest come after.
    priority: tuple[str, ...] = ("entering", "speaking", "gesturing", "leaving", "expression")
    #: Proxemics P(d) per zone (paper), and Hall's zone limits in metres.
    proxemics: Mapping[str, float] = field(
        default_factory=lambda: _frozen({"personal": 1000.0, "social": 100.0, "public": 10.0})
    )
    personal_limit_m: float = 1.2
    social_limit_m: float = 3.6
    #: O(theta): facing |theta| < facing_deg, turned |theta| < turned_deg, else away.
    orientation: Mapping[str, float] = field(
        default_factory=lambda: _frozen({"facing": 30.0, "turned": 10.0, "away": 0.0})
    )
    facing_deg: float = 30.0
    turned_deg: float = 90.0
    #: The object's joint-attention bonus per attending person, on top of that person's P(d).
    joint_attention_bonus: float = 50.0
    #: Saliency of the environment (the scanning gaze of an empty room).
    environment: float = 5.0
    #: Elicited-attention memory fades by this factor per 30 Hz frame.
    eam_decay: float = 0.9

    def __post_init__(self) -> None:
        missing = [a for a in ACTIVITIES if a not in self.gcs]
        if missing:
            raise ValueError(f"profile {self.name!r}: gcs has no value for {', '.join(missing)}")
        for table, keys in ((self.proxemics, ZONES), (self.orientation, ORIENTATION_LEVELS)):
            absent = [k for k in keys if k not in table]
            if absent:
                raise ValueError(f"profile {self.name!r}: missing {', '.join(absent)}")
        if not 0 < self.personal_limit_m < self.social_limit_m:
            raise ValueError(f"profile {self.name!r}: need 0 < personal_limit_m < social_limit_m")
        if not 0 < self.facing_deg <= self.turned_deg <= 180:
            raise ValueError(f"profile {self.name!r}: need 0 < facing_deg <= turned_deg <= 180")
        object.__setattr__(self, "gcs", _frozen(self.gcs))
        object.__setattr__(self, "proxemics", _frozen(self.proxemics))
        object.__setattr__(self, "orientation", _frozen(self.orientation))
        # Derived once (not fields): the scales that normalise F and P(d) in observations and
        # in the multi-objective rewards.
        object.__setattr__(self, "gcs_max", max(self.gcs.values()) or 1.0)
        object.__setattr__(self, "proxemics_max", max(self.proxemics.values()) or 1.0)

    # -- the terms of Eq. 3 ------------------------------------------------------------
    def zone(self, distance: float) -> str:
        """Hall's proxemic zone of a distance: personal < 1.2 m <= social < 3.6 m <= public."""
        if distance < self.personal_limit_m:
            return "personal"
        if distance < self.social_limit_m:
            return "social"
        return "public"

    def proxemics_value(self, distance: float) -> float:
        return self.proxemics[self.zone(distance)]

    def orientation_level(self, theta_deg: float) -> str:
        a = abs(theta_deg)
        if a < self.facing_deg:
            return "facing"
        if a < self.turned_deg:
            return "turned"
        return "away"

    def orientation_value(self, theta_deg: float) -> float:
        return self.orientation[self.orientation_level(theta_deg)]

    def cue_priority(self, activity: str) -> int:
        """Rank of a cue in Table I's order; every other activity ranks after them all."""
        try:
            return self.priority.index(activity)
        except ValueError:
            return len(self.priority)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key in self.__dataclass_fields__:
            value = getattr(self, key)
            out[key] = dict(value) if isinstance(value, Mapping) else value
        return out


PAPER = SaliencyProfile()
PROFILES: dict[str, SaliencyProfile] = {"paper": PAPER}


def get_profile(name: str | SaliencyProfile) -> SaliencyProfile:
    if isinstance(name, SaliencyProfile):
        return name
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"profile: unknown profile {name!r}; known: {', '.join(PROFILES)}") from None


# ------------------------------------------------------------------------------ saliency


@dataclass(frozen=True)
class TargetSaliency:
    """One target's EA and its terms (F, P, O, EAM; the object's joint-attention count)."""

    target: str
    action: int
    ea: float
    f: float = 0.0
    p: float = 0.0
    o: float = 0.0
    eam: float = 0.0
    attending: int = 0
    distance: float = math.inf
    cue: str = ""
    present: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {
            "target": self.target,
            "ea": self.ea,
            "F": self.f,
            "P": self.p,
            "O": self.o,
            "EAM": self.eam,
            "attending": self.attending,
            "distance": None if math.isinf(self.distance) else self.distance,
            "cue": self.cue,
            "present": self.present,
        }


def person_saliency(person: Person, profile: SaliencyProfile = PAPER) -> TargetSaliency:
    f = profile.gcs[person.activity]
    p = profile.proxemics_value(person.distance)
    o = profile.orientation_value(person.theta_deg)
    return TargetSaliency(
        target=person.target,
        action=person.slot - 1,
        ea=f + p + o + person.eam,
        f=f,
        p=p,
        o=o,
        eam=person.eam,
        distance=person.distance,
        cue=person.activity,
    )


def reward_core(person: Person, profile: SaliencyProfile = PAPER) -> float:
    """Eq. 4's S = F + P(d): the paper's reward core (15 distinct values)."""
    return profile.gcs[person.activity] + profile.proxemics_value(person.distance)


def object_saliency(scene: Scene, profile: SaliencyProfile = PAPER) -> TargetSaliency:
    """Joint attention: P(d) + bonus for every present person looking at the object."""
    obj_action = scene.object_action  # OBJECT for the paper's six slots
    if scene.object is None:
        return TargetSaliency("object", obj_action, 0.0, present=False)
    watchers = [p for p in scene.persons if p.activity == "passive"]
    value = sum((profile.proxemics_value(p.distance) + profile.joint_attention_bonus for p in watchers), 0.0)
    return TargetSaliency(
        "object", obj_action, value, attending=len(watchers), distance=scene.object.distance, cue="passive"
    )


def saliencies(scene: Scene, profile: SaliencyProfile = PAPER) -> list[TargetSaliency]:
    """EA of all targets in action order (an empty slot: EA 0, not present): eight for the
    paper's scenes, N + 2 for a crowd scene of N slots (docs/design.md#crowds-beyond-six)."""
    out: list[TargetSaliency] = []
    for slot in range(1, scene.max_persons + 1):
        person = scene.person(slot)
        if person is None:
            out.append(TargetSaliency(f"person{slot}", slot - 1, 0.0, present=False))
        else:
            out.append(person_saliency(person, profile))
    out.append(object_saliency(scene, profile))
    out.append(TargetSaliency("environment", scene.environment_action, profile.environment, cue="environment"))
    return out


def _tie_key(s: TargetSaliency, profile: SaliencyProfile) -> tuple[float, int, float, int]:
    # Round EA so that float noise in EAM does not decide a tie the tables call equal.
    return (-round(s.ea, 9), profile.cue_priority(s.cue), s.distance, s.action)


def ranking(scene: Scene, profile: SaliencyProfile = PAPER) -> list[TargetSaliency]:
    """Candidate targets (present persons, the object if any, the environment), best first.

    Ties go to the cue earlier in Table I's priority order, then the nearer target, then the
    lower slot (SPEC 2).
    """
    return sorted((s for s in saliencies(scene, profile) if s.present), key=lambda s: _tie_key(s, profile))


def best(sal: list[TargetSaliency], profile: SaliencyProfile = PAPER) -> TargetSaliency:
    """The ground-truth target among already computed :func:`saliencies` (SPEC 2's ties)."""
    return min((s for s in sal if s.present), key=lambda s: _tie_key(s, profile))


def ground_truth(scene: Scene, profile: SaliencyProfile = PAPER) -> int:
    """Action index of the elicited-attention target (the EA argmax with SPEC 2's ties)."""
    return ranking(scene, profile)[0].action


def ea_vector(scene: Scene, profile: SaliencyProfile = PAPER) -> list[float]:
    """EA of each action (0 for an empty slot or an absent object)."""
    return [s.ea for s in saliencies(scene, profile)]


def deciding_factor(scene: Scene, profile: SaliencyProfile = PAPER) -> str:
    """What decided the ground truth, for test-state categories and the baselines' report.

    ``priority`` / ``distance`` / ``slot``: the top two tie on EA and that rule broke it.
    ``eam`` / ``orientation``: the winner by Eq. 4's S alone (no memory, no orientation)
    is another target, and adding that term changed it. ``ea`` otherwise.
    """
    ranked = ranking(scene, profile)
    if len(ranked) > 1 and round(ranked[0].ea, 9) == round(ranked[1].ea, 9):
        a, b = ranked[0], ranked[1]
        if profile.cue_priority(a.cue) != profile.cue_priority(b.cue):
            return "priority"
        if a.distance != b.distance:
            return "distance"
        return "slot"
    winner = ranked[0]
    # Eq. 4's core alone, then with the orientation term added: which one flips the winner?
    without_o_eam = _argmax_with(scene, profile, use_o=False, use_eam=False)
    if without_o_eam == winner.action:
        return "ea"
    if _argmax_with(scene, profile, use_o=False, use_eam=True) == winner.action:
        return "eam"
    return "orientation"


def _argmax_with(scene: Scene, profile: SaliencyProfile, *, use_o: bool, use_eam: bool) -> int:
    cands = []
    for s in ranking(scene, profile):
        ea = s.ea
        if s.action < scene.object_action:
            ea = s.f + s.p + (s.o if use_o else 0.0) + (s.eam if use_eam else 0.0)
        cands.append((-round(ea, 9), s.action))
    return min(cands)[1]


def update_eam(prev_eam: float, prev_f: float, f: float, decay: float = PAPER.eam_decay) -> float:
    """EAM(t) = max(decay * EAM(t-1), F(t-1) - F(t)): what an ended cue was worth, fading."""
    return max(decay * prev_eam, prev_f - f, 0.0)
