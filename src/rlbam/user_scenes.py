"""A lab's own scenes as a training and evaluation source: a JSON-lines file of scenes.

One scene (rlbam's scene JSON) per line, blank lines ignored. Loading is strict: a bad line
rejects the file with every bad line listed (line number, field, reason), since training on a
silently thinned set is not what the lab asked for. Each scene's target is its EA argmax under
the run's saliency profile (computed by the environment, :class:`~rlbam.envs.gaze.Trial`).

**The split** (docs/design.md#own-scenes): a scene goes to the held-out test part when
``sha256("<split_seed>:<its persons and object as JSON>")``, read as a number in [0, 1), is
below ``test_fraction`` (default 0.2). So the split depends on each scene's content and the
seed alone: the same file gives the same split on every machine, adding scenes never moves the
others, and identical scenes (a still stream's frames; ``t`` and ``gaze`` do not count) always
land on the same side, so no test scene is also trained on. Should one side come out empty,
the scene nearest the threshold moves over, so both parts hold at least one scene.

A run config names the file by path *and* its content hash (``sha256``): the study's hashed
store never reuses a result made from other scenes, and a run whose file has changed since
refuses to start rather than train on something else.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlbam.checks import check_int, check_number
from rlbam.scene import Scene, SceneError, parse_scene_json

TEST_FRACTION = 0.2
SPLIT_SEED = 0
SHOWN_ERRORS = 10  # bad lines listed in the error message (all are counted)
PARTS = ("train", "test", "all")


class SceneFileError(ValueError):
    """A scene file that cannot be used; the message lists its bad lines."""


@dataclass(frozen=True)
class SceneFile:
    """The scenes of a file, in file order, with their line numbers and the file's hash."""

    path: Path
    sha256: str
    scenes: tuple[Scene, ...]
    lines: tuple[int, ...]


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_scene_file(path: str | Path) -> SceneFile:
    """Every scene of a JSON-lines file; SceneFileError lists the bad lines."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneFileError(f"{path}: cannot read the scene file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneFileError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    scenes: list[Scene] = []
    lines: list[int] = []
    errors: list[str] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            scenes.append(parse_scene_json(line))
            lines.append(number)
        except SceneError as exc:
            errors.append(f"line {number}: {exc.field}: {exc.reason} (got {exc.value!r})")
    if errors:
        shown = "\n  ".join(errors[:SHOWN_ERRORS])
        more = f"\n  ... and {len(errors) - SHOWN_ERRORS} more" if len(errors) > SHOWN_ERRORS else ""
        raise SceneFileError(f"{path}: {len(errors)} bad line(s) of {len(errors) + len(scenes)}:\n  {shown}{more}")
    if not scenes:
        raise SceneFileError(f"{path}: holds no scenes (one scene JSON per line)")
    return SceneFile(path, hashlib.sha256(raw).hexdigest(), tuple(scenes), tuple(lines))


def _split_value(scene: Scene, split_seed: int) -> float:
    content = json.dumps({"persons": [p.to_dict() for p in scene.persons],
                          "object": scene.object.to_dict() if scene.object is not None else None},
                         sort_keys=True, separators=(",", ":"))
    digest = hashlib.sha256(f"{split_seed}:{content}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def split_indices(scenes: tuple[Scene, ...] | list[Scene], test_fraction: float = TEST_FRACTION,
                  split_seed: int = SPLIT_SEED) -> tuple[list[int], list[int]]:
    """Indices of the train and the test part (the module's rule)."""
    values = [_split_value(s, split_seed) for s in scenes]
    test = [i for i, u in enumerate(values) if u < test_fraction]
    train = [i for i, u in enumerate(values) if u >= test_fraction]
    if len(scenes) >= 2:
        if not test:  # the smallest value moves over, with its identical copies
            u = min(values)
            test, train = [i for i in train if values[i] == u], [i for i in train if values[i] != u]
        elif not train:
            u = max(values)
            train, test = [i for i in test if values[i] == u], [i for i in test if values[i] != u]
    return train, test


def check_split(test_fraction: Any, split_seed: Any) -> None:
    check_number("test_fraction", test_fraction, 0.0, 1.0, lo_open=True, hi_open=True)
    check_int("split_seed", split_seed, 0)


def scene_file_spec(path: str | Path, test_fraction: float = TEST_FRACTION, split_seed: int = SPLIT_SEED) -> dict[str, Any]:
    """What a run config records of a scene file (the env's ``scene_file`` setting); the file
    is loaded and checked here, so a bad file fails before any training starts."""
    check_split(test_fraction, split_seed)
    loaded = load_scene_file(path)
    if len(loaded.scenes) < 2:
        raise SceneFileError(f"{path}: holds {len(loaded.scenes)} scene; a train and a test part need at least 2")
    return {"path": str(Path(path).resolve()), "sha256": loaded.sha256, "test_fraction": float(test_fraction),
            "split_seed": int(split_seed)}


def load_part(spec: dict[str, Any], part: str) -> list[Scene]:
    """The ``train``, ``test`` or ``all`` scenes of a recorded scene file (its hash checked)."""
    if not isinstance(spec, dict) or not {"path", "sha256"} <= set(spec):
        raise ValueError(f"scene_file: must be a dict with path and sha256, as scene_file_spec gives (got {spec!r})")
    if part not in PARTS:
        raise ValueError(f"part: must be one of {', '.join(PARTS)} (got {part!r})")
    test_fraction = spec.get("test_fraction", TEST_FRACTION)
    split_seed = spec.get("split_seed", SPLIT_SEED)
    check_split(test_fraction, split_seed)
    loaded = load_scene_file(spec["path"])
    if loaded.sha256 != spec["sha256"]:
        raise SceneFileError(f"scene_file: {spec['path']} has changed since the run was configured "
                             f"(sha256 {spec['sha256'][:12]}..., now {loaded.sha256[:12]}...); "
                             "configure the run again with the file as it is now")
    if part == "all":
        return list(loaded.scenes)
    train, test = split_indices(loaded.scenes, test_fraction, split_seed)
    return [loaded.scenes[i] for i in (train if part == "train" else test)]
