"""Reading a Stable-Baselines3 DQN's ``.zip`` as data: nothing in the file is ever executed.

``DQN.load`` unpickles the ``":serialized:"`` fields of the zip's ``data`` member (spaces,
schedules, the policy class) and a pickle runs whatever code it names, so a downloaded model
could run code on the machine that converts it (issue 18). Here the zip is read as plain data
(docs/design.md#model-files-are-data):

* ``data`` is parsed as JSON and only its plain fields are read: ``policy_class.__module__``,
  ``policy_kwargs`` (``net_arch`` and the *printed* names of ``activation_fn`` and
  ``features_extractor_class``), the spaces' ``_shape`` and ``n``. No ``":serialized:"`` field
  is decoded.
* ``policy.pth`` is read with ``torch.load(..., weights_only=True)``, which unpickles tensors
  and containers only and refuses any other object; the layer sizes come from the weight shapes.
* The members' declared sizes are checked before they are read (a zip bomb is refused), and the
  layer widths against the policy file's ceilings (:mod:`rlbam.agents.policy_file`).
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.files.extras import torch_for

#: What the two members may declare, uncompressed: far beyond any gaze DQN, far below a bomb.
MAX_DATA_BYTES = 16 * 2**20
MAX_WEIGHTS_BYTES = 256 * 2**20
DQN_POLICY_MODULE = "stable_baselines3.dqn.policies"
_RELU = "<class 'torch.nn.modules.activation.ReLU'>"
_FLATTEN = "<class 'stable_baselines3.common.torch_layers.FlattenExtractor'>"
#: policy_kwargs that do not change the Q-network's forward pass
_HARMLESS_KWARGS = {":type:", ":serialized:", "net_arch", "activation_fn", "features_extractor_class",
                    "features_extractor_kwargs", "normalize_images", "optimizer_class", "optimizer_kwargs"}
_LAYER = re.compile(r"q_net\.q_net\.(\d+)\.(weight|bias)")


class Sb3FileError(ValueError):
    """A Stable-Baselines3 zip that is not a DQN this project can run, naming the part."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(f"--from-sb3: {path}: {reason}")


def _member(zf: zipfile.ZipFile, name: str, limit: int, path: str | Path) -> bytes:
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise Sb3FileError(path, f"no {name!r} member: not a Stable-Baselines3 model (model.save's .zip)") from None
    if info.file_size > limit:
        raise Sb3FileError(path, f"member {name!r} declares {info.file_size} bytes; at most {limit} are read")
    data = zf.read(name)
    if len(data) > limit:
        raise Sb3FileError(path, f"member {name!r} holds more than {limit} bytes")
    return data


