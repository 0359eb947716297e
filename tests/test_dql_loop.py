"""What DQL training does around its matrix products, cut further (docs/design.md#dqls-step-overhead):
each fast path against its readable reference, bit for bit -- the target network's per-layer
compiled calls, acting's compiled argmax and tie test, Adam's per-step constants, the replay's
in-place keep, and GazeRows' compiled step and its reset without the env's observation."""

from __future__ import annotations

import numpy as np
import pytest

from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig
from rlbam.agents.dql.adam import AdamSchedule, adam_constants
from rlbam.agents.dql.fast import NumpyLearner
from rlbam.agents.dql.kernels import bias_best_reference, bias_relu_reference, kernels, target_max_reference
from rlbam.agents.dql.params import initial_params
from rlbam.envs import GazeEnv
from rlbam.envs.rows import GazeRows
from rlbam.world.perception import PerceptionNoise

from test_dql_kernels import filled_replay, same_bits, spiky


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_per_layer_target_kernels_are_the_per_run_ones(dtype):
    """bias_relu_rows and target_max_rows on every run at once = the numpy references run by run
    on each run's own first M rows (M = max(n, 2), none for n = 0; n = B too)."""
    rng = np.random.default_rng(4)
    k = kernels()
    R, B, H = 5, 16, 33
    counts = np.array([0, 1, 7, 16, 3], dtype=np.intp)
    with np.errstate(all="ignore"):
        h, b = spiky(rng, (R, B, H), dtype), spiky(rng, (R, H), dtype)
        mine = h.copy()
        k.bias_relu_rows(mine, b, counts)
        ref = h.copy()
        for r, n in enumerate(counts.tolist()):
            if n:
                m = min(max(n, 2), B)
                bias_relu_reference(ref[r:r + 1, :m], b[r:r + 1])
        assert same_bits(mine, ref)  # the rows past M untouched too

        q, b3 = spiky(rng, (R, B, 8), dtype), rng.normal(size=(R, 8)).astype(dtype)
        q[2, 1] = 2.0  # a tie of every action
        cols = np.stack([rng.permutation(B) for _ in range(R)]).astype(np.intp)
        gamma = np.dtype(dtype).type(0.988)
        y = rng.normal(size=(R, B)).astype(dtype)
        mine, ref = y.copy(), y.copy()
        k.target_max_rows(q, b3, gamma, cols, counts, mine)
        for r, n in enumerate(counts.tolist()):
            target_max_reference(q[r:r + 1], b3[r], gamma, cols[r], n, ref[r])
        assert same_bits(mine, ref)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_actings_compiled_argmax_and_tie_test_are_numpys(dtype):
    rng = np.random.default_rng(5)
    k = kernels()
    with np.errstate(all="ignore"):
        for _ in range(20):
            q, b = spiky(rng, (40, 1, 8), dtype), spiky(rng, (40, 8), dtype)
            q[3, 0, :] = 1.0  # every action tied,
            b[3] = 0.0
            q[4, 0, 2:5] = 7.0  # three tied at the top,
            b[4] = 0.0
            q[5, 0, 0], q[5, 0, 1], b[5] = -0.0, 0.0, 0.0  # -0 and 0 equal
            ref_q, ref_best, ref_tied = bias_best_reference(q, b)
            best, tied = np.empty(40, dtype=np.intp), np.empty(40, dtype=np.bool_)
            mine = q.copy()
            k.bias_best(mine, b, best, tied)
            assert same_bits(mine[:, 0], ref_q)
            assert best.tolist() == ref_best and tied.tolist() == ref_tied


def test_q_best_is_q_with_numpys_argmax():
    """The learner's acting pass against its q() and the numpy tail it replaced."""
    R = 4
    lr = NumpyLearner(DQLConfig(), R)
    for r in range(R):
        lr.init_row(r, initial_params(DQLConfig(seed=r)))
    X = np.random.default_rng(6).random((R, 1, 131)).astype(np.float32)
    X[1] = 0.0  # an observation all zeros: its Q-values are the biases' path alone
    q, best, tied = lr.q_best(X)
    ref_q = lr.q(X)[:, 0]
    assert same_bits(q, ref_q)
    assert best == ref_q.argmax(axis=1).tolist()
    assert tied == [bool(np.count_nonzero(ref_q[r] == ref_q[r, best[r]]) > 1) for r in range(R)]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("kwargs", [{}, {"learning_rate": 3e-4, "adam_betas": (0.8, 0.95), "adam_eps": 1e-6}], ids=str)
