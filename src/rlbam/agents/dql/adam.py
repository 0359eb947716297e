"""Adam's step for DQL's numpy learner, and its per-step constants, shared with the torch
reference so that both round them alike (each a number of the learner's dtype).

The step is torch.optim.Adam's (single tensor, no weight decay, no AMSGrad) written as plain
elementwise operations, each correctly rounded, in this order:

    m     += (1 - b1) * (g - m)
    v      = b2 * v ;  v += ((1 - b2) * g) * g
    denom  = sqrt(v) / sqrt(1 - b2^t) + eps
    p     += (-lr / (1 - b1^t)) * (m / denom)

and every :data:`ADAM_FLUSH_EVERY` steps first moments below the smallest normal number are set
to 0 after the step (:func:`numpy_adam_step` says why).

Two implementations of exactly these operations:

* :func:`numpy_adam_step`, the readable reference: twelve whole-buffer numpy passes;
* :func:`adam_step`, the fast path the learner takes: the same operations fused into one pass
  over the buffer, compiled by numba. One pass reads each of ``p``, ``g``, ``m``, ``v`` once
  where the twelve passes stream the 0.9 MB buffers of a 9-run batch through the cache about
  thirty times (measured: 129 us against 450 us a step for 9 runs, and 176-206 us for PyTorch's
  fused kernel; ``benchmarks/train_speed.py``). It is compiled without fast-math, so nothing is
  reassociated or contracted into a fused multiply-add: each operation is rounded as numpy
  rounds it, and the tests hold the two equal bit for bit (tests/test_dql.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import DTypeLike

#: Adam steps between flushes of subnormal first moments.
ADAM_FLUSH_EVERY = 16


@dataclass(frozen=True)
class AdamConstants:
    """The scalars of Adam's step ``t``, each already rounded to the learner's dtype."""

    one_minus_b1: np.floating
    b2: np.floating
    one_minus_b2: np.floating
    bias2_sqrt: np.floating  # sqrt(1 - b2^t)
    eps: np.floating
    step: np.floating  # -lr / (1 - b1^t)


def adam_constants(config: Any, t: int, dtype: DTypeLike) -> AdamConstants:
    """The constants of step ``t`` (1 for the first) for a config with ``adam_betas``,
    ``adam_eps`` and ``learning_rate``, computed in float64 and rounded once to ``dtype``."""
    b1, b2 = config.adam_betas
    dt = cast(Callable[[float], np.floating], np.dtype(dtype).type)  # the dtype's number nearest x (round to nearest)

    return AdamConstants(
        one_minus_b1=dt(1.0 - b1), b2=dt(b2), one_minus_b2=dt(1.0 - b2),
        bias2_sqrt=dt(math.sqrt(1.0 - b2 ** t)), eps=dt(config.adam_eps),
        step=dt(-config.learning_rate / (1.0 - b1 ** t)),
    )


class AdamSchedule:
    """:func:`adam_constants` of every step for one config and dtype, as the kernel takes them:
    the four constants of every step rounded once, and per step only the two bias corrections,
    by :func:`adam_constants`' own expressions (so the same numbers; tested). The learner's step
    then builds no :class:`AdamConstants` (a frozen dataclass costs ~3 us a step to make)."""

    def __init__(self, config: Any, dtype: DTypeLike) -> None:
        c = adam_constants(config, 1, dtype)
        self._b1, self._b2 = config.adam_betas
        self._lr = config.learning_rate
        self._dt = cast(Callable[[float], np.floating], np.dtype(dtype).type)
        self.fixed = (c.one_minus_b1, c.b2, c.one_minus_b2, c.eps)

    def at(self, t: int) -> tuple[np.floating, ...]:
        """The kernel's scalars of step ``t``: (1 - b1, b2, 1 - b2, sqrt(1 - b2^t), eps, -lr / (1 - b1^t))."""
        dt, b1, b2 = self._dt, self._b1, self._b2
        one_minus_b1, b2_, one_minus_b2, eps = self.fixed
        return (one_minus_b1, b2_, one_minus_b2, dt(math.sqrt(1.0 - b2 ** t)), eps, dt(-self._lr / (1.0 - b1 ** t)))


