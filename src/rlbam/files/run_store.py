"""The run store: one directory of finished runs, what ``rlbam train --out`` and ``rlbam study`` write.

Layout (docs/design.md#run-records)::

    DIR/runs/NAME-HASH.json    the run record (rlbam-run/2), written last: the completion mark
    DIR/runs/NAME-HASH.csv     its per-episode series, for plotting elsewhere
    DIR/agents/NAME-HASH.npz   the trained agent (its checkpoint)
    DIR/study.json             a study's config and grid (a study only)

``NAME`` is the run's name (``dql-hab-s0-held-out``), ``HASH`` its config's content hash. Every
file is written atomically (temp file + rename) and the record carries its full config, so

* a killed run or study leaves either a complete run record or none (never half of one),
* running the same command again skips the finished runs and redoes only the others,
* a changed config gets a new hash, hence a new file name: results made under another config
  are never reused (they stay on disk, ignored, and :meth:`RunStore.stale` lists them),
* a record also carries ``results_hash``, the hash of everything else in it: an edited,
  truncated or otherwise damaged record is never used; it is named in :attr:`RunStore.problems`
  and its run counts as not done (docs/design.md#the-study-store-checks-what-it-reads).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlbam import __version__
from rlbam.files import jsonio
from rlbam.files.atomic_io import atomic_write_bytes, atomic_write_text
from rlbam.files.run_record import (RESULTS_HASH, RUN_FORMAT, V1_FORMAT, RecordError, RunRecord, content_hash, from_v1,
                              results_hash, run_name)

RUNS_DIR = "runs"
AGENTS_DIR = "agents"
#: What ``rlbam train`` wrote before the run store (format rlbam-run/1): refused by name.
V1_RECORD_FILE = "run.json"


@dataclass(frozen=True)
class RunSpec:
    """One run to make: a method, a mode, a seed, a protocol, and everything else that shapes it."""

    method: str
    mode: str
    seed: int
    config: dict[str, Any]  # the full, resolved run config (training + evaluation)
    protocol: str = "held-out"  # also inside config["train"], hence in the hash
    #: a run outside the main grid, e.g. ``tau30`` of the tau sweep (its setting is in config,
    #: hence in the hash); "" otherwise
    variant: str = ""

    @classmethod
    def of(cls, train: dict[str, Any], *, iterations: int, heldout: int, stress: bool, variant: str = "",
           draws: int = 0) -> RunSpec:
        """The spec of a run with training config ``train`` (``TrainConfig.to_dict()``), scored with
        ``iterations`` passes over the test set, ``heldout`` fresh scenes, (``stress``) the stress set
        and the first ``draws`` K further draws (docs/design.md#further-draws; 0: none, and no key)."""
        config = {"train": train, "iterations": iterations, "heldout": heldout, "stress": stress, "rlbam": __version__}
        if draws:
            config["draws"] = draws
        return cls(train["method"], train["mode"], train["seed"], config, train["protocol"], variant)

    @property
    def hash(self) -> str:
        return content_hash({"method": self.method, "mode": self.mode, "seed": self.seed, **self.config})

    @property
    def name(self) -> str:
        return run_name(self.method, self.mode, self.seed, self.protocol, self.variant)

    @property
    def filename(self) -> str:
        return f"{self.name}-{self.hash}.json"

    @property
    def stem(self) -> str:
        return f"{self.name}-{self.hash}"


def spec_of(record: RunRecord) -> RunSpec:
    """The spec a (read) record was made for."""
    return RunSpec(record.method, record.mode, record.seed, record.config, record.protocol, record.variant)


class RunStore:
    """The finished runs of one directory (``DIR/runs/*.json`` and their checkpoints)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.runs_dir = self.root / RUNS_DIR
        self.agents_dir = self.root / AGENTS_DIR
        #: Run files found damaged (path -> why); their runs count as not done.
        self.problems: dict[Path, str] = {}

    # -- where ------------------------------------------------------------------------------
    def path(self, spec: RunSpec) -> Path:
        """The run record of ``spec``."""
        return self.runs_dir / spec.filename

    def csv_path(self, spec: RunSpec) -> Path:
        return self.runs_dir / f"{spec.stem}.csv"

    def checkpoint_path(self, spec: RunSpec) -> Path:
        """Where a run's trained agent is kept (``agents/NAME-HASH.npz``)."""
        return self.agents_dir / f"{spec.stem}.npz"

    # -- reading ----------------------------------------------------------------------------
    def read(self, spec: RunSpec) -> RunRecord | None:
        """The stored record of ``spec`` (an ``rlbam-run/1`` study file converted), or None when
        there is none or it cannot be trusted (unreadable, not a run record, another config,
        results that do not match their hash; each such file is recorded in :attr:`problems`)."""
        return self._read(self.path(spec), spec.hash)

    def _read(self, path: Path, expected_hash: str | None) -> RunRecord | None:
        try:
            data = jsonio.load(path)
        except FileNotFoundError:
            return None
        except (OSError, jsonio.JsonError) as exc:
            return self._problem(path, getattr(exc, "strerror", None) or str(exc).removeprefix(f"{path}: "))
        if not isinstance(data, dict):
            return self._problem(path, f"not a run record (a JSON {type(data).__name__})")
        if data.get("format") not in (RUN_FORMAT, V1_FORMAT):
            return self._problem(path, f"format {data.get('format')!r}, expected {RUN_FORMAT!r}")
        if expected_hash is not None and data.get("hash") != expected_hash:
            return self._problem(path, "its config does not match its name (edited)")
        if data.get(RESULTS_HASH) != results_hash(data):
            return self._problem(path, "its results do not match their hash (edited or damaged)")
        try:
            if data["format"] == V1_FORMAT:
                data = from_v1(data, path)
            record = RunRecord.from_dict(data, path)  # every field there, of its type
        except (RecordError, KeyError) as exc:
            return self._problem(path, str(exc).removeprefix(f"{path}: "))
        self.problems.pop(path, None)
        return record

    def _problem(self, path: Path, reason: str) -> RunRecord | None:
        """Note why ``path`` does not count (its run is then not done): its callers return None."""
        self.problems[path] = reason
        return None

    def is_done(self, spec: RunSpec) -> bool:
        return self.read(spec) is not None

    def pending(self, specs: Iterable[RunSpec]) -> list[RunSpec]:
        return [s for s in specs if not self.is_done(s)]

    def records(self, specs: Iterable[RunSpec]) -> list[RunRecord]:
        """The stored records of the finished specs, in the specs' order."""
        out = []
        for spec in specs:
            record = self.read(spec)
            if record is not None:
                out.append(record)
        return out

    def stale(self, specs: Iterable[RunSpec]) -> list[Path]:
        """Run files in the directory that belong to none of ``specs`` (another config)."""
        wanted = {s.filename for s in specs}
        if not self.runs_dir.exists():
            return []
        return sorted(p for p in self.runs_dir.glob("*.json") if p.name not in wanted)

    def finished(self) -> list[tuple[RunSpec, RunRecord]]:
        """Every trusted record in the directory, whatever grid it belongs to (a file whose
        name is not its config's is a problem, as in :meth:`read`)."""
        out = []
        for path in sorted(self.runs_dir.glob("*.json")) if self.runs_dir.is_dir() else []:
            record = self._read(path, None)
            if record is None:
                continue
            spec = spec_of(record)
            if spec.filename != path.name:
                self._problem(path, "its config does not match its name (edited)")
                continue
            out.append((spec, record))
        return out

    def only(self) -> tuple[RunSpec, RunRecord]:
        """The one finished run of a training store (``rlbam train --out``): its spec and record.

        FileNotFoundError when it holds none; ValueError when it holds several (naming their
        checkpoints) or only an ``rlbam-run/1`` ``run.json`` (with the command that recreates it).
        """
        found = self.finished()
        if len(found) == 1:
            return found[0]
        if found:
            names = ", ".join(str(self.checkpoint_path(s)) for s, _ in found)
            raise ValueError(f"run: {self.root} holds {len(found)} runs; give one of their checkpoints: {names}")
        old = self.root / V1_RECORD_FILE
        if old.is_file():
            try:
                from_v1(jsonio.load(old), old)
            except (OSError, ValueError) as exc:  # RecordError is a ValueError
                raise ValueError(str(exc)) from None
        damaged = "; ".join(f"{p}: {why}" for p, why in sorted(self.problems.items()))
        raise FileNotFoundError(f"run: {self.root} holds no complete run"
                                + (f" ({damaged})" if damaged else "; did its training finish?"))

    def complete(self) -> bool:
        """Whether a finished run is here (a trusted record, its checkpoint beside it)."""
        return any(self.checkpoint_path(spec).is_file() for spec, _ in self.finished())

    def started(self) -> bool:
        """Whether any run was begun here (a record, a checkpoint or a series file)."""
        return any(d.is_dir() and any(d.iterdir()) for d in (self.runs_dir, self.agents_dir))

    # -- writing ----------------------------------------------------------------------------
    def save(self, spec: RunSpec, record: RunRecord, checkpoint: bytes | Any) -> Path:
        """The checkpoint (bytes, or a learner to ``save``), the per-episode CSV, then the record,
        each atomically: the record is the completion mark. Returns the record's path."""
        return self.saved(spec, record, checkpoint)[0]

    def saved(self, spec: RunSpec, record: RunRecord, checkpoint: bytes | Any) -> tuple[Path, RunRecord]:
        """:meth:`save`, and the record as :meth:`read` gives it back from its file (what a study's
        driver keeps), made from the JSON the file holds rather than by reading the file again."""
        path = self.checkpoint_path(spec)
        if isinstance(checkpoint, (bytes, bytearray)):
            atomic_write_bytes(path, bytes(checkpoint))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            checkpoint.save(path)
        atomic_write_text(self.csv_path(spec), record.training.csv())
        return self._write(spec, record)

    def write(self, spec: RunSpec, record: RunRecord) -> Path:
        """The record alone (atomically), with its results hash."""
        return self._write(spec, record)[0]

    def _write(self, spec: RunSpec, record: RunRecord) -> tuple[Path, RunRecord]:
        data = record.to_dict()
        if data["hash"] != spec.hash or data["name"] != spec.name:
            raise ValueError(f"record: {data['name']}-{data['hash']} is not the record of {spec.filename}")
        # through JSON and back first: the hash is of exactly what a reader will see (an
        # undefined figure, NaN, is null: docs/design.md#strict-json)
        data = jsonio.loads(jsonio.dumps(data, nonfinite="null"))
        data[RESULTS_HASH] = results_hash(data)
        # one line (compact): ~0.7 MB per 10,000 episodes, and its format is on its first line
        path = atomic_write_text(self.path(spec), jsonio.dumps(data, separators=(",", ":")) + "\n")
        # the file's JSON is `data`'s (JSON read back is a fixed point of dumps and loads: the
        # same keys, strings and floats), so the record read from it is the record of `data`
        self.problems.pop(self.path(spec), None)
        return path, RunRecord.from_dict(data, path)

    def remove(self, spec: RunSpec) -> None:
        """Forget a run: its record first (so it is never complete without its checkpoint), then the rest."""
        for path in (self.path(spec), self.csv_path(spec), self.checkpoint_path(spec)):
            path.unlink(missing_ok=True)


__all__ = ["AGENTS_DIR", "RUNS_DIR", "RunSpec", "RunStore", "spec_of"]
