"""Training scenes that cover the task (issue 19, docs/design.md#training-scenes, #further-draws):
the stratified pool, the hard-rule scenes, the held-out check by content and observation, the
K further draws, the run's training distribution and their report sections."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter

import numpy as np
import pytest

from rlbam.world.data import load_test_states
from rlbam.world.data.draws import DRAW_SEEDS, FACTOR_STATES, K, check_draw_seeds, draw_one, factor_cells, load_draws
from rlbam.envs.gaze import GazeEnv, Trial
from rlbam.world.hard_scenes import HARD_RULES, hard_scene, hard_scenes, rule_decides
from rlbam.world.saliency import PAPER, deciding_factor, ranking
from rlbam.world.scene import OBJECT, Scene
from rlbam.world.training_distribution import factor_label, summarize, summarize_pool, trial_factor
from rlbam.world.training_scenes import (EMPTY_ROOM_SHARE, HARD_SHARES, PERSON_SHARES, HeldOutIndex, check_hard_shares,
                                   check_held_out_scenes, held_out_named, stratified_scenes)


@pytest.fixture(scope="module")
def pool() -> list[Scene]:
    return stratified_scenes(2000, seed=0)


# -- hard-rule scenes ------------------------------------------------------------------------------
@pytest.mark.parametrize("rule", HARD_RULES)
def test_every_hard_rule_scene_is_decided_by_its_rule(rule):
    rng = np.random.default_rng(7)
    expected = {"priority": "priority", "memory": "eam", "orientation": "orientation", "distance": "distance"}
    for n in range(1 if rule == "object" else 2, 7):
        for _ in range(5):
            scene = hard_scene(rule, n, rng)
            assert len(scene.persons) == n
            assert rule_decides(scene, rule)
            if rule == "object":
                assert ranking(scene)[0].action == OBJECT
            else:
                assert deciding_factor(scene) == expected[rule]
            if rule == "memory":  # a person holding the memory of an ended cue is the target
                assert scene.person(ranking(scene)[0].action + 1).eam >= 1.0


def test_hard_scenes_are_deterministic_and_refuse_impossible_casts():
    counts = {"priority": 3, "memory": 3}
    a = hard_scenes(counts, 5, PERSON_SHARES)
    b = hard_scenes(counts, 5, PERSON_SHARES)
    assert [s.content for _, s in a] == [s.content for _, s in b]
    assert [r for r, _ in a] == ["priority"] * 3 + ["memory"] * 3
    with pytest.raises(ValueError, match="n_persons"):
        hard_scene("priority", 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="rule"):
        hard_scene("luck", 2, np.random.default_rng(0))


# -- the stratified pool ---------------------------------------------------------------------------
def test_a_runs_distribution_from_its_pools_kept_facts_equals_summarize():
    env = GazeEnv("sim", sim_frames=400, sim_seed=5)
    pool = env.trials
    other = Trial.of(Scene())  # not of the pool: summarize itself
    plan = np.random.default_rng(3)
    for _ in range(4):  # runs on one pool: the second on reuse the pool's facts
        chosen = plan.choice(len(pool), size=250, replace=False)
        pairs = [(pool[int(i)], int(plan.integers(0, 30))) for i in chosen]  # episodes 0 too
        same = lambda a, b: json.dumps(a) == json.dumps(b)  # noqa: E731 (key order too: the record's bytes)
        assert same(summarize_pool(pool, pairs), summarize([t for t, _ in pairs], [n for _, n in pairs]))
        assert same(summarize_pool(list(pool), pairs + [(other, 2)]),
                    summarize([t for t, _ in pairs] + [other], [n for _, n in pairs] + [2]))
    assert json.dumps(summarize_pool(pool, [])) == json.dumps(summarize([], []))


def test_the_stratified_pool_follows_its_shares_and_no_frame_dominates(pool):
    assert len(pool) == 2000
    trials = [Trial.of(s) for s in pool]
    d = summarize(trials)
    # no frame more than 1 % of the pool (the objectless empty room included, at its share)
    assert d["largest_frame_share"] <= 0.01
    empty = sum(1 for s in pool if not s.persons and s.object is None)
    assert empty == int(EMPTY_ROOM_SHARE * 2000)
    # hard-rule scenes at their shares, on top of what natural frames bring
    hard = sum(HARD_SHARES.values())
    for factor, rule in (("priority", "priority"), ("memory", "memory"), ("orientation", "orientation"),
                         ("distance", "distance")):
        assert d["factors"][factor] >= HARD_SHARES[rule] - 1e-9
    # person counts: the natural frames at the test set's shares, the hard-rule scenes on top (1..6 persons)
    counts = Counter(len(s.persons) for s in pool)
    natural = round(2000 * (1 - hard))
    assert abs(counts[0] - natural * PERSON_SHARES[0]) < 1  # largest remainder
    for c, share in PERSON_SHARES.items():
        assert round(natural * share) - 1 <= counts[c] <= round(natural * share) + round(2000 * hard * share * 2)
    # distinct contents, but the objectless empty room
    contents = Counter(s.content for s in pool)
    assert max(n for key, n in contents.items() if key != ((), None)) == 1


def test_the_stratified_pool_holds_no_held_out_state_and_is_the_same_for_a_seed(pool):
    index = HeldOutIndex(held_out_named())
    assert not any(index.matches(pool))
    check_held_out_scenes(pool)
    assert [s.content for s in stratified_scenes(300, seed=4)] == [s.content for s in stratified_scenes(300, seed=4)]
    assert [s.content for s in stratified_scenes(300, seed=4)] != [s.content for s in stratified_scenes(300, seed=5)]


def test_hard_shares_are_settable_and_checked():
    none = stratified_scenes(400, seed=2, hard={})
    labels = Counter(factor_label(s, ranking(s)[0].action) for s in none)
    assert labels["priority"] <= 4  # natural frames only: priority decides almost none
    assert check_hard_shares(None) == HARD_SHARES
    with pytest.raises(ValueError, match=r"hard_scenes\.luck"):
        check_hard_shares({"luck": 0.1})
    with pytest.raises(ValueError, match=r"hard_scenes\.memory"):
        check_hard_shares({"memory": 1.5})
    with pytest.raises(ValueError, match="add up"):
        check_hard_shares({"memory": 0.5, "priority": 0.5})


# -- the held-out check ----------------------------------------------------------------------------
def _moved(scene: Scene, dx: float) -> Scene:
    p = scene.persons[0]
    return dataclasses.replace(scene, persons=(dataclasses.replace(p, x=p.x + dx),) + scene.persons[1:])


def test_a_test_state_moved_by_a_nanometre_is_still_caught():
    state = next(s for s in load_test_states() if s.scene.persons)
    moved = _moved(state.scene, 1e-9)
    assert moved.content != state.scene.content  # an exact comparison would miss it
    with pytest.raises(ValueError, match=state.id):
        check_held_out_scenes([moved])
    far = _moved(state.scene, 0.05)
    check_held_out_scenes([far])  # 5 cm away is another scene


def test_a_scene_the_learner_cannot_tell_from_a_held_out_one_is_caught():
    # mirrored left-right: other content (y), the same observation (distance, theta, cues)
    state = next(s for s in load_test_states() if s.scene.persons and s.scene.object is None)
    mirrored = dataclasses.replace(state.scene, persons=tuple(
        dataclasses.replace(p, y=-p.y) for p in state.scene.persons))
    index = HeldOutIndex([("x", state.scene)])
    assert mirrored.content != state.scene.content
    assert index.matches([mirrored]) == [True]


def test_the_k_draws_and_the_stress_set_are_held_out_too():
    draw_state = load_draws()[3][10]
    stress_state = next(s for s in load_test_states(name="stress") if s.scene.persons)
    for state, where in ((draw_state, "draws"), (stress_state, "stress")):
        with pytest.raises(ValueError, match=f"{where}:{state.id}"):
            check_held_out_scenes([state.scene])
    check_held_out_scenes([Scene()])  # the empty room is in every pool, as before


def test_a_held_out_run_refuses_a_scene_file_holding_a_test_state(tmp_path):
    from rlbam.learning.training import TrainConfig, make_env

    state = load_test_states()[12]
    other = _moved(state.scene, 0.5)
    path = tmp_path / "scenes.jsonl"
    path.write_text("\n".join(s.to_json() for s in [_moved(state.scene, 1e-9)] * 10 + [other] * 10) + "\n")
    from rlbam.world.user_scenes import scene_file_spec

    config = TrainConfig(method="vql", episodes=5, scenes="file", env={"scene_file": scene_file_spec(path, 0.2, 0)})
    with pytest.raises(ValueError, match=state.id):
        make_env(config)


def test_a_pool_s_scenes_are_checked_once_whichever_learner_s_env_holds_them(monkeypatch):
    """DQL's, VQL's and MOL's envs of one pool hold the same scenes: checked once in a process
    (a scene file's, rebuilt, is checked again, and one holding a test state always raises)."""
    from rlbam.learning.training import TrainConfig, make_env
    from rlbam.world import training_scenes as ts

    calls = []

    def counted(scenes, profile=PAPER):
        calls.append(len(scenes))
        return check_held_out_scenes(scenes, profile)

    monkeypatch.setattr(ts, "check_held_out_scenes", counted)
    envs = [make_env(TrainConfig(method=method, episodes=5, seed=13)) for method in ("dql", "vql", "mol")]
    assert len(calls) == 1 and calls[0] == len(envs[0].trials) > 0
    assert [t.scene for t in envs[1].trials] == [t.scene for t in envs[2].trials] == [t.scene for t in envs[0].trials]


# -- the K draws -----------------------------------------------------------------------------------
def test_the_shipped_draws_are_what_the_draw_gives():
    draws = load_draws()
    assert len(draws) == K and all(len(d) == 51 for d in draws)
    seen = {s.scene.content for name in ("test", "stress") for s in load_test_states(name=name)}
    first = draw_one(0, DRAW_SEEDS[0], seen)
    assert [st["id"] for st in first] == [s.id for s in draws[0]]
    assert [Scene.from_dict(st["scene"]).content for st in first] == [s.scene.content for s in draws[0]]


def test_every_draw_has_states_of_every_hard_factor_and_no_state_twice():
    draws = load_draws()
    contents = [s.scene.content for d in draws for s in d]
    test = {s.scene.content for s in load_test_states()}
    assert len(set(contents)) == len(contents) and not test & set(contents)
    for d in draws:
        factors = Counter(s.decided_by for s in d)
        for f, n in FACTOR_STATES.items():
            assert factors[f] >= n
        assert Counter(s.persons for s in d) == Counter(s.persons for s in load_test_states())
    assert sum(f is not None for *_, f in factor_cells()) == sum(FACTOR_STATES.values())


def test_draw_seeds_are_apart_from_every_pool_seed():
    from rlbam.world.data import draws as draws_module
    from rlbam.envs.crowd import CROWD_HELDOUT_SEED
    from rlbam.envs.gaze import HELDOUT_SIM_SEED

    assert draws_module.HELDOUT_SEED == HELDOUT_SIM_SEED and draws_module.CROWD_HELDOUT_SEED == CROWD_HELDOUT_SEED
    check_draw_seeds()
    for bad in (0, 999_999, HELDOUT_SIM_SEED + 5, 3_000_017, CROWD_HELDOUT_SEED + 12):
        with pytest.raises(ValueError, match=f"draw seed {bad}"):
            check_draw_seeds((bad,))


def test_evaluation_scores_the_draws_overall_and_per_factor():
    from rlbam.agents.baselines import RuleBasedController
    from rlbam.learning.evaluation import evaluate

    out = evaluate(RuleBasedController(), iterations=1, draws=K)
    d = out["draws"]
    assert d["draws"] == K and len(d["per_draw"]) == K
    values = [r["first_gaze_accuracy"] for r in d["per_draw"]]
    assert d["first_gaze_accuracy"]["mean"] == pytest.approx(np.mean(values))
    assert d["first_gaze_accuracy"]["se"] == pytest.approx(np.std(values, ddof=1) / np.sqrt(K))
    # the paper's controller has no memory term: it misses where memory decides, not elsewhere
    assert d["by_factor"]["memory"]["mean"] < 0.5
    assert d["by_factor"]["distance"]["mean"] == 1.0 and d["by_factor"]["environment"]["mean"] == 1.0


# -- the run's training distribution ---------------------------------------------------------------
def test_trial_factor_is_the_deciding_factor(pool):
    env = GazeEnv("sim", sim_frames=600, sim_seed=3, scene_pool="pool-2000")
    for trial in [Trial.of(s) for s in pool[:800]] + env.trials:
        assert trial_factor(trial) == factor_label(trial.scene, trial.goal)


def test_a_run_record_holds_its_training_distribution(tmp_path):
    from rlbam.learning.training import TrainConfig, load_record, train_and_save

    config = TrainConfig(method="vql", mode="hab", seed=2, episodes=400)
    result = train_and_save(config, tmp_path)
    d = load_record(tmp_path).training.distribution
    assert d == result.training.distribution
    assert d["scene_pool"] == "stratified" and d["episodes"] == 400 and d["pool_frames"] == 2000
    assert sum(d["persons"].values()) == pytest.approx(1.0) and sum(d["factors"].values()) == pytest.approx(1.0)
    assert set(d["persons"]) == {str(c) for c in range(7)}
    assert 0 < d["largest_frame_share"] <= 0.02 and d["distinct_observations"] <= d["distinct_frames"] <= 400
    assert load_record(tmp_path).evaluation.draws["draws"] == K
    old = TrainConfig(method="vql", mode="hab", seed=2, episodes=400, protocol="held-out-2000")
    assert old.scene_pool == "pool-2000" and old.hard_scenes is None


def test_scene_pool_settings_are_checked_and_named():
    from rlbam.learning.training import TrainConfig

    assert TrainConfig().scene_pool == "stratified" and TrainConfig(protocol="seen").scene_pool == "stratified"
    with pytest.raises(ValueError, match="scene_pool"):
        TrainConfig(scene_pool="big")
    with pytest.raises(ValueError, match="held-out-2000"):
        TrainConfig(protocol="held-out-2000", scene_pool="stratified")
    with pytest.raises(ValueError, match="hard_scenes"):
        TrainConfig(scene_pool="pool-2000", hard_scenes={"memory": 0.1})
    with pytest.raises(ValueError, match="env.scene_pool"):
        TrainConfig(env={"scene_pool": "pool-2000"})
    # a record written before the stratified pool trained on the earlier one
    data = TrainConfig().to_dict()
    del data["scene_pool"], data["hard_scenes"]
    assert TrainConfig.from_dict(data).scene_pool == "pool-2000"


# -- the report ------------------------------------------------------------------------------------
def test_a_study_report_shows_the_training_scenes_the_draws_and_both_pools(tmp_path):
    from rlbam.learning.evaluation import baselines
    from rlbam.study.grid import build_config
    from rlbam.study.report import write_report
    from rlbam.study.runner import run_study

    config = build_config("quick", seeds=(0,), episodes=60, methods=("vql",), iterations=1, heldout=40, draws=2,
                          protocol=("held-out", "held-out-2000"))
    runs = run_study(config, tmp_path, workers=1)
    assert {r.protocol for r in runs} == {"held-out", "held-out-2000"}
    base = baselines(iterations=1, heldout=40, draws=2)["policies"]
    md, _ = write_report(tmp_path, runs, base, config.to_dict())
    text = md.read_text()
    for heading in ("Training scenes: what the runs trained on", "The K further draws of 51",
                    "Learners and controllers per training pool", "Protocol sensitivity"):
        assert heading in text
    assert "vql-eps-s0-held-out-2000" in text and "| stratified |" in text and "| pool-2000 |" in text
    # the controller's K-draw row holds its own numbers
    rb = base["rule-based"]["draws"]["first_gaze_accuracy"]
    assert f"{rb['mean']:.3f} ± {rb['se']:.3f}" in text


def test_the_set_network_trains_on_the_run_s_scene_pool_beside_its_crowds():
    from rlbam.envs.crowd import CrowdGazeEnv
    from rlbam.world.simulator import sample_frames

    new = CrowdGazeEnv("sim", sim_frames=300, crowd_frames=20, sim_seed=1)
    old = CrowdGazeEnv("sim", sim_frames=300, crowd_frames=20, sim_seed=1, scene_pool="pool-2000")
    paper_part = [t.scene for t in new.trials if len(t.scene.persons) <= 6 and t.source == "sim"]
    assert [s.content for s in paper_part] == [s.with_capacity(12).content for s in stratified_scenes(300, 1)]
    old_part = [t.scene for t in old.trials if t.source == "sim"]
    assert [s.content for s in old_part] == [s.content for s in sample_frames(300, seed=1)]


def test_rlbam_train_takes_the_pool_and_the_hard_shares(tmp_path):
    from typer.testing import CliRunner

    from rlbam.cli import app
    from rlbam.learning.training import load_record

    runner = CliRunner()
    out = tmp_path / "run"
    result = runner.invoke(app, ["train", "--method", "vql", "--episodes", "40", "--hard-scenes", "memory=0.3,priority=0.1",
                                 "--no-evaluate", "--out", str(out)])
    assert result.exit_code == 0, result.output
    record = load_record(out)
    assert record.config["train"]["hard_scenes"] == {"priority": 0.1, "memory": 0.3, "orientation": 0.0,
                                                      "distance": 0.0, "object": 0.0}
    assert record.training.distribution["factors"]["memory"] > 0.15
    bad = runner.invoke(app, ["train", "--method", "vql", "--episodes", "5", "--hard-scenes", "memory:0.3",
                              "--out", str(tmp_path / "bad")])
    assert bad.exit_code != 0 and "--hard-scenes" in bad.output
    old = runner.invoke(app, ["train", "--method", "vql", "--episodes", "5", "--scene-pool", "pool-2000",
                              "--hard-scenes", "memory=0.3", "--out", str(tmp_path / "old")])
    assert old.exit_code != 0 and "hard_scenes" in old.output


def test_the_training_pool_s_size_is_a_recorded_setting(tmp_path):
    """--sim-frames sets the run's env.sim_frames: the pool trained on has that many frames, the
    record holds it and its hash differs from the default pool's (docs/design.md#what-limits-dql)."""
    from typer.testing import CliRunner

    from rlbam.cli import app
    from rlbam.learning.training import TrainConfig, load_record

    runner = CliRunner()
    runs = {}
    for frames in (None, 500):
        out = tmp_path / f"run{frames}"
        args = ["train", "--method", "vql", "--episodes", "40", "--no-evaluate", "--out", str(out)]
        result = runner.invoke(app, args + (["--sim-frames", str(frames)] if frames else []))
        assert result.exit_code == 0, result.output
        runs[frames] = load_record(out)
    assert runs[500].config["train"]["env"]["sim_frames"] == 500
    assert runs[500].training.distribution["pool_frames"] == 500
    assert runs[None].training.distribution["pool_frames"] == 2000 and "sim_frames" not in runs[None].config["train"]["env"]
    assert runs[500].hash != runs[None].hash
    with pytest.raises(ValueError, match="env.sim_frames"):
        TrainConfig(env={"sim_frames": 0})
    bad = runner.invoke(app, ["train", "--method", "vql", "--episodes", "5", "--sim-frames", "0", "--out", str(tmp_path / "bad")])
    assert bad.exit_code != 0 and "--sim-frames" in bad.output
