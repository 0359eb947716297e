"""The ROS 1 node's command line: its options, the private ROS parameters that may set them,
their defaults, the decision core's rules they give, and the Python the node must run under.

Plain Python (no rospy): ``rlbam ros`` and the tests read it anywhere. Every default is the
runtime's own (:class:`~rlbam.runtime.ros.scene.TrackerConfig`, :class:`~rlbam.runtime.core.CoreConfig`,
:class:`~rlbam.runtime.stability.StabilityConfig`, :class:`~rlbam.runtime.stability.CueFilterConfig`),
so that the node and ``rlbam run`` start from the same settings.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
from pathlib import Path
from typing import Any

from rlbam.runtime.ros.attention_manager import ATTENTION_MANAGER_SERVICE
from rlbam.runtime.core import CoreConfig
from rlbam.runtime.option_table import SHARED_OPTIONS, shared
from rlbam.runtime.ros.scene import TrackerConfig
from rlbam.runtime.stability import NO_FILTER, OFF, CueFilterConfig, StabilityConfig

DEFAULT_ROS_VENV = Path.home() / ".venvs" / "rlbam-ros"
SYSTEM_PYTHON = "/usr/bin/python3"

#: Options that may also come from the node's private ROS parameters (``_base_frame:=odom``
#: on the command line, or ``<param name="base_frame">`` in a launch file). An option given
#: on the command line wins over the parameter; the parameter wins over the default. The
#: defaults of the tracker, the decision core, gaze stability, the cue filter and oversight are
#: those of their configs (one home each; ``rlbam run`` starts from the same).
_STABILITY, _CUE_FILTER = StabilityConfig(), CueFilterConfig()
PARAM_DEFAULTS: dict[str, Any] = {
    "policy": "",
    "tracked_topic": "/humans/bodies/tracked",
    "frame_prefix": "",  # "": body_ for bodies, person_ for persons
    "base_frame": "base_link",
    "rate": shared("rate").default,
    "entering_s": TrackerConfig.entering_s,
    "leaving_s": TrackerConfig.leaving_s,
    "cue_timeout_s": TrackerConfig.cue_timeout_s,
    "leaving_speed": TrackerConfig.leaving_speed_mps,
    "object_frame": "",
    "look_at_topic": "/look_at",
    "decision_topic": "/rlbam/decision",
    "scene_topic": "/rlbam/world/scene",
    "markers_topic": "/rlbam/markers",
    "min_confidence": shared("min_confidence").default,
    "min_margin": shared("min_margin").default,
    "stale_s": shared("stale_s").default,
    "scan_period_s": shared("scan_period_s").default,
    "scan_amplitude_deg": shared("scan_amplitude_deg").default,
    "steady": shared("steady").default,
    "dwell_s": shared("dwell_s").default,
    "confirm_ticks": shared("confirm_ticks").default,
    "switch_margin": shared("switch_margin").default,
    "cut_window_s": shared("cut_window_s").default,
    "confirm_frames": shared("confirm_frames").default,
    "smoothing": shared("smoothing").default,
    "coast_frames": shared("coast_frames").default,
    "look_at_deadband": 0.0,
    "stats_period_s": 10.0,
    "disable_attention_manager": False,
    "bundled_msgs": False,
    "exit_after": 0.0,
    "view": False,
    "view_port": 8765,
    "view_truth_topic": "/rlbam/sim/truth",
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


#: The live view's server in the ROS venv (pyproject.toml pins the same).
WEBSOCKETS_PIN = "17.4"


def setup_commands(repo: str = ".") -> list[str]:
    """The shell commands that make the ROS venv (Debian's ROS 1 packages, numpy from Debian)."""
    venv = shlex.quote(str(ros_venv()))
    return [
        f"sudo apt-get update && sudo apt-get install -y {ROS_APT_PACKAGES}",
        f"/usr/bin/python3 -m venv --system-site-packages {venv}",
        f"{venv}/bin/python -m pip install --no-deps -e {shlex.quote(repo)}",
        f"{venv}/bin/python -m pip install websockets=={WEBSOCKETS_PIN}  # the live view (view:=true)",
    ]


def _default(name: str) -> str:
    """A number of PARAM_DEFAULTS as the help texts show it."""
    return f"{PARAM_DEFAULTS[name]:g}"


def build_parser() -> argparse.ArgumentParser:
    d = _default
    p = argparse.ArgumentParser(
        prog="python -m rlbam.runtime.ros.bridge",
        description="ROS 1 gaze bridge: ROS4HRI (REP-155) perception -> rlbam policy -> /look_at (ARI's gaze manager).",
    )
    p.add_argument("--policy", help="exported policy (.npz, rlbam-mlp-policy/1, or rlbam-set-policy/1 for up to its N tracked ids); or the private parameter ~policy")
    p.add_argument("--tracked-topic", help="hri_msgs/IdsList of the tracked ids: /humans/bodies/tracked "
                   "(default) or /humans/persons/tracked")
    p.add_argument("--frame-prefix", help="TF frame of an id = prefix + id (default: body_ for bodies, person_ for persons)")
    p.add_argument("--base-frame", help="the robot frame positions are expressed in, and /look_at's frame (default base_link)")
    for opt in SHARED_OPTIONS:  # one vocabulary with rlbam run and gaze.launch (rlbam.runtime.option_table)
        kind = type(opt.default)
        shown = "true" if opt.default is True else f"{opt.default:g}"
        p.add_argument(opt.flag, type=_bool if kind is bool else kind, metavar="true|false" if kind is bool else None,
                       help=f"{opt.help} (default {shown})")
    p.add_argument("--entering-s", type=float, help=f"a newly tracked id is 'entering' this long (default {d('entering_s')})")
    p.add_argument("--leaving-s", type=float, help=f"a lost id stays, 'leaving', this long before its slot frees (default {d('leaving_s')})")
    p.add_argument("--cue-timeout-s", type=float, help=f"a gesture or expression holds this long after its last message (default {d('cue_timeout_s')})")
    p.add_argument("--leaving-speed", type=float, help=f"moving away faster than this (m/s) counts as 'leaving' (default {d('leaving_speed')})")
    p.add_argument("--object-frame", help="TF frame of the object of joint attention (default: no object)")
    p.add_argument("--look-at-topic", help="default /look_at (what ARI's gaze manager follows)")
    p.add_argument("--decision-topic", help="default /rlbam/decision (std_msgs/String, JSON)")
    p.add_argument("--scene-topic", help="default /rlbam/world/scene (std_msgs/String, scene JSON)")
    p.add_argument("--markers-topic", help="default /rlbam/markers (visualization_msgs/MarkerArray, for RViz)")
    p.add_argument("--look-at-deadband", type=float, help="skip /look_at when the target is unchanged and moved less than this many metres (default 0: every tick)")
    p.add_argument("--stats-period-s", type=float, help=f"statistics to rosout every this many seconds, and at shutdown (default {d('stats_period_s')}; 0: at shutdown only)")
    p.add_argument("--disable-attention-manager", action="store_const", const=True,
                   help=f"call {ATTENTION_MANAGER_SERVICE} with policy DISABLED before starting (ARI)")
    p.add_argument("--attention-manager-service", default=ATTENTION_MANAGER_SERVICE, help=argparse.SUPPRESS)
    p.add_argument("--attention-manager-timeout", type=float, default=3.0,
                   help="seconds to wait for the attention manager's service (default 3)")
    p.add_argument("--bundled-msgs", action="store_const", const=True,
                   help="use rlbam's bundled hri_msgs definitions even if hri_msgs is installed")
    p.add_argument("--view", type=_bool, metavar="true|false",
                   help="serve the live view on http://127.0.0.1:VIEW_PORT/ (default false; docs/robot.md)")
    p.add_argument("--view-port", type=int, help="the live view's port on 127.0.0.1 (default 8765; 0: any free port)")
    p.add_argument("--view-truth-topic", help="the view's true target, JSON {\"truth\": ...} as rlbam ros-sim publishes it "
                   "(default /rlbam/sim/truth; '' : none)")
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
    command = shlex.join([str(venv_python), "-m", "rlbam.runtime.ros.bridge", *argv])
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


def option_name(message: str) -> str:
    """``dwell_s: must be ...`` -> ``--dwell-s: must be ...`` (the command line's spelling)."""
    name, sep, rest = message.partition(":")
    return f"--{name.replace('_', '-')}{sep}{rest}" if sep else message


#: Set by launch/gaze.launch to the directory roslaunch was started in (roslaunch starts the node
#: in ROS_HOME, so a relative policy:= would otherwise be looked for there only).
LAUNCH_DIR_ENV = "RLBAM_LAUNCH_DIR"


def policy_search_dirs(environ: dict[str, str] | None = None, cwd: str | None = None) -> list[Path]:
    """Where a relative policy path is looked for, in order: the directory roslaunch was started
    in, ``$ROS_HOME`` (default ``~/.ros``), the node's working directory."""
    env = os.environ if environ is None else environ
    dirs = [env.get(LAUNCH_DIR_ENV) or None, env.get("ROS_HOME") or str(Path.home() / ".ros"), cwd or os.getcwd()]
    out: list[Path] = []
    for d in dirs:
        if d and Path(d) not in out:
            out.append(Path(d))
    return out


def resolve_policy_path(policy: str, search_dirs: list[Path]) -> Path:
    """An absolute policy path as given; a relative one against ``search_dirs``, the first that
    has it. Raises FileNotFoundError naming every path tried and the fix."""
    path = Path(os.path.expanduser(policy))
    if path.is_absolute():
        if not path.is_file():
            raise FileNotFoundError(f"--policy: no such file: {path}")
        return path
    tried = [d / path for d in search_dirs]
    for candidate in tried:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"--policy: {policy}: no such file; tried {', '.join(map(str, tried))} "
                            f"(give an absolute path, e.g. policy:=$PWD/{policy})")
