"""Hostile input, failing outputs, damaged files: nothing crashes, nothing is silently wrong.

A fast, hypothesis-driven slice of benchmarks/fuzz.py (which runs the whole attack).
"""

from __future__ import annotations

import io
import json
import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from rlbam.files import jsonio
from rlbam.files.atomic_io import atomic_write_text, write_json
from rlbam.cli import app
from rlbam.files.npz_file import NpzFileError
from rlbam.world.observation import OBS_DIM
from rlbam.agents.policy_file import MLPPolicy
from rlbam.runtime.decision import GazeDecider
from rlbam.runtime.loop import RuntimeConfig, run
from rlbam.runtime.sinks import JsonlSink, RunLog
from rlbam.runtime.sources import JsonlSource, SkippedFrame
from rlbam.world.scene import Scene, SceneError, load_scene, parse_scene
from rlbam.study.lock import StudyInterrupted, StudyLockedError, remove_stale_parts, signals_interrupt, study_lock
from rlbam.files.run_store import RunSpec, RunStore
from rlbam.validation import TrialsFileError, load_trials_jsonl

runner = CliRunner()
SCENE = {"t": 1.0, "persons": [{"slot": 1, "x": 1.2, "y": 0.3, "activity": "speaking"},
                               {"slot": 2, "x": 2.0, "y": -0.5, "theta_deg": 30.0, "activity": "gesturing", "eam": 10.0}],
         "object": {"x": 1.0, "y": 0.5}, "gaze": "environment"}
HYPO = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def policy(seed: int = 0) -> MLPPolicy:
    g = np.random.default_rng(seed)
    sizes = (OBS_DIM, 128, 64, 8)
    return MLPPolicy([g.normal(0, 0.2, (a, b)) for a, b in zip(sizes, sizes[1:])], [g.normal(0, 0.1, b) for b in sizes[1:]])


def strict(raw: bytes) -> bool:
    """An independent oracle: UTF-8, no repeated key, no NaN/infinity, numbers of sane size."""
    flags = []

    def pairs(p):
        if len({k for k, _ in p}) != len(p):
            flags.append("dup")
        return dict(p)

    def number(s):
        if len(s) > jsonio.MAX_NUMBER_CHARS or math.isinf(float(s)):
            flags.append(s)
        return 0

    try:
        json.loads(raw.decode("utf-8"), object_pairs_hook=pairs, parse_constant=flags.append,
                   parse_float=number, parse_int=number)
    except (ValueError, RecursionError):
        return False
    return not flags


# --------------------------------------------------------------------------- the strict reader

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**18, 10**18) | st.floats(allow_nan=False, allow_infinity=False) | st.text(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4),
    max_leaves=20,
)


@HYPO
@given(json_values)
def test_what_the_writer_writes_the_reader_reads_back_unchanged(value):
    assert jsonio.loads(jsonio.dumps(value)) == value


@HYPO
@given(st.binary(max_size=200))
def test_the_reader_refuses_garbage_with_its_own_error_only(raw):
    try:
        jsonio.loads(raw, source="f.json")
    except jsonio.JsonError as exc:
        assert str(exc).startswith("f.json: ")


@pytest.mark.parametrize(("text", "field", "reason"), [
    ('{"slot":2,"x":NaN,"x":1,"slot":3}', "x", "duplicate key"),
    ('{"persons":[{"x":NaN}]}', "persons[0].x", "NaN is not JSON"),
    ('{"a":[1e400]}', "a[0]", "out of the float range"),
    ('{"a":1' + "0" * 400 + "}", "a", "longer than"),
    ('{"a":"\\ud800"}', "a", "surrogate"),
    ("[" * 100_000 + "]" * 100_000, "document", "nested deeper"),
    ('{"a":' * 70 + "1" + "}" * 70, "document", "nested deeper"),
])
def test_the_reader_names_the_field_it_refuses(text, field, reason):
    with pytest.raises(jsonio.JsonError) as caught:
        jsonio.loads(text, source="in.json", line=3)
    assert caught.value.field == field and reason in str(caught.value)
    assert str(caught.value).startswith(f"in.json: line 3: {field}: ")


