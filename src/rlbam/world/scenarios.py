"""The scenarios of the simulator: who walks where, shows which cue when, and turns (docs/design.md#the-simulator).

The paper pre-trains in IsaacSim on "person entry, interaction activities such as hand-waving
and speech, and multiparty conversations" and validates on the ARI robot through a protocol of
environmental scanning, single-person entry, passive behaviour, active engagement, departure
and re-entry, and multi-party competition (Sec. IV, VI.C). Each of those is a scenario here,
plus the crowd beyond six persons (docs/design.md#crowds-beyond-six).

A scenario is a :class:`Cast`: :class:`PersonScript` s -- where each person walks (keyframes),
what social cue they show when (segments) -- plus an optional object. :func:`build_cast` writes
one from a seeded generator; :mod:`rlbam.world.simulator` compiles it to 30 Hz frames. This
module holds no time grid: it is the choreography alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from rlbam.world.scene import CROWD_MAX_PERSONS, MAX_PERSONS, SceneObject
from rlbam.world.scene import wrap_deg_mod as _wrap

#: The paper's validation protocol, one scenario per stage (Sec. VI.C).
SCENARIOS: dict[str, str] = {
    "empty_room": "nobody present (sometimes an unattended object): environmental scanning",
    "single_entry": "one person enters from public to social or personal distance, then idles, speaks, gestures",
    "passive_object": "one to three persons look at an object (joint attention) between other cues",
    "active_engagement": "one or two persons speak, gesture, show facial expressions, turn towards and away",
    "departure_reentry": "a person leaves beyond sensor range, is gone a while, then re-enters; others stay",
    "multiparty": "one to six persons, several talking at once, competing cues, turning, late arrivals",
}
#: Beyond the paper (docs/design.md#crowds-beyond-six): more persons than the Kinect tracks.
#: Kept out of SCENARIOS so that the paper's scene pools (sample_frames) stay as they are.
CROWD_SCENARIOS: dict[str, str] = {
    "crowd": f"{MAX_PERSONS + 1} to {CROWD_MAX_PERSONS} persons in two to four conversation groups, "
             "cross-talk, arrivals, departures, sometimes an object some of them watch",
}
#: The smallest cast of the crowd scenario: one more than the paper's six.
CROWD_MIN_PERSONS = MAX_PERSONS + 1

#: The Kinect reports persons up to this distance; farther away a person is not in the scene.
SENSOR_RANGE_M = 5.0
#: A leaving person walks out to this radius (beyond range) and waits there, unseen.
EXIT_RADIUS_M = 5.6
#: Entering persons are picked up here: inside range, in Hall's public zone.
ENTRY_DISTANCE_M = (4.4, 4.9)
WALK_SPEED_MPS = (0.8, 1.2)
TURN_RATE_DPS = 180.0
#: Standing spots lie within this azimuth of straight ahead (the Kinect's field of view).
SPOT_AZIMUTH_DEG = 55.0
#: Standing distances per proxemic zone, clear of the zone limits (1.2 m, 3.6 m).
SPOT_DISTANCE_M: dict[str, tuple[float, float]] = {
    "personal": (0.6, 1.1),
    "social": (1.35, 3.4),
    "public": (3.8, 4.6),
}
CUE_SECONDS = (1.0, 4.0)
PAUSE_SECONDS = (0.5, 3.0)
#: Odds of facing / turned / away (|theta| < 30, < 90, >= 90 deg) when a person turns.
ORIENTATION_ODDS: dict[str, tuple[float, float, float]] = {
    "speaking": (0.6, 0.3, 0.1),
    "gesturing": (0.6, 0.3, 0.1),
    "expression": (0.7, 0.25, 0.05),  # a facial expression is read from the front
    "idle": (0.35, 0.35, 0.3),
}
_WALK_KEY_S = 0.2  # keyframe spacing along a walk (theta changes as the robot's bearing does)
_MIN_SPACING_M = 0.8



# ------------------------------------------------------------------------------- scripts


@dataclass(frozen=True)
class Keyframe:
    """A person's pose at time ``t``. ``theta_deg`` is unwrapped (continuous) so that
    interpolating between keyframes turns the short way round."""

    t: float
    x: float
    y: float
    theta_deg: float


@dataclass(frozen=True)
class Segment:
    """A social cue shown from ``start`` to ``end`` seconds (idle outside every segment)."""

    start: float
    end: float
    activity: str


@dataclass
class PersonScript:
    """One person's part in a scenario.

    The person exists from ``appear_s`` on and is in the scene whenever within the sensor's
    range. Pose is interpolated linearly between ``keyframes``; the activity at time t is that
    of the last segment covering t, so a later segment (e.g. multiparty cross-talk) overrides.
    """

    pid: int
    appear_s: float
    keyframes: list[Keyframe] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)


def _theta_towards(px: float, py: float, direction_deg: float) -> float:
    """theta of a person at (px, py) facing ``direction_deg``: the angle between that facing
    direction and the direction to the robot at the origin (counter-clockwise positive)."""
    return _wrap(direction_deg - math.degrees(math.atan2(-py, -px)))


def _bearing(x0: float, y0: float, x1: float, y1: float) -> float:
    return math.degrees(math.atan2(y1 - y0, x1 - x0))


class _Choreography:
    """Writes a :class:`PersonScript` step by step: walk here, hold a cue there, turn."""

    def __init__(self, pid: int, appear_s: float, x: float, y: float, theta_deg: float, speed: float):
        self.script = PersonScript(pid, appear_s)
        self.t, self.x, self.y, self.theta = appear_s, x, y, theta_deg
        self.speed = speed
        self._key()

    def _key(self) -> None:
        self.script.keyframes.append(Keyframe(self.t, self.x, self.y, self.theta))

    def _segment(self, start: float, end: float, activity: str) -> None:
        if end > start and activity != "idle":
            self.script.segments.append(Segment(start, end, activity))

    def turn_to(self, theta_deg: float) -> None:
        """Turn in place, the short way, at TURN_RATE_DPS."""
        target = self.theta + _wrap(theta_deg - self.theta)
        dt = abs(target - self.theta) / TURN_RATE_DPS
        if dt > 1e-6:
            self.t += dt
            self.theta = target
            self._key()

    def walk_to(self, x: float, y: float, activity: str) -> None:
        """Turn to the heading, then walk straight at the person's speed showing ``activity``."""
        start = self.t
        dist = math.hypot(x - self.x, y - self.y)
        if dist < 1e-6:
            return
        heading = _bearing(self.x, self.y, x, y)
        self.turn_to(_theta_towards(self.x, self.y, heading))
        x0, y0, t0, dur = self.x, self.y, self.t, dist / self.speed
        steps = max(1, math.ceil(dur / _WALK_KEY_S))
        for k in range(1, steps + 1):
            frac = k / steps
            self.x, self.y, self.t = x0 + frac * (x - x0), y0 + frac * (y - y0), t0 + frac * dur
            # Walking a straight line, the bearing to the robot changes and so does theta.
            self.theta += _wrap(_theta_towards(self.x, self.y, heading) - self.theta)
            self._key()
        self._segment(start, self.t, activity)

    def circle_to(self, azimuth_deg: float, seconds: float) -> None:
        """Walk round the robot at the current radius (used out of range, while unseen)."""
        radius = math.hypot(self.x, self.y)
        a0 = math.degrees(math.atan2(self.y, self.x))
        sweep = _wrap(azimuth_deg - a0)
        steps = max(1, math.ceil(abs(sweep) / 5.0))  # 5-degree chords stay beyond range
        t0 = self.t
        for k in range(1, steps + 1):
            a = math.radians(a0 + sweep * k / steps)
            self.x, self.y, self.t = radius * math.cos(a), radius * math.sin(a), t0 + seconds * k / steps
            self._key()

    def hold(self, activity: str, seconds: float, theta_deg: float | None = None) -> None:
        """Stand showing ``activity`` for ``seconds``, turning to ``theta_deg`` first if given."""
        start = self.t
        if theta_deg is not None:
            self.turn_to(theta_deg)
        end = max(start + seconds, self.t)
        if end > self.t:
            self.t = end
            self._key()
        self._segment(start, end, activity)


