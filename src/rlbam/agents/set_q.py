"""SET: a permutation-invariant deep Q-network over target tokens (docs/design.md#crowds-beyond-six).

The paper's future work (Sec. VII): beyond six persons the fixed 131-input MLP has no place for
a seventh; "graph-based state representations that scale linearly with participant count" do.
Here every gaze target is a token (:mod:`rlbam.tokens`) and one network scores each:

    e_i = phi(x_i)                               per token, shared weights (D -> 64 -> 64, ReLU)
    c   = [max_j e_j, mean_j e_j, sum_j e_j / 6] over the present tokens only
    Q_i = rho([e_i, c])                          per token, shared weights (256 -> 64 -> 1)

and ``Q_i = -inf`` for an absent target (an empty slot, no object). Swapping two persons' slots
swaps their Q-values and nothing else; the same weights act on a scene of any count up to N
(the cost is linear in the number of tokens). The learner is DQL's: experience replay
(:class:`rlbam.agents.dql._Replay`, the same buffer), a target network refreshed every N
episodes, Huber loss, Adam, one gradient step per env step, the TD target
``r + gamma * max_{a' present} Q_target(s', a')`` bootstrapping through truncation. Exploration
is epsilon-greedy over the present targets. PyTorch is the reference learner;
:class:`rlbam.policy_file.SetPolicy` is the numpy forward that runs on the robot.
"""

from __future__ import annotations

import copy
import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rlbam.agents.dql import _Replay, _check_number, _is_int, limit_threads
from rlbam.agents.policy import greedy_random_ties
from rlbam import jsonio, npz_file
from rlbam.atomic_io import atomic_write_bytes
from rlbam.policy_file import SET_PARAM_NAMES  # the numpy forward's parameter names (W as [in, out])
from rlbam.scene import CROWD_MAX_PERSONS, MAX_PERSONS, SLOT_LIMIT
from rlbam.tokens import TOKEN_DIM, as_tokens, n_tokens, present_mask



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
    learning_rate: float = 0.0016
    gamma: float = 0.988
    target_every_episodes: int = 10
    buffer_size: int = 10_000
    batch_size: int = 64
    warmup_steps: int = 128
    train_every: int = 1
    huber_delta: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        n = self.max_persons
        if not _is_int(n) or not MAX_PERSONS <= n <= SLOT_LIMIT:
            raise ValueError(f"max_persons: must be an integer {MAX_PERSONS}..{SLOT_LIMIT} (got {n!r})")
        self.max_persons = int(n)
        try:
            embed = tuple(self.embed)
        except TypeError:
            raise ValueError(f"embed: must be two layer widths (got {self.embed!r})") from None
        if len(embed) != 2 or not all(_is_int(h) and h >= 1 for h in embed):
            raise ValueError(f"embed: must be two positive integers, e.g. (64, 64) (got {self.embed!r})")
        self.embed = (int(embed[0]), int(embed[1]))
        for name, lo in (("head", 1), ("target_every_episodes", 1), ("buffer_size", 1), ("batch_size", 1),
                         ("warmup_steps", 1), ("train_every", 1), ("seed", 0)):
            value = getattr(self, name)
            if not _is_int(value) or value < lo:
                raise ValueError(f"{name}: must be an integer >= {lo} (got {value!r})")
            setattr(self, name, int(value))
        _check_number(self, "learning_rate", lo=0.0, lo_open=True)
        _check_number(self, "gamma", lo=0.0, hi=1.0)
        _check_number(self, "huber_delta", lo=0.0, lo_open=True)

    @property
    def obs_dim(self) -> int:
        return n_tokens(self.max_persons) * TOKEN_DIM


def initial_params(config: SetQConfig) -> dict[str, np.ndarray]:
    """Initial weights of ``config.seed``: PyTorch's ``nn.Linear`` law, drawn with numpy."""
    e1, e2 = config.embed
    shapes = [(TOKEN_DIM, e1), (e1,), (e1, e2), (e2,), (4 * e2, config.head), (config.head,), (config.head, 1), (1,)]
    rng = np.random.default_rng([config.seed, 0x5E7])
    out: dict[str, np.ndarray] = {}
    for k, (name, shape) in enumerate(zip(SET_PARAM_NAMES, shapes)):
        fan_in = shape[0] if k % 2 == 0 else shapes[k - 1][0]
        bound = 1.0 / math.sqrt(fan_in)
        out[name] = rng.uniform(-bound, bound, size=shape)
    return out


def _torch() -> Any:
    import torch  # the reference learner's one heavy import, made only when an agent is built

    return torch


