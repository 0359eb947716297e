"""DQL: deep Q-learning (paper, Eq. 1 with a neural network; Sec. IV hyper-parameters).

The Q-function is an MLP ``obs (131) -> 128 -> 64 -> 8`` with ReLU (paper), trained by
experience replay against a target network that is refreshed every ``N`` episodes (paper),
with Adam at learning rate 0.0016 and gamma 0.988 (paper). One gradient step per env step
once the replay buffer holds ``warmup_steps`` transitions. The TD target of Eq. 1,

    y = r + gamma * max_a' Q_target(s', a')      (y = r when the step terminated),

bootstraps through a truncation (it is not terminal, docs/design.md#the-trial-and-its-reward).

Two interchangeable backends compute the same thing (``DQLConfig.backend``):

* ``"torch"`` -- the reference, a plain CleanRL-style PyTorch learner (``nn.Sequential``,
  ``torch.optim.Adam``, ``F.smooth_l1_loss``, optional ``clip_grad_norm_``).
* ``"numpy"`` (default) -- the fast path: the same MLP forward/backward written out in
  numpy, with the weights of R runs stacked as ``[R, in, out]`` so that :class:`DQLBatch`
  trains several seeds in lockstep in one process; a single :class:`DQLAgent` is the R = 1
  case of exactly the same code. Adam is PyTorch's fused CPU kernel run in place on the numpy
  buffers (``fused_adam=True``, the default; the torch backend then uses
  ``Adam(fused=True)``) or Adam written out in numpy (``fused_adam=False``; no torch at all).
  The numpy path is tested to equal the torch path (same initial weights, same batches ->
  the same Q-values and weights after many updates: to ~1e-14 in float64, ~1e-5 in float32)
  and a seed trained inside a batch to equal, bit for bit, the same seed trained alone.

Both backends draw the initial weights from the agent's seed with numpy (PyTorch's default
``nn.Linear`` law, U(-1/sqrt(fan_in), +1/sqrt(fan_in)) for weights and biases), so the two
backends start from the same network; replay sampling, exploration and greedy ties use the
agent's own ``numpy.random.Generator``. Same config -> the same run, bit for bit.

Speed notes (about 0.25 ms per env step and run, most of it the dense products on a batch
of 64): all parameters of all runs live in one flat buffer, so Adam is one kernel call; the
target network is evaluated only on the sampled transitions that did not terminate (in this
task most do, once the policy is decent); next observations are gathered only for those;
subnormal Adam moments are flushed (they made a step 5x slower); and BLAS and torch are kept
to one thread (:func:`limit_threads`) -- two threads on two cores collapse 15-30x as soon as
the other core is busy. Running R seeds in lockstep shares the Python overhead of each step.
"""

from __future__ import annotations

import copy
import io
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Sequence

import numpy as np

from rlbam.agents.policy import greedy_random_ties
from rlbam import jsonio, npz_file
from rlbam.atomic_io import atomic_write_bytes
from rlbam.observation import OBS_DIM
from rlbam.scene import N_ACTIONS

BACKENDS: tuple[str, ...] = ("numpy", "torch")
LOSSES: tuple[str, ...] = ("huber", "mse")
DTYPES: tuple[str, ...] = ("float32", "float64")
PARAM_NAMES: tuple[str, ...] = ("W1", "b1", "W2", "b2", "W3", "b3")
_FLUSH_EVERY = 16  # Adam steps between flushes of subnormal first moments (see _NumpyLearner._adam)


# ------------------------------------------------------------------------------------------
# threads
# ------------------------------------------------------------------------------------------
_LIMITED: set[tuple[int, int]] = set()
#: The thread-count variables of the BLAS and OpenMP libraries (read when they load).
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def limit_threads(n: int = 1) -> None:
    """Run BLAS (numpy's OpenBLAS) and torch with ``n`` threads in this process.

    Tiny matrices gain nothing from a second thread, and lose 15-30x when the other core is
    busy. threadpoolctl tells the loaded BLAS directly (setting ``OPENBLAS_NUM_THREADS`` only
    works before numpy is imported); the ``*_NUM_THREADS`` variables are set (if unset) for
    child processes. torch is only touched when it is
    already imported; this function never imports it.
    """
    for var in THREAD_VARS:
        os.environ.setdefault(var, str(n))  # for child processes
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != n:
        torch.set_num_threads(n)
    key = (os.getpid(), n)
    if key in _LIMITED:
        return
    _LIMITED.add(key)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n, user_api="blas")  # applies now, for the rest of the process


