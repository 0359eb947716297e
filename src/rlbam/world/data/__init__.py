"""The test sets: 51 fixed scenes each, with the gaze target each must elicit.

Two sets ship (docs/design.md#test-sets): ``test``, the default, 51 frames drawn from the
simulator's scenarios by :mod:`rlbam.world.data.draw` (``test_states.json``), and ``stress``, the
hand-built set of exact ties and hard cases (``stress_states.json``). Each state is a fixed scene with the gaze target it must elicit and labels of what it tests::

    {"id": "s20-two-priority-entering-speaking", "category": "2 persons / priority tie",
     "persons": "2", "object": "none", "decided_by": "priority", "expected": "person5",
     "note": "...", "scene": {<a scene in rlbam's JSON format>}}

``persons`` is the count bucket (:data:`PERSON_BUCKETS`), ``object`` is ``none`` /
``unattended`` / ``attended`` (someone is ``passive``), ``decided_by`` is one of
:data:`DECIDERS` (what :func:`rlbam.world.saliency.deciding_factor` says decided the target).
Loading checks the structure and that the labels ``persons`` and ``object`` agree with the
scene; whether ``expected`` is the EA argmax is the tests' business (it depends on the
saliency profile). A malformed entry raises :class:`TestStateError` naming the state and field.

Inside layer 2 (:mod:`rlbam.world`): may import the rest of it and :mod:`rlbam.files`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from rlbam.files import jsonio
from rlbam.world.scene import TARGETS, Scene, SceneError, parse_scene

PERSON_BUCKETS: tuple[str, ...] = ("nobody", "1", "2", "3", "4-6")
DECIDERS: tuple[str, ...] = ("ea", "priority", "eam", "orientation", "distance")
OBJECT_STATES: tuple[str, ...] = ("none", "unattended", "attended")
#: The named test sets and their files.
TEST_SETS: dict[str, str] = {"test": "test_states.json", "stress": "stress_states.json"}
DEFAULT_SET = "test"

_FIELDS = ("id", "category", "persons", "object", "decided_by", "expected", "note", "scene")


class TestStateError(ValueError):
    """A malformed test-state file or entry. ``state_id`` is None for file-level errors."""

    __test__ = False

    def __init__(self, state_id: str | None, field: str, reason: str):
        self.state_id = state_id
        self.field = field
        self.reason = reason
        where = f"test state {state_id!r}" if state_id is not None else "test states"
        super().__init__(f"{where}: {field}: {reason}")


@dataclass(frozen=True)
class TestState:
    """One test state: a scene and the gaze target it must elicit."""

    __test__ = False  # not a pytest test class

    id: str
    category: str
    persons: str
    object: str
    decided_by: str
    expected: str
    note: str
    scene: Scene

    @property
    def expected_action(self) -> int:
        """Action index of the expected target (its position in TARGETS)."""
        return TARGETS.index(self.expected)


def person_bucket(count: int) -> str:
    """The ``persons`` label of a person count (0 -> nobody, 4..6 -> 4-6)."""
    if count == 0:
        return "nobody"
    if count <= 3:
        return str(count)
    return "4-6"


def object_state(scene: Scene) -> str:
    """``none`` (no object), ``attended`` (someone passive) or ``unattended``."""
    if scene.object is None:
        return "none"
    return "attended" if any(p.activity == "passive" for p in scene.persons) else "unattended"


def _text(entry: dict[str, Any], key: str, sid: str | None) -> str:
    if key not in entry:
        raise TestStateError(sid, key, "required field is missing")
    value = entry[key]
    if not isinstance(value, str) or not value.strip():
        raise TestStateError(sid, key, f"must be a non-empty string (got {value!r})")
    return value


def _choice(entry: dict[str, Any], key: str, sid: str, allowed: tuple[str, ...]) -> str:
    value = _text(entry, key, sid)
    if value not in allowed:
        raise TestStateError(sid, key, f"must be one of {', '.join(allowed)} (got {value!r})")
    return value


def _parse_state(entry: Any, index: int) -> TestState:
    if not isinstance(entry, dict):
        raise TestStateError(f"states[{index}]", "entry", f"must be an object (got {type(entry).__name__})")
    if "id" not in entry:
        raise TestStateError(f"states[{index}]", "id", "required field is missing")
    sid = _text(entry, "id", f"states[{index}]")
    for key in entry:
        if key not in _FIELDS:
            raise TestStateError(sid, key, f"unknown field; expected {', '.join(_FIELDS)}")
    category = _text(entry, "category", sid)
    persons = _choice(entry, "persons", sid, PERSON_BUCKETS)
    obj = _choice(entry, "object", sid, OBJECT_STATES)
    decided_by = _choice(entry, "decided_by", sid, DECIDERS)
    expected = _choice(entry, "expected", sid, TARGETS)
    note = _text(entry, "note", sid)
    if "scene" not in entry:
        raise TestStateError(sid, "scene", "required field is missing")
    try:
        scene = parse_scene(entry["scene"])
    except SceneError as exc:
        raise TestStateError(sid, f"scene.{exc.field}", f"{exc.reason} (got {exc.value!r})") from exc
    if person_bucket(len(scene.persons)) != persons:
        raise TestStateError(
            sid, "persons", f"{persons!r} does not match the scene's {len(scene.persons)} person(s)"
        )
    if object_state(scene) != obj:
        raise TestStateError(sid, "object", f"{obj!r} does not match the scene (it is {object_state(scene)!r})")
    if expected == "object" and scene.object is None:
        raise TestStateError(sid, "expected", "'object' but the scene has no object")
    if expected.startswith("person") and scene.person(TARGETS.index(expected) + 1) is None:
        raise TestStateError(sid, "expected", f"{expected!r} but that slot is empty")
    return TestState(
        id=sid,
        category=category,
        persons=persons,
        object=obj,
        decided_by=decided_by,
        expected=expected,
        note=note,
        scene=scene,
    )


def parse_test_states(data: Any) -> tuple[TestState, ...]:
    """Validate a decoded test-state document and build its states."""
    if not isinstance(data, dict):
        raise TestStateError(None, "document", "must be a JSON object with version, description, states")
    for key in data:
        if key not in ("version", "description", "states"):
            raise TestStateError(None, key, "unknown field; expected version, description, states")
    if data.get("version") != 1:
        raise TestStateError(None, "version", f"must be 1 (got {data.get('version')!r})")
    raw = data.get("states")
    if not isinstance(raw, list):
        raise TestStateError(None, "states", f"must be a list (got {type(raw).__name__})")
    states: list[TestState] = []
    seen: set[str] = set()
    for i, entry in enumerate(raw):
        state = _parse_state(entry, i)
        if state.id in seen:
            raise TestStateError(state.id, "id", "duplicate id")
        seen.add(state.id)
        states.append(state)
    return tuple(states)


def _read(text: str, source: str) -> tuple[TestState, ...]:
    try:
        data = jsonio.loads(text)
    except jsonio.JsonError as exc:
        raise TestStateError(None, source, str(exc)) from None
    return parse_test_states(data)


@functools.lru_cache(maxsize=len(TEST_SETS))
def _load_named(name: str) -> tuple[TestState, ...]:
    file = TEST_SETS[name]
    text = resources.files(__name__).joinpath(file).read_text(encoding="utf-8")
    return _read(text, file)


def check_set(name: str) -> str:
    """``name`` if it names a packaged test set; else a ValueError naming the choices."""
    if name not in TEST_SETS:
        raise ValueError(f"test set: unknown set {name!r}; expected one of {', '.join(TEST_SETS)}")
    return name


def load_test_states(path: str | Path | None = None, *, name: str = DEFAULT_SET) -> tuple[TestState, ...]:
    """The states of a file ``path``, or of the packaged set ``name`` (read once and cached)."""
    if path is None:
        return _load_named(check_set(name))
    path = Path(path)
    return _read(path.read_text(encoding="utf-8"), str(path))


__all__ = [
    "DECIDERS",
    "DEFAULT_SET",
    "TEST_SETS",
    "check_set",
    "OBJECT_STATES",
    "PERSON_BUCKETS",
    "TestState",
    "TestStateError",
    "load_test_states",
    "object_state",
    "parse_test_states",
    "person_bucket",
]
