"""The hand-built stress set (51 states of exact ties and hard cases): counts, labels, coverage,
the expected targets, and the hard cases it keeps. The drawn default set: tests/test_data_draw.py."""

from __future__ import annotations

import json
import math
from collections import Counter
from itertools import combinations

import pytest

from rlbam.world.data import DECIDERS, PERSON_BUCKETS, TestState, TestStateError, load_test_states
from rlbam.world.saliency import PAPER, deciding_factor, ground_truth, object_saliency, ranking, reward_core
from rlbam.world.scene import ACTIVITIES, ENVIRONMENT, OBJECT, TARGETS

STATES = load_test_states(name="stress")
IDS = [s.id for s in STATES]


def rule_based(state: TestState) -> int:
    """The rule-based controller (docs/design.md#tabular-key): S = F + P(d) per person, the object's joint-attention
    value, the environment at 5; argmax, ties to the lower slot (lower action index)."""
    scene = state.scene
    scores = [(reward_core(p), p.slot - 1) for p in scene.persons]
    if scene.object is not None:
        scores.append((object_saliency(scene).ea, OBJECT))
    scores.append((PAPER.environment, ENVIRONMENT))
    return min((-round(value, 9), action) for value, action in scores)[1]


def test_exactly_51_states_with_unique_ids():
    assert len(STATES) == 51
    assert len(set(IDS)) == 51
    assert all(s.id.startswith(f"s{i:02d}-") for i, s in enumerate(STATES, start=1))


def test_named_loads_are_cached():
    assert load_test_states(name="stress") is STATES
    assert load_test_states() is load_test_states(name="test")
    with pytest.raises(ValueError, match="unknown set 'nope'"):
        load_test_states(name="nope")


@pytest.mark.parametrize("state", STATES, ids=IDS)
def test_expected_is_the_saliency_argmax(state):
    assert TARGETS[ground_truth(state.scene)] == state.expected
    assert state.expected_action == ground_truth(state.scene)


@pytest.mark.parametrize("state", STATES, ids=IDS)
def test_decided_by_is_the_deciding_factor(state):
    assert deciding_factor(state.scene) == state.decided_by


@pytest.mark.parametrize("state", STATES, ids=IDS)
def test_labels_match_the_scene(state):
    n = len(state.scene.persons)
    assert state.persons == {0: "nobody", 1: "1", 2: "2", 3: "3"}.get(n, "4-6")
    passive = [p for p in state.scene.persons if p.activity == "passive"]
    if state.scene.object is None:
        assert state.object == "none"
        assert not passive, "passive persons occur only with an object"
    else:
        assert state.object == ("attended" if passive else "unattended")
    assert state.scene.gaze == "environment"
    assert state.category and state.note


@pytest.mark.parametrize("state", STATES, ids=IDS)
def test_scene_is_physically_plausible(state):
    points = [(p.x, p.y) for p in state.scene.persons]
    if state.scene.object is not None:
        points.append((state.scene.object.x, state.scene.object.y))
    for x, y in points:
        assert 0.5 <= math.hypot(x, y) <= 6.0
        assert x > 0
    for a, b in combinations(points, 2):
        assert math.dist(a, b) >= 0.5


def test_bucket_counts_cover_everything():
    buckets = Counter(s.persons for s in STATES)
    assert set(buckets) == set(PERSON_BUCKETS)
    assert all(count >= 3 for count in buckets.values()), buckets
    sizes = Counter(len(s.scene.persons) for s in STATES)
    for n in (4, 5, 6):
        assert sizes[n] >= 1, f"no state with {n} persons"


def test_deciders_cover_everything():
    deciders = Counter(s.decided_by for s in STATES)
    assert set(deciders) == set(DECIDERS)
    assert all(deciders[d] >= 4 for d in DECIDERS), deciders
    assert 25 <= deciders["ea"] <= 35, deciders


def test_object_field_coverage_and_joint_attention():
    objects = Counter(s.object for s in STATES)
    assert set(objects) == {"none", "unattended", "attended"}
    attended = [s for s in STATES if s.object == "attended"]
    assert any(s.expected == "object" for s in attended), "the object never wins"
    assert any(s.expected != "object" for s in attended), "the object never loses"
    # An unattended object never wins, and an empty room (with or without an object) is the environment.
    assert all(s.expected != "object" for s in STATES if s.object != "attended")
    empty = [s for s in STATES if s.persons == "nobody"]
    assert all(s.expected == "environment" for s in empty)
    assert {s.object for s in empty} >= {"none", "unattended"}
    assert all(s.expected != "environment" for s in STATES if s.persons != "nobody")


def test_activity_zone_and_orientation_coverage():
    persons = [p for s in STATES for p in s.scene.persons]
    assert {p.activity for p in persons} == set(ACTIVITIES)
    assert {PAPER.zone(p.distance) for p in persons} == {"personal", "social", "public"}
    assert {PAPER.orientation_level(p.theta_deg) for p in persons} == {"facing", "turned", "away"}
    slots = Counter(p.slot for p in persons)
    assert set(slots) == set(range(1, 7))
    first_slots = {s.scene.persons[0].slot for s in STATES if s.scene.persons}
    assert len(first_slots) > 1, "persons always start in the same slot"
    winners = {s.expected for s in STATES}
    assert {f"person{i}" for i in range(1, 7)} <= winners


