"""R numpy generators drawn from at once, each giving exactly the numbers it gives alone (docs/design.md#tabular-lockstep).

The tabular lockstep makes one draw per row and step (the epsilon draw), and often a second
(a uniform action, or a tie). ``Generator.random()`` and ``Generator.integers(n)`` cost a
microsecond or more each as Python calls, more than the rest of a row's step. :class:`Draws`
reads each generator's raw 64-bit outputs in blocks (``bit_generator.random_raw``) and
computes the two draws from them for many rows with array operations, by numpy's own
algorithms for a PCG64 generator:

- ``random()``: ``(next_uint64 >> 11) * 2**-53``;
- ``integers(n)`` (``n <= 2**32``): Lemire's multiply-shift on ``next_uint32``, which takes the
  low half of a fresh 64-bit output and keeps the high half for the next call (the
  generator's ``has_uint32`` / ``uinteger`` state); a rejected draw (probability below
  n / 2**32) draws again, as numpy does.

:meth:`Draws.sync` hands every generator back in the state those draws leave it in (rewound to
the block's start, advanced by the outputs used, the 32-bit half restored), so a learner's
saved generator state and its later draws are the same as if it had drawn alone (tested).
Only PCG64 generators (``np.random.default_rng``'s and Gymnasium's) are accepted.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

BLOCK = 256  # raw outputs read per generator at a time
_LOW = np.uint64(0xFFFFFFFF)
_SHIFT = np.uint64(32)
_DOUBLE = 1.0 / 9007199254740992.0  # 2**-53


class Draws:
    """Draws of the generators ``rngs`` (one per row), row-subsets at a time."""

    def __init__(self, rngs: Sequence[np.random.Generator]) -> None:
        self.rngs = list(rngs)
        for rng in self.rngs:
            if rng.bit_generator.state.get("bit_generator") != "PCG64":
                raise TypeError(f"rngs: PCG64 generators only (got {rng.bit_generator.state.get('bit_generator')})")
        n = len(self.rngs)
        self._block = np.zeros((n, BLOCK), dtype=np.uint64)
        self._used = np.full(n, BLOCK, dtype=np.int64)  # outputs of the block consumed (a full block: refill)
        self._start: list[Any] = [None] * n  # each generator's state at its block's start
        states = [rng.bit_generator.state for rng in self.rngs]
        self._has32 = np.array([s["has_uint32"] for s in states], dtype=bool)
        self._half = np.array([s["uinteger"] for s in states], dtype=np.uint64)
        for r in range(n):
            self._refill(r)

    def _refill(self, r: int) -> None:
        bitgen = self.rngs[r].bit_generator
        if self._start[r] is not None:
            self._rewind(r)
        self._start[r] = bitgen.state
        self._block[r] = bitgen.random_raw(BLOCK)
        self._used[r] = 0

    def _rewind(self, r: int) -> None:
        """The generator of row ``r`` as the draws so far leave it."""
        bitgen = self.rngs[r].bit_generator
        bitgen.state = self._start[r]
        bitgen.random_raw(int(self._used[r]))  # advance by the outputs used (the rest is discarded)
        bitgen.state = {**bitgen.state, "has_uint32": int(self._has32[r]), "uinteger": int(self._half[r])}

    def _raw(self, rows: np.ndarray) -> np.ndarray:
        """The next raw output of each of ``rows`` (distinct rows)."""
        used = self._used[rows]
        if used.max() >= BLOCK:
            for r in rows[used >= BLOCK].tolist():
                self._refill(r)
            used = self._used[rows]
        self._used[rows] = used + 1
        return self._block[rows, used]

    def random(self, rows: np.ndarray) -> np.ndarray:
        """``rngs[r].random()`` for each of ``rows`` (distinct, any order)."""
        return (self._raw(rows) >> np.uint64(11)).astype(np.float64) * _DOUBLE

    def _uint32(self, rows: np.ndarray) -> np.ndarray:
        kept = self._has32[rows]
        out = self._half[rows]
        fresh = ~kept
        new = rows[fresh]
        if new.size:
            raw = self._raw(new)
            out[fresh] = raw & _LOW
            self._half[new] = raw >> _SHIFT
        self._has32[rows] = fresh  # a fresh output leaves its high half; a kept half is used up
        return out

    def integers(self, rows: np.ndarray, n: np.ndarray | int) -> np.ndarray:
        """``rngs[r].integers(n_r)`` for each of ``rows`` (distinct; 2 <= n <= 2**32: numpy
        returns 0 for n = 1 without a draw, which callers never ask for)."""
        excl = np.asarray(n, dtype=np.uint64)
        m = self._uint32(rows) * excl
        out = m >> _SHIFT
        if not excl.ndim and int(excl) & (int(excl) - 1) == 0:
            return out.astype(np.int64)  # a power of two: the threshold is 0, never a rejection
        if excl.ndim == 0:
            excl = np.full(rows.shape, excl)
        threshold = (_LOW - (excl - np.uint64(1))) % excl  # numpy's (UINT32_MAX - rng) % rng_excl
        again = np.flatnonzero((m & _LOW) < threshold)
        while again.size:  # numpy's rejection: draw again
            m_new = self._uint32(rows[again]) * excl[again]
            out[again] = m_new >> _SHIFT
            again = again[(m_new & _LOW) < threshold[again]]
        return out.astype(np.int64)

    def sync(self, rows: Sequence[int] | None = None) -> None:
        """Hand the generators of ``rows`` (default: all) back in the state the draws leave them in."""
        for r in range(len(self.rngs)) if rows is None else rows:
            self._rewind(r)
            self._start[r] = None
            self._used[r] = BLOCK

    def keep(self, rows: Sequence[int]) -> None:
        """Sync the rows not in ``rows`` and drop them (the kept rows keep their blocks)."""
        keep = list(rows)
        self.sync([r for r in range(len(self.rngs)) if r not in keep])
        self.rngs = [self.rngs[r] for r in keep]
        self._start = [self._start[r] for r in keep]
        self._block, self._used = self._block[keep], self._used[keep]
        self._has32, self._half = self._has32[keep], self._half[keep]


__all__ = ["BLOCK", "Draws"]
