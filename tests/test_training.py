"""The training loop: every method x mode, records, determinism, batched runs, saving, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam import training
from rlbam.agents.dql import DQLAgent
from rlbam.agents.mol import MOLAgent
from rlbam.agents.vql import VQLAgent, VQLConfig
from rlbam.cli import app
from rlbam.envs import GazeMOEnv
from rlbam.exploration import ExplorationConfig
from rlbam.training import TrainConfig, is_complete, load_agent, load_record, save_run, train, train_many

runner = CliRunner()


def deterministic(record: dict) -> str:
    return json.dumps({k: v for k, v in record.items() if k != "timing"}, sort_keys=True)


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
    ep = result.episodes
    assert all(len(v) == 40 for v in ep.values())
    assert ep["epsilon"][0] == 1.0 and ep["epsilon"][1] in (pytest.approx(0.995), 1.0)  # 1.0: recovery
    assert all(1 <= s <= 50 for s in ep["steps"])
    assert all(r <= 0 for r in ep["return"])  # 0 on a first-step success, negative otherwise
    assert all(s or n == 50 for s, n in zip(ep["success"], ep["steps"]))  # a failure is a truncation
    t = result.totals
    assert t["episodes"] == 40 and t["steps"] == sum(ep["steps"])
    assert t["reset_episodes"] == t["reset_episodes_test"] + t["reset_episodes_sim"] == sum(r > 0 for r in ep["resets"])
    if mode == "eps":
        assert t["reset_episodes"] == 0
    else:  # a stuck random policy runs past tau = 10 often
        assert t["reset_episodes"] == sum(n > 10 and (n > 11 or not s) for n, s in zip(ep["steps"], ep["success"]))
    assert 0 < t["test_scene_episodes"] < 40
    assert result.timing["wall_time_s"] > 0 and result.timing["peak_memory_mb"] > 10


def test_mol_trains_on_the_vector_reward_env():
    env = training.make_env(TrainConfig(method="mol"))
    assert isinstance(env, GazeMOEnv)
    result = train(TrainConfig(method="mol", seed=0, episodes=20, protocol="seen", scenes="test"))
    assert len(result.agent) > 0  # the vector table filled
    assert result.agent.vector_q(env.reset(seed=0)[0]).shape == (8, 6)


def test_test_scene_flags_follow_the_source():
    on_test = train(TrainConfig(method="vql", episodes=30, protocol="seen", scenes="test"))
    on_sim = train(TrainConfig(method="vql", episodes=30, scenes="sim"))
    assert all(on_test.episodes["test_scene"]) and not any(on_sim.episodes["test_scene"])


def test_max_steps_stops_there():
    result = train(TrainConfig(method="dql", episodes=10_000, max_steps=300, protocol="seen", scenes="test"))
    assert result.totals["steps"] == 300 and result.agent.steps == 300
    assert result.totals["episodes"] < 300


def test_truncation_is_not_terminal_for_the_learner(monkeypatch):
    seen = []
    original = VQLAgent.observe

    def spy(self, obs, action, reward, next_obs, terminated):
        seen.append(terminated)
        return original(self, obs, action, reward, next_obs, terminated)

    monkeypatch.setattr(VQLAgent, "observe", spy)
    result = train(TrainConfig(method="vql", episodes=60, protocol="seen", scenes="test", env={"t_max": 3}))
    assert sum(seen) == sum(result.episodes["success"])  # terminated only on success
    assert any(n == 3 and not s for n, s in zip(result.episodes["steps"], result.episodes["success"]))


# -- determinism -------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["dql", "vql", "mol"])
def test_same_config_same_record(method):
    config = TrainConfig(method=method, mode="hab", seed=3, episodes=150, protocol="seen", scenes="mix")
    a, b = train(config).record(), train(config).record()
    assert a["timing"]["wall_time_s"] > 0
    assert deterministic(a) == deterministic(b)
    c = train(TrainConfig(method=method, mode="hab", seed=4, episodes=150, protocol="seen", scenes="mix")).record()
    assert deterministic(a) != deterministic(c)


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
    assert [r.timing["batched_with"] for r in batched] == [3, 3, 1, 3]
    for config, result in zip(configs, batched):
        alone = train(config)
        assert deterministic(alone.record()) == deterministic(result.record()), config.name
        if config.method == "dql":
            for name, value in alone.agent.params().items():
                assert np.array_equal(result.agent.params()[name], value)


# -- saving ------------------------------------------------------------------------------------
def test_save_run_writes_checkpoint_record_and_done(tmp_path):
    result = train(TrainConfig(method="dql", mode="hab", seed=0, episodes=60, protocol="seen", scenes="test"))
    training.evaluate_run(result, iterations=1)
    out = save_run(result, tmp_path / "run")
    assert sorted(p.name for p in out.iterdir()) == ["DONE", "agent.npz", "episodes.csv", "run.json"]
    assert is_complete(out)
    record = load_record(out)
    assert record["format"] == "rlbam-run/1" and record["name"] == "dql-hab-0"
    assert record["config"] == result.config.to_dict()
    assert len(record["episodes"]["steps"]) == 60 and record["totals"] == result.totals
    assert set(record["timing"]) >= {"wall_time_s", "peak_memory_mb"}
    assert 0 <= record["evaluation"]["overall"]["first_gaze_accuracy"] <= 1
    agent = load_agent(out)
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
        training.train_and_save(config, out, progress)
    assert not is_complete(out) and not (out / "DONE").exists()
    with pytest.raises(FileNotFoundError, match="no complete run"):
        load_record(out)
    assert not list(out.glob(".*.part"))  # no temp file left behind either


def test_failure_while_saving_leaves_no_done(tmp_path, monkeypatch):
    result = train(TrainConfig(method="vql", episodes=20, protocol="seen", scenes="test"))

    def broken(path, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(training, "_write_record", broken)
    with pytest.raises(OSError):
        save_run(result, tmp_path / "run")
    assert (tmp_path / "run" / "agent.npz").exists()  # the checkpoint went first...
    assert not is_complete(tmp_path / "run") and not (tmp_path / "run" / "DONE").exists()  # ...DONE never


# -- the command line --------------------------------------------------------------------------
def test_cli_train_writes_the_run(tmp_path):
    out = tmp_path / "dql-hab-0"
    result = runner.invoke(app, ["train", "--method", "dql", "--mode", "hab", "--seed", "0",
                                 "--episodes", "60", "--protocol", "seen", "--scenes", "test", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert is_complete(out)
    record = load_record(out)
    assert record["config"]["method"] == "dql" and record["config"]["mode"] == "hab"
    assert len(record["episodes"]["epsilon"]) == 60
    assert "first-gaze accuracy" in result.output and "resets" in result.output
    again = runner.invoke(app, ["train", "--episodes", "5", "--out", str(out)])
    assert again.exit_code == 2 and "--force" in again.output
    forced = runner.invoke(app, ["train", "--method", "vql", "--episodes", "5", "--no-evaluate", "--out", str(out), "--force"])
    assert forced.exit_code == 0, forced.output
    assert load_record(out)["config"]["method"] == "vql" and "evaluation" not in load_record(out)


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
