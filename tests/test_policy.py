"""The greedy tie-break every learner uses: the fast form equals the readable one, draws included."""

from __future__ import annotations

import numpy as np
import pytest

from rlbam.agents.policy import greedy_random_ties, greedy_random_ties_reference


def _cases() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    cases = [np.zeros(8), np.full(8, -1.5, dtype=np.float32), np.array([0.0, -0.0, -1.0, 0.0, -0.0, -2.0, -3.0, -4.0]),
             np.array([np.nan, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]), np.array([1.0, np.nan, np.nan, 2.0, 2.0, 0, 0, 0]),
             np.array([-np.inf] * 8), np.array([np.inf, np.inf, 0, 0, 0, 0, 0, 0]), np.array([2.0]), np.array([1.0, 1.0]),
             np.full(10, np.nan), np.zeros(10)]
    for _ in range(400):  # a few distinct values, so that ties of every size occur
        dtype = np.float32 if rng.random() < 0.5 else np.float64
        cases.append(rng.integers(-2, 2, size=8).astype(dtype) * dtype(0.25))
        cases.append(rng.normal(size=8).astype(dtype))
    return cases


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_greedy_gives_the_readable_action_and_draws(seed: int) -> None:
    fast, slow = np.random.default_rng(seed), np.random.default_rng(seed)
    for q in _cases():
        a, b = greedy_random_ties(q, fast), greedy_random_ties_reference(q, slow)
        assert a == b and type(a) is int
        assert fast.bit_generator.state == slow.bit_generator.state  # the same draws, in the same order


def test_ties_break_at_random_and_a_unique_maximum_draws_nothing() -> None:
    rng = np.random.default_rng(3)
    picks = {greedy_random_ties(np.zeros(8), rng) for _ in range(200)}
    assert picks == set(range(8))  # never towards index 0
    state = rng.bit_generator.state
    assert greedy_random_ties(np.array([0, 0, 5.0, 0, 0, 0, 0, 1]), rng) == 2
    assert rng.bit_generator.state == state