def numpy_adam_step(p: np.ndarray, g: np.ndarray, m: np.ndarray, v: np.ndarray, c: AdamConstants,
                    flush: bool) -> None:
    """One Adam step in place on flat buffers of one dtype: the readable reference of
    :func:`adam_step`, one numpy pass per operation of the module docstring's order."""
    tmp, tmp2 = np.empty_like(p), np.empty_like(p)
    # m += (1 - b1) (g - m)
    np.subtract(g, m, out=tmp)
    tmp *= c.one_minus_b1
    m += tmp
    # v = b2 v + ((1 - b2) g) g
    v *= c.b2
    np.multiply(g, c.one_minus_b2, out=tmp)
    tmp *= g
    v += tmp
    # denom = sqrt(v) / sqrt(1 - b2^t) + eps ; p += (-lr / (1 - b1^t)) (m / denom)
    np.sqrt(v, out=tmp2)
    tmp2 /= c.bias2_sqrt
    tmp2 += c.eps
    np.divide(m, tmp2, out=tmp)
    tmp *= c.step
    p += tmp
    # Where a gradient is exactly 0 (an input feature that is never on, a dead unit) m decays
    # geometrically into the subnormal range, and subnormal arithmetic is ~50x slower on x86
    # (one Adam step took 250 us instead of 50). Flush those to 0 every few steps: the update
    # they would make, lr * m / (sqrt(v) + eps) < 1e-30, is below the resolution of any
    # weight, so the weights do not change by a bit.
    if flush:
        m[np.abs(m) < np.finfo(m.dtype).tiny] = 0


def _fused_kernel() -> Callable[..., None]:
    """The numba-compiled one-pass step (compiled on first use, then cached on disk by numba)."""
    # numba is imported here, not at the top: compiling it costs ~0.3 s of start-up, which only a
    # process that trains DQL should pay (a tabular study worker, the robot runtime never do).
    import numba

    # error_model="numpy": a division by zero gives inf/nan as numpy's does, instead of raising,
    # which would put a branch in the loop and stop it being vectorised. No fastmath: every
    # operation stays a separately rounded IEEE operation.
    @numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
    def kernel(p, g, m, v, one_minus_b1, b2, one_minus_b2, bias2_sqrt, eps, step, tiny, flush):  # type: ignore[no-untyped-def]
        for i in range(p.shape[0]):
            gi = g[i]
            mi = m[i] + one_minus_b1 * (gi - m[i])
            vi = b2 * v[i] + (one_minus_b2 * gi) * gi
            m[i] = mi
            v[i] = vi
            p[i] = p[i] + step * (mi / (np.sqrt(vi) / bias2_sqrt + eps))
            if flush and abs(mi) < tiny:  # the reference's flush, after the step
                m[i] = 0  # a literal, not a float64 variable: mi stays the dtype's

    return cast(Callable[..., None], kernel)


_KERNEL: list[Callable[..., None]] = []
#: the smallest normal number of each dtype, as a number of that dtype (the flush's threshold)
_TINY = {np.dtype(t).char: np.dtype(t).type(np.finfo(t).tiny) for t in (np.float32, np.float64)}


def adam_step(p: np.ndarray, g: np.ndarray, m: np.ndarray, v: np.ndarray, c: AdamConstants, flush: bool) -> None:
    """One Adam step in place on flat, contiguous buffers of one dtype: :func:`numpy_adam_step`'s
    operations in one compiled pass, bit for bit equal to it."""
    adam_step_at(p, g, m, v, (c.one_minus_b1, c.b2, c.one_minus_b2, c.bias2_sqrt, c.eps, c.step), flush)


def adam_step_at(p: np.ndarray, g: np.ndarray, m: np.ndarray, v: np.ndarray, scalars: tuple[np.floating, ...],
                 flush: bool) -> None:
    """:func:`adam_step` with the constants as :meth:`AdamSchedule.at` gives them."""
    if not _KERNEL:
        _KERNEL.append(_fused_kernel())
    _KERNEL[0](p, g, m, v, *scalars, _TINY[p.dtype.char], bool(flush))


__all__ = ["ADAM_FLUSH_EVERY", "AdamConstants", "AdamSchedule", "adam_constants", "adam_step", "adam_step_at",
           "numpy_adam_step"]
