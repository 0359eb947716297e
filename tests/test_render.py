"""Top-down scene pictures (render_scene) and the ``rlbam render`` command."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.world.render import render_scene, view_limit
from rlbam.world.scene import Person, Scene, SceneObject, write_jsonl
from rlbam.world.simulator import simulate

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

BUSY = Scene(
    persons=(
        Person(slot=1, x=0.9, y=0.3, activity="speaking", theta_deg=5.0),
        Person(slot=2, x=2.2, y=-1.1, activity="passive", theta_deg=-40.0),
        Person(slot=4, x=3.0, y=1.4, activity="idle", theta_deg=120.0, eam=61.0),
        Person(slot=6, x=4.2, y=-0.2, activity="entering", theta_deg=0.0),
    ),
    object=SceneObject(1.6, -0.4),
    gaze="person4",
    t=3.5,
)


def _text(output: str) -> str:
    """CLI output with rich's line wrapping undone."""
    return " ".join(output.split())


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    return struct.unpack(">II", data[16:24])  # IHDR width and height


def test_render_writes_a_png(tmp_path: Path) -> None:
    out = render_scene(BUSY, tmp_path / "sub" / "busy.png", title="four persons")
    assert out == tmp_path / "sub" / "busy.png"
    width, height = _png_size(out)
    assert width > 600 and height > 500
    assert out.stat().st_size > 20_000


def test_render_empty_room_and_environment_gaze(tmp_path: Path) -> None:
    out = render_scene(Scene(), str(tmp_path / "empty.png"))
    assert isinstance(out, Path)
    _png_size(out)
    assert out.stat().st_size > 5_000


def test_busier_scene_draws_more(tmp_path: Path) -> None:
    empty = render_scene(Scene(), tmp_path / "a.png").stat().st_size
    busy = render_scene(BUSY, tmp_path / "b.png").stat().st_size
    assert busy > empty


def test_view_grows_with_the_farthest_person() -> None:
    assert view_limit(Scene()) == 4.5
    near = Scene(persons=(Person(slot=1, x=2.0, y=1.0, activity="idle"),), object=SceneObject(1.0, 0.0))
    assert view_limit(near) == 4.5  # everybody well inside: the standard room
    assert view_limit(BUSY) > BUSY.persons[-1].distance
    far = Scene(persons=(Person(slot=1, x=6.5, y=2.0, activity="leaving", theta_deg=180.0),))
    assert view_limit(far) > far.persons[0].distance


def test_cli_render_scene_and_stream_frame(tmp_path: Path) -> None:
    runner = CliRunner()
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(BUSY.to_json())
    result = runner.invoke(app, ["render", str(scene_file), "--out", str(tmp_path / "scene.png")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "scene.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "target person1" in _text(result.output)

    stream = tmp_path / "stream.jsonl"
    frames = simulate("multiparty", 2.0, 1, n_persons=3)
    write_jsonl(frames, stream)
    result = runner.invoke(app, ["render", str(stream), "--frame", "45", "--out", str(tmp_path / "f45.png")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "f45.png").stat().st_size > 5_000
    assert "t = 1.50 s" in _text(result.output)

    missing = runner.invoke(app, ["render", str(stream), "--frame", "60", "--out", str(tmp_path / "x.png")])
    assert missing.exit_code == 2 and "--frame" in _text(missing.output) and "60" in _text(missing.output)
    assert not (tmp_path / "x.png").exists()


def test_cli_render_bad_scene_exits_2_naming_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"persons": [{"slot": 9, "x": 1, "y": 0, "activity": "idle"}]}')
    result = CliRunner().invoke(app, ["render", str(bad), "--out", str(tmp_path / "bad.png")])
    assert result.exit_code == 2
    assert "persons[0].slot" in _text(result.output) and "9" in _text(result.output)


@pytest.mark.parametrize("frame", [0, 10])
def test_cli_render_picks_the_requested_frame(tmp_path: Path, frame: int) -> None:
    frames = simulate("single_entry", 1.0, 2)
    stream = tmp_path / "s.jsonl"
    write_jsonl(frames, stream)
    result = CliRunner().invoke(app, ["render", str(stream), "--frame", str(frame)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / f"s-frame{frame}.png").exists()
    assert f"t = {frames[frame].t:.2f} s" in _text(result.output)
