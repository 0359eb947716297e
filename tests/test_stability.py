"""The decision core's gaze stability: the cue filter, the dwell / hysteresis rule, one core for
run and ROS, the launch file's parameters, and the stability metrics."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from rlbam.runtime.core import CoreConfig, DecisionCore
from rlbam.runtime.gaze_metrics import reaction_times, switches, switches_per_minute, time_on_target, top_cue_events
from rlbam.runtime.loop import RuntimeConfig, run
from rlbam.runtime.sources import ReplaySource, perceive_stream
from rlbam.runtime.stability import NO_FILTER, OFF, CueFilter, CueFilterConfig, GazeHold, StabilityConfig
from rlbam.world.saliency import ground_truth
from rlbam.world.scene import Person, Scene
from rlbam.world.simulator import simulate
from rlbam.validation import DEFAULT_NOISE

REPO = Path(__file__).resolve().parents[1]
DT = 1.0 / 30.0


class EAPolicy:
    """Q = the EA of each target in the scene the observation encodes (an ideal policy on
    what it perceives), read back exactly as validation's oracle does."""

    def __init__(self) -> None:
        from rlbam.validation import OraclePolicy

        self.oracle = OraclePolicy()

    def q_values(self, obs):
        return self.oracle.q_values(obs)


class ListSink:
    broken = False

    def __init__(self):
        self.decisions = []

    def write(self, d):
        self.decisions.append(d)


def person(slot, x=1.0, y=0.0, activity="idle", theta=0.0):
    return Person(slot=slot, x=x, y=y, activity=activity, theta_deg=theta)


# ------------------------------------------------------------------------------ cue filter


def test_cue_filter_confirms_a_new_activity_and_ignores_a_one_frame_flicker():
    f = CueFilter(CueFilterConfig(confirm_frames=2, position_alpha=1.0))
    seen = [f.update(Scene(persons=(person(1, activity=a),), t=k * DT)).person(1).activity
            for k, a in enumerate(["idle", "speaking", "idle", "speaking", "speaking", "speaking"])]
    assert seen == ["idle", "idle", "idle", "idle", "speaking", "speaking"]


def test_cue_filter_coasts_a_missed_person_then_drops_them_and_smooths_position():
    f = CueFilter(CueFilterConfig(coast_frames=2, position_alpha=0.5))
    f.update(Scene(persons=(person(1, x=2.0),)))
    assert f.update(Scene(persons=(person(1, x=3.0),))).person(1).x == pytest.approx(2.5)
    assert f.update(Scene()).person(1).x == pytest.approx(2.5)  # missed once: kept where last seen
    assert f.update(Scene()).person(1) is not None
    assert f.update(Scene()).person(1) is None  # a third miss: gone
    # a jump larger than reset_jump_m is a new person in the slot: no averaging with the old one
    f.update(Scene(persons=(person(2, x=1.0),)))
    assert f.update(Scene(persons=(person(2, x=4.0),))).person(2).x == 4.0


def test_cue_filter_off_returns_the_scene_itself():
    scene = Scene(persons=(person(1),))
    assert CueFilter(NO_FILTER).update(scene) is scene


@pytest.mark.parametrize("bad, field", [({"confirm_frames": 0}, "confirm_frames"), ({"position_alpha": 0.0}, "position_alpha"),
                                        ({"coast_frames": -1}, "coast_frames")])
def test_cue_filter_config_names_the_bad_field(bad, field):
    with pytest.raises(ValueError, match=field):
        CueFilterConfig(**bad)


# --------------------------------------------------------------------------------- the hold


def _q(best: int, value: float = 5.0) -> np.ndarray:
    q = np.zeros(8)
    q[best] = value
    return q


def test_hold_needs_the_dwell_and_k_ticks_in_a_row():
    hold = GazeHold(StabilityConfig(min_dwell_s=1.0, confirm_ticks=3, switch_margin=math.inf, cut_cues=()))
    scene = Scene(persons=(person(1), person(2)))
    assert hold.choose(_q(0), 0, scene, 0.0) == 0  # the first target is taken at once
    # person2 wins from t=0.1 on, but the dwell on person1 lasts until t=1.0
    chosen = [hold.choose(_q(1), 1, scene, t) for t in (0.1, 0.5, 0.9, 1.0, 1.1)]
    assert chosen == [0, 0, 0, 1, 1]
    # an interrupted challenge starts counting again
    hold = GazeHold(StabilityConfig(min_dwell_s=0.0, confirm_ticks=3, switch_margin=math.inf, cut_cues=()))
    hold.choose(_q(0), 0, scene, 0.0)
    assert [hold.choose(_q(p), p, scene, 1 + i * DT) for i, p in enumerate([1, 1, 0, 1, 1, 1])] == [0, 0, 0, 0, 0, 1]


