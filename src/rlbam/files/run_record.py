"""The run record: what one training run leaves behind, as typed data (docs/design.md#run-records).

``rlbam train --out`` and ``rlbam study`` write the same record (format ``rlbam-run/2``) into
the same store (:mod:`rlbam.files.run_store`). A record holds

* who the run is: its name, its config's hash, method, mode, seed, protocol, variant, config;
* :class:`Evaluation`: the greedy scores on the test set (``metrics``, ``by_persons``,
  ``by_decided_by``), the stress set (``stress``), fresh held-out scenes (``generalisation``)
  and, for the set network, its crowds (``crowd``), with how they were scored (``scoring``);
* :class:`TrainingRecord` (``training``): the run's totals and its per-episode series;
* :class:`Timing` (``timing``): wall time, throughput, peak memory (the only part that is not
  deterministic).

In the file the evaluation's blocks sit at the top level (``metrics``, ``stress``, ...), the
layout the statistics read. Files of the older format ``rlbam-run/1`` (two kinds under one tag)
are converted when they are a study's run files, and refused, naming the command that
recreates them, when they are a training run directory's ``run.json`` (:func:`from_v1`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from rlbam.files import jsonio

RUN_FORMAT = "rlbam-run/2"
#: The older tag: a study's run files and ``rlbam train``'s ``run.json`` shared it with two layouts.
V1_FORMAT = "rlbam-run/1"
#: The field of a run file holding the hash of the rest of it.
RESULTS_HASH = "results_hash"
#: The evaluation blocks of a record, at the top level of its file.
EVALUATION_BLOCKS = ("metrics", "by_persons", "by_decided_by", "generalisation", "stress", "crowd", "draws")


class RecordError(ValueError):
    """A run file that is not a run record this version reads (the message names the file)."""


def run_name(method: str, mode: str, seed: int, protocol: str, variant: str = "") -> str:
    """``dql-hab-s0-held-out`` (``mol-hab-tau30-s0-held-out`` for a variant): every run's name."""
    return f"{method}-{mode}{f'-{variant}' if variant else ''}-s{seed}-{protocol}"


