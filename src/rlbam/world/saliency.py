"""Elicited-Attention (EA) saliency: which target deserves the robot's gaze (paper Eq. 3-4).

EA = F + P(d) + O(theta) + EAM for a person, where

* F is the Gaze Control Score of the social cue (paper Table I),
* P(d) is the proxemics value of the person's zone (Hall: personal / social / public),
* O(theta) rewards a person who faces the robot,
* EAM is the elicited-attention memory of a cue that just ended.

The object's saliency is joint attention: P(d) + bonus for every person looking at it
(activity ``passive``). The environment is worth a constant. The ground-truth target is the
EA argmax with the tie rules (docs/design.md#tie-rules). All numbers live in one :class:`SaliencyProfile` so that a
lab can swap the paper's tables for its own (e.g. another culture's gaze norms).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

from rlbam.files.checks import check_number
from rlbam.world.scene import ACTIVITIES, Person, Scene

ZONES: tuple[str, ...] = ("personal", "social", "public")
ORIENTATION_LEVELS: tuple[str, ...] = ("facing", "turned", "away")
#: The paper's frame rate: perception, the simulator and the robot's decisions (30 Hz); a
#: profile's EAM decay is per frame at this rate.
RATE_HZ = 30.0


def _frozen(mapping: Mapping[str, float]) -> Mapping[str, float]:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True)
class SaliencyProfile:
    """Every table of the EA model. The default is the paper's (Table I, Eq. 3-4; docs/design.md#the-scene)."""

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
    #: Elicited-attention memory fades by this factor per frame at RATE_HZ (30 Hz).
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

    # Derived once (not fields): the scales that normalise F and P(d) in observations and in
    # the multi-objective rewards.
    @cached_property
    def gcs_max(self) -> float:
        return max(self.gcs.values()) or 1.0

    @cached_property
    def proxemics_max(self) -> float:
        return max(self.proxemics.values()) or 1.0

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

# -- culture-specific profiles (docs/design.md#culture-specific-profiles) ------------------
# The paper's tables encode Western gaze norms (its Sec. VII). These two follow the contact /
# non-contact distinction of cross-cultural proxemics; each changes the zone limits and the
# facing term O(facing) only, the rest is the paper's. Their numbers are our choices: the cited
# studies give qualitative directions, not EA values.

LOW_CONTACT = SaliencyProfile(
    name="low-contact",
    personal_limit_m=1.5,
    social_limit_m=4.0,
    orientation={"facing": 15.0, "turned": 10.0, "away": 0.0},
)
"""Non-contact (low-contact) norms: a wider personal zone and a weaker facing term.

* Personal zone to 1.5 m, social to 4.0 m (paper 1.2 / 3.6 m): people of non-contact cultures
  keep larger interpersonal distances (E. T. Hall, *The Hidden Dimension*, 1966; O. M. Watson,
  *Proxemic Behavior: A Cross-Cultural Study*, 1970; A. Sorokowska et al., "Preferred
  interpersonal distances: a global comparison", J. Cross-Cultural Psychology 48(4), 2017, found
  preferred distances to vary widely across 42 countries), so a person at 1.3 m is already close
  and claims the robot's attention as the paper's personal zone does.
* O(facing) 15 (paper 30): sustained direct gaze is less expected and may read as confrontational.
  Watson found non-contact cultures less direct in body orientation and gaze; H. Akechi et al.,
  "Attention to eye contact in the West and East: autonomic responses and evaluative ratings",
  PLoS ONE 8(3), 2013, found East Asian participants to rate a direct gaze as angrier, less
  approachable and more unpleasant than Western participants did; A. McCarthy et al., "Cultural
  display rules drive eye gaze during thinking", J. Cross-Cultural Psychology 37(6), 2006, found
  Japanese participants to avert their gaze more. Facing the robot is then a weaker bid for its
  gaze than a social cue.
"""

HIGH_CONTACT = SaliencyProfile(
    name="high-contact",
    personal_limit_m=0.9,
    social_limit_m=3.0,
    orientation={"facing": 45.0, "turned": 10.0, "away": 0.0},
)
"""Contact (high-contact) norms: a narrower personal zone and a stronger facing term.

* Personal zone to 0.9 m, social to 3.0 m (paper 1.2 / 3.6 m): people of contact cultures stand
  closer as a matter of course (Hall 1966; Watson 1970; the spread of preferred distances in
  Sorokowska et al. 2017), so a person at 1.0 m is at an ordinary conversational distance, not
  an intrusion that outranks every cue.
* O(facing) 45 (paper 30): Watson found contact cultures to face each other more directly and
  to look at each other more; a person facing the robot expects their gaze to be met, so facing
  weighs more against the social cues.
"""

PROFILES: dict[str, SaliencyProfile] = {"paper": PAPER, "low-contact": LOW_CONTACT, "high-contact": HIGH_CONTACT}

