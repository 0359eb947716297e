"""The social scene: persons in slots 1..6, their cues and proxemics, the object, the gaze.

A scene holds at most ``max_persons`` persons (default :data:`MAX_PERSONS`, the paper's six);
a crowd scene is one built or parsed with a larger ``max_persons`` (docs/design.md#crowds-beyond-six).
Its targets are then ``person1..personN``, ``object`` (action N) and ``environment`` (N + 1).

A scene is one perceived frame (docs/design.md#the-scene). The same JSON format is the runtime's perception
input, the test-state file and the simulator's output::

    {"t": 1.5,
     "persons": [{"slot": 2, "x": 1.1, "y": 0.4, "theta_deg": 15,
                  "activity": "speaking", "eam": 0.0}],
     "object": {"x": 0.9, "y": -0.5},
     "gaze": "environment"}

The robot stands at the origin facing +x. ``theta_deg`` is the angle between the way the
person faces and the direction to the robot (0 = facing the robot). ``eam`` is the
elicited-attention memory. Loading never guesses: every malformed field raises
:class:`SceneError` naming the field and the value.
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rlbam.files import jsonio
from rlbam.files.atomic_io import atomic_write_text
from rlbam.files.checks import check_int, is_int, is_number

#: Activities a person can show. ``passive`` = looking at the object (joint attention).
ACTIVITIES: tuple[str, ...] = (
    "idle",
    "entering",
    "speaking",
    "gesturing",
    "leaving",
    "expression",
    "passive",
)
#: Kinect's limit, and so the number of person actions (paper, Eq. 2).
MAX_PERSONS = 6
#: The eight gaze targets; the action index is the position in this tuple (paper, Eq. 2).
TARGETS: tuple[str, ...] = tuple(f"person{i}" for i in range(1, MAX_PERSONS + 1)) + (
    "object",
    "environment",
)
OBJECT = MAX_PERSONS  # action index of the object
ENVIRONMENT = MAX_PERSONS + 1  # action index of the environment
N_ACTIONS = len(TARGETS)
#: The crowd extension's default N: the largest cast of the ``crowd`` scenario and the set
#: network's default capacity (docs/design.md#crowds-beyond-six).
CROWD_MAX_PERSONS = 12
#: No scene has more slots than this (a bound on memory, far beyond any tracker's crowd).
SLOT_LIMIT = 64


_slot_of = operator.attrgetter("slot")


@functools.lru_cache(maxsize=None)
def targets(max_persons: int = MAX_PERSONS) -> tuple[str, ...]:
    """The gaze targets of a scene of ``max_persons`` slots, in action order:
    ``person1..personN``, ``object``, ``environment`` (``targets(6)`` is :data:`TARGETS`)."""
    return tuple(f"person{i}" for i in range(1, max_persons + 1)) + ("object", "environment")


def check_max_persons(value: Any, name: str = "max_persons") -> int:
    """A scene capacity: an integer 1..SLOT_LIMIT (ValueError naming ``name`` otherwise)."""
    return check_int(name, value, 1, SLOT_LIMIT)

_PERSON_FIELDS = ("slot", "x", "y", "theta_deg", "activity", "eam")
# ``group`` names the stream a line of a scene file belongs to (a recording, a visit; what the
# held-out split keeps together, rlbam.world.user_scenes); it is checked here and not part of the
# scene, so every reader of scene files (training, `rlbam run --source`, render) takes such lines
_SCENE_FIELDS = ("t", "persons", "object", "gaze", "group")


class SceneError(ValueError):
    """A malformed scene. ``field`` is a JSON path such as ``persons[1].x``."""

    def __init__(self, field: str, value: Any, reason: str, line: int | None = None):
        self.field = field
        self.value = value
        self.reason = reason
        self.line = line
        where = f"line {line}: " if line is not None else ""
        super().__init__(f"{where}{field}: {reason} (got {_show(value)})")

    def at_line(self, line: int) -> SceneError:
        return SceneError(self.field, self.value, self.reason, line)


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


MISSING: Any = _Missing()


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def wrap_deg(angle: float) -> float:
    """The same angle in [-180, 180); an angle already there is kept exactly as it is (a
    parsed or perceived theta is never nudged by rounding)."""
    if -180.0 <= angle < 180.0:
        return angle
    return wrap_deg_mod(angle)


def wrap_deg_mod(angle: Any) -> Any:
    """``(angle + 180) % 360 - 180``: the angle in [-180, 180) by modular arithmetic, for a
    float or a numpy array alike. Unlike :func:`wrap_deg` it rounds an angle already in range
    (0.1 becomes 0.09999999999999432): the simulator's scripts and the env's gaze shifts, which
    wrap differences of angles (the short way round), have always used it as it is."""
    return (angle + 180.0) % 360.0 - 180.0


def target_index(name: str, max_persons: int = MAX_PERSONS) -> int:
    """Action index of a target name (``person3`` -> 2, ``object`` -> 6; with ``max_persons``
    N, ``object`` -> N)."""
    names = targets(max_persons)
    try:
        return names.index(name)
    except ValueError:
        raise SceneError("gaze", name, f"must be one of {', '.join(names)}") from None


class _Located:
    """Something at (x, y) in the robot frame: its distance and direction from the robot."""

    x: float
    y: float

    @property
    def distance(self) -> float:
        return math.hypot(self.x, self.y)

    @property
    def azimuth_deg(self) -> float:
        """Direction from the robot (0 = straight ahead, +y = left)."""
        return math.degrees(math.atan2(self.y, self.x))


@dataclass(frozen=True)
class Person(_Located):
    slot: int
    x: float
    y: float
    activity: str
    theta_deg: float = 0.0
    eam: float = 0.0

    def __post_init__(self) -> None:
        # Scenes built in code get the same guarantees as parsed ones (parsing names the
        # JSON path; this names the attribute).
        # The scene's capacity (6 unless told otherwise) is checked by Scene; here only the
        # bound of every capacity (docs/design.md#crowds-beyond-six).
        # (One expression for the common case first: the runtime's cue filter builds persons on
        # every frame, and the loop below costs more than the decision's policy.)
        isfinite = math.isfinite
        if type(self.slot) is int and 1 <= self.slot <= SLOT_LIMIT and self.activity in ACTIVITIES \
                and isfinite(self.x) and isfinite(self.y) and isfinite(self.theta_deg) and isfinite(self.eam) \
                and self.eam >= 0:
            return
        if not is_int(self.slot) or not 1 <= self.slot <= SLOT_LIMIT:
            raise SceneError("slot", self.slot, "must be an integer 1..6 (1..N in a scene of N slots)")
        if self.activity not in ACTIVITIES:
            raise SceneError("activity", self.activity, f"unknown activity; expected one of {', '.join(ACTIVITIES)}")
        for name in ("x", "y", "theta_deg", "eam"):
            if not math.isfinite(getattr(self, name)):
                raise SceneError(name, getattr(self, name), "must be finite (no NaN or infinity)")
        if self.eam < 0:
            raise SceneError("eam", self.eam, "must be >= 0")

    @property
    def target(self) -> str:
        return f"person{self.slot}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "slot": self.slot,
            "x": self.x,
            "y": self.y,
            "theta_deg": self.theta_deg,
            "activity": self.activity,
            "eam": self.eam,
        }


@dataclass(frozen=True)
class SceneObject(_Located):
    x: float
    y: float

    def to_dict(self) -> dict[str, Any]:
        return {"x": self.x, "y": self.y}


@dataclass(frozen=True)
class Scene:
    persons: tuple[Person, ...] = ()
    object: SceneObject | None = None
    gaze: str = "environment"
    t: float = 0.0
    #: How many person slots the scene has (the paper: 6; a crowd scene: N).
    max_persons: int = MAX_PERSONS
    _by_slot: dict[int, Person] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = self.max_persons
        if type(n) is not int or not 1 <= n <= SLOT_LIMIT:  # (the check's call only when it fails: every frame builds scenes)
            n = check_max_persons(n)
        persons = tuple(sorted(self.persons, key=_slot_of))
        if len(persons) > n:
            raise SceneError("persons", f"{len(persons)} persons", f"at most {n} persons (slots 1..{n})")
        if persons and persons[-1].slot > n:  # (sorted: the last has the largest slot)
            for p in persons:
                if p.slot > n:
                    raise SceneError("slot", p.slot, f"must be an integer 1..{n}")
        by_slot = {p.slot: p for p in persons}
        if len(by_slot) != len(persons):
            raise SceneError("persons", [p.slot for p in persons], "duplicate slot")
        names = targets(n)
        if self.gaze not in names:
            raise SceneError("gaze", self.gaze, f"must be one of {', '.join(names)}")
        object.__setattr__(self, "persons", persons)
        object.__setattr__(self, "_by_slot", by_slot)

    def person(self, slot: int) -> Person | None:
        return self._by_slot.get(slot)

    @property
    def targets(self) -> tuple[str, ...]:
        """This scene's gaze targets in action order (:func:`targets` of its capacity)."""
        return targets(self.max_persons)

    @property
    def object_action(self) -> int:
        return self.max_persons

    @property
    def environment_action(self) -> int:
        return self.max_persons + 1

    @property
    def gaze_index(self) -> int:
        return target_index(self.gaze, self.max_persons)

    def with_capacity(self, max_persons: int) -> Scene:
        """The same scene with ``max_persons`` slots (raises if a person does not fit)."""
        if max_persons == self.max_persons:
            return self
        return Scene(self.persons, self.object, self.gaze, self.t, max_persons)

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "persons": [p.to_dict() for p in self.persons],
            "object": self.object.to_dict() if self.object is not None else None,
            "gaze": self.gaze,
        }

    def to_json(self) -> str:
        return jsonio.dumps(self.to_dict(), separators=(",", ":"))

    @property
    def content(self) -> tuple:
        """What makes two scenes the same situation: the persons (slot, position, orientation,
        activity, memory) and the object. Time and the current gaze are left out; held-out
        checks compare scenes by this (docs/design.md#study-protocols)."""
        persons = tuple((p.slot, p.x, p.y, p.theta_deg, p.activity, p.eam) for p in self.persons)
        return persons, None if self.object is None else (self.object.x, self.object.y)

    @classmethod
    def from_dict(cls, data: Any, max_persons: int = MAX_PERSONS) -> Scene:
        return parse_scene(data, max_persons)

    @classmethod
    def from_json(cls, text: str, max_persons: int = MAX_PERSONS) -> Scene:
        return parse_scene_json(text, max_persons)


