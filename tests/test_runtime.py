"""The 30 Hz gaze runtime: bad input never stops it, fallbacks, oversight, deadlines, numpy only."""

from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.world.observation import OBS_DIM
from rlbam.agents.policy_file import MLPPolicy
from rlbam.runtime.loop import RuntimeConfig, RunStats, run
from rlbam.runtime.sinks import JsonlSink, RunLog
from rlbam.runtime.sources import JsonlSource, ReplaySource, SimulatorSource, SkippedFrame, parse_line
from rlbam.world.scene import ACTIVITIES, TARGETS, Person, Scene, read_jsonl

runner = CliRunner()
PERIOD = 1.0 / 30.0


def random_policy(seed: int = 0) -> MLPPolicy:
    """An untrained MLP of the exported DQL's shape (131 -> 128 -> 64 -> 8), seeded weights."""
    rng = np.random.default_rng(seed)
    sizes = [OBS_DIM, 128, 64, 8]
    return MLPPolicy([rng.normal(0.0, 0.3, (a, b)) for a, b in zip(sizes, sizes[1:])],
                     [rng.normal(0.0, 0.1, b) for b in sizes[1:]], {"origin": "test: random weights"})


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("policy") / "policy.npz"
    random_policy().save(path)
    return path


class FixedQ:
    """A policy whose Q-values we choose."""

    def __init__(self, q, on_call=None):
        self.q = np.asarray(q, dtype=np.float64)
        self.on_call = on_call

    def q_values(self, obs):
        if self.on_call is not None:
            self.on_call()
        return self.q


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        assert dt >= 0
        self.sleeps.append(dt)
        self.now += dt


class ListSink:
    broken = False

    def __init__(self) -> None:
        self.decisions = []

    def write(self, decision) -> None:
        self.decisions.append(decision)


class OneFrameThenSilence:
    """A live source that delivers one frame at the first poll and then nothing, forever."""

    name = "one-frame"
    dropped = 0
    exhausted = False

    def __init__(self, scene: Scene) -> None:
        self.scene: Scene | None = scene

    def poll(self, now):
        scene, self.scene = self.scene, None
        return scene, []

    def frames(self):
        raise AssertionError("not used")

    def close(self) -> None:
        pass


def person(slot=1, x=1.0, y=0.2, activity="speaking", **kw) -> Person:
    return Person(slot=slot, x=x, y=y, activity=activity, **kw)


# ----------------------------------------------------------------------------- fuzz stream


def _good_scene(rng: np.random.Generator, t: float, n_persons: int | None = None) -> dict:
    n = int(rng.integers(0, 7)) if n_persons is None else n_persons
    slots = rng.choice(np.arange(1, 7), size=n, replace=False)
    persons = []
    for slot in slots:
        p = {"slot": int(slot), "x": round(float(rng.uniform(0.3, 5.0)), 3), "y": round(float(rng.uniform(-3, 3)), 3),
             "activity": ACTIVITIES[int(rng.integers(len(ACTIVITIES)))]}
        if rng.random() < 0.8:
            p["theta_deg"] = round(float(rng.uniform(-180, 180)), 2)
        if rng.random() < 0.5:
            p["eam"] = round(float(rng.uniform(0, 100)), 2)
        persons.append(p)
    scene = {"t": t, "persons": persons}
    if rng.random() < 0.5:
        scene["object"] = {"x": round(float(rng.uniform(0.5, 3)), 3), "y": round(float(rng.uniform(-1, 1)), 3)}
    elif rng.random() < 0.5:
        scene["object"] = None
    if rng.random() < 0.7:
        scene["gaze"] = TARGETS[int(rng.integers(len(TARGETS)))]
    return scene


def _with_person(rng, t):
    return _good_scene(rng, t, int(rng.integers(1, 7)))