def _fused_adam_kernel() -> Any:
    """PyTorch's fused CPU Adam kernel (``torch._fused_adam_``), or None if this torch lacks it."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return None
    limit_threads(1)
    return getattr(torch, "_fused_adam_", None)


# ------------------------------------------------------------------------------------------
# config
# ------------------------------------------------------------------------------------------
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
        fused_adam: take Adam's step with PyTorch's fused CPU kernel
            (``torch._fused_adam_``, what ``Adam(fused=True)`` runs), in place on the numpy
            buffers -- one pass over the parameters instead of thirteen numpy passes, ~5x
            faster; the torch backend then uses ``Adam(fused=True)``, the same kernel. False:
            Adam written out in numpy, op for op as PyTorch's default single-tensor Adam (which
            the torch backend then uses); the numpy backend then needs no torch at all.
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
    fused_adam: bool = True
    backend: str = "numpy"
    dtype: str = "float32"
    seed: int = 0

    def __post_init__(self) -> None:
        try:
            hidden = tuple(self.hidden)
        except TypeError:
            raise ValueError(f"hidden: must be two layer widths (got {self.hidden!r})") from None
        if len(hidden) != 2 or not all(_is_int(h) and h >= 1 for h in hidden):
            raise ValueError(f"hidden: must be two positive integers, e.g. (128, 64) (got {self.hidden!r})")
        self.hidden = tuple(int(h) for h in hidden)
        _check_number(self, "learning_rate", lo=0.0, lo_open=True)
        _check_number(self, "gamma", lo=0.0, hi=1.0)
        _check_number(self, "huber_delta", lo=0.0, lo_open=True)
        _check_number(self, "adam_eps", lo=0.0, lo_open=True)
        for name, lo in (("target_every_episodes", 1), ("buffer_size", 1), ("batch_size", 1),
                         ("warmup_steps", 1), ("train_every", 1), ("seed", 0)):
            value = getattr(self, name)
            if not _is_int(value) or value < lo:
                raise ValueError(f"{name}: must be an integer >= {lo} (got {value!r})")
        if self.max_grad_norm is not None:
            _check_number(self, "max_grad_norm", lo=0.0, lo_open=True)
        try:
            betas = tuple(float(b) for b in self.adam_betas)
        except (TypeError, ValueError):
            raise ValueError(f"adam_betas: must be two numbers in [0, 1) (got {self.adam_betas!r})") from None
        if len(betas) != 2 or not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"adam_betas: must be two numbers in [0, 1) (got {self.adam_betas!r})")
        self.adam_betas = betas
        if not isinstance(self.fused_adam, bool):
            raise ValueError(f"fused_adam: must be True or False (got {self.fused_adam!r})")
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


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _check_number(config: Any, name: str, lo: float | None = None, hi: float | None = None,
                  lo_open: bool = False) -> None:
    value = getattr(config, name)
    ok = isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value <= hi
    if not ok:
        bounds = f"{'>' if lo_open else '>='} {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name}: must be a finite number {bounds} (got {value!r})")
    setattr(config, name, float(value))


# ------------------------------------------------------------------------------------------
# parameters
# ------------------------------------------------------------------------------------------
def _shapes(config: DQLConfig) -> list[tuple[int, ...]]:
    h1, h2 = config.hidden
    return [(OBS_DIM, h1), (h1,), (h1, h2), (h2,), (h2, N_ACTIONS), (N_ACTIONS,)]


def initial_params(config: DQLConfig) -> dict[str, np.ndarray]:
    """The initial weights of ``config.seed`` (float64, ``W`` as [in, out]).

    PyTorch's default ``nn.Linear`` law: weight and bias ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
    Drawn with numpy from their own stream, so both backends start from the same network.
    """
    rng = np.random.default_rng([config.seed, 0x1417])
    out: dict[str, np.ndarray] = {}
    for name, shape in zip(PARAM_NAMES, _shapes(config)):
        fan_in = shape[0] if name.startswith("W") else None
        if fan_in is None:
            fan_in = out["W" + name[1]].shape[0]
        bound = 1.0 / math.sqrt(fan_in)
        out[name] = rng.uniform(-bound, bound, size=shape)
    return out


class _Stack:
    """R sets of the six MLP parameters in one flat buffer: ``flat`` is (R*P,), each named
    parameter a contiguous view (R, *shape), so whole-buffer operations act on all of them."""

    def __init__(self, shapes: list[tuple[int, ...]], R: int, dtype: np.dtype) -> None:
        self.shapes = shapes
        self.R = R
        sizes = [R * int(np.prod(s)) for s in shapes]
        self.flat = np.zeros(sum(sizes), dtype=dtype)
        self.views: list[np.ndarray] = []
        offset = 0
        for s, n in zip(shapes, sizes):
            self.views.append(self.flat[offset:offset + n].reshape((R, *s)))
            offset += n

    def take(self, rows: Sequence[int]) -> _Stack:
        out = _Stack(self.shapes, len(rows), self.flat.dtype)
        for mine, theirs in zip(out.views, self.views):
            mine[...] = theirs[list(rows)]
        return out

    @classmethod
    def concat(cls, stacks: Sequence[_Stack]) -> _Stack:
        out = cls(stacks[0].shapes, sum(s.R for s in stacks), stacks[0].flat.dtype)
        for k, view in enumerate(out.views):
            view[...] = np.concatenate([s.views[k] for s in stacks], axis=0)
        return out

    def row_dict(self, r: int) -> dict[str, np.ndarray]:
        return {name: view[r].copy() for name, view in zip(PARAM_NAMES, self.views)}

    def set_row(self, r: int, params: dict[str, np.ndarray]) -> None:
        for name, view in zip(PARAM_NAMES, self.views):
            value = np.asarray(params[name])
            if value.shape != view.shape[1:]:
                raise ValueError(f"{name}: expected shape {view.shape[1:]} (got {value.shape})")
            view[r] = value


# ------------------------------------------------------------------------------------------
# learners: the network, its target and Adam, for R lockstepped runs
# ------------------------------------------------------------------------------------------
def _activations(views: Sequence[np.ndarray], X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stacked MLP on X (R, n, in): both hidden activations and Q (R, n, 8), in place where it can."""
    W1, b1, W2, b2, W3, b3 = views
    h1 = X @ W1
    h1 += b1[:, None]
    np.maximum(h1, 0, out=h1)
    h2 = h1 @ W2
    h2 += b2[:, None]
    np.maximum(h2, 0, out=h2)
    q = h2 @ W3
    q += b3[:, None]
    return h1, h2, q


def _forward(views: Sequence[np.ndarray], X: np.ndarray) -> np.ndarray:
    """Q-values of X (R, n, in) -> (R, n, 8)."""
    return _activations(views, X)[2]