# --------------------------------------------------------------------------------- rooms


@dataclass
class _Room:
    """Where people stand: spots spread in the sensor's view, apart from each other."""

    rng: np.random.Generator
    obj: SceneObject | None = None
    taken: list[tuple[float, float]] = field(default_factory=list)

    def spot(self, zone: str) -> tuple[float, float]:
        lo, hi = SPOT_DISTANCE_M[zone]
        others = self.taken + ([(self.obj.x, self.obj.y)] if self.obj is not None else [])
        best: tuple[float, float] = (lo, 0.0)
        best_gap = -1.0
        for _ in range(60):
            d = self.rng.uniform(lo, hi)
            a = math.radians(self.rng.uniform(-SPOT_AZIMUTH_DEG, SPOT_AZIMUTH_DEG))
            x, y = d * math.cos(a), d * math.sin(a)
            gap = min((math.hypot(x - ox, y - oy) for ox, oy in others), default=math.inf)
            if gap > best_gap:
                best, best_gap = (x, y), gap
            if gap >= _MIN_SPACING_M:
                break
        self.taken.append(best)
        return best

    def entry_point(self, dest: tuple[float, float]) -> tuple[float, float]:
        """Where the Kinect first picks up someone walking to ``dest``: public distance, roughly
        the same bearing."""
        d = self.rng.uniform(*ENTRY_DISTANCE_M)
        a = math.degrees(math.atan2(dest[1], dest[0])) + self.rng.uniform(-20.0, 20.0)
        a = math.radians(max(-60.0, min(60.0, a)))
        return d * math.cos(a), d * math.sin(a)


