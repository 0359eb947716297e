"""The learner contract and the one checkpoint format: every registered learner is a
``Learner``, saves and loads to the same learner, continues identically, and reads the
checkpoints of the layout before ``rlbam-checkpoint/1`` (docs/design.md#learners,
docs/design.md#checkpoints)."""

from __future__ import annotations

import importlib.util
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rlbam.files import npz_file
from rlbam.agents import checkpoint
from rlbam.agents.base import Learner, OneByOne
from rlbam.agents.baselines import CrowdRuleBasedController, RandomPolicy, RuleBasedController, SOnlyController
from rlbam.agents.policy import Policy
from rlbam.agents.registry import LEARNERS, METHODS, STUDY_METHODS, learner_spec, load_learner
from rlbam.learning.export import checkpoint_kind, load_checkpoint
from optional import needs_torch

# every method, the set network (torch) skipped where torch is not installed
METHOD_PARAMS = [pytest.param(m, marks=needs_torch) if m == "set" else m for m in METHODS]

LEGACY = Path(__file__).parent / "data" / "legacy_checkpoints"


def _legacy_maker():
    spec = importlib.util.spec_from_file_location("legacy_make", LEGACY / "make.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make = _legacy_maker()


def build(method: str) -> Learner:
    """The learner ``method`` trained as the legacy files' learners were (make.py's drive)."""
    kwargs, kind, steps = make.CASES[method]
    spec = learner_spec(method)
    learner = spec.agent(spec.config(**kwargs))
    make.drive(learner, make.make_env(kind), steps, seed=0)
    return learner


def probes(method: str) -> np.ndarray:
    env = make.make_env(make.CASES[method][1])
    obs = [env.reset(seed=s)[0] for s in range(12)]
    return np.stack(obs)


def same_state(a: dict, b: dict, where: str = "state") -> None:
    assert set(a) == set(b), f"{where}: {sorted(set(a) ^ set(b))}"
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, dict):
            same_state(x, y, f"{where}.{key}")
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert np.array_equal(np.asarray(x), np.asarray(y)), f"{where}.{key}"
        else:
            assert json.loads(json.dumps(x)) == json.loads(json.dumps(y)), f"{where}.{key}"


def continue_both(method: str, a: Learner, b: Learner, steps: int = 80) -> None:
    """Both learners driven on the same env stream: the same actions, Q-values and totals."""
    kind = make.CASES[method][1]
    assert make.drive(a, make.make_env(kind), steps, seed=5) == make.drive(b, make.make_env(kind), steps, seed=5)
    x = probes(method)
    assert np.array_equal(np.stack([a.q_values(o) for o in x]), np.stack([b.q_values(o) for o in x]))
    assert a.training_totals() == b.training_totals()


# -- the contract ----------------------------------------------------------------------------
def test_the_registry_names_every_learner_once():
    assert METHODS == tuple(LEARNERS) and set(STUDY_METHODS) == {"dql", "vql", "mol"}
    assert {spec.agent.name for spec in LEARNERS.values()} == set(METHODS)
    assert all(spec.agent.config_class is spec.config for spec in LEARNERS.values())
    with pytest.raises(ValueError, match="method: must be one of dql, vql, mol, set .got 'sac'"):
        learner_spec("sac")


@pytest.mark.parametrize("method", METHOD_PARAMS)
def test_every_registered_learner_is_a_learner_and_counts_its_own_totals(method):
    learner = build(method)
    assert isinstance(learner, Learner) and isinstance(learner, Policy)
    totals = learner.training_totals()
    if method in ("dql", "set"):
        assert totals == {"gradient_steps": learner.updates} and learner.updates > 0
    else:
        assert totals == {}
    # greedy(q_values(obs)) is the action act(obs) takes, ties drawn alike (evaluation relies on it)
    twin = build(method)
    assert [twin.greedy(twin.q_values(o)) for o in probes(method)] == [learner.act(o) for o in probes(method)]


@pytest.mark.parametrize("method", METHOD_PARAMS)
def test_save_load_and_continue_identically(method, tmp_path):
    """A saved learner (with its replay buffer, where it has one) loads to the same learner,
    which then acts, learns and counts exactly as the original goes on to."""
    learner = build(method)
    path = learner.save(tmp_path / f"{method}.npz", include_replay=True)
    assert path == tmp_path / f"{method}.npz" and [p.name for p in tmp_path.iterdir()] == [path.name]
    loaded = load_learner(path)
    assert type(loaded) is type(learner) and loaded.config == learner.config
    assert checkpoint_kind(path) == method and type(load_checkpoint(path)) is type(learner)
    same_state(loaded.state_dict(include_replay=True), learner.state_dict(include_replay=True))
    continue_both(method, learner, loaded)


