"""The gaze trial as Gymnasium environments: API conformance, reward, termination, sources."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from mo_gymnasium.wrappers import LinearReward

import rlbam  # noqa: F401  (registers the environments)
from rlbam.envs import OBS_DIM, GazeEnv, GazeMOEnv, scene_key, tabular_key
from rlbam.world.observation import GAZE_OFFSET, encode_scene
from rlbam.world.perception import PerceptionNoise
from rlbam.world.saliency import ea_vector, ground_truth
from rlbam.world.scene import ENVIRONMENT, OBJECT, Person, Scene, SceneObject


def P(slot, x, activity="idle", theta=0.0, eam=0.0, y=0.0):
    return Person(slot=slot, x=x, y=y, activity=activity, theta_deg=theta, eam=eam)


SCENE = Scene((P(1, 2.0, "idle", y=1.0), P(3, 1.0, "speaking", y=-0.3), P(5, 3.0, "passive", y=0.5)), SceneObject(1.5, 0.0))


# Gymnasium warns that a vector reward is not a float: that is the MO-Gymnasium convention.
@pytest.mark.filterwarnings(r"ignore:.*reward returned by `step\(\)` must be a float")
@pytest.mark.parametrize("env_id", ["rlbam/Gaze-v0", "rlbam/GazeMO-v0"])
def test_registered_on_import_and_gymnasium_checker_passes(env_id):
    env = gym.make(env_id, scenes="test", disable_env_checker=True)
    gym_check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space == gym.spaces.Discrete(8)
    assert env.observation_space.shape == (OBS_DIM,)
    assert np.all(env.observation_space.low == 0) and np.all(env.observation_space.high == 1)


def test_stable_baselines3_checker_passes_for_both():
    sb3_check_env = pytest.importorskip("stable_baselines3.common.env_checker").check_env  # SB3 needs torch
    sb3_check_env(GazeEnv("mix", sim_frames=200), warn=True)
    mo = GazeMOEnv("test")
    assert mo.reward_space.shape == (6,)
    # float64 weights: the scalarised reward is then a Python float, as SB3 requires
    sb3_check_env(LinearReward(mo, weight=np.full(6, 1 / 6)), warn=True)


def test_success_terminates_with_zero_reward_and_a_mis_gaze_costs():
    env = GazeEnv(SCENE)
    obs, info = env.reset(seed=0, options={"gaze": "environment"})
    goal = env.goal
    assert goal == ground_truth(SCENE) == 2  # person3: speaking in personal space
    ea = ea_vector(SCENE)
    obs, r, term, trunc, info = env.step(0)
    assert not term and not trunc and r == pytest.approx((ea[0] - ea[goal]) / 100 - 3)
    assert obs[GAZE_OFFSET + 0] == 1 and obs[GAZE_OFFSET:].sum() == 1
    obs, r, term, trunc, info = env.step(goal)
    assert term and not trunc and r == 0.0 and info["success"]


def test_truncation_after_t_max_is_not_termination():
    env = GazeEnv(SCENE, t_max=50)
    env.reset(seed=1)
    for step in range(1, 51):
        _, r, term, trunc, _ = env.step(ENVIRONMENT)
        assert r < 0 and not term
        assert trunc == (step == 50)


def test_keeping_the_current_gaze_is_a_decision_too():
    env = GazeEnv(SCENE)
    env.reset(seed=0, options={"gaze": 2})  # already on the goal: one decision still needed
    _, r, term, _, _ = env.step(2)
    assert term and r == 0.0


def test_same_seed_same_trajectory_and_initial_gaze_is_uniform():
    def run(seed):
        env = GazeEnv("mix", sim_frames=300)
        out = []
        obs, _ = env.reset(seed=seed)
        for _ in range(200):
            obs, r, term, trunc, _ = env.step(int(env.np_random.integers(8)))
            out.append((obs.tobytes(), r))
            if term or trunc:
                obs, _ = env.reset()
        return out

    assert run(3) == run(3) and run(3) != run(4)
    env = GazeEnv("test")
    env.reset(seed=0)
    gazes = [env.reset()[1]["gaze"] for _ in range(800)]
    counts = np.array([gazes.count(t) for t in set(gazes)])
    assert len(counts) == 8 and counts.min() > 60


def test_mo_rewards_are_six_objectives_in_range_zero_when_staying_on_goal():
    env = GazeMOEnv(SCENE)
    env.reset(seed=0, options={"gaze": 2})
    _, r, term, _, _ = env.step(2)
    assert term and r.shape == (6,) and np.all(r == 0)
    env.reset(seed=0, options={"gaze": 0})
    _, r, term, _, _ = env.step(ENVIRONMENT)
    assert not term and np.all(r <= 0) and np.all(r >= -1)
    task, proximity, alignment, social, smooth, energy = r
    assert task == -1 and energy == -1
    assert proximity == pytest.approx(-(1000 - 0) / 1000)  # environment has no proxemics
    assert social == pytest.approx(-1.0)  # speaking (100) vs environment (0)
    az_p1, az_p3 = np.degrees(np.arctan2(1.0, 2.0)), np.degrees(np.arctan2(-0.3, 1.0))
    assert smooth == pytest.approx(-abs(az_p1) / 180, abs=1e-6)
    assert alignment == pytest.approx((np.cos(np.radians(0 - az_p3)) - 1) / 2, abs=1e-6)
    # reaching the goal by moving still costs smoothness and energy: the trade-off
    env.reset(seed=0, options={"gaze": 0})
    _, r, term, _, _ = env.step(2)
    assert term and r[0] == 0 and r[5] == -1 and r[4] < 0
    # an empty slot is socially inappropriate
    env.reset(seed=0, options={"gaze": 2})
    _, r, _, _, _ = env.step(1)
    assert r[3] == -1


def test_scene_sources():
    test = GazeEnv("test")
    assert len(test.trials) == 51
    sim = GazeEnv("sim", sim_frames=400)
    assert len(sim.trials) == 400
    held = GazeEnv("heldout", sim_frames=400)
    assert held.trials and all(t.scene.persons for t in held.trials)
    train_keys = {t.scene.to_json() for t in sim.trials}
    assert not train_keys & {t.scene.to_json() for t in held.trials}
    mix = GazeEnv("mix", sim_frames=400, mix_fraction=0.5)
    mix.reset(seed=0)
    test_ids = {id(t) for t in mix.trials[:51]}
    drawn = [id(mix.trial) in test_ids for _ in range(400) if mix.reset() is not None]
    assert 0.35 < np.mean(drawn) < 0.65
    with pytest.raises(ValueError, match="scenes: unknown source 'tset'"):
        GazeEnv("tset")
    with pytest.raises(ValueError, match="mix_fraction"):
        GazeEnv("mix", mix_fraction=1.5)


def test_perception_noise_changes_what_is_seen_not_the_goal():
    noisy = GazeEnv(SCENE, noise=PerceptionNoise(miss_rate=0.5, distance_sigma_m=0.5))
    noisy.reset(seed=0)
    seen = set()
    for _ in range(50):
        obs, _ = noisy.reset()
        seen.add(obs[:GAZE_OFFSET].tobytes())
        assert noisy.goal == 2
    assert len(seen) > 5


def test_tabular_key_is_the_discretised_state():
    base = Scene((P(2, 2.0, "speaking", theta=10, y=0.5), P(4, 3.0, "idle", theta=100, eam=70, y=-0.5)))
    moved = Scene((P(2, 2.2, "speaking", theta=20, y=0.4), P(4, 3.1, "idle", theta=120, eam=60, y=-0.5)))
    assert scene_key(encode_scene(base)) == scene_key(encode_scene(moved))
    changes = [
        Scene((P(2, 2.0, "gesturing", theta=10, y=0.5), base.persons[1])),  # activity
        Scene((P(2, 1.0, "speaking", theta=10, y=0.5), base.persons[1])),  # zone
        Scene((P(2, 2.0, "speaking", theta=50, y=0.5), base.persons[1])),  # orientation level
        Scene((base.persons[0], P(4, 3.0, "idle", theta=100, eam=20, y=-0.5))),  # EAM level
        Scene((P(2, 3.4, "speaking", theta=10, y=0.5), P(4, 2.0, "idle", theta=100, eam=70))),  # distance rank
        Scene(base.persons, SceneObject(1.0, 1.0)),  # object flag
        Scene((P(3, 2.0, "speaking", theta=10, y=0.5), base.persons[1])),  # slot
    ]
    keys = {scene_key(encode_scene(s)) for s in changes} | {scene_key(encode_scene(base))}
    assert len(keys) == len(changes) + 1
    obs = encode_scene(base)
    obs[GAZE_OFFSET + OBJECT] = 1
    assert tabular_key(obs) == scene_key(obs) * 8 + OBJECT


def test_reset_says_where_the_scene_came_from():
    env = GazeEnv("mix", sim_frames=200)
    env.reset(seed=0)
    sources = {env.reset()[1]["source"] for _ in range(100)}
    assert sources == {"test", "sim"}
    assert GazeEnv("heldout", sim_frames=100).reset(seed=0)[1]["source"] == "heldout"
    assert GazeEnv(SCENE).reset(seed=0)[1]["source"] == "given"


def test_the_mo_envs_fast_reward_is_objective_rewards_to_the_bit():
    from rlbam.envs.gaze import objective_rewards
    from rlbam.world.scene import N_ACTIONS

    for scenes in ("sim", "stress"):
        env = GazeMOEnv(scenes, sim_frames=300, sim_seed=0)  # a fixed pool: the seeds below draw gazes only
        for k, trial in enumerate(env.trials):
            env.reset(seed=k, options={"index": k})
            for previous in range(N_ACTIONS):
                for a in range(N_ACTIONS):
                    fast = env.reward(trial, previous, a)
                    assert fast.dtype == np.float32 and fast.tobytes() == objective_rewards(trial, previous, a, env.profile).tobytes()


@pytest.mark.parametrize("env_id", ["rlbam/Gaze-v0", "rlbam/GazeMO-v0"])
def test_the_registered_envs_built_with_no_arguments_never_serve_a_test_or_stress_state(env_id):
    from rlbam.world.data import load_test_states

    held = {s.scene.content: f"{name}:{s.id}" for name in ("test", "stress") for s in load_test_states(name=name)}
    env = gym.make(env_id)
    pools = set()
    for seed in range(6):  # each seeded reset builds that seed's pool: every one of them is clean
        env.reset(seed=seed)
        trials = env.unwrapped.trials
        assert trials and not [held[t.scene.content] for t in trials if t.scene.content in held]
        pools.add(tuple(t.scene.content for t in trials[:20]))
        for _ in range(300):  # and what is served, episode by episode, is one of them
            _, info = env.reset()
            assert info["source"] == "sim" and env.unwrapped.trial.scene.content not in held
    assert len(pools) == 6  # reset(seed=...) seeds the pool: six seeds, six pools
    from rlbam.envs.gaze import REGISTERED_DEFAULTS

    assert gym.spec(env_id).kwargs == REGISTERED_DEFAULTS
    # the simulator's pool itself holds the empty room (a stress state): the default drops it
    assert any(t.scene.content in held for t in GazeEnv("sim", sim_seed=0).trials)


def test_reset_seeds_the_pool_and_the_old_mix_is_asked_for_by_name():
    a, b = GazeEnv(sim_frames=300), GazeEnv(sim_frames=300)
    a.reset(seed=7)
    b.reset(seed=7)
    assert [t.scene.content for t in a.trials] == [t.scene.content for t in b.trials]
    assert [t.scene.content for t in a.trials] == [t.scene.content for t in GazeEnv(sim_frames=300, sim_seed=7).trials]
    b.reset(seed=8)
    assert [t.scene.content for t in a.trials] != [t.scene.content for t in b.trials]
    fixed = GazeEnv(sim_frames=300, sim_seed=3)
    before = [t.scene.content for t in fixed.trials]
    fixed.reset(seed=9)  # an explicit sim_seed keeps its pool whatever the reset seed
    assert [t.scene.content for t in fixed.trials] == before
    mix = gym.make("rlbam/Gaze-v0", scenes="mix", sim_frames=300)
    mix.reset(seed=0)
    assert {mix.reset()[1]["source"] for _ in range(200)} == {"test", "sim"}
    with pytest.raises(ValueError, match="held_out_from: unknown test set"):
        GazeEnv(held_out_from=("tests",))