def _bad_line(rng: np.random.Generator, kind: str, t: float) -> tuple[bytes, str]:
    """One bad line of the given kind, and the field the runtime must name."""
    if kind == "bytes":
        raw = bytes(rng.integers(0, 256, size=int(rng.integers(1, 120)), dtype=np.uint8))
        lead = b"\x80" if rng.random() < 0.5 else b"#"  # never blank, never a JSON object
        return lead + raw.replace(b"\n", b"?"), "scene"
    if kind == "text":
        alphabet = list("abcxyz{}[]:,\"'0123456789 .-+eE\\/\t")
        text = "".join(alphabet[i] for i in rng.integers(0, len(alphabet), size=int(rng.integers(1, 80))))
        return ("~" + text).encode(), "scene"
    if kind == "truncated":
        full = json.dumps(_good_scene(rng, t))
        return full[: int(rng.integers(1, len(full)))].encode(), "scene"
    if kind == "not_an_object":
        return json.dumps([t, "persons"] if rng.random() < 0.5 else t).encode(), "scene"
    scene = _with_person(rng, t)
    i = int(rng.integers(len(scene["persons"])))
    p = scene["persons"][i]
    if kind == "wrong_type":
        key, value = [("x", "1.0"), ("y", None), ("slot", 2.0), ("slot", True), ("activity", 5),
                      ("theta_deg", [15]), ("eam", {"v": 1})][int(rng.integers(7))]
        p[key] = value
        field = f"persons[{i}].{key}"
        if rng.random() < 0.3:  # or the scene's own fields
            scene = _good_scene(rng, t)
            key, value = [("t", "now"), ("persons", {"slot": 1}), ("object", [1, 2]), ("gaze", 3)][int(rng.integers(4))]
            scene[key] = value
            field = key
        return json.dumps(scene).encode(), field
    if kind == "nonfinite":
        key = ["x", "y", "theta_deg", "eam"][int(rng.integers(4))]
        p[key] = [math.nan, math.inf, -math.inf][int(rng.integers(3))]
        field = f"persons[{i}].{key}"
        if rng.random() < 0.3:
            scene = _good_scene(rng, t)
            scene["t"], field = math.nan, "t"
        return json.dumps(scene).encode(), field  # json writes NaN / Infinity / -Infinity
    if kind == "too_many":
        scene["persons"] = [dict(p, slot=k % 6 + 1) for k in range(int(rng.integers(7, 10)))]
        return json.dumps(scene).encode(), "persons"
    if kind == "duplicate_slot":
        if len(scene["persons"]) < 2:
            scene["persons"].append(dict(p))
            j = len(scene["persons"]) - 1
        else:
            j = int(rng.integers(1, len(scene["persons"])))
            scene["persons"][j]["slot"] = scene["persons"][int(rng.integers(j))]["slot"]
        return json.dumps(scene).encode(), f"persons[{j}].slot"
    if kind == "unknown_activity":
        p["activity"] = ["juggling", "Speaking", "", "waving"][int(rng.integers(4))]
        return json.dumps(scene).encode(), f"persons[{i}].activity"
    if kind == "missing":
        if rng.random() < 0.25:
            del scene["persons"]
            return json.dumps(scene).encode(), "persons"
        key = ["slot", "x", "y", "activity"][int(rng.integers(4))]
        del p[key]
        return json.dumps(scene).encode(), f"persons[{i}].{key}"
    if kind == "unknown_field":
        if rng.random() < 0.5:
            scene["colour"] = "red"
            return json.dumps(scene).encode(), "colour"
        p["height"] = 1.8
        return json.dumps(scene).encode(), f"persons[{i}].height"
    raise AssertionError(kind)


BAD_KINDS = ("bytes", "text", "truncated", "not_an_object", "wrong_type", "nonfinite", "too_many",
             "duplicate_slot", "unknown_activity", "missing", "unknown_field")


def fuzz_stream(n: int, seed: int):
    """n lines: about 60 % good frames, the rest garbage of every kind. Returns the bytes, the
    good frames (line, t, persons) and the bad ones (line, field, kind)."""
    rng = np.random.default_rng(seed)
    lines, good, bad = [], [], []
    for number in range(1, n + 1):
        t = round(number / 30.0, 6)
        if rng.random() < 0.6:
            scene = _good_scene(rng, t)
            lines.append(json.dumps(scene).encode())
            good.append((number, t, len(scene["persons"])))
        else:
            kind = BAD_KINDS[int(rng.integers(len(BAD_KINDS)))]
            raw, field = _bad_line(rng, kind, t)
            lines.append(raw)
            bad.append((number, field, kind))
    return b"\n".join(lines) + b"\n", good, bad


