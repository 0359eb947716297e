"""The ROS bridge's scene builder, without ROS: slots, cue priority, memory, TF pose."""

import math

import pytest

from rlbam.runtime.ros.bridge import PARAM_DEFAULTS, build_parser, not_ros_python_message, resolve_options
from rlbam.runtime.ros.scene import (
    GESTURE_ARMS_CROSSED,
    GESTURE_OTHER,
    GESTURE_WAVING,
    SceneTracker,
    TrackerConfig,
    normalise_expression,
    pose_from_transform,
    yaw_quaternion,
)
from rlbam.world.scene import Scene

DT = 1 / 30


def tracker(**kw):
    kw.setdefault("entering_s", 0.0)
    kw.setdefault("leaving_s", 0.0)
    logs = []
    return SceneTracker(TrackerConfig(**kw), log=logs.append), logs


def place(tr, ids, now, dist=2.0):
    for k, i in enumerate(ids):
        tr.set_pose(i, dist, 0.3 * k, 0.0, now)


# ------------------------------------------------------------------------------- slots


def test_an_id_keeps_its_slot_and_a_new_one_takes_the_lowest_free():
    tr, _ = tracker()
    tr.set_tracked(["a", "b", "c"], 0.0)
    assert tr.slots() == {"a": 1, "b": 2, "c": 3}
    tr.set_tracked(["c", "b", "a"], 0.1)  # another order changes nothing
    assert tr.slots() == {"a": 1, "b": 2, "c": 3}
    tr.set_tracked(["b", "c"], 0.2)  # a leaves (leaving_s = 0: at once)
    assert tr.slots() == {"b": 2, "c": 3}
    tr.set_tracked(["b", "c", "d", "e"], 0.3)
    assert tr.slots() == {"d": 1, "b": 2, "c": 3, "e": 4}
    tr.set_tracked(["e", "d", "b", "c"], 0.4)
    assert tr.slots() == {"d": 1, "b": 2, "c": 3, "e": 4}


def test_the_seventh_id_is_ignored_and_logged_once_then_takes_a_freed_slot():
    tr, logs = tracker()
    ids = list("abcdefg")
    update = tr.set_tracked(ids, 0.0)
    assert tr.slots() == {i: k + 1 for k, i in enumerate("abcdef")}
    assert update.ignored == ("g",) and tr.slot_of("g") is None
    assert len(logs) == 1 and "'g'" in logs[0] and "6 slots" in logs[0]
    tr.set_tracked(ids, 0.1)
    assert len(logs) == 1  # reported once, not at every message
    place(tr, ids, 0.1)
    assert [p.slot for p in tr.tick(0.1).persons] == [1, 2, 3, 4, 5, 6]
    tr.set_tracked(list("bcdefg"), 0.2)  # c... a leaves: g gets its slot
    assert tr.slot_of("g") == 1
    assert tr.slot_of("b") == 2


def test_a_lost_id_is_leaving_at_its_last_pose_then_its_slot_frees():
    tr, _ = tracker(leaving_s=1.0)
    tr.set_tracked(["a", "b"], 0.0)
    tr.set_pose("a", 1.5, 0.2, 0.0, 0.0)
    tr.set_pose("b", 2.5, -0.2, 0.0, 0.0)
    update = tr.set_tracked(["b"], 0.5)
    assert update.lost == ("a",)
    scene = tr.tick(0.6)
    a = scene.person(1)
    assert (a.activity, a.x, a.y) == ("leaving", 1.5, 0.2)
    assert tr.live_ids() == ["b"]  # no pose look-ups for a lost id
    tr.set_tracked(["b", "c"], 0.7)  # a still holds slot 1: c gets 3
    assert tr.slots() == {"a": 1, "b": 2, "c": 3}
    scene = tr.tick(1.5)
    assert scene.person(1) is None and tr.slot_of("a") is None
    tr.set_tracked(["b", "c", "d"], 1.6)
    assert tr.slot_of("d") == 1


