"""The validation set the recommended policy is chosen on (docs/design.md#validation-set)."""

from __future__ import annotations

from collections import Counter

import pytest

from rlbam.agents.baselines import RuleBasedController
from rlbam.learning.validation_scores import validation_scores, weighted
from rlbam.world.data.draws import DRAW_SEEDS
from rlbam.world.hard_scenes import FACTOR_OF, HARD_RULES
from rlbam.world.training_scenes import HeldOutIndex, held_out_index, stratified_scenes
from rlbam.world.validation_scenes import (
    check_validation_seeds,
    set_composition,
    stress_person_shares,
    validation_states,
)

SMALL = {"draws": 1, "hard_per_rule": 6}


@pytest.fixture(scope="module")
def small():
    return validation_states(**SMALL)


def test_the_seeds_are_apart_from_every_pool_and_set():
    check_validation_seeds()  # the shipped seeds pass
    for clash in (0, 999_999, 1_000_003, 3_000_017, 4_000_037, DRAW_SEEDS[0]):
        with pytest.raises(ValueError, match="seed"):
            check_validation_seeds((clash,))


def test_no_state_is_a_test_stress_or_draw_state(small):
    assert not any(held_out_index().matches([s.scene for s in small]))


def test_no_state_is_in_a_training_pool(small):
    index = HeldOutIndex((s.id, s.scene) for s in small if s.scene.persons)
    assert not index.matched_names(stratified_scenes(400, seed=0))


def test_both_parts_hold_every_hard_factor(small):
    parts = Counter((s.part, s.factor) for s in small)
    for rule in HARD_RULES:
        assert parts[("hard", FACTOR_OF.get(rule, rule).replace("eam", "memory"))] == SMALL["hard_per_rule"]
    for factor in ("ea", "priority", "memory", "orientation", "distance", "object", "environment"):
        assert parts[("draws", factor)] > 0, factor


def test_the_weights_are_the_sets_labels():
    for name in ("test", "stress"):
        w = set_composition(name)
        assert sum(w.values()) == pytest.approx(1.0)
    assert "memory" not in set_composition("test") and set_composition("stress")["memory"] > 0
    assert sum(stress_person_shares().values()) == pytest.approx(1.0)
    perfect = {f: {"first_gaze_accuracy": 1.0} for f in set_composition("stress")}
    assert weighted(perfect, set_composition("stress")) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="memory"):
        weighted({"ea": {"first_gaze_accuracy": 1.0}}, set_composition("stress"))


def test_the_rule_based_controller_misses_memory_and_keeps_the_ties(small):
    # EA without memory with the ground truth's tie rules: every hard memory scene is lost (the
    # loser has the higher F + P at the winner's orientation level), every tie is won
    scores = validation_scores(RuleBasedController(), **SMALL)
    by = scores["by_factor"]
    assert by["priority"]["first_gaze_accuracy"] == 1.0 and by["distance"]["first_gaze_accuracy"] == 1.0
    assert by["memory"]["first_gaze_accuracy"] < 0.5
    assert scores["stress_like"] < scores["test_like"]
    assert validation_scores(RuleBasedController(), **SMALL) == scores  # the same seed, the same numbers
