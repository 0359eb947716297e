"""The scenario simulator (docs/design.md#the-simulator): seeded, valid, Kinect-like slots, EAM through time."""

from __future__ import annotations

import math
from collections import Counter

import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.world.saliency import PAPER, ground_truth, update_eam
from rlbam.world.scene import ACTIVITIES, MAX_PERSONS, TARGETS, Scene, read_jsonl
from rlbam.world.simulator import SCENARIOS, SENSOR_RANGE_M, sample_frames, simulate

SECONDS = 12.0


@pytest.fixture(scope="module")
def streams() -> dict[tuple[str, int], list[Scene]]:
    """A few streams of every scenario, shared by the checks below."""
    return {(name, seed): simulate(name, SECONDS, seed) for name in SCENARIOS for seed in range(4)}


def _text(output: str) -> str:
    """CLI output with rich's line wrapping undone."""
    return " ".join(output.split())


def _same_track(a: Scene, b: Scene, slot: int) -> bool:
    """Slot ``slot`` holds the same person in consecutive frames (nobody walks 0.3 m in 1/30 s)."""
    p, q = a.person(slot), b.person(slot)
    return p is not None and q is not None and math.hypot(p.x - q.x, p.y - q.y) < 0.3


def test_scenario_names_are_the_protocols() -> None:
    assert list(SCENARIOS) == [
        "empty_room", "single_entry", "passive_object", "active_engagement", "departure_reentry", "multiparty",
    ]
    assert all(isinstance(d, str) and d for d in SCENARIOS.values())


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_same_seed_same_frames(name: str) -> None:
    assert simulate(name, 4.0, 11) == simulate(name, 4.0, 11)


@pytest.mark.parametrize("name", [n for n in SCENARIOS if n != "empty_room"])
def test_different_seed_different_frames(name: str) -> None:
    assert simulate(name, 4.0, 1) != simulate(name, 4.0, 2)


def test_empty_room_has_nobody_and_gazes_at_the_environment() -> None:
    objects = set()
    for seed in range(6):
        frames = simulate("empty_room", 2.0, seed)
        assert all(not s.persons for s in frames)
        assert all(s.gaze == "environment" for s in frames)
        objects.add(frames[0].object is not None)
    assert objects == {True, False}  # sometimes an (unattended) object, sometimes none


def test_frames_are_valid_scenes(streams: dict[tuple[str, int], list[Scene]]) -> None:
    for (name, seed), frames in streams.items():
        assert len(frames) == int(SECONDS * 30), (name, seed)
        assert frames[0].gaze == "environment"
        for i, scene in enumerate(frames):
            assert scene.t == pytest.approx(i / 30)
            assert Scene.from_json(scene.to_json()) == scene, (name, seed, i)
            slots = [p.slot for p in scene.persons]
            assert len(slots) == len(set(slots)) <= MAX_PERSONS
            assert all(1 <= s <= MAX_PERSONS for s in slots)
            assert all(p.distance <= SENSOR_RANGE_M for p in scene.persons)
            assert all(-180.0 <= p.theta_deg < 180.0 for p in scene.persons)
            if scene.object is None:  # joint attention needs an object
                assert all(p.activity != "passive" for p in scene.persons), (name, seed, i)


def test_gaze_is_the_previous_frames_ground_truth(streams: dict[tuple[str, int], list[Scene]]) -> None:
    for frames in streams.values():
        for prev, cur in zip(frames, frames[1:]):
            assert cur.gaze == TARGETS[ground_truth(prev, PAPER)]


def test_eam_follows_update_eam_frame_by_frame(streams: dict[tuple[str, int], list[Scene]]) -> None:
    checked = 0
    for frames in streams.values():
        for prev, cur in zip([None, *frames], frames):
            for p in cur.persons:
                if prev is None or not _same_track(prev, cur, p.slot):
                    assert p.eam == 0.0  # a new track starts with no memory
                    continue
                q = prev.person(p.slot)
                assert q is not None
                expected = update_eam(q.eam, PAPER.gcs[q.activity], PAPER.gcs[p.activity], PAPER.eam_decay)
                assert p.eam == pytest.approx(expected, abs=1e-12)
                checked += 1
    assert checked > 10_000


def test_new_person_takes_the_lowest_free_slot(streams: dict[tuple[str, int], list[Scene]]) -> None:
    arrivals = 0
    for frames in [*streams.values(), simulate("departure_reentry", 20.0, 8), simulate("multiparty", 12.0, 2, n_persons=6)]:
        for prev, cur in zip(frames, frames[1:]):
            staying = {p.slot for p in cur.persons if _same_track(prev, cur, p.slot)}
            new = sorted(p.slot for p in cur.persons if p.slot not in staying)
            free = [s for s in range(1, MAX_PERSONS + 1) if s not in staying]
            assert new == free[: len(new)]
            arrivals += len(new)
    assert arrivals >= 20


