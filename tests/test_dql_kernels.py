"""DQL's step overhead cut (docs/design.md#dqls-step-overhead): every fast path against its
readable reference, bit for bit -- the compiled elementwise kernels of the update, the
replay's compiled gathers, the whole update against the numpy update it replaced, and the
DQL lockstep's batched env stepping (GazeRows) against the per-row loop."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rlbam.agents.dql import DQLConfig
from rlbam.agents.dql.adam import ADAM_FLUSH_EVERY, adam_constants, numpy_adam_step
from rlbam.agents.dql.fast import NumpyLearner
from rlbam.agents.dql.kernels import (bias_relu_reference, kernels, relu_mask_reference, target_max_reference,
                                      td_grad_reference)
from rlbam.agents.dql.params import initial_params
from rlbam.agents.replay.buffer import NextObs, Replay
from rlbam.envs import GazeEnv
from rlbam.envs.rows import GazeRows
from rlbam.learning import training
from rlbam.learning.training import TrainConfig, train_many


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal as stored: the same shape and dtype, NaN where the other has NaN, every other
    value with the same bits (so -0.0 is not 0.0)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    nan = np.isnan(a) if a.dtype.kind == "f" else np.zeros(a.shape, dtype=bool)
    if a.dtype.kind == "f" and not np.array_equal(nan, np.isnan(b)):
        return False
    return a[~nan].tobytes() == b[~nan].tobytes()


def spiky(rng: np.random.Generator, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    """Random values with the awkward ones sprinkled in: +-0.0, NaN, +-inf, exact ties."""
    x = rng.normal(size=shape).astype(dtype)
    flat = x.reshape(-1)
    k = flat.size // 20
    for value in (0.0, -0.0, np.nan, np.inf, -np.inf, 1.0):
        flat[rng.integers(flat.size, size=k)] = value
    return x


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_compiled_elementwise_kernels_are_numpys_bit_for_bit(dtype):
    rng = np.random.default_rng(0)
    k = kernels()
    with np.errstate(all="ignore"):
        h, b = spiky(rng, (3, 17, 33), dtype), spiky(rng, (3, 33), dtype)
        mine, ref = h.copy(), h.copy()
        k.bias_relu(mine, b)
        bias_relu_reference(ref, b)
        assert same_bits(mine, ref)

        dh, act = spiky(rng, (3, 17, 33), dtype), spiky(rng, (3, 17, 33), dtype)
        mine, ref = dh.copy(), dh.copy()
        k.relu_mask(mine, act)
        relu_mask_reference(ref, act)
        assert same_bits(mine, ref)

        q, b3 = rng.normal(scale=3.0, size=(3, 64, 8)).astype(dtype), rng.normal(size=(3, 8)).astype(dtype)
        A, y = rng.integers(8, size=(3, 64)).astype(np.intp), rng.normal(scale=3.0, size=(3, 64)).astype(dtype)
        for loss, delta in (("huber", 1.0), ("huber", 0.7), ("mse", 1.0)):
            dt = np.dtype(dtype).type
            dq = np.empty_like(q)
            k.td_grad(q, b3, A, y, loss == "huber", -dt(delta), dt(delta), dt(delta), dt(2.0), dt(1.0 / 64), dq)
            assert same_bits(dq, td_grad_reference(q, b3, A, y, loss, delta, 64)), (loss, delta)

        qt, bt = spiky(rng, (1, 12, 8), dtype), rng.normal(size=8).astype(dtype)
        qt[0, 3] = 2.0  # an exact tie of every action
        qt[0, 4, :2] = np.nan
        cols, n, gamma = rng.permutation(40)[:12].astype(np.intp), 9, np.dtype(dtype).type(0.988)
        yt = rng.normal(size=40).astype(dtype)
        mine, ref = yt.copy(), yt.copy()
        k.target_max(qt, bt, gamma, cols, n, mine)
        target_max_reference(qt, bt, gamma, cols, n, ref)
        assert same_bits(mine, ref)


def filled_replay(R: int, dtype: type, n: int = 300, capacity: int = 256) -> Replay:
    rng = np.random.default_rng(1)
    replay = Replay(capacity, R, np.dtype(dtype))
    for _ in range(n):  # past the capacity: the buffer wraps
        obs = rng.random((R, 131)).astype(dtype)
        replay.add(obs, rng.integers(8, size=R), -rng.random(R), rng.random((R, 131)),
                   (rng.random(R) < 0.6).astype(float))
    return replay


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_replays_compiled_gathers_are_numpys(dtype):
    """sample's gathers and NextObs.live's packing against the fancy indexing they replaced."""
    R, B = 4, 64
    replay = filled_replay(R, dtype)
    rngs, twins = [np.random.default_rng(s) for s in range(R)], [np.random.default_rng(s) for s in range(R)]
    for _ in range(5):
        X, A, Rw, Xn, D = replay.sample(rngs, B)
        u = np.stack([rng.random(B) for rng in twins])
        idx = (u * replay.size).astype(np.intp)
        rows = np.arange(R)[:, None]
        scal = replay.scal[rows, idx]
        assert same_bits(X, replay.obs[rows, idx]) and same_bits(A, scal[..., 0].astype(np.intp))
        assert same_bits(Rw, scal[..., 1]) and same_bits(D, scal[..., 2]) and np.array_equal(Xn.idx, idx)
        D[0] = 1.0  # a run without a live transition,
        D[1] = 1.0
        D[1, 7] = 0.0  # one with one (padded with the first terminal row)
        packed, cols, counts = Xn.live(D)
        live = D == 0
        order = np.argsort(~live, axis=1, kind="stable")
        for r in range(R):
            n = int(live[r].sum())
            assert counts[r] == n
            if n:
                m = min(max(n, 2), B)
                assert np.array_equal(cols[r, :m], order[r, :m])
                assert same_bits(packed[r, :m], Xn.take(np.full((1, 1), r), order[r, :m][None, :])[0])


def reference_update(lr: NumpyLearner, X, A, Rw, Xn, D) -> None:
    """NumpyLearner.update as it was before the compiled kernels: plain numpy, op for op."""
    cfg, (R, B), dt = lr.config, A.shape, lr.dtype.type
    y = Rw.copy()
    live = D == 0
    counts, order = live.sum(axis=1), np.argsort(~live, axis=1, kind="stable")
    views = lr.target.views
    for r in range(R):
        n = int(counts[r])
        if n == 0:
            continue
        cols = order[r, :min(max(n, 2), B)]
        Xr = Xn.take(np.full((1, 1), r), cols[None, :]) if isinstance(Xn, NextObs) else Xn[r, cols][None]
        W1, b1, W2, b2, W3, b3 = [v[r:r + 1] for v in views]
        h = np.maximum(Xr @ W1 + b1[:, None], 0)
        h = np.maximum(h @ W2 + b2[:, None], 0)
        nxt = (h @ W3 + b3[:, None])[0].max(axis=1) * dt(cfg.gamma)
        y[r, cols[:n]] += nxt[:n]
    W1, b1, W2, b2, W3, b3 = lr.params.views
    gW1, gb1, gW2, gb2, gW3, gb3 = lr.grads.views
    h1 = X @ W1
    h1 += b1[:, None]
    np.maximum(h1, 0, out=h1)
    h2 = h1 @ W2
    h2 += b2[:, None]
    np.maximum(h2, 0, out=h2)
    dq = td_grad_reference(h2 @ W3, b3, A, y, cfg.loss, cfg.huber_delta, B)  # tested alone above
    ones = np.ones((R, 1, B), dtype=lr.dtype)
    np.matmul(h2.transpose(0, 2, 1), dq, out=gW3)
    np.matmul(ones, dq, out=gb3[:, None])
    dh = dq @ W3.transpose(0, 2, 1)
    dh *= h2 > 0
    np.matmul(h1.transpose(0, 2, 1), dh, out=gW2)
    np.matmul(ones, dh, out=gb2[:, None])
    dh = dh @ W2.transpose(0, 2, 1)
    dh *= h1 > 0
    np.matmul(X.transpose(0, 2, 1), dh, out=gW1)
    np.matmul(ones, dh, out=gb1[:, None])
    if cfg.max_grad_norm is not None:  # torch's clip_grad_norm_, each run's norm alone
        sq = np.zeros(R)
        for view in lr.grads.views:
            for r in range(R):
                flat = view[r:r + 1].reshape(1, -1)
                sq[r] += np.einsum("rp,rp->r", flat, flat)[0]  # the learner's sum, in its dtype
        norm = np.sqrt(sq)
        if np.any(norm > cfg.max_grad_norm):
            coef = np.minimum(cfg.max_grad_norm / (norm + 1e-6), 1.0).astype(lr.dtype)
            for view in lr.grads.views:
                view *= coef.reshape((R,) + (1,) * (view.ndim - 1))
    lr.t += 1
    numpy_adam_step(lr.params.flat, lr.grads.flat, lr.m.flat, lr.v.flat, adam_constants(cfg, lr.t, lr.dtype),
                    flush=lr.t % ADAM_FLUSH_EVERY == 0)


@pytest.mark.parametrize("kwargs", [{}, {"dtype": "float64"}, {"loss": "mse", "learning_rate": 1e-4},
                                    {"huber_delta": 0.5, "max_grad_norm": 0.3}], ids=str)
def test_the_update_equals_the_numpy_update_it_replaced(kwargs):
    """Many updates of 3 stacked runs: the same weights, target and Adam moments, bit for bit,
    with next observations as a NextObs and as a plain array."""
    R = 3
    config = DQLConfig(**kwargs)
    fast, ref = NumpyLearner(config, R), NumpyLearner(config, R)
    for r in range(R):
        fast.init_row(r, initial_params(DQLConfig(**kwargs, seed=r)))
        ref.init_row(r, initial_params(DQLConfig(**kwargs, seed=r)))
    replay = filled_replay(R, np.dtype(config.dtype).type)
    rngs = [np.random.default_rng(s) for s in range(R)]
    for step in range(120):
        X, A, Rw, Xn, D = replay.sample(rngs, config.batch_size)
        if step % 3 == 0:
            D[step % R] = 1.0  # now and then a run with no live transition
        nxt = Xn if step % 2 else Xn.all()
        fast.update(X, A, Rw, nxt, D)
        reference_update(ref, X, A, Rw, nxt, D)
        if step % 40 == 39:
            for r in range(R):
                fast.sync_target(r)
                ref.sync_target(r)
    for name in ("params", "target", "m", "v", "grads"):
        assert getattr(fast, name).flat.tobytes() == getattr(ref, name).flat.tobytes(), name


def test_gaze_rows_step_as_the_envs_do():
    """GazeRows against GazeEnv.step on twin envs: the same observations, rewards, success and
    truncation, step by step and through resets (a short t_max truncates often)."""
    envs = [GazeEnv("mix", sim_seed=s, t_max=4, mis_gaze_penalty=1.5 + s) for s in range(3)]
    twins = [GazeEnv("mix", sim_seed=s, t_max=4, mis_gaze_penalty=1.5 + s) for s in range(3)]
    rows = GazeRows(envs, [np.inf] * 3)
    obs = np.stack([rows.resetter(r, 2)(10 + r) for r in range(3)])
    ref = np.stack([twin.reset(seed=10 + r)[0] for r, twin in enumerate(twins)])
    assert same_bits(obs, ref)
    rng = np.random.default_rng(3)
    returns, total = [0.0] * 3, 0
    for _ in range(200):
        actions = rng.integers(8, size=3).tolist()
        nxt, reward, term, trunc = rows.step(actions)
        total += 1
        for r, twin in enumerate(twins):
            o, rw, te, tr, info = twin.step(actions[r])
            returns[r] += rw
            assert same_bits(nxt[r], o) and reward[r] == rw and (term[r], trunc[r]) == (te, tr)
            assert rows.counts(r) == (info["steps"], total, returns[r])
            if te or tr:
                assert same_bits(rows.resetter(r, 2)(None), twin.reset()[0])
                returns[r] = 0.0
    with pytest.raises(TypeError):
        GazeRows([training.make_env(TrainConfig(method="mol", episodes=1))], [np.inf])


def record_text(result: training.TrainResult) -> str:
    rec = result.record(training.train_spec(result.config, evaluate=False)).to_dict()
    return json.dumps({k: v for k, v in rec.items() if k not in ("timing", "provenance")}, sort_keys=True)


class _SteppedAlone(GazeEnv):
    """A GazeEnv by another class: the lockstep loop steps it row by row (no GazeRows)."""


def test_the_lockstep_with_gaze_rows_equals_the_per_row_loop(monkeypatch):
    """The DQL lockstep with its envs stepped together equals, run for run, the loop that steps
    each run's env itself (every mode; truncations, dishabituation, max_steps mid-episode)."""
    configs = [
        TrainConfig(method="dql", mode="hab", seed=0, episodes=160, protocol="seen", scenes="mix", env={"t_max": 12}),
        TrainConfig(method="dql", mode="ahab", seed=1, episodes=140, protocol="seen", scenes="mix"),
        TrainConfig(method="dql", mode="eps", seed=2, episodes=10_000, max_steps=500, protocol="seen", scenes="test"),
        TrainConfig(method="dql", mode="hab", seed=3, episodes=90, protocol="seen", scenes="mix",
                    exploration={"mode": "hab", "tau": 2, "literal": True}),
    ]
    made = []

    class Spy(GazeRows):
        def __init__(self, *args):
            made.append(len(args[0]))
            super().__init__(*args)

    monkeypatch.setattr(training, "GazeRows", Spy)
    together = train_many(configs)
    assert made == [4]  # the four runs' envs stepped together
    made.clear()
    make_env = training.make_env

    def per_row(config):
        env = make_env(config)
        env.__class__ = _SteppedAlone
        return env

    monkeypatch.setattr(training, "make_env", per_row)
    alone = train_many(configs)
    assert made == []  # each env stepped by itself
    for a, b in zip(together, alone):
        assert record_text(a) == record_text(b), a.config.name
        assert a.training.reset_episodes == b.training.reset_episodes
        for name, value in a.agent.params().items():
            assert np.array_equal(b.agent.params()[name], value)
    assert sum(r.training.reset_episodes for r in together) > 0  # dishabituation was exercised
