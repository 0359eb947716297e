"""ROS 1 bridge for PAL's ARI: ROS4HRI perception in, the policy's gaze out on ``/look_at``.

Run it with the Python that ROS 1 is built for (Debian's ``/usr/bin/python3``, or a venv made
from it with ``--system-site-packages``), not with a separate dev Python::

    python -m rlbam.runtime.ros_bridge --policy policy.npz [--tracked-topic /humans/bodies/tracked]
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
    :mod:`rlbam.runtime.ros_scene` for the slot, cue and memory rules), and for each id:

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
    ``/rlbam/scene`` (``std_msgs/String``): the perceived scene of the tick (before the cue
    filter), in rlbam's scene JSON (``gaze`` being where the robot looked before this
    decision): the stream ``rlbam run --lockstep`` replays into the same decisions;
    ``/rlbam/markers`` (``visualization_msgs/MarkerArray``, see :mod:`rlbam.runtime.markers`).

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

import argparse
import math
import os
import shlex
import sys
import threading
from pathlib import Path
from typing import Any

ATTENTION_MANAGER_SERVICE = "/attention_manager/set_policy"
ATTENTION_MANAGER_TYPES = ("attention_manager_msgs/SetPolicy", "attention_manager/SetPolicy")
#: Where the README and ``.ci/run`` make the ROS venv (override with RLBAM_ROS_VENV).
DEFAULT_ROS_VENV = Path.home() / ".venvs" / "rlbam-ros"
SYSTEM_PYTHON = "/usr/bin/python3"

#: Options that may also come from the node's private ROS parameters (``_base_frame:=odom``
#: on the command line, or ``<param name="base_frame">`` in a launch file). An option given
#: on the command line wins over the parameter; the parameter wins over the default.
PARAM_DEFAULTS: dict[str, Any] = {
    "policy": "",
    "tracked_topic": "/humans/bodies/tracked",
    "frame_prefix": "",  # "": body_ for bodies, person_ for persons
    "base_frame": "base_link",
    "rate": 30.0,
    "entering_s": 2.0,
    "leaving_s": 1.0,
    "cue_timeout_s": 1.0,
    "leaving_speed": 0.3,
    "object_frame": "",
    "look_at_topic": "/look_at",
    "decision_topic": "/rlbam/decision",
    "scene_topic": "/rlbam/scene",
    "markers_topic": "/rlbam/markers",
    "min_confidence": 0.60,
    "min_margin": 1.5,
    "stale_s": 0.5,
    "scan_period_s": 6.0,
    "scan_amplitude_deg": 30.0,
    "steady": True,
    "dwell_s": 1.5,
    "confirm_ticks": 12,
    "switch_margin": 5.0,
    "cut_window_s": 1.0,
    "confirm_frames": 2,
    "smoothing": 0.35,
    "coast_frames": 4,
    "look_at_deadband": 0.0,
    "stats_period_s": 10.0,
    "disable_attention_manager": False,
    "bundled_msgs": False,
    "exit_after": 0.0,
}


def ros_venv() -> Path:
    return Path(os.environ.get("RLBAM_ROS_VENV") or DEFAULT_ROS_VENV)


def ros_python() -> str:
    """The Python to run the bridge with: the ROS venv's if it exists, else the system one."""
    candidate = ros_venv() / "bin" / "python"
    return str(candidate) if candidate.exists() else SYSTEM_PYTHON


#: Debian's ROS 1 packages the node, the launch file and bag2jsonl need (as .ci/run installs them).
ROS_APT_PACKAGES = ("ros-core python3-rospy ros-std-msgs ros-geometry-msgs python3-genpy python3-tf2-ros "
                    "python3-numpy python3-venv ros-visualization-msgs python3-visualization-msgs python3-rosbag "
                    "python3-roslaunch rospack-tools")