def test_a_person_starting_to_speak_cuts_the_dwell_once():
    hold = GazeHold(StabilityConfig(min_dwell_s=5.0, confirm_ticks=10, switch_margin=math.inf))
    idle = Scene(persons=(person(1), person(2)))
    speaks = Scene(persons=(person(1), person(2, activity="speaking")))
    hold.observe(idle, 0.0)
    assert hold.choose(_q(0), 0, idle, 0.0) == 0
    hold.observe(speaks, 0.1)
    assert hold.choose(_q(1), 1, speaks, 0.1) == 1  # cut: no dwell, no k ticks
    # back to person1 only through the ordinary rule (the onset cut once)
    hold.observe(speaks, 0.2)
    assert hold.choose(_q(0), 0, speaks, 0.2) == 1


def test_a_top_cue_does_not_cut_away_from_another_top_cue():
    hold = GazeHold(StabilityConfig(min_dwell_s=5.0, confirm_ticks=10, switch_margin=math.inf))
    one = Scene(persons=(person(1, activity="speaking"), person(2)))
    both = Scene(persons=(person(1, activity="speaking"), person(2, activity="speaking")))
    hold.observe(one, 0.0)
    hold.choose(_q(0), 0, one, 0.0)
    hold.observe(both, 0.1)
    assert hold.choose(_q(1), 1, both, 0.1) == 0


def test_a_big_q_margin_and_a_vanished_target_switch_at_once():
    hold = GazeHold(StabilityConfig(min_dwell_s=5.0, confirm_ticks=10, switch_margin=3.0, cut_cues=()))
    scene = Scene(persons=(person(1), person(2)))
    hold.choose(_q(0), 0, scene, 0.0)
    q = np.zeros(8)
    q[0], q[1] = 1.0, 3.5
    assert hold.choose(q, 1, scene, 0.1) == 0  # 2.5 better: not enough
    q[1] = 4.0
    assert hold.choose(q, 1, scene, 0.2) == 1  # 3 better: at once
    assert hold.choose(_q(2), 2, Scene(persons=(person(3),)), 0.3) == 2  # person2 is gone


# ------------------------------------------------------------------------------- the core


def test_core_falls_back_when_nobody_is_present_even_with_an_object():
    from rlbam.world.scene import SceneObject

    core = DecisionCore(EAPolicy())
    d, latency = core.step(Scene(object=SceneObject(1.0, 0.0)), clock_s=0.0)
    assert (d.source, d.target, latency) == ("empty", "environment", None)


def test_core_goes_stale_and_resumes_without_a_dwell():
    core = DecisionCore(EAPolicy(), CoreConfig(stale_after_s=0.5))
    scene = Scene(persons=(person(1, activity="speaking"),))
    assert core.step(None, clock_s=0.0, age_s=None)[0].source == "stale"
    assert core.step(scene, clock_s=0.1, age_s=0.0)[0].target == "person1"
    stale = core.step(scene, clock_s=0.7, age_s=0.6, fresh=False)[0]
    assert stale.source == "stale" and stale.t == pytest.approx(0.6)
    d = core.step(Scene(persons=(person(2, activity="speaking"),), t=0.8), clock_s=0.8, age_s=0.0)[0]
    assert d.target == "person2" and d.source == "policy"  # scanning is no target to dwell on


def test_run_lockstep_and_the_core_give_the_same_decisions_on_the_same_stream():
    """The same scene stream through rlbam run's loop and through the core the ROS node drives
    gives the same decisions (the node calls DecisionCore.step once per tick, as here)."""
    perceived = perceive_stream(simulate("multiparty", 10.0, 3), DEFAULT_NOISE, 3)
    sink = ListSink()
    run(EAPolicy(), ReplaySource(perceived), sink, RuntimeConfig(lockstep=True))
    core = DecisionCore(EAPolicy(), CoreConfig(stale_after_s=None))
    mine = [core.step(s, clock_s=s.t)[0] for s in perceived]
    assert [d.to_dict() for d in sink.decisions] == [d.to_dict() for d in mine]
    assert {d.source for d in mine} >= {"policy", "hold"}


