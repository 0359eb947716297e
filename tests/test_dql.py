"""DQL: the numpy fast path equals the torch reference, batches equal single runs,
checkpoints round-trip, ties break at random, and a short training learns the task."""

from __future__ import annotations

from dataclasses import asdict, replace

import numpy as np
import pytest

from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig, initial_params
from rlbam.agents.dql.params import PARAM_NAMES
from rlbam.envs import GazeEnv
from rlbam.learning.evaluation import run_test_episodes
from rlbam.world.scene import N_ACTIONS
from optional import HAS_TORCH, needs_torch


@pytest.fixture(scope="module")
def test_env() -> GazeEnv:
    return GazeEnv("test")


@pytest.fixture(scope="module")
def probes(test_env) -> np.ndarray:
    """Every test state at every initial gaze: 51 x 8 observations."""
    return np.stack([test_env.reset(options={"index": k, "gaze": g})[0] for k in range(51) for g in range(N_ACTIONS)])


@pytest.fixture(scope="module")
def stream() -> list[tuple]:
    """A fixed stream of random-policy transitions on the training mix (with truncations), on the
    earlier pool: the float32 tolerances below were measured on it."""
    env = GazeEnv("mix", sim_frames=300, scene_pool="pool-2000")
    rng = np.random.default_rng(7)
    obs, _ = env.reset(seed=3)
    out = []
    while len(out) < 1_700:
        a = int(rng.integers(N_ACTIONS))
        nxt, r, term, trunc, _ = env.step(a)
        out.append((obs, a, r, nxt, term, term or trunc))
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
    return out


def feed(agent: DQLAgent, transitions) -> None:
    for obs, a, r, nxt, term, end in transitions:
        agent.observe(obs, a, r, nxt, term)
        if end:
            agent.end_episode()


# -- config ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, field",
    [({"learning_rate": 0.0}, "learning_rate"), ({"gamma": 1.5}, "gamma"), ({"batch_size": 0}, "batch_size"),
     ({"loss": "l1"}, "loss"), ({"backend": "jax"}, "backend"), ({"hidden": (128,)}, "hidden"),
     ({"warmup_steps": -1}, "warmup_steps"), ({"max_grad_norm": -1.0}, "max_grad_norm"),
     ({"dtype": "float16"}, "dtype"), ({"seed": -1}, "seed"), ({"target_every_episodes": 0}, "target_every_episodes")],
)
def test_config_errors_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}: .*{list(kwargs.values())[0]!r}"):
        DQLConfig(**kwargs)


def test_paper_defaults():
    c = DQLConfig()
    assert c.hidden == (128, 64) and c.learning_rate == 0.0016 and c.gamma == 0.988
    assert c.loss == "huber" and c.backend == "numpy" and c.dtype == "float32"


# -- numpy == torch ---------------------------------------------------------------------------
@needs_torch
def test_backends_start_from_the_same_network(probes):
    a, b = DQLAgent(DQLConfig(seed=4)), DQLAgent(DQLConfig(seed=4, backend="torch"))
    np.testing.assert_allclose(a.q_values_batch(probes), b.q_values_batch(probes), rtol=0, atol=1e-6)
    for name, value in initial_params(DQLConfig(seed=4)).items():
        np.testing.assert_allclose(a.params()[name], value, atol=1e-7)
        np.testing.assert_allclose(b.params()[name], value, atol=1e-7)


