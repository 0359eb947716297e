"""The tables the episode runner's compiled walks read (docs/design.md#compiled-walks), kept apart
from the kernels (:mod:`rlbam.learning.walk_kernel`) so that reading them imports no numba; and
:func:`mean_as_numpy`, the means of a walk's confidences and of the summaries (the kernel's own
mean adds in its order)."""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np

def tie_generator(policy: Any) -> np.random.Generator | None:
    """The PCG64 generator ``policy``'s greedy draws its ties from with
    :func:`~rlbam.agents.policy.greedy_random_ties` (a tabular learner's), else None: compiled
    walks draw such ties themselves, the same numbers."""
    from rlbam.agents.tabular import TabularAgent

    if getattr(type(policy), "greedy", None) is not TabularAgent.greedy:
        return None
    rng = getattr(policy, "rng", None)
    pcg64 = isinstance(rng, np.random.Generator) and rng.bit_generator.state.get("bit_generator") == "PCG64"
    return rng if pcg64 else None


#: The envs whose rewards outlive one evaluation (evaluation's own envs, which nobody changes).
_KEPT: weakref.WeakKeyDictionary[Any, dict[int, tuple[Any, np.ndarray]]] = weakref.WeakKeyDictionary()


def keep_rewards(env: Any) -> Any:
    """Keep ``env``'s rewards (a function of the trial, the gaze and the action) for every run of
    compiled walks on it, whatever its cache; for an env that never changes (evaluation's own)."""
    _KEPT.setdefault(env, {})
    return env


def kept_rewards(env: Any) -> dict[int, tuple[Any, np.ndarray]] | None:
    """The rewards kept for ``env`` (:func:`keep_rewards`), or None."""
    return _KEPT.get(env)


class DecisionArrays:
    """The decisions :func:`~rlbam.learning.walk_kernel.play_walks` reads, by index: each added
    decision's row is written, with every action's confidences, at the next :meth:`commit` (all
    the new ones at once)."""

    def __init__(self, n: int) -> None:
        self.n, self.size = n, 0
        self._new: list[tuple[bool, int, tuple[int, ...], np.ndarray]] = []
        self._alloc(256)

    def _alloc(self, capacity: int) -> None:
        old = self.__dict__.copy()
        n = self.n
        self.tied = np.zeros(capacity, dtype=np.bool_)
        self.action = np.zeros(capacity, dtype=np.int64)
        self.n_ties = np.zeros(capacity, dtype=np.int64)
        self.ties = np.zeros((capacity, n), dtype=np.int64)
        self.p = np.zeros((capacity, n), dtype=np.float64)
        self.margin = np.zeros(capacity, dtype=np.float64)
        self.cert = np.zeros(capacity, dtype=np.float64)
        if "tied" in old:
            for name in ("tied", "action", "n_ties", "ties", "p", "margin", "cert"):
                getattr(self, name)[:self.size] = old[name][:self.size]

    def add(self, tied: bool, action: int, ties: tuple[int, ...], q: np.ndarray) -> int:
        """The index of a new decision of Q-values ``q``: ``action`` (untied) or ``ties`` (tied)."""
        self._new.append((tied, action, ties, q))
        return self.size + len(self._new) - 1

    def commit(self) -> None:
        """Write the decisions added since the last commit."""
        from rlbam.agents.confidence import decision_confidences, decision_confidences_of_rows

        new, k = self._new, self.size
        if not new:
            return
        m = len(new)
        capacity = self.tied.shape[0]
        if k + m > capacity:
            while capacity < k + m:
                capacity *= 2
            self._alloc(capacity)
        tied, action, ties, q = zip(*new)
        if m < 8:  # a few: numpy's per-call cost would outweigh the batch (the same bits either way)
            p, margin, cert = map(list, zip(*(decision_confidences(row) for row in q)))
        else:
            p, margin, cert = decision_confidences_of_rows(np.array(q))
        end = k + m
        self.tied[k:end], self.action[k:end] = tied, action
        self.n_ties[k:end] = [len(t) for t in ties]
        for i, t in enumerate(ties):
            if t:
                self.ties[k + i, :len(t)] = t
        self.p[k:end], self.margin[k:end], self.cert[k:end] = p, margin, cert
        self.size = end
        new.clear()


def pairwise_mean(values: Any, n: int) -> float:
    """The mean of ``values[:n]`` (n <= 128) in numpy's pairwise sum's order of additions: a
    list of floats here, a float64 array in the compiled walks (:mod:`rlbam.learning.walk_kernel`
    compiles this very function), the same IEEE operations either way.

    numpy's pairwise sum adds fewer than 8 values one after the other; up to 128 it keeps 8
    running sums (values ``j``, ``j + 8``, ...), adds them as ((0+1)+(2+3))+((4+5)+(6+7)),
    then the tail one after the other; the reduction starts from 0.0, and the mean divides by
    the count."""
    if n < 8:
        total = 0.0
        for i in range(n):
            total += values[i]
        return total / n
    r0, r1, r2, r3 = values[0], values[1], values[2], values[3]
    r4, r5, r6, r7 = values[4], values[5], values[6], values[7]
    end = n - n % 8
    for i in range(8, end, 8):
        r0 += values[i]
        r1 += values[i + 1]
        r2 += values[i + 2]
        r3 += values[i + 3]
        r4 += values[i + 4]
        r5 += values[i + 5]
        r6 += values[i + 6]
        r7 += values[i + 7]
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(end, n):
        res += values[i]
    return (0.0 + res) / n


def mean_as_numpy(values: Sequence[float]) -> float:
    """``float(np.mean(values))``, to the last bit, without building an array (an episode has
    at most ``t_max`` decisions): :func:`pairwise_mean` up to 128 values, numpy itself beyond.
    Tested equal, ``-0.0`` and NaN included."""
    n = len(values)
    return float(np.mean(values)) if n > 128 else pairwise_mean(values, n)


__all__ = ["DecisionArrays", "keep_rewards", "kept_rewards", "mean_as_numpy", "pairwise_mean", "tie_generator"]