def content_hash(config: dict[str, Any]) -> str:
    """A stable hash of a JSON-able config (key order does not matter)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def results_hash(record: dict[str, Any]) -> str:
    """The hash of a whole run record but its own ``results_hash`` (what was read back is
    what was written: JSON floats round-trip exactly)."""
    text = jsonio.dumps({k: v for k, v in record.items() if k != RESULTS_HASH}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass
class TrainingRecord:
    """A run's training: its totals, then its per-episode series (one entry per episode).

    ``thresholds`` (tau per episode) is kept when tau adapts (AHAB,
    docs/design.md#adaptive-habituation), None when it is fixed. Fields that a converted
    ``rlbam-run/1`` study file did not hold are None.
    """

    episodes: int
    steps_total: int
    successes: int
    success_rate: float
    recent_success_rate: float  # over the last 100 episodes
    mean_steps: float
    test_scene_episodes: int  # episodes whose scene was one of the 51 test states
    stress_in_pool: list[str]  # stress states that are also training scenes (docs/design.md#study-protocols)
    reset_episodes: int  # episodes with a habituation reset
    reset_episodes_test: int
    reset_episodes_fresh: int  # ... on fresh simulator scenes
    total_resets: int
    final_epsilon: float | None
    final_tau: int | None
    learner: dict[str, Any] | None  # the learner's own counters (Learner.training_totals: gradient steps)
    epsilons: list[float]  # epsilon at the episode's start
    thresholds: list[int] | None
    steps: list[int]
    success: list[bool]
    resets: list[int] | None
    test_scene: list[bool] | None
    returns: list[float] | None  # on the scalar reward (MOL's too)
    #: what the run trained on (docs/design.md#training-scenes): person counts, deciding factors,
    #: distinct frames and observations, the largest share of one frame; None in older records
    distribution: dict[str, Any] | None = None

    #: the per-episode series, in the order the CSV lists them
    SERIES = ("epsilons", "steps", "success", "thresholds", "resets", "test_scene", "returns")

    def series(self) -> dict[str, list]:
        """The per-episode series that the run has (what its CSV holds)."""
        return {k: getattr(self, k) for k in self.SERIES if getattr(self, k) is not None}

    def csv(self) -> str:
        """The per-episode series as CSV: an ``episode`` column (1-based), ``first_correct`` (the
        first decision was the goal: success in one step) after ``success``, then the others."""
        columns = self.series()
        columns["first_correct"] = [bool(ok) and n == 1 for ok, n in zip(self.success, self.steps)]
        names: list[str] = [k for k in ("epsilons", "steps", "success", "first_correct") if k in columns]
        names += [k for k in columns if k not in names]

        cells = [_cells(columns[k]) for k in names]
        rows = [",".join(["episode", *names])]
        rows += map(",".join, zip(map(str, range(1, len(self.steps) + 1)), *cells))  # 54 x 10,000 rows, at C speed
        return "\n".join(rows) + "\n"


def _cell(v: Any) -> str:
    return str(int(v)) if isinstance(v, bool) else repr(float(v)) if isinstance(v, float) else str(v)


def _cells(values: list[Any]) -> list[str]:
    """A CSV column's cells: a bool as 0/1, a float as its repr, anything else as str (:func:`_cell`),
    a whole column of one built-in type at once (the study writes 54 x 8 columns of 10,000)."""
    kinds = set(map(type, values))
    if kinds == {bool}:
        return ["1" if v else "0" for v in values]
    if kinds == {float}:
        return list(map(float.__repr__, values))
    if kinds == {int}:
        return list(map(int.__repr__, values))
    return list(map(_cell, values))


@dataclass
class Evaluation:
    """Greedy scores of the trained agent (``rlbam.learning.evaluation``), and how they were made."""

    metrics: dict[str, Any]  # the test set's overall scores
    by_persons: dict[str, Any]
    by_decided_by: dict[str, Any]
    generalisation: dict[str, Any] | None = None  # fresh held-out scenes (None: not scored)
    stress: dict[str, Any] | None = None  # the stress set (None: not scored)
    crowd: dict[str, Any] | None = None  # the set network's crowds (docs/design.md#crowds-beyond-six)
    scoring: dict[str, Any] | None = None  # iterations, seed, scenes, profile
    draws: dict[str, Any] | None = None  # the K further draws of 51 (docs/design.md#further-draws)

    @classmethod
    def from_summary(cls, summary: dict[str, Any], iterations: int) -> Evaluation:
        """From what ``evaluate_run_config`` (or the crowd evaluation) returns."""
        stress = summary.get("stress")
        return cls(
            metrics=summary["overall"], by_persons=summary["by_persons"], by_decided_by=summary["by_decided_by"],
            generalisation=summary.get("generalisation"),
            stress=None if stress is None else {k: stress[k] for k in ("overall", "by_persons", "by_decided_by")
                                                if k in stress},
            crowd=summary.get("crowd"), draws=summary.get("draws"),
            scoring={"iterations": iterations, "seed": summary.get("seed"), "scenes": summary.get("scenes"),
                     "profile": summary.get("profile")},
        )


@dataclass
class Timing:
    """Where the time went (the one part of a record that is not deterministic)."""

    wall_time_s: float
    steps_per_s: float | None
    episodes_per_s: float | None
    peak_memory_mb: float
    batched_with: int  # runs trained in the same lockstep batch
    evaluation_s: float | None = None


@dataclass
class RunRecord:
    """One finished run (format ``rlbam-run/2``); :meth:`to_dict` is its file's content."""

    name: str
    hash: str
    method: str
    mode: str
    seed: int
    protocol: str
    config: dict[str, Any]  # {"train": TrainConfig.to_dict(), "iterations", "heldout", "stress", "rlbam"}
    training: TrainingRecord
    timing: Timing
    evaluation: Evaluation | None = None
    variant: str = ""
    #: what computed the numbers: code version, numpy, BLAS library and kernel, torch, CPU
    #: (rlbam.reporting.provenance.run_provenance); machine-dependent, like the timing
    provenance: dict[str, Any] | None = None
    format: str = field(default=RUN_FORMAT)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": self.format, "name": self.name, "hash": self.hash, "method": self.method,
                               "mode": self.mode, "seed": self.seed, "protocol": self.protocol}
        if self.variant:
            out["variant"] = self.variant
        out["config"] = self.config
        evaluation = _fields(self.evaluation) if self.evaluation is not None else {}
        for key in EVALUATION_BLOCKS:
            if key not in ("crowd", "draws") or evaluation.get(key) is not None:
                out[key] = evaluation.get(key)
        out["scoring"] = evaluation.get("scoring")
        out["training"] = _fields(self.training)
        out["timing"] = _fields(self.timing)
        if self.provenance is not None:
            out["provenance"] = self.provenance
        return out

    @classmethod
    def from_dict(cls, data: Any, source: str | Path = "record") -> RunRecord:
        """A record from its file's content; :class:`RecordError` naming ``source`` and the field."""
        if not isinstance(data, dict):
            raise RecordError(f"{source}: not a run record (a JSON {type(data).__name__})")
        if data.get("format") != RUN_FORMAT:
            raise RecordError(f"{source}: format {data.get('format')!r}, expected {RUN_FORMAT!r}")
        if "config" in data and not isinstance(data["config"], dict):
            raise RecordError(f"{source}: not a run record (config: not an object)")
        try:
            evaluation = None
            if data.get("metrics") is not None:
                blocks: dict[str, Any] = {k: data.get(k) for k in (*EVALUATION_BLOCKS, "scoring")}
                evaluation = Evaluation(**blocks)
            return cls(name=data["name"], hash=data["hash"], method=data["method"], mode=data["mode"],
                       seed=data["seed"], protocol=data["protocol"], config=data["config"],
                       training=_typed(TrainingRecord, data["training"], "training"),
                       timing=_typed(Timing, data["timing"], "timing"), evaluation=evaluation,
                       variant=data.get("variant", ""), provenance=data.get("provenance"))
        except KeyError as exc:
            raise RecordError(f"{source}: not a run record (no field {exc})") from None
        except (TypeError, ValueError) as exc:
            raise RecordError(f"{source}: not a run record ({exc})") from None