@pytest.mark.parametrize(
    "kwargs, n, atol",
    [
        ({"dtype": "float64"}, 1_700, 1e-9),  # the same arithmetic: equal to rounding after ~1,570 updates
        ({"dtype": "float64", "max_grad_norm": 0.5}, 800, 1e-9),  # clipping active on most steps
        ({"dtype": "float64", "loss": "mse"}, 800, 1e-9),
        ({}, 500, 1e-4),  # float32 (default): within 1e-4 on |Q| ~ 30 after ~370 updates
    ],
)
@needs_torch
def test_numpy_path_equals_torch_path(stream, probes, kwargs, n, atol):
    """The key test: same initial weights and the same batches -> the same Q-values.

    Both agents draw their replay batches with the same seeded generator, so feeding them
    the same transitions gives them the same batches; only the arithmetic differs.
    """
    fast = DQLAgent(DQLConfig(seed=1, **kwargs))
    ref = DQLAgent(DQLConfig(seed=1, backend="torch", **kwargs))
    feed(fast, stream[:n])
    feed(ref, stream[:n])
    assert fast.updates == ref.updates == n - fast.config.warmup_steps + 1
    q_fast, q_ref = fast.q_values_batch(probes), ref.q_values_batch(probes)
    assert np.abs(q_ref).max() > 1.0  # it has learned something, not just stayed at init
    np.testing.assert_allclose(q_fast, q_ref, rtol=0, atol=atol)
    assert np.array_equal(q_fast.argmax(axis=1), q_ref.argmax(axis=1))
    for name, value in ref.params().items():  # the weights too, not only the outputs
        np.testing.assert_allclose(fast.params()[name], value, rtol=0, atol=atol)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@needs_torch
def test_adam_is_the_references_bit_for_bit(dtype):
    """On the same gradients the numpy learner's Adam and the reference's give the same bits in
    float32 (the study's dtype): weights and both moments, with exactly-zero gradients and first
    moments sinking below the smallest normal number, which both flush alike. (The two backends'
    forward and backward GEMMs round differently; Adam is where they must not.) In float64
    torch's square root is MKL's vector one, within an ulp but not correctly rounded, so there
    the two agree to about an ulp of the weights."""
    import torch

    cfg = DQLConfig(seed=3, dtype=dtype, learning_rate=0.01)
    fast, ref = DQLAgent(cfg).core.learner, DQLAgent(replace(cfg, backend="torch")).core.learner
    rng = np.random.default_rng(0)
    linears = ref.linear_layers(ref.net)
    tiny = np.finfo(dtype).tiny
    for step in range(40):
        grads = {}
        for name, view in zip(PARAM_NAMES, fast.grads.views):
            g = rng.normal(scale=10.0 ** rng.integers(-6, 1), size=view.shape[1:])
            g[rng.random(g.shape) < 0.3] = 0.0  # an input that is off, a dead unit
            g.flat[:7] = 0.0 if step >= 3 else 5 * tiny  # first moments that decay to subnormal
            view[0] = g
            grads[name] = view[0]
        fast._adam()
        for layer, (w, b) in zip(linears, (("W1", "b1"), ("W2", "b2"), ("W3", "b3"))):
            layer.weight.grad = torch.as_tensor(np.ascontiguousarray(grads[w].T))
            layer.bias.grad = torch.as_tensor(grads[b].copy())
        ref.optimizer.step()
    mine, theirs = fast.get_state(0), ref.get_state(0)
    assert mine["adam_t"] == theirs["adam_t"] == 40
    for group in ("params", "adam_m", "adam_v"):
        for name in PARAM_NAMES:
            if dtype == "float32":
                assert np.array_equal(mine[group][name], theirs[group][name]), (group, name)
            else:
                np.testing.assert_allclose(mine[group][name], theirs[group][name], rtol=1e-13, atol=1e-16)
    for name in PARAM_NAMES:  # the flush acted, alike
        assert (mine["adam_m"][name].flat[:7] == 0).all() and (theirs["adam_m"][name].flat[:7] == 0).all()


def test_checkpoints_naming_the_old_adam_kernel_still_load():
    """Records and checkpoints written before Adam was numpy's carry ``fused_adam``: accepted,
    checked, and not kept (asdict has no such key, so new records do not name it)."""
    assert DQLConfig(fused_adam=True) == DQLConfig(fused_adam=False) == DQLConfig()
    assert "fused_adam" not in asdict(DQLConfig(fused_adam=True))
    with pytest.raises(ValueError, match="fused_adam"):
        DQLConfig(fused_adam="yes")


