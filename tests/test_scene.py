"""Loading a scene refuses every malformed field by name, and round-trips what it accepts."""

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlbam.world.scene import ACTIVITIES, TARGETS, Scene, SceneError, iter_jsonl, parse_scene, read_jsonl, write_jsonl

GOOD = {
    "t": 1.5,
    "persons": [{"slot": 2, "x": 1.1, "y": 0.4, "theta_deg": 15, "activity": "speaking", "eam": 0.0}],
    "object": {"x": 0.9, "y": -0.5},
    "gaze": "environment",
}


def bad(**changes):
    doc = json.loads(json.dumps(GOOD))
    for path, value in changes.items():
        target = doc
        keys = path.split("__")
        for k in keys[:-1]:
            target = target[int(k)] if k.isdigit() else target[k]
        if value is KeyError:
            del target[keys[-1]]
        else:
            target[keys[-1]] = value
    return doc


def refused(doc):
    with pytest.raises(SceneError) as info:
        parse_scene(doc)
    return info.value


def test_the_spec_example_loads():
    scene = parse_scene(GOOD)
    assert scene.t == 1.5 and scene.gaze == "environment"
    (p,) = scene.persons
    assert (p.slot, p.activity, p.theta_deg) == (2, "speaking", 15.0)
    assert scene.person(2) is p and scene.person(1) is None
    assert scene.object is not None and math.isclose(scene.object.distance, math.hypot(0.9, 0.5))


def test_missing_field_is_named():
    err = refused(bad(persons__0__activity=KeyError))
    assert err.field == "persons[0].activity" and "missing" in str(err)
    assert refused(bad(persons=KeyError)).field == "persons"
    assert refused(bad(persons__0__x=KeyError)).field == "persons[0].x"


@pytest.mark.parametrize(
    "path,value,field",
    [
        ("persons__0__x", "1.0", "persons[0].x"),
        ("persons__0__y", True, "persons[0].y"),
        ("persons__0__slot", 2.0, "persons[0].slot"),
        ("persons__0__activity", 3, "persons[0].activity"),
        ("t", [1], "t"),
        ("object", 5, "object"),
        ("gaze", 7, "gaze"),
    ],
)
def test_wrong_type_is_named(path, value, field):
    err = refused(bad(**{path: value}))
    assert err.field == field
    assert repr(value) in str(err)


def test_unknown_activity_is_named():
    err = refused(bad(persons__0__activity="dancing"))
    assert err.field == "persons[0].activity" and err.value == "dancing"
    assert "speaking" in str(err)  # it lists what is accepted


def test_seventh_person_is_refused():
    doc = bad()
    doc["persons"] = [{"slot": i % 6 + 1, "x": 1.0 + i, "y": 0.0, "activity": "idle"} for i in range(7)]
    err = refused(doc)
    assert err.field == "persons" and "7" in str(err)


def test_duplicate_slot_is_named():
    doc = bad()
    doc["persons"].append({"slot": 2, "x": 3.0, "y": 1.0, "activity": "idle"})
    err = refused(doc)
    assert err.field == "persons[1].slot" and err.value == 2 and "duplicate" in str(err)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
@pytest.mark.parametrize("path", ["persons__0__x", "persons__0__theta_deg", "persons__0__eam", "object__y", "t"])
def test_nan_and_infinity_are_refused(path, value):
    err = refused(bad(**{path: value}))
    assert err.field == path.replace("__0__", "[0].").replace("__", ".")
    assert "finite" in str(err)


def test_slot_out_of_range_negative_eam_unknown_field_and_bad_gaze():
    assert refused(bad(persons__0__slot=7)).field == "persons[0].slot"
    assert refused(bad(persons__0__slot=0)).field == "persons[0].slot"
    assert refused(bad(persons__0__eam=-1)).field == "persons[0].eam"
    assert refused(bad(persons__0__activty="idle")).field == "persons[0].activty"
    assert refused(bad(gaze="person7")).field == "gaze"


def test_json_round_trip_and_jsonl_stream(tmp_path):
    scene = parse_scene(GOOD)
    assert Scene.from_json(scene.to_json()) == scene
    path = tmp_path / "s.jsonl"
    assert write_jsonl([scene, scene], path) == 2
    assert read_jsonl(path) == [scene, scene]
    assert not list(tmp_path.glob("*.part"))