def value_at(record: Any, path: str) -> Any:
    """The value at a dotted field path of a record, e.g. ``training.mean_steps`` or
    ``evaluation.metrics.success_rate``: a record part's field by its name, an evaluation
    block's entry by its key; None where a step is missing (an unscored run, an older record)."""
    value = record
    for name in path.split("."):
        if isinstance(value, dict):
            value = value.get(name)
        elif is_dataclass(value) and not isinstance(value, type) and name in _field_names(type(value)):
            value = getattr(value, name)
        else:
            return None
    return value


def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in fields(cls))


def _fields(obj: Any) -> dict[str, Any]:
    """A record part's fields as a dict, sharing its values (they are JSON data already).
    Not ``dataclasses.asdict``: its deep copy of the 10,000-entry series cost the study's driver
    about 0.1 s per run."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


def _typed(cls: type, block: Any, where: str) -> Any:
    if not isinstance(block, dict):
        raise ValueError(f"{where}: not an object")
    names = [f.name for f in fields(cls)]
    missing = [n for n in names if n not in block and not _has_default(cls, n)]
    if missing:
        raise ValueError(f"no field {where}.{missing[0]}")
    return cls(**{n: block[n] for n in names if n in block})


def _has_default(cls: type, name: str) -> bool:
    from dataclasses import MISSING

    f = next(f for f in fields(cls) if f.name == name)
    return f.default is not MISSING or f.default_factory is not MISSING


# ----------------------------------------------------------------------------- rlbam-run/1

def from_v1(data: dict[str, Any], source: str | Path) -> dict[str, Any]:
    """An ``rlbam-run/1`` file's content as a v2 record's (a study's run file), or
    :class:`RecordError` naming the file and the command that recreates it (``rlbam train``'s
    ``run.json``: its layout predates the run store).

    The caller has checked the v1 file's own results hash. What v1 study files did not keep
    (final epsilon and tau, the learner's counters, the resets, test-scene and return series)
    is None; successes and the recent success rate are counted from the success series.
    """
    if "training" not in data:  # rlbam train's run.json of before the run store
        raise RecordError(f"{source}: a run record of format {V1_FORMAT!r} written by an older rlbam train; "
                          f"recreate the run with: {_train_command(data.get('config'), Path(source).parent)}")
    t = dict(data["training"])
    success = list(t.get("success") or [])
    t.setdefault("successes", int(sum(bool(s) for s in success)))
    t.setdefault("recent_success_rate", sum(bool(s) for s in success[-100:]) / len(success[-100:]) if success else 0.0)
    for key in ("final_epsilon", "final_tau", "learner", "resets", "test_scene", "returns"):
        t.setdefault(key, None)
    timing = dict(data.get("timing") or {})
    if "wall_time_s" in t:  # some v1 study files kept their wall time with the training
        timing.setdefault("wall_time_s", t.pop("wall_time_s"))
    for key in ("wall_time_s", "peak_memory_mb"):
        timing.setdefault(key, 0.0)
    for key in ("steps_per_s", "episodes_per_s", "evaluation_s"):
        timing.setdefault(key, None)
    timing.setdefault("batched_with", 1)
    out = {k: v for k, v in data.items() if k not in (RESULTS_HASH, "training", "timing")}
    out.update(format=RUN_FORMAT, training=t, timing=timing, scoring=None,
               name=run_name(data["method"], data["mode"], data["seed"], data["protocol"], data.get("variant", "")))
    return out


def _train_command(config: Any, out: Path) -> str:
    c = config if isinstance(config, dict) else {}
    parts = ["rlbam train"]
    for key, option in (("method", "--method"), ("mode", "--mode"), ("seed", "--seed"), ("episodes", "--episodes"),
                        ("protocol", "--protocol")):
        if c.get(key) is not None:
            parts.append(f"{option} {c[key]}")
    parts.append(f"--out {out} --force")
    return " ".join(parts)


__all__ = ["EVALUATION_BLOCKS", "RESULTS_HASH", "RUN_FORMAT", "V1_FORMAT", "Evaluation", "RecordError", "RunRecord",
           "Timing", "TrainingRecord", "content_hash", "from_v1", "results_hash", "run_name", "value_at"]