class _NumpyLearner:
    """The MLP, its target network and Adam in numpy, for R runs with stacked weights."""

    backend: ClassVar[str] = "numpy"

    def __init__(self, config: DQLConfig, R: int = 1) -> None:
        self.config = config
        self.R = R
        self.dtype = np.dtype(config.dtype)
        shapes = _shapes(config)
        self.params = _Stack(shapes, R, self.dtype)
        self.target = _Stack(shapes, R, self.dtype)
        self.grads = _Stack(shapes, R, self.dtype)
        self.m = _Stack(shapes, R, self.dtype)
        self.v = _Stack(shapes, R, self.dtype)
        self.t = 0  # Adam steps taken (lockstep: the same for every run)
        self._alloc()

    def _alloc(self) -> None:
        """Scratch buffers, index helpers and the torch views (after the stacks change)."""
        self._tmp = np.empty_like(self.params.flat)
        self._tmp2 = np.empty_like(self.params.flat)
        self._mask = np.empty(self.params.flat.shape, dtype=bool)
        self._tiny = self.dtype.type(np.finfo(self.dtype).tiny)
        self._ri = np.arange(self.R)[:, None]
        self._bi = np.arange(self.config.batch_size)[None, :]
        self._ones = np.ones((self.R, 1, self.config.batch_size), dtype=self.dtype)  # bias grads as GEMMs
        self._fused = None
        if self.config.fused_adam:
            self._fused = _fused_adam_kernel()
            if self._fused is not None:
                import torch

                self._torch_views = [torch.from_numpy(s.flat) for s in (self.params, self.grads, self.m, self.v)]
                self._step = np.zeros((), dtype=np.float32)  # shared with the tensor the kernel reads
                self._torch_step = torch.from_numpy(self._step)

    # parameters in the canonical layout (float64 numpy, W as [in, out])
    def init_row(self, r: int, params: dict[str, np.ndarray]) -> None:
        self.params.set_row(r, params)
        self.target.set_row(r, params)

    def get_state(self, r: int) -> dict[str, Any]:
        return {
            "params": self.params.row_dict(r),
            "target": self.target.row_dict(r),
            "adam_m": self.m.row_dict(r),
            "adam_v": self.v.row_dict(r),
            "adam_t": self.t,
        }

    def set_state(self, r: int, state: dict[str, Any]) -> None:
        self.params.set_row(r, state["params"])
        self.target.set_row(r, state["target"])
        self.m.set_row(r, state["adam_m"])
        self.v.set_row(r, state["adam_v"])
        self.t = int(state["adam_t"])

    def take(self, rows: Sequence[int]) -> _NumpyLearner:
        out = _NumpyLearner(self.config, len(rows))
        for name in ("params", "target", "m", "v"):
            setattr(out, name, getattr(self, name).take(rows))
        out.t = self.t
        out._alloc()
        return out

    @classmethod
    def concat(cls, learners: Sequence[_NumpyLearner]) -> _NumpyLearner:
        if len({lr.t for lr in learners}) != 1:
            raise ValueError("agents: runs to batch must have taken the same number of gradient steps")
        out = cls(learners[0].config, sum(lr.R for lr in learners))
        for name in ("params", "target", "m", "v"):
            setattr(out, name, _Stack.concat([getattr(lr, name) for lr in learners]))
        out.t = learners[0].t
        out._alloc()
        return out

    # the network
    def q(self, X: np.ndarray) -> np.ndarray:
        """Q-values of X (R, n, obs_dim) -> (R, n, 8)."""
        return _forward(self.params.views, X)

    def _add_target(self, y: np.ndarray, Xn: Any, D: np.ndarray) -> None:
        """y += gamma * max_a' Q_target(s', a') on the rows that did not terminate.

        Once the policy is decent most sampled steps end their episode (success), so only
        the live rows go through the target network: each run's live rows are packed to the
        front of an (R, M) batch, M the largest live count (at least 2), the rest padding.
        A row's value does not depend on M or on the other runs (one GEMM per run, rows
        independent for M >= 2; M = 1 would take BLAS's GEMV path), so a run's arithmetic is
        the same alone and in a batch -- the tests check it.
        """
        R = D.shape[0]
        live = D == 0
        counts = live.sum(axis=1)
        M = int(counts.max())
        if M == 0:
            return
        M = min(max(M, 2), D.shape[1])
        order = np.argsort(~live, axis=1, kind="stable")[:, :M]  # live rows first, in order
        ri = self._ri if R == self.R else np.arange(R)[:, None]
        X = Xn.take(ri, order) if isinstance(Xn, _NextObs) else Xn[ri, order]
        nxt = _forward(self.target.views, X).max(axis=2)
        nxt *= self.dtype.type(self.config.gamma)
        nxt[np.arange(M)[None, :] >= counts[:, None]] = 0  # padding adds an exact 0 (to a terminal row)
        y[ri, order] += nxt

    def update(self, X: np.ndarray, A: np.ndarray, Rw: np.ndarray, Xn: Any, D: np.ndarray) -> None:
        """One gradient step on the batches X, A, Rw, Xn, D (each (R, B, ...); Xn an array or
        a :class:`_NextObs`) for every run."""
        cfg = self.config
        R, B = A.shape
        dt = self.dtype.type
        # TD target y = r + gamma * max_a' Q_target(s', a'), only where the step did not
        # terminate (y = r there: torch's r + gamma * max * (1 - d) adds an exact 0).
        y = Rw.copy()
        self._add_target(y, Xn, D)
        # forward, keeping the activations
        W1, b1, W2, b2, W3, b3 = self.params.views
        gW1, gb1, gW2, gb2, gW3, gb3 = self.grads.views
        h1, h2, q = _activations(self.params.views, X)
        ri = self._ri if R == self.R else np.arange(R)[:, None]
        bi = self._bi if B == self._bi.shape[1] else np.arange(B)[None, :]
        diff = q[ri, bi, A]
        diff -= y
        # dLoss/dQ(s, a): mean over the batch of Huber (smooth L1) or squared error
        if cfg.loss == "huber":
            delta = cfg.huber_delta
            g = np.clip(diff, -delta, delta, out=diff)
            if delta != 1.0:
                g /= dt(delta)
        else:
            g = diff
            g *= dt(2.0)
        g *= dt(1.0 / B)
        dq = np.zeros_like(q)
        dq[ri, bi, A] = g
        # backward
        ones = self._ones if (R, B) == self._ones.shape[::2] else np.ones((R, 1, B), dtype=self.dtype)
        np.matmul(h2.transpose(0, 2, 1), dq, out=gW3)
        np.matmul(ones, dq, out=gb3[:, None])  # sum over the batch, 3x faster than np.sum here
        dh = dq @ W3.transpose(0, 2, 1)
        dh *= h2 > 0
        np.matmul(h1.transpose(0, 2, 1), dh, out=gW2)
        np.matmul(ones, dh, out=gb2[:, None])
        dh = dh @ W2.transpose(0, 2, 1)
        dh *= h1 > 0
        np.matmul(X.transpose(0, 2, 1), dh, out=gW1)
        np.matmul(ones, dh, out=gb1[:, None])
        if cfg.max_grad_norm is not None:
            self._clip(cfg.max_grad_norm)
        self._adam()

    def _clip(self, max_norm: float) -> None:
        """Clip each run's global gradient norm (as torch.nn.utils.clip_grad_norm_)."""
        views = self.grads.views
        sq = np.zeros(self.R, dtype=np.float64)
        for view in views:
            flat = view.reshape(self.R, -1)
            sq += np.einsum("rp,rp->r", flat, flat)
        norm = np.sqrt(sq)
        if np.any(norm > max_norm):  # otherwise torch multiplies by exactly 1.0
            coef = np.minimum(max_norm / (norm + 1e-6), 1.0).astype(self.dtype)
            for view in views:
                view *= coef.reshape((self.R,) + (1,) * (view.ndim - 1))

    def _adam(self) -> None:
        """torch.optim.Adam's update on the whole flat buffer (every run at once)."""
        cfg = self.config
        b1, b2 = cfg.adam_betas
        self.t += 1
        m = self.m.flat
        if self._fused is not None:
            # PyTorch's fused CPU Adam (what Adam(fused=True) runs), in place on the numpy
            # buffers: one pass instead of the thirteen below.
            p, g, mt, vt = self._torch_views
            self._step[...] = self.t
            self._fused([p], [g], [mt], [vt], [], [self._torch_step], amsgrad=False, lr=cfg.learning_rate,
                        beta1=b1, beta2=b2, weight_decay=0.0, eps=cfg.adam_eps, maximize=False)
        else:
            g, v, p = self.grads.flat, self.v.flat, self.params.flat
            tmp, tmp2 = self._tmp, self._tmp2
            dt = self.dtype.type
            # m.lerp_(g, 1 - b1): m + (1 - b1) (g - m)
            np.subtract(g, m, out=tmp)
            tmp *= dt(1.0 - b1)
            m += tmp
            # v.mul_(b2).addcmul_(g, g, value=1 - b2)
            v *= dt(b2)
            np.multiply(g, dt(1.0 - b2), out=tmp)
            tmp *= g
            v += tmp
            bias1 = 1.0 - b1 ** self.t
            bias2_sqrt = math.sqrt(1.0 - b2 ** self.t)
            # denom = sqrt(v) / sqrt(bias2) + eps ; p -= lr / bias1 * m / denom
            np.sqrt(v, out=tmp2)
            tmp2 /= dt(bias2_sqrt)
            tmp2 += dt(cfg.adam_eps)
            np.divide(m, tmp2, out=tmp)
            tmp *= dt(-cfg.learning_rate / bias1)
            p += tmp
        # Where a gradient is exactly 0 (an input feature that is never on, a dead unit) m
        # decays geometrically into the subnormal range, and subnormal arithmetic is ~50x
        # slower on x86 (one Adam step took 250 us instead of 50). Flush those to 0 every few
        # steps: the update they would make, lr * m / (sqrt(v) + eps) < 1e-30, is below the
        # resolution of any weight, so the weights do not change by a bit.
        if self.t % _FLUSH_EVERY == 0:
            np.abs(m, out=self._tmp)
            np.less(self._tmp, self._tiny, out=self._mask)
            m[self._mask] = 0

    def sync_target(self, r: int) -> None:
        for mine, theirs in zip(self.target.views, self.params.views):
            mine[r] = theirs[r]