#: Why each named profile is as it is, in one line (help texts, reports, ``rlbam profiles --list``);
#: its numbers are in the profile itself (:func:`profile_summary`).
PROFILE_NOTES: dict[str, str] = {
    "paper": "the paper's tables (Western gaze norms)",
    "low-contact": "non-contact cultures: larger interpersonal distances, sustained direct gaze less expected "
                   "(Hall 1966; Watson 1970; Sorokowska et al. 2017; Akechi et al. 2013; McCarthy et al. 2006)",
    "high-contact": "contact cultures: closer distances, more direct orientation and gaze "
                    "(Hall 1966; Watson 1970; Sorokowska et al. 2017)",
}


def profile_summary(profile: SaliencyProfile) -> str:
    """The zone limits and orientation values of a profile, in one line."""
    o = profile.orientation
    return (f"personal < {profile.personal_limit_m:g} m, social < {profile.social_limit_m:g} m, "
            f"O facing / turned / away {o['facing']:g} / {o['turned']:g} / {o['away']:g}")

# The tables a profile's data may hold, and the keys each must have (docs/design.md#own-saliency-profile).
_TABLE_KEYS: dict[str, tuple[str, ...]] = {"gcs": ACTIVITIES, "proxemics": ZONES, "orientation": ORIENTATION_LEVELS}
_NUMBERS: tuple[str, ...] = ("personal_limit_m", "social_limit_m", "facing_deg", "turned_deg",
                             "joint_attention_bonus", "environment", "eam_decay")


def _number(where: str, value: Any) -> float:
    return float(check_number(where, value, finite=True))


def profile_from_dict(data: Any, where: str = "profile") -> SaliencyProfile:
    """A profile from plain data (a TOML file's tables, a run record's or a policy file's copy).

    Every key is checked and named in the error (``profile.gcs.speaking``); a key left out keeps
    the paper's value, an unknown key is an error (a typo must not pass silently).
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: must be a table of profile settings (got {data!r})")
    known = set(SaliencyProfile.__dataclass_fields__)
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{where}.{unknown[0]}: unknown profile setting; expected one of {', '.join(sorted(known))}")
    kwargs: dict[str, Any] = {}
    if "name" in data:
        if not isinstance(data["name"], str) or not data["name"].strip():
            raise ValueError(f"{where}.name: must be a non-empty string (got {data['name']!r})")
        kwargs["name"] = data["name"]
    for table, keys in _TABLE_KEYS.items():
        if table not in data:
            continue
        given = data[table]
        if not isinstance(given, Mapping):
            raise ValueError(f"{where}.{table}: must be a table of {', '.join(keys)} (got {given!r})")
        bad = sorted(set(given) - set(keys))
        if bad:
            raise ValueError(f"{where}.{table}.{bad[0]}: unknown key; expected {', '.join(keys)}")
        merged = dict(getattr(PAPER, table))
        merged.update({k: _number(f"{where}.{table}.{k}", v) for k, v in given.items()})
        kwargs[table] = merged
    for key in _NUMBERS:
        if key in data:
            kwargs[key] = _number(f"{where}.{key}", data[key])
    if "priority" in data:
        order = data["priority"]
        if not isinstance(order, (list, tuple)) or not all(isinstance(a, str) for a in order):
            raise ValueError(f"{where}.priority: must be a list of activities (got {order!r})")
        bad = [a for a in order if a not in ACTIVITIES]
        if bad or len(set(order)) != len(order):
            raise ValueError(f"{where}.priority: must list distinct activities of {', '.join(ACTIVITIES)} (got {list(order)!r})")
        kwargs["priority"] = tuple(order)
    if "eam_decay" in kwargs and not 0.0 <= kwargs["eam_decay"] < 1.0:
        raise ValueError(f"{where}.eam_decay: must be in [0, 1) (got {kwargs['eam_decay']!r})")
    try:
        return SaliencyProfile(**kwargs)
    except ValueError as exc:  # the cross-field checks (zone limits, angle order)
        raise ValueError(f"{where}: {str(exc).split(': ', 1)[-1]}") from None


def get_profile(name: str | SaliencyProfile | Mapping[str, Any]) -> SaliencyProfile:
    """A profile by name, as given, or from its data (``SaliencyProfile.to_dict()``)."""
    if isinstance(name, SaliencyProfile):
        return name
    if isinstance(name, Mapping):
        return profile_from_dict(name)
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
    lower slot (docs/design.md#tie-rules).
    """
    return sorted((s for s in saliencies(scene, profile) if s.present), key=lambda s: _tie_key(s, profile))


def best(sal: list[TargetSaliency], profile: SaliencyProfile = PAPER) -> TargetSaliency:
    """The ground-truth target among already computed :func:`saliencies` (the tie rules of docs/design.md#tie-rules)."""
    return min((s for s in sal if s.present), key=lambda s: _tie_key(s, profile))


def ground_truth(scene: Scene, profile: SaliencyProfile = PAPER) -> int:
    """Action index of the elicited-attention target (the EA argmax with the tie rules of docs/design.md#tie-rules)."""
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
