"""Which kind of rlbam file a path is, so that a command given the wrong one can say what to do.

rlbam writes several files that look alike (``.npz`` checkpoints and policy files, ``.json``
records, directories of runs and studies). :func:`detect` tells them apart by content, never
raising; :func:`advice` is the sentence a command prints when it got another kind than it
takes ("run `rlbam export` first"). Numpy only.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlbam.agents.policy_file import FORMAT as POLICY_FORMAT
from rlbam.agents.policy_file import SET_FORMAT
from rlbam.files.run_record import RUN_FORMAT, V1_FORMAT  # the run records of a run store (and the older tag)

KINDS: dict[str, str] = {
    "missing": "does not exist",
    "run": "a training run directory (rlbam train --out)",
    "incomplete-run": "a training run directory whose training did not finish (no run record in runs/)",
    "study": "a study directory (rlbam study --out)",
    "checkpoint": "a training checkpoint (an agent's state: agents/*.npz of a run or a study)",
    "policy": f"an exported policy file ({POLICY_FORMAT} or {SET_FORMAT}, what rlbam run / ros / validate take)",
    "onnx": "an ONNX model (rlbam export --onnx)",
    "sb3": "a Stable-Baselines3 model (.zip)",
    "run-record": "a run record (runs/*.json of a run or a study)",
    "scenes": "a scene file (scene JSON, one per line)",
    "profile": "a saliency profile (TOML)",
    "other": "not a file rlbam writes",
}


@dataclass(frozen=True)
class FileKind:
    kind: str
    detail: str = ""  # e.g. the learner of a checkpoint

    @property
    def description(self) -> str:
        text = KINDS[self.kind]
        return f"{text}; {self.detail}" if self.detail else text


def _npz_kind(path: Path) -> FileKind:
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                return FileKind("other", "an .npz without rlbam's meta record")
            raw = data["meta"]
            text = bytes(raw).decode("utf-8") if raw.dtype == np.uint8 else str(raw[()])
    except Exception:  # noqa: BLE001  (any unreadable file is simply "other")
        return FileKind("other")
    try:
        meta = json.loads(text)
    except (ValueError, RecursionError):  # RecursionError: nested too deeply to parse
        return FileKind("other", "its meta record is not JSON")
    if not isinstance(meta, dict):
        return FileKind("other")
    if meta.get("format") in (POLICY_FORMAT, SET_FORMAT):
        return FileKind("policy", "the set network" if meta.get("format") == SET_FORMAT else "")
    from rlbam.agents.checkpoint import FORMAT as CHECKPOINT_FORMAT

    if meta.get("format") == CHECKPOINT_FORMAT:
        return FileKind("checkpoint", f"learner {meta.get('learner')}")
    if "agent" in meta:  # a checkpoint of the layout before rlbam-checkpoint/1
        return FileKind("checkpoint", f"learner {meta['agent']}")
    return FileKind("other")


def detect(path: str | Path) -> FileKind:
    """The kind of ``path`` (one of :data:`KINDS`); never raises."""
    path = Path(path)
    try:
        if not path.exists():
            return FileKind("missing")
        if path.is_dir():
            if (path / "study.json").is_file():
                return FileKind("study")
            from rlbam.files.run_store import RunStore

            store = RunStore(path)  # a training run's store (docs/design.md#run-records)
            if store.complete():
                return FileKind("run")
            if store.started():
                return FileKind("incomplete-run")
            if (path / "run.json").is_file():  # rlbam-run/1: the commands that read it say how to recreate it
                return FileKind("run", f"of format {V1_FORMAT}")
            return FileKind("other", "a directory without a run or a study")
        if not path.is_file():  # a FIFO would block the read below forever; a device may never end
            return FileKind("other", "not a regular file (a FIFO, a device or a socket)")
        with path.open("rb") as fh:
            head = fh.read(4)
        suffix = path.suffix.lower()
        if head == b"PK\x03\x04":
            try:
                with zipfile.ZipFile(path) as zf:
                    names = set(zf.namelist())
            except (zipfile.BadZipFile, OSError):
                return FileKind("other")
            if "meta.npy" in names or any(n.endswith(".npy") for n in names):
                return _npz_kind(path)
            if "policy.pth" in names and "data" in names:
                return FileKind("sb3")
            return FileKind("other", "a zip archive")
        if suffix == ".onnx":
            return FileKind("onnx")
        if suffix == ".toml":
            return FileKind("profile")
        if suffix in (".json", ".jsonl", ".ndjson"):
            with path.open("rb") as fh:
                first = fh.readline(1_000_000)
            try:
                data = json.loads(first)
            except (ValueError, RecursionError):
                return FileKind("other", "not JSON on its first line")
            if isinstance(data, dict) and data.get("format") in (RUN_FORMAT, V1_FORMAT):
                return FileKind("run-record")
            if isinstance(data, dict) and "persons" in data:
                return FileKind("scenes")
            return FileKind("other", "JSON rlbam does not recognise")
    except OSError as exc:
        return FileKind("other", f"unreadable ({exc.strerror or exc})")
    return FileKind("other")


def advice(path: str | Path, kind: FileKind, wanted: str) -> str:
    """What to do when a command that takes ``wanted`` ("policy", "agent", "run-or-study") got ``kind``."""
    p = str(path)
    a = {
        ("policy", "checkpoint"): f"run `rlbam export {p} --out policy.npz` first, "
                                  "then give policy.npz",
        ("policy", "run"): f"run `rlbam export {p} --out policy.npz` first, then give policy.npz",
        ("policy", "incomplete-run"): "its training did not finish; train it to the end, then `rlbam export` it",
        ("policy", "study"): "export one of its trained agents first: "
                             f"`rlbam export {p}/agents/NAME.npz --out policy.npz`",
        ("policy", "onnx"): "rlbam runs its numpy policy file, which also carries the saliency profile the "
                            "policy was trained with; write it from the same run with "
                            "`rlbam export RUN --out policy.npz` (the ONNX file is for other runtimes)",
        ("policy", "sb3"): f"convert it first: `rlbam export --from-sb3 {p} --out policy.npz`",
        ("policy", "run-record"): "a run record holds no weights; give its run directory to `rlbam export`",
        ("agent", "policy"): "it is exported already; `rlbam run --policy`, `rlbam validate --policy` and "
                             "`rlbam evaluate` take it",
        ("agent", "onnx"): "give the run directory (or its agents/*.npz) it was exported from",
        ("agent", "sb3"): f"give it to `rlbam export --from-sb3 {p} --out policy.npz`",
        ("agent", "study"): f"give one of its agents ({p}/agents/*.npz), or rebuild its report with `rlbam report {p}`",
        ("agent", "incomplete-run"): "its training did not finish (no run record in runs/); run `rlbam train` "
                                     "again with the same --out",
        ("agent", "run-record"): "give the run directory that holds it (its checkpoint is in agents/)",
        ("run-or-study", "checkpoint"): "give the run directory it belongs to (its record is in runs/)",
        ("run-or-study", "policy"): "give the run directory it was exported from",
        ("run-or-study", "incomplete-run"): "its training did not finish (no run record in runs/)",
    }.get((wanted, kind.kind))
    what = {"policy": "an exported policy file", "agent": "a training run directory or checkpoint",
            "run-or-study": "a training run directory or a study directory"}[wanted]
    text = f"{p} is {kind.description}, not {what}" if kind.kind != "missing" else f"{p} does not exist"
    return f"{text}: {a}" if a else text