# ---------------------------------------------------------------------------- validation


def _number(data: dict[str, Any], key: str, path: str, default: Any = MISSING) -> float:
    value = data.get(key, default)
    if value is MISSING:
        raise SceneError(path, MISSING, "required field is missing")
    if not is_number(value):  # a JSON true is not a coordinate
        raise SceneError(path, value, "must be a number")
    if not math.isfinite(value):
        raise SceneError(path, value, "must be finite (no NaN or infinity)")
    return float(value)


def _check_keys(data: dict[str, Any], allowed: Iterable[str], path: str) -> None:
    allowed = tuple(allowed)
    for key in data:
        if key not in allowed:
            prefix = f"{path}." if path else ""
            raise SceneError(f"{prefix}{key}", data[key], f"unknown field; expected {', '.join(allowed)}")


def _parse_person(data: Any, i: int, max_persons: int = MAX_PERSONS) -> Person:
    path = f"persons[{i}]"
    if not isinstance(data, dict):
        raise SceneError(path, data, "must be an object")
    _check_keys(data, _PERSON_FIELDS, path)
    slot = data.get("slot", MISSING)
    if slot is MISSING:
        raise SceneError(f"{path}.slot", MISSING, "required field is missing")
    if not is_int(slot):
        raise SceneError(f"{path}.slot", slot, f"must be an integer 1..{max_persons}")
    if not 1 <= slot <= max_persons:
        raise SceneError(f"{path}.slot", slot, f"must be an integer 1..{max_persons}")
    activity = data.get("activity", MISSING)
    if activity is MISSING:
        raise SceneError(f"{path}.activity", MISSING, "required field is missing")
    if not isinstance(activity, str):
        raise SceneError(f"{path}.activity", activity, "must be a string")
    if activity not in ACTIVITIES:
        raise SceneError(f"{path}.activity", activity, f"unknown activity; expected one of {', '.join(ACTIVITIES)}")
    x = _number(data, "x", f"{path}.x")
    y = _number(data, "y", f"{path}.y")
    theta = _number(data, "theta_deg", f"{path}.theta_deg", 0.0)
    eam = _number(data, "eam", f"{path}.eam", 0.0)
    if eam < 0:
        raise SceneError(f"{path}.eam", data["eam"], "must be >= 0")
    return Person(slot=slot, x=x, y=y, activity=activity, theta_deg=wrap_deg(theta), eam=eam)