def test_the_writer_never_writes_nan(tmp_path):
    with pytest.raises(ValueError, match=r"metrics\.q\[1\]: a NaN"):
        write_json(tmp_path / "x.json", {"metrics": {"q": [1.0, math.nan]}})
    assert not (tmp_path / "x.json").exists()
    write_json(tmp_path / "y.json", {"q": [math.inf, 1.0]}, nonfinite="null")
    assert jsonio.load(tmp_path / "y.json") == {"q": [None, 1.0]}


@HYPO
@given(st.lists(st.binary(max_size=40).map(lambda b: b.replace(b"\n", b"")), max_size=30), st.integers(8, 64))
def test_lines_split_on_newline_only_and_long_ones_are_read_past(lines, cap):
    data = b"\n".join(lines) + b"\n" if lines else b""
    got = list(jsonio.read_lines(io.BufferedReader(io.BytesIO(data), buffer_size=16), cap))
    assert len(got) == len(lines)
    for line, item in zip(lines, got):
        if len(line) > cap:
            assert isinstance(item, jsonio.OverlongLine) and item.length >= len(line)
        else:
            assert item == line + b"\n"


def test_u2028_nel_and_fs_are_text_not_line_breaks():
    data = '{"a":"x\u2028y"}\n{"a":"\u0085"}\n{"a":"\\u001c"}\r\n'.encode()
    assert len(jsonio.split_lines(data)) == 3 == len(list(jsonio.read_lines(io.BytesIO(data))))


# --------------------------------------------------------------------------- scenes


def mutations():
    raw = json.dumps(SCENE).encode()
    at = st.integers(0, len(raw))
    return st.one_of(
        st.tuples(at, st.binary(min_size=1, max_size=4)).map(lambda p: raw[:p[0]] + p[1] + raw[p[0]:]),
        at.map(lambda i: raw[:i]),
        st.tuples(at, st.integers(1, 6)).map(lambda p: raw[:p[0]] + raw[p[0] + p[1]:]),
        st.sampled_from(["1" + "0" * 400, "1e999", "NaN", "-Infinity", "1.5"]).map(
            lambda n: raw.replace(b'"x": 1.2', b'"x": ' + n.encode())),
        st.sampled_from(["x", "y", "slot", "activity"]).map(
            lambda k: raw.replace(b'"activity": "speaking"', b'"activity": "speaking", "' + k.encode() + b'": 3')),
    )


@HYPO
@given(mutations())
def test_the_scene_loader_accepts_valid_scenes_only_and_names_the_file(tmp_path, raw):
    path = tmp_path / "scene.json"
    path.write_bytes(raw)
    valid = strict(raw)
    if valid:
        try:
            parse_scene(json.loads(raw))
        except SceneError:
            valid = False
    try:
        scene = load_scene(path)
    except SceneError as exc:
        assert not valid, f"a valid scene refused: {exc}"
        assert str(exc).startswith(f"{path}: ")
    else:
        assert valid, f"accepted {raw!r}"
        assert isinstance(scene, Scene)


def test_the_issues_scenes_are_refused_cleanly(tmp_path):
    big = tmp_path / "big.json"
    big.write_text('{"persons":[{"slot":1,"x":1' + "0" * 400 + ',"y":0,"activity":"speaking"}]}')
    result = runner.invoke(app, ["saliency", str(big), "--json"])
    assert result.exit_code == 2 and result.output.startswith(f"error: {big}: persons[0].x: number longer")
    person3 = tmp_path / "p3.json"
    person3.write_text('{"persons":[{"slot":2,"x":NaN,"x":1,"y":0,"activity":"speaking","slot":3}]}')
    with pytest.raises(SceneError, match="duplicate key"):
        load_scene(person3)
    latin = tmp_path / "latin.json"
    latin.write_bytes(b'{"persons":[],"gaze":"\xe9"}')
    with pytest.raises(SceneError, match=f"^{latin}: encoding: not UTF-8"):
        load_scene(latin)
    markup = tmp_path / "markup.json"
    markup.write_text('{"persons":[{"slot":1,"x":1,"y":0,"activity":"[/bold]"}]}')
    result = runner.invoke(app, ["saliency", str(markup)])
    assert result.exit_code == 2 and "[/bold]" in result.output and result.exception.__class__ is SystemExit


# --------------------------------------------------------------------------- the runtime


