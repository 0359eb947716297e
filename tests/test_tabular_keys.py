"""The tabular learners' process-wide key cache, their deep copy and MOL's unseen-state scalar Q
(docs/design.md#compiled-walks): never a stale key, the same numbers as without them."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from rlbam.agents import tabular
from rlbam.agents.mol import MOLAgent, MOLConfig
from rlbam.agents.vql import VQLAgent
from rlbam.envs import GazeEnv, tabular_key
from rlbam.learning.evaluation import run_test_episodes
from rlbam.world.observation import DIST, GAZE_OFFSET, OBJECT_OFFSET, SLOT_DIM


@pytest.fixture(scope="module")
def env() -> GazeEnv:
    return GazeEnv("test")


@pytest.fixture(autouse=True)
def fresh_cache():
    tabular.clear_key_cache()
    yield
    tabular.clear_key_cache()


def observations(env: GazeEnv) -> list[np.ndarray]:
    return [env.reset(options={"index": k, "gaze": g})[0] for k in range(51) for g in (0, 5)]


def variants(obs: np.ndarray) -> list[np.ndarray]:
    """``obs`` with its scene changed a little: the object flag, a person's distance (its rank),
    a person removed, a last bit of a feature."""
    out = []
    flipped = obs.copy()
    flipped[OBJECT_OFFSET] = 1.0 - flipped[OBJECT_OFFSET]
    out.append(flipped)
    attended = obs.copy()
    attended[OBJECT_OFFSET], attended[OBJECT_OFFSET + 1] = 1.0, 1.0  # attended
    out.append(attended)
    if obs[0] > 0.5:
        far = obs.copy()
        far[DIST] += 5.0  # the first person is now the farthest: the ranks change
        out.append(far)
        gone = obs.copy()
        gone[:SLOT_DIM] = 0.0
        out.append(gone)
    bit = obs.copy()
    bit[DIST] = np.nextafter(bit[DIST], np.float32(np.inf))
    out.append(bit)
    return out


def test_cached_keys_are_never_stale(env):
    """Every observation, and every variant of its scene met after it was cached, keys as
    ``tabular_key``, for one agent and for another of the same process."""
    first, second = VQLAgent(), MOLAgent()
    for obs in observations(env):
        for o in [obs, *variants(obs)]:
            want = tabular_key(o)
            assert first.key(o) == want
            assert second.key(o) == want  # a hit in the process's cache
            assert first.key(o.astype(np.float64)) == want


def test_a_changed_scene_does_not_hit(env):
    obs = env.reset(options={"index": 3, "gaze": 2})[0]
    agent = VQLAgent()
    k = agent.key(obs)
    flipped = obs.copy()
    flipped[OBJECT_OFFSET] = 1.0 - flipped[OBJECT_OFFSET]
    assert agent.key(flipped) == tabular_key(flipped) != k
    moved = obs.copy()
    moved[GAZE_OFFSET + 2], moved[GAZE_OFFSET + 4] = 0.0, 1.0  # the same scene, another gaze
    assert agent.key(moved) == k + 2


def test_the_cache_is_bounded(env, monkeypatch):
    monkeypatch.setattr(tabular, "_SCENE_CACHE_MAX", 3)
    agent = VQLAgent()
    for obs in observations(env):
        assert agent.key(obs) == tabular_key(obs)
        scenes, whole = tabular.key_cache_size()
        assert 0 < scenes <= 3 and 0 < whole <= 3 * 8
    assert agent.key(observations(env)[0]) == tabular_key(observations(env)[0])


def trained(agent, env: GazeEnv):
    rng = np.random.default_rng(5)
    for k in range(0, 51, 2):
        for g in range(8):
            obs = env.reset(options={"index": k, "gaze": g})[0]
            agent.table[agent.key(obs)] = rng.normal(size=agent.row_shape)
    agent.rng.random(7)
    return agent


@pytest.mark.parametrize("make", [VQLAgent, lambda: MOLAgent(MOLConfig(weights=(1.0, 0.5, 0.25, 2.0, 1.0, 0.1)))])
def test_deep_copy_is_independent_and_scores_alike(env, make):
    agent = trained(make(), env)
    state = copy.deepcopy(agent.state_dict())
    twin = copy.deepcopy(agent)
    assert type(twin) is type(agent) and twin.config == agent.config and twin.config is not agent.config
    assert list(twin.table) == list(agent.table)
    assert all(np.array_equal(twin.table[k], agent.table[k]) and twin.table[k] is not agent.table[k]
               for k in agent.table)
    assert twin.rng is not agent.rng and twin.rng.bit_generator.state == agent.rng.bit_generator.state
    # scoring the copy: the same episodes as scoring a plain deep copy of the state, the original untouched
    reference = make()
    reference.load_state_dict(copy.deepcopy(state))
    assert run_test_episodes(twin, iterations=2, seed=3) == run_test_episodes(reference, iterations=2, seed=3)
    assert twin.rng.bit_generator.state == reference.rng.bit_generator.state
    for row in twin.table.values():
        row += 1.0
    after = agent.state_dict()
    assert after["rng"] == state["rng"] and np.array_equal(after["q"], state["q"])
    assert list(after["keys"]) == list(state["keys"])


def test_mol_unseen_scalar_q_is_scalarise_of_init(env):
    agent = MOLAgent(MOLConfig(init_q=-0.3, weights=(1.0, 0.5, 0.25, 2.0, 1.0, 0.1)))
    obs = env.reset(options={"index": 4, "gaze": 1})[0]
    q = agent.q_values(obs)
    want = (np.full((8, 6), -0.3) * agent.weights).sum(axis=1)
    assert q.tobytes() == want.tobytes() and q.flags.writeable
    q[:] = 9.0  # a copy: the next unseen state's Q is not changed
    assert agent.q_values(obs).tobytes() == want.tobytes()
    agent.table[agent.key(obs)] = np.arange(48.0).reshape(8, 6)
    assert agent.q_values(obs).tobytes() == agent.scalarise(np.arange(48.0).reshape(8, 6)).tobytes()


def test_deep_copy_keeps_shared_references(env):
    agent = trained(VQLAgent(), env)
    k = next(iter(agent.table))
    twin, table, row = copy.deepcopy([agent, agent.table, agent.table[k]])
    assert table is twin.table and row is twin.table[k] and table is not agent.table
    assert copy.deepcopy(agent, {}).table.keys() == agent.table.keys()