def test_adams_schedule_is_adam_constants(dtype, kwargs):
    config = DQLConfig(**kwargs)
    schedule = AdamSchedule(config, dtype)
    for t in list(range(1, 400)) + list(range(400, 200_000, 997)):
        c = adam_constants(config, t, dtype)
        mine = schedule.at(t)
        ref = (c.one_minus_b1, c.b2, c.one_minus_b2, c.bias2_sqrt, c.eps, c.step)
        assert all(type(a) is type(b) and a == b for a, b in zip(mine, ref)), t


def test_replay_keep_in_place_is_take():
    replay, twin = filled_replay(5, np.float32), filled_replay(5, np.float32)
    kept = twin.take([1, 3, 4])
    replay.keep([1, 3, 4])
    assert (replay.R, replay.pos, replay.size) == (kept.R, kept.pos, kept.size)
    for name in ("obs", "next_obs", "scal"):
        assert same_bits(getattr(replay, name), getattr(kept, name)), name
    rngs, twins = [np.random.default_rng(s) for s in range(3)], [np.random.default_rng(s) for s in range(3)]
    for mine, ref in zip(replay.sample(rngs, 32), kept.sample(twins, 32)):
        if isinstance(mine, np.ndarray):
            assert same_bits(mine, ref)
    with pytest.raises(ValueError):
        replay.keep([2, 0])


def test_a_batch_that_pops_runs_goes_on_as_the_runs_alone():
    """DQLBatch.pop keeps the remaining runs in place (Replay.keep): each goes on exactly as alone."""
    env = GazeEnv("mix", sim_seed=0)
    configs = [DQLConfig(seed=s, warmup_steps=32, batch_size=16, buffer_size=300) for s in range(4)]
    batch = DQLBatch([DQLAgent(c) for c in configs])
    alone = [DQLAgent(c) for c in configs]
    rng = np.random.default_rng(7)
    obs = np.stack([env.reset(seed=s)[0] for s in range(4)])
    for step in range(120):
        if step == 60:
            popped = batch.pop([0, 2])
            for agent, ref in zip(popped, (alone[0], alone[2])):
                assert same_bits(agent.core.replay.obs, ref.core.replay.obs)
            alone = [alone[1], alone[3]]
            obs = obs[[1, 3]]
        R = len(alone)
        eps = [0.3] * R
        actions = batch.select(obs, eps)
        assert actions == [agent.select(obs[r], 0.3) for r, agent in enumerate(alone)]
        nxt = rng.random((R, 131)).astype(np.float32)
        rewards, dones = -rng.random(R), rng.random(R) < 0.4
        batch.observe(obs, actions, rewards, nxt, dones)
        for r, agent in enumerate(alone):
            agent.observe(obs[r], actions[r], float(rewards[r]), nxt[r], bool(dones[r]))
        obs = nxt
    for r, agent in enumerate(batch.split()):
        for name, value in alone[r].params().items():
            assert same_bits(agent.params()[name], value), name


def test_gaze_rows_compiled_step_and_reset_are_the_numpy_ones():
    """GazeRows' compiled step against its numpy step_reference (observations, rewards, success,
    truncation, counters and the told rows), and its reset (the reset's draws only) against
    GazeEnv.reset, with perception noise (the env's own reset) too."""
    def make(s: int) -> GazeEnv:
        noise = PerceptionNoise(distance_sigma_m=0.2) if s == 2 else None
        return GazeEnv("mix", sim_seed=s, t_max=5, mis_gaze_penalty=1.0 + s, noise=noise)

    rows = GazeRows([make(s) for s in range(3)], [np.inf, 300, np.inf])
    ref = GazeRows([make(s) for s in range(3)], [np.inf, 300, np.inf])
    twins = [make(s) for s in range(3)]
    for r in range(3):
        assert same_bits(rows.begin(r, 20 + r, 2), twins[r].reset(seed=20 + r)[0])
        ref.begin(r, 20 + r, 2)
    rng = np.random.default_rng(8)
    for _ in range(400):
        actions = rng.integers(8, size=3).tolist()
        out, expected = rows.step(actions), ref.step_reference(actions)
        for mine, theirs in zip(out, expected):
            assert same_bits(mine, theirs)
        assert rows.last_told.tolist() == ref.last_told.tolist()
        for name in ("obs", "gaze", "steps", "total", "returns"):
            assert same_bits(getattr(rows, name), getattr(ref, name)), name
        for r, twin in enumerate(twins):
            twin.step(actions[r])
            if out[2][r] or out[3][r]:
                tau = int(rng.integers(1, 4))
                assert same_bits(rows.begin(r, None, tau), twin.reset()[0])
                ref.begin(r, None, tau)
