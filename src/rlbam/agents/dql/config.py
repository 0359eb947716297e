"""DQL's settings (paper, Sec. IV; docs/design.md#dqls-open-settings)."""

from __future__ import annotations

from dataclasses import InitVar, asdict, dataclass

from rlbam.agents.replay.settings import check_replay_settings
from rlbam.files.checks import check_bool, check_number, is_int

BACKENDS: tuple[str, ...] = ("numpy", "torch")
LOSSES: tuple[str, ...] = ("huber", "mse")
DTYPES: tuple[str, ...] = ("float32", "float64")

@dataclass
class DQLConfig:
    """Every setting of DQL. *paper* marks the paper's values; the rest are this project's.

    Attributes:
        hidden: hidden layer widths (*paper*: 128, 64; ReLU).
        learning_rate: Adam's step size (*paper*: 0.0016).
        gamma: discount (*paper*: 0.988).
        target_every_episodes: N, the target network is refreshed every N episodes (*paper*
            gives no N; 10 -- about 80 env steps while epsilon is near 1, about 12 once
            episodes take one or two steps).
        buffer_size: replay capacity in transitions (10,000: a 10,000-episode run makes
            about 12-25k steps, so the buffer holds the later half or more of training).
        batch_size: transitions per gradient step (64).
        warmup_steps: transitions collected before the first gradient step (128: two
            batches' worth; SB3's ``learning_starts``).
        train_every: env steps per gradient step (1: one gradient step per env step).
        loss: ``"huber"`` (default) or ``"mse"``. Huber (smooth L1, delta 1, as DQN and
            SB3) because early TD errors are large -- a mis-gaze costs 3 plus up to ~10 of EA
            per step and Q of a stuck policy bootstraps towards -r/(1-gamma) ~ -10^3 -- and a
            squared loss turns those into huge steps at lr 0.0016; Huber keeps each sample's
            gradient bounded and is quadratic near the solution.
        huber_delta: the Huber threshold (1.0).
        max_grad_norm: clip the global gradient norm to this; ``None`` (default) for no
            clipping -- the paper names none, Huber already bounds each sample's gradient, and
            CleanRL's DQN does not clip (SB3's DQN clips at 10; the benchmark turns that off
            to compare like with like).
        adam_betas, adam_eps: Adam's moments and epsilon (PyTorch defaults).
        fused_adam: not a setting: accepted (and dropped) so that checkpoints and run records
            written before Adam was numpy's still load. They name the kernel that took Adam's
            step then (PyTorch's fused one, or numpy's); Adam is now always numpy's, written
            out in :mod:`rlbam.agents.dql.adam` (docs/design.md#identical-numbers).
        backend: ``"numpy"`` (fast, default) or ``"torch"`` (the reference).
        dtype: ``"float32"`` (default) or ``"float64"`` (for exactness tests).
        seed: seeds the initial weights, replay sampling, exploration draws and ties.
    """

    hidden: tuple[int, ...] = (128, 64)
    learning_rate: float = 0.0016
    gamma: float = 0.988
    target_every_episodes: int = 10
    buffer_size: int = 10_000
    batch_size: int = 64
    warmup_steps: int = 128
    train_every: int = 1
    loss: str = "huber"
    huber_delta: float = 1.0
    max_grad_norm: float | None = None
    adam_betas: tuple[float, float] = (0.9, 0.999)
    adam_eps: float = 1e-8
    backend: str = "numpy"
    dtype: str = "float32"
    seed: int = 0
    fused_adam: InitVar[bool | None] = None

    def __post_init__(self, fused_adam: bool | None) -> None:
        try:
            hidden = tuple(self.hidden)
        except TypeError:
            raise ValueError(f"hidden: must be two layer widths (got {self.hidden!r})") from None
        if len(hidden) != 2 or not all(is_int(h, numpy=True) and h >= 1 for h in hidden):
            raise ValueError(f"hidden: must be two positive integers, e.g. (128, 64) (got {self.hidden!r})")
        self.hidden = tuple(int(h) for h in hidden)
        check_replay_settings(self)
        self.adam_eps = float(check_number("adam_eps", self.adam_eps, lo=0.0, lo_open=True, finite=True, numpy=True))
        if self.max_grad_norm is not None:
            self.max_grad_norm = float(check_number("max_grad_norm", self.max_grad_norm, lo=0.0, lo_open=True, finite=True, numpy=True))
        try:
            betas = tuple(float(b) for b in self.adam_betas)
        except (TypeError, ValueError):
            raise ValueError(f"adam_betas: must be two numbers in [0, 1) (got {self.adam_betas!r})") from None
        if len(betas) != 2 or not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"adam_betas: must be two numbers in [0, 1) (got {self.adam_betas!r})")
        self.adam_betas = betas
        if fused_adam is not None:
            check_bool("fused_adam", fused_adam)
        if self.loss not in LOSSES:
            raise ValueError(f"loss: must be one of {', '.join(LOSSES)} (got {self.loss!r})")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend: must be one of {', '.join(BACKENDS)} (got {self.backend!r})")
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype: must be one of {', '.join(DTYPES)} (got {self.dtype!r})")

    def same_learner(self, other: DQLConfig) -> bool:
        """True when two configs differ at most in ``seed`` (they can share a :class:`DQLBatch`)."""
        return {k: v for k, v in asdict(self).items() if k != "seed"} == {
            k: v for k, v in asdict(other).items() if k != "seed"
        }


__all__ = ["BACKENDS", "DQLConfig", "DTYPES", "LOSSES"]