def test_a_stream_with_long_lines_and_a_cut_last_line_counts_every_frame():
    good = json.dumps(SCENE).encode()
    lines = [good, b"x" * 5000, good, b"", b"{", good + b"\xff", good]
    source = JsonlSource(io.BytesIO(b"\n".join(lines) + b'\n{"persons": ['), max_line_bytes=1000)
    items = list(source.frames())
    assert [type(i).__name__ for i in items] == ["Scene", "SkippedFrame", "Scene", "SkippedFrame", "SkippedFrame",
                                                 "Scene", "SkippedFrame"]
    assert [i.line for i in items if isinstance(i, SkippedFrame)] == [2, 5, 6, 8]
    assert "longer than 1000 bytes" in items[1].reason


def test_a_full_disk_under_the_sink_and_the_log_loses_lines_not_the_robot(tmp_path):
    warned = []
    frames = [Scene.from_dict({**SCENE, "t": i / 30}) for i in range(20)]
    source = JsonlSource(io.BytesIO("".join(s.to_json() + "\n" for s in frames).encode()))
    with JsonlSink("/dev/full", warn=warned.append) as sink, RunLog("/dev/full", warn=warned.append) as log:
        stats = run(policy(), source, sink, RuntimeConfig(lockstep=True), log)
    assert stats.ticks == 20 and stats.sink_lost == 20 and stats.log_lost >= 22
    assert "No space left" in stats.sink_error and len(warned) == 2  # once per output
    assert os.stat("/dev/full").st_mode & 0o170000 == 0o020000  # still the device


def test_a_log_whose_reader_went_away_does_not_stop_the_decisions():
    r, w = os.pipe()
    os.close(r)
    handle = os.fdopen(w, "w")
    frames = [Scene.from_dict({**SCENE, "t": i / 30}) for i in range(5)]
    out = io.StringIO()
    source = JsonlSource(io.BytesIO("".join(s.to_json() + "\n" for s in frames).encode()))
    previous = signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    try:
        stats = run(policy(), source, JsonlSink(out), RuntimeConfig(lockstep=True), RunLog(handle, warn=None))
    finally:
        signal.signal(signal.SIGPIPE, previous)
    assert stats.ticks == 5 and len(out.getvalue().splitlines()) == 5 and stats.log_lost > 0


def test_a_frame_stamped_far_ahead_is_shortened_logged_and_the_replay_ends(tmp_path):
    path = tmp_path / "gap.jsonl"
    path.write_text("".join(json.dumps({**SCENE, "t": t}) + "\n" for t in (0.0, 0.04, 1e9, 1e9 + 0.04)))
    clock = [0.0]
    log = io.StringIO()
    with JsonlSource(path, max_gap_s=1.0) as source:
        stats = run(policy(), source, JsonlSink(io.StringIO()), RuntimeConfig(), RunLog(log),
                    clock=lambda: clock[0], sleep=lambda s: clock.__setitem__(0, clock[0] + s))
    assert stats.frames == 4 and stats.gaps_shortened == 1 and clock[0] < 5.0
    gaps = [e for e in map(json.loads, log.getvalue().splitlines()) if e["event"] == "gap"]
    assert gaps == [{"event": "gap", "tick": gaps[0]["tick"], "t_before": 0.04, "t_after": 1e9,
                     "gap_s": 1e9 - 0.04, "replayed_s": 1.0}]


def test_an_empty_room_at_the_end_of_time_still_scans():
    assert math.isfinite(RuntimeConfig().scan_azimuth_deg(1.7e308))


class _BadQ:
    def __init__(self, q):
        self.q = q

    def q_values(self, obs):
        return self.q


@pytest.mark.parametrize("q", [np.full(8, np.nan), np.array([np.inf] + [0.0] * 7), np.zeros(8, complex), np.zeros(5)])
def test_non_finite_q_values_give_the_scanning_gaze_flagged_for_a_human(q):
    decision = GazeDecider(_BadQ(q)).decide(Scene.from_dict(SCENE))
    assert (decision.source, decision.oversight, decision.target, decision.confidence) == ("invalid_q", True, "environment", None)
    assert jsonio.loads(jsonio.dumps(decision.to_dict()))["oversight"] is True


# --------------------------------------------------------------------------- policy files


