"""The ROS 1 bridge end to end: a real roscore on loopback, the node, a scripted ROS4HRI scene.

The node is started with ``roslaunch rlbam gaze.launch`` (the checkout on ROS_PACKAGE_PATH,
no catkin build) while ``rosbag record`` records the run. ROS in (IdsList, is_speaking,
Gesture, Expression, TF) -> the scene the bridge built (checked against the script) -> its
decisions (checked tick for tick against rlbam's DecisionCore replaying the published scene
stream with the same policy file: one decision core for run and ROS) -> /look_at and the RViz
markers (checked against the decisions and the TF positions); perception dies -> stale; the
statistics in rosout; the bag -> scene JSON lines and scored trials (rlbam bag2jsonl).

Needs Debian's ROS 1 (ros-core, python3-rospy, python3-tf2-ros, ...): skipped without it,
except with RLBAM_REQUIRE_ROS=1 (CI), where a missing ROS fails. The node and the script run
under the ROS Python (RLBAM_ROS_PYTHON, else the venv RLBAM_ROS_VENV or ~/.venvs/rlbam-ros,
else /usr/bin/python3) with this tree's src/ first on PYTHONPATH. Only 127.0.0.1 is used.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
import xmlrpc.client
from pathlib import Path

import numpy as np
import pytest

from rlbam.world.observation import OBS_DIM, SLOT_DIM
from rlbam.agents.policy_file import MLPPolicy
from rlbam.runtime.decision import DECISION_FIELDS, ROBOT_FIELDS
from rlbam.world.scene import ACTIVITIES, ENVIRONMENT, MAX_PERSONS, Scene

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
HEAD_HEIGHT = 1.6

# The scripted scene: positions in base_link, orientation as theta (0 = facing the robot).
PEOPLE = [
    {"id": "anna", "x": 1.0, "y": 0.5, "theta": 0.0},
    {"id": "ben", "x": 2.0, "y": -0.8, "theta": 45.0, "voice": "vben"},
    {"id": "cleo", "x": 3.0, "y": 1.5, "theta": 180.0},
    {"id": "dan", "x": 1.5, "y": -1.5, "theta": -60.0, "face": "fdan"},
]
ALL = [p["id"] for p in PEOPLE]
ENTERING_S = 0.6
LEAVING_S = 0.4
PHASES = [
    # ben speaks, cleo waves, dan smiles (Expression.HAPPY, quotes and all, as ROS 1 sends it)
    {"name": "enter", "duration": 1.6, "tracked": ALL, "speaking": {"vben": True},
     "gesture": {"cleo": 6}, "expression": {"fdan": '"happy"'}},
    {"name": "quiet", "duration": 1.0, "tracked": ALL, "speaking": {"vben": False},
     "gesture": {"cleo": 6}, "expression": {"fdan": '"happy"'}},
    {"name": "dan_leaves", "duration": 1.0, "tracked": ["anna", "ben", "cleo"], "speaking": {"vben": False},
     "gesture": {"cleo": 6}, "expression": {}},
    # the perception publishers stop: the node must go stale (0.5 s), not stare at the last target
    {"name": "perception_dies", "duration": 1.2, "silent": True, "tracked": [], "speaking": {}, "gesture": {},
     "expression": {}},
]

SCRIPT = textwrap.dedent(
    r'''
    """Scripted ROS4HRI perception for rlbam's bridge test; prints RESULT <json> at the end."""
    import json, math, sys, time

    import rospy
    import tf2_ros
    from geometry_msgs.msg import PointStamped, TransformStamped
    from std_msgs.msg import Bool, String

    from rlbam.runtime.ros import hri_msgs
    from rlbam.runtime.ros.scene import yaw_quaternion

    cfg = json.load(open(sys.argv[1]))
    rospy.init_node("rlbam_scripted_scene", disable_signals=True)
    hri = hri_msgs.load(prefer_installed=False)
    from visualization_msgs.msg import MarkerArray

    got = {"scenes": [], "decisions": [], "look_at": [], "marks": {}, "md5": hri_msgs.md5sums(hri), "markers": []}

    def on_markers(m):
        got["markers"].append([[k.ns, k.id, k.type, k.action, [k.color.r, k.color.g, k.color.b], k.text,
                                [k.pose.position.x, k.pose.position.y, k.pose.position.z], len(k.points),
                                k.header.frame_id] for k in m.markers])

    subs = [
        rospy.Subscriber("/rlbam/markers", MarkerArray, on_markers, queue_size=1000),
        rospy.Subscriber("/rlbam/world/scene", String, lambda m: got["scenes"].append(m.data), queue_size=1000),
        rospy.Subscriber("/rlbam/decision", String, lambda m: got["decisions"].append(m.data), queue_size=1000),
        rospy.Subscriber("/look_at", PointStamped, lambda m: got["look_at"].append(
            [m.header.stamp.to_sec(), m.header.frame_id, m.point.x, m.point.y, m.point.z]), queue_size=1000),
    ]
    tracked = rospy.Publisher(cfg["tracked_topic"], hri.IdsList, queue_size=10)
    speaking, gestures, expressions, matches = {}, {}, {}, []
    for p in cfg["people"]:
        voice, face = p.get("voice", p["id"]), p.get("face", p["id"])
        speaking[voice] = rospy.Publisher(f"/humans/voices/{voice}/is_speaking", Bool, queue_size=10, latch=True)
        gestures[p["id"]] = rospy.Publisher(f"/humans/bodies/{p['id']}/gesture", hri.Gesture, queue_size=10)
        expressions[face] = rospy.Publisher(f"/humans/faces/{face}/expression", hri.Expression, queue_size=10)
        for feature in ("voice", "face"):
            if feature in p:
                pub = rospy.Publisher(f"/humans/persons/{p['id']}/{feature}_id", String, queue_size=1, latch=True)
                pub.publish(String(data=p[feature]))
                matches.append(pub)
    frames = []
    for p in cfg["people"]:
        t = TransformStamped()
        t.header.stamp = rospy.Time.now()
        t.header.frame_id = "base_link"
        t.child_frame_id = cfg["frame_prefix"] + p["id"]
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = p["x"], p["y"], 1.65
        # facing the robot, turned by theta (positive: the robot on the person's left)
        yaw = math.atan2(-p["y"], -p["x"]) - math.radians(p["theta"])
        q = yaw_quaternion(yaw)
        t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = q
        frames.append(t)
    tf_static = tf2_ros.StaticTransformBroadcaster()
    tf_static.sendTransform(frames)

    deadline = time.monotonic() + cfg["ready_timeout_s"]
    while not got["decisions"] or tracked.get_num_connections() == 0:
        if time.monotonic() > deadline:
            print("RESULT " + json.dumps({"error": "the bridge published no decision / did not subscribe in time", **got}))
            sys.exit(0)
        time.sleep(0.05)

    for phase in cfg["phases"]:
        got["marks"][phase["name"]] = len(got["decisions"])
        end = time.monotonic() + phase["duration"]
        for voice, state in phase["speaking"].items():
            speaking[voice].publish(Bool(data=state))
        while time.monotonic() < end:
            if phase.get("silent"):  # perception died: nothing is published
                time.sleep(0.1)
                continue
            msg = hri.IdsList(ids=phase["tracked"])
            msg.header.stamp = rospy.Time.now()
            tracked.publish(msg)
            for body, gesture in phase["gesture"].items():
                g = hri.Gesture(gesture=gesture)
                g.header.stamp = rospy.Time.now()
                gestures[body].publish(g)
            for face, expression in phase["expression"].items():
                e = hri.Expression(expression=expression, confidence=0.9)
                e.header.stamp = rospy.Time.now()
                expressions[face].publish(e)
            time.sleep(0.1)
    got["marks"]["end"] = len(got["decisions"])
    time.sleep(0.3)
    for s in subs:
        s.unregister()
    print("RESULT " + json.dumps(got), flush=True)
    '''
)


# ------------------------------------------------------------------------------ ROS here?


def _ros_python() -> str:
    if os.environ.get("RLBAM_ROS_PYTHON"):
        return os.environ["RLBAM_ROS_PYTHON"]
    venv = Path(os.environ.get("RLBAM_ROS_VENV") or Path.home() / ".venvs" / "rlbam-ros")
    if (venv / "bin" / "python").exists():
        return str(venv / "bin" / "python")
    return "/usr/bin/python3"


def _why_no_ros(python: str) -> str | None:
    for tool, package in (("roscore", "ros-core"), ("roslaunch", "python3-roslaunch"), ("rosbag", "python3-rosbag"),
                          ("rospack", "rospack-tools")):
        if shutil.which(tool) is None:
            return f"{tool} is not on PATH (apt-get install {package})"
    if not Path(python).exists():
        return f"{python} does not exist"
    try:
        probe = subprocess.run([python, "-c", "import rospy, genpy, tf2_ros, numpy, geometry_msgs.msg, std_msgs.msg"],
                               capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return f"{python} took over 60 s to import rospy"
    if probe.returncode != 0:
        return f"{python} cannot import the ROS 1 modules: {probe.stderr.strip().splitlines()[-1:]}"
    return None


@pytest.fixture(scope="module")
def ros_python():
    python = _ros_python()
    why = _why_no_ros(python)
    if why is not None:
        if os.environ.get("RLBAM_REQUIRE_ROS") == "1":
            pytest.fail(f"RLBAM_REQUIRE_ROS=1 but ROS 1 is not usable: {why}")
        pytest.skip(f"ROS 1 is not installed: {why} (Debian: apt-get install ros-core python3-rospy "
                    "ros-std-msgs ros-geometry-msgs python3-genpy python3-tf2-ros python3-numpy)")
    return python


# ------------------------------------------------------------------------------- helpers


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _loopback_master(tmp_path: Path, *pythonpath: Path) -> tuple[int, str, dict[str, str]]:
    """A free port for a master on 127.0.0.1, its URI, and the environment of every process of one test: ROS's
    settings for loopback only, ROS_HOME (and its logs) under ``tmp_path``, rlbam's source and
    ``pythonpath`` first on PYTHONPATH."""
    port = _free_port()
    master = f"http://127.0.0.1:{port}"
    ros_home = tmp_path / "ros_home"
    ros_home.mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    env.update({
        "ROS_MASTER_URI": master, "ROS_IP": "127.0.0.1", "ROS_HOSTNAME": "127.0.0.1",
        "ROS_HOME": str(ros_home), "ROS_LOG_DIR": str(ros_home / "log"), "PYTHONUNBUFFERED": "1",
        "PYTHONPATH": os.pathsep.join([str(SRC), *map(str, pythonpath), *filter(None, [env.get("PYTHONPATH")])]),
    })
    return port, master, env


class _Transport(xmlrpc.client.Transport):
    def make_connection(self, host):
        conn = super().make_connection(host)
        conn.timeout = 2.0
        return conn


def _wait_for_master(uri: str, core: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        if core.poll() is not None:
            raise RuntimeError(f"roscore exited with {core.returncode}")
        try:
            code, _, _ = xmlrpc.client.ServerProxy(uri, transport=_Transport()).getSystemState("/rlbam_test")
            if code == 1:
                return
        except (OSError, xmlrpc.client.Error) as exc:
            last = exc
        time.sleep(0.1)
    raise TimeoutError(f"no ROS master at {uri} after {timeout} s ({last})")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def known_policy() -> MLPPolicy:
    """One linear layer whose Q-values encode a known rule: a present person scores 1 plus
    their cue (entering 9, speaking 8, gesturing 5, leaving 4, expression 3) plus 6 x EAM/100;
    the environment 0.5, the object 0."""
    w = np.zeros((OBS_DIM, 8), dtype=np.float32)
    b = np.zeros(8, dtype=np.float32)
    for slot in range(MAX_PERSONS):
        row = slot * SLOT_DIM
        w[row + 0, slot] = 1.0
        for k, activity in enumerate(ACTIVITIES):
            w[row + 1 + k, slot] = CUE_Q.get(activity, 0.0)
        w[row + 16, slot] = 6.0
    b[ENVIRONMENT] = 0.5
    return MLPPolicy([w], [b], {"source": "rlbam test: known linear rule"})


CUE_Q = {"entering": 9.0, "speaking": 8.0, "gesturing": 5.0, "leaving": 4.0, "expression": 3.0}


def rule_q(scene: Scene) -> list[float]:
    """The Q-values :func:`known_policy` encodes, computed from the scene directly."""
    q = [0.0] * 8
    for p in scene.persons:
        q[p.slot - 1] = 1.0 + CUE_Q.get(p.activity, 0.0) + 6.0 * min(p.eam / 100.0, 1.0)
    q[ENVIRONMENT] = 0.5
    return q


def _scene_activities(scene: Scene) -> dict[int, str]:
    return {p.slot: p.activity for p in scene.persons}


# --------------------------------------------------------------------------------- test


def test_bridge_end_to_end_on_a_real_roscore(ros_python, tmp_path):
    policy_path = known_policy().save(tmp_path / "policy.npz")
    port, master, env = _loopback_master(tmp_path)
    script = tmp_path / "scripted_scene.py"
    script.write_text(SCRIPT)
    config = tmp_path / "scene.json"
    config.write_text(json.dumps({
        "tracked_topic": "/humans/persons/tracked", "frame_prefix": "person_",
        "people": PEOPLE, "phases": PHASES, "ready_timeout_s": 30.0,
    }))
    env["ROS_PACKAGE_PATH"] = str(REPO)  # the checkout is the ROS package: no catkin build
    env["RLBAM_ROS_PYTHON"] = ros_python  # what scripts/gaze_node runs the node with
    bag = tmp_path / "scene.bag"
    logs = {name: open(tmp_path / f"{name}.log", "w+") for name in ("roscore", "bridge", "rosbag")}
    procs: list[subprocess.Popen] = []
    started = time.monotonic()
    try:
        core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=logs["roscore"],
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(core)
        _wait_for_master(master, core, timeout=30.0)
        recorder = subprocess.Popen(
            ["rosbag", "record", "--quiet", "-O", str(bag), "--regex", "/humans/.*|/tf|/tf_static|/rlbam/decision|/rlbam/world/scene"],
            env=env, stdout=logs["rosbag"], stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(recorder)
        # the node as a robot engineer starts it: roslaunch, the package found through ROS_PACKAGE_PATH
        bridge = subprocess.Popen(
            ["roslaunch", "--wait", "rlbam", "gaze.launch", f"policy:={policy_path}",
             "tracked_topic:=/humans/persons/tracked", "base_frame:=base_link", "rate:=30",
             f"entering_s:={ENTERING_S}", f"leaving_s:={LEAVING_S}", "bundled_msgs:=true",
             "disable_attention_manager:=true", "exit_after:=60", "stats_period_s:=1"],
            env=env, stdout=logs["bridge"], stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(bridge)
        scripted = subprocess.Popen([ros_python, str(script), str(config)], env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        procs.append(scripted)
        try:
            out, err = scripted.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            _stop(scripted)
            out, err = scripted.communicate(timeout=5)
            pytest.fail(f"the scripted scene did not finish in 60 s; stderr:\n{err[-3000:]}")
        assert bridge.poll() is None, f"the bridge died:\n{_tail(logs['bridge'])}"
        _stop(recorder)  # SIGINT: rosbag closes the bag
        _stop(bridge)  # SIGINT: roslaunch stops the node, which logs its final statistics
    finally:
        for proc in reversed(procs):
            _stop(proc)
        bridge_log = _tail(logs["bridge"], 200000)
        for f in logs.values():
            f.close()
    elapsed = time.monotonic() - started
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    assert lines, f"no result from the scripted scene; stdout:\n{out[-2000:]}\nstderr:\n{err[-3000:]}\nbridge:\n{bridge_log[-3000:]}"
    got = json.loads(lines[-1][len("RESULT "):])
    assert "error" not in got, f"{got['error']}\nbridge log:\n{bridge_log[-3000:]}"
    print(f"ROS end-to-end: {elapsed:.1f} s, {len(got['decisions'])} decisions, {len(got['look_at'])} look_at points")

    # --- the bundled hri_msgs definitions reproduce the ROS 1 MD5 sums of hri_msgs 0.9
    from rlbam.runtime.ros.hri_msgs import EXPECTED_MD5

    assert got["md5"] == EXPECTED_MD5

    # --- --disable-attention-manager says clearly that there is none here
    assert "/attention_manager/set_policy is not available" in bridge_log

    scenes = {s.t: s for s in (Scene.from_json(text) for text in got["scenes"])}
    decisions = [json.loads(text) for text in got["decisions"]]
    # every phase was decided on (how many ticks a loaded machine manages is not the behaviour)
    bounds = [got["marks"][p["name"]] for p in PHASES] + [got["marks"]["end"]]
    assert all(b > a for a, b in zip(bounds, bounds[1:])), f"a phase without decisions: marks {got['marks']}"
    ticks = [d["tick"] for d in decisions]
    assert ticks == sorted(ticks)

    # --- one decision core: the published scene stream, replayed through rlbam's DecisionCore
    # with the node's options, gives the node's decisions tick for tick (issue 9's shared core)
    from rlbam.runtime.core import DecisionCore
    from rlbam.runtime.ros.bridge import build_parser, core_config, resolve_options

    policy = MLPPolicy.load(policy_path)
    core = DecisionCore(policy, core_config(resolve_options(build_parser().parse_args(["--policy", "p"]))))
    by_tick = {d["tick"]: d for d in decisions}
    first_tick = min(by_tick)
    assert by_tick[first_tick]["source"] == "stale"  # before any perception: a known starting state
    replayed = 0
    # the script stops listening at its end, so the very last ticks may lack their scene
    last_tick = max(d["tick"] for d in decisions if d["t"] in scenes)
    for tick in range(first_tick, last_tick + 1):
        d = by_tick.get(tick)
        assert d is not None, f"tick {tick}: the decision was not received"
        if d["t"] in scenes:
            ref, _ = core.step(scenes[d["t"]], clock_s=d["t"], age_s=d["age_s"], t=d["t"])
        else:
            # the listener's /rlbam/world/scene subscription may connect after its /rlbam/decision one
            # (ROS 1 connects each topic on its own); a stale decision (no perception yet) is
            # made without a scene, so it replays without one
            assert d["source"] == "stale", f"tick {tick}: the scene of a {d['source']!r} decision was not received"
            ref, _ = core.step(None, clock_s=d["t"], age_s=None, t=d["t"])
        assert (d["target"], d["action"], d["source"], d["oversight"], d["proposal"]) == \
            (ref.target, ref.action, ref.source, ref.oversight, ref.proposal), (tick, d, ref)
        if ref.confidence is not None:
            assert d["confidence"] == pytest.approx(ref.confidence, abs=1e-6)
            assert d["margin"] == pytest.approx(ref.margin, abs=1e-5)
        assert d["look_at"] == pytest.approx(ref.look_at, abs=1e-3)
        assert d["frame_id"] == "base_link"
        assert set(d) <= set(DECISION_FIELDS + ROBOT_FIELDS)
        replayed += 1
    assert replayed >= len(decisions) - 5
    assert {d["source"] for d in decisions} >= {"policy", "stale"}

    # --- the scene's gaze is the previous tick's decision
    by_tick = {d["tick"]: d for d in decisions}
    chained = 0
    for d in decisions:
        prev = by_tick.get(d["tick"] - 1)
        if prev is not None and d["t"] in scenes:
            assert scenes[d["t"]].gaze == prev["target"]
            chained += 1
    assert chained >= 0.8 * len(decisions)

    # --- the scene matches the script: slots in IdsList order, cues, positions within 1 cm
    ordered = [scenes[t] for t in sorted(scenes)]
    with_people = [s for s in ordered if s.persons]
    assert with_people, "the bridge never put anybody in the scene"
    first = with_people[0]
    assert {p.activity for p in first.persons} == {"entering"}
    expected = {1: "idle", 2: "speaking", 3: "gesturing", 4: "expression"}
    steady = [s for s in ordered if _scene_activities(s) == expected]
    assert len(steady) >= 15, f"the scripted cues never showed as {expected}: {[_scene_activities(s) for s in ordered[::10]]}"
    for scene in steady:
        for slot, p in enumerate(PEOPLE, 1):
            person = scene.person(slot)
            assert person.x == pytest.approx(p["x"], abs=0.01) and person.y == pytest.approx(p["y"], abs=0.01)
            assert math.cos(math.radians(person.theta_deg - p["theta"])) == pytest.approx(1.0, abs=1e-4)
    assert abs(steady[0].person(3).theta_deg) == pytest.approx(180.0, abs=0.1)

    # --- once the memories of 'entering' have faded, the known policy looks at the speaker,
    # where TF says he is, and the oversight flag is off
    settled = [s for s in steady if max(p.eam for p in s.persons) < 30.0]
    assert len(settled) >= 5, f"only {len(settled)} settled ticks"
    steady_t = {s.t for s in settled}
    at_ben = [d for d in decisions if d["t"] in steady_t]
    assert at_ben and all(d["target"] == "person2" and d["target_id"] == "ben" for d in at_ben)
    assert all(d["look_at"] == pytest.approx([2.0, -0.8, HEAD_HEIGHT], abs=0.01) for d in at_ben)
    assert not any(d["oversight"] for d in at_ben)
    assert all(d["ids"] == {"anna": 1, "ben": 2, "cleo": 3, "dan": 4} for d in at_ben)
    entering = [d for d in decisions if d["t"] in scenes and _scene_activities(scenes[d["t"]]).get(1) == "entering"
                and len(scenes[d["t"]].persons) == 4]
    assert entering and all(d["oversight"] for d in entering)  # four equal entrants: margin 0

    # --- ben stops speaking: EAM 100 on the next tick, then 90; the gaze moves to cleo
    quiet = [s for s in ordered if s.person(2) is not None and s.person(2).activity == "idle" and s.person(2).eam > 0
             and s.person(1).activity == "idle"]
    assert quiet, "ben's memory never showed"
    k = ordered.index(quiet[0])
    assert ordered[k].person(2).eam == pytest.approx(100.0)
    if abs(ordered[k + 1].t - ordered[k].t - 1 / 30) < 0.5 / 30:  # the next scene is the next tick
        assert ordered[k + 1].person(2).eam == pytest.approx(90.0)
    last_quiet = [d for d in decisions[got["marks"]["quiet"]:got["marks"]["dan_leaves"]]][-10:]
    assert last_quiet and all(d["target"] == "person3" and d["target_id"] == "cleo" for d in last_quiet)
    assert all(d["look_at"] == pytest.approx([3.0, 1.5, HEAD_HEIGHT], abs=0.01) for d in last_quiet)

    # --- dan is no longer tracked: leaving at his last position, then his slot frees
    leaving = [s for s in ordered if s.person(4) is not None and s.person(4).activity == "leaving"]
    assert leaving
    assert (leaving[0].person(4).x, leaving[0].person(4).y) == pytest.approx((1.5, -1.5), abs=0.01)
    after = [s for s in ordered if s.t > leaving[-1].t]
    assert after and all(s.person(4) is None for s in after)
    assert leaving[-1].t - leaving[0].t == pytest.approx(LEAVING_S, abs=0.1)

    # --- /look_at: in base_link, one per decision, the decision's point
    looks = {round(stamp, 6): (frame, (x, y, z)) for stamp, frame, x, y, z in got["look_at"]}
    assert {frame for frame, _ in looks.values()} == {"base_link"}
    matched = 0
    for d in decisions:
        look = looks.get(round(d["stamp"], 6))
        if look is None:
            continue
        matched += 1
        assert look[1] == pytest.approx(d["look_at"], abs=1e-3)
        if d["action"] < MAX_PERSONS:
            person = scenes[d["t"]].person(d["action"] + 1) if d["t"] in scenes else None
            if person is not None:
                assert look[1] == pytest.approx((person.x, person.y, HEAD_HEIGHT), abs=0.01)
    assert matched >= 0.9 * len(decisions)

    # --- perception dies: within the staleness limit (0.5 s, on by default) the node scans
    dead = decisions[got["marks"]["perception_dies"]:got["marks"]["end"]]
    assert dead and dead[-1]["source"] == "stale" and dead[-1]["target"] == "environment"
    went_stale = next(i for i, d in enumerate(dead) if d["source"] == "stale")
    # the staleness rule itself, with no wall-clock window: a tick is stale exactly when its
    # tracked-ids message is older than the 0.5 s limit (age_s is the node's own clock)
    assert dead[went_stale]["age_s"] > 0.5
    assert all(d["age_s"] is not None and d["age_s"] <= 0.5 for d in dead[:went_stale])
    assert all(d["source"] == "stale" and d["age_s"] > 0.5 for d in dead[went_stale:])

    # --- RViz: every tracked person by slot with cue and EA, the target highlighted, the
    # proxemic rings, the look-at point
    assert got["markers"], "no MarkerArray on /rlbam/markers"
    settled_marks = [m for m in got["markers"] if any(k[0] == "labels" and "<- gaze" in k[5] and "(ben)" in k[5] and "speaking" in k[5] for k in m)]
    assert settled_marks, "the chosen target was never highlighted"
    m = settled_marks[-1]
    assert m[0][3] == 3  # DELETEALL first: people who left disappear
    persons = {k[1]: k for k in m if k[0] == "persons"}
    labels = {k[1]: k[5] for k in m if k[0] == "labels"}
    assert set(persons) == set(labels) and set(persons) >= {1, 2, 3}
    assert "slot 2 (ben)" in labels[2] and "speaking" in labels[2] and "EA " in labels[2]
    assert persons[2][4] != persons[1][4]  # the target's colour differs
    assert persons[2][6][:2] == pytest.approx([2.0, -0.8], abs=0.05)
    rings = [k for k in m if k[0] == "proxemics"]
    assert len(rings) == 2 and all(k[7] > 10 for k in rings)
    look = [k for k in m if k[0] == "look_at"]
    assert len(look) == 1 and look[0][6] == pytest.approx([2.0, -0.8, HEAD_HEIGHT], abs=0.05)
    assert {k[8] for k in m if k[3] == 0} == {"base_link"}

    # --- statistics to rosout (periodic and final), the attention-manager warning once
    assert "rlbam: stats:" in bridge_log and "rlbam: final stats:" in bridge_log
    final = bridge_log[bridge_log.index("rlbam: final stats:"):].splitlines()[0]
    for what in ("decisions (policy", "hold", "stale", "oversight", "switches", "/min", "latency p50/p99", "dropped"):
        assert what in final, final
    assert bridge_log.count("/attention_manager/set_policy is not available") == 1

    # --- the bag round trip: ROS4HRI topics + TF -> scene JSON lines; decisions -> trials that score
    assert bag.is_file(), f"no bag; rosbag:\n{(tmp_path / 'rosbag.log').read_text()[-3000:]}"
    scenes_out, trials_out = tmp_path / "bag.scenes.jsonl", tmp_path / "bag.trials.jsonl"
    # bag2jsonl reads bags with rosbags, from the dev install (no ROS needed)
    conv = subprocess.run([sys.executable, "-m", "rlbam.runtime.ros.bag", str(bag), "--scenes", str(scenes_out),
                           "--trials", str(trials_out), "--tracked-topic", "/humans/persons/tracked",
                           "--entering-s", str(ENTERING_S), "--leaving-s", str(LEAVING_S)],
                          env=env, capture_output=True, text=True, timeout=120)
    assert conv.returncode == 0, conv.stderr[-3000:]
    from rlbam.world.scene import read_jsonl

    bag_scenes = list(read_jsonl(scenes_out))
    assert len(bag_scenes) >= 60
    bag_steady = [sc for sc in bag_scenes if _scene_activities(sc) == expected]
    assert len(bag_steady) >= 15, [_scene_activities(sc) for sc in bag_scenes[::10]]
    for sc in bag_steady:
        for slot, p in enumerate(PEOPLE, 1):
            assert (sc.person(slot).x, sc.person(slot).y) == pytest.approx((p["x"], p["y"]), abs=0.01)
    assert any(sc.person(4) is not None and sc.person(4).activity == "leaving" for sc in bag_scenes)
    trials = [json.loads(line) for line in trials_out.read_text().splitlines()]
    # a truth only while perception was received: the stale ticks after it died have none
    # (how soon rosbag subscribed is the machine's business: once the bag holds perception, every
    # live tick decided on fresh perception has its truth)
    assert trials
    first = next(i for i, tr in enumerate(trials) if tr["truth"] is not None)
    assert all(tr["truth"] is not None for tr in trials[first:]
               if tr["source"] in ("policy", "hold") and tr["age_s"] is not None and tr["age_s"] <= 0.4)
    assert all(tr["truth"] is None for tr in trials if tr["source"] == "stale" and tr["age_s"] is not None
               and tr["age_s"] > 0.6)
    scored = tmp_path / "scored.jsonl"
    scored.write_text("".join(json.dumps(tr) + "\n" for tr in trials))
    from typer.testing import CliRunner

    from rlbam.cli import app

    result = CliRunner().invoke(app, ["validate", "--trials", str(scored), "--out", str(tmp_path / "validation")])
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "validation" / "validation.json").read_text())
    ticks = report["robot_ticks"]
    assert ticks["scored_ticks"] == sum(tr["truth"] is not None and tr["source"] in ("policy", "hold") for tr in trials)
    assert report["analysis"]["n"] == ticks["trials"] >= 1 and ticks["checks"]["stale_not_scanning"] == 0
    # the truth is the EA argmax of the scene the node decided on (the known test policy is not
    # EA: it ignores proxemics, so its score here says nothing; that it is scored does)
    from rlbam.world.saliency import ground_truth
    from rlbam.world.scene import TARGETS

    for tr in trials:
        if tr["truth"] is not None:
            assert tr["truth"] == TARGETS[ground_truth(Scene.from_dict(tr["scene"]))] and tr["scene"]["t"] == tr["t"]
    # the scenes replay through rlbam run (the same decision core) like any perception stream
    result = CliRunner().invoke(app, ["run", "--policy", str(policy_path), "--source", str(scenes_out), "--lockstep",
                                      "--sink", str(tmp_path / "replayed.jsonl")])
    assert result.exit_code == 0, result.output
    assert len((tmp_path / "replayed.jsonl").read_text().splitlines()) == len(bag_scenes)
    # ... and they are a lab's own training scenes (rlbam train --scenes FILE.jsonl). One recording is
    # one group (docs/design.md#own-scenes), so no held-out part can be split off: refused, with the fix
    refused = CliRunner().invoke(app, ["train", "--method", "vql", "--episodes", "30", "--scenes", str(scenes_out),
                                       "--out", str(tmp_path / "bag-run"), "--no-evaluate"])
    assert refused.exit_code == 2 and "make one group" in refused.output, refused.output
    # grouped by what the persons do (the scripted phases), whole phases go to one side
    grouped = tmp_path / "bag.grouped.jsonl"
    grouped.write_text("".join(json.dumps({**json.loads(sc.to_json()), "group": json.dumps(_scene_activities(sc))}) + "\n"
                               for sc in bag_scenes))
    result = CliRunner().invoke(app, ["train", "--method", "vql", "--episodes", "30", "--scenes", str(grouped),
                                      "--out", str(tmp_path / "bag-run"), "--no-evaluate"])
    assert result.exit_code == 0, result.output
    from rlbam.learning.training import load_record

    assert load_record(tmp_path / "bag-run").training.episodes == 30


FAKE_SRV = textwrap.dedent(
    """
    # A stand-in for PAL's attention_manager_msgs/SetPolicy (policy + frame), for the test only.
    import hashlib

    from genpy.dynamic import generate_dynamic

    _REQ = "uint8 DISABLED=0\\nuint8 RANDOM=1\\nuint8 IDLE_SOCIAL=2\\nuint8 FOCUSED_SOCIAL=3\\nuint8 policy\\nstring frame\\n"
    _RES = "bool success\\n"


    class SetPolicy:
        _type = "attention_manager_msgs/SetPolicy"
        _md5sum = hashlib.md5((_REQ + _RES).encode()).hexdigest()
        _request_class = generate_dynamic("attention_manager_msgs/SetPolicyRequest", _REQ)["attention_manager_msgs/SetPolicyRequest"]
        _response_class = generate_dynamic("attention_manager_msgs/SetPolicyResponse", _RES)["attention_manager_msgs/SetPolicyResponse"]
    """
)

FAKE_SERVER = textwrap.dedent(
    """
    import json, sys, time

    import rospy
    from attention_manager_msgs.srv import SetPolicy

    calls = []
    rospy.init_node("attention_manager", disable_signals=True)
    server = rospy.Service("/attention_manager/set_policy", SetPolicy,
                           lambda req: (calls.append([req.policy, req.frame]), SetPolicy._response_class(success=True))[1])
    print("READY", flush=True)
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end and not calls:
        time.sleep(0.05)
    time.sleep(0.2)
    print("CALLS " + json.dumps(calls), flush=True)
    """
)


def test_disable_attention_manager_calls_the_service_with_disabled(ros_python, tmp_path):
    pkg = tmp_path / "fake" / "attention_manager_msgs"
    (pkg / "srv").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "srv" / "__init__.py").write_text(FAKE_SRV)
    (tmp_path / "server.py").write_text(FAKE_SERVER)
    policy_path = known_policy().save(tmp_path / "policy.npz")
    port, master, env = _loopback_master(tmp_path, tmp_path / "fake")
    procs: list[subprocess.Popen] = []
    log = open(tmp_path / "bridge.log", "w+")
    try:
        core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(core)
        _wait_for_master(master, core, timeout=30.0)
        server = subprocess.Popen([ros_python, str(tmp_path / "server.py"), "20"], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        procs.append(server)
        assert server.stdout.readline().strip() == "READY", server.stderr.read()[-2000:]
        bridge = subprocess.Popen(
            [ros_python, "-m", "rlbam.runtime.ros.bridge", "--policy", str(policy_path), "--bundled-msgs",
             "--disable-attention-manager", "--exit-after", "1.5"],
            env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(bridge)
        out, err = server.communicate(timeout=30)
        bridge.wait(timeout=30)
    finally:
        for proc in reversed(procs):
            _stop(proc)
        bridge_log = _tail(log, 20000)
        log.close()
    calls = [json.loads(line[len("CALLS "):]) for line in out.splitlines() if line.startswith("CALLS ")]
    assert calls == [[[0, ""]]], f"server: {out}\n{err[-2000:]}\nbridge:\n{bridge_log[-3000:]}"
    assert "set to DISABLED (policy 0)" in bridge_log and "attention_manager_msgs/SetPolicy" in bridge_log
    assert bridge.returncode == 0, bridge_log[-3000:]


def test_rlbam_in_the_ros_venv_runs_the_ros_commands(ros_python):
    """Under the ROS Python (no typer there), `rlbam ros`, `rlbam ros-sim` and `rlbam bag2jsonl` are argparse
    commands; the console script calls rlbam.cli.app, as here."""
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    for command, expect in (("ros", "--dwell-s"), ("ros-sim", "--scenario"), ("bag2jsonl", "--tracked-topic")):
        code = f"import sys; sys.argv = ['rlbam', {command!r}, '--help']; from rlbam.cli import app; app()"
        proc = subprocess.run([ros_python, "-c", code], capture_output=True, text=True, env=env, timeout=60)
        assert proc.returncode == 0 and expect in proc.stdout, proc.stderr[-2000:]


def _tail(handle, n: int = 4000) -> str:
    handle.flush()
    handle.seek(0)
    return handle.read()[-n:]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q", "-s"]))
