"""The episode runner's compiled walks (docs/design.md#compiled-walks).

:class:`~rlbam.learning.episode_runner.EpisodeRunner` plays a greedy policy's episodes as walks
over a trial's gazes; once every decision a walk can meet is known (its Q-values computed in
Python, by the policy, as before), the walk itself is arithmetic on small tables: the action at
each gaze (or, on a tie, a draw from the policy's generator), each decision's confidences, and
the rewards. :func:`play_walks` plays many episodes on those tables in one compiled call, in the
order the Python walk plays them, and :func:`sum_returns` adds their rewards afterwards (a
reward never changes where a walk goes, so the rewards are asked of the env only for the steps
actually taken, as before).

A tie is drawn here only for a policy whose ``greedy`` is
:func:`~rlbam.agents.policy.greedy_random_ties` on a PCG64 generator it names: the draw is
numpy's ``Generator.integers(n)``, drawn by the tabular kernel's compiled PCG64
(:func:`rlbam.agents.tabular_kernel.integers` on the generator's packed state), the same numbers,
and the generator is handed back in the state those draws leave it in. Any other tie stops the call, and Python plays that episode.

Everything is compiled without fast-math: each float operation is the Python walk's, in its
order (the confidence means are :func:`~rlbam.learning.episode_runner.mean_as_numpy`'s sums).
"""

from __future__ import annotations

import numba
import numpy as np

from rlbam.agents.tabular_kernel import integers
from rlbam.learning.walk_tables import pairwise_mean

DONE, NEED_DECISION, PYTHON_TIE = 0, 1, 3


# mean_as_numpy(values[:n]) for n <= 128, compiled from the one readable function (the walks'
# cache is keyed on this file: after editing walk_tables.pairwise_mean, clear it too)
_mean = numba.njit(cache=True)(pairwise_mean)


@numba.njit(cache=True)
def play_walks(e0: int, ep_row: np.ndarray, ep_gaze: np.ndarray, row_goal: np.ndarray, walk: np.ndarray,
               tied: np.ndarray, action: np.ndarray, n_ties: np.ndarray, ties: np.ndarray, p: np.ndarray,
               margin: np.ndarray, cert: np.ndarray, t_max: int, can_draw: bool, gen: np.ndarray,
               gen0: np.ndarray, st: np.ndarray, out: np.ndarray, stats: np.ndarray,
               step_key: np.ndarray) -> tuple[int, int, int, int]:  # pragma: no cover - compiled
    """Play episodes ``e0, e0 + 1, ...`` (row ``ep_row[e]`` from gaze ``ep_gaze[e]``) until done or
    until one needs Python: (status, episode, row, gaze).

    ``walk[r, g]``: the decision at gaze ``g`` of row ``r`` (-1: not computed yet); a decision
    ``d`` is ``tied[d]``, ``action[d]`` (untied), ``ties[d, :n_ties[d]]`` (tied: the maximising
    actions in order), ``p[d, a]``, ``margin[d]``, ``cert[d]`` (its confidences). ``gen``: the
    tie generator's packed state (:func:`~rlbam.agents.tabular_kernel.pack_generator`; ``gen0``
    scratch of its size); ``st[0]``: steps recorded. A stop leaves both as at the stopped
    episode's start, which is played again from there.
    ``out[e]``: first action, success, steps, step offset, confidence, margin, certainty means;
    ``step_key``: each step's ``(row * n + gaze) * n + action``.
    """
    n = walk.shape[1]
    for e in range(e0, ep_row.shape[0]):
        r, g = ep_row[e], ep_gaze[e]
        goal = row_goal[r]
        gen0[:] = gen
        cursor0 = st[0]
        cursor = cursor0
        first, steps, success = -1, 0, 0
        status = DONE
        while True:
            d = walk[r, g]
            if d < 0:
                status = NEED_DECISION
                break
            if tied[d]:
                if not can_draw:
                    status = PYTHON_TIE
                    break
                a = ties[d, integers(gen, n_ties[d])]
            else:
                a = action[d]
            stats[0, steps] = p[d, a]
            stats[1, steps] = margin[d]
            stats[2, steps] = cert[d]
            step_key[cursor] = (r * n + g) * n + a
            cursor += 1
            if first < 0:
                first = a
            steps += 1
            if a == goal:
                success = 1
                break
            if steps >= t_max:
                break
            g = a
        if status != DONE:
            gen[:] = gen0
            st[0] = cursor0
            return status, e, r, g
        st[0] = cursor
        out[e, 0], out[e, 1], out[e, 2], out[e, 3] = first, success, steps, cursor0
        out[e, 4] = _mean(stats[0], steps)
        out[e, 5] = _mean(stats[1], steps)
        out[e, 6] = _mean(stats[2], steps)
    return DONE, ep_row.shape[0], -1, -1


@numba.njit(cache=True)
def sum_returns(offsets: np.ndarray, steps: np.ndarray, values: np.ndarray, ret: np.ndarray) -> None:  # pragma: no cover
    """Each episode's return: its steps' rewards ``values[offsets[e]:offsets[e] + steps[e]]``
    added one after the other from 0.0, as the Python walk adds them."""
    for e in range(offsets.shape[0]):
        total = 0.0
        for i in range(offsets[e], offsets[e] + steps[e]):
            total += values[i]
        ret[e] = total


__all__ = ["DONE", "NEED_DECISION", "PYTHON_TIE", "play_walks", "sum_returns"]
