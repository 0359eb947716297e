"""A steady gaze: per-person filtering of perceived cues, and a dwell / hysteresis rule.

Both sit between perception and the policy's choice in :class:`rlbam.runtime.core.DecisionCore`
(see ``docs/design.md#gaze-stability``):

* :class:`CueFilter` does what a person tracker does before the policy sees a frame: a new
  activity is believed once ``confirm_frames`` frames in a row report it, position and
  orientation are smoothed (an exponential moving average), and a person missing from a few
  frames is kept where last seen (*coasting*) instead of vanishing for one frame.
* :class:`GazeHold` keeps the current target unless a challenger wins: the policy must prefer
  it for ``confirm_ticks`` ticks in a row, after at least ``min_dwell_s`` on the current
  target, or by ``switch_margin`` Q at once. The cues the paper ranks highest (a person
  *entering*, *starting to speak*) cut the dwell: a challenger whose top cue began at most
  ``cut_window_s`` ago wins on the spot.

Plain Python and numpy, no clock of their own: the caller passes the time.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field

import numpy as np

from rlbam.files.checks import check_bool, check_int, check_number
from rlbam.world.scene import ACTIVITIES, Person, Scene, wrap_deg


# ------------------------------------------------------------------------------ cue filter


_slot_of = operator.attrgetter("slot")


@dataclass(frozen=True)
class CueFilterConfig:
    """Per-person temporal filtering of perceived cues (``docs/design.md#gaze-stability``)."""

    enabled: bool = True
    #: A new activity is shown once this many frames in a row report it (1: at once).
    confirm_frames: int = 2
    #: Weight of the newest frame in the moving average of position and orientation (1: none).
    position_alpha: float = 0.35
    #: A person missing from at most this many frames in a row is kept where last seen.
    coast_frames: int = 4
    #: A person who jumps farther than this between frames is a new track (no averaging).
    reset_jump_m: float = 1.0

    def __post_init__(self) -> None:
        check_bool("enabled", self.enabled)
        check_int("confirm_frames", self.confirm_frames, 1)
        check_number("position_alpha", self.position_alpha, 0.0, 1.0, lo_open=True)
        check_int("coast_frames", self.coast_frames, 0)
        check_number("reset_jump_m", self.reset_jump_m, 0.0, lo_open=True)


@dataclass
class _PersonTrack:
    shown: Person  # what the policy sees
    pending: str | None = None  # an activity reported but not yet confirmed
    pending_count: int = 0
    missing: int = 0  # frames in a row without this person


class CueFilter:
    """Filters each new perceived frame per slot (the slot is the tracker's identity)."""

    def __init__(self, config: CueFilterConfig = CueFilterConfig()) -> None:
        self.config = config
        self._tracks: dict[int, _PersonTrack] = {}

    def reset(self) -> None:
        self._tracks.clear()

    def update(self, scene: Scene) -> Scene:
        """The filtered scene of one new frame (call once per frame, not per repeated tick)."""
        c = self.config
        if not c.enabled:
            return scene
        tracks = self._tracks
        persons = scene.persons  # one per slot, in slot order (Scene sees to it)
        track: _PersonTrack | None
        seen = set(map(_slot_of, persons))
        for slot in [slot for slot in tracks if slot not in seen]:
            track = tracks[slot]
            track.missing += 1
            if track.missing > c.coast_frames:
                del tracks[slot]
        a = c.position_alpha
        jump = c.reset_jump_m
        for p in persons:
            slot = p.slot
            track = tracks.get(slot)
            if track is None or math.hypot(p.x - track.shown.x, p.y - track.shown.y) > jump:
                tracks[slot] = _PersonTrack(shown=p)
                continue
            track.missing = 0
            old = track.shown
            activity = old.activity
            if p.activity == activity:
                track.pending, track.pending_count = None, 0
            else:
                if p.activity == track.pending:
                    track.pending_count += 1
                else:
                    track.pending, track.pending_count = p.activity, 1
                if track.pending_count >= c.confirm_frames:
                    activity, track.pending, track.pending_count = p.activity, None, 0
            track.shown = Person(
                slot,
                old.x + a * (p.x - old.x),
                old.y + a * (p.y - old.y),
                activity,
                wrap_deg(old.theta_deg + a * wrap_deg(p.theta_deg - old.theta_deg)),
                p.eam,  # the memory is the tracker's own, already a filter of the cues
            )
        shown = tuple(tracks[slot].shown for slot in sorted(tracks))
        # (Scene(...) rather than dataclasses.replace: the same scene, at a fraction of the cost)
        return Scene(shown, scene.object, scene.gaze, scene.t, scene.max_persons)


# -------------------------------------------------------------------------------- gaze hold


@dataclass(frozen=True)
class StabilityConfig:
    """When the robot's gaze may move to another target (``docs/design.md#gaze-stability``)."""

    enabled: bool = True
    #: Seconds on a target before an ordinary challenger may take over.
    min_dwell_s: float = 1.5
    #: A challenger must be the policy's choice this many ticks in a row (1: at once).
    confirm_ticks: int = 12
    #: A challenger this much better in Q than the current target wins at once, dwell or not
    #: (inf: never).
    switch_margin: float = 5.0
    #: Cues that cut the dwell when they begin: the paper's highest-ranked (Table I).
    cut_cues: tuple[str, ...] = ("entering", "speaking")
    #: A cut cue that began at most this long ago still cuts.
    cut_window_s: float = 1.0

    def __post_init__(self) -> None:
        check_bool("enabled", self.enabled)
        check_number("min_dwell_s", self.min_dwell_s, 0.0)
        check_int("confirm_ticks", self.confirm_ticks, 1)
        check_number("switch_margin", self.switch_margin, 0.0)
        check_number("cut_window_s", self.cut_window_s, 0.0)
        cues = tuple(self.cut_cues)
        for cue in cues:
            if cue not in ACTIVITIES:
                raise ValueError(f"cut_cues: unknown activity {cue!r}; expected some of {', '.join(ACTIVITIES)}")
        object.__setattr__(self, "cut_cues", cues)


OFF = StabilityConfig(enabled=False)
NO_FILTER = CueFilterConfig(enabled=False)


@dataclass
class GazeHold:
    """The dwell / hysteresis rule on top of the policy's choice (one per decision stream)."""

    config: StabilityConfig = field(default_factory=StabilityConfig)
    held: int | None = None  # the target looked at; None: none (scanning, or the start)
    since: float = -math.inf  # when the gaze moved to ``held``
    challenger: int | None = None
    count: int = 0
    _activity: dict[int, str] = field(default_factory=dict)
    _onset: dict[int, float] = field(default_factory=dict)  # slot -> when its cut cue began

    def reset(self, held: int | None = None, t: float = -math.inf) -> None:
        """Forget the target (after a fallback: scanning is no target to dwell on)."""
        self.held, self.since, self.challenger, self.count = held, t, None, 0
        self._activity.clear()
        self._onset.clear()

    def observe(self, scene: Scene, t: float) -> None:
        """Note which cut cues began on this tick (call once per tick, before :meth:`choose`)."""
        cut = self.config.cut_cues
        now = {p.slot: p.activity for p in scene.persons}
        for slot, activity in now.items():
            if activity in cut and self._activity.get(slot) != activity:
                self._onset[slot] = t
            elif activity not in cut:
                self._onset.pop(slot, None)
        for slot in list(self._onset):
            if slot not in now:
                del self._onset[slot]
        self._activity = now

    def _present(self, scene: Scene, action: int) -> bool:
        obj = scene.object_action  # OBJECT, or N in a crowd scene (docs/design.md#crowds-beyond-six)
        if action < obj:
            return scene.person(action + 1) is not None
        if action == obj:
            return scene.object is not None
        return True

    def _has_cut_cue(self, scene: Scene, action: int) -> bool:
        person = scene.person(action + 1) if action < scene.max_persons else None
        return person is not None and person.activity in self.config.cut_cues

    def choose(self, q: np.ndarray, proposal: int, scene: Scene, t: float) -> int:
        """The target to look at now, given the policy's ``proposal`` (its argmax of ``q``)."""
        c = self.config
        held = self.held
        if not c.enabled or held is None or proposal == held or not self._present(scene, held):
            return self._move(proposal, t)
        if proposal < scene.max_persons and t - self._onset.get(proposal + 1, -math.inf) <= c.cut_window_s \
                and not self._has_cut_cue(scene, held):
            # a person entering or starting to speak cuts the dwell on a lower-ranked target
            # (between two top cues the ordinary rule decides), once per onset
            del self._onset[proposal + 1]
            return self._move(proposal, t)
        if float(q[proposal]) - float(q[held]) >= c.switch_margin:
            return self._move(proposal, t)
        self.count = self.count + 1 if proposal == self.challenger else 1
        self.challenger = proposal
        if t - self.since >= c.min_dwell_s and self.count >= c.confirm_ticks:
            return self._move(proposal, t)
        return held

    def _move(self, action: int, t: float) -> int:
        if action != self.held:
            self.held, self.since = action, t
        self.challenger, self.count = None, 0
        return action


