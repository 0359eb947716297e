"""ROS 1 bridge for PAL's ARI: ROS4HRI perception in, the policy's gaze out on ``/look_at``.

Run it with the Python that ROS 1 is built for (Debian's ``/usr/bin/python3``, or a venv made
from it with ``--system-site-packages``), not with a separate dev Python::

    python -m rlbam.runtime.ros.bridge --policy policy.npz [--tracked-topic /humans/bodies/tracked]
        [--base-frame base_link] [--rate 30] [--disable-attention-manager] ...
    rlbam ros --policy policy.npz ...            # the same, from either install
    roslaunch rlbam gaze.launch policy:=$PWD/policy.npz   # ROS_PACKAGE_PATH=<checkout>

Every tick goes through the decision core that ``rlbam run`` uses
(:class:`rlbam.runtime.core.DecisionCore`: staleness, the per-person cue filter, the fallback
rule, the policy, gaze stability, oversight; ``docs/design.md#gaze-stability``): perception is
stale when no tracked-ids message came for ``--stale-s`` (0.5 s, as ``rlbam run``). Statistics
(decisions by source, oversight share, switches per minute, latency p50/p99, frames dropped) go
to rosout every ``--stats-period-s`` and at shutdown.

Subscribes (REP-155)
    ``<tracked-topic>`` (``hri_msgs/IdsList``): ``/humans/bodies/tracked`` (default) or
    ``/humans/persons/tracked``; each listed id gets a slot 1..6 (see
    :mod:`rlbam.runtime.ros.scene` for the slot, cue and memory rules), and for each id:

    * ``/humans/voices/<voice_id>/is_speaking`` (``std_msgs/Bool``)
    * ``/humans/bodies/<body_id>/gesture`` (``hri_msgs/Gesture``)
    * ``/humans/faces/<face_id>/expression`` (``hri_msgs/Expression``)
    * TF frame ``<frame-prefix><id>`` (``body_<id>``, or ``person_<id>`` when tracking persons),
      looked up in ``--base-frame``.

    With bodies, the voice, body and face ids are the tracked id itself (trackers that share
    one id across features). With persons, the node also listens to
    ``/humans/persons/<id>/{voice_id,body_id,face_id}`` (``std_msgs/String``, as the person
    manager publishes them) and follows each cue on the matched id; until a match arrives it
    uses the person id.

Publishes
    ``/look_at`` (``geometry_msgs/PointStamped``, frame ``--base-frame``): the point ARI's
    gaze_manager turns eyes and head to, once per tick; ``/rlbam/decision``
    (``std_msgs/String``): the decision as JSON (target, the ROS id of a person target,
    confidence, margin, oversight flag, look_at, source, the id -> slot table);
    ``/rlbam/world/scene`` (``std_msgs/String``): the perceived scene of the tick (before the cue
    filter), in rlbam's scene JSON (``gaze`` being where the robot looked before this
    decision): the stream ``rlbam run --lockstep`` replays into the same decisions;
    ``/rlbam/markers`` (``visualization_msgs/MarkerArray``, see :mod:`rlbam.runtime.ros.markers`).

ARI's attention manager
    PAL's ``attention_manager`` node also publishes gaze targets (at start-up it runs the
    IDLE_SOCIAL policy) and the gaze manager follows whichever target came last, so it must be
    set to DISABLED first: PAL's documentation (ARI SDK 23.1 and 23.12, "Controlling the
    attention and gaze of the robot") says to call the ``/attention_manager/set_policy``
    service with the policy DISABLED (0). It does not give the service's type; public code
    imports it as ``attention_manager_msgs/SetPolicy`` or ``attention_manager/SetPolicy``
    and calls it with (policy, frame). ``--disable-attention-manager`` therefore asks the
    master for the service's real type, loads that class, sets the request's ``policy`` to
    its DISABLED constant (0 if it has none) and calls it, and reports clearly when the
    service or its definitions are missing. To give the head back to the attention manager
    afterwards, set its policy to IDLE_SOCIAL (2) the same way.
"""

from __future__ import annotations

import math
import sys
import threading
from typing import Any

