"""One vocabulary (issue 21): rlbam run, rlbam ros and gaze.launch share the decision core's
option names and defaults (rlbam.runtime.option_table); a relative policy:= is resolved with a
clear error naming every path tried."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.runtime.option_table import SHARED_OPTIONS
from rlbam.runtime.ros.options import PARAM_DEFAULTS, build_parser, policy_search_dirs, resolve_policy_path

LAUNCH = Path(__file__).resolve().parents[1] / "launch" / "gaze.launch"


def _value(text: str, like):
    if isinstance(like, bool):
        return {"true": True, "false": False}[text]
    return type(like)(text) if isinstance(like, (int, float)) else text


def test_the_launch_file_has_every_node_option_with_the_tables_default():
    root = ET.parse(LAUNCH).getroot()
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    node = root.find("node")
    params = {p.get("name"): p.get("value") for p in node.findall("param")}
    for name, default in PARAM_DEFAULTS.items():
        assert params.get(name) == f"$(arg {name})", name
        if name == "policy":
            assert args[name] is None  # required
            continue
        assert _value(args[name], default) == default, (name, args[name], default)
    for opt in SHARED_OPTIONS:
        assert PARAM_DEFAULTS[opt.name] == opt.default


def test_run_and_ros_take_the_same_names_and_defaults():
    ros = build_parser()
    by_flag = {a.option_strings[0]: a for a in ros._actions if a.option_strings}  # argparse's public attribute
    res = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "250"})
    assert res.exit_code == 0
    for opt in SHARED_OPTIONS:
        assert opt.flag in by_flag, opt.flag
        assert opt.help in by_flag[opt.flag].help
        assert opt.flag in res.output, opt.flag
    # the former names of rlbam run still work
    for opt in SHARED_OPTIONS:
        if opt.old_run_name:
            assert opt.old_run_name in res.output


def test_a_relative_policy_is_found_where_roslaunch_started_or_in_ros_home(tmp_path):
    start, home = tmp_path / "lab", tmp_path / "ros_home"
    start.mkdir()
    home.mkdir()
    dirs = policy_search_dirs({"RLBAM_LAUNCH_DIR": str(start), "ROS_HOME": str(home)}, cwd=str(home))
    assert dirs == [start, home]
    (home / "p.npz").write_bytes(b"x")
    assert resolve_policy_path("p.npz", dirs) == home / "p.npz"
    (start / "p.npz").write_bytes(b"x")
    assert resolve_policy_path("p.npz", dirs) == start / "p.npz"  # where the user typed it wins
    with pytest.raises(FileNotFoundError) as err:
        resolve_policy_path("lab_policy.npz", dirs)
    message = str(err.value)
    assert str(start / "lab_policy.npz") in message and str(home / "lab_policy.npz") in message
    assert "policy:=$PWD/lab_policy.npz" in message
    with pytest.raises(FileNotFoundError, match="no such file: /nope/p.npz"):
        resolve_policy_path("/nope/p.npz", dirs)
