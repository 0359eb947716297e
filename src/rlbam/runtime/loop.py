"""The 30 Hz gaze loop: perceived scenes in, one gaze decision per tick out (numpy only).

Two modes:

* **fixed rate** (the robot): a tick every ``1 / rate_hz`` seconds, scheduled against
  deadlines (tick k at ``start + k * period``). Each tick takes the newest perceived scene
  and decides through the decision core that the ROS node shares
  (:class:`~rlbam.runtime.core.DecisionCore`: staleness, the cue filter, the fallback rule,
  the policy, gaze stability, oversight). A tick that finishes after the next tick's scheduled time is a *deadline
  miss*: the loop skips to the next slot still ahead instead of catching up with a burst.
  Between frames the last scene is decided on again (the policy's gaze moves step by step,
  as in training); when no frame has arrived for ``stale_after_s`` the perception is
  *stale* and the robot falls back to the scanning gaze; a scene with nobody in it is
  *empty* and falls back the same way. The scanning azimuth sweeps sinusoidally,
  ``scan_amplitude_deg * sin(2 pi t / scan_period_s)``.
* **lockstep** (replaying a logged stream, tests): one decision per good frame, in order, as
  fast as possible, no sleeping and no staleness.

Bad frames never stop the loop: each is logged (line, field, value, reason) and counted.
``clock`` and ``sleep`` are injectable so that tests drive the loop with a fake clock.
"""

from __future__ import annotations

import math
import signal
import time
from array import array
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from rlbam.files.checks import check_int, check_number
from rlbam.world.profile_file import profile_of
from rlbam.runtime.core import CoreConfig, DecisionCore
from rlbam.runtime.decision import DECISION_SOURCES, MIN_CONFIDENCE, MIN_MARGIN, Decision, OversightConfig, QPolicy
from rlbam.runtime.sinks import RunLog
from rlbam.runtime.sources import SkippedFrame, Source
from rlbam.runtime.stop import RunStopped, stop_on_signals
from rlbam.runtime.stability import CueFilterConfig, StabilityConfig
from rlbam.world.saliency import RATE_HZ, ground_truth
from rlbam.world.scene import Scene

KEEP_SKIPPED = 10


class Sink(Protocol):
    broken: bool

    def write(self, decision: Decision) -> None: ...


@dataclass(frozen=True)
class RuntimeConfig:
    """Settings of the gaze loop (defaults: the paper's 30 Hz and oversight thresholds)."""

    rate_hz: float = RATE_HZ
    #: No new frame for this long: perception is stale, fall back to scanning.
    stale_after_s: float | None = CoreConfig.stale_after_s
    #: Oversight flag below this softmax confidence (the paper's MIN_CONFIDENCE, Sec. VI.C) ...
    min_confidence: float = MIN_CONFIDENCE
    #: ... or below this Q-margin (best minus second-best Q; the paper's MIN_MARGIN).
    min_margin: float = MIN_MARGIN
    scan_period_s: float = CoreConfig.scan_period_s
    scan_amplitude_deg: float = CoreConfig.scan_amplitude_deg
    lockstep: bool = False
    #: Stop after this many ticks (decisions); None: no limit.
    max_ticks: int | None = None
    #: Fixed rate: stop after this many seconds of the loop's clock; None: no limit.
    duration_s: float | None = None
    #: The dwell / hysteresis rule and the per-person cue filter (docs/design.md#gaze-stability).
    stability: StabilityConfig = field(default_factory=StabilityConfig)
    cue_filter: CueFilterConfig = field(default_factory=CueFilterConfig)

    def __post_init__(self) -> None:
        for name in ("rate_hz", "stale_after_s", "scan_period_s"):
            check_number(name, getattr(self, name), 0.0, lo_open=True, finite=True)
        if self.duration_s is not None:
            check_number("duration_s", self.duration_s, 0.0, lo_open=True, finite=True)
        check_number("scan_amplitude_deg", self.scan_amplitude_deg, 0.0, 180.0)
        if self.max_ticks is not None:
            check_int("max_ticks", self.max_ticks, 1)
        OversightConfig(self.min_confidence, self.min_margin)  # checks both, naming the field

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def oversight(self) -> OversightConfig:
        return OversightConfig(self.min_confidence, self.min_margin)

    @property
    def core(self) -> CoreConfig:
        """The decision core's rules (lockstep: never stale)."""
        return CoreConfig(None if self.lockstep else self.stale_after_s, self.scan_period_s, self.scan_amplitude_deg,
                          self.min_confidence, self.min_margin, self.stability, self.cue_filter)

    def scan_azimuth_deg(self, t: float) -> float:
        """The scanning gaze's azimuth at time ``t`` (seconds): a sinusoidal sweep."""
        return self.core.scan_azimuth_deg(t)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _summary(samples: array, scale: float = 1000.0) -> dict[str, float | None]:
    if not len(samples):
        return {"p50": None, "p99": None, "max": None}
    values = np.frombuffer(samples, dtype=np.float64) * scale
    p50, p99 = np.percentile(values, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(values.max())}


