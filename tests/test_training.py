"""The training loop: every method x mode, records, determinism, batched runs, saving, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.learning import training
from rlbam.agents.dql import DQLAgent
from rlbam.agents.mol import MOLAgent
from rlbam.agents.vql import VQLAgent, VQLConfig
from rlbam.cli import app
from rlbam.envs import GazeMOEnv
from rlbam.learning.exploration import ExplorationConfig, make_exploration
from rlbam.files.run_record import RunRecord
from rlbam.learning.training import TrainConfig, is_complete, load_agent, load_record, save_run, train, train_many

runner = CliRunner()


def record(result: training.TrainResult) -> dict:
    """The run record of a result, as its file holds it (rlbam train's name and hash)."""
    return result.record(training.train_spec(result.config, evaluate=result.evaluation is not None)).to_dict()


def deterministic(record: dict) -> str:
    return json.dumps({k: v for k, v in record.items() if k != "timing"}, sort_keys=True)


def reference_train(config: TrainConfig) -> dict:
    """The loop of the training module's docstring, step by step with the learner's own verbs
    (no batch): what the lockstep loop must give every run."""
    env, agent = training.make_env(config), training.make_agent(config)
    expl = make_exploration(config.exploration)
    steps, success, total = [], [], 0
    for episode in range(config.episodes):
        obs, _ = env.reset(seed=config.seed if episode == 0 else None)
        expl.begin_episode()
        n = 0
        while True:
            action = agent.select(obs, expl.epsilon)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            n += 1
            total += 1
            expl.after_step(n, goal_reached=terminated)
            agent.observe(obs, action, reward, next_obs, terminated)
            obs = next_obs
            if terminated or truncated or (config.max_steps is not None and total >= config.max_steps):
                break
        if not (terminated or truncated):
            break
        agent.end_episode()
        expl.end_episode(goal_reached=terminated)
        steps.append(n)
        success.append(bool(terminated))
    return {"steps": steps, "success": success, "epsilons": list(expl.epsilons), "agent": agent}


# -- config ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, field",
    [({"method": "ppo"}, "method"), ({"mode": "random"}, "mode"), ({"seed": -2}, "seed"),
     ({"episodes": 0}, "episodes"), ({"scenes": "lab"}, "scenes"), ({"max_steps": 0}, "max_steps")],
)
def test_config_errors_name_field_and_value(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}: .*{list(kwargs.values())[0]!r}"):
        TrainConfig(**kwargs)


def test_config_wrong_agent_config():
    with pytest.raises(ValueError, match="^agent: method 'dql' needs a DQLConfig"):
        TrainConfig(method="dql", agent=VQLConfig())


def test_config_seed_and_mode_win():
    c = TrainConfig(method="vql", mode="hab", seed=5, agent=VQLConfig(seed=1), exploration=ExplorationConfig(mode="eps", tau=12))
    assert c.agent.seed == 5 and c.exploration.mode == "hab" and c.exploration.tau == 12
    assert TrainConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c


# -- one loop for every method -----------------------------------------------------------------
@pytest.mark.parametrize("method, agent_class", [("dql", DQLAgent), ("vql", VQLAgent), ("mol", MOLAgent)])
@pytest.mark.parametrize("mode", ["eps", "hab"])
def test_every_method_and_mode_trains(method, agent_class, mode):
    result = train(TrainConfig(method=method, mode=mode, seed=1, episodes=40, protocol="seen", scenes="mix"))
    assert isinstance(result.agent, agent_class)
    t = result.training
    assert all(len(v) == 40 for v in t.series().values()) and t.thresholds is None  # tau is fixed
    assert t.epsilons[0] == 1.0 and t.epsilons[1] in (pytest.approx(0.995), 1.0)  # 1.0: recovery
    assert all(1 <= s <= 50 for s in t.steps)
    assert all(r <= 0 for r in t.returns)  # 0 on a first-step success, negative otherwise
    assert all(s or n == 50 for s, n in zip(t.success, t.steps))  # a failure is a truncation
    assert t.episodes == 40 and t.steps_total == sum(t.steps) and t.successes == sum(t.success)
    assert t.reset_episodes == t.reset_episodes_test + t.reset_episodes_fresh == sum(r > 0 for r in t.resets)
    if mode == "eps":
        assert t.reset_episodes == 0
    else:  # a stuck random policy runs past tau = 10 often
        assert t.reset_episodes == sum(n > 10 and (n > 11 or not s) for n, s in zip(t.steps, t.success))
    assert 0 < t.test_scene_episodes < 40
    assert (t.learner["gradient_steps"] > 0) if method == "dql" else t.learner == {}
    assert result.timing.wall_time_s > 0 and result.timing.peak_memory_mb > 10


