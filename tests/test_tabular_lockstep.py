"""The tabular lockstep (docs/design.md#tabular-lockstep): VQL and MOL runs trained together on a
batched env give each run exactly what it gets alone (records, tables, generator states, checkpoints)."""

from __future__ import annotations

import numpy as np
import pytest

from rlbam.agents.draws import Draws
from rlbam.agents.mol import MOLConfig
from rlbam.agents.tabular_batch import scene_keys
from rlbam.agents.vql import VQLConfig
from rlbam.envs.batch import GazeBatch
from rlbam.envs.buffered_draws import BufferedDraws
from rlbam.envs.gaze import GazeEnv, GazeMOEnv
from rlbam.learning.training import TrainConfig, checkpoint_bytes, train, train_many
from rlbam.world.observation import scene_key


def test_draws_give_each_generator_its_own_numbers_and_end_state():
    real = [np.random.default_rng(s) for s in range(5)]
    mine = [np.random.default_rng(s) for s in range(5)]
    draws = Draws(mine)
    plan = np.random.default_rng(99)
    for _ in range(2000):  # random subsets of rows, random kinds of draw, across block refills
        rows = np.flatnonzero(plan.random(5) < 0.7)
        if not rows.size:
            continue
        kind = int(plan.integers(3))
        if kind == 0:
            assert draws.random(rows).tolist() == [real[r].random() for r in rows]
        else:
            n = plan.integers(2, 9, size=rows.size) if kind == 1 else np.full(rows.size, 3_000_000_000)  # rejections
            assert draws.integers(rows, n).tolist() == [int(real[r].integers(int(k))) for r, k in zip(rows, n)]
            assert draws.integers(rows, 8).tolist() == [int(real[r].integers(8)) for r in rows]
    draws.keep([0, 2])  # rows 1, 3, 4 leave: handed back as their draws left them
    for r in (1, 3, 4):
        assert mine[r].bit_generator.state == real[r].bit_generator.state
    draws.sync()
    assert [g.bit_generator.state for g in mine] == [g.bit_generator.state for g in real]
    with pytest.raises(TypeError, match="PCG64"):
        Draws([np.random.Generator(np.random.MT19937(0))])


@pytest.mark.parametrize("source", ["sim", "test", "stress", "heldout"])
def test_scene_keys_of_a_pool_equal_scene_key_one_by_one(source):
    obs = np.stack([t.base_obs for t in GazeEnv(source, sim_seed=4).trials])
    assert scene_keys(obs) == [scene_key(o) for o in obs]


@pytest.mark.parametrize("env_class", [GazeEnv, GazeMOEnv])
def test_the_batched_env_steps_as_the_env_does(env_class):
    kwargs = [dict(sim_seed=1), dict(sim_seed=2, t_max=5, ea_scale=50.0, mis_gaze_penalty=1.0, profile="high-contact")]
    alone = [env_class("sim", **kw) for kw in kwargs]
    batch = GazeBatch([env_class("sim", **kw) for kw in kwargs])
    pick = np.random.default_rng(0)
    for episode in range(200):
        obs = [env.reset(seed=episode)[0] for env in alone]
        scenes = [batch.reset(r, seed=episode)[0] for r in range(2)]
        assert all(np.array_equal(o[:-8], s[:-8]) for o, s in zip(obs, scenes))
        done = [False, False]
        while not all(done):
            actions = pick.integers(8, size=2)
            _, vector, scalar, terminated, truncated = batch.step(actions)
            for r, env in enumerate(alone):
                if done[r]:
                    continue
                _, reward, term, trunc, _ = env.step(actions[r])
                assert (term, trunc) == (terminated[r], truncated[r])
                if env_class is GazeMOEnv:
                    assert np.array_equal(reward, vector[r]) and reward.dtype == vector.dtype
                else:
                    assert reward == scalar[r]
                done[r] = term or trunc


