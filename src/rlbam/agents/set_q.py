"""SET: a permutation-invariant deep Q-network over target tokens (docs/design.md#crowds-beyond-six).

The paper's future work (Sec. VII): beyond six persons the fixed 131-input MLP has no place for
a seventh; "graph-based state representations that scale linearly with participant count" do.
Here every gaze target is a token (:mod:`rlbam.world.tokens`) and one network scores each:

    e_i = phi(x_i)                               per token, shared weights (D -> 64 -> 64, ReLU)
    c   = [max_j e_j, mean_j e_j, sum_j e_j / 6] over the present tokens only
    Q_i = rho([e_i, c])                          per token, shared weights (256 -> 64 -> 1)

and ``Q_i = -inf`` for an absent target (an empty slot, no object). Swapping two persons' slots
swaps their Q-values and nothing else; the same weights act on a scene of any count up to N
(the cost is linear in the number of tokens). The learner is DQL's, on DQL's learner shell
(:class:`rlbam.agents.replay.ReplayAgent`: the same replay buffer, counters, acting and
checkpoint; DQL's initial law and TD step, :mod:`rlbam.agents.replay.torch_state`): a target network refreshed every N episodes, Huber loss, Adam, one gradient step
per env step, the TD target
``r + gamma * max_{a' present} Q_target(s', a')`` bootstrapping through truncation. Exploration
is epsilon-greedy over the present targets. PyTorch is the reference learner;
:class:`rlbam.agents.policy_file.SetPolicy` is the numpy forward that runs on the robot.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from rlbam.agents.dql.config import DQLConfig
from rlbam.agents.replay import ReplayAgent, check_replay_settings, limit_threads
from rlbam.agents.replay.torch_state import TorchNetState, linear_init, td_update, torch_load
from rlbam.files.checks import check_int, is_int
from rlbam.files.extras import torch_for
from rlbam.agents.policy_file import SET_PARAM_NAMES  # the numpy forward's parameter names (W as [in, out])
from rlbam.world.scene import CROWD_MAX_PERSONS, MAX_PERSONS, SLOT_LIMIT
from rlbam.world.tokens import TOKEN_DIM, as_tokens, n_tokens, present_mask



@dataclass
class SetQConfig:
    """The set learner's settings (DQL's where they mean the same; docs/design.md#crowds-beyond-six).

    Attributes:
        max_persons: N, the person slots of its observations (6 <= N <= 64; default 12).
        embed: widths of the per-token encoder phi (64, 64).
        head: width of the per-token Q head rho (64).
        learning_rate, gamma, target_every_episodes, buffer_size, batch_size, warmup_steps,
        train_every, huber_delta: as :class:`~rlbam.agents.dql.DQLConfig`, with its values (the
        paper's learning rate 0.0016 and gamma 0.988; Adam is PyTorch's fused CPU kernel).
        seed: seeds the initial weights, replay sampling, exploration draws and ties.
    """

    max_persons: int = CROWD_MAX_PERSONS
    embed: tuple[int, int] = (64, 64)
    head: int = 64
    # the settings it shares with DQL, with DQL's defaults (the paper's learning rate and gamma)
    learning_rate: float = DQLConfig.learning_rate
    gamma: float = DQLConfig.gamma
    target_every_episodes: int = DQLConfig.target_every_episodes
    buffer_size: int = DQLConfig.buffer_size
    batch_size: int = DQLConfig.batch_size
    warmup_steps: int = DQLConfig.warmup_steps
    train_every: int = DQLConfig.train_every
    huber_delta: float = DQLConfig.huber_delta
    seed: int = 0

    def __post_init__(self) -> None:
        n = self.max_persons
        if not is_int(n, numpy=True) or not MAX_PERSONS <= n <= SLOT_LIMIT:
            raise ValueError(f"max_persons: must be an integer {MAX_PERSONS}..{SLOT_LIMIT} (got {n!r})")
        self.max_persons = int(n)
        try:
            embed = tuple(self.embed)
        except TypeError:
            raise ValueError(f"embed: must be two layer widths (got {self.embed!r})") from None
        if len(embed) != 2 or not all(is_int(h, numpy=True) and h >= 1 for h in embed):
            raise ValueError(f"embed: must be two positive integers, e.g. (64, 64) (got {self.embed!r})")
        self.embed = (int(embed[0]), int(embed[1]))
        self.head = int(check_int("head", self.head, lo=1, numpy=True))
        check_replay_settings(self)  # the settings it shares with DQL, checked as DQL's

    @property
    def obs_dim(self) -> int:
        return n_tokens(self.max_persons) * TOKEN_DIM


def initial_params(config: SetQConfig) -> dict[str, np.ndarray]:
    """Initial weights of ``config.seed``: PyTorch's ``nn.Linear`` law, drawn with numpy (DQL's draw)."""
    e1, e2 = config.embed
    shapes = [(TOKEN_DIM, e1), (e1,), (e1, e2), (e2,), (4 * e2, config.head), (config.head,), (config.head, 1), (1,)]
    return linear_init(np.random.default_rng([config.seed, 0x5E7]), SET_PARAM_NAMES, shapes)


def _torch() -> Any:
    # the learner's one heavy import, made only when an agent is built (the [torch] extra)
    return torch_for("the set network (method 'set')")


def _network(config: SetQConfig) -> Any:
    torch = _torch()
    from torch import nn

    class SetQNetwork(nn.Module):
        """phi per token, masked max and mean pooling, rho per token (module docstring)."""

        def __init__(self) -> None:
            super().__init__()
            e1, e2 = config.embed
            self.phi = nn.Sequential(nn.Linear(TOKEN_DIM, e1), nn.ReLU(), nn.Linear(e1, e2), nn.ReLU())
            self.rho = nn.Sequential(nn.Linear(4 * e2, config.head), nn.ReLU(), nn.Linear(config.head, 1))

        def forward(self, tokens: Any) -> Any:  # torch.Tensor -> torch.Tensor (torch is imported here only)
            """tokens (B, T, D) -> Q (B, T), -inf at absent targets."""
            mask = tokens[..., 0:3].sum(dim=-1) > 0.5
            m = mask.unsqueeze(-1).to(tokens.dtype)
            e = self.phi(tokens) * m  # ReLU features >= 0, so 0 at absent tokens leaves the max alone
            pooled_max = e.max(dim=1).values
            pooled_sum = e.sum(dim=1)
            pooled_mean = pooled_sum / m.sum(dim=1).clamp(min=1.0)
            # the sum (scaled by the paper's six) counts: how many watch the object, how many talk
            context = torch.cat([pooled_max, pooled_mean, pooled_sum / MAX_PERSONS], dim=-1)
            context = context.unsqueeze(1).expand(-1, e.shape[1], -1)
            q = self.rho(torch.cat([e, context], dim=-1)).squeeze(-1)
            return q.masked_fill(~mask, float("-inf"))

    return SetQNetwork()


#: The (weight, bias) names of phi's and rho's ``nn.Linear`` layers, in order.
_LAYERS: tuple[tuple[str, str], ...] = tuple(zip(SET_PARAM_NAMES[0::2], SET_PARAM_NAMES[1::2]))


class _SetLearner(TorchNetState):
    """The set network, its target and Adam (PyTorch, one run): the learner the replay shell drives."""

    layers = _LAYERS

    def __init__(self, config: SetQConfig) -> None:
        torch = _torch()
        limit_threads(1)
        torch.manual_seed(config.seed)  # nothing draws from it; no default may depend on what ran before
        self.config = config
        self.tdtype = torch.float32
        self.net = _network(config)
        self.target_net = _network(config)
        torch_load(self.linear_layers(self.net), _LAYERS, initial_params(config), torch.float32)
        self.target_net.load_state_dict(self.net.state_dict())
        # fused: one kernel for the eight tensors (about 5x faster than the default here)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.learning_rate, fused=True)

    @staticmethod
    def linear_layers(net: Any) -> list[Any]:
        return [net.phi[0], net.phi[2], net.rho[0], net.rho[2]]

    def q(self, X: np.ndarray) -> np.ndarray:
        """Q-values of flat token observations X (1, n, T * D) -> (1, n, T); -inf at absent targets."""
        tokens = as_tokens(np.asarray(X[0], dtype=np.float32).reshape(X.shape[1], -1))
        with _torch().inference_mode():
            return self.net(_torch().from_numpy(np.ascontiguousarray(tokens))).numpy()[None]

    def update(self, X: np.ndarray, A: np.ndarray, Rw: np.ndarray, Xn: Any, D: np.ndarray) -> None:
        """DQL's TD step (Huber, no clipping) on token batches; the environment target is always
        present, so the bootstrap max is finite."""
        import torch

        cfg = self.config
        td_update(self.net, self.target_net, self.optimizer, torch.from_numpy(as_tokens(X[0])),
                  torch.from_numpy(as_tokens(Xn.all()[0])), torch.as_tensor(A[0], dtype=torch.int64),
                  torch.as_tensor(Rw[0], dtype=torch.float32), torch.as_tensor(D[0], dtype=torch.float32),
                  cfg.gamma, cfg.huber_delta)


class SetQAgent(ReplayAgent):
    """Deep Q-learning with the set network (see the module docstring); the verbs are
    :class:`~rlbam.agents.replay.shell.ReplayAgent`'s, exploring over the present targets only."""

    name: ClassVar[str] = "set"
    config_class: ClassVar[type] = SetQConfig
    rng_salt: ClassVar[int] = 0x5E70
    config: SetQConfig

    def __init__(self, config: SetQConfig | None = None) -> None:
        super().__init__(config)

    def new_learner(self) -> _SetLearner:
        return _SetLearner(self.config)

    @property
    def obs_dim(self) -> int:
        return self.config.obs_dim

    @property
    def net(self) -> Any:
        """The online set network (a torch module)."""
        return self.core.learner.net

    def explorer(self) -> Any:
        def explore(rng: np.random.Generator, obs: np.ndarray) -> int:
            present = np.flatnonzero(present_mask(as_tokens(obs)))
            return int(present[rng.integers(present.size)])

        return explore

    # -- acting on scenes of any token count ----------------------------------------------
    def q_values_batch(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of many flat token observations (n, T * D) -> (n, T); -inf at absent targets.
        T may be any token count (a scene of fewer slots than N, e.g. the paper's 8 targets)."""
        x = np.asarray(obs, dtype=np.float32).reshape(1, len(obs), -1)
        return self.core.learner.q(x)[0].astype(np.float64)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) for every target of one flat token observation (float64; -inf: absent)."""
        return self.q_values_batch(np.asarray(obs).reshape(1, -1))[0]

    def act(self, obs: np.ndarray) -> int:
        return self.greedy(self.q_values(obs))

    def select(self, obs: np.ndarray, epsilon: float) -> int:
        """Epsilon-greedy over the present targets."""
        return self.core.select(np.asarray(obs).reshape(1, -1), (epsilon,))[0]

    def to_policy(self) -> Any:
        """The greedy policy as a :class:`~rlbam.agents.policy_file.SetPolicy` (numpy only, for the robot)."""
        from rlbam.agents.policy_file import SetPolicy

        return SetPolicy(self.params(), max_persons=self.config.max_persons,
                         meta={"source": "rlbam SET", "config": asdict(self.config), "steps": self.steps})

    @classmethod
    def upgrade_legacy(cls, state: dict[str, Any]) -> dict[str, Any]:
        """Before ``rlbam-checkpoint/1`` the set network stored Adam's moments in torch's layout
        (a weight as [out, in]); the canonical layout is [in, out]."""
        state = dict(state)
        for kind in ("adam_m", "adam_v"):
            state[kind] = {k: (v.T if "_W" in k else v) for k, v in state[kind].items()}
        return state

    def __repr__(self) -> str:
        return f"SetQAgent(max_persons={self.config.max_persons}, seed={self.config.seed}, steps={self.steps}, episodes={self.episodes})"


__all__ = ["SET_PARAM_NAMES", "SetQAgent", "SetQConfig", "initial_params"]
