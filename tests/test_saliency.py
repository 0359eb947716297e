"""Elicited-Attention saliency: the paper's tables, the tie rules, the memory, the profile."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlbam.world.saliency import (
    PAPER,
    saliencies,
    SaliencyProfile,
    deciding_factor,
    ea_vector,
    get_profile,
    ground_truth,
    ranking,
    reward_core,
    update_eam,
)
from rlbam.world.saliency import best as best_of
from rlbam.world.scene import ACTIVITIES, TARGETS, Person, Scene, SceneObject


def P(slot, x, activity="idle", theta=0.0, eam=0.0, y=0.0):
    return Person(slot=slot, x=x, y=y, activity=activity, theta_deg=theta, eam=eam)


def target(scene):
    return TARGETS[ground_truth(scene)]


def test_ea_adds_the_four_terms_of_eq_3():
    (top, *_) = ranking(Scene((P(1, 1.0, "speaking", theta=10, eam=20),)))
    assert (top.f, top.p, top.o, top.eam) == (100, 1000, 30, 20)
    assert top.ea == 1150


@pytest.mark.parametrize(
    "d,zone_value", [(0.5, 1000), (1.1999, 1000), (1.2, 100), (3.5999, 100), (3.6, 10), (5.5, 10)]
)
def test_hall_zones_at_their_limits(d, zone_value):
    assert PAPER.proxemics_value(d) == zone_value


@pytest.mark.parametrize("theta,o", [(0, 30), (-29.9, 30), (30, 10), (-89, 10), (90, 0), (179, 0)])
def test_orientation_levels(theta, o):
    assert PAPER.orientation_value(theta) == o


def test_gcs_is_table_i():
    assert {a: PAPER.gcs[a] for a in ("entering", "speaking", "gesturing", "leaving", "expression")} == {
        "entering": 100, "speaking": 100, "gesturing": 65, "leaving": 55, "expression": 45}
    assert PAPER.gcs["idle"] == PAPER.gcs["passive"] == 0


def test_empty_room_looks_at_the_environment_even_with_an_object():
    assert target(Scene()) == "environment"
    assert target(Scene(object=SceneObject(1.0, 0.5))) == "environment"
    assert ea_vector(Scene())[-1] == 5.0


def test_joint_attention_makes_the_object_win():
    obj = SceneObject(1.5, 0.0)
    scene = Scene((P(1, 2.0, "passive", y=1.0), P(3, 2.5, "passive", y=-1.0)), obj)
    ranked = ranking(scene)
    assert ranked[0].target == "object" and ranked[0].ea == 2 * (100 + 50) and ranked[0].attending == 2
    # the object counts only the persons who look at it
    scene = Scene((P(1, 2.0, "passive"), P(2, 0.6, "idle", y=0.5)), obj)
    assert target(scene) == "person2"


def test_ties_go_to_cue_priority_then_distance_then_slot():
    # entering and speaking are both worth 100: Table I's priority decides
    scene = Scene((P(1, 2.0, "speaking", y=0.5), P(4, 2.5, "entering", y=-0.5)))
    assert target(scene) == "person4" and deciding_factor(scene) == "priority"
    # same cue, same zone: the nearer one
    scene = Scene((P(2, 3.0, "gesturing", y=0.2), P(5, 2.0, "gesturing", y=-0.2)))
    assert target(scene) == "person5" and deciding_factor(scene) == "distance"
    # same everything but the slot
    scene = Scene((P(6, 2.0, "idle", y=1.0), P(3, 2.0, "idle", y=-1.0)))
    assert target(scene) == "person3" and deciding_factor(scene) == "slot"


def test_orientation_and_memory_decide_where_eq_4_alone_would_not():
    scene = Scene((P(1, 2.0, "idle", theta=120, y=0.5), P(2, 2.0, "idle", theta=5, y=-0.5)))
    assert target(scene) == "person2" and deciding_factor(scene) == "orientation"
    scene = Scene((P(1, 2.0, "idle", y=0.5), P(2, 2.0, "idle", eam=60, y=-0.5)))
    assert target(scene) == "person2" and deciding_factor(scene) == "eam"
    scene = Scene((P(1, 1.0, "idle"), P(2, 3.0, "speaking", y=1.0)))
    assert target(scene) == "person1" and deciding_factor(scene) == "ea"


def test_eam_keeps_an_ended_cue_for_about_a_second():
    eam, f_prev = 0.0, PAPER.gcs["speaking"]
    trace = []
    for _ in range(40):
        eam = update_eam(eam, f_prev, PAPER.gcs["idle"], PAPER.eam_decay)
        f_prev = PAPER.gcs["idle"]
        trace.append(eam)
    assert trace[0] == 100 and math.isclose(trace[1], 90) and math.isclose(trace[2], 81)
    assert all(a > b for a, b in zip(trace, trace[1:]))
    # one second at 30 Hz later the memory is worth less than the orientation term
    assert trace[29] < PAPER.orientation["facing"] < trace[5]
    # a cue that starts does not create memory
    assert update_eam(0.0, 0.0, 100.0) == 0.0


def test_reward_core_is_eq_4():
    assert reward_core(P(1, 0.8, "gesturing", theta=0, eam=50)) == 65 + 1000
    values = {PAPER.gcs[a] + PAPER.proxemics[z] for a in PAPER.priority for z in PAPER.proxemics}
    assert len(values) == 12  # entering and speaking share 100: 15 (cue, zone) pairs, 12 values


def test_a_swapped_profile_changes_the_target():
    scene = Scene((P(1, 0.9, "idle"), P(2, 2.0, "speaking", y=1.0)))
    assert target(scene) == "person1"  # personal space dominates in the paper's tables
    flat = SaliencyProfile(name="flat-proxemics", proxemics={"personal": 10, "social": 10, "public": 10})
    assert TARGETS[ground_truth(scene, flat)] == "person2"
    assert get_profile("paper") is PAPER
    with pytest.raises(ValueError, match="unknown profile 'nope'"):
        get_profile("nope")
    with pytest.raises(ValueError, match="gcs has no value for passive"):
        SaliencyProfile(name="x", gcs={a: 1.0 for a in ACTIVITIES if a != "passive"})


coord = st.floats(-8, 8, allow_nan=False)


@st.composite
def valid_scenes(draw):
    slots = draw(st.lists(st.integers(1, 6), unique=True, max_size=6))
    has_object = draw(st.booleans())
    acts = [a for a in ACTIVITIES if has_object or a != "passive"]
    persons = tuple(
        Person(s, draw(coord), draw(coord), draw(st.sampled_from(acts)), draw(st.floats(-180, 179.99)),
               draw(st.floats(0, 100)))
        for s in slots
    )
    obj = SceneObject(draw(coord), draw(coord)) if has_object else None
    return Scene(persons, obj)


@settings(max_examples=400, deadline=None)
@given(scene=valid_scenes())
def test_saliency_never_crashes_and_picks_a_present_best_target(scene):
    ranked = ranking(scene)
    best = ranked[0]
    assert best.present and all(best.ea >= r.ea - 1e-9 for r in ranked)
    assert ranked[-1].ea >= 0 and any(r.target == "environment" for r in ranked)
    goal = ground_truth(scene)
    assert goal == best.action == best_of(saliencies(scene)).action
    if goal < 6:
        assert scene.person(goal + 1) is not None
    if not scene.persons:
        assert TARGETS[goal] == "environment"
    assert deciding_factor(scene) in ("ea", "priority", "eam", "orientation", "distance", "slot")