def check_group(group: Any) -> str:
    """A line's ``group`` as text: a non-empty string or an integer (``null`` is an error, not "no group")."""
    if isinstance(group, bool) or not isinstance(group, (str, int)) or (isinstance(group, str) and not group.strip()):
        raise SceneError("group", group, "must be a non-empty string or an integer (a stream, a recording, a visit)")
    return str(group)


def parse_scene(data: Any, max_persons: int = MAX_PERSONS) -> Scene:
    """Validate a decoded JSON document and build a :class:`Scene` of ``max_persons`` slots
    (default the paper's six; a crowd reader passes its N)."""
    max_persons = check_max_persons(max_persons)
    if not isinstance(data, dict):
        raise SceneError("scene", data, "must be a JSON object")
    _check_keys(data, _SCENE_FIELDS, "")
    if "group" in data:
        check_group(data["group"])
    t = _number(data, "t", "t", 0.0)
    raw_persons = data.get("persons", MISSING)
    if raw_persons is MISSING:
        raise SceneError("persons", MISSING, "required field is missing (use [] for an empty room)")
    if not isinstance(raw_persons, list):
        raise SceneError("persons", raw_persons, "must be a list")
    if len(raw_persons) > max_persons:
        raise SceneError("persons", f"{len(raw_persons)} persons", f"at most {max_persons} persons (slots 1..{max_persons})")
    persons: list[Person] = []
    seen: dict[int, int] = {}
    for i, raw in enumerate(raw_persons):
        person = _parse_person(raw, i, max_persons)
        if person.slot in seen:
            raise SceneError(f"persons[{i}].slot", person.slot, f"duplicate slot (also persons[{seen[person.slot]}])")
        seen[person.slot] = i
        persons.append(person)
    raw_object = data.get("object")
    obj = None
    if raw_object is not None:
        if not isinstance(raw_object, dict):
            raise SceneError("object", raw_object, "must be an object {x, y} or null")
        _check_keys(raw_object, ("x", "y"), "object")
        obj = SceneObject(_number(raw_object, "x", "object.x"), _number(raw_object, "y", "object.y"))
    gaze = data.get("gaze", "environment")
    names = targets(max_persons)
    if not isinstance(gaze, str) or gaze not in names:
        raise SceneError("gaze", gaze, f"must be one of {', '.join(names)}")
    return Scene(persons=tuple(persons), object=obj, gaze=gaze, t=t, max_persons=max_persons)