@needs_torch
def test_whole_training_runs_agree_across_backends():
    """float64: a full training run (acting on its own Q-values) is the same on both backends."""
    from rlbam.learning.training import TrainConfig, train

    runs = [
        train(TrainConfig(method="dql", mode="hab", seed=2, episodes=250, protocol="seen", scenes="test",
                          agent=DQLConfig(dtype="float64", backend=backend)))
        for backend in ("numpy", "torch")
    ]
    assert runs[0].training == runs[1].training


# -- batched == single -------------------------------------------------------------------------
@pytest.mark.blas_equality
def test_batch_equals_single_runs_bit_for_bit(stream, probes):
    seeds = (0, 5, 11)
    singles = [DQLAgent(DQLConfig(seed=s)) for s in seeds]
    batch = DQLBatch([DQLAgent(DQLConfig(seed=s)) for s in seeds])
    eps = [1.0, 0.3, 0.0]
    chosen_single, chosen_batch = [], []
    for obs, a, r, nxt, term, end in stream[:600]:
        chosen_single.append([agent.select(obs, e) for agent, e in zip(singles, eps)])
        chosen_batch.append(batch.select(np.stack([obs] * 3), eps))
        for agent in singles:
            agent.observe(obs, a, r, nxt, term)
        batch.observe(np.stack([obs] * 3), [a] * 3, [r] * 3, np.stack([nxt] * 3), [term] * 3)
        if end:
            for k, agent in enumerate(singles):
                agent.end_episode()
                batch.end_episode(k)
    assert chosen_single == chosen_batch
    for single, split in zip(singles, batch.split()):
        assert np.array_equal(single.q_values_batch(probes), split.q_values_batch(probes))
        for name, value in single.params().items():
            assert np.array_equal(split.params()[name], value)
        assert single.rng.bit_generator.state == split.rng.bit_generator.state


def test_batch_rejects_mismatched_configs():
    with pytest.raises(ValueError, match="differ only in seed"):
        DQLBatch([DQLAgent(DQLConfig(seed=0)), DQLAgent(DQLConfig(seed=1, batch_size=32))])
    if HAS_TORCH:
        with pytest.raises(ValueError, match="backend"):
            DQLBatch([DQLAgent(DQLConfig(backend="torch"))])


# -- determinism, ties, targets ------------------------------------------------------------------
def test_same_seed_same_agent(stream, probes):
    a, b = DQLAgent(DQLConfig(seed=9)), DQLAgent(DQLConfig(seed=9))
    feed(a, stream[:400])
    feed(b, stream[:400])
    assert np.array_equal(a.q_values_batch(probes), b.q_values_batch(probes))
    c = DQLAgent(DQLConfig(seed=10))
    feed(c, stream[:400])
    assert not np.array_equal(a.q_values_batch(probes), c.q_values_batch(probes))


def test_greedy_ties_break_at_random_not_to_the_lowest_index(probes):
    agent = DQLAgent(DQLConfig(seed=3))
    core = agent.core.learner
    core.params.views[4][...] = 0.0  # W3 = 0 and b3 = 0: every Q-value is 0, an 8-way tie
    core.params.views[5][...] = 0.0
    assert np.all(agent.q_values(probes[0]) == 0.0)
    picks = [agent.act(probes[k % len(probes)]) for k in range(800)]
    counts = np.bincount(picks, minlength=N_ACTIONS)
    assert counts.min() > 60  # ~100 each: uniform, and never all to action 0
    core.params.views[5][0, 6] = 1e-3  # no tie: the argmax, always
    assert {agent.act(p) for p in probes[:50]} == {6}


def test_select_explores_with_epsilon(probes):
    agent = DQLAgent(DQLConfig(seed=0))
    greedy = agent.act(probes[0])
    assert all(agent.select(probes[0], 0.0) == greedy for _ in range(50))
    explored = {agent.select(probes[0], 1.0) for _ in range(200)}
    assert explored == set(range(N_ACTIONS))


