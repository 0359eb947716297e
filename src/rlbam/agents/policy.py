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
    so that one Q evaluation serves both. ``greedy`` is a function of ``q`` alone whenever one
    action has the highest value (it draws at random only on a tie, :func:`has_tie`):
    evaluation replays an episode that met no tie instead of playing it again (docs/design.md#metrics).
    A policy without Q-values may set ``deterministic = True`` when ``act`` is a function of the
    observation alone (no generator, no memory: the rule-based controllers): evaluation then asks
    it once per distinct observation and replays an episode from a first observation it has played.
    """

    @property
    def name(self) -> str: ...  # read-only: a class attribute or an instance's both fit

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
    n = values.count(best)  # a NaN counts once (itself): no tie, as in the reference
    if n > 1:
        if n == len(values):  # all equal (an unseen state of a table): the draw is the action
            a = int(rng.integers(n))
        else:
            ties = [i for i, v in enumerate(values) if v == best]
            a = ties[int(rng.integers(n))]
    return a


def greedy_random_ties_reference(q: np.ndarray, rng: np.random.Generator) -> int:
    """The readable form of :func:`greedy_random_ties` (same action, same draws)."""
    a = int(q.argmax())
    best = q[a]
    if np.count_nonzero(q == best) > 1:
        ties = np.flatnonzero(q == best)
        a = int(ties[rng.integers(ties.size)])
    return a


def has_tie(q: np.ndarray) -> bool:
    """Whether the maximum of ``q`` is shared: exactly when :func:`greedy_random_ties` draws."""
    values = q.tolist()
    return values.count(values[int(q.argmax())]) > 1