def test_an_id_tracked_again_before_its_slot_frees_resumes_it():
    tr, _ = tracker(leaving_s=1.0, entering_s=0.5)
    tr.set_tracked(["a"], 0.0)
    tr.set_pose("a", 2.0, 0.0, 0.0, 0.0)
    tr.set_tracked([], 1.0)
    assert tr.activity("a", 1.1) == "leaving"
    update = tr.set_tracked(["a"], 1.2)
    assert update.resumed == ("a",) and tr.slot_of("a") == 1
    assert tr.activity("a", 1.2) == "idle"  # not entering again


# ---------------------------------------------------------------------------- activity


def test_cue_priority_entering_speaking_gesturing_expression_idle():
    tr, _ = tracker(entering_s=1.0)
    tr.set_tracked(["a"], 0.0)
    tr.set_speaking("a", True, 0.1)
    tr.set_gesture("a", GESTURE_WAVING, 0.1)
    tr.set_expression("a", "happy", 0.1)
    assert tr.activity("a", 0.5) == "entering"  # first: newly tracked
    t = 1.2
    tr.set_gesture("a", GESTURE_WAVING, t)
    tr.set_expression("a", "happy", t)
    assert tr.activity("a", t) == "speaking"
    tr.set_speaking("a", False, t)
    assert tr.activity("a", t) == "gesturing"
    tr.set_gesture("a", GESTURE_OTHER, t)
    assert tr.activity("a", t) == "expression"
    tr.set_expression("a", "neutral", t)
    assert tr.activity("a", t) == "idle"


def test_gesture_and_expression_time_out_speaking_is_a_state():
    tr, _ = tracker(cue_timeout_s=1.0)
    tr.set_tracked(["a", "b"], 0.0)
    tr.set_gesture("a", GESTURE_WAVING, 0.0)
    tr.set_expression("b", "surprised", 0.0)
    assert (tr.activity("a", 0.9), tr.activity("b", 0.9)) == ("gesturing", "expression")
    assert (tr.activity("a", 1.1), tr.activity("b", 1.1)) == ("idle", "idle")
    tr.set_speaking("a", True, 0.0)
    assert tr.activity("a", 60.0) == "speaking"


def test_postures_are_not_gesturing_and_quoted_expressions_count():
    tr, _ = tracker()
    tr.set_tracked(["a", "b"], 0.0)
    tr.set_gesture("a", GESTURE_ARMS_CROSSED, 0.0)
    assert tr.activity("a", 0.0) == "idle"
    tr.set_expression("b", '"happy"', 0.0)  # ROS 1's Expression.HAPPY keeps its quotes
    assert tr.activity("b", 0.0) == "expression"
    tr.set_expression("b", '"neutral"', 0.0)
    assert tr.activity("b", 0.0) == "idle"
    assert normalise_expression(' "Happy" ') == "happy"


def test_moving_away_is_leaving_but_speaking_outranks_it():
    tr, _ = tracker(leaving_speed_mps=0.3, leaving_window_s=0.5)
    tr.set_tracked(["a"], 0.0)
    for k in range(20):  # 0.6 m/s away from the robot
        t = k * DT
        tr.set_pose("a", 1.5 + 0.6 * t, 0.0, 180.0, t)
    assert tr.activity("a", t) == "leaving"
    tr.set_speaking("a", True, t)
    assert tr.activity("a", t) == "speaking"
    tr.set_speaking("a", False, t)
    for k in range(20, 40):  # stands still again
        tr.set_pose("a", 1.5 + 0.6 * 19 * DT, 0.0, 180.0, k * DT)
    assert tr.activity("a", 39 * DT) == "idle"


def test_walking_towards_the_robot_is_not_leaving():
    tr, _ = tracker()
    tr.set_tracked(["a"], 0.0)
    for k in range(20):
        tr.set_pose("a", 3.0 - 0.6 * k * DT, 0.0, 0.0, k * DT)
    assert tr.activity("a", 19 * DT) == "idle"


# ------------------------------------------------------------------------------ memory