def test_buffered_draws_give_the_generators_numbers_and_end_state():
    plan = np.random.default_rng(7)
    for seed in range(40):
        real, mine = np.random.default_rng(seed), np.random.default_rng(seed)
        if seed % 3 == 0:  # a generator holding a kept 32-bit half
            real.integers(5), mine.integers(5)
        draws = BufferedDraws(mine)
        for _ in range(int(plan.integers(1, 300))):  # across block refills
            kind = int(plan.integers(4))
            if kind == 0:
                assert draws.random() == real.random()
            else:
                n = (int(plan.choice([1, 2, 3, 8, 1999, 2000])), int(plan.integers(1, 2**32 - 1)),
                     int(plan.choice([2**31 + 1, 3 * 2**30 + 7, 2**32 - 1])))[kind - 1]  # the last: rejections
                assert draws.integers(n) == real.integers(n)
        assert draws.release().bit_generator.state == real.bit_generator.state
    with pytest.raises(TypeError, match="PCG64"):
        BufferedDraws(np.random.Generator(np.random.MT19937(0)))


def test_the_batched_env_draws_its_scenes_as_the_env_alone_and_hands_its_generator_back():
    kwargs = [dict(scenes="sim", sim_seed=1), dict(scenes="mix", sim_seed=2),
              dict(scenes="sim", sim_seed=3, noise={"miss_rate": 0.2})]  # noise: the env's own generator
    alone = [GazeEnv(**kw) for kw in kwargs]
    batch = GazeBatch([GazeEnv(**kw) for kw in kwargs])
    for episode in range(300):
        seed = 11 if episode in (0, 150) else None  # a seeded reset again mid-way
        for r, env in enumerate(alone):
            obs = env.reset(seed=None if seed is None else seed + r)[0]
            scene, _ = batch.reset(r, seed=None if seed is None else seed + r)
            assert batch.envs[r].trial is not None and batch.envs[r].trial.scene == env.trial.scene
            assert batch.gaze[r] == env.gaze and np.array_equal(obs[:-8], scene[:-8])
    envs = batch.envs
    batch.keep([1])
    assert [envs[r].np_random.bit_generator.state for r in (0, 2)] == [alone[r].np_random.bit_generator.state
                                                                       for r in (0, 2)]
    batch.keep([])
    assert envs[1].np_random.bit_generator.state == alone[1].np_random.bit_generator.state
    assert all(isinstance(env.np_random, np.random.Generator) for env in envs)


def _runs():
    """Tabular runs differing in everything a row may differ in: seed, mode, learner settings,
    scenes, perception noise, the reward's constants, max_steps."""
    runs = []
    for method, agent in (("vql", VQLConfig), ("mol", MOLConfig)):
        for seed, mode in ((0, "eps"), (1, "hab"), (2, "ahab")):
            runs.append(TrainConfig(method=method, mode=mode, seed=seed, episodes=400, agent=agent(seed=seed)))
        runs.append(TrainConfig(method=method, mode="hab", seed=3, episodes=300, protocol="seen", scenes="mix",
                                agent=agent(seed=3, alpha=0.3, init_q=-0.5),
                                env={"noise": {"miss_rate": 0.1, "distance_sigma_m": 0.2}, "t_max": 20}))
        runs.append(TrainConfig(method=method, mode="eps", seed=4, episodes=500, max_steps=900, agent=agent(seed=4)))
    runs.append(TrainConfig(method="mol", mode="eps", seed=5, episodes=300,
                            agent=MOLConfig(seed=5, weights=(0.5, 0.1, 0.1, 0.1, 0.1, 0.1)),
                            env={"ea_scale": 50.0, "mis_gaze_penalty": 1.0}))
    return runs


@pytest.mark.blas_equality
def test_tabular_runs_in_lockstep_equal_each_run_alone_bit_for_bit():
    configs = _runs()
    together = train_many(configs)
    assert {r.timing.batched_with for r in together} == {5, 6}  # VQL's 5 rows, MOL's 6
    for config, batched in zip(configs, together):
        alone = train(config)
        assert batched.training == alone.training, config.name
        a, b = batched.agent.state_dict(), alone.agent.state_dict()
        assert a["keys"].tolist() == b["keys"].tolist()
        assert np.array_equal(a["q"], b["q"])
        assert a["rng"] == b["rng"]
        assert checkpoint_bytes(batched.agent) == checkpoint_bytes(alone.agent)
        assert batched.exploration.state_dict() == alone.exploration.state_dict()
