"""The one verb every gaze policy shares, so evaluation and the runtime treat them alike."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """Anything that picks a gaze action (0..7) from an observation.

    Learners also expose ``q_values(obs) -> np.ndarray`` (8 values), from which evaluation
    reads softmax confidence and Q-margin (a policy without it has no confidence metrics), and
    ``greedy(q) -> int``, the action ``act`` would choose for those Q-values (ties at random),
    so that one Q evaluation serves both.
    """

    name: str

    def act(self, obs: np.ndarray) -> int: ...


def greedy_random_ties(q: np.ndarray, rng: np.random.Generator) -> int:
    """argmax of ``q`` with ties broken uniformly at random (docs/design.md#tabular-key: never towards index 0).

    The generator is drawn from only when there is a tie. Every learner calls this once per
    decision, so it works on a Python list of the (8) values, about twice as fast as the
    array operations of :func:`greedy_random_ties_reference`; the two give the same action
    and make the same draw (tested).
    """
    values = q.tolist()
    a = int(q.argmax())  # argmax's rule (the first maximum; a NaN wins), as the reference
    best = values[a]
    if values.count(best) > 1:  # a NaN counts once (itself): no tie, as in the reference
        ties = [i for i, v in enumerate(values) if v == best]
        a = ties[int(rng.integers(len(ties)))]
    return a


def greedy_random_ties_reference(q: np.ndarray, rng: np.random.Generator) -> int:
    """The readable form of :func:`greedy_random_ties` (same action, same draws)."""
    a = int(q.argmax())
    best = q[a]
    if np.count_nonzero(q == best) > 1:
        ties = np.flatnonzero(q == best)
        a = int(ties[rng.integers(ties.size)])
    return a
