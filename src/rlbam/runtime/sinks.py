"""Where the runtime's decisions go: a JSON-lines decision stream, and the run log.

* :class:`JsonlSink` writes one decision per line (``Decision.to_dict()``: ``t``, ``target``,
  ``action``, ``look_at``, ``confidence``, ``margin``, ``oversight``, ``source``) and flushes
  every line, so the robot's gaze controller reads each decision as soon as it is made.
* :class:`RunLog` writes JSON lines too, one event each: ``start`` (the configuration),
  ``decision`` (every decision, with its tick, the loop clock and the decision latency),
  ``skipped`` (every bad perception frame: line number, field, value, reason) and ``stats``
  (the :class:`~rlbam.runtime.loop.RunStats` at the end).

Output is strict JSON: a NaN or infinite number is written as ``null``. Numpy only.

Neither writer ever stops the robot (docs/design.md#the-runtime-never-dies-of-its-outputs): a
write that fails (a full disk, an I/O error, a closed pipe) loses that line, is counted in
``lost``, and is reported once (``warn``); the decisions go on. Only a decision stream whose
reader went away (a closed pipe on the decision sink) sets ``broken``, and the loop ends.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from rlbam.files import jsonio
from rlbam.runtime.decision import Decision
from rlbam.runtime.sources import SkippedFrame
from rlbam.runtime.stop import whole_line


def dumps(record: dict[str, Any]) -> str:
    return jsonio.dumps(record, nonfinite="null", separators=(",", ":"))


def _warn_stderr(message: str) -> None:
    try:
        print(f"warning: {message}", file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr itself is gone: nothing left to tell
        pass


class OutputInUseError(OSError):
    """Another live run holds this output file's lock (docs/design.md#outputs-never-destroy-data)."""


def _open_locked(path: Path, what: str) -> int:
    """``path`` opened for writing, emptied only once this process holds its ``flock``; a
    device or FIFO (``/dev/full``, a pipe) is opened as it is, without a lock."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        if stat.S_ISREG(os.fstat(fd).st_mode):
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise OutputInUseError(errno.EBUSY, f"another live rlbam run is writing this {what}; "
                                                    "give each run its own file") from None
            os.ftruncate(fd, 0)
    except BaseException:
        os.close(fd)
        raise
    return fd


class _LineWriter:
    """A text stream or a path (``-`` = stdout) written one flushed line at a time."""

    def __init__(self, stream_or_path: str | Path | IO[str], *, warn: Callable[[str], None] | None = _warn_stderr,
                 what: str = "output") -> None:
        self._fd: int | None = None
        if isinstance(stream_or_path, (str, Path)):
            if str(stream_or_path) == "-":
                self._stream: IO[Any] = sys.stdout  # text, or the binary file below
                self._owned = False
                self.name = "<stdout>"
            else:
                path = Path(stream_or_path)
                path.parent.mkdir(parents=True, exist_ok=True)
                # unbuffered: a failed write loses its own line and nothing is held back;
                # locked before it is emptied: another live run's file is refused, not truncated
                fd = _open_locked(path, what)
                self._stream = open(fd, "wb", buffering=0)  # noqa: SIM115 - closed in close()
                self._fd = fd
                self._owned = True
                self.name = str(path)
        else:
            self._stream = stream_or_path
            self._owned = False
            self.name = getattr(stream_or_path, "name", "<stream>")
        self.lines = 0
        #: The reader went away (a closed pipe): nothing more can be written.
        self.broken = False
        #: Records not written (failed writes, and every record after the reader went away).
        self.lost = 0
        #: The first write error, reported once through ``warn``.
        self.error: str | None = None
        self.what = what
        self._warn = warn

    def _failed(self, exc: BaseException) -> None:
        self.lost += 1
        if self.error is None:
            self.error = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
            if self._warn is not None:
                self._warn(f"{self.what} {self.name}: cannot write ({self.error}); the run goes on, "
                           "lost lines are counted in the stats")

    def write_record(self, record: dict[str, Any]) -> None:
        if self.broken:
            self.lost += 1
            return
        line = dumps(record) + "\n"
        try:
            with whole_line():  # a stop signal waits until the line is out (never half a line)
                if self._fd is not None:
                    data = line.encode()
                    while data:
                        data = data[os.write(self._fd, data):]
                else:
                    self._stream.write(line)
                    self._stream.flush()
                self.lines += 1
        except (BrokenPipeError, ValueError) as exc:  # ValueError: the stream was closed
            self.broken = True
            self._failed(exc)
            return
        except OSError as exc:  # a full disk, an I/O error: this line is lost, the next may pass
            self._failed(exc)
            return

    def close(self) -> None:
        try:
            if self._owned:
                self._stream.close()
            elif not self.broken:
                self._stream.flush()
        except (BrokenPipeError, ValueError):
            self.broken = True
        except OSError:
            pass

    def __enter__(self) -> _LineWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class JsonlSink(_LineWriter):
    """One decision per line, flushed: ``{"t": ..., "target": "person2", "action": 1, ...}``."""

    def __init__(self, stream_or_path: str | Path | IO[str], *, warn: Callable[[str], None] | None = _warn_stderr) -> None:
        super().__init__(stream_or_path, warn=warn, what="decision sink")

    def write(self, decision: Decision) -> None:
        self.write_record(decision.to_dict())


#: The run log's events, and the fields a ``decision`` event adds to the decision's own (and its
#: ``truth``): what ``rlbam validate --trials`` reads a run log by (rlbam.validation.lab_trials).
RUN_LOG_EVENTS = ("start", "decision", "skipped", "gap", "stats")
DECISION_EVENT_FIELDS = ("event", "tick", "clock_s", "latency_ms")


class RunLog(_LineWriter):
    """The run log (JSON lines): every decision and every skipped frame, with the run's stats.

    A log that fails never stops the run, not even a closed pipe (the gaze matters more)."""

    def __init__(self, stream_or_path: str | Path | IO[str], *, warn: Callable[[str], None] | None = _warn_stderr) -> None:
        super().__init__(stream_or_path, warn=warn, what="run log")

    def start(self, config: dict[str, Any], **about: Any) -> None:
        self.write_record({"event": "start", "config": config, **about})

    def decision(self, tick: int, clock_s: float, decision: Decision, latency_ms: float | None,
                 truth: str | None = None) -> None:
        """A ``decision`` event: the decision's fields, its tick, clock and latency, and ``truth``
        (the EA target of the scene it was decided on; null on a stale tick)."""
        self.write_record({"event": "decision", "tick": tick, "clock_s": round(clock_s, 6),
                           "latency_ms": None if latency_ms is None else round(latency_ms, 4),
                           **decision.to_dict(), "truth": truth})

    def skipped(self, frame: SkippedFrame, tick: int | None = None) -> None:
        self.write_record({"event": "skipped", "tick": tick, **frame.to_dict()})

    def gap(self, gap: Any, tick: int | None = None) -> None:
        self.write_record({"event": "gap", "tick": tick, **gap.to_dict()})

    def stats(self, stats: dict[str, Any]) -> None:
        self.write_record({"event": "stats", **stats})