def test_zone_boundaries_are_exercised():
    distances = {p.distance for s in STATES for p in s.scene.persons}
    assert PAPER.personal_limit_m in distances  # exactly 1.2 m: social
    assert PAPER.social_limit_m in distances  # exactly 3.6 m: public


def _top_two(state):
    a, b = ranking(state.scene)[:2]
    return a, b


@pytest.mark.parametrize("state", [s for s in STATES if s.decided_by in ("priority", "distance")],
                         ids=lambda s: s.id)
def test_ties_are_exact(state):
    a, b = _top_two(state)
    assert round(a.ea, 9) == round(b.ea, 9)
    if state.decided_by == "priority":
        assert PAPER.cue_priority(a.cue) < PAPER.cue_priority(b.cue)
    else:
        assert PAPER.cue_priority(a.cue) == PAPER.cue_priority(b.cue)
        assert a.distance < b.distance
        if a.action < OBJECT and b.action < OBJECT:
            assert a.action < b.action, "in a distance tie the nearer person sits in the lower slot"


def test_entering_vs_speaking_tie_is_present():
    found = False
    for s in STATES:
        if s.decided_by != "priority":
            continue
        a, b = _top_two(s)
        if {a.cue, b.cue} == {"entering", "speaking"}:
            assert a.cue == "entering"
            assert PAPER.zone(a.distance) == PAPER.zone(b.distance)
            assert (a.o, a.eam) == (b.o, b.eam)
            found = True
    assert found


def test_eam_state_with_equal_idle_person():
    """A person whose cue just ended outranks an otherwise equal idle person."""
    found = False
    for s in STATES:
        if s.decided_by != "eam":
            continue
        winner = s.scene.person(s.expected_action + 1)
        for other in s.scene.persons:
            if other is winner or other.activity != winner.activity:
                continue
            if reward_core(other) == reward_core(winner) and other.eam < winner.eam:
                found = True
    assert found


@pytest.mark.parametrize("state", STATES, ids=IDS)
def test_rule_based_is_wrong_exactly_on_priority_eam_orientation(state):
    choice = rule_based(state)
    if state.decided_by in ("priority", "eam", "orientation"):
        assert choice != state.expected_action
    else:
        assert choice == state.expected_action


def test_rule_based_accuracy():
    right = sum(rule_based(s) == s.expected_action for s in STATES)
    wrong = sum(s.decided_by in ("priority", "eam", "orientation") for s in STATES)
    assert right == len(STATES) - wrong


# ------------------------------------------------------------------- the loader's errors


def _document():
    from importlib import resources

    return json.loads(resources.files("rlbam.world.data").joinpath("stress_states.json").read_text())


def test_custom_path_loads(tmp_path):
    doc = _document()
    doc["states"] = doc["states"][:3]
    path = tmp_path / "states.json"
    path.write_text(json.dumps(doc))
    states = load_test_states(path)
    assert [s.id for s in states] == IDS[:3]
    assert load_test_states(str(path)) == states


@pytest.mark.parametrize(
    "field, value, fragment",
    [
        ("decided_by", "luck", "decided_by"),
        ("persons", "7", "persons"),
        ("expected", "person9", "expected"),
        ("object", "attended", "object"),
        ("note", 3, "note"),
    ],
)
def test_broken_entry_names_state_and_field(tmp_path, field, value, fragment):
    doc = _document()
    doc["states"][4][field] = value
    sid = doc["states"][4]["id"]
    path = tmp_path / "states.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(TestStateError) as info:
        load_test_states(path)
    assert sid in str(info.value)
    assert fragment in str(info.value)
    assert info.value.state_id == sid


def test_broken_scene_names_state_and_scene_field(tmp_path):
    doc = _document()
    doc["states"][7]["scene"]["persons"][0]["x"] = "far"
    sid = doc["states"][7]["id"]
    path = tmp_path / "states.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(TestStateError, match=sid) as info:
        load_test_states(path)
    assert "scene.persons[0].x" in str(info.value)
    assert "far" in str(info.value)


def test_missing_field_and_duplicate_id(tmp_path):
    doc = _document()
    del doc["states"][2]["expected"]
    path = tmp_path / "states.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(TestStateError, match=f"{doc['states'][2]['id']}.*expected"):
        load_test_states(path)
    doc = _document()
    doc["states"][3]["id"] = doc["states"][2]["id"]
    path.write_text(json.dumps(doc))
    with pytest.raises(TestStateError, match="duplicate"):
        load_test_states(path)


def test_bad_document(tmp_path):
    path = tmp_path / "states.json"
    path.write_text("{not json")
    with pytest.raises(TestStateError, match="not valid JSON"):
        load_test_states(path)
    path.write_text(json.dumps({"version": 2, "states": []}))
    with pytest.raises(TestStateError, match="version"):
        load_test_states(path)
