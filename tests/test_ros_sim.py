"""rlbam ros-sim drives the gaze node as a robot's perception would (issue 21), on a real roscore on
127.0.0.1: roslaunch rlbam gaze.launch, rlbam ros-sim --scenario multiparty, rosbag record; the
simulator's persons reach the node's scene, its decisions follow them, and when ros-sim ends
(perception dies) the node goes stale; the bag converts (bag2jsonl) into trials whose stale
ticks carry no truth, and validate scores them over trials. Needs ROS 1 as test_ros_bridge."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import textwrap
import time
from pathlib import Path


from test_ros_bridge import REPO, _loopback_master, _stop, _tail, _wait_for_master, known_policy, ros_python  # noqa: F401

LISTENER = textwrap.dedent(
    r'''
    """Records what the node publishes and when (this process's monotonic clock); RESULT <json> at the end."""
    import json, sys, time

    import rospy
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import String

    from rlbam.runtime.ros import hri_msgs

    seconds, tracked_topic = float(sys.argv[1]), sys.argv[2]
    rospy.init_node("rlbam_listener", disable_signals=True)
    hri = hri_msgs.load(prefer_installed=False)
    got = {"look_at": [], "decisions": [], "tracked": [], "truth": [], "scenes": 0}
    subs = [
        rospy.Subscriber("/look_at", PointStamped, lambda m: got["look_at"].append(time.monotonic()), queue_size=1000),
        rospy.Subscriber("/rlbam/decision", String, lambda m: got["decisions"].append([time.monotonic(), m.data]), queue_size=1000),
        rospy.Subscriber(tracked_topic, hri.IdsList, lambda m: got["tracked"].append([time.monotonic(), list(m.ids)]), queue_size=1000),
        rospy.Subscriber("/rlbam/sim/truth", String, lambda m: got["truth"].append(m.data), queue_size=1000),
    ]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.05)
    for s in subs:
        s.unregister()
    print("RESULT " + json.dumps(got), flush=True)
    '''
)


def run_session(tmp_path: Path, ros_python: str, policy: Path, sim_args: list[str], listen_s: float,
                launch_args: list[str] = (), cwd: Path | None = None, view_port: int | None = None) -> dict:
    """roscore + roslaunch rlbam gaze.launch + rosbag record + the listener + rlbam ros-sim (which
    ends: perception dies); returns what the listener got, the logs and the bag."""
    port, master, env = _loopback_master(tmp_path)
    env["ROS_PACKAGE_PATH"] = str(REPO)
    env["RLBAM_ROS_PYTHON"] = ros_python
    if cwd is not None:
        env["PWD"] = str(cwd)  # as the shell sets it for roslaunch
    listener = tmp_path / "listener.py"
    listener.write_text(LISTENER)
    bag = tmp_path / "sim.bag"
    logs = {name: open(tmp_path / f"{name}.log", "w+") for name in ("roscore", "node", "rosbag", "sim")}
    procs: list[subprocess.Popen] = []
    popen = dict(env=env, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        core = subprocess.Popen(["roscore", "-p", str(port)], stdout=logs["roscore"], **popen)
        procs.append(core)
        _wait_for_master(master, core, timeout=30.0)
        procs.append(subprocess.Popen(["rosbag", "record", "--quiet", "-O", str(bag), "--regex",
                                       "/humans/.*|/tf|/tf_static|/rlbam/decision|/rlbam/world/scene"],
                                      stdout=logs["rosbag"], **popen))
        node = subprocess.Popen(["roslaunch", "--wait", "rlbam", "gaze.launch", f"policy:={policy}", "bundled_msgs:=true",
                                 "exit_after:=120", *launch_args], stdout=logs["node"], cwd=cwd, **popen)
        procs.append(node)
        # the node is up once it publishes (stale, no perception yet)
        lis = subprocess.Popen([ros_python, str(listener), str(listen_s), "/humans/bodies/tracked"],
                               stdout=subprocess.PIPE, text=True, env=env, stdin=subprocess.DEVNULL,
                               stderr=logs["node"], start_new_session=True)
        procs.append(lis)
        time.sleep(3.0)  # the node and the listener connect before perception starts
        sim = subprocess.Popen([ros_python, "-m", "rlbam.runtime.ros.sim", *sim_args], stdout=logs["sim"], **popen)
        procs.append(sim)
        view_frames = watch_view(view_port, 3.0) if view_port else []
        out, _ = lis.communicate(timeout=listen_s + 60)
        assert sim.wait(timeout=60) == 0, _tail(logs["sim"])
        node_alive = node.poll() is None
        _stop(procs[1])  # rosbag closes the bag
    finally:
        for proc in reversed(procs):
            _stop(proc)
        texts = {name: _tail(f, 200000) for name, f in logs.items()}
        for f in logs.values():
            f.close()
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    assert lines, f"no result from the listener\nnode:\n{texts['node'][-3000:]}"
    got = json.loads(lines[-1][len("RESULT "):])
    got.update(logs=texts, bag=bag, node_alive=node_alive, view_frames=view_frames)
    return got


def watch_view(port: int, seconds: float) -> list[dict]:
    """The node's live view as a browser gets it: the page, then frames over its websocket."""
    import urllib.request

    from websockets.sync.client import connect

    deadline = time.monotonic() + 20.0
    while True:
        try:
            page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).read().decode()
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    assert "/view.js" in page
    frames = []
    with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=5) as ws:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            frames.append(json.loads(ws.recv(timeout=5)))
    return frames


def measure(got: dict) -> dict:
    """/look_at rate while perception lived, and the stale reaction time (last tracked-ids message
    received -> first stale decision received), on the listener's clock."""
    tracked = [t for t, _ in got["tracked"]]
    live = [t for t in got["look_at"] if tracked[0] <= t <= tracked[-1]]
    gaps = [b - a for a, b in zip(live, live[1:])]
    first_stale = next(t for t, d in got["decisions"] if t > tracked[-1] and json.loads(d)["source"] == "stale")
    return {"look_at_hz": (len(live) - 1) / (live[-1] - live[0]), "look_at_interval_sd_ms": 1000 * statistics.stdev(gaps),
            "stale_reaction_s": first_stale - tracked[-1], "live_s": tracked[-1] - tracked[0]}


def test_ros_sim_drives_the_node_and_its_death_makes_it_stale(ros_python, tmp_path):
    known_policy().save(tmp_path / "policy.npz")
    # policy:= relative to where roslaunch is started (the node itself starts in ROS_HOME)
    from test_ros_bridge import _free_port

    port = _free_port()
    got = run_session(tmp_path, ros_python, Path("policy.npz"), ["--scenario", "multiparty", "--seconds", "6", "--seed", "1"],
                      listen_s=11.0, cwd=tmp_path, launch_args=["view:=true", f"view_port:={port}"], view_port=port)
    assert got["node_alive"], got["logs"]["node"][-3000:]
    assert "rlbam ros-sim: multiparty, 6 s, seed 1" in got["logs"]["sim"]
    # the simulator's persons, tracked under ros-sim's ids, and its truth stream
    ids = {i for _, tracked in got["tracked"] for i in tracked}
    assert ids and all(i.startswith("sim") for i in ids)
    assert got["truth"] and {json.loads(t)["truth"] for t in got["truth"]} - {"environment"}
    decisions = [json.loads(d) for _, d in got["decisions"]]
    with_ids = [d for d in decisions if d["ids"]]
    assert with_ids and set().union(*(d["ids"] for d in with_ids)) <= ids
    assert {d["source"] for d in decisions} >= {"policy", "stale"}
    person_targets = [d for d in decisions if d["target_id"] is not None]
    assert person_targets and all(d["target_id"] in ids for d in person_targets)
    # ros-sim ended: perception is dead, the node scans after its 0.5 s limit and keeps scanning
    last_live = max(i for i, d in enumerate(decisions) if d["source"] != "stale")
    tail = decisions[last_live + 1:]
    assert tail and all(d["source"] == "stale" and d["target"] == "environment" for d in tail)
    # the node's live view: the persons ros-sim publishes, with their ROS ids, and ros-sim's truth
    frames = got["view_frames"]
    assert frames and any(f["persons"] for f in frames)
    assert {p["id"] for f in frames for p in f["persons"]} <= ids
    assert any(f["truth"] is not None for f in frames) and frames[-1]["tick"] > frames[0]["tick"]
    m = measure(got)
    print(f"ros-sim + gaze.launch: /look_at {m['look_at_hz']:.1f} Hz (interval SD {m['look_at_interval_sd_ms']:.1f} ms) "
          f"over {m['live_s']:.1f} s; first stale decision {m['stale_reaction_s']:.3f} s after the last tracked ids")
    onset = next(d for a, d in zip(decisions, decisions[1:]) if a["source"] != "stale" and d["source"] == "stale")
    assert onset["age_s"] > 0.5  # the node's own clock: stale past its limit, not before
    # the recording: perception for 6 s, then none; the stale ticks get no truth
    scenes, trials = tmp_path / "sim.scenes.jsonl", tmp_path / "sim.trials.jsonl"
    conv = subprocess.run([sys.executable, "-m", "rlbam.runtime.ros.bag", str(got["bag"]), "--scenes", str(scenes),
                           "--trials", str(trials)], capture_output=True, text=True, timeout=120)
    assert conv.returncode == 0, conv.stderr
    assert "Warning" not in conv.stderr  # no tf2 warning on a clean bag
    rows = [json.loads(line) for line in trials.read_text().splitlines()]
    assert all(r["truth"] is None for r in rows if r["source"] == "stale" and r["age_s"] is not None and r["age_s"] > 0.6)
    from typer.testing import CliRunner

    from rlbam.cli import app

    res = CliRunner().invoke(app, ["validate", "--trials", str(trials), "--out", str(tmp_path / "val")], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    ticks = json.loads((tmp_path / "val" / "validation.json").read_text())["robot_ticks"]
    assert ticks["checks"]["stale_not_scanning"] == 0 and ticks["checks"]["late_decisions"] == 0
    assert ticks["checks"]["stale_onsets"] >= 1 and ticks["trials"] >= 1


def test_a_missing_relative_policy_names_the_paths_tried(ros_python, tmp_path):
    port, master, env = _loopback_master(tmp_path)
    env.update(ROS_PACKAGE_PATH=str(REPO), RLBAM_ROS_PYTHON=ros_python, PWD=str(tmp_path))
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for_master(master, core, timeout=30.0)
        launch = subprocess.run(["roslaunch", "rlbam", "gaze.launch", "policy:=lab_policy.npz"], env=env, cwd=tmp_path,
                                capture_output=True, text=True, timeout=90, stdin=subprocess.DEVNULL)
    finally:
        _stop(core)
    text = launch.stdout + launch.stderr
    assert "--policy: lab_policy.npz: no such file; tried " + str(tmp_path / "lab_policy.npz") in text, text[-3000:]
    assert str(tmp_path / "ros_home" / "lab_policy.npz") in text and "policy:=$PWD/lab_policy.npz" in text
