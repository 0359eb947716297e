"""``rlbam bag2jsonl BAG``: a recorded ROS 1 bag -> scene JSON lines, and the node's decisions -> trials.

Runs under the ROS Python (Debian's ``python3-rosbag``)::

    ~/.venvs/rlbam-ros/bin/python -m rlbam.runtime.ros_bag robot.bag --scenes scenes.jsonl --trials trials.jsonl
    rlbam bag2jsonl robot.bag ...        # the same, from either install

Scenes
    The ROS4HRI topics (the tracked ids, ``/humans/voices/<id>/is_speaking``,
    ``/humans/bodies/<id>/gesture``, ``/humans/faces/<id>/expression``, with persons
    ``/humans/persons/<id>/{voice,body,face}_id``) and TF (``/tf``, ``/tf_static``) are played,
    in bag time, into the same :class:`~rlbam.runtime.ros_scene.SceneTracker` the ROS node
    uses, and a scene is written every ``1 / rate`` seconds of bag time from the first
    tracked-ids message to the last message: the scene JSON lines ``rlbam simulate`` writes and
    ``rlbam run --source FILE.jsonl`` replays (through the same decision core as the node).

Trials
    Each decision record on ``--decision-topic`` (``/rlbam/decision``) becomes a line of
    ``rlbam validate --trials``, with ``truth`` the EA argmax of the scene the node decided on
    (the matching ``/rlbam/scene`` message, by time stamp): the paper's ground truth, the EA
    formula applied to the observed cues; and that scene under ``scene``. A lab that annotates
    the truth by hand overwrites the ``truth`` field.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

from rlbam.runtime.ros_scene import SceneTracker, TrackerConfig
from rlbam.saliency import ground_truth
from rlbam.scene import TARGETS, Scene, SceneError, parse_scene

_VOICE = re.compile(r"^/humans/voices/([^/]+)/is_speaking$")
_GESTURE = re.compile(r"^/humans/bodies/([^/]+)/gesture$")
_EXPRESSION = re.compile(r"^/humans/faces/([^/]+)/expression$")
_MATCH = re.compile(r"^/humans/persons/([^/]+)/(voice|body|face)_id$")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rlbam bag2jsonl", description=(
        "A recorded ROS 1 bag of ROS4HRI perception and TF -> rlbam scene JSON lines; "
        "the rlbam node's decisions in it -> trials for rlbam validate --trials."))
    p.add_argument("bag", type=Path, help="the .bag file (rosbag record)")
    p.add_argument("--scenes", type=Path, help="write the scenes here (JSON lines; default BAG with .scenes.jsonl)")
    p.add_argument("--trials", type=Path, help="write the decisions as trials here (default BAG with .trials.jsonl; "
                   "nothing is written when the bag holds no decisions)")
    p.add_argument("--tracked-topic", default="/humans/bodies/tracked",
                   help="hri_msgs/IdsList: /humans/bodies/tracked (default) or /humans/persons/tracked")
    p.add_argument("--frame-prefix", default="", help="TF frame of an id = prefix + id (default: body_ or person_)")
    p.add_argument("--base-frame", default="base_link", help="the robot frame (default base_link)")
    p.add_argument("--object-frame", default="", help="TF frame of the object of joint attention (default: none)")
    t = TrackerConfig  # the node's tracker and its defaults
    p.add_argument("--rate", type=float, default=t.rate_hz, help=f"scenes per second of bag time (default {t.rate_hz:g})")
    p.add_argument("--entering-s", type=float, default=t.entering_s,
                   help=f"as the node's: a newly tracked id is 'entering' this long (default {t.entering_s:g})")
    p.add_argument("--leaving-s", type=float, default=t.leaving_s,
                   help=f"as the node's: a lost id stays, 'leaving', this long (default {t.leaving_s:g})")
    p.add_argument("--cue-timeout-s", type=float, default=t.cue_timeout_s,
                   help=f"as the node's: a gesture or expression holds this long (default {t.cue_timeout_s:g})")
    p.add_argument("--leaving-speed", type=float, default=t.leaving_speed_mps,
                   help=f"as the node's: moving away faster than this (m/s) is 'leaving' (default {t.leaving_speed_mps:g})")
    p.add_argument("--decision-topic", default="/rlbam/decision", help="the node's decision records (default /rlbam/decision)")
    p.add_argument("--scene-topic", default="/rlbam/scene", help="the scenes the node decided on (default /rlbam/scene)")
    return p


class _BagScenes:
    """The ROS node's perception side, fed from a bag instead of subscriptions."""

    def __init__(self, args: argparse.Namespace) -> None:
        import rospy
        import tf2_ros

        self.rospy, self.tf2_ros = rospy, tf2_ros
        self.args = args
        self.prefix = args.frame_prefix or ("person_" if "/persons/" in args.tracked_topic else "body_")
        self.tracker = SceneTracker(TrackerConfig(entering_s=args.entering_s, leaving_s=args.leaving_s,
                                                  cue_timeout_s=args.cue_timeout_s,
                                                  leaving_speed_mps=args.leaving_speed, rate_hz=args.rate))
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(3600.0), debug=False)
        self.match: dict[str, dict[str, str]] = {"voice": {}, "body": {}, "face": {}}  # cue id -> track id
        self.t0: float | None = None  # time of the first tracked-ids message
        self.speaking: dict[str, bool] = {}  # voice id -> its last is_speaking

    def _track_of(self, feature: str, cue_id: str) -> str:
        return self.match[feature].get(cue_id, cue_id)

    def feed(self, topic: str, msg: Any, t: float) -> None:
        tr = self.tracker
        if topic in ("/tf", "/tf_static"):
            for transform in msg.transforms:
                if topic == "/tf_static":
                    self.tf.set_transform_static(transform, "bag")
                else:
                    self.tf.set_transform(transform, "bag")
        elif topic == self.args.tracked_topic:
            if self.t0 is None:
                self.t0 = t
            tr.set_tracked(msg.ids, t - self.t0)
        elif m := _MATCH.match(topic):
            if msg.data.strip():
                self.match[m.group(2)][msg.data.strip()] = m.group(1)
        elif m := _VOICE.match(topic):
            # a state (latched on the robot): kept per voice and applied to its track every tick,
            # as the node's subscription receives it once the track exists
            self.speaking[m.group(1)] = bool(msg.data)
        elif self.t0 is None:
            return
        elif m := _GESTURE.match(topic):
            tr.set_gesture(self._track_of("body", m.group(1)), msg.gesture, t - self.t0)
        elif m := _EXPRESSION.match(topic):
            tr.set_expression(self._track_of("face", m.group(1)), msg.expression, t - self.t0)

    def _lookup(self, frame: str):
        tf2 = self.tf2_ros
        try:
            return self.tf.lookup_transform(self.args.base_frame, frame, self.rospy.Time(0))
        except (tf2.LookupException, tf2.ConnectivityException, tf2.ExtrapolationException):
            return None

    def scene(self, t: float) -> Scene:
        now = t - (self.t0 or 0.0)
        tr = self.tracker
        for voice, state in self.speaking.items():
            tr.set_speaking(self._track_of("voice", voice), state, now)
        for track_id in tr.live_ids():
            found = self._lookup(self.prefix + track_id)
            if found is not None:
                p, q = found.transform.translation, found.transform.rotation
                tr.set_transform(track_id, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), now)
        if self.args.object_frame:
            found = self._lookup(self.args.object_frame)
            if found is not None:
                tr.set_object(found.transform.translation.x, found.transform.translation.y)
        return tr.tick(now, t=round(now, 6))


