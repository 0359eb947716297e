"""One vocabulary for the decision core's settings: ``rlbam run``, ``rlbam ros`` and ``gaze.launch``.

Each setting has one name (the ROS parameter and launch-file ``arg``; the command-line option is
the same with ``-`` for ``_``), one default (from the runtime's configs, one home each) and one
help text. ``rlbam run`` (typer), the node's argparse parser (:mod:`rlbam.runtime.ros.options`)
and ``launch/gaze.launch`` take them from here; a test checks the launch file against this
table. ``run`` still accepts the names it had before (``--stale-after``, ``--dwell``,
``--scan-period``, ``--scan-amplitude``, ``--cut-window``) as aliases.

Plain Python, no typer or rospy: both installs read it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rlbam.runtime.core import CoreConfig
from rlbam.runtime.decision import MIN_CONFIDENCE, MIN_MARGIN
from rlbam.runtime.ros.scene import TrackerConfig
from rlbam.runtime.stability import CueFilterConfig, StabilityConfig

_STABILITY, _CUE_FILTER = StabilityConfig(), CueFilterConfig()


@dataclass(frozen=True)
class SharedOption:
    name: str  # ROS parameter, launch arg, and (with - for _) the option of run and ros
    default: Any
    help: str
    old_run_name: str | None = None  # what rlbam run called it before, still accepted

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    def run_flags(self) -> tuple[str, ...]:
        return (self.flag,) if self.old_run_name is None else (self.flag, self.old_run_name)


SHARED_OPTIONS: tuple[SharedOption, ...] = (
    SharedOption("rate", TrackerConfig.rate_hz, "Decisions per second (the paper's 30 Hz)."),
    SharedOption("stale_s", CoreConfig.stale_after_s,
                 "With no new perception for this many seconds the robot scans the room (source stale); "
                 "ros: 0 turns it off.", "--stale-after"),
    SharedOption("min_confidence", MIN_CONFIDENCE,
                 "Oversight flag when the softmax confidence of the chosen target is below this (the paper's, Sec. VI.C)."),
    SharedOption("min_margin", MIN_MARGIN,
                 "Oversight flag when the Q-margin (best minus second-best Q) is below this (the paper's)."),
    SharedOption("scan_period_s", CoreConfig.scan_period_s, "Scanning gaze: seconds per left-right sweep.", "--scan-period"),
    SharedOption("scan_amplitude_deg", CoreConfig.scan_amplitude_deg,
                 "Scanning gaze: azimuth amplitude in degrees (sweeps -A..+A, 0 = straight ahead).", "--scan-amplitude"),
    SharedOption("steady", True, "Gaze stability (dwell / hysteresis) and the per-person cue filter "
                 "(docs/design.md#gaze-stability); off: the raw policy every tick."),
    SharedOption("dwell_s", _STABILITY.min_dwell_s,
                 "Seconds on a target before an ordinary challenger may take over.", "--dwell"),
    SharedOption("confirm_ticks", _STABILITY.confirm_ticks,
                 "A challenger must be the policy's choice this many ticks in a row."),
    SharedOption("switch_margin", _STABILITY.switch_margin,
                 "A challenger this much better in Q wins at once, dwell or not (0: off)."),
    SharedOption("cut_window_s", _STABILITY.cut_window_s,
                 "A person entering or starting to speak (the paper's top cues) cuts the dwell within this many "
                 "seconds of the cue's start.", "--cut-window"),
    SharedOption("confirm_frames", _CUE_FILTER.confirm_frames,
                 "Cue filter: a new activity counts once this many frames in a row report it."),
    SharedOption("smoothing", _CUE_FILTER.position_alpha,
                 "Cue filter: weight of the newest frame in the moving average of position and orientation (1: none)."),
    SharedOption("coast_frames", _CUE_FILTER.coast_frames,
                 "Cue filter: a person missing from at most this many frames in a row is kept where last seen."),
)
OPTIONS_BY_NAME: dict[str, SharedOption] = {o.name: o for o in SHARED_OPTIONS}


def shared(name: str) -> SharedOption:
    return OPTIONS_BY_NAME[name]