def test_fuzz_generator_knows_what_is_good_and_bad():
    data, good, bad = fuzz_stream(600, seed=11)
    lines = data.split(b"\n")[:-1]
    assert len(lines) == 600
    for number, field, kind in bad:
        item = parse_line(lines[number - 1], number)
        assert isinstance(item, SkippedFrame), (kind, lines[number - 1])
        assert item.field == field, (kind, item, lines[number - 1])
    for number, _, _ in good:
        assert isinstance(parse_line(lines[number - 1], number), Scene)
    assert {k for _, _, k in bad} == set(BAD_KINDS)


def test_fuzz_10000_frames_through_rlbam_run_lockstep(tmp_path, policy_file):
    data, good, bad = fuzz_stream(10_000, seed=2024)
    stream, sink, log = tmp_path / "fuzz.jsonl", tmp_path / "decisions.jsonl", tmp_path / "run.log.jsonl"
    stream.write_bytes(data)
    # --no-steady: every good frame straight to the policy (no coasting of persons, no hold); how
    # fast is benchmarks/runtime_latency.py's business, not a unit test's
    result = runner.invoke(app, ["run", "--policy", str(policy_file), "--source", str(stream), "--sink", str(sink),
                                 "--lockstep", "--log", str(log), "--no-steady"])
    assert result.exit_code == 0, result.output

    # a decision for every good frame, in order, and nothing else
    decisions = [json.loads(line) for line in sink.read_text().splitlines()]
    assert len(decisions) == len(good)
    assert [d["t"] for d in decisions] == [t for _, t, _ in good]
    assert [d["source"] for d in decisions] == ["policy" if n else "empty" for _, _, n in good]
    for d in decisions:
        assert d["target"] in TARGETS and TARGETS[d["action"]] == d["target"] and len(d["look_at"]) == 3
        if d["source"] == "empty":
            assert d["target"] == "environment" and d["confidence"] is None and not d["oversight"]
        else:
            assert 0.0 <= d["confidence"] <= 1.0 and d["margin"] >= 0.0

    # every bad frame named in the log with its line number and field, and counted
    events = [json.loads(line) for line in log.read_text().splitlines()]
    skipped = [e for e in events if e["event"] == "skipped"]
    assert [(e["line"], e["field"]) for e in skipped] == [(n, f) for n, f, _ in bad]
    assert all(e["reason"] and isinstance(e["value"], str) for e in skipped)
    assert sum(e["event"] == "decision" for e in events) == len(good)
    stats = events[-1]
    assert stats["event"] == "stats"
    assert stats["skipped_frames"] == len(bad) and stats["frames"] == len(good) and stats["ticks"] == len(good)
    assert stats["decisions"] == {"policy": sum(1 for *_, n in good if n), "hold": 0,
                                  "empty": sum(1 for *_, n in good if not n), "stale": 0}
    assert "frames skipped (bad)" in result.output and str(len(bad)) in result.output
    print(f"\nfuzz: {len(good) + len(bad)} lines, {len(good)} good -> {len(decisions)} decisions, "
          f"{len(bad)} bad -> {len(skipped)} logged; by kind: "
          + ", ".join(f"{k} {sum(1 for *_, kk in bad if kk == k)}" for k in BAD_KINDS))


# ------------------------------------------------------------------------------- fallbacks


def test_stale_perception_falls_back_to_a_moving_scan():
    clock = FakeClock()
    sink = ListSink()
    cfg = RuntimeConfig(stale_after_s=0.5, max_ticks=60, scan_period_s=6.0, scan_amplitude_deg=30.0)
    frame = Scene(persons=(person(2, 1.0, 0.3),), t=7.0)
    stats = run(FixedQ([0, 5, 0, 0, 0, 0, 0, 0]), OneFrameThenSilence(frame), sink, cfg, clock=clock, sleep=clock.sleep)
    sources = [d.source for d in sink.decisions]
    # the frame is fresh for 0.5 s (ticks 0..15 at 30 Hz), then stale from tick 16 on
    assert sources == ["policy"] * 16 + ["stale"] * 44
    assert stats.decisions == {"policy": 16, "hold": 0, "empty": 0, "stale": 44} and stats.ticks == 60
    assert all(d.target == "person2" for d in sink.decisions[:16])
    stale = sink.decisions[16:]
    assert all(d.target == "environment" and d.action == 7 and d.confidence is None and not d.oversight for d in stale)
    ys = [d.look_at[1] for d in stale]
    assert all(a != b for a, b in zip(ys, ys[1:])) and max(ys) > 1.4  # it sweeps (30 deg at 3 m: y = 1.5 m)
    azimuths = [math.degrees(math.atan2(d.look_at[1], d.look_at[0])) for d in stale]
    for k, az in enumerate(azimuths, start=16):
        assert az == pytest.approx(30.0 * math.sin(2 * math.pi * k * PERIOD / 6.0), abs=1e-2)
    # stale decisions carry the last frame's time plus the time since it arrived
    assert [d.t for d in stale] == pytest.approx([7.0 + k * PERIOD for k in range(16, 60)])


