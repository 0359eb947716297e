"""Attack rlbam as a hostile user would, and count what goes wrong (docs/design.md#strict-json).

Re-runs the attack of issue 10 area by area and prints its table: for every area the inputs
tried, the tracebacks (any exception but a clean ``error:`` exit), the hangs (an input that
took longer than its time bound; in-process calls are bounded with SIGALRM, subprocesses
with a timeout) and the wrong acceptances or data problems (a document accepted that is not
strict JSON or not a valid scene, a valid one refused, counts that do not add up, a NaN
written, a corrupt result used, an error that does not name its file or option).

    python benchmarks/fuzz.py [--areas scene,cli,stream,policy,store,trials,paths] [--seed 0]

Areas and the least number of inputs each tries (the issue's counts):

=========  ===========================================================================
scene      10,049+ mutated scene documents through ``load_scene`` (files on disk)
cli        60+ files through ``rlbam saliency --json`` and 20 through ``rlbam render``
stream     158,584+ JSON lines through the runtime's source (50 MB lines, lines over the
           cap, bursts through a pipe, EOF mid-line, a 400 MB line without a newline, a
           replay with a frame at t = 1e9, sinks and logs on /dev/full, closed pipes)
policy     33+ crafted policy files and as many checkpoints, each given to ``run``,
           ``validate``, ``evaluate`` and ``export``
store      kills at chosen moments, 7 kinds of run-file corruption, two studies at once,
           SIGINT and SIGTERM to the main process (subprocesses, each time-bounded)
trials     19+ trials files through ``rlbam validate --trials`` (with and without
           ``--skip-malformed``)
paths      18+ unwritable ``--out``, ``--sink``, ``--log`` and ``STUDY_DIR`` cases
models     SB3 zips with pickled payloads, policy files declaring huge layers, a FIFO policy
orphans    the study driver alone killed (SIGKILL, SIGHUP): no worker may outlive it by 10 s
stops      ``rlbam run`` stopped at --seconds with a quiet stdin and by SIGINT/SIGTERM/SIGHUP
outputs    sink = log, two runs on one log, a symlinked lock, cleanup through a symlinked folder
settings   bad study TOML keys, types, ranges and seeds, refused before any work
clock      replays stamped backwards, the invalid-Q fallback
=========  ===========================================================================

The last six areas are issue 18's (``benchmarks/fuzz_lifecycle.py``).

Timings are not measured here; the whole attack takes a few minutes on a loaded 2-core machine.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import random
import re
import resource
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.world.observation import OBS_DIM
from rlbam.agents.policy_file import MLPPolicy
from rlbam.world.scene import TARGETS, SceneError, load_scene, parse_scene
from rlbam.world.simulator import SCENARIOS, simulate

console = Console(stderr=True)
runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- bookkeeping


@dataclass
class Row:
    area: str
    tried: int = 0
    tracebacks: int = 0
    hangs: int = 0
    wrong: int = 0
    lost: int = 0  # results lost, or corrupt results used without a word
    notes: list[str] = field(default_factory=list)

    def note(self, kind: str, what: str) -> None:
        if len(self.notes) < 12:
            self.notes.append(f"{kind}: {what[:300]}")

    def traceback(self, what: str) -> None:
        self.tracebacks += 1
        self.note("traceback", what)

    def hang(self, what: str) -> None:
        self.hangs += 1
        self.note("hang", what)

    def bad(self, what: str) -> None:
        self.wrong += 1
        self.note("wrong", what)

    def lose(self, what: str) -> None:
        self.lost += 1
        self.note("lost or corrupt result used", what)


class Hang(Exception):
    pass


@contextlib.contextmanager
def bounded(seconds: float) -> Iterator[None]:
    """Raise :class:`Hang` in the main thread if the block takes longer than ``seconds``."""
    def alarm(signum, frame):
        raise Hang(f"took longer than {seconds:g} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def cli(row: Row, args: list[str], seconds: float = 120, input: bytes | None = None):
    """One in-process CLI call; a traceback or a hang is counted. Returns the result or None."""
    row.tried += 1
    try:
        with bounded(seconds):
            result = runner.invoke(app, args, input=input)
    except Hang as exc:
        row.hang(f"rlbam {' '.join(args)}: {exc}")
        return None
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        exc = result.exception
        row.traceback(f"rlbam {' '.join(args)}: {type(exc).__name__}: {exc}")
        return None
    if "Traceback (most recent call last)" in result.output:
        row.traceback(f"rlbam {' '.join(args)}: a traceback in the output")
        return None
    return result


def error_line(output: str) -> str | None:
    for line in output.splitlines():
        if line.startswith("error:"):
            return line
    return None


def cleanly_refused(row: Row, result, what: str, must_name: str | None = None) -> bool:
    """Exit code 2 with one ``error:`` line (naming ``must_name``)."""
    if result is None:
        return False
    line = error_line(result.output)
    if result.exit_code != 2 or line is None:
        row.bad(f"{what}: exit {result.exit_code}, no error line: {result.output[-200:]!r}")
        return False
    if must_name is not None and must_name not in line:
        row.bad(f"{what}: the error line does not name {must_name}: {line!r}")
        return False
    return True


def run_process(row: Row, cmd: list[str], timeout: float, **kw) -> subprocess.CompletedProcess | None:
    row.tried += 1
    try:
        proc = subprocess.run(cmd, capture_output=True, timeout=timeout, **kw)
    except subprocess.TimeoutExpired:
        row.hang(f"{' '.join(map(str, cmd))}: no exit within {timeout:g} s")
        return None
    text = proc.stdout.decode(errors="replace") + proc.stderr.decode(errors="replace")
    if "Traceback (most recent call last)" in text:
        row.traceback(f"{' '.join(map(str, cmd))}: {text[-300:]}")
        return None
    return proc


RLBAM = [sys.executable, "-m", "rlbam.cli"]


# ----------------------------------------------------------------------------- the oracle


def strict_json(raw: bytes) -> tuple[bool, Any]:
    """Is ``raw`` strict JSON (UTF-8, no repeated key, no NaN/infinity, numbers of sane size,
    no lone surrogate, nesting <= 64)? Independent of rlbam's reader: json + explicit checks."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        return False, None
    flags: list[str] = []

    def pairs(p):
        keys = [k for k, _ in p]
        if len(set(keys)) != len(keys):
            flags.append("dup")
        return dict(p)

    def number(s):
        if len(s) > 64:
            flags.append("long")
            return 0
        v = float(s)
        if math.isinf(v):
            flags.append("inf")
        return v

    def integer(s):
        if len(s) > 64:
            flags.append("long")
            return 0
        return int(s)

    try:
        data = json.loads(text, object_pairs_hook=pairs, parse_constant=lambda c: flags.append(c),
                          parse_float=number, parse_int=integer)
    except (ValueError, RecursionError):
        return False, None
    if flags:
        return False, None

    def depth_ok(x, d=1):
        if isinstance(x, dict):
            return d <= 64 and all(isinstance(k, str) and ok_text(k) for k in x) and all(depth_ok(v, d + 1) for v in x.values())
        if isinstance(x, list):
            return d <= 64 and all(depth_ok(v, d + 1) for v in x)
        if isinstance(x, str):
            return ok_text(x)
        return True

    def ok_text(s):
        try:
            s.encode("utf-8")
            return True
        except UnicodeEncodeError:
            return False

    return depth_ok(data), data


def valid_scene(raw: bytes) -> bool:
    ok, data = strict_json(raw)
    if not ok:
        return False
    try:
        parse_scene(data)
    except SceneError:
        return False
    return True


