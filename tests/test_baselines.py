"""The paper's baselines on the 51 test states: chance level and the rule-based controller."""

import json

from typer.testing import CliRunner

from rlbam.agents import RandomPolicy, RuleBasedController
from rlbam.cli import app
from rlbam.data import load_test_states
from rlbam.observation import encode_scene
from rlbam.evaluation import baselines, evaluate
from rlbam.scene import TARGETS, Person, Scene


def test_random_policy_is_at_chance_level():
    result = evaluate(RandomPolicy(seed=0), iterations=20, seed=0)["overall"]
    assert result["episodes"] == 1020
    # 1,020 Bernoulli(1/8) draws: SD about 1 point, so 12.5 % +- 3 points is > 3 SD
    assert 0.095 < result["first_gaze_accuracy"] < 0.155
    assert result["success_rate"] > 0.99  # 50 random tries almost always hit once


def test_rule_based_misses_exactly_the_states_decided_by_priority_memory_or_orientation():
    per_state = evaluate(RuleBasedController(), iterations=2, seed=0)["per_state"]
    deciders = {s.id: s.decided_by for s in load_test_states()}
    for state, row in per_state.items():
        expected = 0.0 if deciders[state] in ("priority", "eam", "orientation") else 1.0
        assert row["first_gaze_accuracy"] == expected, state
    assert 0 < sum(r["first_gaze_accuracy"] < 1 for r in per_state.values()) < 51


def test_rule_based_ties_go_to_the_lower_slot_not_the_nearer_person():
    far_low = Person(slot=1, x=3.0, y=0.5, activity="idle")
    near_high = Person(slot=4, x=2.0, y=-0.5, activity="idle")
    obs = encode_scene(Scene((far_low, near_high)))
    assert TARGETS[RuleBasedController().act(obs)] == "person1"  # the EA ground truth is person4


def test_same_seed_same_numbers_and_the_misses_are_listed():
    a, b = baselines(iterations=3, seed=7), baselines(iterations=3, seed=7)
    assert a == b
    assert {m["decided_by"] for m in a["rule_based_misses"]} <= {"priority", "eam", "orientation"}
    assert a["paper"] == {"random": 0.125, "rule-based": 0.942}


def test_cli_prints_the_table_beside_the_paper_and_writes_json(tmp_path):
    out = tmp_path / "b.json"
    result = CliRunner().invoke(app, ["baselines", "--iterations", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "rule-based" in result.output and "94.2%" in result.output and "12.5%" in result.output
    data = json.loads(out.read_text())
    assert set(data["policies"]) == {"random", "rule-based"}
    assert data["policies"]["random"]["overall"]["episodes"] == 102
    first = data["rule_based_misses"][0]["state"]
    assert first[:20] in result.output