def test_no_perception_at_all_is_stale_from_the_first_tick():
    clock = FakeClock()
    sink = ListSink()

    class Silent(OneFrameThenSilence):
        def __init__(self):
            self.scene = None

    stats = run(FixedQ(np.zeros(8)), Silent(), sink, RuntimeConfig(max_ticks=5), clock=clock, sleep=clock.sleep)
    assert stats.decisions["stale"] == 5 and [d.t for d in sink.decisions] == pytest.approx([k * PERIOD for k in range(5)])


def test_empty_scene_falls_back_to_scanning_and_the_policy_is_not_asked():
    def fail():
        raise AssertionError("the policy must not be asked about an empty room")

    frames = [Scene(t=k * PERIOD, object=None) for k in range(10)]
    sink = ListSink()
    stats = run(FixedQ(np.zeros(8), on_call=fail), ReplaySource(frames), sink, RuntimeConfig(lockstep=True))
    assert stats.decisions == {"policy": 0, "hold": 0, "empty": 10, "stale": 0}
    assert all(d.target == "environment" and d.source == "empty" and d.confidence is None for d in sink.decisions)
    assert len({d.look_at for d in sink.decisions}) == 10  # the scan moves with the frame time
    assert not stats.latencies_s  # no policy decision, no latency sample


@pytest.mark.parametrize(
    ("q", "min_confidence", "min_margin", "flagged"),
    [
        ([2, 0, -20, -20, -20, -20, -20, -20], 0.60, 1.5, False),  # confidence 0.88, margin 2
        ([2, 0, 0, 0, 0, 0, 0, 0], 0.60, 1.5, True),  # confidence 0.51 < 0.60, margin 2
        ([2, 0, 0, 0, 0, 0, 0, 0], 0.50, 1.5, False),  # the same with a lower threshold
        ([1.4, 0, -20, -20, -20, -20, -20, -20], 0.60, 1.5, True),  # confidence 0.80, margin 1.4 < 1.5
        ([1.4, 0, -20, -20, -20, -20, -20, -20], 0.60, 1.0, False),  # margin 1.4 >= 1.0
    ],
)
def test_oversight_flag_follows_the_thresholds(q, min_confidence, min_margin, flagged):
    sink = ListSink()
    scene = Scene(persons=(person(1),), t=0.0)
    stats = run(FixedQ(q), ReplaySource([scene]), sink,
                RuntimeConfig(lockstep=True, min_confidence=min_confidence, min_margin=min_margin))
    (d,) = sink.decisions
    p = np.exp(np.array(q) - max(q))
    assert d.confidence == pytest.approx(p[0] / p.sum()) and d.margin == pytest.approx(sorted(q)[-1] - sorted(q)[-2])
    assert d.oversight is flagged and stats.oversight_flags == int(flagged)


def test_oversight_options_reach_the_cli(tmp_path):
    q = np.array([2, 0, -20, -20, -20, -20, -20, -20], dtype=np.float32)  # confidence 0.88, margin 2
    path = tmp_path / "fixed.npz"
    MLPPolicy([np.zeros((OBS_DIM, 8))], [q]).save(path)
    stream = tmp_path / "s.jsonl"
    stream.write_text(Scene(persons=(person(1),)).to_json() + "\n")
    flags = []
    for margin in ("1.5", "2.5"):
        result = runner.invoke(app, ["run", "--policy", str(path), "--source", str(stream), "--lockstep",
                                     "--sink", str(tmp_path / "d.jsonl"), "--min-margin", margin])
        assert result.exit_code == 0, result.output
        flags.append(json.loads((tmp_path / "d.jsonl").read_text())["oversight"])
    assert flags == [False, True]