def test_a_bad_line_in_a_stream_is_reported_with_its_number_and_the_stream_goes_on():
    lines = [json.dumps(GOOD), "{not json", "", json.dumps(bad(persons__0__x=float("nan"))), json.dumps(GOOD)]
    items = list(iter_jsonl(lines))
    assert [type(i).__name__ for i in items] == ["Scene", "SceneError", "SceneError", "Scene"]
    assert items[1].line == 2 and items[2].line == 4 and items[2].field == "persons[0].x"
    assert "line 4" in str(items[2])


def test_theta_is_wrapped_into_half_open_range():
    scene = parse_scene(bad(persons__0__theta_deg=190))
    assert scene.persons[0].theta_deg == -170.0


# -- property tests: any malformed scene is refused with a named field -------------------

finite = st.floats(-6, 6, allow_nan=False)
person = st.fixed_dictionaries(
    {
        "x": finite,
        "y": finite,
        "theta_deg": st.floats(-180, 180),
        "activity": st.sampled_from(ACTIVITIES),
        "eam": st.floats(0, 100),
    }
)


@st.composite
def scenes(draw):
    slots = draw(st.lists(st.integers(1, 6), unique=True, max_size=6))
    persons = [dict(draw(person), slot=s) for s in slots]
    obj = draw(st.none() | st.fixed_dictionaries({"x": finite, "y": finite}))
    return {"t": draw(st.floats(0, 1e4)), "persons": persons, "object": obj, "gaze": draw(st.sampled_from(TARGETS))}


CORRUPTIONS = [
    ("slot", st.sampled_from([0, 7, -1, 2.5, "1", None, True])),
    ("x", st.sampled_from([float("nan"), float("inf"), "1", None, [], True])),
    ("activity", st.text(max_size=8).filter(lambda s: s not in ACTIVITIES) | st.integers()),
    ("eam", st.sampled_from([-0.5, float("nan"), "0"])),
    ("theta_deg", st.sampled_from([float("-inf"), {}, "15"])),
]


@settings(max_examples=300, deadline=None)
@given(doc=scenes(), which=st.integers(0, len(CORRUPTIONS) - 1), data=st.data())
def test_every_malformed_person_field_is_refused_by_name(doc, which, data):
    if not doc["persons"]:
        doc["persons"] = [{"slot": 1, "x": 1.0, "y": 0.0, "activity": "idle"}]
    key, values = CORRUPTIONS[which]
    i = data.draw(st.integers(0, len(doc["persons"]) - 1))
    doc["persons"][i][key] = data.draw(values)
    with pytest.raises(SceneError) as info:
        parse_scene(doc)
    assert info.value.field == f"persons[{i}].{key}"


@settings(max_examples=200, deadline=None)
@given(doc=scenes())
def test_every_valid_scene_loads_and_round_trips(doc):
    scene = parse_scene(doc)
    assert len(scene.persons) == len(doc["persons"])
    assert Scene.from_json(scene.to_json()) == scene


def test_scenes_built_in_code_are_checked_too():
    from rlbam.world.scene import Person

    with pytest.raises(SceneError) as info:  # a seventh slot: only in a scene told it has more
        Scene((Person(slot=9, x=1.0, y=0.0, activity="idle"),))
    assert info.value.field == "slot"
    with pytest.raises(SceneError) as info:
        Person(slot=0, x=1.0, y=0.0, activity="idle")
    assert info.value.field == "slot"
    with pytest.raises(SceneError, match="activity"):
        Person(slot=1, x=1.0, y=0.0, activity="juggling")
    with pytest.raises(SceneError, match="finite"):
        Person(slot=1, x=float("nan"), y=0.0, activity="idle")
    a, b = Person(1, 1.0, 0.0, "idle"), Person(1, 2.0, 0.0, "idle")
    with pytest.raises(SceneError, match="duplicate slot"):
        Scene((a, b))


def test_an_in_range_angle_survives_parsing_exactly():
    scene = parse_scene(bad(persons__0__theta_deg=12.34))
    assert scene.persons[0].theta_deg == 12.34
