"""The default test set, drawn from the simulator (docs/design.md#test-sets): the script
regenerates the shipped file, the composition is the one written down, nothing is a near-tie,
and no state is ever a training scene."""

from __future__ import annotations

from collections import Counter
from importlib import resources

import pytest

from rlbam.world.data import load_test_states
from rlbam.world.data.draw import OBJECT_TARGETS, PERSON_COUNTS, SCENARIOS_FOR, TEST_SET_SEED, cells, draw, main, near_tie, render
from rlbam.envs.gaze import GazeEnv, Trial, check_held_out, states_in_pool
from rlbam.world.saliency import deciding_factor, ground_truth
from rlbam.world.scene import TARGETS, Person, Scene, SceneObject
from rlbam.world.simulator import SCENARIOS
from rlbam.study.grid import build_config
from rlbam.learning.training import TrainConfig, make_env

STATES = load_test_states()


def test_the_script_regenerates_the_shipped_file_exactly(tmp_path):
    shipped = resources.files("rlbam.world.data").joinpath("test_states.json").read_text(encoding="utf-8")
    assert render(draw()) == shipped
    out = tmp_path / "t.json"
    assert main(["--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == shipped
    assert main(["--out", str(out), "--check"]) == 0
    out.write_text(shipped.replace('"person1"', '"person2"', 1), encoding="utf-8")
    assert main(["--out", str(out), "--check"]) == 1


def test_composition_is_the_one_written_down():
    assert sum(PERSON_COUNTS.values()) == len(STATES) == len(cells()) == 51
    counts = Counter(len(s.scene.persons) for s in STATES)
    assert dict(counts) == PERSON_COUNTS
    scenarios = Counter(s.category.split(" / ")[1] for s in STATES)
    assert set(scenarios) == set(SCENARIOS)  # every scenario is covered
    for s in STATES:
        n, scenario = len(s.scene.persons), s.category.split(" / ")[1]
        assert scenario in SCENARIOS_FOR[n]
    assert sum(s.expected == "object" for s in STATES) >= OBJECT_TARGETS
    assert all(s.scene.object is not None for s in STATES if not s.scene.persons)


def test_expected_targets_are_the_ea_argmax_and_none_is_a_near_tie():
    for s in STATES:
        assert TARGETS[ground_truth(s.scene)] == s.expected, s.id
        assert deciding_factor(s.scene) == s.decided_by, s.id
        assert not near_tie(s.scene), s.id
    assert len({s.scene.content for s in STATES}) == 51


def test_near_ties_are_recognised():
    a = Person(slot=1, x=2.0, y=0.0, activity="idle", eam=0.5)  # memory under one point decides
    b = Person(slot=2, x=2.5, y=0.5, activity="idle")
    assert near_tie(Scene((a, b)))
    close = Person(slot=2, x=2.1, y=0.0, activity="idle")  # exact tie, distances 0.1 m apart
    assert near_tie(Scene((Person(slot=1, x=2.0, y=0.0, activity="idle"), close)))
    far = Person(slot=2, x=3.0, y=0.0, activity="idle")  # exact tie, a clear distance
    assert not near_tie(Scene((Person(slot=1, x=2.0, y=0.0, activity="idle"), far)))


def test_under_held_out_no_test_state_is_in_any_training_pool_of_the_quick_study():
    config = build_config("quick", protocol=("held-out", "seen"))
    for spec in config.specs():
        train = TrainConfig.from_dict(spec.config["train"])
        env = make_env(train)  # raises under held-out if the pool holds a test state
        found = states_in_pool(env.trials, "test")
        if train.protocol == "held-out":
            assert found == [] and {t.source for t in env.trials} == {"sim"}
        else:
            assert len(found) == 51  # the seen protocol trains on them: that is its point


def test_a_pool_holding_a_test_state_is_refused():
    trials = list(GazeEnv("sim", sim_frames=50).trials) + [Trial.of(STATES[30].scene)]
    with pytest.raises(ValueError, match=f"held-out protocol: .*{STATES[30].id}"):
        check_held_out(trials)
    check_held_out(trials[:-1])


def test_stress_states_in_a_pool_are_counted_not_refused():
    result_env = make_env(TrainConfig(method="vql", episodes=1))
    assert states_in_pool(result_env.trials, "stress") == ["s01-empty-room"]  # the empty room, no object


def test_different_seeds_get_different_pools_and_the_same_seed_the_same():
    pools = {}
    for seed in (0, 1, 2):
        env = make_env(TrainConfig(method="vql", seed=seed, episodes=1))
        pools[seed] = [t.scene.content for t in env.trials]
    assert pools[0] != pools[1] != pools[2]
    shared = set(pools[0]) & set(pools[1])
    assert all(not persons for persons, _ in shared)  # only empty rooms without an object repeat
    again = make_env(TrainConfig(method="vql", seed=1, episodes=1))
    assert [t.scene.content for t in again.trials] == pools[1]


def test_run_seeds_stay_below_the_test_set_seed_space():
    with pytest.raises(ValueError, match="seed: must be an integer >= 0 and < 1,000,000"):
        TrainConfig(seed=TEST_SET_SEED)
    with pytest.raises(ValueError, match="env.sim_seed"):
        TrainConfig(env={"sim_seed": 3})
    with pytest.raises(ValueError, match="protocol 'held-out' trains on sim"):
        TrainConfig(scenes="test")
    assert TrainConfig(protocol="seen").scenes == "mix"


def test_scene_content_ignores_time_and_gaze():
    obj = SceneObject(1.0, 0.5)
    a = Scene((Person(slot=1, x=1.0, y=0.0, activity="idle"),), obj, gaze="person1", t=3.0)
    b = Scene((Person(slot=1, x=1.0, y=0.0, activity="idle"),), obj, gaze="environment", t=0.0)
    c = Scene((Person(slot=1, x=1.0, y=0.0, activity="speaking"),), obj)
    assert a.content == b.content != c.content


def test_held_out_runs_are_deterministic_per_seed():
    from rlbam.learning.training import train

    def record(seed):
        from rlbam.learning.training import train_spec

        result = train(TrainConfig(method="vql", mode="hab", seed=seed, episodes=80))
        r = result.record(train_spec(result.config, evaluate=False)).to_dict()
        r.pop("timing")
        return r

    a, b, c = record(5), record(5), record(6)
    assert a == b and a != c
    assert a["config"]["train"]["protocol"] == "held-out" and a["config"]["train"]["pool_seed"] == 5
    assert a["training"]["test_scene_episodes"] == 0
