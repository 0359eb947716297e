"""VQL and MOL: update arithmetic, random tie-breaking, epsilon-greedy, checkpoints, learning."""

from __future__ import annotations

import numpy as np
import pytest

from rlbam.agents.mol import MOLAgent, MOLConfig
from rlbam.agents.vql import VQLAgent, VQLConfig
from rlbam.envs import GazeEnv, GazeMOEnv, tabular_key
from rlbam.learning.exploration import ExplorationConfig, make_exploration
from rlbam.world.scene import N_ACTIONS

ALPHA, GAMMA = 0.1, 0.988


@pytest.fixture(scope="module")
def env() -> GazeEnv:
    return GazeEnv("test")


def obs_of(env: GazeEnv, index: int, gaze: int) -> np.ndarray:
    obs, _ = env.reset(options={"index": index, "gaze": gaze})
    return obs


def test_key_is_tabular_key(env):
    agent = VQLAgent()
    for k in range(51):
        for g in (0, 3, 7):
            obs = obs_of(env, k, g)
            assert agent.key(obs) == tabular_key(obs)
            assert agent.key(obs.astype(np.float64)) == tabular_key(obs)  # dtype does not matter


# -- VQL -------------------------------------------------------------------------------------
def test_vql_update_is_eq1(env):
    agent = VQLAgent(VQLConfig(alpha=ALPHA, gamma=GAMMA))
    s, s2 = obs_of(env, 5, 0), obs_of(env, 5, 2)
    agent.table[agent.key(s2)] = np.array([-1.0, -4.0, 0.5, -2.0, 0.0, -3.0, -1.5, 0.25])
    agent.observe(s, 2, -2.5, s2, terminated=False)
    q1 = 0.0 + ALPHA * (-2.5 + GAMMA * 0.5 - 0.0)  # Eq. 1 by hand: -0.2006
    assert agent.q_values(s)[2] == pytest.approx(q1, abs=1e-15)
    assert q1 == pytest.approx(-0.2006)
    agent.observe(s, 2, -1.0, s2, terminated=False)
    q2 = q1 + ALPHA * (-1.0 + GAMMA * 0.5 - q1)
    assert agent.q_values(s)[2] == pytest.approx(q2, abs=1e-15)
    # The other actions and the next state are untouched.
    q = agent.q_values(s)
    assert np.all(np.delete(q, 2) == 0.0) and q.dtype == np.float64 and q.shape == (8,)
    assert agent.q_values(s2)[2] == 0.5


def test_vql_terminated_does_not_bootstrap(env):
    agent = VQLAgent()
    s, s2 = obs_of(env, 7, 1), obs_of(env, 7, 4)
    agent.table[agent.key(s2)] = np.full(8, 5.0)
    agent.observe(s, 4, 0.0, s2, terminated=True)
    assert agent.q_values(s)[4] == 0.0
    agent.observe(s, 3, 0.0, s2, terminated=False)  # e.g. a truncated step: bootstraps
    assert agent.q_values(s)[3] == pytest.approx(ALPHA * GAMMA * 5.0)


def test_truncation_is_bootstrapped_in_a_loop():
    # t_max = 1: the first wrong step truncates; the learner is told terminated=False.
    env = GazeEnv("test", t_max=1)
    agent = VQLAgent()
    env.reset(seed=0, options={"index": 3})
    obs, _ = env.reset(options={"index": 3, "gaze": env.goal})  # start on the goal: obs differs from nxt
    wrong = (env.goal + 1) % N_ACTIONS
    nxt, r, terminated, truncated, _ = env.step(wrong)
    assert truncated and not terminated
    agent.table[agent.key(nxt)] = np.full(8, -1.0)
    agent.observe(obs, wrong, r, nxt, terminated)
    assert agent.q_values(obs)[wrong] == pytest.approx(ALPHA * (r + GAMMA * -1.0))


