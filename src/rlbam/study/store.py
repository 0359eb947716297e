"""The results store of a study: one directory, one JSON file per finished run.

Each run file is written atomically (temp file + rename) and carries its full config and
that config's content hash, so

* a killed study leaves either a complete run file or none (never half of one),
* re-running the same command skips the finished runs and redoes only the others,
* a changed config gets a new hash, hence a new file name: results made under another
  config are never reused (they stay on disk, ignored, and ``stale()`` lists them).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlbam.atomic_io import write_json

RUN_FORMAT = "rlbam-run/1"


def content_hash(config: dict[str, Any]) -> str:
    """A stable hash of a JSON-able config (key order does not matter)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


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

    def path(self, spec: RunSpec) -> Path:
        return self.runs_dir / spec.filename

    def load(self, spec: RunSpec) -> dict[str, Any] | None:
        """The stored result of ``spec``, or None when it is missing, unreadable or of another config."""
        path = self.path(spec)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        if data.get("format") != RUN_FORMAT or data.get("hash") != spec.hash:
            return None
        return data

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
            **{k: v for k, v in result.items() if k not in ("method", "mode", "seed", "protocol", "variant", "config")},
        }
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