class _TorchLearner:
    """The reference: a plain PyTorch DQN learner (one run, CleanRL style)."""

    backend: ClassVar[str] = "torch"

    def __init__(self, config: DQLConfig, R: int = 1) -> None:
        if R != 1:
            raise ValueError("backend: the torch backend trains one run per agent; batch with backend 'numpy'")
        import torch
        from torch import nn

        limit_threads(1)
        torch.manual_seed(config.seed)  # nothing below draws from it (the weights come from
        # initial_params), but no torch default may depend on what ran before
        self.torch = torch
        self.config = config
        self.R = 1
        self.tdtype = torch.float64 if config.dtype == "float64" else torch.float32
        h1, h2 = config.hidden

        def mlp() -> nn.Module:
            return nn.Sequential(
                nn.Linear(OBS_DIM, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU(), nn.Linear(h2, N_ACTIONS)
            ).to(self.tdtype)

        self.net = mlp()
        self.target_net = mlp()
        # fused=True is PyTorch's one-kernel CPU Adam, the kernel the numpy backend calls
        # (the same arithmetic); False is the default single-tensor Adam, which the numpy
        # backend's own Adam writes out op for op.
        self.optimizer = torch.optim.Adam(
            self.net.parameters(), lr=config.learning_rate, betas=config.adam_betas, eps=config.adam_eps,
            fused=config.fused_adam,
        )

    @property
    def t(self) -> int:
        states = list(self.optimizer.state.values())
        return int(states[0]["step"]) if states else 0

    @staticmethod
    def _linears(net: Any) -> list[Any]:
        return [net[0], net[2], net[4]]

    def _load(self, net: Any, params: dict[str, np.ndarray]) -> None:
        torch = self.torch
        with torch.no_grad():
            for k, layer in enumerate(self._linears(net), 1):
                layer.weight.copy_(torch.as_tensor(np.asarray(params[f"W{k}"]).T, dtype=self.tdtype))
                layer.bias.copy_(torch.as_tensor(np.asarray(params[f"b{k}"]), dtype=self.tdtype))

    def _dump(self, net: Any) -> dict[str, np.ndarray]:
        out = {}
        for k, layer in enumerate(self._linears(net), 1):
            out[f"W{k}"] = layer.weight.detach().numpy().T.copy()
            out[f"b{k}"] = layer.bias.detach().numpy().copy()
        return out

    def init_row(self, r: int, params: dict[str, np.ndarray]) -> None:
        self._load(self.net, params)
        self._load(self.target_net, params)

    def get_state(self, r: int) -> dict[str, Any]:
        m: dict[str, np.ndarray] = {}
        v: dict[str, np.ndarray] = {}
        for k, layer in enumerate(self._linears(self.net), 1):
            for prefix, param in (("W", layer.weight), ("b", layer.bias)):
                st = self.optimizer.state.get(param, {})
                for store, key in ((m, "exp_avg"), (v, "exp_avg_sq")):
                    value = st[key].detach().numpy() if key in st else np.zeros(tuple(param.shape))
                    store[f"{prefix}{k}"] = (value.T if prefix == "W" else value).copy()
        return {"params": self._dump(self.net), "target": self._dump(self.target_net),
                "adam_m": m, "adam_v": v, "adam_t": self.t}

    def set_state(self, r: int, state: dict[str, Any]) -> None:
        torch = self.torch
        self._load(self.net, state["params"])
        self._load(self.target_net, state["target"])
        t = int(state["adam_t"])
        self.optimizer.state.clear()
        if t > 0:
            for k, layer in enumerate(self._linears(self.net), 1):
                for prefix, param in (("W", layer.weight), ("b", layer.bias)):
                    m = np.asarray(state["adam_m"][f"{prefix}{k}"])
                    v = np.asarray(state["adam_v"][f"{prefix}{k}"])
                    if prefix == "W":
                        m, v = m.T, v.T
                    self.optimizer.state[param] = {
                        "step": torch.tensor(float(t)),
                        "exp_avg": torch.as_tensor(np.ascontiguousarray(m), dtype=self.tdtype).clone(),
                        "exp_avg_sq": torch.as_tensor(np.ascontiguousarray(v), dtype=self.tdtype).clone(),
                    }

    def q(self, X: np.ndarray) -> np.ndarray:
        torch = self.torch
        with torch.no_grad():
            out = self.net(torch.as_tensor(X[0], dtype=self.tdtype))
        return out.numpy()[None]

    def update(self, X: np.ndarray, A: np.ndarray, Rw: np.ndarray, Xn: Any, D: np.ndarray) -> None:
        torch = self.torch
        if isinstance(Xn, _NextObs):
            Xn = Xn.all()
        import torch.nn.functional as F

        cfg = self.config
        obs = torch.as_tensor(X[0], dtype=self.tdtype)
        next_obs = torch.as_tensor(Xn[0], dtype=self.tdtype)
        actions = torch.as_tensor(A[0], dtype=torch.int64)
        rewards = torch.as_tensor(Rw[0], dtype=self.tdtype)
        dones = torch.as_tensor(D[0], dtype=self.tdtype)
        with torch.no_grad():
            target_max = self.target_net(next_obs).max(dim=1).values
            td_target = rewards + cfg.gamma * target_max * (1 - dones)
        q_sa = self.net(obs).gather(1, actions[:, None]).squeeze(1)
        if cfg.loss == "huber":
            loss = F.smooth_l1_loss(q_sa, td_target, beta=cfg.huber_delta)
        else:
            loss = F.mse_loss(q_sa, td_target)
        self.optimizer.zero_grad()
        loss.backward()
        if cfg.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), cfg.max_grad_norm)
        self.optimizer.step()

    def sync_target(self, r: int) -> None:
        self.target_net.load_state_dict(self.net.state_dict())