def test_ties_break_at_random_and_reproducibly(env):
    obs = obs_of(env, 0, 0)
    agent = VQLAgent(VQLConfig(seed=3))
    picks = [agent.act(obs) for _ in range(800)]
    counts = np.bincount(picks, minlength=8)
    assert np.all(counts > 50), counts  # every action, roughly 100 each; not the lowest index
    again = VQLAgent(VQLConfig(seed=3))
    assert [again.act(obs) for _ in range(800)] == picks
    other = VQLAgent(VQLConfig(seed=4))
    assert [other.act(obs) for _ in range(800)] != picks
    # Ties among a subset only pick from the subset.
    agent.table[agent.key(obs)] = np.array([0.0, 1.0, 0.0, 1.0, -1.0, 1.0, 0.0, 0.0])
    assert {agent.act(obs) for _ in range(200)} == {1, 3, 5}


def test_epsilon_greedy(env):
    obs = obs_of(env, 2, 6)
    agent = VQLAgent()
    agent.table[agent.key(obs)] = np.array([0.0, -1.0, -1.0, -1.0, 2.0, -1.0, -1.0, -1.0])
    assert all(agent.select(obs, 0.0) == 4 for _ in range(300))
    counts = np.bincount([agent.select(obs, 1.0) for _ in range(4000)], minlength=8)
    assert np.all(np.abs(counts - 500) < 120), counts  # uniform, the greedy 4 included
    share = np.mean([agent.select(obs, 0.3) != 4 for _ in range(4000)])
    assert share == pytest.approx(0.3 * 7 / 8, abs=0.04)


# -- MOL -------------------------------------------------------------------------------------
def test_mol_update_uses_scalarised_greedy_next_action(env):
    w = (0.5, 0.1, 0.1, 0.1, 0.1, 0.1)
    agent = MOLAgent(MOLConfig(alpha=ALPHA, gamma=GAMMA, weights=w))
    s, s2 = obs_of(env, 9, 0), obs_of(env, 9, 7)
    nxt = np.zeros((8, 6))
    nxt[1] = [-0.1, -1.0, -1.0, -1.0, -1.0, -1.0]  # w.Q = -0.55; best on objective 0 alone
    nxt[2] = [-0.5, -0.2, -0.2, -0.2, -0.2, -0.2]  # w.Q = -0.35: the scalarised greedy a*
    nxt[[0, 3, 4, 5, 6, 7]] = -2.0
    agent.table[agent.key(s2)] = nxt
    assert agent.greedy(agent.q_values(s2)) == 2
    r = np.array([-1.0, -0.3, -0.25, -0.5, -0.1, -1.0], dtype=np.float32)
    agent.observe(s, 5, r, s2, terminated=False)
    expected = ALPHA * (r.astype(np.float64) + GAMMA * nxt[2])  # same a* = 2 for all objectives
    assert agent.vector_q(s)[5] == pytest.approx(expected, abs=1e-12)
    # Not the per-objective maxima (objective 0 would have bootstrapped from action 1).
    assert agent.vector_q(s)[5][0] != pytest.approx(ALPHA * (-1.0 + GAMMA * -0.1))
    assert agent.q_values(s)[5] == pytest.approx(expected @ np.array(w))
    assert agent.vector_q(s).shape == (8, 6)
    # Terminated: no bootstrap.
    agent.observe(s, 6, r, s2, terminated=True)
    assert agent.vector_q(s)[6] == pytest.approx(ALPHA * r.astype(np.float64))


