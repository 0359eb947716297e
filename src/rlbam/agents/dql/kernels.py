"""The elementwise parts of DQL's numpy update, compiled by numba (docs/design.md#dqls-step-overhead).

Between its BLAS products the update made about thirty small numpy calls per step (bias adds,
ReLU, the TD error's gather, clip and scatter, the ReLU masks of the backward, the target's
max), each a pass over a small array plus a temporary; fused here into a few compiled passes.
Every operation is an elementwise IEEE operation correctly rounded in the array's dtype, as
numpy's, compiled without fast-math (nothing reassociated or contracted into a fused
multiply-add), so each value is numpy's bit for bit (tests/test_dql_kernels.py holds them to
their numpy references). No sum is computed here: the sums of the update stay BLAS GEMMs.

Compiled on first use and cached on disk by numba (:mod:`.adam` says why not at import).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, cast

import numpy as np


class Kernels(NamedTuple):
    bias_relu: Callable[..., None]
    td_grad: Callable[..., None]
    relu_mask: Callable[..., None]
    target_max: Callable[..., None]
    bias_relu_rows: Callable[..., None]
    target_max_rows: Callable[..., None]
    bias_best: Callable[..., None]


def _compile() -> Kernels:
    import numba

    jit = numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)

    @numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False, inline="always")
    def relu_row(h, b, r, i):  # type: ignore[no-untyped-def]
        """Row i of run r: h += b[r], then numpy's ``np.maximum(h, 0)`` rule, ``v if v > 0 or v is
        NaN else 0`` (a -0.0 becomes 0.0, a NaN stays); inlined into both kernels below."""
        for j in range(h.shape[2]):
            v = h[r, i, j] + b[r, j]
            if v > 0 or v != v:
                h[r, i, j] = v
            else:
                h[r, i, j] = 0

    @jit
    def bias_relu(h, b):  # type: ignore[no-untyped-def]
        """h (R, n, H) += b (R, H) per run, then max(h, 0): numpy's ``h += b[:, None]``,
        ``np.maximum(h, 0, out=h)``, whose rule is ``v if v > 0 or v is NaN else 0`` (a -0.0
        becomes 0.0, a NaN stays)."""
        R, n, _ = h.shape
        for r in range(R):
            for i in range(n):
                relu_row(h, b, r, i)

    @jit
    def td_grad(q, b3, A, y, huber, lo, hi, delta, two, scale, dq):  # type: ignore[no-untyped-def]
        """dLoss/dQ (R, B, actions) into dq from the last layer's product q (before its bias):
        Q(s, a) = q[r, i, a] + b3[r, a] (numpy's ``q += b3[:, None]`` on the one element the loss
        reads), diff = Q(s, a) - y; Huber: clipped to [lo, hi] (``np.clip``, a NaN kept), divided
        by ``delta`` unless it is 1; else (squared error) times 2; then times ``scale`` (1 / B).
        Every other entry of dq is 0 (numpy's zeros with the gradients scattered in)."""
        R, B, N = dq.shape
        for r in range(R):
            for i in range(B):
                a = A[r, i]
                d = (q[r, i, a] + b3[r, a]) - y[r, i]
                if huber:
                    if d < lo:
                        d = lo
                    elif d > hi:
                        d = hi
                    if delta != 1:
                        d = d / delta
                else:
                    d = d * two
                d = d * scale
                for k in range(N):
                    dq[r, i, k] = 0
                dq[r, i, a] = d

    @jit
    def relu_mask(dh, h):  # type: ignore[no-untyped-def]
        """dh *= (h > 0), numpy's product with the mask as 1.0 / 0.0: where h is not positive
        dh becomes dh * 0 (a -0.0 for a negative dh, a NaN for an infinite one, as numpy's)."""
        R, n, H = dh.shape
        for r in range(R):
            for i in range(n):
                for j in range(H):
                    if not h[r, i, j] > 0:
                        dh[r, i, j] = dh[r, i, j] * 0  # exact in any precision: the dtype's +-0 or NaN

    @jit
    def target_max(q, b, gamma, cols, n, y):  # type: ignore[no-untyped-def]
        """y[cols[k]] += gamma * max_a (q[0, k, a] + b[a]) for k < n: one run's target pass
        after its last product (numpy's ``q += b3``, ``q.max(axis=1)``, ``*= gamma`` and the
        scatter-add). The max is numpy's over the actions in order, ``m = maximum(m, v)``: v
        unless m > v or m is NaN (so a NaN wins, and of two equal zeros the later one)."""
        N = q.shape[2]
        for k in range(n):
            m = q[0, k, 0] + b[0]
            for a in range(1, N):
                v = q[0, k, a] + b[a]
                if m == m and not m > v:
                    m = v
            y[cols[k]] = y[cols[k]] + m * gamma

    @jit
    def bias_relu_rows(h, b, counts):  # type: ignore[no-untyped-def]
        """:func:`bias_relu` of each run's target block at once: run r's first M rows of h
        (R, B, H), M = min(max(n, 2), B) for its live count n = counts[r] (none when n = 0),
        the rows its own product wrote (the learner's ``_add_target`` says why M). Both share the
        row (``relu_row``, inlined) but keep their own row loops: with the row count a runtime
        argument, bias_relu lost its fixed-shape loop and ran 20 % slower (4.3 against 3.6 us a
        call); inlined, the row costs what the written-out loop did (alternating: 4.2-4.7 us both)."""
        R, B, _ = h.shape
        for r in range(R):
            n = counts[r]
            for i in range(0 if n == 0 else min(max(n, 2), B)):
                relu_row(h, b, r, i)

    @jit
    def target_max_rows(q, b, gamma, cols, counts, y):  # type: ignore[no-untyped-def]
        """:func:`target_max` of every run at once: y[r, cols[r, k]] += gamma * max_a (q[r, k, a]
        + b[r, a]) for k < counts[r]."""
        R = q.shape[0]
        N = q.shape[2]
        for r in range(R):
            for k in range(counts[r]):
                m = q[r, k, 0] + b[r, 0]
                for a in range(1, N):
                    v = q[r, k, a] + b[r, a]
                    if m == m and not m > v:
                        m = v
                c = cols[r, k]
                y[r, c] = y[r, c] + m * gamma

    @jit
    def bias_best(q, b, best, tied):  # type: ignore[no-untyped-def]
        """Acting's last step for R runs on one observation each: q (R, 1, N) += b (R, N) (numpy's
        ``q += b[:, None]``), then per run numpy's ``argmax`` (the first maximum; the first NaN
        wins) into best, and into tied whether ``count_nonzero(q == q[best]) > 1`` (a NaN
        equals nothing)."""
        R, _, N = q.shape
        for r in range(R):
            for a in range(N):
                q[r, 0, a] = q[r, 0, a] + b[r, a]
            k = 0
            m = q[r, 0, 0]
            if m == m:
                for a in range(1, N):
                    v = q[r, 0, a]
                    if not v <= m:
                        m = v
                        k = a
                        if v != v:
                            break
            best[r] = k
            n = 0
            for a in range(N):
                if q[r, 0, a] == m:
                    n += 1
            tied[r] = n > 1

    return Kernels(cast(Callable[..., None], bias_relu), cast(Callable[..., None], td_grad),
                   cast(Callable[..., None], relu_mask), cast(Callable[..., None], target_max),
                   cast(Callable[..., None], bias_relu_rows), cast(Callable[..., None], target_max_rows),
                   cast(Callable[..., None], bias_best))


_KERNELS: list[Kernels] = []


def kernels() -> Kernels:
    """The compiled kernels (compiled, or loaded from numba's cache, on the first call)."""
    if not _KERNELS:
        _KERNELS.append(_compile())
    return _KERNELS[0]


# ------------------------------------------------------------------------------------------
# the readable references (numpy, what the update computed before; the tests compare)
# ------------------------------------------------------------------------------------------
def bias_relu_reference(h: np.ndarray, b: np.ndarray) -> None:
    h += b[:, None]
    np.maximum(h, 0, out=h)


def td_grad_reference(q: np.ndarray, b3: np.ndarray, A: np.ndarray, y: np.ndarray, loss: str, delta: float,
                      B: int) -> np.ndarray:
    q = q + b3[:, None]
    dt = q.dtype.type
    R = q.shape[0]
    ri, bi = np.arange(R)[:, None], np.arange(q.shape[1])[None, :]
    diff = q[ri, bi, A]
    diff -= y
    if loss == "huber":
        g = np.clip(diff, -delta, delta, out=diff)
        if delta != 1.0:
            g /= dt(delta)
    else:
        g = diff
        g *= dt(2.0)
    g *= dt(1.0 / B)
    dq = np.zeros_like(q)
    dq[ri, bi, A] = g
    return dq


def bias_best_reference(q: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, list[int], list[bool]]:
    """What :func:`rlbam.agents.replay.shell.Core.select` computed in numpy: Q (R, N) with the
    bias added, the argmax of each run and whether its maximum is shared."""
    q = q + b[:, None]
    q = q[:, 0]
    best = q.argmax(axis=1)
    tied = np.count_nonzero(q == q[np.arange(q.shape[0]), best][:, None], axis=1) > 1
    return q, best.tolist(), tied.tolist()


def relu_mask_reference(dh: np.ndarray, h: np.ndarray) -> None:
    dh *= h > 0


def target_max_reference(q: np.ndarray, b: np.ndarray, gamma: np.floating, cols: np.ndarray, n: int,
                         y: np.ndarray) -> None:
    q = q + b
    nxt = q[0].max(axis=1)
    nxt *= gamma
    y[cols[:n]] += nxt[:n]


__all__ = ["Kernels", "bias_best_reference", "bias_relu_reference", "kernels", "relu_mask_reference", "target_max_reference",
           "td_grad_reference"]
