"""Time that runs backwards never freezes the gaze, and the invalid-Q fallback scans (issue 18)."""

from __future__ import annotations

import dataclasses

import numpy as np

from rlbam.world.perception import NOISE_FREE
from rlbam.agents.policy_file import MLPPolicy
from rlbam.runtime.core import CoreConfig
from rlbam.runtime.decision import LookAtConfig, look_at_point
from rlbam.runtime.loop import RuntimeConfig, run
from rlbam.runtime.sources import ReplaySource, SimulatorSource
from rlbam.world.scene import TARGETS, Scene


class _Sink:
    broken = False

    def __init__(self) -> None:
        self.decisions: list = []

    def write(self, decision) -> None:
        self.decisions.append(decision)


def _policy() -> MLPPolicy:
    """Small weights: small Q-margins, so that the dwell rule decides often (and froze the gaze)."""
    g = np.random.default_rng(0)
    sizes = (131, 128, 64, 8)
    return MLPPolicy([g.normal(0, 0.1, (a, b)) for a, b in zip(sizes, sizes[1:])], [g.normal(0, 0.1, b) for b in sizes[1:]])


def _replay(policy, scenes, stamps):
    sink = _Sink()
    stats = run(policy, ReplaySource([dataclasses.replace(s, t=t) for s, t in zip(scenes, stamps)]), sink,
                RuntimeConfig(lockstep=True))
    return stats, sink.decisions


def test_a_stream_stamped_backwards_decides_as_the_same_stream_stamped_forwards():
    scenes = SimulatorSource("active_engagement", 10.0, 0, NOISE_FREE, None).scenes
    n = len(scenes)
    forward, f = _replay(_policy(), scenes, [i / 32 for i in range(n)])  # binary-exact steps
    backward, b = _replay(_policy(), scenes, [10 - i / 32 for i in range(n)])  # the t = 10 - 0.033 i
    assert forward.clock_backwards == 0 and backward.clock_backwards == n - 1
    assert [d.action for d in b] == [d.action for d in f]
    assert backward.decisions == forward.decisions and backward.decisions["hold"] < n / 2
    assert [d.t for d in b] == [10 - i / 32 for i in range(n)]  # the frames' own stamps are kept


class _NaNPolicy:
    def q_values(self, obs):
        return np.full(8, np.nan)


def test_invalid_q_values_scan_the_room_as_the_docs_say():
    scenes = SimulatorSource("departure_reentry", 4.0, 0, NOISE_FREE, None).scenes
    stamps = [i / 30 for i in range(len(scenes))]
    _, decisions = _replay(_NaNPolicy(), scenes, stamps)
    core = CoreConfig()
    assert {d.source for d in decisions if d.target == "environment"} >= {"invalid_q"}
    for d, t in zip(decisions, stamps):
        if d.source == "invalid_q":
            assert d.oversight and d.look_at == look_at_point(Scene(), TARGETS.index("environment"), LookAtConfig(), core.scan_azimuth_deg(t))
    sweep = {d.look_at for d in decisions if d.source == "invalid_q"}
    assert len(sweep) > 10  # the gaze sweeps, it does not sit on one point


def test_stamps_near_the_float_limit_going_back_and_forth_never_break_the_clock():
    from rlbam.runtime.core import DecisionCore

    core = DecisionCore(_policy())
    for t in (1e308, 0.0, 1.7e308, 5.0, 1.79e308, -1e308, 3.0):
        clock = core.monotonic_clock(t)
        assert np.isfinite(clock)
        core.config.scan_azimuth_deg(clock)  # the sweep takes it (no math domain error)