def _place_object(rng: np.random.Generator) -> SceneObject:
    d = rng.uniform(0.9, 2.8)
    a = math.radians(rng.uniform(-45.0, 45.0))
    return SceneObject(round(d * math.cos(a), 4), round(d * math.sin(a), 4))


def _pick_theta(rng: np.random.Generator, cue: str) -> float:
    facing, turned, _ = ORIENTATION_ODDS.get(cue, ORIENTATION_ODDS["idle"])
    u = rng.random()
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if u < facing:
        return rng.uniform(-25.0, 25.0)
    if u < facing + turned:
        return sign * rng.uniform(35.0, 85.0)
    return sign * rng.uniform(100.0, 180.0)


def _enter(rng: np.random.Generator, room: _Room, pid: int, appear_s: float, zone: str | None = None) -> _Choreography:
    """A person picked up at public distance who walks in to social or personal distance."""
    zone = zone or ("personal" if rng.random() < 0.35 else "social")
    dest = room.spot(zone)
    x, y = room.entry_point(dest)
    facing_dest = _theta_towards(x, y, _bearing(x, y, *dest))
    c = _Choreography(pid, appear_s, x, y, facing_dest, rng.uniform(*WALK_SPEED_MPS))
    c.walk_to(*dest, activity="entering")
    return c


def _standing(rng: np.random.Generator, room: _Room, pid: int, zones: Sequence[str] = ("personal", "social", "social", "public")) -> _Choreography:
    """A person already in the room at the start of the stream."""
    x, y = room.spot(zones[int(rng.integers(len(zones)))])
    return _Choreography(pid, 0.0, x, y, _pick_theta(rng, "idle"), rng.uniform(*WALK_SPEED_MPS))


def _perform(
    c: _Choreography,
    rng: np.random.Generator,
    until: float,
    cues: Mapping[str, float],
    obj: SceneObject | None,
    first: str | None = None,
) -> None:
    """Alternate social cues (1-4 s each) with idle pauses until ``until``, turning at times.

    ``passive`` (looking at the object, joint attention) is dropped when there is no object:
    passive persons occur only with an object (docs/design.md#the-scene).
    """
    names = [a for a in cues if a != "passive" or obj is not None]
    weights = np.array([cues[a] for a in names], dtype=float)
    weights /= weights.sum()
    previous = ""
    while c.t < until:
        if first is not None:
            cue, first = first, None
        else:
            cue = names[int(rng.choice(len(names), p=weights))]
            if cue == previous and len(names) > 1:  # a new cue, so that EAM has something to remember
                continue
        if cue == "passive":
            assert obj is not None
            theta: float | None = _theta_towards(c.x, c.y, _bearing(c.x, c.y, obj.x, obj.y))
        else:
            theta = _pick_theta(rng, cue) if rng.random() < 0.6 else None
        seconds = rng.uniform(*(PAUSE_SECONDS if cue == "idle" else CUE_SECONDS))
        c.hold(cue, seconds, theta)
        previous = cue
        if cue != "idle" and rng.random() < 0.5:
            c.hold("idle", rng.uniform(*PAUSE_SECONDS))
            previous = "idle"