def test_the_rule_steadies_an_ideal_policy_under_noise_without_losing_the_target():
    """An EA-argmax policy on noisy perception jitters; with the defaults it switches about as
    often as the true target changes and is on the true target at least as often."""
    raw_sw = steady_sw = ideal_sw = 0
    raw_on, steady_on, n = 0.0, 0.0, 0
    for seed in range(3):
        true = simulate("active_engagement", 20.0, seed)
        perceived = perceive_stream(true, DEFAULT_NOISE, seed)
        truth = [ground_truth(s) for s in true]
        for config, bucket in ((CoreConfig(None, stability=OFF, cue_filter=NO_FILTER), "raw"), (CoreConfig(None), "steady")):
            core = DecisionCore(EAPolicy(), config)
            actions = [core.step(s, clock_s=s.t)[0].action for s in perceived]
            if bucket == "raw":
                raw_sw += switches(actions)
                raw_on += time_on_target(actions, truth) * len(actions)
            else:
                steady_sw += switches(actions)
                steady_on += time_on_target(actions, truth) * len(actions)
        ideal_sw += switches(truth)
        n += len(truth)
    assert raw_sw > 5 * ideal_sw
    assert steady_sw <= 1.5 * ideal_sw
    assert steady_on >= raw_on


# ---------------------------------------------------------------------------- the metrics


def test_metrics_on_a_known_sequence():
    actions = [7, 7, 0, 0, 1, 1, 1, 0]
    truth = [7, 0, 0, 0, 1, 1, 1, 1]
    assert switches(actions) == 3
    assert switches_per_minute(actions, rate_hz=4.0) == pytest.approx(3 / (2.0 / 60.0))
    assert time_on_target(actions, truth) == pytest.approx(6 / 8)
    scenes = [Scene(), Scene(persons=(person(1, activity="speaking"),))] + \
        [Scene(persons=(person(1, activity="speaking"),))] * 6
    events = top_cue_events(scenes, [7, 0, 0, 0, 0, 0, 0, 0])
    assert [(e.frame, e.slot) for e in events] == [(1, 1)]
    assert reaction_times(actions, events, rate_hz=4.0) == [0.25]
    assert reaction_times([7] * 8, events, rate_hz=4.0, window_s=1.0) == [None]


# -------------------------------------------------------------------------- ROS package


def test_the_launch_file_exposes_every_parameter_with_the_nodes_defaults():
    from rlbam.runtime.ros.bridge import PARAM_DEFAULTS

    root = ET.parse(REPO / "launch" / "gaze.launch").getroot()
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    node = root.find("node")
    assert (node.get("pkg"), node.get("type")) == ("rlbam", "gaze_node")
    params = {p.get("name"): p.get("value") for p in node.findall("param")}
    assert set(params) == set(PARAM_DEFAULTS)
    assert all(params[k] == f"$(arg {k})" for k in params)
    for name, default in PARAM_DEFAULTS.items():
        if name == "policy":
            assert args[name] is None  # required
        elif isinstance(default, bool):
            assert args[name] == ("true" if default else "false")
        elif isinstance(default, (int, float)):
            assert float(args[name]) == default
        else:
            assert args[name] == default
    assert (REPO / "package.xml").is_file() and (REPO / "rviz" / "rlbam.rviz").is_file()
    assert (REPO / "scripts" / "gaze_node").stat().st_mode & 0o111  # executable: roslaunch runs it


def test_node_options_map_onto_the_core_and_name_the_option():
    from rlbam.runtime.ros.bridge import build_parser, core_config, resolve_options

    options = resolve_options(build_parser().parse_args(["--policy", "p"]))
    config = core_config(options)
    assert config.stale_after_s == 0.5 and config.stability == StabilityConfig() and config.cue_filter == CueFilterConfig()
    off = core_config(resolve_options(build_parser().parse_args(["--policy", "p", "--steady", "false", "--stale-s", "0"])))
    assert off.stability == OFF and off.cue_filter == NO_FILTER and off.stale_after_s is None
    with pytest.raises(ValueError, match="^dwell_s"):
        core_config(resolve_options(build_parser().parse_args(["--policy", "p", "--dwell-s", "-1"])))
    params = {"~steady": "false", "~confirm_ticks": "4"}
    got = resolve_options(build_parser().parse_args([]), lambda name, default: params.get(name, default))
    assert got["steady"] is False and got["confirm_ticks"] == 4
    assert config.stability.switch_margin == 5.0
    no_margin = core_config(resolve_options(build_parser().parse_args(["--policy", "p", "--switch-margin", "0"])))
    assert math.isinf(no_margin.stability.switch_margin)  # 0: off


def test_rlbam_without_typer_offers_the_ros_commands_and_says_where_the_rest_run(capsys):
    from rlbam.cli.ros_only import app

    assert app(["--help"]) == 0
    out = capsys.readouterr().out
    assert "ros" in out and "bag2jsonl" in out and "dev install" in out
    assert app(["train"]) == 2
    assert "'train' is not available here" in capsys.readouterr().err