# The node's command line and the attention manager live in their own modules; their names stay
# importable from here (the tests, rlbam ros).
from rlbam.runtime.ros.attention_manager import (  # noqa: F401
    ATTENTION_MANAGER_SERVICE,
    ATTENTION_MANAGER_TYPES,
    disable_attention_manager,
)
from rlbam.runtime.ros.options import (  # noqa: F401
    DEFAULT_ROS_VENV,
    PARAM_DEFAULTS,
    ROS_APT_PACKAGES,
    SYSTEM_PYTHON,
    build_parser,
    core_config,
    not_ros_python_message,
    option_name,
    policy_search_dirs,
    resolve_options,
    resolve_policy_path,
    ros_python,
    ros_venv,
    setup_commands,
)


class RosBridge:
    """The rospy shell around :class:`~rlbam.runtime.ros.scene.SceneTracker` and the decider."""

    def __init__(self, policy, options: dict[str, Any], hri) -> None:
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PointStamped
        from std_msgs.msg import Bool, String

        from visualization_msgs.msg import Marker, MarkerArray

        from rlbam.runtime.loop import RunStats
        from rlbam.runtime.sinks import dumps

        self.rospy, self.tf2_ros = rospy, tf2_ros
        self.dumps = dumps  # the runtime's JSON writer (NaN-safe, compact)
        self.Bool, self.String, self.PointStamped = Bool, String, PointStamped
        self.Marker, self.MarkerArray = Marker, MarkerArray
        self.hri = hri
        self.o = options
        self.base_frame = options["base_frame"]
        self.persons_mode = "/persons/" in options["tracked_topic"]
        self.lock = threading.RLock()
        self.tracker, self.core = node_parts(policy, options, log=rospy.logwarn)
        self.stats = RunStats()
        self.t0 = rospy.get_time()
        self.last_tracked: float | None = None
        self.tracked_since_tick = 0  # tracked-ids messages since the last tick (more than 1: dropped)
        self.tick_count = 0
        self.last_look_at: tuple[str, tuple[float, float, float]] | None = None
        self.cue_subs: dict[str, dict[str, Any]] = {}  # track id -> {"voice": (cue_id, sub), ..., "match": [subs]}
        self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.pub_look_at = rospy.Publisher(options["look_at_topic"], PointStamped, queue_size=10)
        self.pub_decision = rospy.Publisher(options["decision_topic"], String, queue_size=10)
        self.pub_scene = rospy.Publisher(options["scene_topic"], String, queue_size=10)
        self.pub_markers = rospy.Publisher(options["markers_topic"], MarkerArray, queue_size=2)
        self.sub_tracked = rospy.Subscriber(options["tracked_topic"], hri.IdsList, self._on_tracked, queue_size=10)
        self.timer = None
        self.view = None
        if options["view"]:  # the live view: its own thread, never waited for (rlbam.runtime.live_view)
            from rlbam.world.profile_file import profile_of
            from rlbam.runtime.live_view import LiveView, RunningAccuracy

            try:
                self.view = LiveView(options["view_port"]).start()
            except OSError as exc:  # the robot goes on without the view
                rospy.logwarn(f"rlbam: no live view: {exc} (set view_port to a free port, or 0)")
        if self.view is not None:
            self.view_profile, self.view_accuracy, self.view_truth = profile_of(policy), RunningAccuracy(), None
            if options["view_truth_topic"]:
                rospy.Subscriber(options["view_truth_topic"], String, self._on_truth, queue_size=2)
            rospy.loginfo(f"rlbam: live view on {self.view.url}")
            rospy.on_shutdown(self.view.close)

    def now(self) -> float:
        return self.rospy.get_time() - self.t0

    def start(self) -> None:
        self.timer = self.rospy.Timer(self.rospy.Duration(1.0 / self.o["rate"]), self._tick)
        if self.o["stats_period_s"] > 0:
            self.rospy.Timer(self.rospy.Duration(self.o["stats_period_s"]),
                             lambda event: None if self.rospy.is_shutdown() else self.log_stats("stats"))
        self.rospy.on_shutdown(lambda: self.log_stats("final stats"))

    def log_stats(self, what: str) -> None:
        with self.lock:
            line = self.stats.summary_line(self.now())
        self.rospy.loginfo(f"rlbam: {what}: {line}")

    # ------------------------------------------------------------------ callbacks
    def _on_truth(self, msg) -> None:
        import json

        try:
            self.view_truth = json.loads(msg.data).get("truth")
        except (ValueError, AttributeError):
            self.view_truth = None

    def _on_tracked(self, msg) -> None:
        with self.lock:
            now = self.now()
            self.last_tracked = now
            self.tracked_since_tick += 1
            self.stats.frames += 1
            update = self.tracker.set_tracked(msg.ids, now)
            for i in update.new:
                self.rospy.loginfo(f"rlbam: tracked id {i!r} -> slot {self.tracker.slot_of(i)} (entering)")
            for i in update.lost:
                self.rospy.loginfo(f"rlbam: id {i!r} (slot {self.tracker.slot_of(i)}) no longer tracked: leaving")
            for i in update.resumed:
                self.rospy.loginfo(f"rlbam: id {i!r} tracked again, keeps slot {self.tracker.slot_of(i)}")
            self._sync_subscriptions()

    def _sync_subscriptions(self) -> None:
        holders = set(self.tracker.slots())
        for track_id in list(self.cue_subs):
            if track_id not in holders:
                self._unsubscribe(track_id)
        for track_id in holders:
            if track_id not in self.cue_subs:
                self._subscribe(track_id)

    def _subscribe(self, track_id: str) -> None:
        rospy = self.rospy
        entry: dict[str, Any] = {"match": []}
        self.cue_subs[track_id] = entry
        for feature in ("voice", "body", "face"):
            self._follow(track_id, feature, track_id)
        if self.persons_mode:
            for feature in ("voice", "body", "face"):
                topic = f"/humans/persons/{track_id}/{feature}_id"
                entry["match"].append(rospy.Subscriber(
                    topic, self.String, lambda m, t=track_id, f=feature: self._on_match(t, f, m.data), queue_size=5))

    def _follow(self, track_id: str, feature: str, cue_id: str) -> None:
        rospy = self.rospy
        entry = self.cue_subs.get(track_id)
        if entry is None:
            return
        old = entry.get(feature)
        if old is not None:
            if old[0] == cue_id:
                return
            old[1].unregister()
        if feature == "voice":
            sub = rospy.Subscriber(f"/humans/voices/{cue_id}/is_speaking", self.Bool,
                                   lambda m, t=track_id: self._cue(self.tracker.set_speaking, t, m.data), queue_size=5)
        elif feature == "body":
            sub = rospy.Subscriber(f"/humans/bodies/{cue_id}/gesture", self.hri.Gesture,
                                   lambda m, t=track_id: self._cue(self.tracker.set_gesture, t, m.gesture), queue_size=5)
        else:
            sub = rospy.Subscriber(f"/humans/faces/{cue_id}/expression", self.hri.Expression,
                                   lambda m, t=track_id: self._cue(self.tracker.set_expression, t, m.expression), queue_size=5)
        entry[feature] = (cue_id, sub)

    def _on_match(self, track_id: str, feature: str, cue_id: str) -> None:
        cue_id = cue_id.strip()
        if not cue_id:
            return
        with self.lock:
            if track_id in self.cue_subs:
                self.rospy.loginfo(f"rlbam: person {track_id!r}: {feature} id {cue_id!r}")
                self._follow(track_id, feature, cue_id)

    def _unsubscribe(self, track_id: str) -> None:
        entry = self.cue_subs.pop(track_id, {})
        for key, value in entry.items():
            if key == "match":
                for sub in value:
                    sub.unregister()
            elif value is not None:
                value[1].unregister()

    def _cue(self, setter, track_id: str, value) -> None:
        with self.lock:
            setter(track_id, value, self.now())

    # ----------------------------------------------------------------------- tick
    def _lookup(self, frame: str):
        tf2 = self.tf2_ros
        try:
            return self.tf_buffer.lookup_transform(self.base_frame, frame, self.rospy.Time(0))
        except (tf2.LookupException, tf2.ConnectivityException, tf2.ExtrapolationException) as exc:
            self.rospy.logwarn_throttle(5.0, f"rlbam: no transform {self.base_frame} <- {frame}: {exc}")
            return None

    def _tick(self, event=None) -> None:
        rospy = self.rospy
        with self.lock:
            now = self.now()
            for track_id in self.tracker.live_ids():
                tr = self._lookup(self.o["frame_prefix"] + track_id)
                if tr is not None:
                    p, q = tr.transform.translation, tr.transform.rotation
                    self.tracker.set_transform(track_id, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), now)
            if self.o["object_frame"]:
                tr = self._lookup(self.o["object_frame"])
                if tr is not None:
                    self.tracker.set_object(tr.transform.translation.x, tr.transform.translation.y)
            # the decider's targets: the paper's eight, or N + 2 for a set policy
            scene = self.tracker.tick(now, gaze=self.core.decider.targets[self.core.gaze], t=round(now, 6))
            # rounded as recorded, so that a replay of /rlbam/world/scene gives the same decisions
            age = None if self.last_tracked is None else round(max(0.0, now - self.last_tracked), 6)
            decision, latency = self.core.step(scene, clock_s=scene.t, age_s=age, t=scene.t)
            stats = self.stats
            stats.count(decision)
            stats.switches = self.core.switches
            stats.dropped_frames += max(0, self.tracked_since_tick - 1)
            self.tracked_since_tick = 0
            if latency is not None:
                stats.latencies_s.append(latency)
            seen = self.core.filtered if decision.source in ("policy", "hold", "empty") else scene
            self._sync_subscriptions()
            slots = self.tracker.slots()
            self.tick_count += 1
            tick = self.tick_count
        stamp = rospy.Time.now()
        by_slot = {slot: i for i, slot in slots.items()}
        out = decision.to_dict()
        out.update({
            "tick": tick,
            "stamp": stamp.to_sec(),
            "frame_id": self.base_frame,
            "target_id": by_slot.get(decision.action + 1) if decision.action < self.tracker.max_persons else None,
            "ids": slots,
            "age_s": age,
        })
        self.pub_scene.publish(self.String(data=scene.to_json()))
        self.pub_decision.publish(self.String(data=self.dumps(out)))
        if self.pub_markers.get_num_connections() > 0:
            self.pub_markers.publish(self._markers(seen or scene, decision, slots, stamp))
        if self.view is not None:
            from rlbam.runtime.live_view import view_frame

            truth = self.view_truth if decision.source != "stale" else None
            self.view_accuracy.add(decision.target, truth, decision.source)
            self.view.publish(view_frame(seen or scene, decision, tick=tick, truth=truth, accuracy=self.view_accuracy,
                                         ids=slots, profile=self.view_profile))
        point = decision.look_at
        deadband = self.o["look_at_deadband"]
        if deadband > 0 and self.last_look_at is not None and self.last_look_at[0] == decision.target \
                and math.dist(self.last_look_at[1], point) < deadband:
            return
        self.last_look_at = (decision.target, point)
        msg = self.PointStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = self.base_frame
        msg.point.x, msg.point.y, msg.point.z = point
        self.pub_look_at.publish(msg)


    def _markers(self, scene, decision, slots, stamp):
        from rlbam.runtime.ros.markers import markers

        array = self.MarkerArray()
        for spec in markers(scene, decision, slots):
            m = self.Marker()
            m.header.frame_id = self.base_frame
            m.header.stamp = stamp
            m.ns, m.id, m.type, m.action = spec["ns"], spec["id"], spec["type"], spec["action"]
            m.pose.position.x, m.pose.position.y, m.pose.position.z = spec["position"]
            m.pose.orientation.w = 1.0
            m.scale.x, m.scale.y, m.scale.z = spec["scale"]
            m.color.r, m.color.g, m.color.b, m.color.a = spec["colour"]
            m.text = spec["text"]
            for x, y, z in spec["points"]:
                p = type(m.pose.position)()
                p.x, p.y, p.z = x, y, z
                m.points.append(p)
            array.markers.append(m)
        return array


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr, flush=True)
    return 2