def _make_learner(config: DQLConfig, R: int = 1) -> _NumpyLearner | _TorchLearner:
    return _NumpyLearner(config, R) if config.backend == "numpy" else _TorchLearner(config, R)


# ------------------------------------------------------------------------------------------
# replay
# ------------------------------------------------------------------------------------------
class _NextObs:
    """The next observations of a sampled batch, gathered on demand."""

    def __init__(self, array: np.ndarray, idx: np.ndarray) -> None:
        self.array = array  # (R, capacity, D)
        self.idx = idx  # (R, B)

    def take(self, ri: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """next_obs of the batch positions ``cols`` (R, M) -> (R, M, D)."""
        return self.array[ri, self.idx[ri, cols]]

    def all(self) -> np.ndarray:
        R = self.idx.shape[0]
        return self.array[np.arange(R)[:, None], self.idx]


class _Replay:
    """R circular replay buffers of the same capacity, filled in lockstep.

    ``obs[r, i]``, ``next_obs[r, i]`` and ``scal[r, i]`` = (action, reward, terminated) hold
    transition i of run r. A batch gathers obs and scal; next_obs is gathered later, and only
    for the transitions that did not terminate (:class:`_NextObs`).
    """

    _FIELDS = ("obs", "next_obs", "scal")

    def __init__(self, capacity: int, R: int, dtype: np.dtype, dim: int = OBS_DIM) -> None:
        self.capacity = capacity
        self.R = R
        # dim: the observation's length (the set learner stores flat token observations)
        self.obs = np.zeros((R, capacity, dim), dtype=dtype)  # lazily paged in by the OS
        self.next_obs = np.zeros((R, capacity, dim), dtype=dtype)
        self.scal = np.zeros((R, capacity, 3), dtype=dtype)
        self.pos = 0
        self.size = 0
        self._rows = np.arange(R)[:, None]
        self._u: np.ndarray | None = None

    @property
    def dtype(self) -> np.dtype:
        return self.obs.dtype

    def add(self, obs: np.ndarray, actions: Any, rewards: Any, next_obs: np.ndarray, dones: Any) -> None:
        i = self.pos
        self.obs[:, i] = obs
        self.next_obs[:, i] = next_obs
        self.scal[:, i, 0] = actions
        self.scal[:, i, 1] = rewards
        self.scal[:, i, 2] = dones
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rngs: Sequence[np.random.Generator], batch: int) -> tuple[np.ndarray, ...]:
        """A batch per run, each drawn uniformly with replacement with that run's generator:
        obs (R, B, D), actions (R, B), rewards (R, B), next_obs (a :class:`_NextObs`),
        terminated (R, B)."""
        u = self._u
        if u is None or u.shape[1] != batch:
            u = self._u = np.empty((self.R, batch))
        for r, rng in enumerate(rngs):
            rng.random(out=u[r])  # uniform [0, 1): floor(u * size) is uniform on 0..size-1
        idx = (u * self.size).astype(np.intp)
        scal = self.scal[self._rows, idx]
        return (self.obs[self._rows, idx], scal[..., 0].astype(np.intp), scal[..., 1],
                _NextObs(self.next_obs, idx), scal[..., 2])

    def get_state(self, r: int) -> dict[str, Any]:
        n = self.size
        return {"obs": self.obs[r, :n].copy(), "next_obs": self.next_obs[r, :n].copy(),
                "actions": self.scal[r, :n, 0].astype(np.int64), "rewards": self.scal[r, :n, 1].copy(),
                "dones": self.scal[r, :n, 2].copy(), "pos": self.pos}

    def set_state(self, r: int, state: dict[str, Any]) -> None:
        n = len(state["actions"])
        if n > self.capacity:
            raise ValueError(f"replay: {n} transitions do not fit a buffer of {self.capacity}")
        self.obs[r, :n] = state["obs"]
        self.next_obs[r, :n] = state["next_obs"]
        self.scal[r, :n, 0] = state["actions"]
        self.scal[r, :n, 1] = state["rewards"]
        self.scal[r, :n, 2] = state["dones"]
        self.size = n
        self.pos = int(state["pos"])

    def take(self, rows: Sequence[int]) -> _Replay:
        rows = list(rows)
        out = _Replay.__new__(_Replay)
        out.capacity, out.R, out.pos, out.size = self.capacity, len(rows), self.pos, self.size
        for name in self._FIELDS:
            setattr(out, name, getattr(self, name)[rows])  # indexing with a list copies already
        out._rows = np.arange(out.R)[:, None]
        out._u = None
        return out

    @classmethod
    def concat(cls, buffers: Sequence[_Replay]) -> _Replay:
        if len({(b.pos, b.size, b.capacity) for b in buffers}) != 1:
            raise ValueError("agents: runs to batch must have collected the same number of transitions")
        out = cls.__new__(cls)
        first = buffers[0]
        out.capacity, out.pos, out.size = first.capacity, first.pos, first.size
        out.R = sum(b.R for b in buffers)
        for name in cls._FIELDS:
            setattr(out, name, np.concatenate([getattr(b, name) for b in buffers], axis=0))
        out._rows = np.arange(out.R)[:, None]
        out._u = None
        return out


