"""One env's scene draws at Python-int speed, each the number its generator gives (docs/design.md#tabular-lockstep).

An episode of the tabular lockstep lasts about four steps, and its reset makes two draws from the
env's generator (the trial, ``integers(len(pool))``, and the initial gaze, ``integers(8)``;
a ``random()`` first in a mixed pool). ``Generator.integers`` costs about 7 us as a Python call,
as much as the rest of a row's reset. :class:`BufferedDraws` stands in for the env's generator
(``env.np_random``) while its row is in :class:`~rlbam.envs.batch.GazeBatch`: it reads the PCG64
generator's raw 64-bit outputs in blocks (``bit_generator.random_raw``) and computes the two
draws from them in Python ints by numpy's own algorithms (as :mod:`rlbam.agents.draws` does
for rows of learners):

- ``random()``: ``(next_uint64 >> 11) * 2**-53``;
- ``integers(n)``: 0 without a draw for ``n == 1``, else Lemire's multiply-shift on
  ``next_uint32`` (the low half of a fresh output, the high half kept for the next call), with
  numpy's rejection.

It has no other method, so an env that asks its generator for anything else (perception noise)
fails loudly instead of drawing something else; such envs are not given one.
:meth:`BufferedDraws.release` hands the generator back in the state those draws leave it in.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

BLOCK = 64  # raw outputs read at a time (an episode uses two or three)
_LOW = 0xFFFFFFFF
_DOUBLE = 1.0 / 9007199254740992.0  # 2**-53


def accepts(rng: Any) -> bool:
    """Whether ``rng`` is a numpy Generator on PCG64 (what :class:`BufferedDraws` reproduces)."""
    return isinstance(rng, np.random.Generator) and rng.bit_generator.state.get("bit_generator") == "PCG64"


class BufferedDraws:
    """``random()`` and ``integers(n)`` of the PCG64 generator ``rng``, equal to its own."""

    def __init__(self, rng: np.random.Generator) -> None:
        if not accepts(rng):
            raise TypeError("rng: a PCG64 numpy Generator only")
        self.rng = rng
        self._bitgen = rng.bit_generator
        state = self._bitgen.state
        self._has32, self._half = bool(state["has_uint32"]), int(state["uinteger"])
        self._start: Mapping[str, Any] = state  # the generator's state at the block's start
        self._block: list[int] = self._bitgen.random_raw(BLOCK).tolist()
        self._used = 0

    def _raw(self) -> int:
        if self._used == BLOCK:  # the generator stands right after the block: the next one starts there
            self._start = self._bitgen.state
            self._block = self._bitgen.random_raw(BLOCK).tolist()
            self._used = 0
        value = self._block[self._used]
        self._used += 1
        return value

    def _uint32(self) -> int:
        if self._has32:
            self._has32 = False
            return self._half
        raw = self._raw()
        self._has32, self._half = True, raw >> 32
        return raw & _LOW

    def random(self) -> float:
        """``Generator.random()``."""
        return (self._raw() >> 11) * _DOUBLE

    def integers(self, n: int) -> int:
        """``Generator.integers(n)`` for ``1 <= n <= 2**32 - 1`` (a Python int)."""
        if type(n) is not int:  # a numpy integer would overflow the 64-bit product
            n = int(n)
        if not 1 < n < 4294967296:
            if n == 1:
                return 0  # numpy draws nothing for a single value
            raise ValueError(f"integers: 1 <= n < 2**32 (got {n})")
        if self._has32:  # next_uint32, inline (one call per episode counts)
            self._has32 = False
            m = self._half * n
        else:
            raw = self._raw()
            self._has32, self._half = True, raw >> 32
            m = (raw & _LOW) * n
        leftover = m & _LOW
        if leftover < n:
            threshold = (_LOW - (n - 1)) % n
            while leftover < threshold:
                m = self._uint32() * n
                leftover = m & _LOW
        return m >> 32

    def release(self) -> np.random.Generator:
        """The generator, in the state these draws leave it in (rewound to the block's start,
        advanced by the outputs used, the 32-bit half restored)."""
        self._bitgen.state = self._start
        self._bitgen.random_raw(self._used)
        self._bitgen.state = {**self._bitgen.state, "has_uint32": int(self._has32), "uinteger": self._half}
        return self.rng


__all__ = ["BLOCK", "BufferedDraws", "accepts"]
