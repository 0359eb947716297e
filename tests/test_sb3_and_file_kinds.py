"""An SB3 DQN trained on rlbam/Gaze-v0 goes to the robot; every command tells file kinds apart."""

import json

import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

import rlbam  # noqa: F401  (registers the environments)
from rlbam.cli import app
from rlbam.learning.file_kinds import detect
from rlbam.agents.policy_file import MLPPolicy
from rlbam.world.profile_file import profile_of
from rlbam.learning.training import TrainConfig, train_and_save

runner = CliRunner()


@pytest.fixture(scope="module")
def sb3_model(tmp_path_factory):
    sb3 = pytest.importorskip("stable_baselines3")
    env = gym.make("rlbam/Gaze-v0")  # the README's example: the defaults, held out from the test states
    from stable_baselines3.common.logger import configure

    model = sb3.DQN("MlpPolicy", env, learning_starts=200, seed=0, device="cpu", verbose=0)
    folder = tmp_path_factory.mktemp("sb3")
    model.set_logger(configure(str(folder / "log"), []))  # not a fresh SB3-* folder in /tmp per run
    model.learn(1500)
    path = folder / "model.zip"
    model.save(path)
    return model, env, path


def test_export_from_sb3_keeps_argmax_and_q(sb3_model, tmp_path):
    import torch

    model, env, path = sb3_model
    out = tmp_path / "policy.npz"
    result = runner.invoke(app, ["export", "--from-sb3", str(path), "--out", str(out)])
    assert result.exit_code == 0, result.output
    policy = MLPPolicy.load(out)
    inner = env.unwrapped
    # the env's own observations (seeded once: a reset's seed also reseeds the scene pool), then random ones
    obs = [inner.reset(seed=0)[0]] + [inner.reset()[0] for _ in range(299)]
    obs = np.stack(obs + [env.observation_space.sample() for _ in range(300)])
    with torch.no_grad():
        q_sb3 = model.q_net(torch.as_tensor(obs)).numpy()
    q = policy.q_values(obs)
    assert np.abs(q - q_sb3).max() < 1e-5  # SB3's float32 forward pass: its rounding
    with torch.no_grad():  # one observation at a time, as the robot decides
        q_one = np.stack([model.q_net(torch.as_tensor(o[None]))[0].numpy() for o in obs])
    assert np.abs(q - q_one).max() < 1e-5
    with torch.no_grad():  # the same Linear/ReLU stack in float64: the same numbers
        q64 = model.q_net.q_net.double()(torch.as_tensor(obs, dtype=torch.float64)).numpy()
    model.q_net.q_net.float()
    assert np.abs(q - q64).max() < 1e-9
    assert (q.argmax(axis=1) == model.predict(obs, deterministic=True)[0]).all()
    assert profile_of(policy).name == "paper" and policy.meta["source"] == "stable-baselines3 DQN"


def test_export_from_sb3_refuses_another_env(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.DQN("MlpPolicy", gym.make("CartPole-v1"), learning_starts=10, device="cpu")
    model.save(tmp_path / "cartpole.zip")
    result = runner.invoke(app, ["export", "--from-sb3", str(tmp_path / "cartpole.zip"), "--out", str(tmp_path / "p.npz")])
    assert result.exit_code == 2 and "rlbam/Gaze-v0 has (131,) and 8" in result.output


@pytest.fixture(scope="module")
def files(tmp_path_factory, sb3_model):
    root = tmp_path_factory.mktemp("kinds")
    run = root / "run"
    train_and_save(TrainConfig(episodes=30), run, evaluate=False)
    assert runner.invoke(app, ["export", str(run), "--out", str(root / "policy.npz"),
                               "--onnx", str(root / "policy.onnx")]).exit_code == 0
    (record,) = (run / "runs").glob("*.json")
    (checkpoint,) = (run / "agents").glob("*.npz")
    return {"run": run, "checkpoint": checkpoint, "run-record": record,
            "policy": root / "policy.npz", "onnx": root / "policy.onnx", "sb3": sb3_model[2]}


def test_detect_tells_every_kind_apart(files, tmp_path):
    for kind, path in files.items():
        assert detect(path).kind == kind, path
    (tmp_path / "half" / "agents").mkdir(parents=True)  # a checkpoint, no record: killed while saving
    (tmp_path / "half" / "agents" / "dql-eps-s0-held-out-0123456789abcdef.npz").write_bytes(b"")
    assert detect(tmp_path / "half").kind == "incomplete-run"
    assert detect(tmp_path / "nothing.npz").kind == "missing"


@pytest.mark.parametrize("args, kind, says", [
    (["run", "--policy", "{checkpoint}", "--source", "-"], "checkpoint", "rlbam export"),
    (["run", "--policy", "{run}", "--source", "-"], "run", "rlbam export"),
    (["run", "--policy", "{onnx}", "--source", "-"], "onnx", "rlbam export RUN --out policy.npz"),
    (["run", "--policy", "{sb3}", "--source", "-"], "sb3", "--from-sb3"),
    (["validate", "--policy", "{checkpoint}"], "checkpoint", "rlbam export"),
    (["ros", "--policy", "{run-record}"], "run-record", "run directory"),
    (["evaluate", "{onnx}"], "onnx", "exported from"),
    (["evaluate", "{run-record}"], "run-record", "run directory"),
    (["export", "{policy}"], "policy", "exported already"),
    (["export", "{sb3}"], "sb3", "--from-sb3"),
])
def test_commands_say_what_to_do_with_another_kind(files, args, kind, says):
    argv = [a.format(**{k: str(v) for k, v in files.items()}) for a in args]
    result = runner.invoke(app, argv)
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "Traceback" not in text and "delimiter" not in text and "allow_pickle" not in text
    assert says in text


def test_evaluate_takes_a_policy_file(files, tmp_path):
    out = tmp_path / "e.json"
    result = runner.invoke(app, ["evaluate", str(files["policy"]), "--iterations", "1", "--heldout", "0", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["overall"]["episodes"] == 51