# ------------------------------------------------------------------------------------------
# the lockstep core shared by the single agent and the batch
# ------------------------------------------------------------------------------------------
class _Core:
    """R DQL runs in lockstep: learner, replay, and per run a generator and an episode count."""

    def __init__(self, config: DQLConfig, learner: Any, replay: _Replay, rngs: list[np.random.Generator],
                 episodes: list[int], steps: int) -> None:
        self.config = config
        self.learner = learner
        self.replay = replay
        self.rngs = rngs
        self.episodes = episodes
        self.steps = steps  # env steps observed per run (lockstep: the same for all)
        self.R = len(rngs)

    @classmethod
    def fresh(cls, config: DQLConfig) -> _Core:
        learner = _make_learner(config, 1)
        learner.init_row(0, initial_params(config))
        replay = _Replay(config.buffer_size, 1, np.dtype(config.dtype))
        return cls(config, learner, replay, [np.random.default_rng([config.seed, 0xD01])], [0], 0)

    def greedy(self, r: int, q: np.ndarray) -> int:
        """argmax with ties at random (the run's generator), never towards the lowest index."""
        return greedy_random_ties(q, self.rngs[r])

    def select(self, obs: np.ndarray, epsilons: Sequence[float]) -> list[int]:
        """Epsilon-greedy actions of the R runs for their observations obs (R, obs_dim)."""
        actions: list[int] = [0] * self.R
        greedy_rows = []
        for r, (rng, eps) in enumerate(zip(self.rngs, epsilons)):
            if rng.random() < eps:
                actions[r] = int(rng.integers(N_ACTIONS))
            else:
                greedy_rows.append(r)
        if greedy_rows:
            q = self.learner.q(np.asarray(obs, dtype=self.replay.dtype)[:, None, :])[:, 0]
            best = q.argmax(axis=1)
            tied = np.count_nonzero(q == q[np.arange(self.R), best][:, None], axis=1) > 1
            for r in greedy_rows:
                actions[r] = self.greedy(r, q[r]) if tied[r] else int(best[r])
        return actions

    def observe(self, obs: np.ndarray, actions: Any, rewards: Any, next_obs: np.ndarray, dones: Any) -> bool:
        """Store one transition per run; take a gradient step when due. True if one was taken."""
        self.replay.add(obs, actions, rewards, next_obs, dones)
        self.steps += 1
        cfg = self.config
        # warm-up counts what the buffer holds (the same as steps in a fresh run), so that an
        # agent reloaded without its replay refills the buffer before it trains again
        if self.replay.size >= cfg.warmup_steps and self.steps % cfg.train_every == 0:
            self.learner.update(*self.replay.sample(self.rngs, cfg.batch_size))
            return True
        return False

    def end_episode(self, r: int) -> None:
        self.episodes[r] += 1
        if self.episodes[r] % self.config.target_every_episodes == 0:
            self.learner.sync_target(r)

    def take(self, rows: Sequence[int]) -> _Core:
        rows = list(rows)
        return _Core(self.config, self.learner.take(rows), self.replay.take(rows),
                     [self.rngs[r] for r in rows], [self.episodes[r] for r in rows], self.steps)

    @classmethod
    def concat(cls, cores: Sequence[_Core]) -> _Core:
        if len({c.steps for c in cores}) != 1:
            raise ValueError("agents: runs to batch must have observed the same number of steps")
        return cls(cores[0].config, _NumpyLearner.concat([c.learner for c in cores]),
                   _Replay.concat([c.replay for c in cores]),
                   [rng for c in cores for rng in c.rngs], [e for c in cores for e in c.episodes],
                   cores[0].steps)


