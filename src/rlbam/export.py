"""Exporting a trained DQL for the robot: numpy weights (no torch needed there), ONNX as an option.

    agent = load_checkpoint("runs/dql-hab-0/agent.npz")
    export_numpy(agent, "policy.npz")        # run by rlbam run / rlbam ros with numpy alone
    export_onnx(agent, "policy.onnx")        # for any ONNX runtime (needs onnx installed here)

Both come from the same weights; the numpy file's argmax is the torch network's, bit for bit
(a test checks it on many observations), and its Q-values agree within float32 rounding.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rlbam import npz_file
from rlbam.atomic_io import atomic_write_bytes
from rlbam.observation import OBS_DIM
from rlbam.policy_file import MLPPolicy

AGENT_CLASSES = ("dql", "vql", "mol", "set")


def checkpoint_kind(path: str | Path) -> str:
    """Which learner wrote an agent checkpoint (its ``meta`` record says)."""
    with npz_file.open_npz(path) as data:
        if "meta" not in data.files:
            raise npz_file.NpzFileError(path, "meta", "missing: not an rlbam agent checkpoint")
        meta = npz_file.meta(data, path)
    kind = meta.get("agent")
    if kind not in AGENT_CLASSES:
        raise npz_file.NpzFileError(path, "meta.agent", f"unknown learner {kind!r}; expected one of {', '.join(AGENT_CLASSES)}")
    return kind


def load_checkpoint(path: str | Path) -> Any:
    """The agent in a checkpoint file (``agent.npz`` of a run, or a study's ``agents/*.npz``)."""
    from rlbam.training import AGENTS

    return AGENTS[checkpoint_kind(path)][0].load(path)


def resolve_checkpoint(run: str | Path) -> Path:
    """A run directory (``rlbam train --out``) or a checkpoint file -> the checkpoint file."""
    from rlbam.training import CHECKPOINT_FILE, is_complete

    run = Path(run)
    if run.is_dir():
        if not is_complete(run):
            raise FileNotFoundError(f"run: {run} holds no complete run (no DONE marker); did its training finish?")
        return run / CHECKPOINT_FILE
    if not run.is_file():
        raise FileNotFoundError(f"run: {run} is neither a run directory nor a checkpoint file")
    return run


def to_policy(agent: Any) -> Any:
    """The agent's network as a policy file object: an MLPPolicy (DQL) or a SetPolicy (set)."""
    if not hasattr(agent, "to_policy"):
        raise ValueError(f"agent: only DQL and the set network export to a network policy (got {getattr(agent, 'name', agent)!r}); "
                         "tabular Q-tables have no weights to run on the robot")
    return agent.to_policy()


def export_numpy(agent: Any, path: str | Path) -> Path:
    """The DQL network as an ``rlbam-mlp-policy/1`` file, the set network as ``rlbam-set-policy/1``
    (numpy only; docs/design.md#crowds-beyond-six)."""
    return to_policy(agent).save(path)


def torch_network(policy: MLPPolicy) -> Any:
    """The policy's MLP as a torch ``nn.Sequential`` with the same weights (Linear stores W^T)."""
    import torch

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

    import torch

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
