"""From ROS4HRI (REP-155) perception to rlbam scenes: slots, cues, memory and pose (no ROS here).

The ROS 1 node (:mod:`rlbam.runtime.ros.bridge`) is a thin shell around :class:`SceneTracker`:
it feeds it what arrives on the ``/humans/...`` topics and the TF frames, and calls
:meth:`SceneTracker.tick` once per decision tick. Everything that decides what the scene is
lives here, in plain Python, so that it is unit-tested without ROS.

Slots
    A tracked id (a body id, or a person id) keeps its slot 1..6 for as long as it is tracked
    (1..N with a set-network policy of N persons: ``max_persons``, docs/design.md#crowds-beyond-six).
    A new id takes the lowest free slot. With all slots taken, further ids are ignored
    (and reported once, through the ``log`` callback) until a slot frees; then the next
    tracked-ids message gives them the lowest free one.

Activity, by priority (the first rule that holds wins; Table I's cue order)
    1. ``leaving``   the id is no longer in the tracked list: it stays at its last position,
                     leaving, for ``leaving_s`` seconds, then its slot frees (0: at once);
    2. ``entering``  for ``entering_s`` seconds after the id was first tracked;
    3. ``speaking``  its voice's last ``is_speaking`` was true (a state: it holds until false);
    4. ``gesturing`` a gesture in ``gesturing`` (``hri_msgs/Gesture`` constants; by default the
                     raised hands and waving) arrived less than ``cue_timeout_s`` ago;
    5. ``leaving``   it moves away from the robot faster than ``leaving_speed_mps``, measured
                     over the last ``leaving_window_s`` seconds of poses;
    6. ``expression`` a facial expression other than neutral arrived less than
                     ``cue_timeout_s`` ago;
    7. ``idle``      otherwise.
    ``passive`` (looking at the object) is not perceived through these topics, so never set.

Elicited-attention memory
    0 on the first tick a person is in the scene, then ``update_eam(EAM, F(t-1), F(t))`` on
    every tick (as the simulator does): a person who stops speaking has EAM 100 on the next
    tick, then 90, 81, ... The decay is the profile's per-frame 0.9 at 30 Hz; at another
    ``rate_hz`` it is rescaled so that the memory fades over the same time.

Pose
    :func:`pose_from_transform` turns the person's TF frame, expressed in the robot's base
    frame (x forward, y left, z up), into ``x``, ``y`` and ``theta_deg``: REP-155's face,
    body and person frames point their x axis out of the face/body, so theta is the angle
    from that axis (projected on the floor) to the direction of the robot; 0 = facing the
    robot, +-180 = facing away, positive when the robot is on the person's left.
    A tracked id whose frame has never been seen is not in the scene (its slot is kept);
    after that its last known pose is used, as REP-155 keeps a lost person's frame.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from rlbam.files.checks import check_number
from rlbam.world.saliency import PAPER, RATE_HZ, SaliencyProfile, update_eam
from rlbam.world.scene import MAX_PERSONS, Person, Scene, SceneObject, check_max_persons, wrap_deg

#: hri_msgs/Gesture constants (ROS4HRI hri_msgs 0.9, ROS 1).
GESTURE_OTHER = 0
GESTURE_HANDS_ON_FACE = 1
GESTURE_ARMS_CROSSED = 2
GESTURE_LEFT_HAND_RAISED = 3
GESTURE_RIGHT_HAND_RAISED = 4
GESTURE_BOTH_HANDS_RAISED = 5
GESTURE_WAVING = 6
#: Gestures that count as the paper's "gesturing" cue: the attention-seeking ones. Hands on the
#: face and crossed arms are postures, not a bid for the robot's attention.
DEFAULT_GESTURING: frozenset[int] = frozenset(
    {GESTURE_LEFT_HAND_RAISED, GESTURE_RIGHT_HAND_RAISED, GESTURE_BOTH_HANDS_RAISED, GESTURE_WAVING}
)
#: Expressions that are no cue: hri_msgs/Expression's NEUTRAL, an empty string, and "0", the
#: NEUTRAL of hri_msgs before 0.7 (uint8 constants), should a robot still publish those.
DEFAULT_NEUTRAL: frozenset[str] = frozenset({"neutral", "", "0"})


@dataclass(frozen=True)
class TrackerConfig:
    """How ROS4HRI cues become activities (every time in seconds)."""

    entering_s: float = 2.0
    leaving_s: float = 1.0
    cue_timeout_s: float = 1.0
    leaving_speed_mps: float = 0.3
    leaving_window_s: float = 0.5
    rate_hz: float = RATE_HZ
    gesturing: frozenset[int] = DEFAULT_GESTURING
    neutral_expressions: frozenset[str] = DEFAULT_NEUTRAL

    def __post_init__(self) -> None:
        for name in ("entering_s", "leaving_s", "cue_timeout_s", "leaving_window_s"):
            check_number(name, getattr(self, name), 0.0, finite=True)
        check_number("leaving_speed_mps", self.leaving_speed_mps, 0.0, lo_open=True, finite=True)
        check_number("rate_hz", self.rate_hz, 0.0, lo_open=True, finite=True)
        object.__setattr__(self, "gesturing", frozenset(int(g) for g in self.gesturing))
        object.__setattr__(self, "neutral_expressions", frozenset(normalise_expression(e) for e in self.neutral_expressions))


def normalise_expression(value: str) -> str:
    """``"Happy"``, ``'"happy"'`` and ``' happy '`` are all ``happy``.

    ROS 1 keeps the quotes of a string constant (``string HAPPY="happy"`` in hri_msgs 0.9's
    Expression.msg has the value ``"happy"`` with its quotes), so a publisher that uses the
    constant sends them; one that writes the word does not.
    """
    return str(value).strip().strip('"').strip("'").strip().lower()


def pose_from_transform(
    translation: tuple[float, float, float] | list[float],
    rotation: tuple[float, float, float, float] | list[float],
    fallback_theta_deg: float = 0.0,
) -> tuple[float, float, float]:
    """``(x, y, theta_deg)`` of a person whose frame is at ``translation`` with quaternion
    ``rotation`` (x, y, z, w) in the robot's base frame.

    The facing direction is the frame's x axis projected on the floor. When it is undefined
    (the x axis points straight up or down, or the person stands on the robot's origin),
    ``fallback_theta_deg`` is returned as theta.
    """
    x, y = float(translation[0]), float(translation[1])
    qx, qy, qz, qw = (float(v) for v in rotation)
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not math.isfinite(norm) or norm < 1e-12:
        return x, y, fallback_theta_deg
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    # First column of the rotation matrix: where the frame's x axis points.
    fx = 1.0 - 2.0 * (qy * qy + qz * qz)
    fy = 2.0 * (qx * qy + qw * qz)
    rx, ry = -x, -y  # from the person to the robot
    if math.hypot(fx, fy) < 1e-9 or math.hypot(rx, ry) < 1e-9:
        return x, y, fallback_theta_deg
    theta = math.degrees(math.atan2(fx * ry - fy * rx, fx * rx + fy * ry))
    return x, y, wrap_deg(theta)




def yaw_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation about z (for tests and scripted scenes)."""
    return (0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0))


