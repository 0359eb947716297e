"""Network parameters in their canonical layout (numpy, ``W`` as [in, out]), the one both DQL
backends, the set network and every checkpoint use (docs/design.md#checkpoints): DQL's initial
weights, and the moves between that layout and torch modules and their Adam state
(``nn.Linear`` stores ``W`` transposed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rlbam.agents.dql.config import DQLConfig
from rlbam.world.observation import OBS_DIM
from rlbam.world.scene import N_ACTIONS

PARAM_NAMES: tuple[str, ...] = ("W1", "b1", "W2", "b2", "W3", "b3")


def layer_shapes(config: DQLConfig) -> list[tuple[int, ...]]:
    h1, h2 = config.hidden
    return [(OBS_DIM, h1), (h1,), (h1, h2), (h2,), (h2, N_ACTIONS), (N_ACTIONS,)]


def initial_params(config: DQLConfig) -> dict[str, np.ndarray]:
    """The initial weights of ``config.seed`` (float64, ``W`` as [in, out]).

    PyTorch's default ``nn.Linear`` law: weight and bias ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
    Drawn with numpy from their own stream, so both backends start from the same network.
    """
    rng = np.random.default_rng([config.seed, 0x1417])
    out: dict[str, np.ndarray] = {}
    for name, shape in zip(PARAM_NAMES, layer_shapes(config)):
        fan_in = shape[0] if name.startswith("W") else None
        if fan_in is None:
            fan_in = out["W" + name[1]].shape[0]
        bound = 1.0 / math.sqrt(fan_in)
        out[name] = rng.uniform(-bound, bound, size=shape)
    return out


# ------------------------------------------------------------------------------------------
# torch modules <-> the canonical layout (names: a (weight, bias) name pair per nn.Linear)
# ------------------------------------------------------------------------------------------
def torch_load(linears: Sequence[Any], names: Sequence[tuple[str, str]], params: dict[str, np.ndarray],
               dtype: Any) -> None:
    """Copy ``params`` into the ``nn.Linear`` layers ``linears`` (as torch ``dtype``)."""
    import torch

    with torch.no_grad():
        for layer, (w, b) in zip(linears, names):
            layer.weight.copy_(torch.as_tensor(np.asarray(params[w]).T, dtype=dtype))
            layer.bias.copy_(torch.as_tensor(np.asarray(params[b]), dtype=dtype))


def torch_dump(linears: Sequence[Any], names: Sequence[tuple[str, str]]) -> dict[str, np.ndarray]:
    """The layers' weights in the canonical layout (copies)."""
    out: dict[str, np.ndarray] = {}
    for layer, (w, b) in zip(linears, names):
        out[w] = layer.weight.detach().numpy().T.copy()
        out[b] = layer.bias.detach().numpy().copy()
    return out


def torch_adam_moments(optimizer: Any, linears: Sequence[Any],
                       names: Sequence[tuple[str, str]]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Adam's first and second moments of the layers, in the canonical layout (zeros before the first step)."""
    m: dict[str, np.ndarray] = {}
    v: dict[str, np.ndarray] = {}
    for layer, pair in zip(linears, names):
        for name, param, is_weight in ((pair[0], layer.weight, True), (pair[1], layer.bias, False)):
            st = optimizer.state.get(param, {})
            for store, key in ((m, "exp_avg"), (v, "exp_avg_sq")):
                value = st[key].detach().numpy() if key in st else np.zeros(tuple(param.shape))
                store[name] = (value.T if is_weight else value).copy()
    return m, v


def torch_set_adam(optimizer: Any, linears: Sequence[Any], names: Sequence[tuple[str, str]],
                   m: dict[str, np.ndarray], v: dict[str, np.ndarray], t: int, dtype: Any) -> None:
    """Restore Adam's state: ``t`` steps taken, the moments ``m`` and ``v`` (canonical layout)."""
    import torch

    optimizer.state.clear()
    if t <= 0:
        return
    for layer, pair in zip(linears, names):
        for name, param, is_weight in ((pair[0], layer.weight, True), (pair[1], layer.bias, False)):
            mi, vi = np.asarray(m[name]), np.asarray(v[name])
            if is_weight:
                mi, vi = mi.T, vi.T
            optimizer.state[param] = {
                "step": torch.tensor(float(t)),
                "exp_avg": torch.as_tensor(np.ascontiguousarray(mi), dtype=dtype).clone(),
                "exp_avg_sq": torch.as_tensor(np.ascontiguousarray(vi), dtype=dtype).clone(),
            }


def torch_adam_steps(optimizer: Any) -> int:
    """Adam steps taken (0 before the first)."""
    states = list(optimizer.state.values())
    return int(states[0]["step"]) if states else 0




class TorchNetState:
    """What the torch learners (DQL's reference, the set network) share: the target refresh, the
    Adam step count and their state in the checkpoint's layout. A subclass has ``net``,
    ``target_net``, ``optimizer`` and ``tdtype``, and sets ``layers`` (the (weight, bias) names of
    its ``nn.Linear`` layers, in order) and ``_linears(net)`` (those layers)."""

    layers: tuple[tuple[str, str], ...]

    @staticmethod
    def _linears(net: Any) -> list[Any]:
        raise NotImplementedError

    @property
    def t(self) -> int:
        return torch_adam_steps(self.optimizer)  # type: ignore[attr-defined]

    def sync_target(self, r: int) -> None:
        self.target_net.load_state_dict(self.net.state_dict())  # type: ignore[attr-defined]

    def get_state(self, r: int) -> dict[str, Any]:
        return torch_learner_state(self.net, self.target_net, self.optimizer, self._linears,  # type: ignore[attr-defined]
                                   self.layers)

    def set_state(self, r: int, state: dict[str, Any]) -> None:
        torch_set_learner_state(self.net, self.target_net, self.optimizer, self._linears,  # type: ignore[attr-defined]
                                self.layers, state, self.tdtype)  # type: ignore[attr-defined]


def torch_learner_state(net: Any, target_net: Any, optimizer: Any, linears: Any,
                        names: Sequence[tuple[str, str]]) -> dict[str, Any]:
    """A torch learner's state (its network, target, Adam moments and step) as [in, out] arrays:
    the checkpoint's layout for every torch learner (DQL's reference, the set network)."""
    m, v = torch_adam_moments(optimizer, linears(net), names)
    return {"params": torch_dump(linears(net), names), "target": torch_dump(linears(target_net), names),
            "adam_m": m, "adam_v": v, "adam_t": torch_adam_steps(optimizer)}


def torch_set_learner_state(net: Any, target_net: Any, optimizer: Any, linears: Any,
                            names: Sequence[tuple[str, str]], state: dict[str, Any], dtype: Any) -> None:
    """Restore :func:`torch_learner_state`'s output."""
    torch_load(linears(net), names, state["params"], dtype)
    torch_load(linears(target_net), names, state["target"], dtype)
    torch_set_adam(optimizer, linears(net), names, state["adam_m"], state["adam_v"], int(state["adam_t"]), dtype)


__all__ = ["PARAM_NAMES", "initial_params", "torch_adam_moments", "torch_adam_steps", "torch_dump", "TorchNetState", "torch_learner_state",
           "torch_load", "torch_set_adam", "torch_set_learner_state"]