# ------------------------------------------------------------------------------- deadlines


def _busy_frames(n: int) -> list[Scene]:
    return [Scene(persons=(person(1), person(3, 2.0, -0.5, "gesturing")), t=k * PERIOD) for k in range(n)]


def test_fixed_rate_on_time_sleeps_to_each_deadline():
    clock = FakeClock()
    log = io.StringIO()
    sink = ListSink()
    stats = run(FixedQ([0, 0, 5, 0, 0, 0, 0, 0]), ReplaySource(_busy_frames(30)), sink, RuntimeConfig(),
                RunLog(log), clock=clock, sleep=clock.sleep)
    ticks = [e for e in map(json.loads, log.getvalue().splitlines()) if e["event"] == "decision"]
    assert stats.ticks == 30 and stats.frames == 30 and stats.deadline_misses == 0 and stats.dropped_frames == 0
    assert [e["clock_s"] for e in ticks] == pytest.approx([k * PERIOD for k in range(30)], abs=1e-6)
    assert [d.t for d in sink.decisions] == pytest.approx([k * PERIOD for k in range(30)])
    assert stats.jitter_ms["p99"] == pytest.approx(0.0, abs=1e-6)
    assert stats.latency_ms["p50"] is not None and stats.latency_ms["max"] >= stats.latency_ms["p99"] >= stats.latency_ms["p50"]


def test_the_log_gives_each_tick_the_ea_truth_of_the_scene_it_decided_on_and_none_when_stale():
    """``rlbam validate --trials`` scores an ``rlbam run --log`` as it scores a bag's decisions
    (bag2jsonl): each decision event's truth is the EA target of the perceived scene the tick decided
    on, and null while perception has stopped (the stale ticks: no truth to score against)."""
    from rlbam.world.saliency import PAPER, ground_truth

    alone = [Scene(persons=(person(1, activity="idle"),), t=k * PERIOD) for k in range(15)]
    later = [Scene(persons=(person(1, 3.0, activity="idle"), person(3, 1.2, -0.5, "speaking")), t=1.5 + k * PERIOD)
             for k in range(15)]  # a second without frames between the two: stale ticks
    truths = {TARGETS[ground_truth(s, PAPER)] for s in (alone[0], later[0])}
    assert len(truths) == 2  # the two scenes have different EA targets
    clock, log = FakeClock(), io.StringIO()
    run(FixedQ([0, 0, 5, 0, 0, 0, 0, 0]), ReplaySource(alone + later), ListSink(), RuntimeConfig(), RunLog(log),
        clock=clock, sleep=clock.sleep)
    ticks = [e for e in map(json.loads, log.getvalue().splitlines()) if e["event"] == "decision"]
    stale = [e for e in ticks if e["source"] == "stale"]
    assert stale and all(e["truth"] is None for e in stale)
    live = [e for e in ticks if e["source"] != "stale"]
    assert all(e["truth"] == TARGETS[ground_truth(alone[0], PAPER)] for e in live if e["t"] < 1.0)
    assert all(e["truth"] == TARGETS[ground_truth(later[0], PAPER)] for e in live if e["t"] >= 1.5)
    assert {e["truth"] for e in live} == truths


def test_slow_decisions_count_deadline_misses_without_a_catch_up_burst():
    clock = FakeClock()
    log = io.StringIO()

    def slow():
        clock.now += 0.050  # 50 ms > the 33 ms budget

    stats = run(FixedQ([0, 5, 0, 0, 0, 0, 0, 0], on_call=slow), ReplaySource(_busy_frames(300)), ListSink(),
                RuntimeConfig(max_ticks=10), RunLog(log), clock=clock, sleep=clock.sleep)
    assert stats.ticks == 10 and stats.deadline_misses == 10 and stats.slots_skipped == 10
    times = [e["clock_s"] for e in map(json.loads, log.getvalue().splitlines()) if e["event"] == "decision"]
    # every tick overran, so every other slot is given up: ticks stay on the 30 Hz grid, 2 slots apart
    assert times == pytest.approx([2 * k * PERIOD for k in range(10)], abs=1e-6)
    assert stats.jitter_ms["max"] == pytest.approx(0.0, abs=1e-6)
    assert stats.dropped_frames > 0  # frames that came while the loop was busy were superseded