def test_eam_after_speaking_stops_is_100_then_fades_by_0_9() -> None:
    """A person who stopped speaking a moment ago keeps its value as memory, fading."""
    for seed in range(20):
        frames = simulate("active_engagement", 15.0, seed)
        for k in range(1, len(frames) - 5):
            for p in frames[k].persons:
                q = frames[k - 1].person(p.slot)
                if q is None or q.activity != "speaking" or p.activity != "idle":
                    continue
                run = [frames[k + j].person(p.slot) for j in range(5)]
                if not all(r is not None and r.activity == "idle" for r in run):
                    continue
                assert [r.eam for r in run] == pytest.approx([100.0 * 0.9**j for j in range(5)])
                return
    pytest.fail("no speaking -> idle transition in 20 active_engagement streams")


def test_persons_move_smoothly_and_turn() -> None:
    thetas = []
    for seed in range(4):
        frames = simulate("multiparty", 10.0, seed)
        for prev, cur in zip(frames, frames[1:]):
            for p in cur.persons:
                if _same_track(prev, cur, p.slot):
                    q = prev.person(p.slot)
                    assert q is not None
                    assert math.hypot(p.x - q.x, p.y - q.y) <= 1.25 / 30  # walking ~1 m/s
                    assert abs((p.theta_deg - q.theta_deg + 180) % 360 - 180) <= 6.01  # 180 deg/s turns
                    thetas.append(abs(p.theta_deg))
    # People face the robot, turn to the side and turn away.
    assert min(thetas) < 30 and any(30 <= t < 90 for t in thetas) and max(thetas) >= 90


def test_single_entry_walks_in_from_public_with_cue_entering() -> None:
    for seed in range(5):
        frames = simulate("single_entry", 10.0, seed)
        seen = [s.persons[0] for s in frames if s.persons]
        assert all(len(s.persons) <= 1 for s in frames)
        first = seen[0]
        assert PAPER.zone(first.distance) == "public" and first.activity == "entering"
        entering = [p for p in seen if p.activity == "entering"]
        distances = [p.distance for p in entering]
        assert distances == sorted(distances, reverse=True)  # walking in, closer every frame
        after = seen[len(entering)]
        assert after.activity != "entering"
        assert PAPER.zone(after.distance) in ("social", "personal")
        assert frames[-1].persons  # stays in the room


def test_passive_object_has_joint_attention() -> None:
    for seed in range(5):
        frames = simulate("passive_object", 6.0, seed)
        assert all(s.object is not None for s in frames)
        assert any(p.activity == "passive" for s in frames for p in s.persons)
        assert any(TARGETS[ground_truth(s)] == "object" for s in frames)


def test_active_engagement_shows_the_active_cues() -> None:
    cues = Counter(p.activity for seed in range(4) for s in simulate("active_engagement", 15.0, seed) for p in s.persons)
    assert {"speaking", "gesturing", "expression", "idle"} <= set(cues)
    assert "passive" not in cues and "leaving" not in cues


def test_departure_reentry_person_leaves_is_gone_then_comes_back() -> None:
    for seed in range(5):
        frames = simulate("departure_reentry", 20.0, seed)
        counts = [len(s.persons) for s in frames]
        left = next(i for i, s in enumerate(frames) if any(p.activity == "leaving" for p in s.persons))
        gone = next(i for i in range(left, len(frames)) if counts[i] == counts[left] - 1)
        # Walked out: the last frame before disappearing shows them leaving at public distance.
        last = [p for p in frames[gone - 1].persons if p.activity == "leaving"]
        assert last and PAPER.zone(last[0].distance) == "public"
        back = next(i for i in range(gone, len(frames)) if counts[i] == counts[left])
        assert back - gone >= 15  # gone for at least half a second
        assert any(p.activity == "entering" and p.eam == 0.0 for p in frames[back].persons)


def test_multiparty_six_persons_talking_at_once() -> None:
    frames = simulate("multiparty", 15.0, 3, n_persons=6)
    assert max(len(s.persons) for s in frames) == 6
    assert max(sum(p.activity == "speaking" for p in s.persons) for s in frames) >= 2
    assert max(len(s.persons) for s in simulate("multiparty", 10.0, 3, n_persons=1)) == 1
    sizes = {max(len(s.persons) for s in simulate("multiparty", 10.0, seed)) for seed in range(12)}
    assert sizes <= set(range(2, 7)) and len(sizes) >= 3  # default: random 2..6


