"""Crowds beyond six (docs/design.md#crowds-beyond-six): N-slot scenes, the crowd scenario, tokens,
the set network (torch and numpy), its training, evaluation, export and runtime."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.agents.baselines import CrowdRuleBasedController, RuleBasedController
from rlbam.agents.set_q import SetQAgent, SetQConfig
from rlbam.cli import app
from rlbam.envs.crowd import CROWD_HELDOUT_SEED, CrowdGazeEnv
from rlbam.envs.gaze import HELDOUT_SIM_SEED, GazeEnv
from rlbam.learning.evaluation import run_test_episodes
from rlbam.agents.policy_file import MLPPolicy, SetPolicy, load_policy
from rlbam.runtime.decision import GazeDecider
from rlbam.runtime.ros.scene import SceneTracker
from rlbam.world.saliency import ground_truth, saliencies
from rlbam.world.scene import (
    CROWD_MAX_PERSONS, MAX_PERSONS, Person, Scene, SceneError, SceneObject, parse_scene, parse_scene_json, targets,
)
from rlbam.world.simulator import SCENARIOS, sample_crowd_frames, sample_frames, simulate
from rlbam.world.tokens import GAZED, TOKEN_DIM, encode_flat, encode_tokens, present_mask
from rlbam.learning.training import TrainConfig, train
from optional import needs_torch

SMALL = dict(embed=(16, 16), head=16, warmup_steps=16, batch_size=16, buffer_size=500)


def crowd_scene(n: int = 9, max_persons: int = CROWD_MAX_PERSONS, obj: bool = True) -> Scene:
    acts = ["idle", "speaking", "gesturing", "expression", "passive", "idle", "leaving", "idle", "passive",
            "speaking", "idle", "gesturing"]
    persons = tuple(Person(slot=i + 1, x=1.0 + 0.3 * i, y=(-1) ** i * 0.2 * i, activity=acts[i],
                           theta_deg=10.0 * i, eam=5.0 * (i % 3)) for i in range(n))
    return Scene(persons=persons, object=SceneObject(1.5, 0.5) if obj else None, max_persons=max_persons)


# ------------------------------------------------------------------------- scenes of N slots
def _doc(n: int) -> dict:
    return {"t": 0.0, "persons": [{"slot": i + 1, "x": 1.0 + i, "y": 0.0, "activity": "idle"} for i in range(n)],
            "object": None, "gaze": "environment"}


def test_default_scene_refuses_a_seventh_person_and_a_crowd_reader_accepts_up_to_n():
    with pytest.raises(SceneError, match="at most 6 persons"):
        parse_scene(_doc(7))
    scene = parse_scene(_doc(12), max_persons=12)
    assert len(scene.persons) == 12 and scene.targets == targets(12) and scene.targets[-2:] == ("object", "environment")
    with pytest.raises(SceneError, match="at most 12 persons") as err:
        parse_scene(_doc(13), max_persons=12)
    assert err.value.field == "persons"
    doc = _doc(1)
    doc["persons"][0]["slot"] = 13
    with pytest.raises(SceneError) as err:
        parse_scene(doc, max_persons=12)
    assert err.value.field == "persons[0].slot" and "1..12" in str(err.value)
    with pytest.raises(SceneError) as err:  # built in code: the scene names the slot too
        Scene(persons=(Person(slot=7, x=1.0, y=0.0, activity="idle"),))
    assert err.value.field == "slot" and "1..6" in str(err.value)


def test_crowd_gaze_names_and_json_round_trip():
    doc = _doc(9)
    doc["gaze"] = "person9"
    with pytest.raises(SceneError) as err:
        parse_scene(doc)
    assert err.value.field in ("persons", "gaze")
    scene = parse_scene(doc, max_persons=10)
    assert scene.gaze_index == 8
    assert parse_scene_json(scene.to_json(), max_persons=10) == scene


def test_saliency_of_a_crowd_scene_puts_the_object_at_n_and_the_environment_at_n_plus_one():
    scene = crowd_scene(9)
    sal = saliencies(scene)
    assert len(sal) == 14 and sal[12].target == "object" and sal[13].target == "environment"
    assert [s.action for s in sal] == list(range(14))
    # the paper's scene given more slots keeps every value, the object and environment move
    paper = Scene(persons=crowd_scene(4).persons, object=SceneObject(1.5, 0.5))
    wide = paper.with_capacity(12)
    assert [s.ea for s in saliencies(paper)][:6] == [s.ea for s in saliencies(wide)][:6]
    g6, g12 = ground_truth(paper), ground_truth(wide)
    assert paper.targets[g6] == wide.targets[g12]


# ---------------------------------------------------------------------- the crowd scenario
def test_crowd_scenario_is_seeded_has_seven_to_twelve_persons_and_leaves_the_paper_pools_alone():
    assert "crowd" not in SCENARIOS  # the paper's pools draw from its six scenarios only
    a = simulate("crowd", 6.0, 3)
    assert a == simulate("crowd", 6.0, 3)
    assert all(s.max_persons == CROWD_MAX_PERSONS for s in a)
    assert max(len(s.persons) for s in a) > MAX_PERSONS
    assert all(1 <= p.slot <= CROWD_MAX_PERSONS for s in a for p in s.persons)
    b = simulate("crowd", 4.0, 1, n_persons=12)
    assert max(len(s.persons) for s in b) <= 12
    for bad in (6, 13, 0):
        with pytest.raises(ValueError, match="n_persons"):
            simulate("crowd", 1.0, 0, n_persons=bad)
    with pytest.raises(ValueError, match="max_persons"):
        simulate("multiparty", 1.0, 0, max_persons=12)
    frames = sample_crowd_frames(40, 5)
    assert frames == sample_crowd_frames(40, 5)
    assert all(MAX_PERSONS < len(s.persons) <= CROWD_MAX_PERSONS for s in frames)
    assert sample_frames(30, 2) == sample_frames(30, 2)
    assert all(s.max_persons == MAX_PERSONS for s in sample_frames(30, 2))


def test_held_out_crowds_come_from_a_seed_space_no_training_pool_uses():
    from rlbam.world.data.draw import RUN_SEED_LIMIT

    assert CROWD_HELDOUT_SEED > HELDOUT_SIM_SEED + RUN_SEED_LIMIT
    train_env = CrowdGazeEnv("crowd", crowd_frames=60, sim_seed=0)
    held = CrowdGazeEnv("crowd-heldout", crowd_frames=60, sim_seed=0)
    assert not {t.scene.content for t in train_env.trials} & {t.scene.content for t in held.trials}
    assert all(len(t.scene.persons) > MAX_PERSONS for t in held.trials)


# ------------------------------------------------------------------------------ tokens
def test_tokens_carry_no_slot_swapping_two_persons_swaps_their_tokens():
    scene = crowd_scene(9)
    persons = list(scene.persons)
    a, b = persons[1], persons[7]
    swapped = Scene(persons=tuple(p for p in persons if p not in (a, b)) + (
        Person(slot=b.slot, x=a.x, y=a.y, activity=a.activity, theta_deg=a.theta_deg, eam=a.eam),
        Person(slot=a.slot, x=b.x, y=b.y, activity=b.activity, theta_deg=b.theta_deg, eam=b.eam)),
        object=scene.object, max_persons=scene.max_persons)
    t, s = encode_tokens(scene, 12), encode_tokens(swapped, 12)
    assert np.array_equal(t[1], s[7]) and np.array_equal(t[7], s[1])
    assert present_mask(t).tolist() == [True] * 9 + [False] * 3 + [True, True]
    flat = encode_flat(scene, 12, gaze=4)
    assert flat.shape == (14 * TOKEN_DIM,) and flat[4 * TOKEN_DIM + GAZED] == 1.0
    with pytest.raises(ValueError, match="max_persons"):
        encode_tokens(scene, 8)


def test_the_paper_observation_refuses_a_crowd_slot():
    from rlbam.world.observation import encode_scene

    with pytest.raises(ValueError, match="slot 7"):
        encode_scene(crowd_scene(7))


# ------------------------------------------------------------------------- the set network
def _observations(n: int = 60, seed: int = 0) -> np.ndarray:
    env = CrowdGazeEnv("crowd", crowd_frames=n, sim_seed=seed)
    env.reset(seed=seed)
    return np.stack([env.reset(options={"index": k})[0] for k in range(n)])


@needs_torch
def test_set_network_is_permutation_equivariant_masks_absent_targets_and_takes_any_count():
    agent = SetQAgent(SetQConfig(seed=3, **SMALL))
    scene = crowd_scene(9)
    order = [4, 0, 8, 2, 6, 1, 3, 7, 5]  # the same persons in other slots
    moved = Scene(persons=tuple(Person(slot=order[i] + 1, x=p.x, y=p.y, activity=p.activity, theta_deg=p.theta_deg,
                                       eam=p.eam) for i, p in enumerate(scene.persons)),
                  object=scene.object, max_persons=12)
    q = agent.q_values(encode_flat(scene, 12, gaze=13))
    qm = agent.q_values(encode_flat(moved, 12, gaze=13))
    assert np.allclose(q[:9], qm[[order[i] for i in range(9)]], atol=1e-5)
    assert np.all(np.isneginf(q[9:12])) and np.all(np.isfinite(q[[12, 13]]))
    # the same weights on the paper's eight targets
    small = crowd_scene(4, max_persons=6)
    assert agent.q_values(encode_flat(small, 6, gaze=7)).shape == (8,)
    for _ in range(50):
        assert agent.select(encode_flat(crowd_scene(3, obj=False), 12, gaze=13), 1.0) in (0, 1, 2, 13)


@needs_torch
def test_numpy_forward_equals_torch_within_1e5_with_the_same_argmax():
    agent = SetQAgent(SetQConfig(seed=1, **SMALL))
    for p in agent.net.parameters():  # weights of a trained size, not just the initial law
        p.data.mul_(4.0)
    obs = _observations(80)
    policy = agent.to_policy()
    q_torch = agent.q_values_batch(obs)
    q_np = policy.q_values(obs)
    finite = np.isfinite(q_torch)
    assert np.array_equal(finite, np.isfinite(q_np))
    assert np.max(np.abs(q_torch[finite] - q_np[finite])) < 1e-5
    assert np.array_equal(q_torch.argmax(axis=1), q_np.argmax(axis=1))
    assert np.allclose(policy.q_values(obs[0]), q_np[0])


@needs_torch
def test_set_training_runs_through_the_loop_deterministically_and_checkpoints(tmp_path):
    config = TrainConfig(method="set", mode="hab", seed=2, episodes=40, agent=SMALL,
                         env={"sim_frames": 50, "crowd_frames": 50})
    a, b = train(config), train(config)
    assert a.training == b.training
    assert a.training.learner["gradient_steps"] > 0
    obs = _observations(20)
    assert np.array_equal(a.agent.q_values_batch(obs), b.agent.q_values_batch(obs))
    path = a.agent.save(tmp_path / "agent.npz")
    loaded = SetQAgent.load(path)
    assert np.array_equal(loaded.q_values_batch(obs), a.agent.q_values_batch(obs))
    assert loaded.steps == a.agent.steps and loaded.episodes == a.agent.episodes
    with pytest.raises(ValueError, match="max_persons"):
        SetQConfig(max_persons=5)


# --------------------------------------------------------------------- the controller, envs
@pytest.mark.parametrize("name", ["test", "stress"])
def test_token_rule_based_controller_chooses_what_the_papers_controller_chooses(name):
    a = run_test_episodes(RuleBasedController(), iterations=2, seed=4, env=GazeEnv(name), test_set=name)
    b = run_test_episodes(CrowdRuleBasedController(), iterations=2, seed=4, env=CrowdGazeEnv(name, max_persons=6),
                          test_set=name)
    assert [(e.initial_gaze, e.goal, e.first_action, e.steps) for e in a] == \
           [(e.initial_gaze, e.goal, e.first_action, e.steps) for e in b]


def test_token_rule_based_controller_scores_a_crowd_by_elicited_attention_without_memory():
    scene = Scene(persons=tuple(Person(slot=i, x=2.0 + 0.1 * i, y=0.0, activity="idle") for i in range(1, 10))
                  + (Person(slot=11, x=1.0, y=0.0, activity="speaking"),), max_persons=12)
    env = CrowdGazeEnv(scene, max_persons=12)
    obs, _ = env.reset(seed=0)
    assert CrowdRuleBasedController().act(obs) == 10 == env.goal


# ------------------------------------------------------------------ export and the robot
@needs_torch
def test_set_policy_file_round_trip_and_loading_refuses_bad_weights(tmp_path):
    policy = SetQAgent(SetQConfig(seed=0, **SMALL)).to_policy()
    path = policy.save(tmp_path / "set.npz")
    loaded = load_policy(path)
    assert isinstance(loaded, SetPolicy) and loaded.max_persons == 12 and loaded.targets == targets(12)
    obs = _observations(10)
    assert np.array_equal(loaded.q_values(obs), policy.q_values(obs))
    bad = dict(policy.params)
    bad["phi_W1"] = bad["phi_W1"].copy()
    bad["phi_W1"][0, 0] = np.nan
    with pytest.raises(ValueError, match="phi_W1"):
        SetPolicy(bad, 12)
    rng = np.random.default_rng(0)
    mlp = MLPPolicy([rng.normal(size=(131, 8))], [np.zeros(8)])
    assert isinstance(load_policy(mlp.save(tmp_path / "mlp.npz")), MLPPolicy)


@needs_torch
def test_decider_with_the_set_policy_names_targets_beyond_six():
    policy = SetQAgent(SetQConfig(seed=0, **SMALL)).to_policy()
    decider = GazeDecider(policy)
    for scene in simulate("crowd", 3.0, 2):
        if scene.persons:
            d = decider.decide(scene)
            assert d.target == policy.targets[d.action]
            if d.action < 12:
                person = scene.person(d.action + 1)
                assert d.look_at[:2] == (person.x, person.y)
    assert decider.fallback(0.0, "stale").target == "environment"


def test_tracker_slots_follow_the_policy_n():
    tracker = SceneTracker(max_persons=12)
    tracker.set_tracked([f"b{i}" for i in range(14)], 0.0)
    assert sorted(tracker.slots().values()) == list(range(1, 13))
    for i in range(12):
        tracker.set_pose(f"b{i}", 1.0 + 0.2 * i, 0.0, 0.0, 0.0)
    scene = tracker.tick(0.1)
    assert len(scene.persons) == 12 and scene.max_persons == 12
    assert len(SceneTracker().set_tracked([f"b{i}" for i in range(8)], 0.0).ignored) == 2


@needs_torch
def test_rlbam_run_uses_the_set_policy_on_a_crowd_and_refuses_a_crowd_to_the_mlp(tmp_path):
    runner = CliRunner()
    policy = SetQAgent(SetQConfig(seed=0, **SMALL)).to_policy().save(tmp_path / "set.npz")
    sink = tmp_path / "out.jsonl"
    args = ["run", "--policy", str(policy), "--source", "sim:crowd", "--seconds", "2", "--lockstep", "--sink", str(sink)]
    done = runner.invoke(app, args)
    assert done.exit_code == 0, done.output
    decisions = [json.loads(line) for line in sink.read_text().splitlines()]
    assert len(decisions) == 60 and {d["target"] for d in decisions} <= set(targets(12))
    assert any(d["action"] >= MAX_PERSONS for d in decisions if d["source"] == "policy")
    # a recorded crowd stream too: the reader is told the policy's N
    stream = tmp_path / "crowd.jsonl"
    stream.write_text("".join(s.to_json() + "\n" for s in simulate("crowd", 1.0, 4)))
    done = runner.invoke(app, ["run", "--policy", str(policy), "--source", str(stream), "--lockstep", "--sink", str(sink)])
    assert done.exit_code == 0, done.output
    assert len(sink.read_text().splitlines()) == 30
    rng = np.random.default_rng(0)
    mlp = MLPPolicy([rng.normal(size=(131, 8))], [np.zeros(8)]).save(tmp_path / "mlp.npz")
    done = runner.invoke(app, ["run", "--policy", str(mlp), "--source", "sim:crowd", "--lockstep"])
    assert done.exit_code == 2 and "--source" in done.output and done.exception is not None
    assert isinstance(done.exception, SystemExit)


@needs_torch
def test_a_set_run_is_trained_scored_saved_and_compared_from_the_command_line(tmp_path):
    from rlbam.learning.training import load_agent, load_record, train_and_save

    config = TrainConfig(method="set", mode="eps", seed=1, episodes=30, agent=SMALL,
                         env={"sim_frames": 40, "crowd_frames": 40})
    train_and_save(config, tmp_path / "set")
    record = load_record(tmp_path / "set")
    crowd = record.evaluation.crowd
    assert crowd["overall"]["episodes"] == crowd["scenes"] == 200
    assert set(crowd["by_persons"]) <= {str(n) for n in range(7, 13)}
    assert isinstance(load_agent(tmp_path / "set"), SetQAgent)
    runner = CliRunner()
    done = runner.invoke(app, ["crowd", str(tmp_path / "set"), "--iterations", "1", "--scenes", "30"])
    assert done.exit_code == 0, done.output
    result = json.loads((tmp_path / "set" / "crowd.json").read_text())
    assert set(result["crowds"]) == {"set", "rule-based"} and result["crowds"]["set"]["overall"]["episodes"] == 30
    assert "mlp" not in result["paper_scenes"]
    done = runner.invoke(app, ["export", str(tmp_path / "set"), "--out", str(tmp_path / "set.npz")])
    assert done.exit_code == 0, done.output
    assert isinstance(load_policy(tmp_path / "set.npz"), SetPolicy)
    done = runner.invoke(app, ["evaluate", str(tmp_path / "set")])
    assert done.exit_code == 2 and "rlbam crowd" in done.output


@needs_torch
def test_decider_accepts_minus_infinity_only_at_absent_targets():
    policy = SetQAgent(SetQConfig(seed=0, **SMALL)).to_policy()
    decider = GazeDecider(policy)
    scene = crowd_scene(8, obj=False)
    q = decider.q_values(scene)
    assert np.isneginf(q[8:13]).all() and decider.usable(q, scene)  # empty slots 9..12, no object
    bad = q.copy()
    bad[3] = -np.inf  # a present person
    assert not decider.usable(bad, scene)
    bad = q.copy()
    bad[10] = 0.0  # an empty slot with a value
    assert not decider.usable(bad, scene)

    class Broken:
        targets, encode = policy.targets, policy.encode

        def q_values(self, obs):
            return np.full(14, np.nan)

    d = GazeDecider(Broken()).decide(scene)
    assert d.source == "invalid_q" and d.target == "environment" and d.action == 13 and d.oversight