@dataclass
class RunStats:
    """What a run did. Latency is the time of the decision core's policy step alone (the
    policy's Q-values, the stability rule, the oversight flag; not the fallbacks);
    jitter is each tick's actual start minus its scheduled time (fixed rate only)."""

    ticks: int = 0
    decisions: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DECISION_SOURCES, 0))
    frames: int = 0  # good frames received
    skipped_frames: int = 0  # bad frames (logged)
    dropped_frames: int = 0  # good frames superseded by a newer one before a tick took them
    oversight_flags: int = 0
    switches: int = 0  # decisions whose target differs from the previous one's
    deadline_misses: int = 0
    slots_skipped: int = 0  # tick slots given up after misses (no catching up)
    elapsed_s: float = 0.0
    interrupted: bool = False  # stopped by Ctrl-C or a signal
    #: The signal that stopped the run (SIGINT, SIGTERM, SIGHUP), None otherwise.
    stopped_by: str | None = None
    sink_closed: bool = False  # stopped because the decision stream's reader went away
    #: Lines that could not be written (docs/design.md#the-runtime-never-dies-of-its-outputs).
    sink_lost: int = 0
    log_lost: int = 0
    sink_error: str | None = None
    log_error: str | None = None
    gaps_shortened: int = 0  # replay pauses longer than the limit, shortened (logged)
    clock_backwards: int = 0  # ticks whose clock ran backwards (the rules' clock kept monotonic)
    #: The first bad frames (at most ``KEEP_SKIPPED``), for a summary; the log has them all.
    first_skipped: list[SkippedFrame] = field(default_factory=list, repr=False)
    latencies_s: array = field(default_factory=lambda: array("d"), repr=False)
    jitters_s: array = field(default_factory=lambda: array("d"), repr=False)

    @property
    def latency_ms(self) -> dict[str, float | None]:
        return _summary(self.latencies_s)

    @property
    def jitter_ms(self) -> dict[str, float | None]:
        return _summary(self.jitters_s)

    def count(self, decision: Decision) -> None:
        """Count one decision (by source, and whether it is flagged for oversight)."""
        self.decisions[decision.source] = self.decisions.get(decision.source, 0) + 1
        self.oversight_flags += bool(decision.oversight)
        self.ticks += 1

    def summary_line(self, elapsed_s: float) -> str:
        """One line for a log: decisions by source, oversight share, switches per minute,
        decision latency p50/p99, frames received and dropped."""
        lat = self.latency_ms
        by_source = ", ".join(f"{k} {v}" for k, v in self.decisions.items())
        share = self.oversight_flags / self.ticks if self.ticks else 0.0
        per_min = self.switches / (elapsed_s / 60.0) if elapsed_s > 0 else 0.0
        ms = "-" if lat["p50"] is None else f"{lat['p50']:.3f} / {lat['p99']:.3f} ms"
        return (f"{self.ticks} decisions ({by_source}); oversight {share:.1%}; {self.switches} switches "
                f"({per_min:.1f}/min); latency p50/p99 {ms}; frames {self.frames} received, "
                f"{self.dropped_frames} dropped, {self.skipped_frames} skipped")

    def to_dict(self) -> dict[str, Any]:
        return {
            "ticks": self.ticks,
            "decisions": dict(self.decisions),
            "frames": self.frames,
            "skipped_frames": self.skipped_frames,
            "dropped_frames": self.dropped_frames,
            "oversight_flags": self.oversight_flags,
            "switches": self.switches,
            "latency_ms": self.latency_ms,
            "deadline_misses": self.deadline_misses,
            "slots_skipped": self.slots_skipped,
            "jitter_ms": self.jitter_ms,
            "elapsed_s": self.elapsed_s,
            "interrupted": self.interrupted,
            "stopped_by": self.stopped_by,
            "sink_closed": self.sink_closed,
            "sink_lost": self.sink_lost,
            "log_lost": self.log_lost,
            "sink_error": self.sink_error,
            "log_error": self.log_error,
            "gaps_shortened": self.gaps_shortened,
            "clock_backwards": self.clock_backwards,
        }