def _trial(record: dict[str, Any], scenes: dict[float, dict[str, Any]]) -> dict[str, Any]:
    trial = dict(record)
    scene = scenes.get(record.get("t"))
    if scene is not None:
        try:
            trial["truth"] = TARGETS[ground_truth(parse_scene(scene))]
            trial["scene"] = scene
        except SceneError:
            pass
    return trial


def convert(args: argparse.Namespace) -> dict[str, int]:
    import rosbag

    scenes_path = args.scenes or args.bag.with_suffix(".scenes.jsonl")
    trials_path = args.trials or args.bag.with_suffix(".trials.jsonl")
    feeder = _BagScenes(args)
    period = 1.0 / args.rate
    decisions: list[dict[str, Any]] = []
    decided_on: dict[float, dict[str, Any]] = {}
    n_scenes = 0
    next_tick: float | None = None
    last_t = None
    with rosbag.Bag(str(args.bag)) as bag, open(scenes_path, "w", encoding="utf-8") as out:
        for topic, msg, stamp in bag.read_messages():
            t = stamp.to_sec()
            while next_tick is not None and next_tick <= t:
                out.write(feeder.scene(next_tick).to_json() + "\n")
                n_scenes += 1
                next_tick += period
            if topic == args.decision_topic:
                decisions.append(json.loads(msg.data))
            elif topic == args.scene_topic:
                data = json.loads(msg.data)
                decided_on[data.get("t")] = data
            else:
                feeder.feed(topic, msg, t)
                if next_tick is None and feeder.t0 is not None:
                    next_tick = feeder.t0
            last_t = t
        if next_tick is not None and last_t is not None and next_tick <= last_t + 1e-9:
            out.write(feeder.scene(next_tick).to_json() + "\n")
            n_scenes += 1
    n_trials = 0
    if decisions:
        with open(trials_path, "w", encoding="utf-8") as out:
            for record in decisions:
                trial = _trial(record, decided_on)
                n_trials += "truth" in trial
                out.write(json.dumps(trial, separators=(",", ":")) + "\n")
    print(f"{args.bag}: {n_scenes} scenes -> {scenes_path}"
          + (f"; {len(decisions)} decisions ({n_trials} with the EA truth of their scene) -> {trials_path}"
             if decisions else "; no decisions on " + args.decision_topic), file=sys.stderr)
    return {"scenes": n_scenes, "decisions": len(decisions), "with_truth": n_trials}


