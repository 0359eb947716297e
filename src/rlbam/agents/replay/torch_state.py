"""What the torch replay learners share (DQL's reference, the set network): PyTorch's
``nn.Linear`` initial law drawn with numpy, the moves between the canonical layout (numpy, ``W``
as [in, out]; docs/design.md#checkpoints) and torch modules and their Adam state, the target
refresh, and one TD step of Eq. 1 on a sampled batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def linear_init(rng: np.random.Generator, names: Sequence[str],
                shapes: Sequence[tuple[int, ...]]) -> dict[str, np.ndarray]:
    """Initial weights by PyTorch's default ``nn.Linear`` law, U(-1/sqrt(fan_in), +1/sqrt(fan_in))
    for weights and biases, drawn from ``rng`` in the order of ``names`` (weight, bias, weight,
    ...; ``shapes`` in the canonical layout, a weight as [in, out], its fan-in its first axis)."""
    out: dict[str, np.ndarray] = {}
    for k, (name, shape) in enumerate(zip(names, shapes)):
        fan_in = shape[0] if k % 2 == 0 else shapes[k - 1][0]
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
    its ``nn.Linear`` layers, in order) and ``linear_layers(net)`` (those layers)."""

    layers: tuple[tuple[str, str], ...]

    @staticmethod
    def linear_layers(net: Any) -> list[Any]:
        raise NotImplementedError

    @property
    def t(self) -> int:
        return torch_adam_steps(self.optimizer)  # type: ignore[attr-defined]

    def sync_target(self, r: int) -> None:
        self.target_net.load_state_dict(self.net.state_dict())  # type: ignore[attr-defined]

    def get_state(self, r: int) -> dict[str, Any]:
        return torch_learner_state(self.net, self.target_net, self.optimizer, self.linear_layers,  # type: ignore[attr-defined]
                                   self.layers)

    def set_state(self, r: int, state: dict[str, Any]) -> None:
        torch_set_learner_state(self.net, self.target_net, self.optimizer, self.linear_layers,  # type: ignore[attr-defined]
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


def td_update(net: Any, target_net: Any, optimizer: Any, obs: Any, next_obs: Any, actions: Any, rewards: Any,
              dones: Any, gamma: float, huber_delta: float, loss: str = "huber",
              max_grad_norm: float | None = None) -> None:
    """One gradient step of Eq. 1 on a sampled batch (torch tensors), the step every torch replay
    learner takes::

        y      = r + gamma * max_a' Q_target(s', a') * (1 - terminated)
        loss   = Huber(Q(s, a) - y)          (smooth L1, delta ``huber_delta``; or the squared error)
        theta <- Adam(theta, d loss / d theta)   (the global gradient norm clipped if asked)
    """
    import torch
    import torch.nn.functional as F

    with torch.no_grad():
        target_max = target_net(next_obs).max(dim=1).values
        td_target = rewards + gamma * target_max * (1 - dones)
    q_sa = net(obs).gather(1, actions[:, None]).squeeze(1)
    if loss == "huber":
        value = F.smooth_l1_loss(q_sa, td_target, beta=huber_delta)
    else:
        value = F.mse_loss(q_sa, td_target)
    optimizer.zero_grad()
    value.backward()
    if max_grad_norm is not None:
        torch.nn.utils.clip_grad_norm_(net.parameters(), max_grad_norm)
    optimizer.step()


__all__ = ["TorchNetState", "linear_init", "td_update", "torch_adam_moments", "torch_adam_steps", "torch_dump",
           "torch_learner_state", "torch_load", "torch_set_adam", "torch_set_learner_state"]