def _damaged(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    good = policy().save(tmp_path / "good.npz")
    raw = good.read_bytes()
    with np.load(good) as data:
        arrays = {k: data[k] for k in data.files}
    out = {}
    for name, content, part in (("empty", b"", "file"), ("truncated", raw[: len(raw) // 2], "file"),
                                ("random", bytes(range(256)) * 4, "file")):
        (tmp_path / f"{name}.npz").write_bytes(content)
        out[name] = (tmp_path / f"{name}.npz", part)
    for name, change, part in (("nan", {"W0": np.full_like(arrays["W0"], np.nan)}, "W0"),
                               ("inf", {"b2": np.full_like(arrays["b2"], -np.inf)}, "b2"),
                               ("complex", {"W1": arrays["W1"].astype(np.complex64)}, "W1"),
                               ("missing", {"W1": None}, "W1"),
                               ("dup-meta", {"meta": np.frombuffer(b'{"format":1,"format":2}', np.uint8)}, "meta")):
        a = {k: v for k, v in {**arrays, **change}.items() if v is not None}
        path = tmp_path / f"{name}.npz"
        np.savez(path, **a)
        out[name] = (path, part)
    return out


def test_damaged_or_non_finite_policy_files_give_one_error_naming_file_and_part(tmp_path):
    for name, (path, part) in _damaged(tmp_path).items():
        with pytest.raises(NpzFileError) as caught:
            MLPPolicy.load(path)
        assert caught.value.path == str(path) and caught.value.part == part, name
        result = runner.invoke(app, ["run", "--policy", str(path), "--source", "sim:single_entry", "--lockstep"])
        assert result.exit_code == 2 and str(path) in result.output and part in result.output, name
        result = runner.invoke(app, ["evaluate", str(path)])
        assert result.exit_code == 2 and result.output.startswith(f"error: {path}: "), name


def test_complex_or_non_finite_weights_are_refused_in_memory_too():
    w = policy().weights
    with pytest.raises(ValueError, match="W0: must hold real numbers"):
        MLPPolicy([w[0].astype(complex), *w[1:]], policy().biases)
    with pytest.raises(ValueError, match="W1: holds NaN"):
        MLPPolicy([w[0], np.full_like(w[1], 1e300), w[2]], policy().biases)  # beyond float32: inf


# --------------------------------------------------------------------------- the study store


def _spec(seed: int = 0) -> RunSpec:
    return RunSpec("vql", "eps", seed, {"train": {"episodes": 3}, "iterations": 1, "heldout": 0})


def _record(spec: RunSpec):
    from run_records import make_record

    return make_record("vql", "eps", spec.seed, spec=spec, metrics={"first_gaze_accuracy": 0.988},
                       training={"epsilons": [1.0, 0.5], "steps": [2, 2], "success": [True, True]})


@pytest.mark.parametrize("damage", [
    lambda raw: raw.replace(b'"first_gaze_accuracy":0.988', b'"first_gaze_accuracy":0.123'),
    lambda raw: raw[: len(raw) // 2], lambda raw: b"null", lambda raw: b"[1,2]", lambda raw: b"\xff" + raw,
    lambda raw: raw.replace(b'"results_hash"', b'"results_hash_"'),
], ids=["edited", "truncated", "null", "list", "not-utf8", "no-hash"])
def test_a_damaged_run_file_is_named_and_counts_as_not_done(tmp_path, damage):
    store = RunStore(tmp_path)
    spec = _spec()
    path = store.write(spec, _record(spec))
    assert store.read(spec).evaluation.metrics["first_gaze_accuracy"] == 0.988 and not store.problems
    path.write_bytes(damage(path.read_bytes()))
    assert store.read(spec) is None and store.pending([spec]) == [spec]
    assert list(store.problems) == [path]
    store.write(spec, _record(spec))  # recomputed
    assert store.is_done(spec) and not store.problems


def test_one_writer_per_study_directory_and_leftovers_removed(tmp_path):
    (tmp_path / "runs").mkdir()
    part = tmp_path / "runs" / ".x.json.abc.part"
    part.write_text("{")
    with study_lock(tmp_path):
        with pytest.raises(StudyLockedError, match=f"being written by process {os.getpid()}"):
            with study_lock(tmp_path):
                pass
        assert remove_stale_parts(tmp_path) == [part] and not part.exists()
    with study_lock(tmp_path):  # released
        pass


def test_sigterm_to_the_study_raises_an_interrupt_that_its_finally_clauses_see():
    before = signal.getsignal(signal.SIGTERM)
    cleaned = []
    with pytest.raises(StudyInterrupted, match="SIGTERM"):
        with signals_interrupt():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(10**6):  # the handler runs at the next bytecode boundary
                    pass
            finally:
                cleaned.append(True)
    assert cleaned == [True] and signal.getsignal(signal.SIGTERM) == before


# --------------------------------------------------------------------------- trials and outputs


def test_trials_keep_u2028_lines_whole_and_skip_only_the_bad_byte_line(tmp_path):
    good = {"target": "person1", "truth": "person1", "confidence": 0.9, "margin": 2.0}
    path = tmp_path / "t.jsonl"
    path.write_bytes((json.dumps({**good, "note": "a\u2028b\u0085c"}, ensure_ascii=False) + "\n").encode()
                     + b'{"target":"person1","truth":"person1","confidence":0.9,"margin":2.0,"note":"\xff"}\n'
                     + (json.dumps(good) + "\n").encode())
    with pytest.raises(TrialsFileError, match="line 2: encoding: not UTF-8"):
        load_trials_jsonl(path)
    with pytest.warns(UserWarning, match="line 2"):
        assert len(load_trials_jsonl(path, skip_malformed=True)) == 2
    path.write_text('{"target":"person1","truth":"person2","truth":"person1","confidence":0.9,"margin":2.0}\n')
    with pytest.raises(TrialsFileError, match="line 1: truth: duplicate key"):
        load_trials_jsonl(path)


@pytest.mark.parametrize(("args", "option"), [
    (["export", "{ckpt}", "--out", "{dir}"], "--out"),
    (["simulate", "--scenario", "single_entry", "--seconds", "1", "--out", "/dev/full"], "--out"),
    (["simulate", "--scenario", "single_entry", "--seconds", "1", "--out", "{file}/x.jsonl"], "--out"),
    (["run", "--policy", "{policy}", "--source", "sim:single_entry", "--lockstep", "--sink", "{dir}"], "--sink"),
    (["run", "--policy", "{policy}", "--source", "sim:single_entry", "--lockstep", "--log", "{file}/log"], "--log"),
    (["run", "--policy", "{policy}", "--source", "{file}", "--lockstep", "--sink", "{file}"], "--sink"),
    (["study", "--scale", "quick", "--seeds", "0", "--out", "{file}"], "--out"),
    (["report", "{file}"], "study"),
])
def test_output_errors_are_one_line_naming_the_option(tmp_path, args, option):
    from rlbam.agents.dql import DQLAgent, DQLConfig

    names = {"dir": tmp_path, "file": tmp_path / "f", "policy": policy().save(tmp_path / "p.npz"),
             "ckpt": DQLAgent(DQLConfig(seed=0)).save(tmp_path / "c.npz")}
    (tmp_path / "f").write_text("x")
    result = runner.invoke(app, [a.format(**names) for a in args])
    assert result.exit_code == 2 and isinstance(result.exception, SystemExit), result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {option}"), result.output
    assert os.stat("/dev/full").st_mode & 0o170000 == 0o020000  # never replaced by a file


def test_a_path_that_reads_as_terminal_markup_is_just_a_path(tmp_path):
    out = tmp_path / "[/b].jsonl"
    result = runner.invoke(app, ["simulate", "--scenario", "single_entry", "--seconds", "1", "--out", str(out)])
    assert result.exit_code == 0 and out.is_file() and "[/b].jsonl" in result.output.replace("\n", "")


def test_atomic_writes_write_into_a_device_instead_of_replacing_it():
    atomic_write_text("/dev/null", "x")
    assert os.stat("/dev/null").st_mode & 0o170000 == 0o020000


def test_following_a_growing_file_reads_past_an_overlong_line_too(tmp_path):
    import time

    good = json.dumps(SCENE).encode()
    path = tmp_path / "growing.jsonl"
    path.write_bytes(good + b"\n" + b"y" * 3000 + b"\n" + good + b"\n")
    frames, skipped = 0, []
    with JsonlSource(path, follow=True, max_line_bytes=1000, poll_interval_s=0.005) as source:
        for _ in range(2000):  # until the reader thread has seen the three lines (bounded)
            scene, bad = source.poll(0.0)
            frames += scene is not None
            skipped += bad
            if frames + source.dropped == 2 and skipped:
                break
            time.sleep(0.005)
    assert frames + source.dropped == 2 and [s.line for s in skipped] == [2]
    assert "longer than 1000 bytes" in skipped[0].reason