def test_bad_arguments_name_the_field() -> None:
    with pytest.raises(ValueError, match="scenario.*'nope'.*empty_room.*multiparty"):
        simulate("nope", 1.0, 0)
    with pytest.raises(ValueError, match="n_persons"):
        simulate("single_entry", 1.0, 0, n_persons=2)
    for bad in (0, 7, True):
        with pytest.raises(ValueError, match="n_persons"):
            simulate("multiparty", 1.0, 0, n_persons=bad)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="seconds"):
            simulate("empty_room", bad, 0)
    with pytest.raises(ValueError, match="seed"):
        simulate("empty_room", 1.0, -1)


def test_sample_frames_is_deterministic_and_varied() -> None:
    frames = sample_frames(2000, seed=0)
    assert len(frames) == 2000
    assert sample_frames(300, seed=5) == sample_frames(300, seed=5)
    assert sample_frames(300, seed=5) != sample_frames(300, seed=6)
    assert sample_frames(0, seed=1) == []
    counts = Counter(len(s.persons) for s in frames)
    assert set(counts) == set(range(0, 7))
    assert set(ACTIVITIES) == {p.activity for s in frames for p in s.persons}
    assert {PAPER.zone(p.distance) for s in frames for p in s.persons} == {"personal", "social", "public"}
    assert {s.object is not None for s in frames} == {True, False}
    assert all(s.object is not None for s in frames if any(p.activity == "passive" for p in s.persons))
    assert len({TARGETS[ground_truth(s)] for s in frames}) >= 6
    assert len({s.to_json() for s in frames}) > 1900  # frames from all over, not repeats
    assert all(Scene.from_json(s.to_json()) == s for s in frames[:200])
    with pytest.raises(ValueError, match="n"):
        sample_frames(-1, seed=0)


# ---------------------------------------------------------------------------------- CLI


def test_cli_simulate_writes_a_stream(tmp_path) -> None:
    out = tmp_path / "stream.jsonl"
    runner = CliRunner()
    result = runner.invoke(app, ["simulate", "--scenario", "multiparty", "--persons", "3", "--seconds", "2", "--seed", "4", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "60 frames" in _text(result.output) and "multiparty" in _text(result.output)
    scenes = read_jsonl(out)
    assert scenes == simulate("multiparty", 2.0, 4, n_persons=3)
    again = runner.invoke(app, ["simulate", "-s", "multiparty", "--persons", "3", "--seconds", "2", "--seed", "4", "--out", str(out)])
    assert again.exit_code == 0 and read_jsonl(out) == scenes


def test_cli_simulate_applies_perception_noise(tmp_path) -> None:
    out = tmp_path / "noisy.jsonl"
    result = CliRunner().invoke(app, ["simulate", "-s", "single_entry", "--seconds", "3", "--out", str(out), "--miss-rate", "1"])
    assert result.exit_code == 0, result.output
    scenes = read_jsonl(out)
    assert len(scenes) == 90 and all(not s.persons for s in scenes)
    assert any(s.persons for s in simulate("single_entry", 3.0, 0))


def test_cli_simulate_errors_exit_2_naming_the_field(tmp_path) -> None:
    runner = CliRunner()
    out = str(tmp_path / "x.jsonl")
    bad = runner.invoke(app, ["simulate", "--scenario", "disco", "--out", out])
    assert bad.exit_code == 2 and "disco" in _text(bad.output) and "multiparty" in _text(bad.output)
    noisy = runner.invoke(app, ["simulate", "-s", "empty_room", "--out", out, "--orientation-sigma", "-3"])
    assert noisy.exit_code == 2 and "--orientation-sigma" in _text(noisy.output) and "-3" in _text(noisy.output)
    persons = runner.invoke(app, ["simulate", "-s", "empty_room", "--out", out, "--persons", "2"])
    assert persons.exit_code == 2 and "--persons" in _text(persons.output)
    assert not (tmp_path / "x.jsonl").exists()


def test_cli_simulate_list_and_help() -> None:
    runner = CliRunner()
    listed = runner.invoke(app, ["simulate", "--list"])
    assert listed.exit_code == 0
    assert all(name in _text(listed.output) for name in SCENARIOS)
    helped = runner.invoke(app, ["simulate", "--help"])
    assert helped.exit_code == 0
    for option in ("--scenario", "--seconds", "--seed", "--out", "--persons", "--miss-rate", "--distance-sigma",
                   "--activity-confusion", "--orientation-sigma", "--list"):
        assert option in _text(helped.output)