def parse_scene_json(text: str | bytes, max_persons: int = MAX_PERSONS) -> Scene:
    """A scene from JSON text, read strictly (docs/design.md#strict-json): duplicate keys,
    NaN, huge numbers, deep nesting and bad UTF-8 are :class:`SceneError` s too."""
    try:
        data = jsonio.loads(text)
    except jsonio.JsonError as exc:
        raise SceneError("scene" if exc.field == "document" else exc.field,
                         text[:60] if exc.value is None else exc.value, exc.reason) from None
    return parse_scene(data, max_persons)


class SceneFileError(SceneError):
    """A :class:`SceneError` of a file: the message starts with the file's name."""

    def __init__(self, path: str | Path, error: SceneError) -> None:
        super().__init__(error.field, error.value, error.reason, error.line)
        self.path = str(path)
        self.args = (f"{path}: {error}",)

    def __str__(self) -> str:
        return self.args[0]


def load_scene(path: str | Path, max_persons: int = MAX_PERSONS) -> Scene:
    """Read one scene from a JSON file; an error names the file."""
    try:
        return parse_scene_json(Path(path).read_bytes(), max_persons)
    except SceneError as exc:
        raise SceneFileError(path, exc) from None


def iter_jsonl(lines: Iterable[str], max_persons: int = MAX_PERSONS) -> Iterator[Scene | SceneError]:
    """Parse a JSON-lines stream, yielding a scene or the error of each non-blank line.

    Errors are yielded, not raised, so that a stream with one bad frame goes on.
    """
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            yield parse_scene_json(line, max_persons)
        except SceneError as exc:
            yield exc.at_line(number)


def read_jsonl(path: str | Path, max_persons: int = MAX_PERSONS) -> list[Scene]:
    """Read a whole JSON-lines file; the first malformed line raises (with its number)."""
    scenes = []
    with open(path, "rb") as handle:  # split on \n only (docs/design.md#strict-json)
        for number, line in enumerate(jsonio.read_lines(handle), start=1):
            if isinstance(line, jsonio.OverlongLine):
                raise SceneFileError(path, SceneError("scene", MISSING, line.reason, number))
            if not line.strip():
                continue
            try:
                scenes.append(parse_scene_json(line, max_persons))
            except SceneError as exc:
                raise SceneFileError(path, exc.at_line(number)) from None
    return scenes


def write_jsonl(scenes: Iterable[Scene], path: str | Path) -> int:
    """Write scenes as JSON lines, atomically (a reader never sees half a stream)."""
    lines = [scene.to_json() + "\n" for scene in scenes]
    atomic_write_text(path, "".join(lines))
    return len(lines)