@dataclass
class _Track:
    id: str
    slot: int
    first_seen: float
    lost_at: float | None = None
    speaking: bool = False
    gesture: int = GESTURE_OTHER
    gesture_t: float = -math.inf
    expression: str = ""
    expression_t: float = -math.inf
    pose: tuple[float, float, float] | None = None
    pose_t: float = -math.inf
    history: deque = field(default_factory=deque)  # (t, distance)
    eam: float = 0.0
    prev_f: float | None = None  # F on the previous tick in the scene; None: not in it


@dataclass(frozen=True)
class TrackedUpdate:
    """What one tracked-ids message changed."""

    new: tuple[str, ...] = ()
    lost: tuple[str, ...] = ()
    resumed: tuple[str, ...] = ()
    ignored: tuple[str, ...] = ()


class SceneTracker:
    """The scene of the people ROS4HRI tracks, built up through time. Not thread-safe: the
    ROS node holds a lock around every call."""

    def __init__(
        self,
        config: TrackerConfig = TrackerConfig(),
        profile: SaliencyProfile = PAPER,
        log: Callable[[str], None] | None = None,
        max_persons: int = MAX_PERSONS,
    ) -> None:
        self.config = config
        self.max_persons = check_max_persons(max_persons)  # the slots: the policy's N
        self.profile = profile
        self.log = log or (lambda message: None)
        self.decay = profile.eam_decay ** (RATE_HZ / config.rate_hz)  # the profile's decay is per RATE_HZ frame
        self._tracks: dict[str, _Track] = {}
        self._tracked: list[str] = []
        self._ignored: set[str] = set()  # reported already
        self._object: SceneObject | None = None
        self.ticks = 0

    # ------------------------------------------------------------------ tracked ids
    def set_tracked(self, ids: Iterable[str], now: float) -> TrackedUpdate:
        """The list of currently tracked ids (``hri_msgs/IdsList.ids``), in message order."""
        seen: list[str] = []
        for raw in ids:
            i = str(raw)
            if i and i not in seen:
                seen.append(i)
        self._tracked = seen
        return self._refresh(now)

    def _refresh(self, now: float) -> TrackedUpdate:
        live = set(self._tracked)
        lost, resumed = [], []
        for track in list(self._tracks.values()):
            if track.id in live:
                if track.lost_at is not None:
                    track.lost_at = None
                    resumed.append(track.id)
            elif track.lost_at is None:
                track.lost_at = now
                lost.append(track.id)
        self._expire(now)
        new, ignored = [], []
        for i in self._tracked:
            if i in self._tracks:
                continue
            used = {t.slot for t in self._tracks.values()}
            free = [s for s in range(1, self.max_persons + 1) if s not in used]
            if not free:
                ignored.append(i)
                if i not in self._ignored:
                    self._ignored.add(i)
                    self.log(f"ignoring tracked id {i!r}: all {self.max_persons} slots are taken "
                             f"({', '.join(self._slot_list())})")
                continue
            self._tracks[i] = _Track(id=i, slot=free[0], first_seen=now)
            self._ignored.discard(i)
            new.append(i)
        self._ignored &= live  # an ignored id that went away is reported again if it comes back
        return TrackedUpdate(tuple(new), tuple(lost), tuple(resumed), tuple(ignored))

    def _expire(self, now: float) -> None:
        for track in list(self._tracks.values()):
            if track.lost_at is not None and now - track.lost_at >= self.config.leaving_s:
                del self._tracks[track.id]

    def _slot_list(self) -> list[str]:
        return [f"{t.slot}={t.id}" for t in sorted(self._tracks.values(), key=lambda t: t.slot)]

    def slot_of(self, track_id: str) -> int | None:
        track = self._tracks.get(track_id)
        return None if track is None else track.slot

    def slots(self) -> dict[str, int]:
        """Every id that holds a slot (tracked, or leaving), and its slot."""
        return {t.id: t.slot for t in sorted(self._tracks.values(), key=lambda t: t.slot)}

    def live_ids(self) -> list[str]:
        """Ids that hold a slot and are still tracked (their pose is worth looking up)."""
        return [t.id for t in sorted(self._tracks.values(), key=lambda t: t.slot) if t.lost_at is None]

    # ------------------------------------------------------------------------- cues
    def set_speaking(self, track_id: str, speaking: bool, now: float) -> None:
        track = self._tracks.get(track_id)
        if track is not None:
            track.speaking = bool(speaking)

    def set_gesture(self, track_id: str, gesture: int, now: float) -> None:
        track = self._tracks.get(track_id)
        if track is not None:
            track.gesture = int(gesture)
            track.gesture_t = now

    def set_expression(self, track_id: str, expression: str, now: float) -> None:
        track = self._tracks.get(track_id)
        if track is not None:
            track.expression = normalise_expression(expression)
            track.expression_t = now

    def set_pose(self, track_id: str, x: float, y: float, theta_deg: float, now: float) -> None:
        track = self._tracks.get(track_id)
        if track is None:
            return
        values = (float(x), float(y), wrap_deg(float(theta_deg)))
        if not all(math.isfinite(v) for v in values):
            self.log(f"ignoring a non-finite pose of {track_id!r}: {values}")
            return
        track.pose = values
        track.pose_t = now
        track.history.append((now, math.hypot(values[0], values[1])))
        # keep a little more than the window, so that the oldest sample spans it
        while len(track.history) > 2 and now - track.history[1][0] >= self.config.leaving_window_s:
            track.history.popleft()

    def set_transform(self, track_id: str, translation, rotation, now: float) -> None:
        """The person's TF frame in the base frame (translation, quaternion x y z w)."""
        track = self._tracks.get(track_id)
        if track is None:
            return
        fallback = track.pose[2] if track.pose is not None else 0.0
        self.set_pose(track_id, *pose_from_transform(translation, rotation, fallback), now)

    def set_object(self, x: float | None, y: float | None = None) -> None:
        """The object of joint attention in the robot frame, or ``None`` for no object."""
        self._object = None if x is None or y is None else SceneObject(float(x), float(y))

    # ------------------------------------------------------------------ the scene
    def _moving_away(self, track: _Track) -> bool:
        h = track.history
        if len(h) < 2:
            return False
        (t0, d0), (t1, d1) = h[0], h[-1]
        span = t1 - t0
        if span < 0.5 * self.config.leaving_window_s or span <= 0:
            return False
        return (d1 - d0) / span > self.config.leaving_speed_mps

    def activity(self, track_id: str, now: float) -> str | None:
        track = self._tracks.get(track_id)
        return None if track is None else self._activity(track, now)

    def _activity(self, track: _Track, now: float) -> str:
        c = self.config
        if track.lost_at is not None:
            return "leaving"
        if now - track.first_seen < c.entering_s:
            return "entering"
        if track.speaking:
            return "speaking"
        if track.gesture in c.gesturing and now - track.gesture_t <= c.cue_timeout_s:
            return "gesturing"
        if self._moving_away(track):
            return "leaving"
        if track.expression not in c.neutral_expressions and now - track.expression_t <= c.cue_timeout_s:
            return "expression"
        return "idle"

    def tick(self, now: float, gaze: str = "environment", t: float | None = None) -> Scene:
        """The scene at ``now``, advancing every person's memory by one tick.

        Call it exactly once per decision tick. ``gaze`` is where the robot looks now (the
        previous decision); ``t`` is the scene's time stamp (default: ``now``).
        """
        self._refresh(now)
        persons = []
        for track in sorted(self._tracks.values(), key=lambda tr: tr.slot):
            if track.pose is None:
                track.prev_f = None
                continue
            activity = self._activity(track, now)
            f = self.profile.gcs[activity]
            track.eam = 0.0 if track.prev_f is None else update_eam(track.eam, track.prev_f, f, self.decay)
            track.prev_f = f
            x, y, theta = track.pose
            persons.append(Person(slot=track.slot, x=x, y=y, activity=activity, theta_deg=theta, eam=track.eam))
        self.ticks += 1
        return Scene(persons=tuple(persons), object=self._object, gaze=gaze, t=now if t is None else t,
                     max_persons=self.max_persons)