# ------------------------------------------------------------------------------------------
# the agent
# ------------------------------------------------------------------------------------------
class DQLAgent:
    """Deep Q-learning on the gaze task (see the module docstring).

    Verbs: :meth:`act` (greedy, ties at random), :meth:`q_values`, :meth:`select`
    (epsilon-greedy), :meth:`observe` (store a transition, train), :meth:`end_episode`
    (counts episodes, refreshes the target network every N), :meth:`state_dict` /
    :meth:`load_state_dict`, :meth:`save` / :meth:`load`.
    """

    name: ClassVar[str] = "dql"

    def __init__(self, config: DQLConfig | None = None) -> None:
        self.config = config if config is not None else DQLConfig()
        if not isinstance(self.config, DQLConfig):
            raise TypeError(f"config: expected DQLConfig (got {type(self.config).__name__})")
        limit_threads(1)
        self._core = _Core.fresh(self.config)

    @classmethod
    def _from_core(cls, core: _Core) -> DQLAgent:
        agent = cls.__new__(cls)
        agent.config = core.config
        agent._core = core
        return agent

    # -- introspection ---------------------------------------------------------------------
    @property
    def rng(self) -> np.random.Generator:
        return self._core.rngs[0]

    @property
    def steps(self) -> int:
        """Transitions observed."""
        return self._core.steps

    @property
    def episodes(self) -> int:
        """Episodes ended."""
        return self._core.episodes[0]

    @property
    def updates(self) -> int:
        """Gradient steps taken."""
        return self._core.learner.t

    def params(self) -> dict[str, np.ndarray]:
        """The online network's weights (W as [in, out]), copies."""
        return self._core.learner.get_state(0)["params"]

    # -- acting ----------------------------------------------------------------------------
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) for the 8 gaze actions (float64)."""
        x = np.asarray(obs, dtype=self._core.replay.dtype).reshape(1, 1, OBS_DIM)
        return self._core.learner.q(x)[0, 0].astype(np.float64)

    def q_values_batch(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of many observations (n, obs_dim) -> (n, 8), float64."""
        x = np.asarray(obs, dtype=self._core.replay.dtype).reshape(1, -1, OBS_DIM)
        return self._core.learner.q(x)[0].astype(np.float64)

    def greedy(self, q: np.ndarray) -> int:
        """The greedy action for Q-values ``q`` (from :meth:`q_values`); ties at random."""
        return self._core.greedy(0, np.asarray(q))

    def act(self, obs: np.ndarray) -> int:
        """The greedy gaze action; ties break at random with the agent's generator."""
        x = np.asarray(obs, dtype=self._core.replay.dtype).reshape(1, 1, OBS_DIM)
        return self._core.greedy(0, self._core.learner.q(x)[0, 0])

    def select(self, obs: np.ndarray, epsilon: float) -> int:
        """Epsilon-greedy: a uniform action with probability ``epsilon``, else greedy."""
        return self._core.select(np.asarray(obs).reshape(1, OBS_DIM), (epsilon,))[0]

    # -- learning --------------------------------------------------------------------------
    def observe(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool) -> bool:
        """Store the transition; one gradient step per env step after warm-up. A truncated
        step is stored with ``terminated=False`` (it bootstraps). True if a step was taken."""
        return self._core.observe(
            np.asarray(obs).reshape(1, OBS_DIM), (int(action),), (float(reward),),
            np.asarray(next_obs).reshape(1, OBS_DIM), (1.0 if terminated else 0.0,),
        )

    def end_episode(self) -> None:
        """Count the episode; refresh the target network every ``target_every_episodes``."""
        self._core.end_episode(0)

    def to_policy(self) -> Any:
        """The greedy policy as an :class:`~rlbam.policy_file.MLPPolicy` (numpy only, for the robot)."""
        from rlbam.policy_file import MLPPolicy

        p = self.params()
        return MLPPolicy([p["W1"], p["W2"], p["W3"]], [p["b1"], p["b2"], p["b3"]],
                         meta={"source": "rlbam DQL", "config": asdict(self.config), "steps": self.steps})

    # -- checkpoints -----------------------------------------------------------------------
    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        """The agent as numpy arrays and plain Python (backend-independent layout).

        Without ``include_replay`` the replay buffer is left out (a checkpoint to act from
        and to evaluate; training resumed from it starts with an empty buffer).
        """
        core = self._core
        state: dict[str, Any] = {
            "agent": self.name,
            "config": asdict(self.config),
            **core.learner.get_state(0),
            "steps": core.steps,
            "episodes": core.episodes[0],
            "rng": copy.deepcopy(core.rngs[0].bit_generator.state),
        }
        if include_replay:
            state["replay"] = core.replay.get_state(0)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (any backend's; ``backend`` and ``dtype`` may
        differ, the other settings must match)."""
        if state.get("agent") != self.name:
            raise ValueError(f"agent: the state is of {state.get('agent')!r}, not {self.name!r}")
        saved = DQLConfig(**state["config"])
        mine = {k: v for k, v in asdict(self.config).items() if k not in ("backend", "dtype")}
        theirs = {k: v for k, v in asdict(saved).items() if k not in ("backend", "dtype")}
        if mine != theirs:
            raise ValueError(f"config: the saved agent's config {saved!r} differs from {self.config!r}")
        core = self._core
        core.learner.set_state(0, state)
        core.steps = int(state["steps"])
        core.episodes[0] = int(state["episodes"])
        core.rngs[0].bit_generator.state = copy.deepcopy(state["rng"])
        if "replay" in state:
            core.replay.set_state(0, state["replay"])
        else:
            core.replay = _Replay(self.config.buffer_size, 1, np.dtype(self.config.dtype))

    def save(self, path: str | Path, include_replay: bool = False) -> Path:
        """Write the agent to ``path`` (npz, exactly that name) atomically (temp file + os.replace)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = self.state_dict(include_replay=include_replay)
        arrays: dict[str, np.ndarray] = {}
        meta: dict[str, Any] = {}
        for key, value in state.items():
            if isinstance(value, dict) and key != "config" and key != "rng":
                for sub, arr in value.items():
                    if isinstance(arr, np.ndarray):
                        arrays[f"{key}/{sub}"] = arr
                    else:
                        meta[f"{key}/{sub}"] = arr
            else:
                meta[key] = value
        arrays["meta"] = np.array(jsonio.dumps(meta))
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        return atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path, backend: str | None = None) -> DQLAgent:
        """An agent restored from :meth:`save`'s file (optionally on another backend)."""
        with npz_file.open_npz(path) as data:
            if "meta" not in data.files:
                raise npz_file.NpzFileError(path, "meta", "missing: not an rlbam agent checkpoint")
            meta = npz_file.meta(data, path)
            if meta.get("agent") != cls.name:
                raise npz_file.NpzFileError(path, "meta.agent", f"the checkpoint is of {meta.get('agent')!r}, not {cls.name!r}")
            state: dict[str, Any] = {}
            for key, value in meta.items():
                if "/" in key:
                    outer, sub = key.split("/", 1)
                    state.setdefault(outer, {})[sub] = value
                else:
                    state[key] = value
            for key in data.files:
                if key == "meta":
                    continue
                if "/" not in key:
                    raise npz_file.NpzFileError(path, key, "unknown array (expected group/name)")
                outer, sub = key.split("/", 1)
                state.setdefault(outer, {})[sub] = npz_file.array(data, key, path)
        with npz_file.part(path, "meta.config"):
            if not isinstance(state.get("config"), dict):
                raise TypeError(f"must be an object (got {state.get('config')!r})")
            config = DQLConfig(**state["config"])
            if backend is not None:
                config = DQLConfig(**{**asdict(config), "backend": backend})
        agent = cls(config)
        with npz_file.part(path, "state"):
            agent.load_state_dict(state)
        return agent

    def __repr__(self) -> str:
        return f"DQLAgent(backend={self.config.backend!r}, seed={self.config.seed}, steps={self.steps}, episodes={self.episodes})"