def node_parts(policy: Any, options: dict[str, Any], log=None):
    """The node's scene tracker and decision core for ``policy`` (no rospy needed): both score
    and encode with the policy's own saliency profile, the one stored in its file."""
    from rlbam.world.profile_file import profile_of
    from rlbam.runtime.core import DecisionCore
    from rlbam.runtime.ros.scene import SceneTracker, TrackerConfig

    profile = profile_of(policy)
    tracker = SceneTracker(
        TrackerConfig(
            entering_s=options["entering_s"],
            leaving_s=options["leaving_s"],
            cue_timeout_s=options["cue_timeout_s"],
            leaving_speed_mps=options["leaving_speed"],
            rate_hz=options["rate"],
        ),
        profile=profile,
        log=log,
        max_persons=policy_max_persons(policy),  # a set-network policy tracks up to its N ids
    )
    return tracker, DecisionCore(policy, core_config(options), profile=profile)


def policy_max_persons(policy: Any) -> int:
    """The persons a policy takes: a set network's N, the paper's six otherwise."""
    from rlbam.world.scene import MAX_PERSONS

    return int(getattr(policy, "max_persons", MAX_PERSONS))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        import rospy
    except ImportError:
        print(not_ros_python_message(argv), file=sys.stderr)
        return 2
    ros_args = rospy.myargv(argv=["ros_bridge", *argv])[1:]
    args = build_parser().parse_args(ros_args)

    from rlbam.world.observation import OBS_DIM
    from rlbam.agents.policy_file import MLPPolicy, load_policy
    from rlbam.runtime.ros import hri_msgs

    def checked(get_param=None) -> dict[str, Any]:
        options = resolve_options(args, get_param)
        if options["rate"] <= 0:
            raise ValueError(f"rate: must be > 0 (got {options['rate']})")
        core_config(options)
        return options

    try:
        checked()  # the command line alone, before waiting for a master
    except ValueError as exc:
        return _fail(option_name(str(exc)))
    rospy.init_node(args.node_name, argv=["ros_bridge", *argv])
    try:
        options = checked(rospy.get_param)
    except ValueError as exc:
        return _fail(option_name(str(exc)) + " (a command-line option or the node's private parameter)")
    if not options["policy"]:
        return _fail("--policy: required (or the private parameter ~policy, e.g. roslaunch rlbam gaze.launch policy:=...)")
    try:
        options["policy"] = str(resolve_policy_path(options["policy"], policy_search_dirs()))
    except FileNotFoundError as exc:
        return _fail(str(exc))
    try:
        policy = load_policy(options["policy"])  # the paper's MLP or the set network (crowds beyond six)
    except (OSError, ValueError, KeyError) as exc:
        return _fail(f"--policy: cannot load {options['policy']}: {exc}")
    if isinstance(policy, MLPPolicy) and policy.obs_dim != OBS_DIM:
        return _fail(f"--policy: {options['policy']} takes {policy.obs_dim} inputs, rlbam's observation has {OBS_DIM}")
    hri = hri_msgs.load(prefer_installed=not options["bundled_msgs"])
    if options["disable_attention_manager"]:
        done, message = disable_attention_manager(args.attention_manager_service, args.attention_manager_timeout)
        (rospy.loginfo if done else rospy.logwarn)(message)  # once: rospy writes it to the screen and rosout
    else:
        try:
            import rosgraph

            rosgraph.Master(rospy.get_name()).lookupService(args.attention_manager_service)
        except Exception:  # noqa: BLE001 - no such service: nothing to warn about
            pass
        else:
            rospy.logwarn(f"rlbam: {args.attention_manager_service} exists: set ARI's attention manager to DISABLED "
                          "(or pass --disable-attention-manager), or it will compete for the head")
    bridge = RosBridge(policy, options, hri)
    rospy.loginfo(
        f"rlbam: policy {options['policy']} ({policy.meta.get('source', policy.name)}); tracking {options['tracked_topic']} "
        f"(TF {options['frame_prefix']}<id> in {options['base_frame']}); hri_msgs from {hri.source}; "
        f"{options['rate']:g} Hz -> {options['look_at_topic']}, {options['decision_topic']}, {options['scene_topic']}"
    )
    if options["exit_after"] > 0:
        rospy.Timer(rospy.Duration(options["exit_after"]), lambda event: rospy.signal_shutdown("--exit-after"), oneshot=True)
    bridge.start()
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