def test_target_network_refreshes_every_n_episodes(stream):
    agent = DQLAgent(DQLConfig(seed=0, target_every_episodes=3, warmup_steps=10))
    learner = agent.core.learner
    episodes, refreshed = 0, learner.target.flat.copy()
    for obs, a, r, nxt, term, end in stream[:400]:
        agent.observe(obs, a, r, nxt, term)
        if end:
            agent.end_episode()
            episodes += 1
            if episodes % 3 == 0:
                assert np.array_equal(learner.target.flat, learner.params.flat), episodes
                refreshed = learner.target.flat.copy()
            else:  # held since the last refresh, while the online network moves on
                assert np.array_equal(learner.target.flat, refreshed), episodes
    assert episodes > 6 and agent.updates > 300
    assert not np.array_equal(learner.target.flat, learner.params.flat) or episodes % 3 == 0


def test_truncation_bootstraps_termination_does_not():
    """y = r + gamma max Q_target(s') unless terminated; truncated steps are stored as live."""
    cfg = DQLConfig(seed=0, dtype="float64", warmup_steps=1, batch_size=1, learning_rate=1e-3)
    obs = np.zeros(131, dtype=np.float32)
    obs[123] = 1.0
    targets = {}
    for terminated in (True, False):
        agent = DQLAgent(cfg)
        learner = agent.core.learner
        q_next = learner.q(obs[None, None].astype(np.float64))[0, 0]
        captured = {}
        original = learner._adam

        def spy(learner=learner, captured=captured, original=original):  # bound now: called in this iteration
            captured["gb3"] = learner.grads.views[5][0].copy()
            original()

        learner._adam = spy
        agent.observe(obs, 2, -1.0, obs, terminated)
        q_sa = q_next[2]
        y = -1.0 + (0.0 if terminated else cfg.gamma * q_next.max())
        # Huber gradient wrt Q(s, 2) is clip(Q - y, -1, 1) / batch; it lands on b3[2]
        assert captured["gb3"][2] == pytest.approx(float(np.clip(q_sa - y, -1, 1)))
        targets[terminated] = y
    assert targets[True] != targets[False]


# -- checkpoints ------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["numpy", pytest.param("torch", marks=needs_torch)])
def test_checkpoint_round_trip(tmp_path, stream, probes, test_env, backend):
    agent = DQLAgent(DQLConfig(seed=6, backend=backend))
    feed(agent, stream[:500])
    path = agent.save(tmp_path / "agent.npz")
    assert path.name == "agent.npz" and not list(tmp_path.glob("*.part"))
    loaded = DQLAgent.load(path)
    assert loaded.config == agent.config and loaded.steps == agent.steps and loaded.episodes == agent.episodes
    assert np.array_equal(loaded.q_values_batch(probes), agent.q_values_batch(probes))
    # identical greedy test-state episodes, ties included (the generator state is saved too)
    ours = run_test_episodes(agent, iterations=2, seed=0, env=test_env)
    theirs = run_test_episodes(loaded, iterations=2, seed=0, env=test_env)
    assert ours == theirs
    assert loaded.state_dict().keys() == agent.state_dict().keys()
    # without its replay buffer it warms up again before training on
    updates = loaded.updates
    feed(loaded, stream[500:500 + loaded.config.warmup_steps - 1])
    assert loaded.updates == updates


def test_checkpoint_with_replay_resumes_bit_for_bit(tmp_path, stream, probes):
    agent = DQLAgent(DQLConfig(seed=6))
    feed(agent, stream[:500])
    loaded = DQLAgent.load(agent.save(tmp_path / "a.npz", include_replay=True))
    feed(agent, stream[500:800])
    feed(loaded, stream[500:800])
    assert np.array_equal(loaded.q_values_batch(probes), agent.q_values_batch(probes))