def test_eam_is_100_the_tick_after_speaking_stops_then_fades_by_0_9():
    tr, _ = tracker()
    tr.set_tracked(["a"], 0.0)
    tr.set_pose("a", 2.0, 0.0, 0.0, 0.0)
    tr.set_speaking("a", True, 0.0)
    eams = [tr.tick(k * DT).person(1).eam for k in range(5)]
    assert eams == [0.0] * 5  # no memory while the cue lasts
    tr.set_speaking("a", False, 5 * DT)
    after = [tr.tick((5 + k) * DT) for k in range(4)]
    assert [s.person(1).activity for s in after] == ["idle"] * 4
    assert [s.person(1).eam for s in after] == pytest.approx([100.0, 90.0, 81.0, 72.9])


def test_eam_starts_at_0_and_entering_ends_in_memory():
    tr, _ = tracker(entering_s=3 * DT - 1e-9)
    tr.set_tracked(["a"], 0.0)
    tr.set_pose("a", 2.0, 0.0, 0.0, 0.0)
    scenes = [tr.tick(k * DT) for k in range(5)]
    assert [s.person(1).activity for s in scenes] == ["entering"] * 3 + ["idle"] * 2
    assert [s.person(1).eam for s in scenes] == pytest.approx([0, 0, 0, 100, 90])


def test_eam_decay_is_rescaled_to_the_tick_rate():
    tr, _ = tracker(rate_hz=15.0)
    tr.set_tracked(["a"], 0.0)
    tr.set_pose("a", 2.0, 0.0, 0.0, 0.0)
    tr.set_speaking("a", True, 0.0)
    tr.tick(0.0)
    tr.set_speaking("a", False, 0.0)
    assert [tr.tick(k / 15).person(1).eam for k in (1, 2)] == pytest.approx([100.0, 81.0])


def test_a_person_without_a_pose_holds_a_slot_but_is_not_in_the_scene():
    tr, _ = tracker()
    tr.set_tracked(["a", "b"], 0.0)
    tr.set_pose("b", 2.0, 1.0, 10.0, 0.0)
    scene = tr.tick(0.0, gaze="person2", t=1.25)
    assert isinstance(scene, Scene) and [p.slot for p in scene.persons] == [2]
    assert (scene.gaze, scene.t) == ("person2", 1.25)
    assert Scene.from_json(scene.to_json()) == scene


# -------------------------------------------------------------------------------- pose


def facing_robot(x, y):
    return yaw_quaternion(math.atan2(-y, -x))


@pytest.mark.parametrize("x,y", [(2.0, 0.0), (1.0, 1.0), (1.5, -2.0), (-1.0, 0.5)])
def test_a_person_facing_the_robot_has_theta_0(x, y):
    px, py, theta = pose_from_transform((x, y, 1.6), facing_robot(x, y))
    assert (px, py) == (x, y)
    assert theta == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("x,y", [(2.0, 0.0), (1.0, 1.0), (1.5, -2.0)])
def test_a_person_facing_away_has_theta_180(x, y):
    _, _, theta = pose_from_transform((x, y, 0.0), yaw_quaternion(math.atan2(y, x)))
    assert abs(theta) == pytest.approx(180.0)
    assert -180.0 <= theta < 180.0  # the scene parser's range


def test_theta_is_positive_when_the_robot_is_on_the_persons_left():
    # at (2, 0) facing +y (north): the robot, to the west, is on the person's left
    _, _, theta = pose_from_transform((2.0, 0.0, 0.0), yaw_quaternion(math.pi / 2))
    assert theta == pytest.approx(90.0)
    _, _, theta = pose_from_transform((2.0, 0.0, 0.0), yaw_quaternion(-math.pi / 2))
    assert theta == pytest.approx(-90.0)


def test_pose_ignores_pitch_and_quaternion_scale():
    # a face frame looking at the robot and tilted down 30 degrees still faces it
    yaw, pitch = math.pi, math.radians(30)
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    q = (-sy * sp, cy * sp, sy * cp, cy * cp)  # yaw then pitch (z then y)
    _, _, theta = pose_from_transform((2.0, 0.0, 1.6), tuple(3 * v for v in q))
    assert theta == pytest.approx(0.0, abs=1e-9)