def not_ros_python_message(argv: list[str]) -> str:
    from rlbam.runtime.ros_options import ros_venv, setup_commands

    venv_python = ros_venv() / "bin" / "python"
    import shlex

    lines = ["rlbam bag2jsonl: this Python cannot import rosbag (Debian's python3-rosbag); it runs under the ROS Python."]
    if not venv_python.exists():
        lines += ["Set up once (from the rlbam source tree):", *(f"  {c}" for c in setup_commands())]
    lines += ["Run:", f"  {shlex.join([str(venv_python), '-m', 'rlbam.runtime.ros_bag', *argv])}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        import rosbag  # noqa: F401
    except ImportError:
        print(not_ros_python_message(argv), file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    if not args.bag.is_file():
        print(f"error: BAG: no such file: {args.bag}", file=sys.stderr)
        return 2
    if not args.rate > 0:
        print(f"error: --rate: must be > 0 (got {args.rate})", file=sys.stderr)
        return 2
    try:
        TrackerConfig(entering_s=args.entering_s, leaving_s=args.leaving_s, cue_timeout_s=args.cue_timeout_s,
                      leaving_speed_mps=args.leaving_speed, rate_hz=args.rate)
    except ValueError as exc:
        name, _, rest = str(exc).partition(":")
        option = {"leaving_speed_mps": "leaving_speed", "rate_hz": "rate"}.get(name, name)
        print(f"error: --{option.replace('_', '-')}:{rest}", file=sys.stderr)
        return 2
    try:
        convert(args)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # rosbag.ROSBagException and friends: a bad bag is a user error
        print(f"error: BAG: cannot read {args.bag}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