def test_mol_trains_on_the_vector_reward_env():
    env = training.make_env(TrainConfig(method="mol"))
    assert isinstance(env, GazeMOEnv)
    result = train(TrainConfig(method="mol", seed=0, episodes=20, protocol="seen", scenes="test"))
    assert len(result.agent) > 0  # the vector table filled
    assert result.agent.vector_q(env.reset(seed=0)[0]).shape == (8, 6)


def test_test_scene_flags_follow_the_source():
    on_test = train(TrainConfig(method="vql", episodes=30, protocol="seen", scenes="test"))
    on_sim = train(TrainConfig(method="vql", episodes=30, scenes="sim"))
    assert all(on_test.training.test_scene) and not any(on_sim.training.test_scene)


def test_max_steps_stops_there():
    result = train(TrainConfig(method="dql", episodes=10_000, max_steps=300, protocol="seen", scenes="test"))
    assert result.training.steps_total == 300 and result.agent.steps == 300
    assert result.training.episodes < 300


def test_truncation_is_not_terminal_for_the_learner(monkeypatch):
    seen = []
    original = VQLAgent.observe

    def spy(self, obs, action, reward, next_obs, terminated):
        seen.append(terminated)
        return original(self, obs, action, reward, next_obs, terminated)

    monkeypatch.setattr(VQLAgent, "observe", spy)
    result = train(TrainConfig(method="vql", episodes=60, protocol="seen", scenes="test", env={"t_max": 3}))
    assert sum(seen) == sum(result.training.success)  # terminated only on success
    assert any(n == 3 and not s for n, s in zip(result.training.steps, result.training.success))


# -- determinism -------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["dql", "vql", "mol"])
def test_same_config_same_record(method):
    config = TrainConfig(method=method, mode="hab", seed=3, episodes=150, protocol="seen", scenes="mix")
    a, b = record(train(config)), record(train(config))
    assert a["timing"]["wall_time_s"] > 0
    assert deterministic(a) == deterministic(b)
    c = record(train(TrainConfig(method=method, mode="hab", seed=4, episodes=150, protocol="seen", scenes="mix")))
    assert deterministic(a) != deterministic(c)


@pytest.mark.blas_equality
def test_batched_runs_equal_single_runs():
    """train_many trains numpy DQL runs in lockstep; each equals the same run trained alone,
    whatever its mode, length and the other runs in the batch."""
    configs = [
        TrainConfig(method="dql", mode="hab", seed=0, episodes=220, protocol="seen", scenes="mix"),
        TrainConfig(method="dql", mode="eps", seed=1, episodes=150, protocol="seen", scenes="mix"),
        TrainConfig(method="vql", mode="hab", seed=0, episodes=50, protocol="seen", scenes="mix"),  # not batched
        TrainConfig(method="dql", mode="hab", seed=2, episodes=10_000, max_steps=700, protocol="seen", scenes="test"),
    ]
    batched = train_many(configs)
    assert [r.config for r in batched] == configs
    assert [r.timing.batched_with for r in batched] == [3, 3, 1, 3]
    for config, result in zip(configs, batched):
        alone = train(config)
        assert deterministic(record(alone)) == deterministic(record(result)), config.name
        if config.method == "dql":
            for name, value in alone.agent.params().items():
                assert np.array_equal(result.agent.params()[name], value)


