"""Where the runtime's decisions go: a JSON-lines decision stream, and the run log.

* :class:`JsonlSink` writes one decision per line (``Decision.to_dict()``: ``t``, ``target``,
  ``action``, ``look_at``, ``confidence``, ``margin``, ``oversight``, ``source``) and flushes
  every line, so the robot's gaze controller reads each decision as soon as it is made.
* :class:`RunLog` writes JSON lines too, one event each: ``start`` (the configuration),
  ``decision`` (every decision, with its tick, the loop clock and the decision latency),
  ``skipped`` (every bad perception frame: line number, field, value, reason) and ``stats``
  (the :class:`~rlbam.runtime.loop.RunStats` at the end).

Output is strict JSON: a NaN or infinite number is written as ``null``. Numpy only.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import IO, Any

from rlbam.runtime.decision import Decision
from rlbam.runtime.sources import SkippedFrame


def _clean(value: Any) -> Any:
    """Replace non-finite floats (not JSON) by None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def dumps(record: dict[str, Any]) -> str:
    return json.dumps(_clean(record), separators=(",", ":"), allow_nan=False)


class _LineWriter:
    """A text stream or a path (``-`` = stdout) written one flushed line at a time."""

    def __init__(self, stream_or_path: str | Path | IO[str]) -> None:
        if isinstance(stream_or_path, (str, Path)):
            if str(stream_or_path) == "-":
                self._stream: IO[str] = sys.stdout
                self._owned = False
                self.name = "<stdout>"
            else:
                path = Path(stream_or_path)
                path.parent.mkdir(parents=True, exist_ok=True)
                self._stream = open(path, "w", encoding="utf-8")  # noqa: SIM115 - closed in close()
                self._owned = True
                self.name = str(path)
        else:
            self._stream = stream_or_path
            self._owned = False
            self.name = getattr(stream_or_path, "name", "<stream>")
        self.lines = 0
        #: The reader went away (a closed pipe): nothing more can be written.
        self.broken = False

    def write_record(self, record: dict[str, Any]) -> None:
        if self.broken:
            return
        try:
            self._stream.write(dumps(record) + "\n")
            self._stream.flush()
        except (BrokenPipeError, ValueError):  # ValueError: the stream was closed
            self.broken = True
            return
        self.lines += 1

    def close(self) -> None:
        if self._owned:
            self._stream.close()
        elif not self.broken:
            try:
                self._stream.flush()
            except (BrokenPipeError, ValueError):
                self.broken = True

    def __enter__(self) -> _LineWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class JsonlSink(_LineWriter):
    """One decision per line, flushed: ``{"t": ..., "target": "person2", "action": 1, ...}``."""

    def write(self, decision: Decision) -> None:
        self.write_record(decision.to_dict())


class RunLog(_LineWriter):
    """The run log (JSON lines): every decision and every skipped frame, with the run's stats."""

    def start(self, config: dict[str, Any], **about: Any) -> None:
        self.write_record({"event": "start", "config": config, **about})

    def decision(self, tick: int, clock_s: float, decision: Decision, latency_ms: float | None) -> None:
        self.write_record({"event": "decision", "tick": tick, "clock_s": round(clock_s, 6),
                           "latency_ms": None if latency_ms is None else round(latency_ms, 4),
                           **decision.to_dict()})

    def skipped(self, frame: SkippedFrame, tick: int | None = None) -> None:
        self.write_record({"event": "skipped", "tick": tick, **frame.to_dict()})

    def stats(self, stats: dict[str, Any]) -> None:
        self.write_record({"event": "stats", **stats})