def _plain(value: Any, path: str | Path, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise Sb3FileError(path, f"data.{what} is missing or not an object")
    return value


def read_data(path: str | Path) -> dict[str, Any]:
    """The zip's ``data`` member as a JSON object, its ``":serialized:"`` pickles left undecoded."""
    try:
        with zipfile.ZipFile(path) as zf:
            raw = _member(zf, "data", MAX_DATA_BYTES, path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise Sb3FileError(path, f"not a readable zip archive ({exc})") from None
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise Sb3FileError(path, f"its data member is not JSON ({exc})") from None
    return _plain(data, path, "(top)")


def _check_architecture(data: dict[str, Any], path: str | Path, obs_dim: int, n_actions: int) -> None:
    module = _plain(data.get("policy_class"), path, "policy_class").get("__module__")
    if module != DQN_POLICY_MODULE:
        raise Sb3FileError(path, f"policy class from module {module!r}; only SB3's DQN policies "
                                 f"({DQN_POLICY_MODULE}) are read")
    obs = _plain(data.get("observation_space"), path, "observation_space")
    act = _plain(data.get("action_space"), path, "action_space")
    shape = obs.get("_shape")
    try:
        n = int(str(act.get("n")))
    except ValueError:
        n = None
    kinds = f"{obs.get(':type:')} and {act.get(':type:')}"
    if "Box" not in kinds or "Discrete" not in kinds:
        raise Sb3FileError(path, f"its spaces are {kinds}; rlbam/Gaze-v0 has a Box and a Discrete")
    if shape != [obs_dim] or n != n_actions:
        shown = tuple(shape) if isinstance(shape, list) else shape
        raise Sb3FileError(path, f"was trained on observations {shown} and {act.get('n')} actions; "
                                 f"rlbam/Gaze-v0 has ({obs_dim},) and {n_actions}")
    kwargs = data.get("policy_kwargs") or {}
    if not isinstance(kwargs, dict):
        raise Sb3FileError(path, f"data.policy_kwargs is not an object (got {kwargs!r})")
    unknown = sorted(set(kwargs) - _HARMLESS_KWARGS)
    if unknown:
        raise Sb3FileError(path, f"policy_kwargs {', '.join(unknown)} are not supported; the policy file runs "
                                 "SB3's default DQN network (net_arch and activation_fn=nn.ReLU)")
    activation = kwargs.get("activation_fn", _RELU)
    if activation != _RELU:
        raise Sb3FileError(path, f"activation_fn {activation}; the policy file runs Linear layers with ReLU between "
                                 "them (SB3's default activation_fn=nn.ReLU)")
    extractor = kwargs.get("features_extractor_class", _FLATTEN)
    if extractor != _FLATTEN:
        raise Sb3FileError(path, f"features extractor {extractor} is not supported (only SB3's default FlattenExtractor)")


def read_dqn_weights(path: str | Path, obs_dim: int, n_actions: int) -> tuple[list[np.ndarray], list[np.ndarray], list[int]]:
    """The Q-network of an SB3 DQN zip as ``(weights (in, out), biases, net_arch)``, nothing unpickled
    but tensors; :class:`Sb3FileError` names what does not fit."""
    torch = torch_for("reading an SB3 zip (its weights are a torch file)")

    data = read_data(path)
    _check_architecture(data, path, obs_dim, n_actions)
    with zipfile.ZipFile(path) as zf:
        raw = _member(zf, "policy.pth", MAX_WEIGHTS_BYTES, path)
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001  (torch raises UnpicklingError, RuntimeError, ... for a bad file)
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise Sb3FileError(path, f"policy.pth is not a plain state dict of tensors (refused by "
                                 f"torch.load(weights_only=True): {text[:200]})") from None
    if not isinstance(state, dict):
        raise Sb3FileError(path, f"policy.pth holds a {type(state).__name__}, not a state dict")
    layers: dict[int, dict[str, Any]] = {}
    for key, value in state.items():
        match = _LAYER.fullmatch(str(key))
        if match:
            layers.setdefault(int(match.group(1)), {})[match.group(2)] = value
        elif not str(key).startswith(("q_net_target.", "q_net.features_extractor.")):
            raise Sb3FileError(path, f"policy.pth has {key!r}, not part of SB3's DQN Q-network")
    if not layers:
        raise Sb3FileError(path, "policy.pth has no q_net.q_net layers (not a DQN)")
    index = sorted(layers)
    if index != list(range(0, 2 * len(index), 2)):
        # SB3 numbers the Sequential's modules: Linear, activation, Linear, ... (0, 2, 4, ...)
        raise Sb3FileError(path, f"Q-network layers at {index}; SB3's default network has a Linear at every "
                                 "other position (0, 2, 4, ...) with an activation between")
    weights, biases = [], []
    for i in index:
        w, b = layers[i].get("weight"), layers[i].get("bias")
        if not isinstance(w, torch.Tensor) or not isinstance(b, torch.Tensor) or w.ndim != 2 or b.ndim != 1:
            raise Sb3FileError(path, f"layer {i}: needs a 2-d weight and a 1-d bias tensor")
        weights.append(w.detach().to(torch.float32).numpy().T.copy())
        biases.append(b.detach().to(torch.float32).numpy().copy())
    net_arch = [w.shape[1] for w in weights[:-1]]
    declared = (data.get("policy_kwargs") or {}).get("net_arch")
    if isinstance(declared, list) and declared != net_arch:
        raise Sb3FileError(path, f"policy_kwargs.net_arch {declared} differs from the weights' {net_arch}")
    return weights, biases, net_arch


__all__ = ["MAX_DATA_BYTES", "MAX_WEIGHTS_BYTES", "Sb3FileError", "read_data", "read_dqn_weights"]