@pytest.mark.parametrize("config", [
    TrainConfig(method="dql", mode="hab", seed=0, episodes=120, protocol="seen", scenes="mix"),
    TrainConfig(method="dql", mode="eps", seed=1, episodes=10_000, max_steps=250, protocol="seen", scenes="test"),
    TrainConfig(method="vql", mode="hab", seed=2, episodes=150, protocol="seen", scenes="mix"),
    TrainConfig(method="mol", mode="ahab", seed=3, episodes=150),
], ids=lambda c: f"{c.name}{'-max' if c.max_steps else ''}")
def test_the_loop_equals_the_reference_loop(config):
    """A run (the lockstep loop with one row: numpy DQL through its stacked batch, the tabular
    learners one by one) equals the readable loop that calls the learner's verbs directly."""
    ref, result = reference_train(config), train(config)
    t = result.training
    assert (t.steps, t.success) == (ref["steps"], ref["success"]) and t.epsilons == ref["epsilons"][:len(t.steps)]
    obs = training.make_env(config).reset(seed=5)[0]
    assert np.array_equal(result.agent.q_values(obs), ref["agent"].q_values(obs))


# -- saving ------------------------------------------------------------------------------------
def test_save_run_writes_the_run_store(tmp_path):
    result = train(TrainConfig(method="dql", mode="hab", seed=0, episodes=60, protocol="seen", scenes="test"))
    training.evaluate_run(result, iterations=1)
    path = save_run(result, tmp_path / "run")
    stem = path.stem
    assert stem.startswith("dql-hab-s0-seen-") and path.parent == tmp_path / "run" / "runs"
    assert sorted(str(p.relative_to(tmp_path / "run")) for p in (tmp_path / "run").rglob("*") if p.is_file()) == \
        [f"agents/{stem}.npz", f"runs/{stem}.csv", f"runs/{stem}.json"]
    assert is_complete(tmp_path / "run")
    rec = load_record(tmp_path / "run")
    assert isinstance(rec, RunRecord) and rec.format == "rlbam-run/2" and rec.name == "dql-hab-s0-seen"
    assert rec.config["train"] == result.config.to_dict() and rec.training == result.training
    assert rec.timing.wall_time_s > 0 and rec.timing.evaluation_s > 0
    assert 0 <= rec.evaluation.metrics["first_gaze_accuracy"] <= 1 and rec.evaluation.stress["overall"]["episodes"] == 51
    csv = (tmp_path / "run" / "runs" / f"{stem}.csv").read_text().splitlines()
    assert csv[0] == "episode,epsilons,steps,success,first_correct,resets,test_scene,returns" and len(csv) == 61
    agent = load_agent(tmp_path / "run")
    obs = training.make_env(result.config).reset(seed=0)[0]
    assert np.array_equal(agent.q_values(obs), result.agent.q_values(obs))


def test_interrupted_run_leaves_nothing_that_looks_complete(tmp_path):
    out = tmp_path / "run"
    config = TrainConfig(method="dql", mode="hab", seed=0, episodes=80, protocol="seen", scenes="test")
    training.train_and_save(config, out, evaluate=False)  # a complete earlier run in the folder
    assert is_complete(out)

    class Killed(Exception):
        pass

    def progress(p: training.Progress) -> None:
        if p.episode == 30:
            raise Killed

    with pytest.raises(Killed):
        training.train_and_save(config, out, progress, evaluate=False)
    assert not is_complete(out) and not list((out / "runs").glob("*.json"))
    with pytest.raises(FileNotFoundError, match="no complete run"):
        load_record(out)
    assert not list(out.rglob(".*.part"))  # no temp file left behind either