@pytest.mark.parametrize("method", ["dql", pytest.param("set", marks=needs_torch)])
def test_without_the_replay_a_loaded_network_acts_the_same_and_warms_up_again(method, tmp_path):
    learner = build(method)
    loaded = type(learner).load(learner.save(tmp_path / "a.npz"))
    x = probes(method)
    assert np.array_equal(np.stack([loaded.q_values(o) for o in x]), np.stack([learner.q_values(o) for o in x]))
    assert [loaded.select(o, 0.3) for o in x] == [learner.select(o, 0.3) for o in x]
    updates = loaded.updates
    make.drive(loaded, make.make_env(make.CASES[method][1]), loaded.config.warmup_steps - 1, seed=5)
    assert loaded.updates == updates


def test_one_by_one_steps_each_learner_as_alone():
    """OneByOne (the lockstep batch of learners that share no weights) makes the same calls as
    stepping each learner alone."""
    alone = [build("vql"), build("mol")]
    together = OneByOne([build("vql"), build("mol")])
    env = [make.make_env("scalar"), make.make_env("vector")]
    obs = [e.reset(seed=3)[0] for e in env]
    for _ in range(40):
        actions = together.select(np.stack(obs), [0.4, 0.4])
        assert actions == [lr.select(o, 0.4) for lr, o in zip(alone, obs)]
        steps = [e.step(a) for e, a in zip(env, actions)]
        together.observe(np.stack(obs), actions, [s[1] for s in steps], np.stack([s[0] for s in steps]),
                         [s[2] for s in steps])
        for lr, o, a, s in zip(alone, obs, actions, steps):
            lr.observe(o, a, s[1], s[0], s[2])
        obs = [s[0] for s in steps]
        for r, (e, s) in enumerate(zip(env, steps)):
            if s[2] or s[3]:
                together.end_episode(r)
                alone[r].end_episode()
                obs[r] = e.reset()[0]
    popped = together.pop([1])
    assert together.R == 1 and len(popped) == 1
    for a, b in zip(alone, together.learners + popped):
        same_state(a.state_dict(), b.state_dict())


@pytest.mark.parametrize("policy", [RandomPolicy(3), RuleBasedController(), SOnlyController()])
def test_every_baseline_is_a_policy_and_not_a_learner(policy):
    from rlbam.envs import GazeEnv

    env = GazeEnv("test")
    assert isinstance(policy, Policy) and not isinstance(policy, Learner)
    actions = [policy.act(env.reset(options={"index": k})[0]) for k in range(51)]
    assert all(isinstance(a, int) and 0 <= a < 8 for a in actions)
    assert isinstance(CrowdRuleBasedController(), Policy)


# -- the format ------------------------------------------------------------------------------
@needs_torch
def test_one_format_for_every_network_weights_as_in_out(tmp_path):
    from rlbam.world.tokens import TOKEN_DIM

    files = {m: build(m).save(tmp_path / f"{m}.npz") for m in METHODS}
    for method, path in files.items():
        with npz_file.open_npz(path) as data:
            meta = npz_file.meta(data, path)
            names = set(data.files)
            shapes = {k: data[k].shape for k in data.files}
        assert meta["format"] == checkpoint.FORMAT and meta["learner"] == method
        assert meta["config"] == json.loads(json.dumps(build(method).state_dict()["config"]))
        assert {"rng"} <= set(meta["state"])
        if method in ("dql", "set"):
            layers = ["W1", "b1", "W2", "b2", "W3", "b3"] if method == "dql" else \
                ["phi_W1", "phi_b1", "phi_W2", "phi_b2", "rho_W1", "rho_b1", "rho_W2", "rho_b2"]
            assert names == {"meta"} | {f"{g}/{n}" for g in ("params", "target", "adam_m", "adam_v") for n in layers}
            first = "params/W1" if method == "dql" else "params/phi_W1"
            assert shapes[first][0] == (131 if method == "dql" else TOKEN_DIM)  # W as [in, out]
            for n in layers:
                assert shapes[f"adam_m/{n}"] == shapes[f"params/{n}"] == shapes[f"target/{n}"]
            assert meta["state"]["adam_t"] > 0 and meta["state"]["steps"] == make.CASES[method][2]
        else:
            assert names == {"meta", "keys", "q"}


def test_files_that_are_not_checkpoints_are_refused_naming_the_file_and_what_to_do(tmp_path):
    from rlbam.agents.policy_file import MLPPolicy

    policy = build("dql").to_policy().save(tmp_path / "policy.npz")
    with pytest.raises(npz_file.NpzFileError, match=r"policy\.npz: meta\.format: 'rlbam-mlp-policy/1' is an exported "
                                                    r"policy file, not a training checkpoint: give it to `rlbam run`"):
        load_learner(policy)
    assert isinstance(MLPPolicy.load(policy), MLPPolicy)
    newer = npz_file.write(tmp_path / "newer.npz", {}, {"format": "rlbam-checkpoint/9", "learner": "dql"})
    with pytest.raises(npz_file.NpzFileError, match=r"newer\.npz: meta\.format: 'rlbam-checkpoint/9' is not a "
                                                    r"checkpoint this rlbam reads"):
        load_learner(newer)
    plain = npz_file.write(tmp_path / "plain.npz", {"x": np.zeros(2)}, {"source": "elsewhere"})
    with pytest.raises(npz_file.NpzFileError, match=r"plain\.npz: meta\.format: missing: not an rlbam checkpoint"):
        load_learner(plain)
    other = checkpoint.write(tmp_path / "other.npz", "sac", {}, {})
    with pytest.raises(npz_file.NpzFileError, match=r"other\.npz: meta\.learner: unknown learner 'sac'; expected one "
                                                    r"of dql, vql, mol, set"):
        load_learner(other)
    with pytest.raises(npz_file.NpzFileError, match=r"meta\.learner: the checkpoint is of 'vql', not 'dql'"):
        learner_spec("dql").agent.load(build("vql").save(tmp_path / "vql.npz"))


