"""A lab's own scenes as a training and evaluation source: a JSON-lines file of scenes.

One scene (rlbam's scene JSON) per line, blank lines ignored. Loading is strict: a bad line
rejects the file with every bad line listed (line number, field, reason), since training on a
silently thinned set is not what the lab asked for. Each scene's target is its EA argmax under
the run's saliency profile (computed by the environment, :class:`~rlbam.envs.gaze.Trial`).

**The split is by group** (docs/design.md#own-scenes): neighbouring 30 Hz frames of one person
walking are nearly the same observation, so splitting frame by frame puts the training frames,
nudged, into the test part. A line may carry a ``group`` (a stream, a recording, a lab visit:
a string or an integer); lines without one form groups of consecutive frames whose times rise
by at most ``group_gap_s`` (1 s) from one line to the next. A whole group goes to the held-out
test part when ``sha256("<split_seed>:<group key>")``, read as a number in [0, 1), is below
``test_fraction`` (default 0.2); the key is the ``group`` given, or the first frame's content
and time. So the split is the same on every machine, and adding a group never moves another.
A scene whose exact content occurs in more than one group (an empty room recorded twice) is
placed by its content instead (``sha256("<split_seed>:<persons and object as JSON>")``), so
identical scenes always land on one side. Should one side come out empty, the group nearest
the threshold moves over. Run configs made before the group split (no ``split`` key) keep the
frame-by-frame split they were trained with.

**The held-out check** (:func:`check_file_held_out`): no scene of the train part may equal a
test-part scene by content, nor come within ``OBS_TOLERANCE`` of one in every observation value
(the robot's view: :func:`rlbam.world.observation.encode_scene`); either is an error naming the lines.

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

from collections.abc import Sequence

import numpy as np

from rlbam.files import jsonio
from rlbam.files.checks import check_int, check_number
from rlbam.world.scene import Scene, SceneError, check_group, parse_scene, parse_scene_json

TEST_FRACTION = 0.2
SPLIT_SEED = 0
GROUP_GAP_S = 1.0  # consecutive frames at most this far apart in time form one group
SPLIT_RULE = "group"  # recorded in a run's scene_file spec; absent: the earlier frame-by-frame split
#: two observations (values in [0, 1]) nearer than this in every value are the same view: 0.01 is
#: 8 cm of distance; 30 Hz frames of a walking person differ by about 0.006
OBS_TOLERANCE = 0.01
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
    groups: tuple[str | None, ...] = ()  # each line's ``group``, None where it has none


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
    groups: list[str | None] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            scene, group = _parse_line(line)
            scenes.append(scene)
            groups.append(group)
            lines.append(number)
        except SceneError as exc:
            errors.append(f"line {number}: {exc.field}: {exc.reason} (got {exc.value!r})")
    if errors:
        shown = "\n  ".join(errors[:SHOWN_ERRORS])
        more = f"\n  ... and {len(errors) - SHOWN_ERRORS} more" if len(errors) > SHOWN_ERRORS else ""
        raise SceneFileError(f"{path}: {len(errors)} bad line(s) of {len(errors) + len(scenes)}:\n  {shown}{more}")
    if not scenes:
        raise SceneFileError(f"{path}: holds no scenes (one scene JSON per line)")
    return SceneFile(path, hashlib.sha256(raw).hexdigest(), tuple(scenes), tuple(lines), tuple(groups))


def _parse_line(line: str) -> tuple[Scene, str | None]:
    """A line's scene and its ``group`` (a string or an integer, kept as text), read strictly."""
    try:
        data = jsonio.loads(line)
    except jsonio.JsonError:
        return parse_scene_json(line), None  # raises the scene parser's own error for the line
    if not isinstance(data, dict) or "group" not in data:
        return parse_scene(data), None
    return parse_scene(data), check_group(data["group"])


def _content_json(scene: Scene) -> str:
    return json.dumps({"persons": [p.to_dict() for p in scene.persons],
                       "object": scene.object.to_dict() if scene.object is not None else None},
                      sort_keys=True, separators=(",", ":"))