def _network(config: SetQConfig) -> Any:
    import torch
    from torch import nn

    class SetQNetwork(nn.Module):
        """phi per token, masked max and mean pooling, rho per token (module docstring)."""

        def __init__(self) -> None:
            super().__init__()
            e1, e2 = config.embed
            self.phi = nn.Sequential(nn.Linear(TOKEN_DIM, e1), nn.ReLU(), nn.Linear(e1, e2), nn.ReLU())
            self.rho = nn.Sequential(nn.Linear(4 * e2, config.head), nn.ReLU(), nn.Linear(config.head, 1))

        def forward(self, tokens: torch.Tensor) -> torch.Tensor:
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


class SetQAgent:
    """Deep Q-learning with the set network (see the module docstring); the training loop's verbs."""

    name: ClassVar[str] = "set"

    def __init__(self, config: SetQConfig | None = None) -> None:
        import torch

        self.config = config if config is not None else SetQConfig()
        if not isinstance(self.config, SetQConfig):
            raise TypeError(f"config: expected SetQConfig (got {type(self.config).__name__})")
        limit_threads(1)
        torch.manual_seed(self.config.seed)  # nothing draws from it; no default may depend on what ran before
        self.net = _network(self.config)
        self.target_net = _network(self.config)
        self._load(self.net, initial_params(self.config))
        self.target_net.load_state_dict(self.net.state_dict())
        # fused: one kernel for the eight tensors (about 5x faster than the default here)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=self.config.learning_rate, fused=True)
        self.replay = _Replay(self.config.buffer_size, 1, np.dtype("float32"), dim=self.config.obs_dim)
        self.rng = np.random.default_rng([self.config.seed, 0x5E70])
        self.steps = 0
        self.episodes = 0
        self.updates = 0

    # -- parameters ------------------------------------------------------------------------
    @staticmethod
    def _linears(net: Any) -> list[Any]:
        return [net.phi[0], net.phi[2], net.rho[0], net.rho[2]]

    def _load(self, net: Any, params: dict[str, np.ndarray]) -> None:
        import torch

        with torch.no_grad():
            for k, layer in enumerate(self._linears(net)):
                w, b = SET_PARAM_NAMES[2 * k], SET_PARAM_NAMES[2 * k + 1]
                layer.weight.copy_(torch.as_tensor(np.asarray(params[w]).T, dtype=torch.float32))
                layer.bias.copy_(torch.as_tensor(np.asarray(params[b]), dtype=torch.float32))

    def _dump(self, net: Any) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for k, layer in enumerate(self._linears(net)):
            out[SET_PARAM_NAMES[2 * k]] = layer.weight.detach().numpy().T.copy()
            out[SET_PARAM_NAMES[2 * k + 1]] = layer.bias.detach().numpy().copy()
        return out

    def params(self) -> dict[str, np.ndarray]:
        """The online network's weights (W as [in, out]), copies."""
        return self._dump(self.net)

    # -- acting ----------------------------------------------------------------------------
    def q_values_batch(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of many flat token observations (n, T * D) -> (n, T); -inf at absent targets.
        T may be any token count (a scene of fewer slots than N, e.g. the paper's 8 targets)."""
        tokens = as_tokens(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1))
        with _torch().inference_mode():
            return self.net(_torch().from_numpy(np.ascontiguousarray(tokens))).numpy().astype(np.float64)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) for every target of one flat token observation (float64; -inf: absent)."""
        return self.q_values_batch(np.asarray(obs).reshape(1, -1))[0]

    def greedy(self, q: np.ndarray) -> int:
        """The greedy action for Q-values ``q``; ties at random (absent targets are -inf)."""
        return greedy_random_ties(np.asarray(q), self.rng)

    def act(self, obs: np.ndarray) -> int:
        return self.greedy(self.q_values(obs))

    def select(self, obs: np.ndarray, epsilon: float) -> int:
        """Epsilon-greedy over the present targets."""
        if self.rng.random() < epsilon:
            present = np.flatnonzero(present_mask(as_tokens(obs)))
            return int(present[self.rng.integers(present.size)])
        return self.act(obs)

    # -- learning --------------------------------------------------------------------------
    def observe(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool) -> bool:
        """Store the transition; one gradient step per env step after warm-up. True if taken."""
        cfg = self.config
        self.replay.add(np.asarray(obs).reshape(1, -1), (int(action),), (float(reward),),
                        np.asarray(next_obs).reshape(1, -1), (1.0 if terminated else 0.0,))
        self.steps += 1
        if self.replay.size >= cfg.warmup_steps and self.steps % cfg.train_every == 0:
            self._update(*self.replay.sample([self.rng], cfg.batch_size))
            return True
        return False

    def _update(self, X: np.ndarray, A: np.ndarray, Rw: np.ndarray, Xn: Any, D: np.ndarray) -> None:
        import torch
        import torch.nn.functional as F

        cfg = self.config
        obs = torch.from_numpy(as_tokens(X[0]))
        next_obs = torch.from_numpy(as_tokens(Xn.all()[0]))
        actions = torch.as_tensor(A[0], dtype=torch.int64)
        rewards = torch.as_tensor(Rw[0], dtype=torch.float32)
        dones = torch.as_tensor(D[0], dtype=torch.float32)
        with torch.no_grad():
            target_max = self.target_net(next_obs).max(dim=1).values  # the environment is always present
            td_target = rewards + cfg.gamma * torch.where(dones > 0, torch.zeros_like(target_max), target_max)
        q_sa = self.net(obs).gather(1, actions[:, None]).squeeze(1)
        loss = F.smooth_l1_loss(q_sa, td_target, beta=cfg.huber_delta)
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.updates += 1

    def end_episode(self) -> None:
        """Count the episode; refresh the target network every ``target_every_episodes``."""
        self.episodes += 1
        if self.episodes % self.config.target_every_episodes == 0:
            self.target_net.load_state_dict(self.net.state_dict())

    def to_policy(self) -> Any:
        """The greedy policy as a :class:`~rlbam.policy_file.SetPolicy` (numpy only, for the robot)."""
        from rlbam.policy_file import SetPolicy

        return SetPolicy(self.params(), max_persons=self.config.max_persons,
                         meta={"source": "rlbam SET", "config": asdict(self.config), "steps": self.steps})

    # -- checkpoints -----------------------------------------------------------------------
    def _adam_state(self) -> dict[str, Any]:
        m: dict[str, np.ndarray] = {}
        v: dict[str, np.ndarray] = {}
        step = 0
        for name, param in zip(SET_PARAM_NAMES, self._params_in_order(self.net)):
            st = self.optimizer.state.get(param, {})
            if "step" in st:
                step = int(st["step"])
            m[name] = st["exp_avg"].detach().numpy().copy() if "exp_avg" in st else np.zeros(tuple(param.shape))
            v[name] = st["exp_avg_sq"].detach().numpy().copy() if "exp_avg_sq" in st else np.zeros(tuple(param.shape))
        return {"adam_m": m, "adam_v": v, "adam_t": step}

    def _params_in_order(self, net: Any) -> list[Any]:
        out = []
        for layer in self._linears(net):
            out.extend([layer.weight, layer.bias])
        return out

    def save(self, path: str | Path) -> Path:
        """Write the agent (weights, target, Adam moments, counters, generator) as npz, atomically."""
        arrays: dict[str, np.ndarray] = {}
        for prefix, params in (("params", self.params()), ("target", self._dump(self.target_net))):
            for name, value in params.items():
                arrays[f"{prefix}/{name}"] = value
        adam = self._adam_state()
        for kind in ("adam_m", "adam_v"):
            for name, value in adam[kind].items():
                arrays[f"{kind}/{name}"] = value  # torch layout (Linear's weight is [out, in])
        meta = {"agent": self.name, "config": asdict(self.config), "steps": self.steps, "episodes": self.episodes,
                "updates": self.updates, "adam_t": adam["adam_t"], "rng": self.rng.bit_generator.state}
        arrays["meta"] = np.array(jsonio.dumps(meta))
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> SetQAgent:
        """An agent restored from :meth:`save`'s file (the replay buffer starts empty)."""
        with npz_file.open_npz(path) as data:  # a damaged file names itself and the part
            meta = npz_file.meta(data, path)
            if meta.get("agent") != cls.name:
                raise npz_file.NpzFileError(path, "meta.agent", f"the checkpoint is of {meta.get('agent')!r}, not {cls.name!r}")
            arrays = {k: npz_file.array(data, k, path) for k in data.files if k != "meta"}
        with npz_file.part(path, "meta.config"):
            config = SetQConfig(**meta["config"])
        agent = cls(config)
        import torch

        agent._load(agent.net, {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("params/")})
        agent._load(agent.target_net, {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("target/")})
        t = int(meta["adam_t"])
        if t > 0:
            for name, param in zip(SET_PARAM_NAMES, agent._params_in_order(agent.net)):
                agent.optimizer.state[param] = {
                    "step": torch.tensor(float(t)),
                    "exp_avg": torch.as_tensor(arrays[f"adam_m/{name}"], dtype=torch.float32).clone(),
                    "exp_avg_sq": torch.as_tensor(arrays[f"adam_v/{name}"], dtype=torch.float32).clone(),
                }
        agent.steps, agent.episodes, agent.updates = int(meta["steps"]), int(meta["episodes"]), int(meta["updates"])
        agent.rng.bit_generator.state = copy.deepcopy(meta["rng"])
        return agent

    def __repr__(self) -> str:
        return f"SetQAgent(max_persons={self.config.max_persons}, seed={self.config.seed}, steps={self.steps}, episodes={self.episodes})"


__all__ = ["SET_PARAM_NAMES", "SetQAgent", "SetQConfig", "initial_params"]
