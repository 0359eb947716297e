"""``rlbam bag2jsonl BAG``: a recorded ROS 1 or ROS 2 bag -> scene JSON lines, and the node's decisions -> trials.

Reads ROS 1 ``.bag`` files and ROS 2 bags (``.db3`` or ``.mcap``) with ``rosbags``
(:mod:`rlbam.runtime.ros.bag_io`, pure Python, with rlbam's hri_msgs definitions), so it needs
no ROS install and runs from the dev install::

    rlbam bag2jsonl robot.bag --scenes scenes.jsonl --trials trials.jsonl
    rlbam bag2jsonl robot_ros2_bag/ ...            # ros2 bag record's folder (or its .db3/.mcap)

Scenes
    The ROS4HRI topics (the tracked ids, ``/humans/voices/<id>/is_speaking``,
    ``/humans/bodies/<id>/gesture``, ``/humans/faces/<id>/expression``, with persons
    ``/humans/persons/<id>/{voice,body,face}_id``) and TF (``/tf``, ``/tf_static``) are played,
    in bag time, into the same :class:`~rlbam.runtime.ros.scene.SceneTracker` the ROS node
    uses, and a scene is written every ``1 / rate`` seconds of bag time from the first
    tracked-ids message to the last message: the scene JSON lines ``rlbam simulate`` writes and
    ``rlbam run --source FILE.jsonl`` replays (through the same decision core as the node).

Trials
    Each decision record on ``--decision-topic`` (``/rlbam/decision``) becomes a line of
    ``rlbam validate --trials``, with ``truth`` the EA argmax of the scene the node decided on
    (the matching ``/rlbam/world/scene`` message, by time stamp): the paper's ground truth, the EA
    formula applied to the observed cues; and that scene under ``scene``. The truth comes only
    from perception actually received: when the newest tracked-ids message in the bag is older
    than ``--stale-s`` at the decision, the node was deciding on a scene it kept after
    perception stopped, and ``truth`` is null (``validate`` counts such ticks apart). A lab
    that annotates the truth by hand overwrites the ``truth`` field.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import deque
from pathlib import Path
from typing import Any

from rlbam.runtime.ros.bag_io import FrameGraph, bag_kind, messages
from rlbam.runtime.core import CoreConfig
from rlbam.runtime.ros.scene import SceneTracker, TrackerConfig
from rlbam.world.saliency import ground_truth
from rlbam.world.scene import TARGETS, Scene, SceneError, parse_scene

_VOICE = re.compile(r"^/humans/voices/([^/]+)/is_speaking$")
_GESTURE = re.compile(r"^/humans/bodies/([^/]+)/gesture$")
_EXPRESSION = re.compile(r"^/humans/faces/([^/]+)/expression$")
_MATCH = re.compile(r"^/humans/persons/([^/]+)/(voice|body|face)_id$")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rlbam bag2jsonl", description=(
        "A recorded bag (ROS 1 .bag, or ROS 2 .db3/.mcap, read with rosbags) of ROS4HRI perception and TF -> rlbam scene JSON lines; "
        "the rlbam node's decisions in it -> trials for rlbam validate --trials."))
    p.add_argument("bag", type=Path, help="the ROS 1 .bag file (rosbag record) or the ROS 2 bag folder (ros2 bag record; "
                   "or its .db3 / .mcap file)")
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
    p.add_argument("--stale-s", type=float, default=CoreConfig.stale_after_s,
                   help="a decision made when the newest tracked-ids message is older than this gets no truth "
                        f"(the node kept its last scene, perception had stopped; default {CoreConfig.stale_after_s:g}, "
                        "the node's --stale-s; 0: always a truth)")
    p.add_argument("--decision-topic", default="/rlbam/decision", help="the node's decision records (default /rlbam/decision)")
    p.add_argument("--scene-topic", default="/rlbam/world/scene", help="the scenes the node decided on (default /rlbam/world/scene)")
    return p


class _BagScenes:
    """The ROS node's perception side, fed from a bag instead of subscriptions."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.prefix = args.frame_prefix or ("person_" if "/persons/" in args.tracked_topic else "body_")
        self.tracker = SceneTracker(TrackerConfig(entering_s=args.entering_s, leaving_s=args.leaving_s,
                                                  cue_timeout_s=args.cue_timeout_s,
                                                  leaving_speed_mps=args.leaving_speed, rate_hz=args.rate))
        self.tf = FrameGraph()
        self.match: dict[str, dict[str, str]] = {"voice": {}, "body": {}, "face": {}}  # cue id -> track id
        self.t0: float | None = None  # time of the first tracked-ids message
        self.last_tracked: float | None = None  # bag time of the newest tracked-ids message
        self.speaking: dict[str, bool] = {}  # voice id -> its last is_speaking

    def _track_of(self, feature: str, cue_id: str) -> str:
        return self.match[feature].get(cue_id, cue_id)

    def feed(self, topic: str, msg: Any, t: float) -> None:
        tr = self.tracker
        if topic in ("/tf", "/tf_static"):
            for transform in msg.transforms:
                self.tf.set(transform)
        elif topic == self.args.tracked_topic:
            if self.t0 is None:
                self.t0 = t
            self.last_tracked = t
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

    def scene(self, t: float) -> Scene:
        now = t - (self.t0 or 0.0)
        tr = self.tracker
        for voice, state in self.speaking.items():
            tr.set_speaking(self._track_of("voice", voice), state, now)
        for track_id in tr.live_ids():
            found = self.tf.lookup(self.args.base_frame, self.prefix + track_id)
            if found is not None:
                tr.set_transform(track_id, found[0], found[1], now)
        if self.args.object_frame:
            found = self.tf.lookup(self.args.base_frame, self.args.object_frame)
            if found is not None:
                tr.set_object(found[0][0], found[0][1])
        return tr.tick(now, t=round(now, 6))