def test_one_slow_decision_is_one_miss_then_the_loop_is_back_on_schedule():
    clock = FakeClock()
    calls = []

    def once_slow():
        calls.append(1)
        if len(calls) == 3:
            clock.now += 0.090

    sink = ListSink()
    stats = run(FixedQ([0, 5, 0, 0, 0, 0, 0, 0], on_call=once_slow), ReplaySource(_busy_frames(300)), sink,
                RuntimeConfig(max_ticks=8), clock=clock, sleep=clock.sleep)
    assert stats.deadline_misses == 1 and stats.slots_skipped == 2
    # ticks 0, 1, 2 then (2 slots given up) 5, 6, 7, ...: one tick per slot, never two at once
    assert [round(d.t / PERIOD) for d in sink.decisions] == [0, 1, 2, 5, 6, 7, 8, 9]


def test_lockstep_never_sleeps():
    def no_sleep(dt):
        raise AssertionError("lockstep must not sleep")

    sink = ListSink()
    stats = run(FixedQ([0, 5, 0, 0, 0, 0, 0, 0]), ReplaySource(_busy_frames(50)), sink,
                RuntimeConfig(lockstep=True), sleep=no_sleep)
    assert stats.ticks == 50 and stats.deadline_misses == 0 and not stats.jitters_s


def test_run_stats_summary_is_json():
    stats = RunStats()
    stats.latencies_s.extend([0.001, 0.002, 0.003])
    out = json.loads(json.dumps(stats.to_dict()))
    assert out["latency_ms"]["p50"] == pytest.approx(2.0) and out["latency_ms"]["max"] == pytest.approx(3.0)
    assert out["jitter_ms"] == {"p50": None, "p99": None, "max": None}


# --------------------------------------------------------------------------------- sources


def test_simulator_source_is_what_rlbam_simulate_writes(tmp_path):
    out = tmp_path / "sim.jsonl"
    args = ["--seconds", "2", "--seed", "5", "--miss-rate", "0.2", "--orientation-sigma", "10"]
    assert runner.invoke(app, ["simulate", "-s", "multiparty", "--persons", "4", "--out", str(out), *args]).exit_code == 0
    from rlbam.world.perception import PerceptionNoise

    source = SimulatorSource("multiparty", 2, 5, PerceptionNoise(miss_rate=0.2, orientation_sigma_deg=10), n_persons=4)
    assert [s.to_json() for s in source.frames()] == [s.to_json() for s in read_jsonl(out)]


def test_simulator_source_replays_at_30_hz():
    source = SimulatorSource("single_entry", 1.0, 3)
    got = [source.poll(k * PERIOD)[0] for k in range(30)]
    assert [s.t for s in got] == pytest.approx([k * PERIOD for k in range(30)])
    assert source.exhausted and source.dropped == 0
    late = SimulatorSource("single_entry", 1.0, 3)
    first, _ = late.poll(0.0)
    newest, _ = late.poll(0.5)  # a slow consumer gets the newest frame, the rest are dropped
    assert first.t == 0.0 and newest.t == pytest.approx(0.5) and late.dropped == 14


def test_jsonl_file_replays_by_timestamp_and_reports_bad_lines(tmp_path):
    path = tmp_path / "s.jsonl"
    lines = [Scene(t=10.0).to_json(), "{oops", "", Scene(t=10.1).to_json(), Scene(t=10.2).to_json()]
    path.write_text("\n".join(lines) + "\n")
    with JsonlSource(path) as source:
        assert not source.live
        scene, skipped = source.poll(0.0)  # the first frame, and the bad line read after it
        assert scene.t == 10.0 and skipped == [parse_line("{oops", 2)]
        assert skipped[0].field == "scene" and skipped[0].value == "'{oops'" and "JSON" in skipped[0].reason
        assert source.poll(0.05) == (None, [])  # 10.1 is due at 0.1 s
        scene, skipped = source.poll(0.25)
        assert scene.t == 10.2 and skipped == [] and source.dropped == 1 and source.exhausted


