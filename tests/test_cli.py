"""The command line: every command explains itself, saliency ranks a scene, errors name fields."""

import json

import pytest
from typer.main import get_command
from typer.testing import CliRunner

from rlbam.cli import app

runner = CliRunner()
SCENE = {
    "t": 0.0,
    "persons": [
        {"slot": 1, "x": 2.0, "y": 0.5, "theta_deg": 10, "activity": "idle"},
        {"slot": 3, "x": 1.0, "y": -0.2, "theta_deg": 5, "activity": "speaking", "eam": 0.0},
    ],
    "object": None,
    "gaze": "environment",
}


@pytest.mark.parametrize("command", sorted(get_command(app).commands))
def test_every_command_has_help(command):
    result = runner.invoke(app, [command, "--help"])
    assert result.exit_code == 0 and "Usage" in result.output
    assert len(get_command(app).commands[command].help or "") > 20


def test_saliency_ranks_targets_with_each_term(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(SCENE))
    result = runner.invoke(app, ["saliency", str(path)])
    assert result.exit_code == 0, result.output
    assert result.output.index("person3") < result.output.index("person1") < result.output.index("environment")
    assert "1130" in result.output  # 100 speaking + 1000 personal + 30 facing
    out = runner.invoke(app, ["saliency", str(path), "--json"])
    data = json.loads(out.output)
    assert data["target"] == "person3"
    assert [r["target"] for r in data["ranking"]] == ["person3", "person1", "environment"]
    top = data["ranking"][0]
    assert {k: top[k] for k in ("F", "P", "O", "EAM", "ea")} == {"F": 100, "P": 1000, "O": 30, "EAM": 0, "ea": 1130}


def test_saliency_refuses_a_malformed_scene_naming_the_field(tmp_path):
    bad = json.loads(json.dumps(SCENE))
    bad["persons"][1]["activity"] = "juggling"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    result = runner.invoke(app, ["saliency", str(path)])
    assert result.exit_code == 2
    assert "persons[1].activity" in result.output and "juggling" in result.output