def test_an_undefined_facing_keeps_the_fallback():
    straight_up = (0.0, -math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))  # x axis -> +z
    assert pose_from_transform((2.0, 0.0, 0.0), straight_up, fallback_theta_deg=42.0)[2] == 42.0
    assert pose_from_transform((2.0, 0.0, 0.0), (0, 0, 0, 0), fallback_theta_deg=7.0) == (2.0, 0.0, 7.0)


def test_transforms_feed_the_scene():
    tr, _ = tracker()
    tr.set_tracked(["near", "far"], 0.0)
    tr.set_transform("near", (1.0, 0.5, 1.7), facing_robot(1.0, 0.5), 0.0)
    tr.set_transform("far", (3.0, -1.0, 1.7), yaw_quaternion(math.atan2(-1.0, 3.0)), 0.0)
    scene = tr.tick(0.0)
    near, far = scene.person(1), scene.person(2)
    assert (near.x, near.y, near.theta_deg) == pytest.approx((1.0, 0.5, 0.0))
    assert (far.x, far.y, abs(far.theta_deg)) == pytest.approx((3.0, -1.0, 180.0))


def test_tracker_config_is_checked():
    with pytest.raises(ValueError, match="entering_s"):
        TrackerConfig(entering_s=-1)
    with pytest.raises(ValueError, match="rate_hz"):
        TrackerConfig(rate_hz=0)


# ------------------------------------------------------------- the node's option plumbing


def test_options_come_from_the_command_line_then_the_ros_params_then_the_defaults():
    args = build_parser().parse_args(["--policy", "p.npz", "--base-frame", "odom"])
    params = {"~base_frame": "map", "~rate": 15, "~tracked_topic": "/humans/persons/tracked"}
    got = resolve_options(args, lambda name, default: params.get(name, default))
    assert got["base_frame"] == "odom"  # the command line wins
    assert got["rate"] == 15.0 and isinstance(got["rate"], float)
    assert got["tracked_topic"] == "/humans/persons/tracked" and got["frame_prefix"] == "person_"
    plain = resolve_options(build_parser().parse_args(["--policy", "p.npz"]))
    assert plain["frame_prefix"] == "body_" and plain["tracked_topic"] == PARAM_DEFAULTS["tracked_topic"]
    assert plain["look_at_topic"] == "/look_at" and plain["base_frame"] == "base_link"


def test_without_rospy_the_message_gives_the_exact_command():
    text = not_ros_python_message(["--policy", "/tmp/p.npz", "--rate", "30"])
    assert "-m rlbam.runtime.ros.bridge --policy /tmp/p.npz --rate 30" in text
    assert "--system-site-packages" in text


def test_rlbam_ros_without_rospy_prints_the_command_for_the_ros_python(tmp_path, monkeypatch):
    import importlib.util

    import numpy as np
    from typer.testing import CliRunner

    from rlbam.cli import app
    from rlbam.agents.policy_file import MLPPolicy

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rospy" else real_find_spec(name, *a))
    monkeypatch.setenv("RLBAM_ROS_VENV", str(tmp_path / "venv"))
    policy = MLPPolicy([np.zeros((131, 8))], [np.zeros(8)]).save(tmp_path / "p.npz")
    result = CliRunner().invoke(app, ["ros", "--policy", str(policy), "--base-frame", "odom",
                                      "--disable-attention-manager", "--entering-s", "1.5"])
    assert result.exit_code == 2
    text = result.output
    assert "cannot import rospy" in text and "--system-site-packages" in text
    expected = (f"{tmp_path / 'venv' / 'bin' / 'python'} -m rlbam.runtime.ros.bridge --policy {policy} "
                "--base-frame odom --disable-attention-manager --entering-s 1.5")
    assert expected in text
    missing = CliRunner().invoke(app, ["ros", "--policy", str(tmp_path / "nope.npz")])
    assert missing.exit_code == 2 and "no such file" in missing.output