class _Runner:
    def __init__(self, policy: QPolicy, source: Source, sink: Sink, config: RuntimeConfig,
                 log: RunLog | None, clock: Callable[[], float], sleep: Callable[[float], None]) -> None:
        # the policy's own saliency profile encodes its scenes (docs/design.md#own-saliency-profile)
        self.profile = profile_of(policy)
        self.core = DecisionCore(policy, config.core, profile=self.profile)
        self.source, self.sink, self.config, self.log = source, sink, config, log
        self.scene: Scene | None = None  # the perceived scene of the tick being decided (for the log's truth)
        self._truth_of: tuple[Scene | None, str | None] = (None, None)  # the last scene's truth: ticks between frames repeat it
        self.clock, self.sleep = clock, sleep
        self.stats = RunStats()
        self.t0 = clock()

    def skipped(self, frame: SkippedFrame, tick: int | None) -> None:
        self.stats.skipped_frames += 1
        if len(self.stats.first_skipped) < KEEP_SKIPPED:
            self.stats.first_skipped.append(frame)
        if self.log is not None:
            self.log.skipped(frame, tick)

    def gaps(self) -> None:
        """Log the replay pauses the source shortened (a source without them has no take_gaps)."""
        take = getattr(self.source, "take_gaps", None)
        for gap in take() if take is not None else ():
            self.stats.gaps_shortened += 1
            if self.log is not None:
                self.log.gap(gap, self.stats.ticks)

    def decide(self, scene: Scene | None, clock_s: float, age_s: float | None, fresh: bool,
               t: float | None = None) -> tuple[Decision, float | None]:
        decision, latency = self.core.step(scene, clock_s=clock_s, age_s=age_s, fresh=fresh, t=t)
        self.scene = scene
        self.stats.switches = self.core.switches
        self.stats.clock_backwards = self.core.clock_backwards
        if latency is None:
            return decision, None
        self.stats.latencies_s.append(latency)
        return decision, latency * 1000.0

    def truth(self, decision: Decision) -> str | None:
        """The log's ground truth of a tick: the EA argmax (the policy's saliency profile) of the
        perceived scene it was decided on, as ``bag2jsonl`` gives a ROS node's decisions from their
        ``/rlbam/world/scene``; None on a stale tick (perception had stopped: no truth), so that
        ``rlbam validate --trials`` scores the log as it scores a bag's (docs/robot.md#4-record-convert-score)."""
        if decision.source == "stale" or self.scene is None:
            return None
        if self._truth_of[0] is not self.scene:
            targets = self.core.decider.targets  # the policy's: the paper's 8, or a set network's N + 2
            action = ground_truth(self.scene, self.profile)
            self._truth_of = (self.scene, targets[action] if action < len(targets) else None)
        return self._truth_of[1]

    def emit(self, decision: Decision, latency_ms: float | None, now: float) -> bool:
        """Write a decision out; False when the sink is gone (the run stops)."""
        stats = self.stats
        self.sink.write(decision)
        if self.log is not None:
            self.log.decision(stats.ticks, now - self.t0, decision, latency_ms, self.truth(decision))
        stats.count(decision)
        if getattr(self.sink, "broken", False):
            stats.sink_closed = True
            return False
        return self.config.max_ticks is None or stats.ticks < self.config.max_ticks

    def lockstep(self) -> None:
        for item in self.source.frames():
            if isinstance(item, SkippedFrame):
                self.skipped(item, None)
                continue
            self.stats.frames += 1
            decision, latency = self.decide(item, item.t, 0.0, True)
            if not self.emit(decision, latency, self.clock()):
                break

    def fixed_rate(self) -> None:
        cfg, stats, clock = self.config, self.stats, self.clock
        period, t0 = cfg.period_s, self.t0
        k = 0  # slot index: tick k is scheduled at t0 + k * period
        last: Scene | None = None
        arrived = 0.0
        while True:
            scheduled = t0 + k * period
            if cfg.duration_s is not None and k * period >= cfg.duration_s - 1e-9:
                break
            now = clock()
            if now < scheduled:
                self.sleep(scheduled - now)
                now = clock()
            stats.jitters_s.append(now - scheduled)
            scene, skipped = self.source.poll(now)
            for frame in skipped:
                self.skipped(frame, stats.ticks)
            self.gaps()
            if scene is not None:
                stats.frames += 1
                last, arrived = scene, now
            elapsed = now - t0
            # the newest scene (again, until a newer one comes); the core scans when it is
            # stale or empty
            decision, latency = self.decide(last, elapsed, None if last is None else now - arrived, scene is not None)
            go_on = self.emit(decision, latency, now)
            deadline = scheduled + period
            end = clock()
            k += 1
            if end > deadline:  # this tick overran the next one's slot: a miss, and no burst
                stats.deadline_misses += 1
                skip = math.ceil((end - deadline) / period - 1e-9)
                stats.slots_skipped += skip
                k += skip
            if not go_on or self.source.exhausted:
                break


