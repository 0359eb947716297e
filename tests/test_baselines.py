"""The paper's baselines: chance level, the paper's rule-based controller (EA without memory) and
the S-only controller, on the drawn test set and the hand-built stress set."""

import json
from dataclasses import replace

import pytest
from typer.testing import CliRunner

from rlbam.agents import RandomPolicy, RuleBasedController, SOnlyController
from rlbam.cli import app
from rlbam.world.data import load_test_states
from rlbam.world.observation import encode_scene
from rlbam.learning.evaluation import baselines, evaluate
from rlbam.world.saliency import ground_truth
from rlbam.world.scene import TARGETS, Person, Scene


def test_random_policy_is_at_chance_level():
    result = evaluate(RandomPolicy(seed=0), iterations=20, seed=0)["overall"]
    assert result["episodes"] == 1020
    # 1,020 Bernoulli(1/8) draws: SD about 1 point, so 12.5 % +- 3 points is > 3 SD
    assert 0.095 < result["first_gaze_accuracy"] < 0.155
    assert result["success_rate"] > 0.99  # 50 random tries almost always hit once


def _memory_free(scene: Scene) -> Scene:
    """The scene without its elicited-attention memory: what the paper's controller scores."""
    return Scene(tuple(replace(p, eam=0.0) for p in scene.persons), scene.object, scene.gaze, scene.t)


@pytest.mark.parametrize("name", ["test", "stress"])
def test_rule_based_is_the_ea_argmax_without_memory(name):
    for s in load_test_states(name=name):
        obs = encode_scene(s.scene)
        assert RuleBasedController().act(obs) == ground_truth(_memory_free(s.scene)), s.id


def test_rule_based_misses_on_the_stress_set_only_memory_and_the_priority_ties_memory_breaks():
    per_state = evaluate(RuleBasedController(), iterations=2, seed=0, test_set="stress")["per_state"]
    deciders = {s.id: s.decided_by for s in load_test_states(name="stress")}
    missed = {state for state, row in per_state.items() if row["first_gaze_accuracy"] < 1}
    assert {deciders[s] for s in missed} == {"eam", "priority"}
    assert {s for s in deciders if deciders[s] == "eam"} <= missed  # it cannot see memory
    assert all(per_state[s]["first_gaze_accuracy"] == 1.0 for s in deciders if deciders[s] in ("orientation", "distance"))


def test_s_only_misses_exactly_the_stress_states_decided_by_priority_memory_or_orientation():
    per_state = evaluate(SOnlyController(), iterations=2, seed=0, test_set="stress")["per_state"]
    deciders = {s.id: s.decided_by for s in load_test_states(name="stress")}
    for state, row in per_state.items():
        expected = 0.0 if deciders[state] in ("priority", "eam", "orientation") else 1.0
        assert row["first_gaze_accuracy"] == expected, state


def test_s_only_ties_go_to_the_lower_slot_the_paper_controller_to_the_nearer_person():
    far_low = Person(slot=1, x=3.0, y=0.5, activity="idle")
    near_high = Person(slot=4, x=2.0, y=-0.5, activity="idle")
    obs = encode_scene(Scene((far_low, near_high)))
    assert TARGETS[SOnlyController().act(obs)] == "person1"
    assert TARGETS[RuleBasedController().act(obs)] == "person4"  # the EA ground truth


def test_rule_based_reads_orientation_and_cue_priority():
    away_speaker = Person(slot=1, x=2.0, y=0.0, activity="speaking", theta_deg=150)  # 100 + 100 + 0
    facing_gesture = Person(slot=2, x=2.0, y=1.0, activity="gesturing", theta_deg=0)  # 65 + 100 + 30
    assert TARGETS[RuleBasedController().act(encode_scene(Scene((away_speaker, facing_gesture))))] == "person1"
    turned = Person(slot=2, x=2.0, y=1.0, activity="speaking", theta_deg=60)  # 100 + 100 + 10
    assert TARGETS[RuleBasedController().act(encode_scene(Scene((away_speaker, turned))))] == "person2"


def test_same_seed_same_numbers_and_the_misses_are_listed():
    a, b = baselines(iterations=3, seed=7, heldout=50), baselines(iterations=3, seed=7, heldout=50)
    assert a == b
    assert {m["decided_by"] for m in a["controller_misses"]["rule-based-s"]["stress"]} == {"priority", "eam", "orientation"}
    assert {m["decided_by"] for m in a["controller_misses"]["rule-based"]["stress"]} == {"priority", "eam"}
    assert a["paper"] == {"random": 0.125, "rule-based": 0.942}
    for policy in a["policies"].values():
        assert policy["test_set"] == "test" and policy["stress"]["overall"]["episodes"] == 153


def test_cli_prints_the_table_beside_the_paper_and_writes_json(tmp_path):
    out = tmp_path / "b.json"
    result = CliRunner().invoke(app, ["baselines", "--iterations", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "rule-based" in result.output and "94.2%" in result.output and "12.5%" in result.output
    data = json.loads(out.read_text())
    assert set(data["policies"]) == {"random", "rule-based", "rule-based-s"}
    assert data["policies"]["random"]["overall"]["episodes"] == 102
    first = data["controller_misses"]["rule-based"]["stress"][0]["state"]
    assert first[:20] in result.output