def test_jsonl_live_pipe_hands_over_the_newest_frame():
    r, w = os.pipe()
    with os.fdopen(r, "rb") as reader, JsonlSource(reader) as source:
        assert source.live
        os.write(w, (Scene(t=1.0).to_json() + "\n" + "[1, 2]\n" + Scene(t=2.0).to_json() + "\n").encode())
        deadline = time.monotonic() + 5
        scene, skipped = None, []
        while (scene is None or scene.t < 2.0) and time.monotonic() < deadline:
            got, more = source.poll(time.monotonic())
            scene, skipped = got or scene, skipped + more
            time.sleep(0.01)
        assert scene.t == 2.0 and [(s.line, s.field) for s in skipped] == [(2, "scene")]
        assert not source.exhausted
        os.write(w, b"\xff\xfe\n")
        os.close(w)
        assert source.wait_until_exhausted(5)
        scene, skipped = source.poll(time.monotonic())
        assert scene is None and [(s.line, s.field) for s in skipped] == [(4, "scene")] and "UTF-8" in skipped[0].reason
        assert source.exhausted


def test_jsonl_sink_writes_strict_json_one_flushed_line_per_decision():
    buffer = io.StringIO()
    sink = JsonlSink(buffer)
    scene = Scene(persons=(person(1),))
    from rlbam.runtime.decision import GazeDecider

    decider = GazeDecider(FixedQ([math.nan, 0, 0, 0, 0, 0, 0, 0]))
    sink.write(decider.decide(scene))
    sink.write(decider.fallback(1.0, "stale", 10.0))
    first, second = (json.loads(line) for line in buffer.getvalue().splitlines())
    from rlbam.runtime.decision import DECISION_FIELDS

    assert tuple(first) == DECISION_FIELDS  # the decision record's schema, shared with the ROS node
    assert first["confidence"] is None or math.isfinite(first["confidence"])  # NaN is written as null
    assert second["source"] == "stale" and second["target"] == "environment"


# ------------------------------------------------------------------------------------- CLI


def _run_cli(*args: str, stdin: bytes | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlbam.cli", "run", *args], input=stdin, capture_output=True, timeout=timeout)


def test_stdin_source_in_lockstep(policy_file):
    data, good, bad = fuzz_stream(300, seed=7)
    proc = _run_cli("--policy", str(policy_file), "--source", "-", "--lockstep", stdin=data)
    assert proc.returncode == 0, proc.stderr.decode()
    decisions = [json.loads(line) for line in proc.stdout.decode().splitlines()]
    assert [d["t"] for d in decisions] == [t for _, t, _ in good]
    assert "frames skipped (bad)" in proc.stderr.decode() and f"skipped line {bad[0][0]}: {bad[0][1]}" in proc.stderr.decode()


def test_stdin_live_source_goes_stale_when_the_sender_pauses(policy_file, tmp_path):
    log = tmp_path / "live.log.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "rlbam.cli", "run", "--policy", str(policy_file), "--source", "-",
                             "--stale-after", "0.2", "--log", str(log)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    busy = Scene(persons=(person(1), person(2, 2.0, 1.0, "idle")), t=0.0)
    try:
        first = proc.stdout.readline()  # the loop runs: it scans, nothing received yet
        time.sleep(0.3)
        proc.stdin.write((busy.to_json() + "\n").encode())
        proc.stdin.flush()
        time.sleep(1.0)  # the sender pauses: 0.2 s fresh, then stale
        proc.stdin.write(b"not json\n" + (Scene(persons=busy.persons, t=1.0).to_json() + "\n").encode())
        proc.stdin.flush()
        out, err = proc.communicate(timeout=30)  # closes stdin: the end of the stream, the run ends
    finally:
        proc.kill()
    assert proc.returncode == 0, err.decode()
    sources = [json.loads(line)["source"] for line in (first + out).decode().splitlines()]
    # stale until the frame came, then the policy, stale again during the pause, then the policy
    runs = [s for i, s in enumerate(sources) if i == 0 or s != sources[i - 1]]
    assert runs[:4] == ["stale", "policy", "stale", "policy"] and len(runs) <= 5, runs
    assert sources.count("stale") >= 10
    events = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(e["line"], e["field"]) for e in events if e["event"] == "skipped"] == [(2, "scene")]