def test_mol_weights_change_the_greedy_action(env):
    obs = obs_of(env, 4, 3)
    row = np.zeros((8, 6))
    row[:] = -1.0
    row[0] = [0.0, -0.9, -0.9, -0.9, -0.9, -0.9]  # good at task success only
    row[1] = [-0.9, 0.0, 0.0, 0.0, 0.0, 0.0]  # good at everything else
    equal = MOLAgent()
    success_only = MOLAgent(MOLConfig(weights=(1.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
    for agent in (equal, success_only):
        agent.table[agent.key(obs)] = row.copy()
    assert equal.act(obs) == 1
    assert success_only.act(obs) == 0
    assert equal.q_values(obs) == pytest.approx(row.mean(axis=1))


def test_mol_rejects_scalar_reward(env):
    agent = MOLAgent()
    with pytest.raises(ValueError, match="reward"):
        agent.observe(obs_of(env, 0, 0), 1, -1.0, obs_of(env, 0, 1), False)


# -- checkpoints -----------------------------------------------------------------------------
def _train(agent, env, episodes: int, seed: int = 0) -> None:
    expl = make_exploration(ExplorationConfig())
    env.reset(seed=seed)
    for _ in range(episodes):
        obs, _ = env.reset()
        expl.begin_episode()
        steps = 0
        while True:
            a = agent.select(obs, expl.epsilon)
            nxt, r, term, trunc, _ = env.step(a)
            agent.observe(obs, a, r, nxt, term)
            steps += 1
            expl.after_step(steps, term)
            obs = nxt
            if term or trunc:
                break
        expl.end_episode(term)
        agent.end_episode()


@pytest.mark.parametrize("cls, env_cls", [(VQLAgent, GazeEnv), (MOLAgent, GazeMOEnv)])
def test_save_load_round_trip(tmp_path, cls, env_cls):
    env = env_cls("test")
    agent = cls()
    _train(agent, env, 60)
    agent.table[(1 << 70) + 5] = np.full(agent.row_shape, -0.5)  # keys beyond 64 bits survive
    path = agent.save(tmp_path / "agent.ckpt")
    assert path == tmp_path / "agent.ckpt" and path.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["agent.ckpt"]  # no temp file left behind
    loaded = cls.load(path)
    assert type(loaded) is cls and loaded.config == agent.config
    assert set(loaded.table) == set(agent.table)
    for k in range(51):
        obs, _ = env.reset(options={"index": k})
        assert np.array_equal(loaded.q_values(obs), agent.q_values(obs))
    obs, _ = env.reset(options={"index": 11})
    assert [loaded.select(obs, 0.5) for _ in range(100)] == [agent.select(obs, 0.5) for _ in range(100)]
    # Training on continues identically.
    _train(agent, env, 20, seed=9)
    _train(loaded, env, 20, seed=9)
    assert all(np.array_equal(loaded.table[k], agent.table[k]) for k in agent.table)


def test_state_dict_round_trip_and_kind_check():
    agent = VQLAgent(VQLConfig(seed=5))
    agent.table[42] = np.arange(8.0)
    agent.rng.random(3)
    copy = VQLAgent(VQLConfig(seed=5))
    copy.load_state_dict(agent.state_dict())
    assert np.array_equal(copy.table[42], agent.table[42]) and copy.rng.random() == agent.rng.random()
    with pytest.raises(ValueError, match="agent"):
        MOLAgent().load_state_dict(agent.state_dict())
    with pytest.raises(ValueError, match="config"):
        VQLAgent(VQLConfig(seed=6)).load_state_dict(agent.state_dict())


def test_load_of_the_wrong_kind_fails(tmp_path):
    path = VQLAgent().save(tmp_path / "vql.npz")
    with pytest.raises(ValueError, match="meta.learner: the checkpoint is of 'vql', not 'mol'"):
        MOLAgent.load(path)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: VQLConfig(alpha=0.0), "alpha"),
        (lambda: VQLConfig(alpha=1.5), "alpha"),
        (lambda: VQLConfig(gamma=1.1), "gamma"),
        (lambda: VQLConfig(init_q=float("inf")), "init_q"),
        (lambda: VQLConfig(seed=-1), "seed"),
        (lambda: MOLConfig(weights=(1.0, 1.0)), "weights"),
        (lambda: MOLConfig(weights=(0.0,) * 6), "weights"),
        (lambda: MOLConfig(weights=(1.0, -1.0, 1.0, 1.0, 1.0, 1.0)), "weights"),
    ],
)
def test_config_validation_names_the_field(make, field):
    with pytest.raises(ValueError, match=rf"^{field}:"):
        make()


# -- learning --------------------------------------------------------------------------------
def test_vql_learns_first_gaze_on_test_states(env):
    # 3000 rather than 2000 episodes: Q(s, goal) is exactly 0 (terminal, reward 0) and so is
    # every untried action (init_q 0), so greedy splits ties between the goal and untried
    # actions until each wrong one was tried in each (scene, gaze); at 2000 episodes some
    # seeds sit at 0.78-0.82, at 3000 seeds 0-9 all reach >= 0.88.
    agent = VQLAgent(VQLConfig(seed=0))
    _train(agent, GazeEnv("test"), 3000)
    hits = 0
    for k in range(51):
        obs, _ = env.reset(options={"index": k})
        hits += agent.act(obs) == env.goal
    assert hits / 51 > 0.8, hits