def test_a_damaged_checkpoint_names_the_file_and_the_part(tmp_path):
    path = build("dql").save(tmp_path / "a.npz")
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    with zipfile.ZipFile(tmp_path / "b.npz", "w") as zf:  # one array missing
        for name, data in members.items():
            if name != "target/W2.npy":
                zf.writestr(name, data)
    with pytest.raises(npz_file.NpzFileError, match=r"b\.npz: state: .*W2"):
        load_learner(tmp_path / "b.npz")
    (tmp_path / "c.npz").write_bytes(path.read_bytes()[:500])
    with pytest.raises(npz_file.NpzFileError, match=r"c\.npz: file: damaged archive"):
        load_learner(tmp_path / "c.npz")


# -- the layout before rlbam-checkpoint/1 ------------------------------------------------------
def stored_arrays(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The raw arrays and meta of an npz, as the file holds them (no rlbam reader)."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
        meta = json.loads(str(data["meta"]))
    return arrays, meta


def flat_state(state: dict, prefix: str = "") -> dict:
    out: dict = {}
    for key, value in state.items():
        if isinstance(value, dict) and key != "rng":
            out.update(flat_state(value, f"{prefix}{key}/"))
        else:
            out[f"{prefix}{key}"] = value
    return out


@pytest.mark.parametrize("method", METHOD_PARAMS)
def test_checkpoints_of_the_earlier_layout_load_to_exactly_their_stored_state(method):
    """tests/data/legacy_checkpoints/*.npz were written by the code before this format (make.py
    says how), on another machine. Each loads to exactly the arrays, counters and generator it
    stores (the set network's Adam moments, stored then in torch's [out, in] layout, transposed
    to ours), and training goes on from it deterministically: two loads driven alike stay alike.
    Stored is compared with stored, never with a training on this CPU (docs/design.md#identical-numbers)."""
    path = LEGACY / f"{method}.npz"
    arrays, meta = stored_arrays(path)
    assert "format" not in meta  # the old layout indeed
    assert checkpoint_kind(path) == method
    loaded = flat_state(load_learner(path).state_dict())
    if method in ("vql", "mol"):
        keys = [int(k) for k in loaded["keys"]] if "keys" in loaded else None
        table = loaded["q"]
        assert keys is None or keys == [int(k) for k in arrays["keys"]]
        assert np.array_equal(np.asarray(table), arrays["q"])
    else:
        for name, stored in arrays.items():
            group = name.split("/")[0]
            mine = np.asarray(loaded[name])
            if method == "set" and group in ("adam_m", "adam_v") and stored.ndim == 2:
                stored = stored.T  # torch's Linear weight layout then, [in, out] now
            assert mine.dtype == stored.dtype and np.array_equal(mine, stored), name
        for counter in ("adam_t", "steps", "episodes"):
            assert loaded[counter] == meta[counter], counter
    assert loaded["rng"] == meta["rng"]
    continue_both(method, load_learner(path), load_learner(path))


@pytest.mark.parametrize("method", METHOD_PARAMS)
def test_checkpoints_of_the_earlier_layout_are_the_learner_todays_code_trains(method, tmp_path):
    """The old file against today's code trained the same way (make.py's drive). The tabular
    learners' arithmetic is Python floats and dict look-ups, the same on every IEEE machine, so
    they must match exactly. The networks' float32 GEMMs round differently under different BLAS
    kernels (the file was written on another CPU), so there the weights and Adam moments
    match within 1e-5 (what 135 Adam steps of float32 rounding drift reach: about 3e-7 measured
    between an Intel and an AMD Haswell-kernel machine), counters and generators exactly."""
    old = flat_state(load_learner(LEGACY / f"{method}.npz").state_dict())
    today = build(method)
    fresh = flat_state(type(today).load(today.save(tmp_path / "today.npz")).state_dict())
    assert set(old) == set(fresh)
    for key, value in old.items():
        if isinstance(value, np.ndarray) and value.dtype.kind == "f" and method in ("dql", "set"):
            np.testing.assert_allclose(value, fresh[key], rtol=0, atol=1e-5, err_msg=key)
        elif isinstance(value, np.ndarray):
            assert np.array_equal(value, fresh[key]), key
        else:
            assert json.loads(json.dumps(value)) == json.loads(json.dumps(fresh[key])), key


def test_the_earlier_layout_is_recognised_as_a_checkpoint():
    from rlbam.learning.file_kinds import detect

    assert detect(LEGACY / "dql.npz").kind == "checkpoint"
    assert detect(LEGACY / "set.npz").detail == "learner set"
