"""ROS 2 (and ROS 1) bags through rosbags, no ROS install (issue 21): bags written by rosbags' own
writers from a simulated scene published as ROS4HRI (rlbam.runtime.ros.sim_perception), with the
node's decision core deciding on it tick by tick, and perception dying midway; bag2jsonl turns
them into scenes (checked against the simulator) and trials (no truth once perception stopped),
which train (--scenes) and validate (--trials) take."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.runtime.ros.bag_io import typestore
from rlbam.runtime.ros.bridge import build_parser, node_parts, resolve_options
from rlbam.runtime.ros.sim_perception import SimPerception
from rlbam.world.scene import read_jsonl
from rlbam.world.simulator import simulate
from rlbam.validation import OraclePolicy

RATE = 30.0
runner = CliRunner()


def write_bag(path, kind: str, seconds: float = 12.0, dies_at: float = 8.0, storage: str = "sqlite3"):
    """A recording as rosbag / ros2 bag would make it: perception at 30 Hz until ``dies_at``, the
    node's /rlbam/world/scene and /rlbam/decision at 30 Hz all along. Returns the simulated scenes."""
    ros2 = kind == "ros2"
    store = typestore(ros2)
    T = store.types
    scenes = simulate("multiparty", seconds, 5)
    sim = SimPerception("body_")
    options = resolve_options(build_parser().parse_args([]))
    tracker, core = node_parts(OraclePolicy(), options)
    if ros2:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
    else:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    ns = "/msg/"
    Header, Time = T[f"std_msgs{ns}Header"], T[f"builtin_interfaces{ns}Time"]
    conns: dict[str, object] = {}

    def write(topic: str, msgtype: str, msg, t: float) -> None:
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
        data = store.serialize_cdr(msg, msgtype) if ros2 else store.serialize_ros1(msg, msgtype)
        writer.write(conns[topic], int(t * 1e9), data)

    def header(t: float):
        stamp = Time(sec=int(t), nanosec=int((t % 1) * 1e9))
        return Header(stamp=stamp, frame_id="base_link") if ros2 else Header(seq=0, stamp=stamp, frame_id="base_link")

    start = 1000.0
    last_tracked = None
    with writer:
        for k, scene in enumerate(scenes):
            t = start + k / RATE
            now = k / RATE
            if now < dies_at:
                f = sim.frame(scene)
                write("/humans/bodies/tracked", "hri_msgs/msg/IdsList", T["hri_msgs/msg/IdsList"](header=header(t), ids=f.tracked), t)
                last_tracked = now
                tracker.set_tracked(f.tracked, now)
                for pid, state in f.speaking.items():
                    write(f"/humans/voices/{pid}/is_speaking", "std_msgs/msg/Bool", T["std_msgs/msg/Bool"](data=state), t)
                    tracker.set_speaking(pid, state, now)
                for pid, code in f.gestures.items():
                    write(f"/humans/bodies/{pid}/gesture", "hri_msgs/msg/Gesture", T["hri_msgs/msg/Gesture"](header=header(t), gesture=code), t)
                    tracker.set_gesture(pid, code, now)
                for pid, e in f.expressions.items():
                    msg = T["hri_msgs/msg/Expression"](header=header(t), expression=e, valence=0.0, arousal=0.0, confidence=0.9)
                    write(f"/humans/faces/{pid}/expression", "hri_msgs/msg/Expression", msg, t)
                    tracker.set_expression(pid, e, now)
                transforms = []
                for child, (xyz, q) in f.transforms.items():
                    tr = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                                                          rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
                    transforms.append(T["geometry_msgs/msg/TransformStamped"](header=header(t), child_frame_id=child, transform=tr))
                    pid = child[len("body_"):]
                    tracker.set_transform(pid, xyz, q, now)
                write("/tf", "tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=transforms), t)
            # the node's tick, a few ms after the perception
            tick_t = t + 0.004
            seen = tracker.tick(now, gaze=core.decider.targets[core.gaze], t=round(now, 6))
            age = round(now - last_tracked, 6)
            decision, _ = core.step(seen, clock_s=now, age_s=age, t=seen.t)
            record = decision.to_dict() | {"tick": k + 1, "age_s": age, "frame_id": "base_link"}
            write("/rlbam/world/scene", "std_msgs/msg/String", T["std_msgs/msg/String"](data=seen.to_json()), tick_t)
            write("/rlbam/decision", "std_msgs/msg/String", T["std_msgs/msg/String"](data=json.dumps(record)), tick_t + 0.001)
    return scenes


@pytest.mark.parametrize("kind,storage", [("ros2", "sqlite3"), ("ros2", "mcap"), ("ros1", None)])
def test_a_bag_converts_trains_and_validates(tmp_path, kind, storage):
    bag = tmp_path / ("rec" if kind == "ros2" else "rec.bag")
    truth_scenes = write_bag(bag, kind, storage=storage or "sqlite3")
    if kind == "ros2":
        stored = list(bag.glob("*.mcap" if storage == "mcap" else "*.db3"))
        assert len(stored) == 1
    scenes_out, trials_out = tmp_path / "s.jsonl", tmp_path / "t.jsonl"
    res = runner.invoke(app, ["bag2jsonl", str(bag), "--scenes", str(scenes_out), "--trials", str(trials_out)])
    assert res.exit_code == 0, res.output
    assert "Warning" not in res.output  # a clean bag converts without a word from a library
    scenes = list(read_jsonl(scenes_out))
    assert len(scenes) == pytest.approx(len(truth_scenes), abs=2)
    # while perception lives the scenes hold the simulated persons where the simulator put them
    by_count = 0
    for got, want in zip(scenes[5:200], truth_scenes[5:200]):
        if len(got.persons) == len(want.persons):
            by_count += 1
            for a, b in zip(sorted(got.persons, key=lambda p: (p.x, p.y)), sorted(want.persons, key=lambda p: (p.x, p.y))):
                assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=0.05)
    assert by_count > 150
    trials = [json.loads(line) for line in trials_out.read_text().splitlines()]
    assert len(trials) == len(truth_scenes)
    dead = [tr for tr in trials if tr["age_s"] > 0.5 + 1 / RATE]
    assert dead and all(tr["truth"] is None for tr in dead)  # no truth from a scene kept after perception stopped
    assert all(tr["truth"] is not None for tr in trials if tr["age_s"] <= 0.5 and tr["source"] in ("policy", "hold"))
    out = tmp_path / "val"
    res = runner.invoke(app, ["validate", "--trials", str(trials_out), "--out", str(out)], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    ticks = json.loads((out / "validation.json").read_text())["robot_ticks"]
    assert ticks["checks"]["stale_not_scanning"] == 0 and ticks["checks"]["late_decisions"] == 0
    assert ticks["by_source"]["stale"] >= len(dead) - 1 and ticks["trials"] >= 1
    assert ticks["tick_accuracy"] > 0.8  # the EA oracle, held by the dwell rule now and then
    # one recording is one group (docs/design.md#own-scenes): no held-out part can be split off it
    res = runner.invoke(app, ["train", "--method", "vql", "--episodes", "20", "--scenes", str(scenes_out),
                              "--out", str(tmp_path / "run"), "--no-evaluate"])
    assert res.exit_code == 2 and "make one group" in res.output, res.output
    # grouped by how many persons are present (what a lab would mark as its visits), whole groups
    # go to one side and the lab trains on the bag
    grouped = tmp_path / "grouped.jsonl"
    grouped.write_text("".join(json.dumps({**json.loads(sc.to_json()), "group": f"{len(sc.persons)} persons"}) + "\n"
                               for sc in scenes))
    res = runner.invoke(app, ["train", "--method", "vql", "--episodes", "20", "--scenes", str(grouped),
                              "--out", str(tmp_path / "run"), "--no-evaluate"])
    assert res.exit_code == 0, res.output


def test_bag2jsonl_names_what_is_wrong_with_the_bag(tmp_path):
    res = runner.invoke(app, ["bag2jsonl", str(tmp_path / "missing.bag")])
    assert res.exit_code == 2 and "no such file or folder" in res.output
    (tmp_path / "notabag.txt").write_text("x")
    res = runner.invoke(app, ["bag2jsonl", str(tmp_path / "notabag.txt")])
    assert res.exit_code == 2 and "not a bag" in res.output
    (tmp_path / "folder").mkdir()
    res = runner.invoke(app, ["bag2jsonl", str(tmp_path / "folder")])
    assert res.exit_code == 2 and "without metadata.yaml" in res.output