# ----------------------------------------------------------------------------- scene documents


def base_scenes(rng: random.Random, n: int = 60) -> list[dict]:
    out = []
    names = list(SCENARIOS)
    for i in range(n):
        frames = simulate(names[i % len(names)], 2.0, seed=i)
        out.append(frames[rng.randrange(len(frames))].to_dict())
    return out


def _numbers(text: str) -> list[tuple[int, int]]:
    return [m.span() for m in re.finditer(r"-?\d+(\.\d+)?([eE][-+]?\d+)?", text)]


def mutate(doc: dict, rng: random.Random) -> bytes:
    """One hostile variant of a valid scene document."""
    text = json.dumps(doc)
    raw = text.encode()
    kind = rng.randrange(22)
    spans = _numbers(text)
    if kind == 0:  # flip one byte
        i = rng.randrange(len(raw))
        return raw[:i] + bytes([rng.randrange(256)]) + raw[i + 1:]
    if kind == 1:  # insert random bytes
        i = rng.randrange(len(raw) + 1)
        return raw[:i] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 4))) + raw[i:]
    if kind == 2:  # delete a span
        i = rng.randrange(len(raw))
        return raw[:i] + raw[i + rng.randint(1, 8):]
    if kind == 3:  # truncate
        return raw[:rng.randrange(len(raw))]
    if kind == 4 and spans:  # a huge integer
        a, b = rng.choice(spans)
        return (text[:a] + "1" + "0" * rng.choice((65, 400, 5000, 20000)) + text[b:]).encode()
    if kind == 5 and spans:  # a float beyond float64
        a, b = rng.choice(spans)
        return (text[:a] + rng.choice(("1e400", "-1e999", "1.5e308000", "9" * 400 + ".5")) + text[b:]).encode()
    if kind == 6 and spans:  # NaN / Infinity literals
        a, b = rng.choice(spans)
        return (text[:a] + rng.choice(("NaN", "Infinity", "-Infinity")) + text[b:]).encode()
    if kind == 7:  # a repeated key with another value (the person3 trick)
        if doc["persons"]:
            p = rng.randrange(len(doc["persons"]))
            person = json.dumps(doc["persons"][p])
            key = rng.choice(["x", "y", "slot", "activity", "eam", "theta_deg"])
            dup = person[:-1] + f', "{key}": ' + json.dumps(doc["persons"][p].get(key, 1)) + "}"
            return text.replace(person, dup, 1).encode()
        return (text[:-1] + ', "gaze": "environment"}').encode()
    if kind == 8:  # deep nesting
        n = rng.choice((65, 100, 1000, 100_000))
        return ("[" * n + "]" * n).encode() if rng.random() < 0.5 else ('{"a":' * n + "1" + "}" * n).encode()
    if kind == 9:  # bad UTF-8
        i = rng.randrange(len(raw) + 1)
        return raw[:i] + rng.choice((b"\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\xf8\x88\x80\x80\x80", b"\x80")) + raw[i:]
    if kind == 10:  # lone surrogate escapes
        return text.replace('"gaze": "', '"gaze": "\\ud800', 1).encode()
    if kind == 11:  # a BOM, or UTF-16
        return b"\xef\xbb\xbf" + raw if rng.random() < 0.5 else text.encode("utf-16")
    if kind == 12:  # type swaps
        swapped = json.loads(text)
        target = rng.choice(["t", "persons", "object", "gaze"])
        swapped[target] = rng.choice([True, None, "x", [1, 2], {"x": 1}, 1e308, -0.0, 7])
        return json.dumps(swapped).encode()
    if kind == 13 and doc["persons"]:  # field values out of range
        swapped = json.loads(text)
        person = rng.choice(swapped["persons"])
        person[rng.choice(["slot", "eam", "activity", "theta_deg", "x"])] = rng.choice(
            [0, 7, -1, 1.5, True, "speaking ", "", 1e300, -1e300, "\u2028", None])
        return json.dumps(swapped).encode()
    if kind == 14:  # empty, blank, other documents
        return rng.choice((b"", b" ", b"\n", b"null", b"[]", b"{}", b"0", b'"scene"', b"{" * 3))
    if kind == 15:  # unknown fields (valid JSON, not a scene)
        return (text[:-1] + ', "extra": {"deep": [1, 2, 3]}}').encode()
    if kind == 16:  # many persons
        more = json.loads(text)
        more["persons"] = [dict(p, slot=(i % 6) + 1) for i, p in enumerate((doc["persons"] or [
            {"slot": 1, "x": 1.0, "y": 0.0, "activity": "speaking"}]) * 5)]
        return json.dumps(more).encode()
    if kind == 17:  # valid variations the loader must accept
        same = json.loads(text)
        return rng.choice((json.dumps(same, indent=rng.randint(0, 4)).encode(), (text + "\n\r\n\t ").encode(),
                           json.dumps(same, ensure_ascii=False).replace('"', '"', 1).encode(),
                           (" " * 5 + text).encode()))
    if kind == 18:  # control characters
        i = rng.randrange(len(raw) + 1)
        return raw[:i] + bytes([rng.choice((0, 1, 0x1c, 0x1e, 0x7f, 0x0b, 0x0c))]) + raw[i:]
    if kind == 19:  # numbers at the edge of the float range (valid)
        same = json.loads(text)
        same["t"] = rng.choice((1e308, -1e308, 5e-324, 0.0, 1e-320, 123456789.125))
        return json.dumps(same).encode()
    if kind == 20:  # a huge, valid string field in the wrong place
        return (text[:-1] + ', "gaze": "' + "x" * rng.choice((100, 100_000)) + '"}').encode()
    return raw  # the valid document itself


def area_scene(rng: random.Random, n: int, tmp: Path, bar) -> Row:
    row = Row("scene loader")
    docs = base_scenes(rng)
    task = bar.add_task("scene loader", total=n)
    for i in range(n):
        raw = mutate(docs[i % len(docs)], rng)
        path = tmp / f"scene{i % 50}.json"
        path.write_bytes(raw)
        row.tried += 1
        expected = valid_scene(raw)
        try:
            with bounded(20):
                scene = load_scene(path)
        except SceneError as exc:
            if expected:
                row.bad(f"a valid scene refused: {raw[:80]!r}: {exc}")
            elif not str(exc).startswith(f"{path}: "):
                row.bad(f"the error does not name the file: {exc}")
        except Hang as exc:
            row.hang(f"{raw[:60]!r}: {exc}")
        except Exception as exc:  # noqa: BLE001 - what we count
            row.traceback(f"{type(exc).__name__}: {exc} on {raw[:80]!r}")
        else:
            if not expected:
                row.bad(f"accepted what is not a strict, valid scene: {raw[:120]!r}")
            elif parse_scene(json.loads(scene.to_json())) != scene:
                row.bad(f"the scene does not round-trip: {raw[:80]!r}")
        bar.advance(task)
    return row


# ----------------------------------------------------------------------------- CLI sample