class DQLBatch:
    """Several numpy-backend DQL runs trained in lockstep with stacked weights.

    Built from fresh (or equally advanced) :class:`DQLAgent` s whose configs differ only in
    the seed. Each run keeps its own generator, replay buffer, episode count and target
    refreshes; one call computes all runs' forward/backward passes and Adam steps. A run
    trained here equals the same run trained alone. The training loop
    (:func:`rlbam.training.train_many`) drives it; :meth:`split` / :meth:`pop` hand back
    ordinary agents.
    """

    def __init__(self, agents: Sequence[DQLAgent]) -> None:
        agents = list(agents)
        if not agents:
            raise ValueError("agents: at least one agent is needed")
        first = agents[0].config
        for agent in agents:
            if agent.config.backend != "numpy":
                raise ValueError(f"backend: only the numpy backend batches runs (got {agent.config.backend!r})")
            if not first.same_learner(agent.config):
                raise ValueError("agents: configs to batch may differ only in seed")
        self.config = first
        self.configs = [a.config for a in agents]
        self._core = _Core.concat([a._core for a in agents])
        self._core.config = first

    @property
    def R(self) -> int:
        return self._core.R

    def select(self, obs: np.ndarray, epsilons: Sequence[float]) -> list[int]:
        """Epsilon-greedy action of every run; obs is (R, obs_dim)."""
        return self._core.select(obs, epsilons)

    def observe(self, obs: np.ndarray, actions: Sequence[int], rewards: Sequence[float],
                next_obs: np.ndarray, terminated: Sequence[bool]) -> bool:
        return self._core.observe(obs, actions, rewards, next_obs, [1.0 if t else 0.0 for t in terminated])

    def end_episode(self, r: int) -> None:
        self._core.end_episode(r)

    def _agent(self, core: _Core, config: DQLConfig) -> DQLAgent:
        core.config = config
        core.learner.config = config
        return DQLAgent._from_core(core)

    def split(self) -> list[DQLAgent]:
        """The runs as separate agents (copies; the batch stays usable)."""
        return [self._agent(self._core.take([r]), self.configs[r]) for r in range(self.R)]

    def pop(self, rows: Sequence[int]) -> list[DQLAgent]:
        """Take the runs ``rows`` out of the batch (as agents); the others go on."""
        rows = sorted(set(int(r) for r in rows))
        out = [self._agent(self._core.take([r]), self.configs[r]) for r in rows]
        keep = [r for r in range(self.R) if r not in rows]
        if keep:
            self._core = self._core.take(keep)
            self._core.config = self.config
            self.configs = [self.configs[r] for r in keep]
        else:
            self.configs = []
            self._core = None  # type: ignore[assignment]
        return out


__all__ = ["BACKENDS", "DQLAgent", "DQLBatch", "DQLConfig", "initial_params", "limit_threads"]