def run(
    policy: QPolicy,
    source: Source,
    sink: Sink,
    config: RuntimeConfig = RuntimeConfig(),
    log: RunLog | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    handle_signals: bool = False,
) -> RunStats:
    """Run the gaze loop until the source ends, ``max_ticks``/``duration_s``, or Ctrl-C
    (``handle_signals``, from the main thread: or SIGTERM or SIGHUP; the stats say which,
    docs/design.md#how-a-run-stops).

    ``policy`` is anything with ``q_values(obs) -> (8,)`` (an :class:`~rlbam.agents.policy_file.MLPPolicy`
    on the robot). Every decision goes to ``sink.write``; ``log`` (a :class:`RunLog`) records
    every decision and every skipped frame, then the stats.
    """
    with stop_on_signals(handle_signals):
        runner = _Runner(policy, source, sink, config, log, clock, sleep)
        try:
            if log is not None:
                log.start(config.to_dict(), source=getattr(source, "name", type(source).__name__))
            if config.lockstep:
                runner.lockstep()
            else:
                runner.fixed_rate()
        except KeyboardInterrupt as exc:  # Ctrl-C, or (handle_signals) SIGTERM / SIGHUP
            runner.stats.interrupted = True
            runner.stats.stopped_by = signal.Signals(exc.signum).name if isinstance(exc, RunStopped) else "SIGINT"
        # from here on a second signal is ignored (handle_signals): the stats line gets written
        stats = runner.stats
        stats.dropped_frames = int(getattr(source, "dropped", 0))
        stats.elapsed_s = clock() - runner.t0
        # every decision is written: what the outputs lost is final, and goes in the stats
        # record (the log's own count is of the lines before it: the record cannot count itself)
        stats.sink_lost, stats.sink_error = int(getattr(sink, "lost", 0)), getattr(sink, "error", None)
        if log is not None:
            stats.log_lost, stats.log_error = int(getattr(log, "lost", 0)), getattr(log, "error", None)
            log.stats(stats.to_dict())
            stats.log_lost, stats.log_error = int(getattr(log, "lost", 0)), getattr(log, "error", None)
    return stats
