"""The robot's policy file: numpy runs the trained DQL exactly as torch does; ONNX as an option."""

import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.agents import DQLAgent
from rlbam.cli import app
from rlbam.envs import GazeEnv
from rlbam.learning.export import export_numpy, export_onnx, load_checkpoint, torch_network
from rlbam.agents.policy_file import MLPPolicy
from rlbam.learning.training import TrainConfig, save_run, train
from optional import needs_torch

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("dql-run")
    save_run(train(TrainConfig(method="dql", mode="hab", seed=0, episodes=250)), out)
    return out


def checkpoint(run_dir):
    """The checkpoint of the run store's one run (agents/NAME-HASH.npz)."""
    from rlbam.files.run_store import RunStore

    store = RunStore(run_dir)
    return store.checkpoint_path(store.only()[0])


def observations():
    """Every test state at every gaze, and a few hundred simulator frames."""
    env = GazeEnv("mix", sim_frames=300)
    obs = []
    for trial in env.trials:
        for gaze in range(8):
            o = trial.base_obs.copy()
            o[-8 + gaze] = 1.0
            obs.append(o)
    return np.stack(obs)


@needs_torch
def test_numpy_policy_equals_the_torch_network(run_dir, tmp_path):
    path = export_numpy(load_checkpoint(checkpoint(run_dir)), tmp_path / "policy.npz")
    policy = MLPPolicy.load(path)
    reference = DQLAgent.load(checkpoint(run_dir), backend="torch")
    X = observations()
    q_numpy = policy.q_values(X)
    q_torch = np.stack([reference.q_values(x) for x in X])
    assert np.max(np.abs(q_numpy - q_torch)) < 1e-5
    assert np.array_equal(q_numpy.argmax(axis=1), q_torch.argmax(axis=1))
    # and the file's own torch rebuild (used for ONNX) agrees too
    import torch

    with torch.no_grad():
        q_seq = torch_network(policy)(torch.from_numpy(X)).numpy()
    assert np.array_equal(q_seq.argmax(axis=1), q_numpy.argmax(axis=1))


def test_the_policy_file_runs_without_torch(run_dir, tmp_path):
    path = export_numpy(load_checkpoint(checkpoint(run_dir)), tmp_path / "policy.npz")
    code = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'gymnasium'): raise ImportError(name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import numpy as np\n"
        "from rlbam.agents.policy_file import MLPPolicy\n"
        f"p = MLPPolicy.load({str(path)!r})\n"
        "print(p.act(np.zeros(p.obs_dim, dtype=np.float32)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 0 <= int(out.stdout) < 8


@needs_torch
def test_onnx_export_matches(run_dir, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    agent = load_checkpoint(checkpoint(run_dir))
    path = export_onnx(agent, tmp_path / "policy.onnx")
    X = observations()
    (q,) = ort.InferenceSession(str(path)).run(None, {"obs": X})
    exact = agent.to_policy().q_values(X)
    # ONNX Runtime computes in float32: within float32 rounding of the exact forward pass
    assert np.max(np.abs(q - exact) / (1.0 + np.abs(exact))) < 1e-5
    assert np.array_equal(q.argmax(axis=1), exact.argmax(axis=1))


def test_cli_evaluate_and_export(run_dir, tmp_path):
    result = runner.invoke(app, ["evaluate", str(run_dir), "--iterations", "1", "--heldout", "50",
                                 "--out", str(tmp_path / "e.json")])
    assert result.exit_code == 0, result.output
    assert "transfer score" in result.output and "fresh scenes" in result.output
    assert (tmp_path / "e.json").exists()
    result = runner.invoke(app, ["export", str(run_dir), "--out", str(tmp_path / "p.npz")])
    assert result.exit_code == 0, result.output
    assert MLPPolicy.load(tmp_path / "p.npz").obs_dim == 131


def test_export_refuses_what_it_cannot_export(tmp_path):
    vql_dir = tmp_path / "vql"
    save_run(train(TrainConfig(method="vql", mode="eps", seed=0, episodes=20)), vql_dir)
    result = runner.invoke(app, ["export", str(vql_dir), "--out", str(tmp_path / "p.npz")])
    assert result.exit_code == 2 and "only DQL" in result.output
    result = runner.invoke(app, ["evaluate", str(tmp_path / "nothing")])
    assert result.exit_code == 2 and "nothing does not exist" in " ".join(result.output.split())
