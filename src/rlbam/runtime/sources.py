"""Where the runtime's perceived scenes come from: a JSON-lines stream or the simulator.

Every source offers the same two ways of being read:

* ``poll(now) -> (Scene | None, [SkippedFrame, ...])`` for the fixed-rate loop: the newest
  frame that arrived since the last poll (older unread frames are dropped and counted in
  ``dropped``; the robot looks at what is there *now*), and the bad frames met meanwhile;
* ``frames()`` for lockstep: every good frame (:class:`~rlbam.world.scene.Scene`) and every bad one
  (:class:`SkippedFrame`) in stream order, nothing dropped.

``exhausted`` says that no frame will ever come again (end of file, stdin closed, the end of a
simulated stream). A bad line never raises: it becomes a :class:`SkippedFrame` naming its line
number, the field, the value and the reason, and the stream goes on.

Numpy only (the robot has nothing else).
"""

from __future__ import annotations

import io
import os
import select
import stat
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np

from rlbam.files import jsonio
from rlbam.files.checks import check_int, check_number
from rlbam.world.perception import NOISE_FREE, PerceptionNoise
from rlbam.runtime.stop import block_in_this_thread
from rlbam.world.scene import MAX_PERSONS, MISSING, Scene, SceneError, parse_scene_json
from rlbam.world.saliency import RATE_HZ
from rlbam.world.simulator import simulate

#: Replay releases a frame this much before its time, so float rounding of the tick schedule
#: (k * period) against the frame time (k / rate) never holds a frame back by one tick.
_EPS_S = 1e-6
#: Replay: a pause between two frames longer than this is shortened to it (and logged), so one
#: frame stamped t = 1e9 cannot stall a replay for 30 years (docs/design.md#replay-gaps).
MAX_GAP_S = 10.0


@dataclass(frozen=True)
class SkippedFrame:
    """A line of the perception stream that is not a valid scene (it is skipped, not fatal)."""

    line: int | None  # 1-based line number in the stream (None when there are no lines)
    field: str  # JSON path such as ``persons[2].x``; ``scene`` for the line as a whole
    value: str  # the offending value, shown (repr, at most 80 characters)
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"line": self.line, "field": self.field, "value": self.value, "reason": self.reason}


def show_value(value: Any) -> str:
    """A short, JSON-safe text of any value (a NaN, a missing field, random bytes...)."""
    if value is MISSING:
        return "<missing>"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _check_max_gap(value: Any) -> float:
    return float(check_number("max_gap_s", value, 0.0, lo_open=True, finite=True))


@dataclass(frozen=True)
class ReplayGap:
    """A pause in a replayed stream longer than the limit, shortened to it."""

    t_before: float  # the frame time before the pause
    t_after: float  # the first frame time after it
    replayed_s: float  # how long the replay waits instead

    def to_dict(self) -> dict[str, Any]:
        return {"t_before": self.t_before, "t_after": self.t_after, "gap_s": self.t_after - self.t_before,
                "replayed_s": self.replayed_s}


def parse_line(raw: bytes | str | jsonio.OverlongLine, line: int | None,
               max_persons: int = MAX_PERSONS) -> Scene | SkippedFrame | None:
    """One line of a JSON-lines stream: a scene, a skipped frame, or None for a blank line.
    ``max_persons``: the persons a scene may hold (the policy's N; docs/design.md#crowds-beyond-six).

    Never raises: invalid UTF-8, invalid JSON, a number too long to read, nesting too deep,
    a line over the length cap, and every field error of :func:`rlbam.world.scene.parse_scene`
    become a :class:`SkippedFrame`.
    """
    if isinstance(raw, jsonio.OverlongLine):
        return SkippedFrame(line, "scene", show_value(MISSING), raw.reason)
    if isinstance(raw, bytes):
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            return SkippedFrame(line, "scene", show_value(raw), f"not valid UTF-8 ({exc.reason} at byte {exc.start})")
    else:
        text = raw
    if not text.strip():
        return None
    try:
        return parse_scene_json(text, max_persons)
    except SceneError as exc:
        return SkippedFrame(line, exc.field, show_value(exc.value), exc.reason)
    except (ValueError, RecursionError, TypeError, OverflowError) as exc:  # e.g. a 5000-digit number
        return SkippedFrame(line, "scene", show_value(text.strip()), f"cannot read: {type(exc).__name__}: {exc}")


def parse_lines(lines: Iterable[bytes | str | jsonio.OverlongLine],
                max_persons: int = MAX_PERSONS) -> Iterator[Scene | SkippedFrame]:
    """Parse a JSON-lines stream (blank lines skipped silently; line numbers count them)."""
    for number, raw in enumerate(lines, start=1):
        item = parse_line(raw, number, max_persons)
        if item is not None:
            yield item