def area_cli(rng: random.Random, n: int, tmp: Path, bar) -> Row:
    row = Row("`rlbam saliency`, `render`")
    docs = base_scenes(rng, 20)
    specials = [
        b'{"persons":[{"slot":1,"x":1' + b"0" * 400 + b',"y":0,"activity":"speaking"}]}',
        b"[" * 100_000 + b"]" * 100_000,
        b'{"persons":[{"slot":2,"x":NaN,"x":1,"y":0,"activity":"speaking","slot":3}]}',
        b'{"persons":[{"slot":1,"x":1,"y":0,"activity":"speaking"}],"gaze":"\xff"}',
        b'{"persons":[{"slot":1,"x":1,"y":0,"activity":"[/bold]"}]}',
        b"",
    ]
    task = bar.add_task("CLI sample", total=n + 20)
    for i in range(n):
        raw = specials[i] if i < len(specials) else mutate(docs[i % len(docs)], rng)
        path = tmp / f"cli{i}.json"
        path.write_bytes(raw)
        result = cli(row, ["saliency", str(path), "--json"], seconds=30)
        expected = valid_scene(raw)
        if result is not None:
            if expected and result.exit_code != 0:
                row.bad(f"saliency refused a valid scene: {result.output[-200:]}")
            elif not expected:
                cleanly_refused(row, result, f"saliency {raw[:60]!r}", must_name=str(path))
            else:
                try:
                    json.loads(result.output, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
                except ValueError as exc:
                    row.bad(f"saliency --json printed what is not strict JSON: {exc}")
        bar.advance(task)
    for i in range(20):
        raw = specials[i] if i < len(specials) else mutate(docs[i % len(docs)], rng)
        path = tmp / f"render{i}.json"
        path.write_bytes(raw)
        result = cli(row, ["render", str(path), "--out", str(tmp / f"render{i}.png")], seconds=60)
        expected = valid_scene(raw)
        if result is not None:
            if expected and result.exit_code != 0:
                row.bad(f"render refused a valid scene: {result.output[-200:]}")
            elif not expected:
                cleanly_refused(row, result, f"render {raw[:60]!r}")
        bar.advance(task)
    return row


# ----------------------------------------------------------------------------- runtime stream


def random_policy(seed: int = 0, scale: float = 0.1) -> MLPPolicy:
    g = np.random.default_rng(seed)
    sizes = (OBS_DIM, 128, 64, len(TARGETS))
    return MLPPolicy([g.normal(0, scale, (a, b)) for a, b in zip(sizes, sizes[1:])],
                     [g.normal(0, scale, b) for b in sizes[1:]])


class _Zeros(io.RawIOBase):
    """``size`` bytes of ``x`` and no newline, made as they are read (never held at once)."""

    def __init__(self, size: int) -> None:
        self.left = size

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        n = min(len(buffer), self.left)
        buffer[:n] = b"x" * n
        self.left -= n
        return n


def stream_lines(rng: random.Random, n: int) -> tuple[list[bytes], int, int]:
    """``n`` lines (good scenes, bad lines, blanks) and how many are good and bad."""
    docs = base_scenes(rng, 30)
    lines: list[bytes] = []
    good = bad = 0
    for i in range(n):
        r = rng.random()
        if r < 0.45:
            raw = json.dumps(docs[i % len(docs)], separators=(",", ":")).encode()
        elif r < 0.5:
            raw = b" \t"
        else:
            raw = mutate(docs[i % len(docs)], rng)
        raw = raw.replace(b"\n", b" ")  # one line each; \r, U+2028 and \x1c stay inside lines
        if not raw.strip():
            lines.append(raw)
            continue
        if len(raw) > (1 << 20):
            bad += 1
        elif valid_scene(raw):
            good += 1
        else:
            bad += 1
        lines.append(raw)
    return lines, good, bad


def area_stream(rng: random.Random, n: int, tmp: Path, bar) -> Row:
    from rlbam.files.jsonio import MAX_LINE_BYTES
    from rlbam.runtime.loop import RuntimeConfig, run
    from rlbam.runtime.sinks import JsonlSink, RunLog
    from rlbam.runtime.sources import JsonlSource, SkippedFrame

    row = Row("`rlbam run` stream, sinks and logs")
    task = bar.add_task("runtime stream", total=8)
    policy = random_policy()
    lines, good, bad = stream_lines(rng, n - 4)
    big = b'{"persons":[],"pad":"' + b"x" * (50 << 20) + b'"}'  # 50 MB: over the cap, skipped
    at_cap = b"{" + b" " * (MAX_LINE_BYTES - 2) + b"}"  # exactly the cap: read (and refused: not a scene)
    lines[len(lines) // 3:len(lines) // 3] = [big, at_cap, big]
    bad += 3
    tail = json.dumps({"t": 99.0, "persons": []}).encode()  # the last line, without its newline
    good += 1
    data = b"\n".join(lines) + b"\n" + tail
    path = tmp / "stream.jsonl"
    path.write_bytes(data)
    total = len(lines) + 1
    bar.advance(task)

    # 1. lockstep through the loop, decisions to a file, the log to /dev/full
    row.tried += total
    out = tmp / "decisions.jsonl"
    try:
        with bounded(600), JsonlSource(path) as src, JsonlSink(out) as sink, \
                RunLog("/dev/full", warn=None) as log:
            stats = run(policy, src, sink, RuntimeConfig(lockstep=True), log)
        if (stats.frames, stats.skipped_frames) != (good, bad):
            row.bad(f"lockstep counts {stats.frames} good / {stats.skipped_frames} bad, expected {good} / {bad}")
        if stats.log_lost == 0:
            row.bad("a log on /dev/full lost nothing, or did not say so")
        decisions = out.read_bytes().split(b"\n")[:-1]
        if len(decisions) != good:
            row.bad(f"{len(decisions)} decision lines for {good} good frames")
        for d in decisions[:2000]:
            ok, _ = strict_json(d)
            if not ok:
                row.bad(f"a decision line is not strict JSON: {d[:100]!r}")
                break
    except Hang as exc:
        row.hang(f"lockstep stream: {exc}")
    except Exception as exc:  # noqa: BLE001
        row.traceback(f"lockstep stream: {type(exc).__name__}: {exc}")
    bar.advance(task)

    # 2. live: the same lines through a pipe in bursts, read by the background thread
    row.tried += total
    try:
        with bounded(600):
            r, w = os.pipe()

            def writer() -> None:
                with os.fdopen(w, "wb") as handle:
                    pos = 0
                    while pos < len(data):
                        step = rng.choice((1, 7, 4096, 1 << 16, 3 << 20))
                        handle.write(data[pos:pos + step])
                        pos += step
                        if rng.random() < 0.01:
                            time.sleep(0.001)

            thread = threading.Thread(target=writer, daemon=True)
            thread.start()
            with os.fdopen(r, "rb") as handle, JsonlSource(handle, live=True) as src:
                frames = skipped = 0
                src.start()
                while not src.exhausted:
                    scene, bad_frames = src.poll(time.monotonic())
                    frames += scene is not None
                    skipped += len(bad_frames)
                    time.sleep(0.0005)
                frames += src.dropped
            thread.join()
        if (frames, skipped) != (good, bad):
            row.bad(f"live counts {frames} good (with dropped) / {skipped} bad, expected {good} / {bad}")
    except Hang as exc:
        row.hang(f"live stream: {exc}")
    except Exception as exc:  # noqa: BLE001
        row.traceback(f"live stream: {type(exc).__name__}: {exc}")
    bar.advance(task)

    # 3. a 400 MB line without a newline: memory stays bounded, one skipped line
    row.tried += 1
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    try:
        with bounded(300):
            handle = io.BufferedReader(_Zeros(400 << 20), buffer_size=1 << 16)
            with JsonlSource(handle) as src:
                items = list(src.frames())
        grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
        if len(items) != 1 or not isinstance(items[0], SkippedFrame):
            row.bad(f"a 400 MB line gave {len(items)} items")
        if grown_mb > 64:
            row.bad(f"a 400 MB line grew the peak memory by {grown_mb:.0f} MB")
    except Hang as exc:
        row.hang(f"400 MB line: {exc}")
    except Exception as exc:  # noqa: BLE001
        row.traceback(f"400 MB line: {type(exc).__name__}: {exc}")
    bar.advance(task)

    # 4. replay at fixed rate with a fake clock: a frame at t = 1e9 must not stall it
    row.tried += 1
    gap = tmp / "gap.jsonl"
    frames = [{"t": t, "persons": [{"slot": 1, "x": 1.5, "y": 0.2, "activity": "speaking"}]}
              for t in (0.0, 0.033, 1e9, 1e9 + 0.033)]
    gap.write_text("".join(json.dumps(f) + "\n" for f in frames))
    clock = [0.0]
    ticks = [0]

    def now() -> float:
        ticks[0] += 1
        if ticks[0] > 200_000:
            raise Hang("the replay did not end in 200,000 clock reads")
        return clock[0]

    def sleep(s: float) -> None:
        clock[0] += s

    try:
        with bounded(120), JsonlSource(gap, max_gap_s=2.0) as src:
            stats = run(policy, src, JsonlSink(io.StringIO()), RuntimeConfig(), None, now, sleep)
        if stats.gaps_shortened != 1 or stats.frames != 4:
            row.bad(f"replay gap: {stats.gaps_shortened} shortened, {stats.frames} frames (expected 1, 4)")
    except Hang as exc:
        row.hang(f"replay with t = 1e9: {exc}")
    except Exception as exc:  # noqa: BLE001
        row.traceback(f"replay gap: {type(exc).__name__}: {exc}")
    bar.advance(task)

    # 5-8. the real command: sink and log on /dev/full, a closed stdin mid-line, a closed stdout
    policy_path = policy.save(tmp / "policy.npz")
    small = tmp / "small.jsonl"
    small.write_bytes(b"\n".join(lines[:3000]) + b"\n")
    base = RLBAM + ["run", "--policy", str(policy_path), "--lockstep"]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    for extra, what in ((["--source", str(small), "--sink", "/dev/full"], "sink"),
                        (["--source", str(small), "--sink", str(tmp / "d.jsonl"), "--log", "/dev/full"], "log")):
        proc = run_process(row, base + extra, timeout=180, env=env)
        if proc is not None:
            err = proc.stderr.decode(errors="replace")
            if proc.returncode != 0 or err.count("warning:") != 1 or "lost" not in err:
                row.bad(f"--{what} /dev/full: exit {proc.returncode}, stderr {err[-300:]!r}")
        bar.advance(task)
    proc = run_process(row, base + ["--source", "-", "--sink", str(tmp / "stdin.jsonl")], timeout=180, env=env,
                       input=b"\n".join(lines[:500]) + b'\n{"persons": [{"slot": 1, "x"')
    if proc is not None:
        want = sum(1 for raw in lines[:500] if raw.strip() and len(raw) <= (1 << 20) and valid_scene(raw))
        got = len((tmp / "stdin.jsonl").read_bytes().split(b"\n")) - 1
        if proc.returncode != 0 or got != want:
            row.bad(f"stdin closed mid-line: exit {proc.returncode}, {got} decisions for {want} good frames")
    bar.advance(task)
    # stdout to a reader that goes away at once: the run ends, quietly
    row.tried += 1
    try:
        p1 = subprocess.Popen(base + ["--source", str(small)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        p1.stdout.read(10)
        p1.stdout.close()
        _, err = p1.communicate(timeout=180)
        text = err.decode(errors="replace")
        if "Traceback" in text:
            row.traceback(f"closed stdout: {text[-300:]}")
        elif p1.returncode != 0 or "reader went away" not in text:
            row.bad(f"closed stdout: exit {p1.returncode}: {text[-300:]!r}")
    except subprocess.TimeoutExpired:
        p1.kill()
        row.hang("closed stdout: no exit within 180 s")
    bar.advance(task)
    return row


# ----------------------------------------------------------------------------- policy files


def _npz(path: Path, arrays: dict[str, Any]) -> Path:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path.write_bytes(buffer.getvalue())
    return path


def crafted_files(tmp: Path) -> list[tuple[Path, bool, bool]]:
    """(file, is a usable policy, is a usable checkpoint) for every crafted file."""
    from rlbam.agents.dql import DQLAgent, DQLConfig

    good = random_policy(1)
    arrays = {}
    for i, (w, b) in enumerate(zip(good.weights, good.biases)):
        arrays[f"W{i}"], arrays[f"b{i}"] = w.astype(np.float32), b.astype(np.float32)
    meta = {"format": "rlbam-mlp-policy/1", "targets": list(TARGETS), "obs_dim": OBS_DIM}
    meta_bytes = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    files: list[tuple[Path, bool, bool]] = []

    def policy(name: str, usable: bool, **changes: Any) -> None:
        a = {**arrays, "meta": meta_bytes, **changes}
        a = {k: v for k, v in a.items() if v is not None}
        files.append((_npz(tmp / f"p-{name}.npz", a), usable, False))

    policy("good", True)
    policy("nan-W0", False, W0=np.where(np.arange(arrays["W0"].size).reshape(arrays["W0"].shape) == 7, np.nan, arrays["W0"]).astype(np.float32))
    policy("inf-b1", False, b1=np.full_like(arrays["b1"], np.inf))
    policy("neg-inf-W2", False, W2=np.full_like(arrays["W2"], -np.inf))
    policy("complex-W0", False, W0=arrays["W0"].astype(np.complex64) + 1j)
    policy("complex-b2", False, b2=arrays["b2"].astype(np.complex128))
    policy("float64-beyond-float32", False, W1=np.full(arrays["W1"].shape, 1e300))
    policy("string-W0", False, W0=np.array(["a", "b"]))
    policy("bool-b0", True, b0=np.zeros_like(arrays["b0"], dtype=bool))
    policy("int-W2", True, W2=np.ones_like(arrays["W2"], dtype=np.int32))
    policy("missing-W1", False, W1=None)
    policy("missing-b0", False, b0=None)
    policy("missing-meta", False, meta=None)
    policy("meta-not-json", False, meta=np.frombuffer(b"{not json", dtype=np.uint8))
    policy("meta-dup-keys", False, meta=np.frombuffer(b'{"format":"x","format":"rlbam-mlp-policy/1","targets":' + json.dumps(list(TARGETS)).encode() + b"}", dtype=np.uint8))
    policy("meta-nan", False, meta=np.frombuffer(b'{"format":"rlbam-mlp-policy/1","targets":' + json.dumps(list(TARGETS)).encode() + b',"x":NaN}', dtype=np.uint8))
    policy("meta-deep", False, meta=np.frombuffer(b"[" * 100_000 + b"]" * 100_000, dtype=np.uint8))
    policy("meta-bad-utf8", False, meta=np.frombuffer(b'{"format":"\xff"}', dtype=np.uint8))
    policy("meta-list", False, meta=np.frombuffer(b"[1,2]", dtype=np.uint8))
    policy("meta-float-array", False, meta=np.zeros(3))
    policy("wrong-format", False, meta=np.frombuffer(json.dumps({**meta, "format": "other/9"}).encode(), dtype=np.uint8))
    policy("wrong-targets", False, meta=np.frombuffer(json.dumps({**meta, "targets": ["a"] * 8}).encode(), dtype=np.uint8))
    policy("shape-mismatch", False, W1=np.zeros((5, 64), dtype=np.float32))
    policy("W0-1d", False, W0=np.zeros(OBS_DIM, dtype=np.float32))
    policy("last-layer-7", False, W2=np.zeros((64, 7), dtype=np.float32), b2=np.zeros(7, dtype=np.float32))
    policy("wrong-obs-dim", False, W0=np.zeros((10, 128), dtype=np.float32))
    policy("huge-finite", True, W0=np.full(arrays["W0"].shape, 3e38, dtype=np.float32),
           W1=np.full(arrays["W1"].shape, 3e38, dtype=np.float32))  # Q overflows to inf at run time
    policy("zero-weights", True, **{k: np.zeros_like(v) for k, v in arrays.items()})
    policy("extra-array", True, extra=np.zeros(3))
    good_bytes = (tmp / "p-good.npz").read_bytes()
    for i, cut in enumerate((0, 1, 30, len(good_bytes) // 3, len(good_bytes) // 2, len(good_bytes) - 30, len(good_bytes) - 1)):
        path = tmp / f"p-truncated-{i}.npz"
        path.write_bytes(good_bytes[:cut])
        files.append((path, False, False))
    flipped = bytearray(good_bytes)
    flipped[len(flipped) // 2] ^= 0xFF
    (tmp / "p-crc.npz").write_bytes(bytes(flipped))
    files.append((tmp / "p-crc.npz", False, False))
    (tmp / "p-random.npz").write_bytes(bytes(random.Random(3).randrange(256) for _ in range(5000)))
    files.append((tmp / "p-random.npz", False, False))
    np.save(tmp / "p-bare.npy", np.zeros(3))
    files.append((tmp / "p-bare.npy", False, False))
    (tmp / "p-dir.npz").mkdir(exist_ok=True)
    files.append((tmp / "p-dir.npz", False, False))
    with zipfile.ZipFile(tmp / "p-zip-of-text.npz", "w") as z:
        z.writestr("W0.npy", "not an array")
        z.writestr("meta.npy", "nor this")
    files.append((tmp / "p-zip-of-text.npz", False, False))

    # agent checkpoints (evaluate, export)
    agent = DQLAgent(DQLConfig(seed=0))
    good_ckpt = agent.save(tmp / "c-good.npz")
    files.append((good_ckpt, False, True))
    with np.load(good_ckpt, allow_pickle=False) as data:
        ckpt = {k: data[k] for k in data.files}
    raw_meta = ckpt["meta"]  # UTF-8 bytes (rlbam.files.npz_file.write), or a 0-d string in older files
    cmeta = json.loads(raw_meta.tobytes().decode() if raw_meta.dtype == np.uint8 else str(raw_meta[()]))

    def checkpoint(name: str, usable: bool = False, **changes: Any) -> None:
        a = {**ckpt, **changes}
        a = {k: v for k, v in a.items() if v is not None}
        files.append((_npz(tmp / f"c-{name}.npz", a), False, usable))

    param = next(k for k in ckpt if k != "meta" and ckpt[k].dtype.kind == "f" and ckpt[k].ndim == 2)
    checkpoint("nan-param", **{param: np.full_like(ckpt[param], np.nan)})
    checkpoint("complex-param", **{param: ckpt[param].astype(np.complex64)})
    checkpoint("missing-param", **{param: None})
    checkpoint("meta-missing", meta=None)
    checkpoint("meta-dup", meta=np.array('{"agent":"vql","agent":"dql"}'))
    checkpoint("meta-config-list", meta=np.array(json.dumps({**cmeta, "config": [1, 2]})))
    checkpoint("meta-config-unknown", meta=np.array(json.dumps({**cmeta, "config": {**cmeta["config"], "zzz": 1}})))
    checkpoint("meta-config-bad-type", meta=np.array(json.dumps({**cmeta, "config": {**cmeta["config"], "hidden": "wide"}})))
    checkpoint("meta-agent-unknown", meta=np.array(json.dumps({**cmeta, "learner": "sarsa"})))
    checkpoint("meta-no-state", meta=np.array(json.dumps({k: v for k, v in cmeta.items() if k != "state"})))
    # rlbam-checkpoint/1 reads the arrays its state names; a stray one beside them is ignored
    checkpoint("array-without-group", usable=True, stray=np.zeros(3))
    cb = good_ckpt.read_bytes()
    for i, cut in enumerate((0, len(cb) // 2, len(cb) - 10)):
        path = tmp / f"c-truncated-{i}.npz"
        path.write_bytes(cb[:cut])
        files.append((path, False, False))
    return files


def area_policy(rng: random.Random, tmp: Path, bar) -> Row:
    row = Row("policy files and checkpoints")
    files = crafted_files(tmp)
    task = bar.add_task("policy files", total=len(files) * 4)
    source = tmp / "scenes.jsonl"
    source.write_text("".join(s.to_json() + "\n" for s in simulate("multiparty", 2.0, seed=1)))
    for path, usable_policy, usable_ckpt in files:
        # run
        sink = tmp / "run-decisions.jsonl"
        sink.unlink(missing_ok=True)
        result = cli(row, ["run", "--policy", str(path), "--source", str(source), "--lockstep", "--sink", str(sink)], 60)
        if result is not None:
            if usable_policy:
                if result.exit_code != 0:
                    row.bad(f"run refused a usable policy {path.name}: {result.output[-200:]}")
                else:
                    for line in sink.read_bytes().split(b"\n")[:-1]:
                        ok, d = strict_json(line)
                        if not ok:
                            row.bad(f"run on {path.name} wrote {line[:80]!r}")
                            break
                        if d["confidence"] is None and d["source"] == "policy":
                            row.bad(f"run on {path.name}: a policy decision without confidence")
                            break
                        if d["source"] == "invalid_q" and d["oversight"] is not True:
                            row.bad(f"run on {path.name}: a non-finite Q not flagged for oversight")
                            break
            else:
                cleanly_refused(row, result, f"run --policy {path.name}", must_name=str(path) if path.is_file() else None)
        bar.advance(task)
        # validate (the trials only when the policy loads: the refusal is what is attacked)
        out = tmp / "validation"
        shutil.rmtree(out, ignore_errors=True)
        result = cli(row, ["validate", "--policy", str(path), "--no-gap", "--out", str(out)], 300)
        if result is not None:
            if usable_policy:
                if result.exit_code != 0:
                    row.bad(f"validate refused a usable policy {path.name}: {result.output[-200:]}")
                else:
                    ok, _ = strict_json((out / "validation.json").read_bytes())
                    if not ok:
                        row.bad(f"validate on {path.name} wrote a validation.json that is not strict JSON")
            else:
                cleanly_refused(row, result, f"validate --policy {path.name}")
        bar.advance(task)
        # evaluate, export (checkpoints)
        for command, extra in (("evaluate", ["--iterations", "1", "--heldout", "0", "--out", str(tmp / "ev.json")]),
                               ("export", ["--out", str(tmp / "exported.npz")])):
            result = cli(row, [command, str(path), *extra], 300)
            if result is not None:
                # evaluate also takes an exported policy file (docs/design.md#file-kinds)
                if usable_ckpt or (command == "evaluate" and usable_policy):
                    if result.exit_code != 0:
                        row.bad(f"{command} refused a usable checkpoint {path.name}: {result.output[-200:]}")
                else:
                    cleanly_refused(row, result, f"{command} {path.name}")
            bar.advance(task)
    # a policy whose Q-values go bad at run time (NaN, inf, complex, a wrong shape)
    from rlbam.runtime.loop import RuntimeConfig, run
    from rlbam.runtime.sinks import JsonlSink
    from rlbam.runtime.sources import JsonlSource

    class Flaky:
        def __init__(self) -> None:
            self.inner, self.calls = random_policy(2), 0

        def q_values(self, obs):
            self.calls += 1
            q = self.inner.q_values(obs)
            kind = self.calls % 5
            if kind == 1:
                q[self.calls % 8] = np.nan
            elif kind == 2:
                q[0] = np.inf
            elif kind == 3:
                q = q.astype(complex)
            elif kind == 4:
                q = q[:5]
            return q

    row.tried += 1
    buffer = io.StringIO()
    try:
        with bounded(60), JsonlSource(source) as src:
            stats = run(Flaky(), src, JsonlSink(buffer), RuntimeConfig(lockstep=True))
        decisions = [json.loads(line) for line in buffer.getvalue().splitlines()]
        invalid = [d for d in decisions if d["source"] == "invalid_q"]
        if len(invalid) != 4 * len(decisions) // 5 or not all(d["oversight"] is True for d in invalid):
            row.bad(f"non-finite Q at run time: {len(invalid)} fallbacks of {len(decisions)}, flagged: "
                    f"{all(d['oversight'] for d in invalid)}")
        if stats.decisions.get("invalid_q") != len(invalid):
            row.bad("non-finite Q at run time: not counted in the stats")
    except Hang as exc:
        row.hang(f"non-finite Q: {exc}")
    except Exception as exc:  # noqa: BLE001
        row.traceback(f"non-finite Q at run time: {type(exc).__name__}: {exc}")
    return row


# ----------------------------------------------------------------------------- the study store


TINY = "[study]\nmethods = [\"dql\", \"vql\", \"mol\"]\nmodes = [\"eps\", \"hab\"]\nseeds = [0]\nepisodes = 40\niterations = 1\nheldout = 0\n"


def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    out, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier and p not in out}
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _comparable(runs: list) -> dict:
    """{hash: the record's content but its timing} of run records (rlbam.files.run_record.RunRecord)."""
    return {r.hash: {k: v for k, v in r.to_dict().items() if k != "timing"} for r in runs}


def area_store(rng: random.Random, tmp: Path, bar) -> Row:
    from rlbam.study.grid import build_config
    from rlbam.study.runner import load_study, run_study

    row = Row("study store")
    task = bar.add_task("study store", total=16)
    toml = tmp / "tiny.toml"
    toml.write_text(TINY)
    config = build_config("quick", toml, seeds=(0,), episodes=40)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}

    def study_cmd(out: Path, *extra: str) -> list[str]:
        return RLBAM + ["study", "--scale", "quick", "--config", str(toml), "--seeds", "0", "--episodes", "40",
                        "--workers", "2", "--out", str(out), *extra]

    reference_dir = tmp / "reference"
    row.tried += 1
    try:
        with bounded(600):
            reference = _comparable(run_study(config, reference_dir, workers=2))
    except Exception as exc:  # noqa: BLE001
        row.traceback(f"reference study: {type(exc).__name__}: {exc}")
        return row
    bar.advance(task)

    def check_complete(out: Path, what: str) -> None:
        try:
            _, _, runs = load_study(out)
        except Exception as exc:  # noqa: BLE001
            row.lose(f"{what}: cannot load the study: {exc}")
            return
        if _comparable(runs) != reference:
            row.lose(f"{what}: {len(runs)} runs, not the uninterrupted study's 6 with the same numbers")
        leftovers = [p for p in out.rglob("*.part")]
        if leftovers:
            row.bad(f"{what}: temp files left: {leftovers[:3]}")

    # kills at chosen moments (SIGKILL to the whole process group), then resume
    killed = tmp / "killed"
    for moment in ("0.5 s in", "1 run file", "3 run files", "6 run files (baselines, report)"):
        row.tried += 1
        proc = subprocess.Popen(study_cmd(killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True, env=env)
        deadline = time.monotonic() + 300
        want = {"0.5 s in": None, "1 run file": 1, "3 run files": 3, "6 run files (baselines, report)": 6}[moment]
        start = time.monotonic()
        while time.monotonic() < deadline and proc.poll() is None:
            have = len(list((killed / "runs").glob("*.json"))) if (killed / "runs").exists() else 0
            if (want is None and time.monotonic() - start > 0.5) or (want is not None and have >= want):
                break
            time.sleep(0.02)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        for f in (killed / "runs").glob("*.json") if (killed / "runs").exists() else ():
            ok, data = strict_json(f.read_bytes())
            if not ok or not isinstance(data, dict) or "results_hash" not in data:
                row.lose(f"kill at {moment}: a half-written run file {f.name}")
        bar.advance(task)
    # a kill in the middle of an atomic write leaves temp files: the resume removes them
    for sub in ("runs", "agents"):
        (killed / sub).mkdir(parents=True, exist_ok=True)
        (killed / sub / ".dql-eps-s0-0000.json.abcd.part").write_bytes(b'{"half": ')
    proc = run_process(row, study_cmd(killed), timeout=600, env=env)
    if proc is not None:
        if proc.returncode != 0:
            row.bad(f"resume after kills: exit {proc.returncode}: {proc.stdout[-300:]!r}")
        check_complete(killed, "resume after kills")
        for png in (killed / "figures").glob("*.png"):
            data = png.read_bytes()
            if not (data.startswith(b"\x89PNG") and data.rstrip().endswith(b"IEND\xaeB`\x82")):
                row.lose(f"a figure is not a whole PNG: {png}")
    bar.advance(task)

    # corruption of a stored run: named, never used, recomputed
    corrupt = tmp / "corrupt"
    shutil.copytree(reference_dir, corrupt)
    run_files = sorted((corrupt / "runs").glob("*.json"))

    def edit_value(raw: bytes) -> bytes:
        data = json.loads(raw)
        data["metrics"]["first_gaze_accuracy"] = 0.123
        return json.dumps(data, indent=2).encode()

    def drop_hash(raw: bytes) -> bytes:
        data = json.loads(raw)
        del data["results_hash"]
        return json.dumps(data).encode()

    def edit_config(raw: bytes) -> bytes:
        data = json.loads(raw)
        data["seed"] = 99
        return json.dumps(data).encode()

    kinds: dict[str, Callable[[bytes], bytes]] = {
        "edited result": edit_value,
        "truncated": lambda raw: raw[: len(raw) // 2],
        "null": lambda raw: b"null",
        "[1,2]": lambda raw: b"[1,2]",
        "not UTF-8": lambda raw: b"\xff\xfe" + raw[2:],
        "hash removed": drop_hash,
        "config edited": edit_config,
    }
    for (kind, damage), victim in zip(kinds.items(), run_files * 2):
        victim.write_bytes(damage(victim.read_bytes()))
        result = cli(row, ["report", str(corrupt)], 300)
        if result is not None:
            if result.exit_code != 0:
                row.bad(f"report with a {kind} run file: exit {result.exit_code}: {result.output[-200:]}")
            elif victim.name not in result.output.replace("\n", ""):
                row.lose(f"report used or hid a {kind} run file: {result.output[-300:]}")
            else:
                stats = json.loads((corrupt / "statistics.json").read_text())
                if "0.123" in json.dumps(stats):
                    row.lose(f"report used the {kind} value")
        warned: list[str] = []
        row.tried += 1
        try:
            with bounded(600):
                again = _comparable(run_study(config, corrupt, workers=2, warn=warned.append))
            if not any(victim.name in w for w in warned):
                row.lose(f"study did not name the {kind} run file")
            if again != reference:
                row.lose(f"study with a {kind} run file: results differ from the reference")
        except Hang as exc:
            row.hang(f"study with a {kind} run file: {exc}")
        except Exception as exc:  # noqa: BLE001
            row.traceback(f"study with a {kind} run file: {type(exc).__name__}: {exc}")
        bar.advance(task)

    # two studies at once: the second is refused, naming the first; the first completes
    both = tmp / "both"
    row.tried += 2
    first = subprocess.Popen(study_cmd(both, "--no-report"), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not ((both / ".lock").exists() and (both / ".lock").read_text().strip()):
            time.sleep(0.05)
        second = subprocess.run(study_cmd(both, "--no-report"), capture_output=True, timeout=120, env=env)
        text = second.stdout.decode(errors="replace")
        if "Traceback" in text:
            row.traceback(f"second study: {text[-300:]}")
        elif second.returncode != 2 or str(first.pid) not in text:
            row.bad(f"second study on one --out: exit {second.returncode}: {text[-300:]!r}")
        out, _ = first.communicate(timeout=600)
        if first.returncode != 0:
            row.bad(f"the first study failed: {out[-300:]!r}")
        check_complete(both, "two studies at once")
    except subprocess.TimeoutExpired:
        first.kill()
        row.hang("two studies at once: no exit in time")
    bar.advance(task)

    # SIGINT and SIGTERM to the main process alone: it stops, its workers too, the rerun resumes
    for sig in (signal.SIGINT, signal.SIGTERM):
        out_dir = tmp / f"signal-{sig.name}"
        row.tried += 1
        proc = subprocess.Popen(study_cmd(out_dir, "--no-report"), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env)
        deadline = time.monotonic() + 300
        kids: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None:
            kids |= _children(proc.pid)
            if len(kids) >= 2 and (out_dir / "runs").exists() and list((out_dir / "runs").glob("*.json")):
                break
            time.sleep(0.05)
        kids |= _children(proc.pid)
        proc.send_signal(sig)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            row.hang(f"{sig.name} to the study: still running after 60 s")
            proc.kill()
            for k in kids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(k, signal.SIGKILL)
            bar.advance(task)
            continue
        time.sleep(2)
        orphans = [k for k in kids if _alive(k)]
        if orphans:
            row.bad(f"{sig.name}: {len(orphans)} worker(s) left running")
            for k in orphans:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(k, signal.SIGKILL)
        proc2 = run_process(row, study_cmd(out_dir, "--no-report"), timeout=600, env=env)
        if proc2 is not None:
            if proc2.returncode != 0:
                row.bad(f"resume after {sig.name}: exit {proc2.returncode}")
            check_complete(out_dir, f"resume after {sig.name}")
        bar.advance(task)
    return row


# ----------------------------------------------------------------------------- trials files


def area_trials(rng: random.Random, tmp: Path, bar) -> Row:
    row = Row("`validate --trials`")
    good = {"target": "person1", "truth": "person1", "confidence": 0.9, "margin": 2.0}

    def line(**changes: Any) -> str:
        return json.dumps({**good, **changes}, ensure_ascii=False)

    lines = [line(truth=TARGETS[i % 8], target=TARGETS[(i * 3) % 8], confidence=(i % 10) / 10) for i in range(40)]
    base = "\n".join(lines) + "\n"
    cases: list[tuple[str, bytes, int | None, int | None]] = [
        # name, content, trials scored (None: refused) by default, with --skip-malformed
        ("valid", base.encode(), 40, 40),
        ("U+2028 in a note", (base + line(note="a\u2028b") + "\n").encode(), 41, 41),
        ("U+0085 in a note", (base + line(note="a\u0085b") + "\n").encode(), 41, 41),
        ("\\x1c in a note (escaped)", (base + json.dumps({**good, "note": "a\x1cb"}) + "\n").encode(), 41, 41),
        ("CRLF line ends", base.replace("\n", "\r\n").encode(), 40, 40),
        ("no final newline", base.rstrip("\n").encode(), 40, 40),
        ("one non-UTF-8 byte", (base + '{"target":"person1","truth":"person1","confidence":0.9,"margin":2.0,"note":"\xff"}\n').encode("latin-1"), None, 40),
        ("duplicate keys", (base + '{"target":"person1","truth":"person2","truth":"person1","confidence":0.9,"margin":2.0}\n').encode(), None, 40),
        ("NaN confidence", (base + '{"target":"person1","truth":"person1","confidence":NaN,"margin":2.0}\n').encode(), None, 40),
        ("400-digit margin", (base + '{"target":"person1","truth":"person1","confidence":0.9,"margin":1' + "0" * 400 + "}\n").encode(), None, 40),
        ("1e999 margin", (base + '{"target":"person1","truth":"person1","confidence":0.9,"margin":1e999}\n').encode(), None, 40),
        ("deep nesting", (base + "[" * 100_000 + "]" * 100_000 + "\n").encode(), None, 40),
        ("a scene with a huge x", (base + line(scene={"persons": [{"slot": 1, "x": 1, "y": 0, "activity": "speaking"}]}).replace('"x": 1', '"x": 1' + "0" * 400) + "\n").encode(), None, 40),
        ("a lone surrogate", (base + '{"target":"person1","truth":"person1","confidence":0.9,"margin":2.0,"note":"\\ud800"}\n').encode(), None, 40),
        ("a BOM", b"\xef\xbb\xbf" + base.encode(), None, 39),
        ("markup in a category", (base + line(category="[/bold]") + "\n").encode(), 41, 41),
        ("truncated last line", (base + '{"target":"person1","tru').encode(), None, 40),
        ("empty file", b"", None, None),
        ("blank lines only", b"\n \n\t\n", None, None),
        ("unknown field", (base + line(targte="x") + "\n").encode(), None, 40),
        # over the 1 MiB line limit: read past (never held), a malformed line unless the limit is raised
        ("a 5 MB note", (base + line(note="x" * (5 << 20)) + "\n").encode(), None, 40),
        ("a 5 MB note, --max-line-bytes 8 MiB", (base + line(note="x" * (5 << 20)) + "\n").encode(), 41, 41),
        ("null line", (base + "null\n").encode(), None, 40),
    ]
    task = bar.add_task("trials files", total=len(cases) * 2)
    for i, (name, content, default, skipping) in enumerate(cases):
        path = tmp / f"trials{i}.jsonl"
        path.write_bytes(content)
        for skip, want in ((False, default), (True, skipping)):
            args = ["validate", "--trials", str(path), "--out", str(tmp / f"v{i}")] + (["--skip-malformed"] if skip else [])
            if "--max-line-bytes" in name:
                args += ["--max-line-bytes", str(8 << 20)]
            result = cli(row, args, 120)
            if result is not None:
                flat = result.output.replace("\n", " ")
                if want is None:
                    cleanly_refused(row, result, f"--trials {name}{' --skip-malformed' if skip else ''}", must_name="--trials")
                elif result.exit_code != 0:
                    row.bad(f"--trials {name}{' --skip-malformed' if skip else ''}: refused: {result.output[-200:]}")
                elif f"{want} trials from" not in flat:
                    row.bad(f"--trials {name}{' --skip-malformed' if skip else ''}: not {want} trials: {flat[-200:]}")
                else:
                    ok, _ = strict_json((tmp / f"v{i}" / "validation.json").read_bytes())
                    if not ok:
                        row.bad(f"--trials {name}: validation.json is not strict JSON")
            bar.advance(task)
    return row


# ----------------------------------------------------------------------------- output paths


def area_paths(rng: random.Random, tmp: Path, bar) -> Row:
    from rlbam.agents.dql import DQLAgent, DQLConfig

    row = Row("`--out`, `--sink`, `--log` paths")
    a_file = tmp / "a-file"
    a_file.write_text("x")
    a_dir = tmp / "a-dir"
    a_dir.mkdir(exist_ok=True)
    ckpt = DQLAgent(DQLConfig(seed=0)).save(tmp / "agent.npz")
    policy = random_policy().save(tmp / "policy.npz")
    scene = tmp / "scene.json"
    scene.write_text('{"persons":[{"slot":1,"x":1.2,"y":0.1,"activity":"speaking"}]}')
    trials = tmp / "trials.jsonl"
    trials.write_text('{"target":"person1","truth":"person1","confidence":0.9,"margin":2.0}\n')
    stream = tmp / "stream.jsonl"
    stream.write_text("".join(s.to_json() + "\n" for s in simulate("single_entry", 1.0, seed=0)))
    run = ["run", "--policy", str(policy), "--source", str(stream), "--lockstep"]
    # args, the option the error must name (None: goes on with a warning; "": must succeed)
    cases: list[tuple[list[str], str | None]] = [
        (["study", "--scale", "quick", "--seeds", "0", "--episodes", "5", "--out", str(a_file)], "--out"),
        (["study", "--scale", "quick", "--seeds", "0", "--episodes", "5", "--out", str(a_file / "sub")], "--out"),
        (["export", str(ckpt), "--out", str(a_dir)], "--out"),
        (["export", str(ckpt), "--out", "/proc/rlbam-nope/policy.npz"], "--out"),
        (["export", str(ckpt), "--out", str(tmp / "ok.npz"), "--onnx", str(a_dir)], "--onnx"),
        (["baselines", "--iterations", "1", "--heldout", "0", "--out", str(a_dir)], "--out"),
        (["baselines", "--iterations", "1", "--heldout", "0", "--out", str(a_file / "b.json")], "--out"),
        (["evaluate", str(ckpt), "--iterations", "1", "--heldout", "0", "--out", str(a_dir)], "--out"),
        (["evaluate", str(ckpt), "--iterations", "1", "--heldout", "0", "--out", "/dev/full"], "--out"),
        (["simulate", "--scenario", "single_entry", "--seconds", "1", "--out", str(a_dir)], "--out"),
        (["simulate", "--scenario", "single_entry", "--seconds", "1", "--out", "/dev/full"], "--out"),
        (["render", str(scene), "--out", str(a_dir)], "--out"),
        (["render", str(scene), "--out", str(a_file / "x.png")], "--out"),
        (["validate", "--trials", str(trials), "--out", str(a_file)], "--out"),
        (["report", str(a_file)], "study"),
        (["report", str(a_dir)], "study"),
        (["train", "--method", "vql", "--episodes", "5", "--out", str(a_file)], "--out"),
        (run + ["--sink", str(a_dir)], "--sink"),
        (run + ["--sink", str(a_file / "d.jsonl")], "--sink"),
        (run + ["--sink", str(tmp / "d.jsonl"), "--log", str(a_dir)], "--log"),
        (run + ["--sink", str(tmp / "d.jsonl"), "--log", str(a_file / "log.jsonl")], "--log"),
        (run + ["--sink", str(stream)], "--sink"),
        (run + ["--sink", str(tmp / "d.jsonl"), "--log", str(stream)], "--log"),
        (run + ["--sink", "/dev/full"], None),
        (run + ["--sink", str(tmp / "d.jsonl"), "--log", "/dev/full"], None),
        (["simulate", "--scenario", "single_entry", "--seconds", "1", "--out", str(tmp / "[/b].jsonl")], ""),
        (["render", str(scene), "--out", str(tmp / "[red]x[/blue].png")], ""),
    ]
    task = bar.add_task("output paths", total=len(cases))
    for args, option in cases:
        result = cli(row, args, 300)
        if result is not None:
            if option == "":  # a path that looks like terminal markup: written, and said so
                if result.exit_code != 0:
                    row.bad(f"rlbam {' '.join(args)}: exit {result.exit_code}: {result.output[-200:]}")
            elif option is None:
                if result.exit_code != 0 or "warning:" not in result.output:
                    row.bad(f"rlbam {' '.join(args[-2:])}: exit {result.exit_code}, no warning: {result.output[-200:]}")
            else:
                cleanly_refused(row, result, f"rlbam {' '.join(args)}", must_name=option)
        bar.advance(task)
    return row


# ----------------------------------------------------------------------------- main


#: the areas of issue 18, in benchmarks/fuzz_lifecycle.py (imported when run: it uses this module's helpers)
LIFECYCLE_AREAS = ("models", "orphans", "stops", "outputs", "settings", "clock")
AREAS = ("scene", "cli", "stream", "policy", "store", "trials", "paths") + LIFECYCLE_AREAS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--areas", default=",".join(AREAS), help=f"comma-separated subset of {','.join(AREAS)}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenes", type=int, default=10_049, help="scene documents to try (issue: 10,049)")
    parser.add_argument("--saliency", type=int, default=60, help="files through rlbam saliency (issue: 60)")
    parser.add_argument("--lines", type=int, default=158_584, help="stream lines (issue: 158,584)")
    args = parser.parse_args(argv)
    areas = [a.strip() for a in args.areas.split(",") if a.strip()]
    unknown = set(areas) - set(AREAS)
    if unknown:
        parser.error(f"--areas: unknown {', '.join(sorted(unknown))}; expected {', '.join(AREAS)}")
    rng = random.Random(args.seed)
    rows: list[Row] = []
    os.environ.setdefault("MPLBACKEND", "Agg")
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="rlbam-fuzz-") as tmp_name, \
            Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                     console=console, transient=True) as bar:
        tmp = Path(tmp_name)
        for area in areas:
            where = tmp / area
            where.mkdir()
            if area == "scene":
                rows.append(area_scene(rng, args.scenes, where, bar))
            elif area == "cli":
                rows.append(area_cli(rng, args.saliency, where, bar))
            elif area == "stream":
                rows.append(area_stream(rng, args.lines, where, bar))
            elif area == "policy":
                rows.append(area_policy(rng, where, bar))
            elif area == "store":
                rows.append(area_store(rng, where, bar))
            elif area == "trials":
                rows.append(area_trials(rng, where, bar))
            elif area == "paths":
                rows.append(area_paths(rng, where, bar))
            elif area in LIFECYCLE_AREAS:
                import fuzz_lifecycle

                rows.append(fuzz_lifecycle.area(area, where, bar))
            if not stat.S_ISCHR(os.stat("/dev/full").st_mode):  # an output must never replace a device
                rows[-1].bad("/dev/full is no longer a device: an output path replaced it")
                break
    print("| area | tried | tracebacks | hangs | wrong acceptances / data problems | lost or silently used corrupt results |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r.area} | {r.tried:,} | {r.tracebacks} | {r.hangs} | {r.wrong} | {r.lost} |")
    total = sum(r.tracebacks + r.hangs + r.wrong + r.lost for r in rows)
    print(f"\n{sum(r.tried for r in rows):,} inputs in {time.monotonic() - start:.0f} s (seed {args.seed}); "
          f"{'nothing went wrong' if total == 0 else f'{total} problems'}.")
    for r in rows:
        for note in r.notes:
            print(f"- {r.area}: {note}")
    return 0 if total == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