def test_run_option_errors_name_the_option_and_value(tmp_path, policy_file):
    stream = tmp_path / "s.jsonl"
    stream.write_text(Scene().to_json() + "\n")
    not_a_policy = tmp_path / "policy.npz"
    not_a_policy.write_text("hello")
    base = ["run", "--policy", str(policy_file), "--source", str(stream)]
    cases = [
        (base + ["--rate", "0"], ["--rate", "0"]),
        (base + ["--stale-after", "-1"], ["--stale-s", "-1"]),  # the former name, reported by the current one
        (base + ["--stale-s", "-1"], ["--stale-s", "-1"]),
        (base + ["--min-confidence", "1.5"], ["--min-confidence", "1.5"]),
        (base + ["--min-margin", "-2"], ["--min-margin", "-2"]),
        (base + ["--miss-rate", "0.1"], ["--miss-rate", "sim:"]),
        (["run", "--policy", str(policy_file), "--source", "sim:disco"], ["--source", "disco"]),
        (["run", "--policy", str(policy_file), "--source", "sim:empty_room", "--miss-rate", "3"], ["--miss-rate", "3"]),
        (["run", "--policy", str(policy_file), "--source", "sim:empty_room", "--persons", "2"], ["--persons", "2"]),
        (["run", "--policy", str(policy_file), "--source", str(tmp_path / "nope.jsonl")], ["--source", "nope.jsonl"]),
        (["run", "--policy", str(not_a_policy), "--source", str(stream)], ["--policy", "policy.npz"]),
    ]
    for args, words in cases:
        result = runner.invoke(app, args)
        text = " ".join(result.output.split())
        assert result.exit_code == 2, (args, result.output)
        assert all(w in text for w in words), (args, result.output)


def test_run_a_simulated_scenario_at_30_hz(policy_file, tmp_path):
    sink, log = tmp_path / "d.jsonl", tmp_path / "log.jsonl"
    result = runner.invoke(app, ["run", "--policy", str(policy_file), "--source", "sim:departure_reentry",
                                 "--seconds", "0.5", "--seed", "2", "--miss-rate", "0.1", "--sink", str(sink),
                                 "--log", str(log)])
    assert result.exit_code == 0, result.output
    decisions = [json.loads(line) for line in sink.read_text().splitlines()]
    stats = json.loads(log.read_text().splitlines()[-1])
    # 0.5 s at 30 Hz: 15 slots, each a decision unless given up after a deadline miss (a loaded machine)
    assert len(decisions) == stats["ticks"] and 15 <= stats["ticks"] + stats["slots_skipped"] <= 16, stats
    assert "deadline misses" in result.output and "loop jitter" in result.output


# ---------------------------------------------------------------------------- numpy only


def test_runtime_imports_numpy_only(tmp_path):
    code = textwrap.dedent(
        """
        import importlib.abc, sys

        BLOCKED = {"torch", "gymnasium", "mo_gymnasium", "scipy", "matplotlib", "typer", "rich", "click",
                   "stable_baselines3", "onnxruntime", "statsmodels"}

        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCKED:
                    raise ImportError(f"{name} is not installed on the robot")
                return None

        sys.meta_path.insert(0, Block())
        import io
        import numpy as np
        import rlbam.runtime.loop, rlbam.runtime.sources, rlbam.runtime.sinks, rlbam.runtime.decision
        from rlbam.world.observation import OBS_DIM
        from rlbam.agents.policy_file import MLPPolicy
        from rlbam.runtime.loop import RuntimeConfig, run
        from rlbam.runtime.sinks import JsonlSink
        from rlbam.runtime.sources import SimulatorSource

        rng = np.random.default_rng(0)
        policy = MLPPolicy([rng.normal(size=(OBS_DIM, 8))], [np.zeros(8)])
        policy.save(sys.argv[1])
        stats = run(MLPPolicy.load(sys.argv[1]), SimulatorSource("multiparty", 1.0, 0), JsonlSink(io.StringIO()),
                    RuntimeConfig(lockstep=True))
        assert stats.ticks == 30, stats
        loaded = sorted(BLOCKED & {m.split(".")[0] for m in sys.modules})
        assert not loaded, loaded
        print("numpy only")
        """
    )
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "p.npz")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "numpy only"
