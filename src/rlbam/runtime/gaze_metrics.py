"""How steady and how right a stream of gaze decisions is (docs/design.md#gaze-stability).

* **switches per minute**: how often the gaze moves to another target;
* **time on target**: the share of ticks whose target is the true target, the EA argmax of
  the true scene (the ground truth of validation);
* **reaction time** to a new top-priority cue: when a person starts one of the paper's
  highest-ranked cues (entering, speaking) and so becomes the true target, the time until the
  gaze first reaches them (a miss when it does not within ``window_s``).

Plain Python; used by ``benchmarks/gaze_stability.py`` and the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rlbam.world.saliency import PAPER, SaliencyProfile, ground_truth
from rlbam.world.scene import Scene

TOP_CUES: tuple[str, ...] = ("entering", "speaking")


def true_targets(scenes: Sequence[Scene], profile: SaliencyProfile = PAPER) -> list[int]:
    return [ground_truth(s, profile) for s in scenes]


def switches(actions: Sequence[int]) -> int:
    return sum(1 for a, b in zip(actions, actions[1:]) if a != b)


def switches_per_minute(actions: Sequence[int], rate_hz: float) -> float:
    minutes = len(actions) / rate_hz / 60.0
    return switches(actions) / minutes if minutes > 0 else 0.0


def time_on_target(actions: Sequence[int], truth: Sequence[int]) -> float:
    if len(actions) != len(truth):
        raise ValueError(f"actions: {len(actions)} decisions for {len(truth)} true targets")
    return float(np.mean([a == b for a, b in zip(actions, truth)])) if actions else 0.0


@dataclass(frozen=True)
class CueEvent:
    """A person starting a top-priority cue and thereby becoming the true target."""

    frame: int
    slot: int


def top_cue_events(scenes: Sequence[Scene], truth: Sequence[int], cues: tuple[str, ...] = TOP_CUES) -> list[CueEvent]:
    events = []
    before: dict[int, str] = {}
    for k, scene in enumerate(scenes):
        now = {p.slot: p.activity for p in scene.persons}
        for slot, activity in now.items():
            if activity in cues and before.get(slot) != activity and truth[k] == slot - 1:
                events.append(CueEvent(k, slot))
        before = now
    return events


def reaction_times(actions: Sequence[int], events: Sequence[CueEvent], rate_hz: float,
                   window_s: float = 3.0) -> list[float | None]:
    """Seconds from each event to the first decision on its person (None: not within the window)."""
    out: list[float | None] = []
    horizon = int(round(window_s * rate_hz))
    for e in events:
        hit = next((k for k in range(e.frame, min(len(actions), e.frame + horizon + 1)) if actions[k] == e.slot - 1), None)
        out.append(None if hit is None else (hit - e.frame) / rate_hz)
    return out
