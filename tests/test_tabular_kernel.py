"""The compiled tabular run (docs/design.md#tabular-lockstep): its PCG64 draws equal numpy's, its
exploration schedule equals rlbam.learning.exploration step by step, and its runs equal the
Python lockstep and each run trained alone, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from rlbam.agents import tabular_kernel as kernel
from rlbam.agents.mol import MOLConfig
from rlbam.agents.vql import VQLAgent, VQLConfig
from rlbam.envs.gaze import GazeEnv
from rlbam.learning.exploration import ExplorationConfig, make_exploration
from rlbam.learning.tabular_fast import compiles, schedule_arrays
from rlbam.learning.training import TrainConfig, checkpoint_bytes, train, train_many


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_compiled_pcg64_draws_what_numpy_draws_and_ends_in_its_state(seed):
    ref, mine = np.random.default_rng(seed), np.random.default_rng(seed)
    ref.integers(8)
    mine.integers(8)  # a buffered 32-bit half to start from
    gen = kernel.pack_generator(mine)
    plan = np.random.default_rng(100 + seed)
    for _ in range(5000):
        kind = int(plan.integers(5))
        if kind == 0:
            assert kernel.random(gen) == ref.random()
        elif kind == 1:
            n = int(plan.integers(1, 10))  # 1: no draw
            assert kernel.integers(gen, n) == ref.integers(n)
        elif kind == 2:
            assert kernel.integers(gen, 3_000_000_000) == ref.integers(3_000_000_000)  # numpy's rejections
        elif kind == 3:
            assert kernel.next_raw(gen) == ref.bit_generator.random_raw()
        else:
            assert kernel.integers(gen, 2**32 - 1) == ref.integers(2**32 - 1)
    kernel.unpack_generator(gen, mine)
    assert mine.bit_generator.state == ref.bit_generator.state
    assert mine.random() == ref.random()
    with pytest.raises(TypeError, match="PCG64"):
        kernel.pack_generator(np.random.Generator(np.random.MT19937(0)))


SCHEDULES = [
    ExplorationConfig(mode="eps", decay=0.9, minimum=0.05),
    ExplorationConfig(mode="hab", tau=3, decay=0.9, minimum=0.05),
    ExplorationConfig(mode="hab", tau=3, decay=0.9, minimum=0.05, literal=True),
    ExplorationConfig(mode="ahab", tau=3, tau_min=2, tau_max=12, window=5, percentile=80.0, multiplier=1.5, decay=0.97),
    ExplorationConfig(mode="ahab", tau=10, window=7, percentile=95.0, literal=True),
]


@pytest.mark.parametrize("config", SCHEDULES, ids=lambda c: f"{c.mode}{'-literal' if c.literal else ''}-tau{c.tau}")
def test_the_compiled_schedule_equals_exploration_step_by_step(config):
    ref, mine = make_exploration(config), make_exploration(config)
    t_max = 20
    xf, xi, pf, pi, lengths, tau_table = schedule_arrays(mine, t_max)
    plan = np.random.default_rng(7)
    taus = set()
    for _ in range(600):
        ref.begin_episode()
        kernel.begin_episode(xi)
        assert (xf[0], xi[0]) == (ref.epsilon, ref.threshold())
        n = int(plan.integers(1, t_max + 1))
        goal = n < t_max and plan.random() < 0.7
        for step in range(1, n + 1):
            reached = goal and step == n
            ref.after_step(step, reached)
            kernel.after_step(xf, xi, pi, step, reached)
            assert xf[0] == ref.epsilon
        resets = kernel.end_episode(xf, xi, pf, pi, lengths, tau_table, goal)
        ref.end_episode(goal)
        assert resets == ref.resets_per_episode[-1]
        assert (xf[0], xi[0]) == (ref.epsilon, ref.threshold())
        if config.mode != "eps":
            assert xf[1] == ref.eps_prev
        taus.add(ref.threshold())
    assert len(taus) > 2 if config.mode == "ahab" else taus == {config.tau}  # AHAB's tau did adapt


def _runs():
    """Noise-free runs (all compiled): mixed scenes, literal habituation, AHAB with a small
    window, a short t_max, reward constants, MOL weights, max_steps mid-episode."""
    literal = ExplorationConfig(mode="hab", tau=4, literal=True)
    small = ExplorationConfig(mode="ahab", tau=5, tau_min=3, tau_max=15, window=10, percentile=90.0)
    return [
        TrainConfig(method="vql", mode="hab", seed=6, episodes=400, protocol="seen", scenes="mix",
                    agent=VQLConfig(seed=6, alpha=0.3, init_q=-0.5), exploration=literal, env={"t_max": 12}),
        TrainConfig(method="vql", mode="ahab", seed=7, episodes=500, exploration=small, agent=VQLConfig(seed=7)),
        TrainConfig(method="vql", mode="eps", seed=8, episodes=400, max_steps=777, agent=VQLConfig(seed=8, gamma=0.5),
                    env={"ea_scale": 50.0, "mis_gaze_penalty": 1.0}),
        TrainConfig(method="mol", mode="hab", seed=6, episodes=400, protocol="seen", scenes="mix",
                    agent=MOLConfig(seed=6, alpha=0.3, init_q=-0.5), exploration=literal, env={"t_max": 12}),
        TrainConfig(method="mol", mode="ahab", seed=7, episodes=500, exploration=small,
                    agent=MOLConfig(seed=7, weights=(0.5, 0.1, 0.1, 0.1, 0.1, 0.1))),
        TrainConfig(method="mol", mode="eps", seed=8, episodes=400, max_steps=777, agent=MOLConfig(seed=8),
                    env={"ea_scale": 50.0, "mis_gaze_penalty": 1.0, "profile": "high-contact"}),
    ]


def _same(a, b, name):
    assert a.training == b.training, name
    sa, sb = a.agent.state_dict(), b.agent.state_dict()
    assert sa["keys"].tolist() == sb["keys"].tolist(), name
    assert np.array_equal(sa["q"], sb["q"]), name
    assert sa["rng"] == sb["rng"], name
    assert checkpoint_bytes(a.agent) == checkpoint_bytes(b.agent), name
    assert a.exploration.state_dict() == b.exploration.state_dict(), name


@pytest.mark.blas_equality
def test_compiled_runs_equal_the_python_lockstep_and_each_run_alone():
    configs = _runs()
    compiled = train_many(configs)
    python = train_many(configs, progress=lambda p: None)  # a progress to call per episode: the Python lockstep
    assert any(r.training.steps_total == 777 and r.exploration.state_dict()["in_episode"] for r in compiled)
    for config, c, p in zip(configs, compiled, python):
        _same(c, p, config.name)
        _same(c, train(config), config.name)


def test_only_what_the_kernel_reproduces_is_compiled():
    plain = GazeEnv("sim", sim_seed=1)
    schedule = make_exploration(ExplorationConfig(mode="hab"))
    assert compiles(plain, VQLAgent(VQLConfig()), schedule)
    assert not compiles(GazeEnv("sim", sim_seed=1, noise={"miss_rate": 0.1}), VQLAgent(VQLConfig()), schedule)
    trained = VQLAgent(VQLConfig())
    trained.table[5] = np.zeros(8)
    assert not compiles(plain, trained, schedule)
    begun = make_exploration(ExplorationConfig(mode="hab"))
    begun.begin_episode()
    assert not compiles(plain, VQLAgent(VQLConfig()), begun)
    mt = VQLAgent(VQLConfig())
    mt.rng = np.random.Generator(np.random.MT19937(0))
    assert not compiles(plain, mt, schedule)


@pytest.mark.parametrize("scenes", ["sim", "mix", "test", "stress"])
def test_pool_states_are_states_in_pool(scenes):
    from rlbam.envs.gaze import states_in_pool
    from rlbam.world.training_distribution import pool_states

    env = GazeEnv(scenes, sim_seed=3)
    for name in ("stress", "test"):
        expected = states_in_pool(env.trials, name)
        assert pool_states(env.trials, name, env.profile) == expected
        assert pool_states(env.trials, name, env.profile) == expected  # from the kept facts
    if scenes != "test":
        assert pool_states(env.trials, "stress", env.profile)  # the empty room is in every simulator pool


def test_trained_on_reads_as_the_dict_run_end_fills():
    from rlbam.learning.tabular_fast import TrainedOn

    trials = GazeEnv("sim", sim_seed=2).trials[:5]
    met = TrainedOn(trials, [3, 0, 4], [7, 0, 0, 2, 1])
    assert dict(met) == {id(trials[3]): [trials[3], 2], id(trials[0]): [trials[0], 7], id(trials[4]): [trials[4], 1]}
    assert list(met) == [id(trials[3]), id(trials[0]), id(trials[4])] and len(met) == 3  # first met first
    with pytest.raises(KeyError):
        met[id(trials[1])]
