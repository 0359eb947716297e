"""DQL's fast path: the MLP's forward and backward, its target network and Adam written out in
numpy, for R runs whose weights are stacked as [R, in, out] (the package docstring says why).

The arithmetic is the torch reference's (:mod:`rlbam.agents.dql.reference`), op for op; the
tests hold the two to ~1e-14 in float64.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from rlbam.agents.dql.adam import ADAM_FLUSH_EVERY, AdamSchedule, adam_step_at
from rlbam.agents.dql.config import DQLConfig
from rlbam.agents.dql.kernels import kernels
from rlbam.agents.dql.params import PARAM_NAMES, layer_shapes
from rlbam.agents.replay.buffer import NextObs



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


class _Work:
    """The scratch arrays of one update shape (R runs, batch B), reused every step instead of
    fresh arrays (docs/design.md#dqls-step-overhead). Every product writes into one of them
    with ``np.matmul(..., out=)``: the same BLAS call as ``@`` (the output block has the
    strides a fresh array would have), so the same bits. The target network's blocks are
    per run (R, B, .), of which each run's product fills its first M rows."""

    def __init__(self, shapes: list[tuple[int, ...]], R: int, B: int, dtype: np.dtype) -> None:
        (obs, h1), _, (_, h2), _, (_, n) = shapes[:5]
        self.key = (R, B)
        self.y = np.empty((R, B), dtype=dtype)
        self.h1, self.h2, self.q = (np.empty((R, B, k), dtype=dtype) for k in (h1, h2, n))
        self.dq, self.dh2, self.dh1 = (np.empty((R, B, k), dtype=dtype) for k in (n, h2, h1))
        self.ones = np.ones((R, 1, B), dtype=dtype)  # bias grads as GEMMs
        # the target network's: the packed live next observations, then each layer's output
        self.live = (np.empty((R, B, obs), dtype=dtype), np.empty((R, B), dtype=np.intp), np.empty(R, dtype=np.intp))
        self.t1, self.t2, self.tq = (np.empty((R, B, k), dtype=dtype) for k in (h1, h2, n))
        # per run, its 2-D blocks (input, then the three layers' outputs), sliced to M each step
        self.blocks = [(self.live[0][r], self.t1[r], self.t2[r], self.tq[r]) for r in range(R)]


def _forward(views: Sequence[np.ndarray], X: np.ndarray) -> np.ndarray:
    """Q-values of X (R, n, in) -> (R, n, 8)."""
    return _activations(views, X)[2]


class NumpyLearner:
    """The MLP, its target network and Adam in numpy, for R runs with stacked weights."""

    backend: ClassVar[str] = "numpy"

    def __init__(self, config: DQLConfig, R: int = 1) -> None:
        self.config = config
        self.R = R
        self.dtype = np.dtype(config.dtype)
        shapes = layer_shapes(config)
        self.params = _Stack(shapes, R, self.dtype)
        self.target = _Stack(shapes, R, self.dtype)
        self.grads = _Stack(shapes, R, self.dtype)
        self.m = _Stack(shapes, R, self.dtype)
        self.v = _Stack(shapes, R, self.dtype)
        self.t = 0  # Adam steps taken (lockstep: the same for every run)
        self._adam_at = AdamSchedule(config, self.dtype)
        self._alloc()

    def _alloc(self) -> None:
        """Scratch buffers and index helpers (after the stacks change)."""
        self._work: _Work | None = None
        self._target_rows: tuple[_Stack, list[tuple[np.ndarray, ...]]] | None = None

    def _scratch(self, R: int, B: int) -> _Work:
        work = self._work
        if work is None or work.key != (R, B):
            work = self._work = _Work(layer_shapes(self.config), R, B, self.dtype)
        return work

    def _target_weights(self) -> list[tuple[np.ndarray, ...]]:
        """Each run's target W1, W2, W3 as 2-D views, made once per target stack (its rows
        are refreshed in place, so the views stay the weights)."""
        cached = self._target_rows
        if cached is None or cached[0] is not self.target:
            W1, _, W2, _, W3, _ = self.target.views
            cached = self._target_rows = (self.target, [(W1[r], W2[r], W3[r]) for r in range(self.R)])
        return cached[1]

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

    def take(self, rows: Sequence[int]) -> NumpyLearner:
        out = NumpyLearner(self.config, len(rows))
        for name in ("params", "target", "m", "v"):
            setattr(out, name, getattr(self, name).take(rows))
        out.t = self.t
        out._alloc()
        return out

    @classmethod
    def concat(cls, learners: Sequence[NumpyLearner]) -> NumpyLearner:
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

    def q_best(self, X: np.ndarray) -> tuple[np.ndarray, list[int], list[bool]]:
        """For acting: Q-values of one observation per run, X (R, 1, obs_dim) -> (R, 8), with each
        run's argmax and whether its maximum is shared (then the run's generator breaks the
        tie). :meth:`q`'s products (the same GEMV calls), its bias adds and ReLUs and numpy's
        argmax and tie test done by compiled kernels (:func:`.kernels.bias_best_reference` is
        the numpy it replaces): a handful of calls instead of a dozen numpy operations."""
        W1, b1, W2, b2, W3, b3 = self.params.views
        k = kernels()
        h = X @ W1
        k.bias_relu(h, b1)
        h = h @ W2
        k.bias_relu(h, b2)
        q = h @ W3
        best, tied = np.empty(self.R, dtype=np.intp), np.empty(self.R, dtype=np.bool_)
        k.bias_best(q, b3, best, tied)
        return q[:, 0], best.tolist(), tied.tolist()

    def _add_target(self, y: np.ndarray, Xn: Any, D: np.ndarray, work: _Work | None = None) -> None:
        """y += gamma * max_a' Q_target(s', a') on the rows that did not terminate.

        Once the policy is decent most sampled steps end their episode (success), so only the
        live rows go through the target network. Each run does so on its own, with exactly
        the shapes it has alone: its live rows packed into an (M, obs_dim) block, M its own
        live count (at least 2, padded with a terminal row; M = 1 would take BLAS's GEMV
        path). A row's bits depend on the GEMM's shape under some BLAS kernels (OpenBLAS's
        Haswell SGEMM treats row tails differently), so a shape shared across the batch (the
        largest live count) would make a run's numbers depend on its batch mates
        (docs/design.md#identical-numbers). The three products stay one BLAS GEMM each per
        run, layer by layer over the runs, each an ``np.dot`` of 2-D blocks into the scratch
        arrays (the same ``cblas_sgemm`` call, operands, shape and strides as the ``@`` of
        (1, M, .) blocks it replaced, for less of numpy's dispatch: traced, docs/design.md#dqls-step-overhead);
        the packing, and each layer's bias and ReLU (and the last one's max) for every run at
        once, are compiled (:mod:`.kernels`): one call per layer instead of one per run and layer.
        """
        R, B = D.shape
        work = self._scratch(R, B) if work is None else work
        nxt = Xn if isinstance(Xn, NextObs) else NextObs(Xn, np.broadcast_to(np.arange(B), (R, B)))
        out = work.live if nxt.array.dtype == self.dtype else None
        packed, cols, counts = nxt.live(D, out)
        blocks = work.blocks if out is not None else [(packed[r], work.t1[r], work.t2[r], work.tq[r]) for r in range(R)]
        runs = [(blocks[r], weights, min(max(n, 2), B))
                for r, (n, weights) in enumerate(zip(counts.tolist(), self._target_weights())) if n]
        _, b1, _, b2, _, b3 = self.target.views
        k = kernels()
        for (x, h, _, _), (W1, _, _), m in runs:
            np.dot(x[:m], W1, out=h[:m])
        k.bias_relu_rows(work.t1, b1, counts)
        for (_, x, h, _), (_, W2, _), m in runs:
            np.dot(x[:m], W2, out=h[:m])
        k.bias_relu_rows(work.t2, b2, counts)
        for (_, _, x, h), (_, _, W3), m in runs:
            np.dot(x[:m], W3, out=h[:m])
        k.target_max_rows(work.tq, b3, self.dtype.type(self.config.gamma), cols, counts, y)

    def update(self, X: np.ndarray, A: np.ndarray, Rw: np.ndarray, Xn: Any, D: np.ndarray) -> None:
        """One gradient step on the batches X, A, Rw, Xn, D (each (R, B, ...); Xn an array or
        a :class:`NextObs`) for every run.

        The products are those of the readable forward and backward (``_activations``, the
        chain rule through two ReLUs), each one BLAS GEMM per run, written into the reused
        scratch arrays (:class:`_Work`); the elementwise steps between them are
        :mod:`.kernels`' compiled passes, numpy's operations bit for bit."""
        cfg = self.config
        R, B = A.shape
        dt = self.dtype.type
        k = kernels()
        w = self._scratch(R, B)
        X = np.asarray(X, dtype=self.dtype)
        # TD target y = r + gamma * max_a' Q_target(s', a'), only where the step did not
        # terminate (y = r there: torch's r + gamma * max * (1 - d) adds an exact 0).
        y = w.y if Rw.dtype == self.dtype else np.empty_like(Rw)
        np.copyto(y, Rw)
        self._add_target(y, Xn, D, w)
        # forward, keeping the activations; the last layer's bias is added by td_grad to the
        # one Q-value per transition the loss reads
        W1, b1, W2, b2, W3, b3 = self.params.views
        gW1, gb1, gW2, gb2, gW3, gb3 = self.grads.views
        h1, h2, q, dq = w.h1, w.h2, w.q, w.dq
        np.matmul(X, W1, out=h1)
        k.bias_relu(h1, b1)
        np.matmul(h1, W2, out=h2)
        k.bias_relu(h2, b2)
        np.matmul(h2, W3, out=q)
        # dLoss/dQ(s, a): mean over the batch of Huber (smooth L1) or squared error
        delta = dt(cfg.huber_delta)
        k.td_grad(q, b3, A, y, cfg.loss == "huber", -delta, delta, delta, dt(2.0), dt(1.0 / B), dq)
        # backward
        ones = w.ones
        np.matmul(h2.transpose(0, 2, 1), dq, out=gW3)
        np.matmul(ones, dq, out=gb3[:, None])  # sum over the batch, 3x faster than np.sum here
        dh = np.matmul(dq, W3.transpose(0, 2, 1), out=w.dh2)
        k.relu_mask(dh, h2)
        np.matmul(h1.transpose(0, 2, 1), dh, out=gW2)
        np.matmul(ones, dh, out=gb2[:, None])
        dh = np.matmul(dh, W2.transpose(0, 2, 1), out=w.dh1)
        k.relu_mask(dh, h1)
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
            for r in range(self.R):  # each run as alone (one row), whatever its batch
                sq[r] += np.einsum("rp,rp->r", flat[r:r + 1], flat[r:r + 1])[0]
        norm = np.sqrt(sq)
        if np.any(norm > max_norm):  # otherwise torch multiplies by exactly 1.0
            coef = np.minimum(max_norm / (norm + 1e-6), 1.0).astype(self.dtype)
            for view in views:
                view *= coef.reshape((self.R,) + (1,) * (view.ndim - 1))

    def _adam(self) -> None:
        """Adam's step on the whole flat buffer (every run at once): :func:`~rlbam.agents.dql.adam.adam_step`,
        one compiled pass of the operations, each an IEEE operation correctly rounded in the
        dtype, in the order torch.optim.Adam's single-tensor step writes them (without its FMAs);
        the reference learner's :func:`~rlbam.agents.dql.reference.elementwise_adam` does the same
        operations in torch, so the two agree bit for bit on the same gradients. Elementwise and
        correctly rounded, an element's result cannot depend on where its run sits in the flat
        buffer (SIMD body or scalar tail), so a run batched with others gets the bits it gets
        alone (docs/design.md#identical-numbers)."""
        self.t += 1
        adam_step_at(self.params.flat, self.grads.flat, self.m.flat, self.v.flat, self._adam_at.at(self.t),
                     flush=self.t % ADAM_FLUSH_EVERY == 0)

    def sync_target(self, r: int) -> None:
        for mine, theirs in zip(self.target.views, self.params.views):
            mine[r] = theirs[r]



__all__ = ["NumpyLearner"]
