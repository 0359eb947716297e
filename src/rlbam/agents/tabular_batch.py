"""R tabular learners (VQL or MOL) in lockstep, their Q-tables in one array (docs/design.md#tabular-lockstep).

Each row is one :class:`~rlbam.agents.tabular.TabularAgent` with its own table, config and
generator. While the batch runs, the rows' tables live in one float64 array (a row of it per
visited state of a learner, plus one read-only ``init_q`` row per learner for unseen states)
and each learner's keys map to their rows of that array. The scene of an episode is fixed, so
:meth:`TabularBatch.begin` looks up the table rows of its 8 gaze states once, and a step reads
and writes the array with fancy indexing over the rows.

Every random draw is the learner's own and comes in the order it comes alone (per row: the
epsilon draw, then the uniform action or the tie of the greedy action, then MOL's tie of the
next action in ``observe``), and every update is the same IEEE operation, so each row ends
bit for bit as the learner trained alone (tested). :meth:`pop` writes the tables back into the
learners, keys in the order they were first updated (as alone).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rlbam.agents.draws import Draws
from rlbam.agents.mol import MOLAgent
from rlbam.agents.tabular import TabularAgent
from rlbam.world.observation import ACT, DIST, EAMLVL, GAZE_OFFSET, OBJECT_OFFSET, ORIENT, SLOT_DIM, ZONE, scene_key
from rlbam.world.scene import ACTIVITIES, MAX_PERSONS, N_ACTIONS

_SCENE_CACHE_MAX = 200_000  # distinct scenes whose key is kept (memory bound)


def scene_keys(obs: np.ndarray) -> list[int]:
    """:func:`~rlbam.world.observation.scene_key` of every row of ``obs`` (N, >= GAZE_OFFSET) at
    once: the per-slot codes as array operations, the mixed radix in Python ints (it may
    exceed 64 bits). Equal to ``scene_key`` row by row (tested)."""
    obs = np.asarray(obs, dtype=np.float32)
    n = len(obs)
    slots = obs[:, :OBJECT_OFFSET].reshape(n, MAX_PERSONS, SLOT_DIM)
    present = slots[:, :, 0] > 0.5
    d = slots[:, :, DIST]
    # rank among the present persons' distinct distances (ties share one): how many distinct
    # present distances lie below
    below = present[:, None, :] & (d[:, None, :] < d[:, :, None])  # [n, i, j]: j present, d_j < d_i
    same_earlier = np.tril(np.ones((MAX_PERSONS, MAX_PERSONS), dtype=bool), -1)
    dup = (present[:, :, None] & present[:, None, :] & (d[:, :, None] == d[:, None, :]) & same_earlier).any(axis=2)
    ranks = (below & ~dup[:, None, :]).sum(axis=2)
    code = 1 + ((((slots[:, :, ACT].argmax(axis=2) * 3 + slots[:, :, ZONE].argmax(axis=2)) * 3
                  + slots[:, :, ORIENT].argmax(axis=2)) * 3 + slots[:, :, EAMLVL].argmax(axis=2)) * MAX_PERSONS + ranks)
    codes = np.where(present, code, 0).tolist()
    obj = np.where(obs[:, OBJECT_OFFSET] < 0.5, 0, np.where(obs[:, OBJECT_OFFSET + 1] > 0, 2, 1)).tolist()
    radix = 1 + len(ACTIVITIES) * 27 * MAX_PERSONS
    out = []
    for row, o in zip(codes, obj):
        key = 0
        for c in row:
            key = key * radix + c
        out.append(key * 3 + o)
    return out


class TabularBatch:
    """Rows of tabular learners of one class (all VQL or all MOL), any configs."""

    def __init__(self, learners: Sequence[TabularAgent]) -> None:
        self.learners = list(learners)
        if not self.learners:
            raise ValueError("learners: at least one")
        kinds = {type(lr) for lr in self.learners}
        if len(kinds) != 1 or not issubclass(next(iter(kinds)), TabularAgent):
            raise ValueError(f"learners: one tabular class for every row (got {sorted(k.__name__ for k in kinds)})")
        self.vector = isinstance(self.learners[0], MOLAgent)
        row_shape = self.learners[0].row_shape
        n = len(self.learners)
        self._q = np.empty((max(1024, 4 * n), *row_shape))
        self._used = 0
        self._index: list[dict[int, int]] = []  # per learner: key -> its row of the array
        self._scenes: list[dict[int, list[int]]] = []  # per learner: scene key -> the rows of its 8 gazes
        self._default = np.empty(n, dtype=np.int64)  # each learner's init_q row
        for r, lr in enumerate(self.learners):
            default = self._default[r] = self._append(np.full(row_shape, lr.config.init_q))
            index: dict[int, int] = {}
            scenes: dict[int, list[int]] = {}
            for key, values in lr.table.items():  # a learner that has trained before continues
                index[key] = self._append(values)
                scenes.setdefault(key // N_ACTIONS, [default] * N_ACTIONS)[key % N_ACTIONS] = index[key]
            self._index.append(index)
            self._scenes.append(scenes)
        self.alpha = np.array([lr.config.alpha for lr in self.learners])
        self.gamma = np.array([lr.config.gamma for lr in self.learners])
        self.weights = (np.stack([lr.weights for lr in self.learners if isinstance(lr, MOLAgent)])
                        if self.vector else None)
        self.draws = Draws([lr.rng for lr in self.learners])  # each learner's own generator, read in blocks
        self._skey = [0] * n  # each row's scene key for its current episode
        self._slots = np.zeros((n, N_ACTIONS), dtype=np.int64)  # table row of (scene, gaze g) per row
        self._scene_keys: dict[bytes, int] = {}
        self._token_keys: dict[int, int] = {}  # scene token (see prime) -> scene key
        self._rows = np.arange(n)

    @property
    def R(self) -> int:
        return len(self.learners)

    def _append(self, values: np.ndarray) -> int:
        if self._used == len(self._q):
            grown = np.empty((2 * len(self._q), *self._q.shape[1:]))
            grown[:self._used] = self._q[:self._used]
            self._q = grown
        self._q[self._used] = values
        self._used += 1
        return self._used - 1

    def prime(self, tokens: Sequence[int], scenes: np.ndarray) -> None:
        """Key many scenes at once (:func:`scene_keys`), each under its ``token`` (a caller's
        handle that :meth:`begin` is given with that scene, e.g. ``id`` of a live trial)."""
        new = [i for i, t in enumerate(tokens) if t not in self._token_keys]
        if new:
            for i, key in zip(new, scene_keys(np.asarray(scenes)[new])):
                self._token_keys[tokens[i]] = key

    def begin(self, row: int, obs: np.ndarray, token: int | None = None) -> None:
        """Row ``row`` starts an episode on the scene of ``obs`` (its gaze one-hot aside;
        ``token``: the scene's handle given to :meth:`prime`, if it was)."""
        skey = self._token_keys.get(token) if token is not None else None
        if skey is None:
            obs = np.asarray(obs, dtype=np.float32)
            scene_bytes = obs[:GAZE_OFFSET].tobytes()
            skey = self._scene_keys.get(scene_bytes)
            if skey is None:
                if len(self._scene_keys) >= _SCENE_CACHE_MAX:
                    self._scene_keys.clear()
                skey = self._scene_keys[scene_bytes] = scene_key(obs)
        self._skey[row] = skey
        rows = self._scenes[row].get(skey)
        self._slots[row] = self._default[row] if rows is None else rows

    def _scalar(self, q: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The Q acting maximises for ``rows``: the table row itself (VQL), or w . Q summed in
        objective order (MOL: elementwise, never a BLAS product, as ``MOLAgent.scalarise``)."""
        if self.weights is None:
            return q
        return (q * self.weights[rows][:, None, :]).sum(axis=2)

    def _greedy(self, q: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """:func:`~rlbam.agents.policy.greedy_random_ties` of each of ``rows``: the first
        maximum, or on a tie of n actions the ``rng.integers(n)``-th of them in index order
        (the row's own generator, drawn only on a tie)."""
        tied = q == q.max(axis=1)[:, None]
        best = tied.argmax(axis=1)  # the first maximum, argmax's (the tables hold no NaN)
        counts = tied.sum(axis=1)
        tie_rows = np.flatnonzero(counts > 1)
        if tie_rows.size:
            picks = self.draws.integers(rows[tie_rows], counts[tie_rows])
            # the picks-th tied action: where the running count of tied actions first exceeds it
            rank = tied[tie_rows].cumsum(axis=1)
            best[tie_rows] = (rank > picks[:, None]).argmax(axis=1)
        return best

    def select(self, gaze: np.ndarray, epsilons: np.ndarray) -> np.ndarray:
        """Epsilon-greedy actions of every row, whose current gaze is ``gaze``."""
        rows = self._rows
        explore = self.draws.random(rows) < epsilons
        actions = np.empty(len(rows), dtype=np.int64)
        if explore.any():
            actions[explore] = self.draws.integers(rows[explore], N_ACTIONS)
        greedy = ~explore
        if greedy.any():
            g_rows = rows[greedy]
            actions[greedy] = self._greedy(self._scalar(self._q[self._slots[g_rows, gaze[g_rows]]], g_rows), g_rows)
        return actions

    def observe(self, gaze: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminated: np.ndarray) -> None:
        """Every row's update for its step from gaze ``gaze`` by ``actions`` (Eq. 1, or MOL's
        vector update with the scalarised greedy next action); truncation bootstraps."""
        rows = self._rows
        slots = self._slots
        here = slots[rows, gaze]
        for r in np.flatnonzero(here == self._default).tolist():  # first update of the state: its row
            skey, g = self._skey[r], int(gaze[r])
            here[r] = slots[r, g] = self._index[r][skey * N_ACTIONS + g] = self._append(self._q[self._default[r]])
            self._scenes[r].setdefault(skey, [int(self._default[r])] * N_ACTIONS)[g] = int(here[r])
        nxt = self._q[slots[rows, actions]]
        go_on = ~np.asarray(terminated, dtype=bool)
        if self.weights is None:
            future = np.where(go_on, self.gamma * nxt.max(axis=1), 0.0)
            target = np.where(go_on, rewards + future, rewards)
            current = self._q[here, actions]
            self._q[here, actions] = current + self.alpha * (target - current)
            return
        r_vec = np.asarray(rewards, dtype=np.float64)
        target = r_vec.copy()
        on = np.flatnonzero(go_on)
        if on.size:
            a_star = self._greedy(self._scalar(nxt[on], on), on)
            target[on] = r_vec[on] + self.gamma[on, None] * nxt[on, a_star]
        current = self._q[here, actions]
        self._q[here, actions] = current + self.alpha[:, None] * (target - current)

    def keep(self, rows: Sequence[int]) -> list[TabularAgent]:
        """Keep ``rows`` (in order); the other rows' learners come out, their tables written back."""
        keep = list(rows)
        gone = [r for r in range(len(self.learners)) if r not in keep]
        self.draws.keep(keep)  # the leaving learners' generators as their draws left them
        out = []
        for r in gone:
            lr = self.learners[r]
            lr.table = {key: self._q[i].copy() for key, i in self._index[r].items()}
            out.append(lr)
        self.learners = [self.learners[r] for r in keep]
        self._index = [self._index[r] for r in keep]
        self._scenes = [self._scenes[r] for r in keep]
        self._default = self._default[keep]
        self.alpha, self.gamma = self.alpha[keep], self.gamma[keep]
        if self.weights is not None:
            self.weights = self.weights[keep]
        self._skey = [self._skey[r] for r in keep]
        self._slots = self._slots[keep]
        self._rows = np.arange(len(keep))
        return out


__all__ = ["TabularBatch"]
