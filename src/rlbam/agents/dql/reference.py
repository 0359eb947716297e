"""DQL's reference learner: plain PyTorch, in the order a reader of the paper's Eq. 1 follows it
(as CleanRL's ``dqn.py``).

1. The Q-network: an MLP ``obs (131) -> 128 -> 64 -> 8`` with ReLU (paper), and a copy of it,
   the target network, that the agent refreshes every N episodes (:meth:`sync_target`, a copy of
   the network into the target: :class:`~rlbam.agents.replay.torch_state.TorchNetState`).
2. Adam at learning rate 0.0016 (paper), as elementwise torch operations in the numpy
   backend's order (:func:`elementwise_adam`).
3. Acting reads ``Q(s, .)`` (:meth:`q`); the agent takes the argmax, ties at random.
4. One gradient step on a batch sampled from the replay buffer (:meth:`update`, the TD step
   :func:`~rlbam.agents.replay.torch_state.td_update` that the set network takes too), Eq. 1 with a
   network:

       y      = r + gamma * max_a' Q_target(s', a') * (1 - terminated)
       loss   = Huber(Q(s, a) - y)          (smooth L1, delta 1; or the squared error)
       theta <- Adam(theta, d loss / d theta)

   A truncated step is stored with ``terminated = 0``: it bootstraps
   (docs/design.md#the-trial-and-its-reward).

The numpy fast path (:mod:`rlbam.agents.dql.fast`) computes the same thing; the tests hold the
two equal. What follows the update (the parameters in the canonical layout, Adam's state) is
the checkpoint's plumbing (docs/design.md#checkpoints).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from rlbam.agents.dql.adam import ADAM_FLUSH_EVERY, adam_constants
from rlbam.agents.dql.config import DQLConfig
from rlbam.agents.replay.torch_state import TorchNetState, td_update, torch_load
from rlbam.agents.replay.buffer import NextObs
from rlbam.agents.replay.threads import limit_threads
from rlbam.files.extras import torch_for
from rlbam.world.observation import OBS_DIM
from rlbam.world.scene import N_ACTIONS

#: The (weight, bias) names of the three ``nn.Linear`` layers, in the canonical layout.
_LAYERS: tuple[tuple[str, str], ...] = (("W1", "b1"), ("W2", "b2"), ("W3", "b3"))


def _torch() -> Any:
    """torch (the ``[torch]`` extra), or an error naming the install and the torch-free backend."""
    return torch_for("backend 'torch' (DQL's torch reference learner; backend 'numpy', the default, needs no torch)")


def elementwise_adam(params: Any, config: DQLConfig, dtype: Any) -> Any:
    """A ``torch.optim.Optimizer`` taking Adam's step as :mod:`rlbam.agents.dql.adam` writes it:
    one torch operation per numpy operation of the numpy learner, each correctly rounded (no
    fused multiply-add), in the same order, with the same constants and the same flush of
    subnormal first moments, so that on the same gradients both learners give the same bits.
    Its state holds ``step``, ``exp_avg`` and ``exp_avg_sq`` per parameter, as torch.optim.Adam's
    does (the checkpoint's plumbing reads them)."""
    torch = _torch()
    np_dtype = np.float64 if dtype == torch.float64 else np.float32
    tiny = float(np.finfo(np_dtype).tiny)

    optimizer_base: Any = torch.optim.Optimizer  # torch is imported here only, so untyped

    class _ElementwiseAdam(optimizer_base):
        @torch.no_grad()
        def step(self, closure: Any = None) -> None:
            for group in self.param_groups:
                for p in group["params"]:
                    if p.grad is None:
                        continue
                    state = self.state[p]
                    if not state:
                        state["step"] = torch.tensor(0.0)
                        state["exp_avg"] = torch.zeros_like(p)
                        state["exp_avg_sq"] = torch.zeros_like(p)
                    state["step"] += 1
                    t = int(state["step"])
                    c = adam_constants(config, t, np_dtype)
                    g, m, v = p.grad, state["exp_avg"], state["exp_avg_sq"]
                    tmp = torch.sub(g, m)
                    tmp.mul_(float(c.one_minus_b1))
                    m.add_(tmp)
                    v.mul_(float(c.b2))
                    tmp = torch.mul(g, float(c.one_minus_b2))
                    tmp.mul_(g)
                    v.add_(tmp)
                    # torch's float32 sqrt is not correctly rounded (its vector path is
                    # approximate: ~15 % of values a unit off); float64's is, and rounding a
                    # float64 square root of a float32 to float32 is the correctly rounded one
                    denom = torch.sqrt(v) if v.dtype == torch.float64 else torch.sqrt(v.double()).to(v.dtype)
                    denom.div_(float(c.bias2_sqrt))
                    denom.add_(float(c.eps))
                    tmp = torch.div(m, denom)
                    tmp.mul_(float(c.step))
                    p.add_(tmp)
                    if t % ADAM_FLUSH_EVERY == 0:
                        m[m.abs() < tiny] = 0

    return _ElementwiseAdam(params, {})


class TorchLearner(TorchNetState):
    """The reference: a plain PyTorch DQN learner (one run, CleanRL style)."""

    backend: ClassVar[str] = "torch"
    layers = _LAYERS

    def __init__(self, config: DQLConfig, R: int = 1) -> None:
        if R != 1:
            raise ValueError("backend: the torch backend trains one run per agent; batch with backend 'numpy'")
        torch = _torch()
        from torch import nn

        limit_threads(1)
        torch.manual_seed(config.seed)  # nothing below draws from it (the weights come from
        # initial_params), but no torch default may depend on what ran before
        self.torch = torch
        self.config = config
        self.R = 1
        self.tdtype = torch.float64 if config.dtype == "float64" else torch.float32
        h1, h2 = config.hidden

        # 1. the Q-network and its target
        def mlp() -> nn.Module:
            return nn.Sequential(
                nn.Linear(OBS_DIM, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU(), nn.Linear(h2, N_ACTIONS)
            ).to(self.tdtype)

        self.net = mlp()
        self.target_net = mlp()
        # 2. Adam, written as the numpy backend writes it (torch.optim.Adam's own kernels fuse
        # multiply-adds, which numpy cannot do alike)
        self.optimizer = elementwise_adam(self.net.parameters(), config, self.tdtype)

    # 3. acting
    def q(self, X: np.ndarray) -> np.ndarray:
        torch = self.torch
        with torch.no_grad():
            out = self.net(torch.as_tensor(X[0], dtype=self.tdtype))
        return out.numpy()[None]

    # 4. one gradient step of Eq. 1
    def update(self, X: np.ndarray, A: np.ndarray, Rw: np.ndarray, Xn: Any, D: np.ndarray) -> None:
        torch = self.torch
        if isinstance(Xn, NextObs):
            Xn = Xn.all()
        cfg = self.config
        td_update(self.net, self.target_net, self.optimizer, torch.as_tensor(X[0], dtype=self.tdtype),
                  torch.as_tensor(Xn[0], dtype=self.tdtype), torch.as_tensor(A[0], dtype=torch.int64),
                  torch.as_tensor(Rw[0], dtype=self.tdtype), torch.as_tensor(D[0], dtype=self.tdtype),
                  cfg.gamma, cfg.huber_delta, cfg.loss, cfg.max_grad_norm)

    # -- the checkpoint's plumbing: parameters in the canonical layout ---------------------
    @staticmethod
    def linear_layers(net: Any) -> list[Any]:
        return [net[0], net[2], net[4]]

    def init_row(self, r: int, params: dict[str, np.ndarray]) -> None:
        torch_load(self.linear_layers(self.net), _LAYERS, params, self.tdtype)
        torch_load(self.linear_layers(self.target_net), _LAYERS, params, self.tdtype)


__all__ = ["TorchLearner", "elementwise_adam"]