def setup_commands(repo: str = ".") -> list[str]:
    """The shell commands that make the ROS venv (Debian's ROS 1 packages, numpy from Debian)."""
    venv = shlex.quote(str(ros_venv()))
    return [
        f"sudo apt-get update && sudo apt-get install -y {ROS_APT_PACKAGES}",
        f"/usr/bin/python3 -m venv --system-site-packages {venv}",
        f"{venv}/bin/python -m pip install --no-deps -e {shlex.quote(repo)}",
    ]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m rlbam.runtime.ros_bridge",
        description="ROS 1 gaze bridge: ROS4HRI (REP-155) perception -> rlbam policy -> /look_at (ARI's gaze manager).",
    )
    p.add_argument("--policy", help="exported policy (.npz, rlbam-mlp-policy/1, or rlbam-set-policy/1 for up to its N tracked ids); or the private parameter ~policy")
    p.add_argument("--tracked-topic", help="hri_msgs/IdsList of the tracked ids: /humans/bodies/tracked "
                   "(default) or /humans/persons/tracked")
    p.add_argument("--frame-prefix", help="TF frame of an id = prefix + id (default: body_ for bodies, person_ for persons)")
    p.add_argument("--base-frame", help="the robot frame positions are expressed in, and /look_at's frame (default base_link)")
    p.add_argument("--rate", type=float, help="decisions per second (default 30, the paper's)")
    p.add_argument("--entering-s", type=float, help="a newly tracked id is 'entering' this long (default 2.0)")
    p.add_argument("--leaving-s", type=float, help="a lost id stays, 'leaving', this long before its slot frees (default 1.0)")
    p.add_argument("--cue-timeout-s", type=float, help="a gesture or expression holds this long after its last message (default 1.0)")
    p.add_argument("--leaving-speed", type=float, help="moving away faster than this (m/s) counts as 'leaving' (default 0.3)")
    p.add_argument("--object-frame", help="TF frame of the object of joint attention (default: no object)")
    p.add_argument("--look-at-topic", help="default /look_at (what ARI's gaze manager follows)")
    p.add_argument("--decision-topic", help="default /rlbam/decision (std_msgs/String, JSON)")
    p.add_argument("--scene-topic", help="default /rlbam/scene (std_msgs/String, scene JSON)")
    p.add_argument("--min-confidence", type=float, help="flag a decision for oversight below this softmax confidence (default 0.60)")
    p.add_argument("--min-margin", type=float, help="flag a decision for oversight below this Q-margin (default 1.5)")
    p.add_argument("--markers-topic", help="default /rlbam/markers (visualization_msgs/MarkerArray, for RViz)")
    p.add_argument("--stale-s", type=float, help="no tracked-ids message for this long -> scanning gaze, source 'stale' "
                   "(default 0.5, as rlbam run; 0: never stale)")
    p.add_argument("--scan-period-s", type=float, help="scanning gaze: seconds per left-right sweep (default 6)")
    p.add_argument("--scan-amplitude-deg", type=float, help="scanning gaze: azimuth amplitude in degrees (default 30)")
    p.add_argument("--steady", type=_bool, metavar="true|false",
                   help="gaze stability and cue filter on (default true; false: the raw policy, every tick; "
                        "docs/design.md#gaze-stability)")
    p.add_argument("--dwell-s", type=float, help="seconds on a target before an ordinary challenger may take over (default 1.5)")
    p.add_argument("--confirm-ticks", type=int, help="a challenger must be the policy's choice this many ticks in a row (default 12)")
    p.add_argument("--switch-margin", type=float, help="a challenger this much better in Q wins at once (default 5; 0: off)")
    p.add_argument("--cut-window-s", type=float, help="a person entering or starting to speak cuts the dwell within this many seconds (default 1.0)")
    p.add_argument("--confirm-frames", type=int, help="cue filter: a new activity counts once this many frames in a row report it (default 2)")
    p.add_argument("--smoothing", type=float, help="cue filter: weight of the newest position/orientation in its moving average (default 0.35; 1: none)")
    p.add_argument("--coast-frames", type=int, help="cue filter: a person missing from at most this many frames is kept (default 4)")
    p.add_argument("--look-at-deadband", type=float, help="skip /look_at when the target is unchanged and moved less than this many metres (default 0: every tick)")
    p.add_argument("--stats-period-s", type=float, help="statistics to rosout every this many seconds, and at shutdown (default 10; 0: at shutdown only)")
    p.add_argument("--disable-attention-manager", action="store_const", const=True,
                   help=f"call {ATTENTION_MANAGER_SERVICE} with policy DISABLED before starting (ARI)")
    p.add_argument("--attention-manager-service", default=ATTENTION_MANAGER_SERVICE, help=argparse.SUPPRESS)
    p.add_argument("--attention-manager-timeout", type=float, default=3.0,
                   help="seconds to wait for the attention manager's service (default 3)")
    p.add_argument("--bundled-msgs", action="store_const", const=True,
                   help="use rlbam's bundled hri_msgs definitions even if hri_msgs is installed")
    p.add_argument("--node-name", default="rlbam_gaze", help="ROS node name (default rlbam_gaze; a launch file's name wins)")
    p.add_argument("--exit-after", type=float, help="shut down after this many seconds (default 0: run until stopped)")
    return p


