"""The results store of a study: one directory, one JSON file per finished run.

Each run file is written atomically (temp file + rename) and carries its full config and
that config's content hash, so

* a killed study leaves either a complete run file or none (never half of one),
* re-running the same command skips the finished runs and redoes only the others,
* a changed config gets a new hash, hence a new file name: results made under another
  config are never reused (they stay on disk, ignored, and ``stale()`` lists them),
* a run file also carries ``results_hash``, the hash of everything else in it: an edited,
  truncated or otherwise damaged run file is never used; it is named in ``problems`` and its
  run is recomputed (docs/design.md#the-study-store-checks-what-it-reads).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlbam import jsonio
from rlbam.atomic_io import write_json

RUN_FORMAT = "rlbam-run/1"
#: The field of a run file holding the hash of the rest of it.
RESULTS_HASH = "results_hash"


def content_hash(config: dict[str, Any]) -> str:
    """A stable hash of a JSON-able config (key order does not matter)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def results_hash(record: dict[str, Any]) -> str:
    """The hash of a whole run record but its own ``results_hash`` (what was read back is
    what was written: JSON floats round-trip exactly)."""
    text = jsonio.dumps({k: v for k, v in record.items() if k != RESULTS_HASH}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class RunSpec:
    """One cell of the grid: a method, a mode, a seed, a protocol, and everything else that shapes it."""

    method: str
    mode: str
    seed: int
    config: dict[str, Any]  # the full, resolved run config (training + evaluation)
    protocol: str = "held-out"  # also inside config["train"], hence in the hash
    #: a run outside the main grid, e.g. ``tau30`` of the tau sweep (its setting is in config,
    #: hence in the hash); "" for the grid's runs
    variant: str = ""

    @property
    def hash(self) -> str:
        return content_hash({"method": self.method, "mode": self.mode, "seed": self.seed, **self.config})

    @property
    def name(self) -> str:
        variant = f"-{self.variant}" if self.variant else ""
        return f"{self.method}-{self.mode}{variant}-s{self.seed}-{self.protocol}"

    @property
    def filename(self) -> str:
        return f"{self.name}-{self.hash}.json"


class StudyStore:
    """Finished runs of one study directory (``DIR/runs/*.json``)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.runs_dir = self.root / "runs"
        #: Run files found damaged (path -> why); their runs count as not done.
        self.problems: dict[Path, str] = {}

    def path(self, spec: RunSpec) -> Path:
        return self.runs_dir / spec.filename

    def load(self, spec: RunSpec) -> dict[str, Any] | None:
        """The stored result of ``spec``, or None when there is none or it cannot be trusted
        (unreadable, not a run object, another config, results that do not match their hash;
        each such file is recorded in :attr:`problems`)."""
        path = self.path(spec)
        try:
            data = jsonio.load(path)
        except FileNotFoundError:
            return None
        except (OSError, jsonio.JsonError) as exc:
            return self._problem(path, getattr(exc, "strerror", None) or str(exc).removeprefix(f"{path}: "))
        if not isinstance(data, dict):
            return self._problem(path, f"not a run record (a JSON {type(data).__name__})")
        if data.get("format") != RUN_FORMAT:
            return self._problem(path, f"format {data.get('format')!r}, expected {RUN_FORMAT!r}")
        if data.get("hash") != spec.hash:
            return self._problem(path, "its config does not match its name (edited)")
        if data.get(RESULTS_HASH) != results_hash(data):
            return self._problem(path, "its results do not match their hash (edited or damaged)")
        self.problems.pop(path, None)
        return data

    def _problem(self, path: Path, reason: str) -> None:
        self.problems[path] = reason
        return None

    def is_done(self, spec: RunSpec) -> bool:
        return self.load(spec) is not None

    def write(self, spec: RunSpec, result: dict[str, Any]) -> Path:
        record = {
            "format": RUN_FORMAT,
            "hash": spec.hash,
            "method": spec.method,
            "mode": spec.mode,
            "seed": spec.seed,
            "protocol": spec.protocol,
            **({"variant": spec.variant} if spec.variant else {}),
            "config": spec.config,
            **{k: v for k, v in result.items()
               if k not in ("method", "mode", "seed", "protocol", "variant", "config", RESULTS_HASH)},
        }
        # through JSON and back first: the hash is of exactly what a reader will see (an
        # undefined figure, NaN, is null: docs/design.md#strict-json)
        record = jsonio.loads(jsonio.dumps(record, nonfinite="null"))
        record[RESULTS_HASH] = results_hash(record)
        return write_json(self.path(spec), record)

    def pending(self, specs: Iterable[RunSpec]) -> list[RunSpec]:
        return [s for s in specs if not self.is_done(s)]

    def results(self, specs: Iterable[RunSpec]) -> list[dict[str, Any]]:
        """The stored results of the finished specs, in the specs' order."""
        out = []
        for spec in specs:
            data = self.load(spec)
            if data is not None:
                out.append(data)
        return out

    def stale(self, specs: Iterable[RunSpec]) -> list[Path]:
        """Run files in the directory that belong to none of ``specs`` (another config)."""
        wanted = {s.filename for s in specs}
        if not self.runs_dir.exists():
            return []
        return sorted(p for p in self.runs_dir.glob("*.json") if p.name not in wanted)