def test_failure_while_saving_leaves_no_record(tmp_path, monkeypatch):
    from rlbam.files import run_store

    result = train(TrainConfig(method="vql", episodes=20, protocol="seen", scenes="test"))
    written = []

    def broken(path, text):
        if str(path).endswith(".json"):
            raise OSError(28, "No space left on device")
        written.append(path)

    monkeypatch.setattr(run_store, "atomic_write_text", broken)
    with pytest.raises(OSError):
        save_run(result, tmp_path / "run")
    assert list((tmp_path / "run" / "agents").glob("*.npz")) and written  # the checkpoint and CSV went first...
    assert not is_complete(tmp_path / "run")  # ...the record, the completion mark, never


def test_a_v1_run_directory_is_refused_with_the_command_that_recreates_it(tmp_path):
    old = tmp_path / "dql-hab-0"
    old.mkdir()
    (old / "run.json").write_text(json.dumps({"format": "rlbam-run/1", "name": "dql-hab-0", "totals": {},
                                              "config": {"method": "dql", "mode": "hab", "seed": 0, "episodes": 500,
                                                         "protocol": "held-out"}}))
    with pytest.raises(ValueError, match=r"run\.json: a run record of format 'rlbam-run/1'.*"
                                         r"rlbam train --method dql --mode hab --seed 0 --episodes 500 "
                                         r"--protocol held-out --out .*dql-hab-0 --force"):
        load_record(old)
    result = runner.invoke(app, ["export", str(old), "--out", str(tmp_path / "p.npz")])
    assert result.exit_code != 0 and "rlbam train --method dql" in " ".join(result.output.split())


# -- the command line --------------------------------------------------------------------------
def test_cli_train_writes_the_run(tmp_path):
    out = tmp_path / "dql-hab-s0-seen"
    result = runner.invoke(app, ["train", "--method", "dql", "--mode", "hab", "--seed", "0",
                                 "--episodes", "60", "--protocol", "seen", "--scenes", "test", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert is_complete(out)
    rec = load_record(out)
    assert (rec.method, rec.mode, rec.name) == ("dql", "hab", "dql-hab-s0-seen") and len(rec.training.epsilons) == 60
    assert "first-gaze accuracy" in result.output and "resets" in result.output
    again = runner.invoke(app, ["train", "--episodes", "5", "--out", str(out)])
    assert again.exit_code == 2 and "--force" in again.output
    forced = runner.invoke(app, ["train", "--method", "vql", "--episodes", "5", "--no-evaluate", "--out", str(out), "--force"])
    assert forced.exit_code == 0, forced.output
    rec = load_record(out)  # the folder holds the new run only
    assert rec.method == "vql" and rec.evaluation is None and len(list((out / "runs").glob("*.json"))) == 1


@pytest.mark.parametrize(
    "args, message",
    [(["--method", "ppo"], "--method (method): must be one of dql, vql, mol, set (got 'ppo')"),
     (["--mode", "greedy"], "--mode (mode): must be one of eps, hab, ahab (got 'greedy')"),
     (["--episodes", "0"], "--episodes (episodes): must be an integer >= 1 (got 0)"),
     (["--backend", "jax"], "--backend (backend): must be one of numpy, torch (got 'jax')"),
     (["--method", "vql", "--backend", "torch"], "--backend: applies to --method dql only")],
)
def test_cli_train_errors_name_the_option(tmp_path, args, message):
    result = runner.invoke(app, ["train", *args, "--out", str(tmp_path / "x")])
    assert result.exit_code == 2
    assert message in " ".join(result.output.split())
    assert not is_complete(tmp_path / "x")


def test_cli_train_help_explains_each_option():
    result = runner.invoke(app, ["train", "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    for option in ("--method", "--mode", "--seed", "--episodes", "--out", "--scenes", "--backend", "--evaluate", "--force"):
        assert option in result.output
