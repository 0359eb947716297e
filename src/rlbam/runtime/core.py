"""The one decision core of ``rlbam run``, the ROS node and validation.

Every tick, whoever runs the robot (the 30 Hz loop of :mod:`rlbam.runtime.loop`, the ROS 1
node of :mod:`rlbam.runtime.ros.bridge`) hands the newest perceived scene to
:meth:`DecisionCore.step`, which applies the same rules in the same order
(``docs/design.md#gaze-stability``):

1. **staleness**: no scene yet, or none for more than ``stale_after_s`` -> the scanning gaze,
   source ``stale``;
2. **cue filtering** of each new frame per tracked person (:class:`~rlbam.runtime.stability.CueFilter`);
3. **the fallback rule**: nobody present -> the scanning gaze, source ``empty`` (with nobody
   there the EA argmax is the environment whatever the object: joint attention needs people);
4. **the policy** on the filtered scene, its current gaze being the target the robot looks at;
5. **gaze stability**: the dwell / hysteresis rule (:class:`~rlbam.runtime.stability.GazeHold`)
   may keep the current target, source ``hold``;
6. **oversight**: the decision is flagged when the confidence or the Q-margin at the chosen
   target is below the paper's thresholds.

The scanning gaze's azimuth sweeps sinusoidally with the core's clock. Validation asks the core
for single decisions on independent trials (:meth:`DecisionCore.decide_once`): there is no
stream, so no staleness, filtering or dwell, and the policy is asked even in an empty room,
as the paper scores it there.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from rlbam.files.checks import check_number
from rlbam.runtime.decision import (MIN_CONFIDENCE, MIN_MARGIN, Decision, GazeDecider, LookAtConfig, OversightConfig,
                                   QPolicy)
from rlbam.runtime.stability import CueFilter, CueFilterConfig, GazeHold, StabilityConfig
from rlbam.world.saliency import PAPER, RATE_HZ, SaliencyProfile
from rlbam.world.scene import Scene


@dataclass(frozen=True)
class CoreConfig:
    """The rules of the decision core (defaults: ``docs/design.md#gaze-stability``)."""

    #: No new perception for this long: stale, scan the room (None: never stale).
    stale_after_s: float | None = 0.5
    scan_period_s: float = 6.0
    scan_amplitude_deg: float = 30.0
    #: Oversight flag below this softmax confidence (the paper's MIN_CONFIDENCE, Sec. VI.C) ...
    min_confidence: float = MIN_CONFIDENCE
    #: ... or below this Q-margin (best minus second-best Q; the paper's MIN_MARGIN).
    min_margin: float = MIN_MARGIN
    stability: StabilityConfig = field(default_factory=StabilityConfig)
    cue_filter: CueFilterConfig = field(default_factory=CueFilterConfig)
    #: Nobody present -> scan instead of asking the policy (validation turns it off).
    scan_when_empty: bool = True

    def __post_init__(self) -> None:
        if self.stale_after_s is not None:
            check_number("stale_after_s", self.stale_after_s, 0.0, lo_open=True, finite=True,
                         expected="a finite number > 0, or None for never")
        check_number("scan_period_s", self.scan_period_s, 0.0, lo_open=True, finite=True)
        check_number("scan_amplitude_deg", self.scan_amplitude_deg, 0.0, 180.0)
        OversightConfig(self.min_confidence, self.min_margin)  # checks both, naming the field

    @property
    def oversight(self) -> OversightConfig:
        return OversightConfig(self.min_confidence, self.min_margin)

    def scan_azimuth_deg(self, t: float) -> float:
        """The scanning gaze's azimuth at time ``t`` (seconds): a sinusoidal sweep."""
        angle = 2.0 * math.pi * t / self.scan_period_s
        if not math.isfinite(angle):  # a frame stamped near 1e308: the sweep's phase, not inf
            angle = 2.0 * math.pi * math.fmod(t, self.scan_period_s) / self.scan_period_s
        return self.scan_amplitude_deg * math.sin(angle)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class DecisionCore:
    """One decision stream: the rules above, with their state (filter, held target, switches)."""

    def __init__(
        self,
        policy: QPolicy,
        config: CoreConfig = CoreConfig(),
        *,
        profile: SaliencyProfile = PAPER,
        look_at: LookAtConfig = LookAtConfig(),
        timer: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.config = config
        self.decider = GazeDecider(policy, profile=profile, oversight=config.oversight, look_at=look_at)
        self.filter = CueFilter(config.cue_filter)
        self.hold = GazeHold(config.stability)
        self.timer = timer
        self.filtered: Scene | None = None  # the scene the policy saw last
        self.last_action: int | None = None
        self.switches = 0  # decisions whose target differs from the previous decision's
        #: Ticks whose clock ran backwards (a replayed stream stamped in reverse, a clock
        #: reset); the rules' clock is kept monotonic (docs/design.md#time-that-runs-backwards).
        self.clock_backwards = 0
        self._clock_offset = 0.0
        self._last_clock: float | None = None
        self._clock_step = 1.0 / RATE_HZ  # the last forward step, what a backward one counts as

    def monotonic_clock(self, clock_s: float) -> float:
        """``clock_s`` made monotonic, so that the dwell timer and the scanning sweep keep running
        forward: a step backwards of at most twice the last forward step (1/30 s before any)
        counts as that much time forward (a stream stamped in reverse keeps its pace); a larger
        one (a clock reset) counts as the last forward step."""
        if not math.isfinite(clock_s):
            return clock_s
        clock = clock_s + self._clock_offset
        last = self._last_clock
        if last is not None:
            if clock < last:
                self.clock_backwards += 1
                back = last - clock
                step = back if back <= 2.0 * self._clock_step else self._clock_step
                self._clock_offset += back + step
                clock = last + step
            elif clock > last:
                self._clock_step = clock - last
        if not (math.isfinite(clock) and math.isfinite(self._clock_offset) and math.isfinite(self._clock_step)):
            # stamps near the float limit (t = 1e308): the offset overflowed; start afresh from the raw clock
            self._clock_offset, self._clock_step, clock = 0.0, 1.0 / RATE_HZ, clock_s
        self._last_clock = clock
        return clock

    @property
    def gaze(self) -> int:
        """Where the robot looks now (the last decision's target)."""
        return self.decider.gaze

    def _fallback(self, t: float, why: str, clock_s: float, scene: Scene | None) -> Decision:
        self.filter.reset()
        self.hold.reset()  # scanning is no target to dwell on
        return self.decider.fallback(t, why, self.config.scan_azimuth_deg(clock_s), scene)

    def step(self, scene: Scene | None, *, clock_s: float, age_s: float | None = 0.0,
             fresh: bool = True, t: float | None = None) -> tuple[Decision, float | None]:
        """One tick: the decision and the policy's latency in seconds (None for a fallback).

        ``scene`` is the newest perceived scene (None: none yet), ``age_s`` how long ago
        perception last updated (None: never), ``fresh`` whether ``scene`` is new since the
        last tick (only new frames go through the cue filter), ``clock_s`` the stream's clock
        (dwell times and the scanning sweep), ``t`` the decision's time stamp (default: the
        scene's, else ``clock_s``).
        """
        c = self.config
        clock_s = self.monotonic_clock(clock_s)
        stale = scene is None or age_s is None or (c.stale_after_s is not None and age_s > c.stale_after_s)
        if stale:
            stamp = t if t is not None else (clock_s if scene is None else scene.t + (age_s or 0.0))
            decision, latency = self._fallback(stamp, "stale", clock_s, None), None
        else:
            assert scene is not None  # not stale
            if fresh or self.filtered is None:
                self.filtered = self.filter.update(scene)
            seen = self.filtered
            stamp = scene.t if t is None else t
            if c.scan_when_empty and not seen.persons:
                decision, latency = self._fallback(stamp, "empty", clock_s, seen), None
            else:
                start = self.timer()
                q = self.decider.q_values(seen)
                if not self.decider.usable(q, seen):  # NaN, infinite, wrong shape: scan, flagged for a human
                    self.hold.reset()  # scanning is no target to dwell on
                    decision = self.decider.invalid_q(seen, c.scan_azimuth_deg(clock_s))
                else:
                    proposal = int(q.argmax())
                    self.hold.observe(seen, clock_s)
                    action = self.hold.choose(q, proposal, seen, clock_s)
                    decision = self.decider.commit(seen, q, action, proposal)
                if stamp != seen.t:
                    decision = replace(decision, t=stamp)
                latency = self.timer() - start
        if self.last_action is not None and decision.action != self.last_action:
            self.switches += 1
        self.last_action = decision.action
        return decision, latency

    def decide_once(self, scene: Scene, gaze: int) -> Decision:
        """A single decision on an independent scene from current gaze ``gaze`` (validation)."""
        self.decider.gaze = gaze
        if self.config.scan_when_empty and not scene.persons:
            return self.decider.fallback(scene.t, "empty", 0.0, scene)
        return self.decider.decide(scene)