@needs_torch
def test_checkpoint_moves_between_backends(tmp_path, stream, probes):
    agent = DQLAgent(DQLConfig(seed=2, backend="torch"))
    feed(agent, stream[:300])
    on_numpy = DQLAgent.load(agent.save(tmp_path / "t.npz"), backend="numpy")
    assert on_numpy.config.backend == "numpy"
    np.testing.assert_allclose(on_numpy.q_values_batch(probes), agent.q_values_batch(probes), atol=1e-5)


def test_export_to_the_robot_policy_file(tmp_path, stream, probes):
    from rlbam.agents.policy_file import MLPPolicy

    agent = DQLAgent(DQLConfig(seed=1))
    feed(agent, stream[:300])
    policy = MLPPolicy.load(agent.to_policy().save(tmp_path / "policy.npz"))
    np.testing.assert_allclose(policy.q_values(probes), agent.q_values_batch(probes), atol=1e-5)


def test_load_rejects_another_agent(tmp_path):
    from rlbam.agents.vql import VQLAgent

    path = VQLAgent().save(tmp_path / "vql.npz")
    with pytest.raises(ValueError, match="meta.learner: the checkpoint is of 'vql', not 'dql'"):
        DQLAgent.load(path)


# -- it learns --------------------------------------------------------------------------------
def test_short_training_beats_chance_by_far(test_env):
    """A few hundred episodes on the 51 test states: greedy first-gaze accuracy far above 12.5 %."""
    from rlbam.learning.training import TrainConfig, train

    result = train(TrainConfig(method="dql", mode="eps", seed=0, episodes=300, protocol="seen", scenes="test"))
    episodes = run_test_episodes(result.agent, iterations=2, seed=0, env=test_env)
    accuracy = np.mean([e.first_action == e.goal for e in episodes])
    assert accuracy > 0.8, accuracy


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_the_compiled_adam_step_is_the_numpy_reference_bit_for_bit(dtype):
    """The learner's one-pass compiled Adam (agents/dql/adam.py) gives the bits of the readable
    twelve-pass numpy step: weights and both moments, over steps with zero gradients, moments
    sinking into the subnormal range and flushed, huge and tiny gradients, at buffer lengths that
    end in a vector body and in a scalar tail, and for a run at any offset of a larger buffer
    (a batched run's bits are its own)."""
    from rlbam.agents.dql.adam import ADAM_FLUSH_EVERY, adam_constants, adam_step, numpy_adam_step

    cfg = DQLConfig(dtype=dtype, learning_rate=0.01)
    rng = np.random.default_rng(5)
    tiny = np.finfo(dtype).tiny
    for n in (1, 7, 8, 9, 31, 1000, 25_672):
        a = [rng.normal(size=n).astype(dtype), np.zeros(n, dtype), np.zeros(n, dtype)]  # p, m, v
        b = [x.copy() for x in a]
        for t in range(1, 41):
            g = (rng.normal(size=n) * 10.0 ** rng.integers(-30, 3, size=n)).astype(dtype)
            g[rng.random(n) < 0.3] = 0.0
            g[:3] = 0.0 if t >= 3 else 5 * tiny  # first moments that decay into the subnormals
            c = adam_constants(cfg, t, dtype)
            flush = t % ADAM_FLUSH_EVERY == 0
            numpy_adam_step(a[0], g, a[1], a[2], c, flush)
            adam_step(b[0], g, b[1], b[2], c, flush)
            for x, y in zip(a, b):
                assert x.tobytes() == y.tobytes(), (n, t)
        assert (b[1][:3] == 0).all()  # the flush acted
    # a run inside a larger buffer gets the bits it gets alone
    p, g = rng.normal(size=1003).astype(dtype), rng.normal(size=1003).astype(dtype)
    whole = [p.copy(), np.zeros_like(p), np.zeros_like(p)]
    part = [p[5:405].copy(), np.zeros(400, dtype), np.zeros(400, dtype)]
    c = adam_constants(cfg, 1, dtype)
    adam_step(whole[0], g, whole[1], whole[2], c, False)
    adam_step(part[0], g[5:405].copy(), part[1], part[2], c, False)
    assert whole[0][5:405].tobytes() == part[0].tobytes()
