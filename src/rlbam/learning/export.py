"""Exporting a trained DQL for the robot: numpy weights (no torch needed there), ONNX as an option.

    agent = load_checkpoint(resolve_checkpoint("runs/dql-hab"))   # a run store or an agents/*.npz
    export_numpy(agent, "policy.npz")        # run by rlbam run / rlbam ros with numpy alone
    export_onnx(agent, "policy.onnx")        # for any ONNX runtime (needs onnx installed here)

Both come from the same weights; the numpy file's argmax is the torch network's, bit for bit
(a test checks it on many observations), and its Q-values agree within float32 rounding.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rlbam.agents.registry import checkpoint_learner, load_learner
from rlbam.files.atomic_io import atomic_write_bytes
from rlbam.files.extras import import_extra, torch_for
from rlbam.world.observation import OBS_DIM
from rlbam.agents.policy_file import MLPPolicy
from rlbam.world.scene import TARGETS


def checkpoint_kind(path: str | Path) -> str:
    """Which learner wrote an agent checkpoint (its ``meta`` record says; docs/design.md#checkpoints)."""
    return checkpoint_learner(path).method


def load_checkpoint(path: str | Path) -> Any:
    """The agent in a checkpoint file (a run store's ``agents/*.npz``), through the registry of learners."""
    return load_learner(path)


def resolve_checkpoint(run: str | Path) -> Path:
    """A training run's store (``rlbam train --out``) or a checkpoint file -> the checkpoint file."""
    from rlbam.files.run_store import RunStore

    run = Path(run)
    if run.is_dir():
        store = RunStore(run)
        spec, _ = store.only()  # FileNotFoundError / ValueError naming the directory
        return store.checkpoint_path(spec)
    if not run.is_file():
        raise FileNotFoundError(f"run: {run} is neither a run directory nor a checkpoint file")
    return run


def to_policy(agent: Any) -> Any:
    """The agent's network as a policy file object: an MLPPolicy (DQL) or a SetPolicy (set)."""
    if not hasattr(agent, "to_policy"):
        raise ValueError(f"agent: only DQL and the set network export to a network policy (got {getattr(agent, 'name', agent)!r}); "
                         "tabular Q-tables have no weights to run on the robot")
    return agent.to_policy()


def export_numpy(agent: Any, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """The DQL network as an ``rlbam-mlp-policy/1`` file, the set network as ``rlbam-set-policy/1``
    (numpy only; docs/design.md#crowds-beyond-six); ``meta`` adds to its record (the run's
    ``profile`` and ``scenes``: see :func:`run_meta`)."""
    policy = to_policy(agent)
    policy.meta.update(meta or {})
    return policy.save(path)


def train_config_of(checkpoint: str | Path) -> dict[str, Any] | None:
    """The training config of a checkpoint, from its run record: ``run.json`` beside a run's
    ``agent.npz``, or a study's ``runs/NAME.json`` for its ``agents/NAME.npz``; None if neither."""
    checkpoint = Path(checkpoint)
    for record in (checkpoint.parent / "run.json", checkpoint.parent.parent / "runs" / (checkpoint.stem + ".json")):
        if record.is_file():
            from rlbam.files import jsonio

            try:
                data = jsonio.load(record)
            except (OSError, ValueError):
                return None
            config = data.get("config", {})
            return config.get("train", config) if isinstance(config, dict) else None
    return None


def run_meta(train_config: dict[str, Any] | None, profile: Any = None) -> dict[str, Any]:
    """What a policy file records of where it came from: the saliency profile it was trained
    with (the runtime encodes and scores with it) and its training scenes (a scene file by
    name and content hash)."""
    from rlbam.world.profile_file import META_KEY, profile_of_env

    env = (train_config or {}).get("env") or {}
    prof = profile if profile is not None else profile_of_env(env)
    meta: dict[str, Any] = {META_KEY: prof.to_dict()}
    if train_config:
        scenes: dict[str, Any] = {"source": train_config.get("scenes")}
        if train_config.get("scenes") == "file" and isinstance(env.get("scene_file"), dict):
            spec = env["scene_file"]
            scenes.update({"file": Path(spec["path"]).name, "sha256": spec["sha256"],
                           "test_fraction": spec.get("test_fraction"), "split_seed": spec.get("split_seed"),
                           "split": spec.get("split"), "group_gap_s": spec.get("group_gap_s")})
        meta["scenes"] = scenes
        meta["run"] = f"{train_config.get('method')}-{train_config.get('mode')}-{train_config.get('seed')}"
    return meta


def torch_network(policy: MLPPolicy) -> Any:
    """The policy's MLP as a torch ``nn.Sequential`` with the same weights (Linear stores W^T)."""
    torch = torch_for("the policy as a torch network")

    layers: list[Any] = []
    last = len(policy.weights) - 1
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        linear = torch.nn.Linear(w.shape[0], w.shape[1])
        with torch.no_grad():
            linear.weight.copy_(torch.from_numpy(np.ascontiguousarray(w.T)))
            linear.bias.copy_(torch.from_numpy(b))
        layers.append(linear)
        if i < last:
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers).eval()


def export_onnx(agent_or_policy: Any, path: str | Path) -> Path:
    """The network as ONNX: input ``obs`` (batch, 131) float32, output ``q`` (batch, 8)."""
    import io
    import warnings

    torch = import_extra("torch", "onnx", "ONNX export (--onnx: torch's exporter writes the file)")

    policy = agent_or_policy if isinstance(agent_or_policy, MLPPolicy) else to_policy(agent_or_policy)
    if not isinstance(policy, MLPPolicy):
        raise ValueError("--onnx: only the paper's MLP exports to ONNX; the set network runs from its numpy file")
    net = torch_network(policy)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # the TorchScript exporter is the one that needs only the onnx package; it warns it is legacy
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(net, torch.zeros(1, OBS_DIM), buffer, input_names=["obs"], output_names=["q"],
                          dynamic_axes={"obs": {0: "batch"}, "q": {0: "batch"}}, dynamo=False)
    return atomic_write_bytes(path, buffer.getvalue())


def policy_from_sb3(path: str | Path) -> MLPPolicy:
    """The Q-network of a Stable-Baselines3 DQN trained on ``rlbam/Gaze-v0`` as a policy file's MLP.

    The zip is read as data, never loaded through SB3 (which unpickles it): the JSON fields and
    ``policy.pth`` with ``torch.load(weights_only=True)`` (:mod:`rlbam.files.sb3_zip`,
    docs/design.md#model-files-are-data). SB3's DQN Q-network is a flattening feature extractor
    and an ``nn.Sequential`` of Linear layers with ReLU between them (its default); anything
    else (another algorithm, another activation, image or dict observations, another env's
    shapes) is refused with the reason. The weights are copied as they are (``Linear`` stores
    ``W^T``), so argmax and Q-values are SB3's, within float32 rounding (tested).
    """
    from rlbam.files.sb3_zip import read_dqn_weights

    weights, biases, net_arch = read_dqn_weights(path, OBS_DIM, len(TARGETS))
    try:
        return MLPPolicy(weights, biases, meta={"source": "stable-baselines3 DQN", "sb3_file": Path(path).name,
                                                "net_arch": net_arch})
    except ValueError as exc:
        raise ValueError(f"--from-sb3: {path}: {str(exc).removeprefix('policy: ')}") from None
