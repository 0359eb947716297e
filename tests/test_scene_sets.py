"""`rlbam scenes` (rlbam.world.scene_sets), the `group` field in every scene reader, and examples/."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.world.saliency import PAPER, ground_truth
from rlbam.world.scene import SceneError, parse_scene, parse_scene_json, read_jsonl
from rlbam.world.scene_sets import stream_order, thin
from rlbam.world.simulator import SCENARIOS, simulate
from rlbam.world.user_scenes import load_part, load_scene_file, scene_file_spec, split_indices

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
runner = CliRunner()


def _build(tmp_path, *args):
    out = tmp_path / "set.jsonl"
    result = runner.invoke(app, ["scenes", "--out", str(out), *args])
    return result, out


def test_thinning_keeps_frames_apart_and_drops_still_frames():
    frames = simulate("single_entry", 20.0, 3)
    kept = thin(frames, 1.0)
    assert len(frames) == 600 and 10 <= len(kept) <= 21
    assert all(b.t - a.t >= 1.0 - 1e-9 for a, b in zip(kept, kept[1:]))
    assert all(a.content != b.content for a, b in zip(kept, kept[1:]))
    assert thin(simulate("empty_room", 20.0, 0), 1.0) == simulate("empty_room", 20.0, 0)[:1]  # one still room
    by_target = thin(frames, 0.0, "target")
    targets = [ground_truth(s, PAPER) for s in by_target]
    assert all(a != b for a, b in zip(targets, targets[1:]))  # only where the target changes
    with pytest.raises(ValueError, match="rule"):
        thin(frames, 1.0, "sometimes")


def test_streams_round_robin_over_the_scenarios():
    assert list(stream_order(["a", "b"], [0, 1])) == [("a", 0), ("b", 0), ("a", 1), ("b", 1)]


def test_rlbam_scenes_writes_a_grouped_set_that_scenes_file_takes(tmp_path):
    result, out = _build(tmp_path, "--count", "150", "--seeds", "0-9", "--min-spacing", "0.5")
    assert result.exit_code == 0, result.output
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(lines) == 150 and all(line["group"].split("/")[0] in SCENARIOS for line in lines)
    assert {line["group"].split("/")[0] for line in lines} == set(SCENARIOS)  # every scenario
    for text in ("Persons per scene", "Deciding factor of the target", "held-out split", "groups"):
        assert text in result.output, text
    loaded = load_scene_file(out)
    assert loaded.groups == tuple(line["group"] for line in lines)
    spec = scene_file_spec(out)  # what --scenes FILE records
    train, test = split_indices(loaded.scenes, groups=loaded.groups)
    assert train and test
    side = {i: "train" for i in train} | {i: "test" for i in test}
    contents = [sc.content for sc in loaded.scenes]
    unique = [i for i, c in enumerate(contents) if contents.count(c) == 1]  # the rest go by content (one side)
    sides: dict[str, set[str]] = {}
    for i in unique:
        sides.setdefault(loaded.groups[i], set()).add(side[i])
    assert sides and all(len(v) == 1 for v in sides.values())  # each stream on one side of the split
    assert {side[i] for i in range(150) if i not in unique and contents[i] == contents[0]} == {side[0]}
    assert len(load_part(spec, "train")) + len(load_part(spec, "test")) == 150
    assert read_jsonl(out)[0] == loaded.scenes[0]  # the stream reader (rlbam run --source) takes the lines too


def test_rlbam_scenes_errors_name_the_option(tmp_path):
    result, _ = _build(tmp_path, "--scenarios", "ballroom")
    assert result.exit_code != 0 and "--scenarios" in result.output and "ballroom" in result.output
    result, _ = _build(tmp_path, "--count", "5000", "--seeds", "0", "--scenarios", "single_entry")
    assert result.exit_code != 0 and "--count" in result.output and "more --seeds" in result.output
    result, _ = _build(tmp_path, "--thin", "often")
    assert result.exit_code != 0 and "--thin" in result.output


def test_group_is_a_scene_field_checked_everywhere():
    line = '{"t": 0, "persons": [], "gaze": "environment", "group": "visit-1"}'
    assert parse_scene_json(line) == parse_scene_json('{"t": 0, "persons": [], "gaze": "environment"}')
    assert parse_scene({"persons": [], "group": 7}).persons == ()
    for bad in (True, "", " ", None, 1.5, ["a"]):
        with pytest.raises(SceneError, match="group"):
            parse_scene({"persons": [], "group": bad})


def test_the_example_scene_file_is_what_rlbam_scenes_writes(tmp_path):
    result, out = _build(tmp_path, "--count", "200", "--profile", str(EXAMPLES / "lab_profile.toml"))
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == (EXAMPLES / "lab_scenes.jsonl").read_bytes()


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_the_lab_script_goes_from_scenes_to_an_exported_policy(tmp_path):
    out = tmp_path / "lab"
    env = {**_env(), "OUT": str(out), "COUNT": "80", "EPISODES": "40"}
    done = subprocess.run(["bash", str(EXAMPLES / "lab_to_policy.sh")], env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    from rlbam.agents.policy_file import load_policy

    policy = load_policy(out / "policy.npz")
    assert policy.meta["profile"]["name"] == "lab"  # the profile it was trained with goes to the robot
    decisions = [json.loads(line) for line in (out / "decisions.jsonl").read_text().splitlines()]
    assert len(decisions) == 80  # one per scene of the set: no grouped line refused by the runtime


def test_the_sb3_example_trains_on_held_out_scenes(tmp_path):
    pytest.importorskip("stable_baselines3")
    source = (EXAMPLES / "sb3_heldout.py").read_text()
    assert 'scenes="mix"' not in source.replace('``scenes="mix"``', "")  # only named to say why not
    done = subprocess.run([sys.executable, str(EXAMPLES / "sb3_heldout.py"), "--scenes", str(EXAMPLES / "lab_scenes.jsonl"),
                           "--profile", str(EXAMPLES / "lab_profile.toml"), "--steps", "200", "--out", str(tmp_path)],
                          env=_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "held-out test part of lab_scenes.jsonl" in done.stdout
    assert (tmp_path / "sb3_policy.npz").exists()


def test_rlbam_scenes_thins_a_recording_stream_by_stream(tmp_path):
    from rlbam.world.scene import write_jsonl

    recorded = tmp_path / "ari.scenes.jsonl"  # two 30 Hz recordings back to back, as bag2jsonl writes them
    write_jsonl(simulate("multiparty", 30.0, 1) + simulate("single_entry", 30.0, 2), recorded)
    result, out = _build(tmp_path, "--from", str(recorded), "--count", "1000")
    assert result.exit_code == 0, result.output
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    groups = [line["group"] for line in lines]
    assert set(groups) == {"ari.scenes/0", "ari.scenes/1"} and groups == sorted(groups)  # one group per stream
    for g in set(groups):
        ts = [line["t"] for line in lines if line["group"] == g]
        assert all(b - a >= 1.0 - 1e-9 for a, b in zip(ts, ts[1:]))
    assert 40 <= len(lines) <= 62  # 1,800 frames thinned to about one a second
    result, _ = _build(tmp_path, "--from", str(recorded), "--seeds", "0-3")
    assert result.exit_code != 0 and "--from" in result.output