class Source(Protocol):
    """What the loop needs of a perception source."""

    dropped: int

    def poll(self, now: float) -> tuple[Scene | None, list[SkippedFrame]]: ...

    def frames(self) -> Iterator[Scene | SkippedFrame]: ...

    @property
    def exhausted(self) -> bool: ...

    def close(self) -> None: ...


# ------------------------------------------------------------------------------ replay


class ReplaySource:
    """Frames released at their own timestamps: frame i becomes visible once ``now - start``
    reaches ``t_i - t_0`` (start = the first poll, t_0 = the first frame's ``t``).

    A frame whose ``t`` is not ahead of the replay (out of order, repeated) is released at
    once. A pause longer than ``max_gap_s`` between two frames is shortened to ``max_gap_s``
    (each one kept for :meth:`take_gaps`). ``frames()`` gives every item in order, ignoring
    time (lockstep).
    """

    def __init__(self, items: Iterable[Scene | SkippedFrame], name: str = "replay", max_gap_s: float = MAX_GAP_S) -> None:
        self.name = name
        self.max_gap_s = _check_max_gap(max_gap_s)
        self._last_t: float | None = None
        self._gaps: list[ReplayGap] = []
        self.gaps_shortened = 0
        self._items = iter(items)
        self._pending: Scene | None = None
        self._start: float | None = None
        self._t0: float | None = None
        self._done = False
        self.dropped = 0

    def poll(self, now: float) -> tuple[Scene | None, list[SkippedFrame]]:
        if self._start is None:
            self._start = now
        elapsed = now - self._start
        newest: Scene | None = None
        skipped: list[SkippedFrame] = []
        while True:
            if self._pending is None:
                if self._done:
                    break
                item = next(self._items, None)
                if item is None:
                    self._done = True
                    break
                if isinstance(item, SkippedFrame):
                    skipped.append(item)
                    continue
                self._pending = item
                if self._t0 is None:
                    self._t0 = item.t
                elif self._last_t is not None and item.t - self._last_t > self.max_gap_s:
                    # the replay clock skips the excess: the frame comes max_gap_s after the last
                    self._t0 += item.t - self._last_t - self.max_gap_s
                    self.gaps_shortened += 1
                    self._gaps.append(ReplayGap(self._last_t, item.t, self.max_gap_s))
                self._last_t = max(item.t, self._last_t) if self._last_t is not None else item.t
            assert self._t0 is not None
            if self._pending.t - self._t0 > elapsed + _EPS_S:
                break
            if newest is not None:
                self.dropped += 1
            newest, self._pending = self._pending, None
        return newest, skipped

    def take_gaps(self) -> list[ReplayGap]:
        """The pauses shortened since the last call (for the run log)."""
        gaps, self._gaps = self._gaps, []
        return gaps

    def frames(self) -> Iterator[Scene | SkippedFrame]:
        if self._pending is not None:
            pending, self._pending = self._pending, None
            yield pending
        for item in self._items:
            yield item
        self._done = True

    @property
    def exhausted(self) -> bool:
        return self._done and self._pending is None

    def close(self) -> None:
        close = getattr(self._items, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> ReplaySource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def perceive_stream(frames: Iterable[Scene], noise: PerceptionNoise, seed: int) -> list[Scene]:
    """True simulated frames as a Kinect would report them (what ``rlbam simulate`` writes).

    The noise has its own generator seeded from ``seed``, so the scenario is the same with or
    without it.
    """
    rng = np.random.default_rng([seed, 1])
    return [noise.perceive(scene, rng) for scene in frames]


def simulated_perception(
    scenario: str,
    seconds: float,
    seed: int,
    noise: PerceptionNoise = NOISE_FREE,
    n_persons: int | None = None,
    max_persons: int | None = None,
) -> list[Scene]:
    """A simulated scenario through the perception model. Raises ``ValueError`` naming the
    argument (``scenario: ...``, ``n_persons: ...``). ``max_persons``: the crowd scenario's N."""
    return perceive_stream(simulate(scenario, seconds, seed, n_persons=n_persons, max_persons=max_persons), noise, seed)


class SimulatorSource(ReplaySource):
    """A simulated scenario through the perception-noise model, replayed at 30 Hz."""

    def __init__(
        self,
        scenario: str,
        seconds: float,
        seed: int = 0,
        noise: PerceptionNoise = NOISE_FREE,
        n_persons: int | None = None,
        max_persons: int | None = None,
    ) -> None:
        self.scenario = scenario
        self.scenes = simulated_perception(scenario, seconds, seed, noise, n_persons, max_persons)
        persons = "" if n_persons is None else f", {n_persons} persons"
        super().__init__(self.scenes, f"sim:{scenario} ({seconds:g} s, seed {seed}{persons}, noise: {noise.describe()})")

    @property
    def rate_hz(self) -> float:
        return RATE_HZ


# ------------------------------------------------------------------------------- JSON lines


#: How often the live reader wakes to see whether it was told to stop.
_WAKE_S = 0.1


def _live_fd(handle: IO[bytes]) -> int | None:
    """The descriptor of a live stream to read with ``os.read`` (nothing has been read from its
    Python buffer yet: the source reads it from the start); None for an in-memory stream."""
    try:
        return int(handle.fileno())
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        return None


def _is_live(handle: IO[bytes]) -> bool:
    """A pipe, FIFO, socket or terminal: frames arrive when they arrive (not a replay)."""
    try:
        mode = os.fstat(handle.fileno()).st_mode
    except (OSError, ValueError, AttributeError):
        return False
    return not stat.S_ISREG(mode)


class JsonlSource:
    """Scenes from JSON lines: a file path, ``-`` for stdin, or an open binary stream.

    * **live** (stdin, a pipe or FIFO, or ``follow=True`` for a file being appended to): a
      background thread reads and parses lines as they come; ``poll`` hands over the newest
      frame and the bad ones read since the last poll.
    * **replay** (a regular file): frames are released at their own timestamps, as they were
      recorded (see :class:`ReplaySource`).

    ``frames()`` (lockstep) reads the stream in order in the calling thread, every frame.
    Lines are split on ``\\n`` only and decoded as UTF-8; a line longer than
    ``max_line_bytes`` is read past without being held in memory; any bad line is a
    :class:`SkippedFrame`, never an exception.
    """

    def __init__(
        self,
        path_or_stdin: str | Path | IO[bytes],
        *,
        live: bool | None = None,
        follow: bool = False,
        poll_interval_s: float = 0.02,
        max_line_bytes: int = jsonio.MAX_LINE_BYTES,
        max_gap_s: float = MAX_GAP_S,
        max_persons: int = MAX_PERSONS,
    ) -> None:
        self.max_line_bytes = check_int("max_line_bytes", max_line_bytes, 1)
        self.max_gap_s = _check_max_gap(max_gap_s)
        self.name: str
        self.max_persons = max_persons  # persons a frame may hold: the policy's N
        if isinstance(path_or_stdin, (str, Path)):
            if str(path_or_stdin) == "-":
                self._handle: IO[bytes] = sys.stdin.buffer
                self._owned = False
                self.name = "<stdin>"
            else:
                self._handle = open(path_or_stdin, "rb")  # noqa: SIM115 - closed in close()
                self._owned = True
                self.name = str(path_or_stdin)
        else:
            self._handle = path_or_stdin
            self._owned = False
            self.name = getattr(path_or_stdin, "name", "<stream>")
        self.follow = follow
        self.live = bool(follow or (_is_live(self._handle) if live is None else live))
        self.poll_interval_s = poll_interval_s
        self.dropped = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._newest: Scene | None = None
        self._skipped: list[SkippedFrame] = []
        self._eof = False
        self._thread: threading.Thread | None = None
        self._replay: ReplaySource | None = None
        self._iterating = False

    # -- reading --------------------------------------------------------------------------
    def _raw_lines(self) -> Iterator[bytes | jsonio.OverlongLine]:
        """Lines as bytes, split on b"\\n", capped; with ``follow``, wait for more at end of file."""
        cap = self.max_line_bytes
        if not self.follow:
            fd = _live_fd(self._handle) if self._thread is not None else None
            yield from (self._fd_lines(fd) if fd is not None else jsonio.read_lines(self._handle, cap))
            return
        partial = b""
        overlong = 0  # > 0: inside a line over the cap, this many bytes read past
        while not self._stop.is_set():
            chunk = self._handle.readline(cap + 1)
            if not chunk:
                time.sleep(self.poll_interval_s)
                continue
            ended = chunk.endswith(b"\n")
            if overlong:
                overlong += len(chunk)
            elif len(partial) + len(chunk) - ended > cap:
                overlong, partial = len(partial) + len(chunk), b""
            else:
                partial += chunk
            if ended:
                if overlong:
                    yield jsonio.OverlongLine(overlong, cap)
                else:
                    yield partial
                partial, overlong = b"", 0
        if overlong:
            yield jsonio.OverlongLine(overlong, cap)
        elif partial:
            yield partial

    def _fd_lines(self, fd: int) -> Iterator[bytes | jsonio.OverlongLine]:
        """The live reader's lines, read from the descriptor with ``select`` and ``os.read``:
        no Python buffer is ever held while waiting (a daemon thread blocked inside
        ``sys.stdin.buffer`` aborts the interpreter at exit), and ``close`` stops it within
        ``_WAKE_S`` even when the stream is quiet (docs/design.md#how-a-run-stops)."""
        cap = self.max_line_bytes
        partial = bytearray()
        overlong = 0  # > 0: inside a line over the cap, this many bytes read past
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([fd], [], [], _WAKE_S)
                if not ready:
                    continue
                chunk = os.read(fd, 1 << 16)
            except InterruptedError:
                continue
            if not chunk:  # end of the stream
                if overlong:
                    yield jsonio.OverlongLine(overlong, cap)
                elif partial:
                    yield bytes(partial)
                return
            start = 0
            while start < len(chunk):
                nl = chunk.find(b"\n", start)
                end = len(chunk) if nl < 0 else nl + 1
                piece = chunk[start:end]
                if overlong:
                    overlong += len(piece)
                elif len(partial) + len(piece) - (nl >= 0) > cap:
                    overlong, partial = len(partial) + len(piece), bytearray()
                else:
                    partial += piece
                start = end
                if nl >= 0:
                    yield jsonio.OverlongLine(overlong, cap) if overlong else bytes(partial)
                    partial, overlong = bytearray(), 0

    def frames(self) -> Iterator[Scene | SkippedFrame]:
        """Every frame in order (lockstep); read in the calling thread."""
        if self._thread is not None or self._replay is not None:
            raise RuntimeError(f"{self.name}: already read with poll(); use one way of reading")
        self._iterating = True
        try:
            yield from parse_lines(self._raw_lines(), self.max_persons)
        except OSError as exc:  # the stream went away: that is its end, not a crash
            yield SkippedFrame(None, "scene", show_value(self.name), f"read error, stream ends: {exc}")
        self._eof = True

    def _reader(self) -> None:
        block_in_this_thread()  # Ctrl-C, SIGTERM and SIGHUP go to the main thread, which stops the run
        try:
            for item in parse_lines(self._raw_lines(), self.max_persons):
                with self._lock:
                    if isinstance(item, SkippedFrame):
                        self._skipped.append(item)
                    else:
                        if self._newest is not None:
                            self.dropped += 1
                        self._newest = item
                if self._stop.is_set():
                    break
        except (OSError, ValueError) as exc:  # closed under us, or a read error
            with self._lock:
                self._skipped.append(SkippedFrame(None, "scene", show_value(self.name), f"read error, stream ends: {exc}"))
        finally:
            with self._lock:
                self._eof = True

    def start(self) -> None:
        """Start reading (live: the background thread). ``poll`` calls this if needed."""
        if self._iterating:
            raise RuntimeError(f"{self.name}: already read with frames(); use one way of reading")
        if self.live:
            if self._thread is None:
                self._thread = threading.Thread(target=self._reader, name=f"rlbam-source {self.name}", daemon=True)
                self._thread.start()
        elif self._replay is None:
            self._replay = ReplaySource(parse_lines(self._raw_lines(), self.max_persons), self.name, self.max_gap_s)

    def poll(self, now: float) -> tuple[Scene | None, list[SkippedFrame]]:
        self.start()
        if self._replay is not None:
            scene, skipped = self._replay.poll(now)
            self.dropped = self._replay.dropped
            return scene, skipped
        with self._lock:
            scene, self._newest = self._newest, None
            skipped, self._skipped = self._skipped, []
        return scene, skipped

    def take_gaps(self) -> list[ReplayGap]:
        """Replay: the pauses shortened since the last call (live streams have none)."""
        return self._replay.take_gaps() if self._replay is not None else []

    @property
    def gaps_shortened(self) -> int:
        return self._replay.gaps_shortened if self._replay is not None else 0

    @property
    def exhausted(self) -> bool:
        if self._replay is not None:
            return self._replay.exhausted
        with self._lock:
            return self._eof and self._newest is None and not self._skipped

    def wait_until_exhausted(self, timeout_s: float | None = None) -> bool:
        """Live mode: block until the reader thread has read everything (for tests/tools)."""
        if self._thread is not None:
            self._thread.join(timeout_s)
            return not self._thread.is_alive()
        return True

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            # the reader waits in select() at most _WAKE_S at a time (a parse in progress may
            # take a little longer); it holds no buffer, so even if it is still running at
            # exit, the interpreter's shutdown does not abort
            self._thread.join(timeout=1.0)
        if self._owned:
            try:
                self._handle.close()
            except OSError:
                pass

    def __enter__(self) -> JsonlSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