def _bool(text: str) -> bool:
    value = str(text).strip().lower()
    if value in ("1", "true", "yes", "on"):
        return True
    if value in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"must be true or false (got {text!r})")


def resolve_options(args: argparse.Namespace, get_param=None) -> dict[str, Any]:
    """Command line, else the private ROS parameter (``get_param('~name', default)``), else default."""
    out: dict[str, Any] = {}
    for name, default in PARAM_DEFAULTS.items():
        value = getattr(args, name, None)
        if value is None:
            value = get_param(f"~{name}", default) if get_param is not None else default
        try:
            if isinstance(default, bool):
                value = value if isinstance(value, bool) else _bool(value)
            elif isinstance(default, (int, float)):
                value = type(default)(value)
        except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
            raise ValueError(f"{name}: must be a {type(default).__name__} (got {value!r}; {exc})") from None
        out[name] = value
    if not out["frame_prefix"]:
        out["frame_prefix"] = "person_" if "/persons/" in out["tracked_topic"] else "body_"
    return out


def core_config(options: dict[str, Any]):
    """The decision core's rules from the node's options (raises ValueError naming the option)."""
    import math

    from rlbam.runtime.core import CoreConfig
    from rlbam.runtime.stability import NO_FILTER, OFF, CueFilterConfig, StabilityConfig

    o = options
    names = {"min_dwell_s": "dwell_s", "position_alpha": "smoothing", "stale_after_s": "stale_s",
             "scan_period_s": "scan_period_s", "scan_amplitude_deg": "scan_amplitude_deg"}
    try:
        if o["steady"]:
            stability = StabilityConfig(min_dwell_s=o["dwell_s"], confirm_ticks=o["confirm_ticks"],
                                        switch_margin=o["switch_margin"] if o["switch_margin"] > 0 else math.inf,
                                        cut_window_s=o["cut_window_s"])
            cue_filter = CueFilterConfig(confirm_frames=o["confirm_frames"], position_alpha=o["smoothing"],
                                         coast_frames=o["coast_frames"])
        else:
            stability, cue_filter = OFF, NO_FILTER
        return CoreConfig(o["stale_s"] if o["stale_s"] > 0 else None, o["scan_period_s"], o["scan_amplitude_deg"],
                          o["min_confidence"], o["min_margin"], stability, cue_filter)
    except ValueError as exc:
        field, _, rest = str(exc).partition(":")
        raise ValueError(f"{names.get(field, field)}:{rest}") from None


def not_ros_python_message(argv: list[str]) -> str:
    venv_python = ros_venv() / "bin" / "python"
    command = shlex.join([str(venv_python), "-m", "rlbam.runtime.ros_bridge", *argv])
    lines = [
        "rlbam ros: this Python cannot import rospy.",
        "The ROS 1 bridge must run under the Python that ROS 1 is built for (Debian's /usr/bin/python3),",
        "in a venv made from it with --system-site-packages; it needs only numpy besides ROS.",
        "",
    ]
    if venv_python.exists():
        lines += [f"The ROS venv {ros_venv()} exists; run:"]
    else:
        lines += ["Set up once (from the rlbam source tree):", *(f"  {c}" for c in setup_commands()), "", "Then run:"]
    lines += [f"  {command}"]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- ROS part