def _hash_value(key: str, split_seed: int) -> float:
    digest = hashlib.sha256(f"{split_seed}:{key}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def _split_value(scene: Scene, split_seed: int) -> float:
    return _hash_value(_content_json(scene), split_seed)


def group_keys(scenes: Sequence[Scene], groups: Sequence[str | None] = (),
               gap_s: float = GROUP_GAP_S) -> list[str]:
    """Each scene's group key: ``group:NAME`` for a line with a ``group``; otherwise its run of
    consecutive lines without one whose times rise by more than 0 and at most ``gap_s`` per line,
    keyed by that run's first frame (content and time)."""
    groups = list(groups) or [None] * len(scenes)
    keys: list[str] = []
    current, previous = "", None
    starts: dict[str, int] = {}  # streams that begin alike (an empty room at t = 0) stay apart, in file order
    for scene, group in zip(scenes, groups):
        if group is not None:
            keys.append(f"group:{group}")
            previous = None
            continue
        if previous is None or not 0.0 < scene.t - previous <= gap_s:
            start = f"stream:{scene.t!r}:{_content_json(scene)}"
            starts[start] = starts.get(start, -1) + 1
            current = f"{start}#{starts[start]}"
        keys.append(current)
        previous = scene.t
    return keys


def split_indices(scenes: tuple[Scene, ...] | list[Scene], test_fraction: float = TEST_FRACTION,
                  split_seed: int = SPLIT_SEED, groups: Sequence[str | None] | None = None,
                  gap_s: float = GROUP_GAP_S) -> tuple[list[int], list[int]]:
    """Indices of the train and the test part by group (the module's rule); ``groups=None``: the
    earlier frame-by-frame split by content, for run configs made before the group split."""
    if groups is None:
        return _split_by(scenes, [_split_value(s, split_seed) for s in scenes], test_fraction)
    keys = group_keys(scenes, groups, gap_s)
    in_groups: dict[tuple, set[str]] = {}
    for scene, key in zip(scenes, keys):
        in_groups.setdefault(scene.content, set()).add(key)
    # a content seen in several groups goes by its content: identical scenes stay on one side
    units = [f"content:{_content_json(s)}" if len(in_groups[s.content]) > 1 else key for s, key in zip(scenes, keys)]
    return _split_by(scenes, [_hash_value(u, split_seed) for u in units], test_fraction)


def _split_by(scenes: Sequence[Scene], values: list[float], test_fraction: float) -> tuple[list[int], list[int]]:
    """Train and test indices from each scene's value in [0, 1); one side never empty."""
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


def check_split(test_fraction: Any, split_seed: Any, gap_s: Any = GROUP_GAP_S) -> None:
    check_number("test_fraction", test_fraction, 0.0, 1.0, lo_open=True, hi_open=True)
    check_int("split_seed", split_seed, 0)
    check_number("group_gap_s", gap_s, 0.0, finite=True)


def scene_file_spec(path: str | Path, test_fraction: float = TEST_FRACTION, split_seed: int = SPLIT_SEED,
                    gap_s: float = GROUP_GAP_S) -> dict[str, Any]:
    """What a run config records of a scene file (the env's ``scene_file`` setting); the file
    is loaded and checked here, so a bad file fails before any training starts."""
    check_split(test_fraction, split_seed, gap_s)
    loaded = load_scene_file(path)
    if len(loaded.scenes) < 2:
        raise SceneFileError(f"{path}: holds {len(loaded.scenes)} scene; a train and a test part need at least 2")
    train, test = split_indices(loaded.scenes, test_fraction, split_seed, loaded.groups, gap_s)
    if not train or not test:
        raise SceneFileError(f"{path}: its {len(loaded.scenes)} scenes make one group (one stream, or one `group`), "
                             "so a held-out test part cannot be split off; record more than one stream, or give "
                             "the lines `group`s")
    return {"path": str(Path(path).resolve()), "sha256": loaded.sha256, "test_fraction": float(test_fraction),
            "split_seed": int(split_seed), "split": SPLIT_RULE, "group_gap_s": float(gap_s)}


def load_part(spec: dict[str, Any], part: str) -> list[Scene]:
    """The ``train``, ``test`` or ``all`` scenes of a recorded scene file (its hash checked)."""
    if not isinstance(spec, dict) or not {"path", "sha256"} <= set(spec):
        raise ValueError(f"scene_file: must be a dict with path and sha256, as scene_file_spec gives (got {spec!r})")
    if part not in PARTS:
        raise ValueError(f"part: must be one of {', '.join(PARTS)} (got {part!r})")
    loaded, (train, test) = _split_of(spec)
    if part == "all":
        return list(loaded.scenes)
    return [loaded.scenes[i] for i in (train if part == "train" else test)]


def _split_of(spec: dict[str, Any]) -> tuple[SceneFile, tuple[list[int], list[int]]]:
    """The recorded file (its hash checked) and its train and test indices under the spec's rule."""
    test_fraction = spec.get("test_fraction", TEST_FRACTION)
    split_seed = spec.get("split_seed", SPLIT_SEED)
    gap_s = spec.get("group_gap_s", GROUP_GAP_S)
    check_split(test_fraction, split_seed, gap_s)
    loaded = load_scene_file(spec["path"])
    if loaded.sha256 != spec["sha256"]:
        raise SceneFileError(f"scene_file: {spec['path']} has changed since the run was configured "
                             f"(sha256 {spec['sha256'][:12]}..., now {loaded.sha256[:12]}...); "
                             "configure the run again with the file as it is now")
    groups = loaded.groups if spec.get("split") == SPLIT_RULE else None  # older configs: their frame split
    return loaded, split_indices(loaded.scenes, test_fraction, split_seed, groups, gap_s)


def near_observations(train: np.ndarray, test: np.ndarray, tolerance: float = OBS_TOLERANCE,
                      block: int = 512) -> list[tuple[int, int]]:
    """(test index, train index) of every test observation within ``tolerance`` of a train
    observation in every value (the nearest such train row; Chebyshev distance)."""
    found = []
    for start in range(0, len(test), block):
        chunk = test[start:start + block]
        # the largest per-value gap to every train row, in blocks so memory stays small
        dist = np.abs(chunk[:, None, :] - train[None, :, :]).max(axis=2) if len(train) else np.empty((len(chunk), 0))
        for k, row in enumerate(dist):
            if row.size and row.min() <= tolerance:
                found.append((start + k, int(row.argmin())))
    return found


def check_file_held_out(spec: dict[str, Any], profile: Any = None, tolerance: float = OBS_TOLERANCE) -> None:
    """Raise when a train-part scene equals a test-part scene by content, or its observation is
    within ``tolerance`` of one in every value (docs/design.md#own-scenes)."""
    from rlbam.world.observation import encode_scene
    from rlbam.world.saliency import PAPER

    loaded, (train, test) = _split_of(spec)
    prof = profile if profile is not None else PAPER
    scenes, lines = loaded.scenes, loaded.lines
    train_content = {scenes[i].content: i for i in train}
    same = [(i, train_content[scenes[i].content]) for i in test if scenes[i].content in train_content]
    near = same or [(test[a], train[b]) for a, b in near_observations(
        np.array([encode_scene(scenes[i], prof) for i in train]), np.array([encode_scene(scenes[i], prof) for i in test]),
        tolerance)]
    if near:
        how = "equal by content to" if same else f"within {tolerance:g} in every observation value of"
        pairs = ", ".join(f"line {lines[a]} ~ line {lines[b]}" for a, b in near[:SHOWN_ERRORS])
        more = f" and {len(near) - SHOWN_ERRORS} more" if len(near) > SHOWN_ERRORS else ""
        raise SceneFileError(f"scene_file: {spec['path']}: {len(near)} test-part scene(s) {how} a train-part scene "
                             f"({pairs}{more}): the held-out part would score training frames; give such lines one "
                             "`group` (a stream, a recording) so they land on one side")