#: Scenes of /rlbam/world/scene kept to match the decisions that follow them (the node publishes a
#: tick's scene just before its decision); older ones are dropped, so memory stays bounded.
KEEP_SCENES = 300
#: how long (bag time) a decision waits for its /rlbam/world/scene message before it is written without one
MATCH_WINDOW_S = 1.0


def perception_live(perception_age_s: float | None, stale_s: float, rate_hz: float) -> bool:
    """Whether perception was being received at a decision: the newest tracked-ids message in the
    bag at most ``stale_s`` old, plus one tick (the recorder receives the decision a few ms after
    the node made it, and the node's own age is sampled at its ticks)."""
    return perception_age_s is not None and (stale_s <= 0 or perception_age_s <= stale_s + 1.0 / rate_hz)


def trial_of(record: dict[str, Any], scene: dict[str, Any] | None, live: bool) -> dict[str, Any]:
    """A decision record as a trial: its truth the EA argmax of the scene it was decided on, but
    only while perception was actually received (``live``: :func:`perception_live`); otherwise
    ``truth`` is null and the tick is counted apart, never scored (the node keeps its last scene
    after perception stops: that is no truth)."""
    trial = dict(record)
    trial["truth"] = None
    if scene is not None and live:
        try:
            trial["truth"] = TARGETS[ground_truth(parse_scene(scene))]
            trial["scene"] = scene
        except SceneError:
            pass
    return trial