def disable_attention_manager(service: str = ATTENTION_MANAGER_SERVICE, timeout: float = 3.0) -> tuple[bool, str]:
    """Set PAL's attention manager to DISABLED. Returns (done, what happened)."""
    import rospy

    try:
        rospy.wait_for_service(service, timeout=timeout)
    except rospy.ROSException:
        return False, (
            f"attention manager: {service} is not available (waited {timeout:g} s), so nothing was disabled. "
            "On ARI it is served by PAL's attention_manager node; elsewhere there may be no attention "
            "manager at all. If another node publishes on /look_at, the gaze will alternate between it and rlbam."
        )
    by_hand = (f"disable it by hand: rosservice call {service} 0 \"\" (check the fields with "
               f"rosservice info {service} and rossrv show <type>)")
    srv_type = None
    try:
        import rosservice

        srv_type = rosservice.get_service_type(service)
    except Exception as exc:  # noqa: BLE001 - any failure to probe is reported, not raised
        rospy.logwarn(f"attention manager: could not read the type of {service}: {exc}")
    cls = None
    import roslib.message

    for candidate in ([srv_type] if srv_type else []) + [t for t in ATTENTION_MANAGER_TYPES if t != srv_type]:
        try:
            cls = roslib.message.get_service_class(candidate)
        except Exception:  # noqa: BLE001
            cls = None
        if cls is not None and (srv_type is None or cls._type == srv_type):
            break
        cls = None
    if cls is None:
        return False, (f"attention manager: {service} exists (type {srv_type or 'unknown'}) but its Python "
                       f"definitions are not importable in this Python; {by_hand}")
    request = cls._request_class()
    if "policy" not in request.__slots__:
        return False, (f"attention manager: {cls._type}'s request has no 'policy' field "
                       f"(fields: {', '.join(request.__slots__)}); {by_hand}")
    request.policy = getattr(request, "DISABLED", 0)
    try:
        response = rospy.ServiceProxy(service, cls)(request)
    except (rospy.ServiceException, rospy.ROSException) as exc:
        return False, f"attention manager: calling {service} failed ({exc}); {by_hand}"
    return True, f"attention manager: {service} ({cls._type}) set to DISABLED (policy {request.policy}); response: {str(response).strip() or 'empty'}"


class RosBridge:
    """The rospy shell around :class:`~rlbam.runtime.ros_scene.SceneTracker` and the decider."""

    def __init__(self, policy, options: dict[str, Any], hri) -> None:
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PointStamped
        from std_msgs.msg import Bool, String

        from visualization_msgs.msg import Marker, MarkerArray

        from rlbam.runtime.core import DecisionCore
        from rlbam.runtime.loop import RunStats
        from rlbam.runtime.ros_scene import SceneTracker, TrackerConfig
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
        self.tracker = SceneTracker(
            TrackerConfig(
                entering_s=options["entering_s"],
                leaving_s=options["leaving_s"],
                cue_timeout_s=options["cue_timeout_s"],
                leaving_speed_mps=options["leaving_speed"],
                rate_hz=options["rate"],
            ),
            log=rospy.logwarn,
            max_persons=policy_max_persons(policy),  # a set-network policy tracks up to its N ids
        )
        self.core = DecisionCore(policy, core_config(options))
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
            # rounded as recorded, so that a replay of /rlbam/scene gives the same decisions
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
        from rlbam.runtime.markers import markers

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


def _option_name(message: str) -> str:
    """``dwell_s: must be ...`` -> ``--dwell-s: must be ...`` (the command line's spelling)."""
    name, sep, rest = message.partition(":")
    return f"--{name.replace('_', '-')}{sep}{rest}" if sep else message


def policy_max_persons(policy: Any) -> int:
    """The persons a policy takes: a set network's N, the paper's six otherwise."""
    from rlbam.scene import MAX_PERSONS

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

    from rlbam.observation import OBS_DIM
    from rlbam.policy_file import MLPPolicy, load_policy
    from rlbam.runtime import hri_msgs

    def checked(get_param=None) -> dict[str, Any]:
        options = resolve_options(args, get_param)
        if options["rate"] <= 0:
            raise ValueError(f"rate: must be > 0 (got {options['rate']})")
        core_config(options)
        return options

    try:
        checked()  # the command line alone, before waiting for a master
    except ValueError as exc:
        return _fail(_option_name(str(exc)))
    rospy.init_node(args.node_name, argv=["ros_bridge", *argv])
    try:
        options = checked(rospy.get_param)
    except ValueError as exc:
        return _fail(_option_name(str(exc)) + " (a command-line option or the node's private parameter)")
    if not options["policy"]:
        return _fail("--policy: required (or the private parameter ~policy, e.g. roslaunch rlbam gaze.launch policy:=...)")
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
