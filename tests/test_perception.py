"""Perception noise (docs/design.md#perception-noise): what a Kinect would report, each source settable, zero = identity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlbam.world.perception import NOISE_SOURCES, PerceptionNoise
from rlbam.world.scene import ACTIVITIES, Person, Scene, SceneObject

PERSONS = (
    Person(slot=1, x=1.0, y=0.5, activity="speaking", theta_deg=10.0, eam=0.0),
    Person(slot=3, x=2.5, y=-1.0, activity="passive", theta_deg=-60.0, eam=35.0),
    Person(slot=5, x=0.8, y=0.1, activity="idle", theta_deg=178.0, eam=12.5),
)
SCENE = Scene(persons=PERSONS, object=SceneObject(1.5, 0.2), gaze="person3", t=2.0)
NO_OBJECT = Scene(persons=tuple(p for p in PERSONS if p.activity != "passive"), object=None, t=1.0)


def _draws(noise: PerceptionNoise, scene: Scene, n: int, seed: int = 0) -> list[Scene]:
    rng = np.random.default_rng(seed)
    return [noise.perceive(scene, rng) for _ in range(n)]


def test_zero_model_is_identity_and_draws_nothing() -> None:
    noise = PerceptionNoise()
    assert noise.is_zero
    rng = np.random.default_rng(3)
    before = rng.bit_generator.state
    assert noise.perceive(SCENE, rng) is SCENE
    assert rng.bit_generator.state == before
    assert not PerceptionNoise(miss_rate=0.1).is_zero


def test_miss_rate_one_drops_everybody_and_keeps_the_rest() -> None:
    seen = PerceptionNoise(miss_rate=1.0).perceive(SCENE, np.random.default_rng(0))
    assert seen.persons == ()
    assert (seen.object, seen.gaze, seen.t) == (SCENE.object, SCENE.gaze, SCENE.t)


def test_miss_rate_drops_that_share_of_persons() -> None:
    kept = sum(len(s.persons) for s in _draws(PerceptionNoise(miss_rate=0.3), SCENE, 2000))
    assert kept / (3 * 2000) == pytest.approx(0.7, abs=0.03)


def test_activity_confusion_one_changes_every_activity() -> None:
    with_object = _draws(PerceptionNoise(activity_confusion=1.0), SCENE, 400)
    for seen in with_object:
        assert all(p.activity != q.activity for p, q in zip(seen.persons, PERSONS))
    # Confusions are uniform over the other activities; passive only when there is an object.
    assert {p.activity for s in with_object for p in s.persons} == set(ACTIVITIES)
    without = _draws(PerceptionNoise(activity_confusion=1.0), NO_OBJECT, 400)
    got = {p.activity for s in without for p in s.persons}
    assert "passive" not in got and got == set(ACTIVITIES) - {"passive"}


def test_distance_sigma_is_radial_and_visible_in_the_statistics() -> None:
    sigma = 0.3
    seen = _draws(PerceptionNoise(distance_sigma_m=sigma), SCENE, 3000)
    p = PERSONS[1]  # 2.7 m away: clamping at the robot never matters
    errors = np.array([s.person(3).distance - p.distance for s in seen])
    assert abs(errors.mean()) < 0.03
    assert errors.std() == pytest.approx(sigma, rel=0.08)
    for s in seen[:200]:  # the bearing is kept, and nothing else changes
        q = s.person(3)
        assert q.azimuth_deg == pytest.approx(p.azimuth_deg, abs=1e-9)
        assert (q.activity, q.theta_deg, q.eam) == (p.activity, p.theta_deg, p.eam)
    near = _draws(PerceptionNoise(distance_sigma_m=5.0), SCENE, 300)
    assert all(q.distance > 0 for s in near for q in s.persons)


def test_orientation_sigma_wraps_and_is_visible_in_the_statistics() -> None:
    sigma = 20.0
    seen = _draws(PerceptionNoise(orientation_sigma_deg=sigma), SCENE, 3000)
    for slot, person in ((1, PERSONS[0]), (5, PERSONS[2])):
        thetas = np.array([s.person(slot).theta_deg for s in seen])
        assert np.all((thetas >= -180.0) & (thetas < 180.0))
        errors = (thetas - person.theta_deg + 180.0) % 360.0 - 180.0
        assert abs(errors.mean()) < 1.5
        assert errors.std() == pytest.approx(sigma, rel=0.08)
    # The person at 178 deg crosses the wrap to negative angles.
    assert any(s.person(5).theta_deg < 0 for s in seen)
    assert all(s.person(1).x == PERSONS[0].x for s in seen)


def test_noise_keeps_eam_and_gives_valid_scenes() -> None:
    noise = PerceptionNoise(miss_rate=0.2, distance_sigma_m=0.4, activity_confusion=0.5, orientation_sigma_deg=30.0)
    for seen in _draws(noise, SCENE, 300):
        assert Scene.from_json(seen.to_json()) == seen
        for p in seen.persons:
            assert p.eam == next(q.eam for q in PERSONS if q.slot == p.slot)
    assert noise.perceive(SCENE, np.random.default_rng(9)) == noise.perceive(SCENE, np.random.default_rng(9))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("miss_rate", -0.1), ("miss_rate", 1.5), ("activity_confusion", 2.0), ("activity_confusion", math.nan),
        ("distance_sigma_m", -0.01), ("distance_sigma_m", math.inf), ("orientation_sigma_deg", -5.0),
        ("orientation_sigma_deg", math.nan), ("miss_rate", True), ("distance_sigma_m", "0.1"),
    ],
)
def test_validation_names_field_and_value(field: str, value: object) -> None:
    with pytest.raises(ValueError) as info:
        PerceptionNoise(**{field: value})
    assert field in str(info.value) and repr(value) in str(info.value)


def test_boundary_values_are_allowed() -> None:
    noise = PerceptionNoise(miss_rate=1, activity_confusion=0.0, distance_sigma_m=0, orientation_sigma_deg=90)
    assert noise.miss_rate == 1.0 and isinstance(noise.miss_rate, float)


def test_with_only_isolates_one_source() -> None:
    full = PerceptionNoise(miss_rate=0.1, distance_sigma_m=0.2, activity_confusion=0.3, orientation_sigma_deg=15.0)
    for name in NOISE_SOURCES:
        only = full.with_only(name)
        assert getattr(only, name) == getattr(full, name)
        assert all(getattr(only, other) == 0.0 for other in NOISE_SOURCES if other != name)
    with pytest.raises(ValueError, match="lighting"):
        full.with_only("lighting")


def test_dict_round_trip_and_unknown_keys() -> None:
    noise = PerceptionNoise(miss_rate=0.05, orientation_sigma_deg=12.0)
    assert noise.to_dict() == {
        "miss_rate": 0.05, "distance_sigma_m": 0.0, "activity_confusion": 0.0, "orientation_sigma_deg": 12.0,
    }
    assert PerceptionNoise.from_dict(noise.to_dict()) == noise
    assert PerceptionNoise.from_dict({}) == PerceptionNoise()
    with pytest.raises(ValueError, match="blur"):
        PerceptionNoise.from_dict({"blur": 1.0})
    with pytest.raises(ValueError, match="miss_rate"):
        PerceptionNoise.from_dict({"miss_rate": 3})