def convert(args: argparse.Namespace) -> dict[str, int]:
    scenes_path = args.scenes or _beside(args.bag, ".scenes.jsonl")
    trials_path = args.trials or _beside(args.bag, ".trials.jsonl")
    feeder = _BagScenes(args)
    period = 1.0 / args.rate
    decided_on: dict[float, dict[str, Any]] = {}
    # decisions waiting for the /rlbam/world/scene message they were decided on: the node publishes
    # both in one tick, but a bag may hold them in either order, so a decision is written once its
    # scene is in, or when MATCH_WINDOW_S of bag time has passed without it (no truth then)
    pending: deque[tuple[float, dict[str, Any], bool]] = deque()
    counts = {"scenes": 0, "decisions": 0, "with_truth": 0, "no_perception": 0}
    next_tick: float | None = None
    last_t = None
    trials_out = None

    def write_ready(now: float | None) -> None:
        nonlocal trials_out
        while pending:
            at, record, live = pending[0]
            scene = decided_on.get(record["t"]) if "t" in record else None
            if scene is None and now is not None and now - at < MATCH_WINDOW_S:
                return
            pending.popleft()
            trial = trial_of(record, scene, live)
            if trials_out is None:
                trials_out = open(trials_path, "w", encoding="utf-8")
            trials_out.write(json.dumps(trial, separators=(",", ":")) + "\n")
            counts["decisions"] += 1
            counts["with_truth"] += trial["truth"] is not None
            counts["no_perception"] += not live

    try:
        with open(scenes_path, "w", encoding="utf-8") as out:
            for m in messages(args.bag):
                t = m.t
                while next_tick is not None and next_tick <= t:
                    out.write(feeder.scene(next_tick).to_json() + "\n")
                    counts["scenes"] += 1
                    next_tick += period
                if m.topic == args.decision_topic:
                    record = json.loads(m.msg.data)
                    age = None if feeder.last_tracked is None else t - feeder.last_tracked
                    pending.append((t, record, perception_live(age, args.stale_s, args.rate)))
                elif m.topic == args.scene_topic:
                    data = json.loads(m.msg.data)
                    decided_on[data.get("t")] = data
                    while len(decided_on) > KEEP_SCENES:
                        del decided_on[next(iter(decided_on))]
                else:
                    feeder.feed(m.topic, m.msg, t)
                    if next_tick is None and feeder.t0 is not None:
                        next_tick = feeder.t0
                write_ready(t)
                last_t = t
            write_ready(None)
            if next_tick is not None and last_t is not None and next_tick <= last_t + 1e-9:
                out.write(feeder.scene(next_tick).to_json() + "\n")
                counts["scenes"] += 1
    finally:
        if trials_out is not None:
            trials_out.close()
    d = counts["decisions"]
    print(f"{args.bag}: {counts['scenes']} scenes -> {scenes_path}"
          + (f"; {d} decisions ({counts['with_truth']} with the EA truth of their scene, {counts['no_perception']} "
             f"without perception received for over {args.stale_s:g} s) -> {trials_path}"
             if d else "; no decisions on " + args.decision_topic), file=sys.stderr)
    return counts


def _beside(bag: Path, suffix: str) -> Path:
    """BAG.scenes.jsonl beside a .bag file or a ROS 2 bag folder."""
    bag = Path(bag)
    if bag.is_dir():
        return bag.parent / (bag.name + suffix)
    return bag.with_suffix(suffix)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)  # --help works in any Python
    try:
        import rosbags  # noqa: F401
    except ImportError:
        print("rlbam bag2jsonl: this Python cannot import rosbags (pip install rosbags, as rlbam's dev install "
              "does); run it from the dev install: rlbam bag2jsonl " + " ".join(argv), file=sys.stderr)
        return 2
    if not args.bag.exists():
        print(f"error: BAG: no such file or folder: {args.bag}", file=sys.stderr)
        return 2
    try:
        bag_kind(args.bag)
    except ValueError as exc:
        print(f"error: BAG: {exc}", file=sys.stderr)
        return 2
    if not args.rate > 0:
        print(f"error: --rate: must be > 0 (got {args.rate})", file=sys.stderr)
        return 2
    if not args.stale_s >= 0:
        print(f"error: --stale-s: must be >= 0 (got {args.stale_s})", file=sys.stderr)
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
    except Exception as exc:  # rosbags' reader errors and friends: a bad bag is a user error
        print(f"error: BAG: cannot read {args.bag}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