# ------------------------------------------------------------------------------ scenarios

_ACTIVE = {"speaking": 0.35, "gesturing": 0.25, "expression": 0.2, "idle": 0.2}


@dataclass
class Cast:
    """A scenario's people (their scripts, in ``pid`` order) and the object in the room, if any."""

    scripts: list[PersonScript]
    obj: SceneObject | None


def _empty_room(rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    return Cast([], _place_object(rng) if rng.random() < 0.5 else None)


def _single_entry(rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    obj = _place_object(rng) if rng.random() < 0.3 else None
    room = _Room(rng, obj)
    c = _enter(rng, room, 0, rng.uniform(0.0, 1.0))
    _perform(c, rng, seconds, {"idle": 0.3, "speaking": 0.3, "gesturing": 0.2, "expression": 0.1, "passive": 0.1}, obj)
    return Cast([c.script], obj)


def _passive_object(rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    obj = _place_object(rng)
    room = _Room(rng, obj)
    cues = {"passive": 0.55, "idle": 0.2, "speaking": 0.1, "gesturing": 0.1, "expression": 0.05}
    scripts = []
    for pid in range(int(rng.integers(1, 4))):
        if pid > 0 and rng.random() < 0.3:
            c = _enter(rng, room, pid, rng.uniform(0.0, 3.0), zone="social")
        else:
            c = _standing(rng, room, pid, zones=("personal", "social", "social"))
        # The first person starts by looking at the object, so the scenario always shows it.
        _perform(c, rng, seconds, cues, obj, first="passive" if pid == 0 else None)
        scripts.append(c.script)
    return Cast(scripts, obj)


def _active_engagement(rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    obj = _place_object(rng) if rng.random() < 0.3 else None  # present but nobody attends it
    room = _Room(rng, obj)
    scripts = []
    for pid in range(int(rng.integers(1, 3))):
        if rng.random() < 0.3:
            c = _enter(rng, room, pid, rng.uniform(0.0, 2.0))
        else:
            c = _standing(rng, room, pid, zones=("personal", "social", "social"))
        _perform(c, rng, seconds, _ACTIVE, None)
        scripts.append(c.script)
    return Cast(scripts, obj)


def _departure_reentry(rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    obj = _place_object(rng) if rng.random() < 0.3 else None
    room = _Room(rng, obj)
    cues = dict(_ACTIVE, passive=0.15)
    # The protagonist: a cue, then leaves (walking out beyond range), is gone, comes back.
    c = _standing(rng, room, 0, zones=("personal", "social", "social"))
    c.hold(("speaking", "gesturing", "expression", "idle")[int(rng.integers(4))], rng.uniform(1.0, 3.0), _pick_theta(rng, "speaking"))
    a_out = math.degrees(math.atan2(c.y, c.x)) + rng.uniform(-25.0, 25.0)
    c.walk_to(EXIT_RADIUS_M * math.cos(math.radians(a_out)), EXIT_RADIUS_M * math.sin(math.radians(a_out)), "leaving")
    back = room.spot("personal" if rng.random() < 0.35 else "social")
    c.circle_to(math.degrees(math.atan2(back[1], back[0])) + rng.uniform(-15.0, 15.0), rng.uniform(1.0, 3.0))
    c.walk_to(*back, activity="entering")
    _perform(c, rng, seconds, cues, obj)
    scripts = [c.script]
    for pid in range(1, int(rng.integers(1, 4))):  # the ones who stay
        other = _standing(rng, room, pid)
        _perform(other, rng, seconds, cues, obj)
        scripts.append(other.script)
    return Cast(scripts, obj)


def _gather(rng: np.random.Generator, room: _Room, n: int, present: int, late_s: float, seconds: float,
            cues: Mapping[str, float], obj: SceneObject | None) -> tuple[list[_Choreography], float]:
    """A group of ``n``: the first ``present`` standing from the start, the others entering between
    0.5 s and ``late_s``, then each performing cues until ``seconds``; and when the last arrived."""
    chors = [_standing(rng, room, pid) if pid < present else _enter(rng, room, pid, rng.uniform(0.5, late_s))
             for pid in range(n)]
    arrived = max(c.t for c in chors)
    for c in chors:
        _perform(c, rng, seconds, cues, obj)
    return chors, arrived


def _multiparty(rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    n = n_persons if n_persons is not None else int(rng.integers(2, MAX_PERSONS + 1))
    obj = _place_object(rng) if rng.random() < 0.5 else None
    room = _Room(rng, obj)
    cues = {"speaking": 0.35, "gesturing": 0.2, "expression": 0.15, "idle": 0.2, "passive": 0.1}
    present = max(1, int(rng.integers(0, n + 1)))  # how many are in the room at the start
    chors, arrived = _gather(rng, room, n, present, 5.0, seconds, cues, obj)
    # Cross-talk: now and then two or three speak at once (competing cues).
    if n >= 2:
        t = arrived + rng.uniform(0.5, 2.5)
        while t < seconds:
            k = min(n, int(rng.integers(2, 4)))
            dur = rng.uniform(1.5, 3.0)
            for pid in rng.choice(n, size=k, replace=False):
                chors[int(pid)].script.segments.append(Segment(t, t + dur, "speaking"))
            t += dur + rng.uniform(2.0, 5.0)
    return Cast([c.script for c in chors], obj)


def _crowd(rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    """Two to four conversation groups around spots in the room (the grouping a hierarchical
    attention would use, Sec. VII); within a group people take turns and talk over each other."""
    n = n_persons if n_persons is not None else int(rng.integers(CROWD_MIN_PERSONS, CROWD_MAX_PERSONS + 1))
    obj = _place_object(rng) if rng.random() < 0.4 else None
    room = _Room(rng, obj)
    cues = {"speaking": 0.3, "gesturing": 0.2, "expression": 0.15, "idle": 0.25, "passive": 0.1}
    n_groups = int(rng.integers(2, 5))
    group = [int(g) for g in rng.integers(n_groups, size=n)]
    present = max(1, int(rng.integers(n // 2, n + 1)))  # most are there from the start
    chors, arrived = _gather(rng, room, n, present, 4.0, seconds, cues, obj)
    for g in range(n_groups):  # turn-taking and overlapping speech inside each group
        members = [pid for pid in range(n) if group[pid] == g]
        if len(members) < 2:
            continue
        t = arrived + rng.uniform(0.0, 2.0)
        while t < seconds:
            k = min(len(members), int(rng.integers(1, 3)))
            dur = rng.uniform(1.0, 3.0)
            for pid in rng.choice(members, size=k, replace=False):
                chors[int(pid)].script.segments.append(Segment(t, t + dur, "speaking"))
            t += dur + rng.uniform(1.0, 4.0)
    if rng.random() < 0.4:  # someone leaves the crowd mid-stream
        c = chors[int(rng.integers(n))]
        a_out = math.degrees(math.atan2(c.y, c.x))
        c.walk_to(EXIT_RADIUS_M * math.cos(math.radians(a_out)), EXIT_RADIUS_M * math.sin(math.radians(a_out)), "leaving")
    return Cast([c.script for c in chors], obj)


_BUILDERS = {
    "empty_room": _empty_room,
    "single_entry": _single_entry,
    "passive_object": _passive_object,
    "active_engagement": _active_engagement,
    "departure_reentry": _departure_reentry,
    "multiparty": _multiparty,
    "crowd": _crowd,
}
assert tuple(_BUILDERS) == tuple(SCENARIOS) + tuple(CROWD_SCENARIOS)


def build_cast(scenario: str, rng: np.random.Generator, seconds: float, n_persons: int | None) -> Cast:
    """The cast of ``scenario`` for a stream of ``seconds``, drawn from ``rng``.

    ``n_persons`` is the cast size of ``multiparty`` and ``crowd`` (None: drawn from ``rng``);
    the other scenarios ignore it. The arguments are the simulator's to check
    (:func:`rlbam.world.simulator.simulate` names the bad field).
    """
    return _BUILDERS[scenario](rng, seconds, n_persons)
