"""The ROS 1 node with a set-network policy tracks more than six ids (docs/design.md#crowds-beyond-six).

A real roscore, the node (``python -m rlbam.runtime.ros.bridge``) with a set policy of N = 12
whose weights encode a known rule, and the scripted ROS4HRI scene of tests/test_ros_bridge.py
with nine people: the ninth id gets slot 9, the published scene holds nine persons, and the
node looks at the ninth person when that person is the one speaking close by.
"""

from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest

from rlbam.world.observation import ACT, ZONE
from rlbam.agents.policy_file import SET_PARAM_NAMES, SetPolicy
from rlbam.world.saliency import PAPER, ZONES
from rlbam.world.scene import ACTIVITIES, Scene
from rlbam.world.tokens import KIND_ENVIRONMENT, KIND_OBJECT, PERSON, TOKEN_DIM
from test_ros_bridge import SCRIPT, _loopback_master, _stop, _tail, _wait_for_master, ros_python  # noqa: F401

N = 12
PEOPLE = [{"id": f"p{i}", "x": 2.0 + 0.25 * i, "y": (-1) ** i * 0.5 * (i % 4), "theta": 0.0} for i in range(1, 9)]
PEOPLE.append({"id": "p9", "x": 0.9, "y": 0.3, "theta": 0.0})  # close by (personal zone), the ninth id
PHASES = [{"name": "crowd", "duration": 3.0, "tracked": [p["id"] for p in PEOPLE], "speaking": {"p9": True},
           "gesture": {}, "expression": {}}]


def known_set_policy() -> SetPolicy:
    """A set network computing Q_i = F(cue) + P(zone) for a person, 0 for the object, 5 for the
    environment: phi passes the token through (tokens are >= 0), rho reads the token's part."""
    e = TOKEN_DIM
    p = {name: np.zeros(shape) for name, shape in zip(SET_PARAM_NAMES, [(e, e), (e,), (e, e), (e,), (4 * e, 1), (1,),
                                                                        (1, 1), (1,)])}
    p["phi_W1"][:] = np.eye(e)
    p["phi_W2"][:] = np.eye(e)
    w = p["rho_W1"][:e, 0]  # the token's own part of rho's first layer
    for k, activity in enumerate(ACTIVITIES):
        w[PERSON.start + ACT.start - 1 + k] = PAPER.gcs[activity]
    for k, zone in enumerate(ZONES):
        w[PERSON.start + ZONE.start - 1 + k] = PAPER.proxemics[zone]
    w[KIND_ENVIRONMENT] = PAPER.environment
    w[KIND_OBJECT] = 0.0
    p["rho_W2"][0, 0] = 1.0
    return SetPolicy(p, max_persons=N, meta={"source": "rlbam test: known set rule"})


def test_known_set_policy_encodes_its_rule():
    from rlbam.world.scene import Person

    policy = known_set_policy()
    scene = Scene((Person(slot=9, x=0.9, y=0.0, activity="speaking"), Person(slot=2, x=2.0, y=0.0, activity="idle")),
                  max_persons=N)
    q = policy.q_values(policy.encode(scene, N + 1))
    assert q[8] == 1100.0 and q[1] == 100.0 and q[N + 1] == 5.0 and np.isneginf(q[0])


def test_ros_node_with_a_set_policy_tracks_nine_ids_and_looks_at_the_ninth(ros_python, tmp_path):
    policy_path = known_set_policy().save(tmp_path / "set.npz")
    port, master, env = _loopback_master(tmp_path)
    script = tmp_path / "scripted_scene.py"
    script.write_text(SCRIPT)
    config = tmp_path / "scene.json"
    config.write_text(json.dumps({"tracked_topic": "/humans/bodies/tracked", "frame_prefix": "body_",
                                  "people": PEOPLE, "phases": PHASES, "ready_timeout_s": 30.0}))
    log = open(tmp_path / "bridge.log", "w+")
    procs: list[subprocess.Popen] = []
    try:
        core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(core)
        _wait_for_master(master, core, timeout=30.0)
        bridge = subprocess.Popen(
            [ros_python, "-m", "rlbam.runtime.ros.bridge", "--policy", str(policy_path), "--bundled-msgs",
             "--entering-s", "0.3", "--exit-after", "40"],
            env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(bridge)
        scripted = subprocess.Popen([ros_python, str(script), str(config)], env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        procs.append(scripted)
        started = time.monotonic()
        out, err = scripted.communicate(timeout=60)
        assert bridge.poll() is None, f"the bridge died:\n{_tail(log)}"
    finally:
        for proc in reversed(procs):
            _stop(proc)
        bridge_log = _tail(log, 20000)
        log.close()
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    assert lines, f"no result; stderr:\n{err[-3000:]}\nbridge:\n{bridge_log[-3000:]}"
    got = json.loads(lines[-1][len("RESULT "):])
    assert "error" not in got, f"{got['error']}\nbridge log:\n{bridge_log[-3000:]}"
    print(f"ROS crowd: {time.monotonic() - started:.1f} s, {len(got['decisions'])} decisions")
    scenes = [Scene.from_json(text, max_persons=N) for text in got["scenes"]]
    assert max(len(s.persons) for s in scenes) == 9
    decisions = [json.loads(text) for text in got["decisions"]]
    full = [d for d in decisions if len(d.get("ids") or {}) == 9]
    assert full and full[-1]["ids"] == {p["id"]: k for k, p in enumerate(PEOPLE, 1)}
    looking = [d for d in decisions if d["source"] == "policy" and d["target"] == "person9"]
    assert looking, f"the node never looked at the ninth person: {[d['target'] for d in decisions][-20:]}"
    assert looking[-1]["target_id"] == "p9" and looking[-1]["look_at"][:2] == pytest.approx([0.9, 0.3], abs=1e-3)
