"""Experience replay: R circular buffers filled in lockstep (DQL and the set network share it).

A sample's gathers (the batch's observations, actions, rewards and terminations, and later the
next observations of the transitions that did not terminate) are numba-compiled copies, one
pass for all runs instead of a numpy fancy index per field (docs/design.md#dqls-step-overhead):
copies move values, so they are numpy's gathers bit for bit (tests/test_dql_kernels.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, Sequence, cast

import numpy as np

from rlbam.world.observation import OBS_DIM


class _Gathers(NamedTuple):
    sample: Callable[..., None]
    live: Callable[..., None]


def _compile() -> _Gathers:
    import numba  # imported on first use (rlbam.agents.dql.adam says why)

    jit = numba.njit(cache=True, nogil=True, boundscheck=False)

    @jit
    def sample(u, size, obs, scal, X, A, Rw, D, idx):  # type: ignore[no-untyped-def]
        """Transition floor(u * size) of each run (numpy's ``(u * size).astype(np.intp)``:
        the float64 product, truncated) into X, A (the stored action, truncated), Rw, D."""
        R, B = u.shape
        dim = obs.shape[2]
        for r in range(R):
            for b in range(B):
                i = int(u[r, b] * size)
                idx[r, b] = i
                for j in range(dim):
                    X[r, b, j] = obs[r, i, j]
                A[r, b] = int(scal[r, i, 0])
                Rw[r, b] = scal[r, i, 1]
                D[r, b] = scal[r, i, 2]

    @jit
    def live(array, idx, D, out, cols, counts):  # type: ignore[no-untyped-def]
        """Per run: the batch positions that did not terminate (D == 0) first, in order, then
        (when fewer than 2 did) the first terminal ones up to 2 rows (``np.argsort(~live,
        kind="stable")`` cut at min(max(n, 2), B)); their next observations packed into out."""
        R, B = D.shape
        for r in range(R):
            n = 0
            for b in range(B):
                if D[r, b] == 0:
                    cols[r, n] = b
                    n += 1
            counts[r] = n
            m = 0 if n == 0 else min(max(n, 2), B)
            k = n
            for b in range(B):
                if k >= m:
                    break
                if D[r, b] != 0:
                    cols[r, k] = b
                    k += 1
            dim = array.shape[2]
            for k in range(m):
                i = idx[r, cols[r, k]]
                for j in range(dim):
                    out[r, k, j] = array[r, i, j]

    return _Gathers(cast(Callable[..., None], sample), cast(Callable[..., None], live))


_GATHERS: list[_Gathers] = []


def _gathers() -> _Gathers:
    if not _GATHERS:
        _GATHERS.append(_compile())
    return _GATHERS[0]


class NextObs:
    """The next observations of a sampled batch, gathered on demand."""

    def __init__(self, array: np.ndarray, idx: np.ndarray) -> None:
        self.array = array  # (R, capacity, D)
        self.idx = idx  # (R, B)

    def take(self, ri: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """next_obs of the batch positions ``cols`` (R, M) -> (R, M, D)."""
        return self.array[ri, self.idx[ri, cols]]

    def all(self) -> np.ndarray:
        R = self.idx.shape[0]
        return self.array[np.arange(R)[:, None], self.idx]

    def live(self, D: np.ndarray, out: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next observations of the transitions that did not terminate (``D == 0``), per run
        packed in order into rows 0..M-1 of a (R, B, dim) array, M = min(max(n, 2), B) for the
        run's live count n (0 when n = 0; one live row is padded with the first terminal one).
        Returns that array, the packed batch positions (R, B; the first M of a run's row are
        used) and n per run: new arrays, or written into ``out``'s (a learner's scratch arrays
        of those shapes, the first of this array's dtype)."""
        R, B = D.shape
        if out is None:
            out = (np.empty((R, B, self.array.shape[2]), dtype=self.array.dtype), np.empty((R, B), dtype=np.intp),
                   np.empty(R, dtype=np.intp))
        _gathers().live(self.array, self.idx, D, *out)
        return out


class Replay:
    """R circular replay buffers of the same capacity, filled in lockstep.

    ``obs[r, i]``, ``next_obs[r, i]`` and ``scal[r, i]`` = (action, reward, terminated) hold
    transition i of run r. A batch gathers obs and scal; next_obs is gathered later, and only
    for the transitions that did not terminate (:class:`NextObs`).
    """

    _FIELDS = ("obs", "next_obs", "scal")

    def __init__(self, capacity: int, R: int, dtype: np.dtype, dim: int = OBS_DIM) -> None:
        self.capacity = capacity
        self.R = R
        # dim: the observation's length (the set learner stores flat token observations)
        self.obs = np.zeros((R, capacity, dim), dtype=dtype)  # lazily paged in by the OS
        self.next_obs = np.zeros((R, capacity, dim), dtype=dtype)
        self.scal = np.zeros((R, capacity, 3), dtype=dtype)
        self.pos = 0
        self.size = 0
        self._rows = np.arange(R)[:, None]
        self._out: tuple[Any, ...] | None = None  # sample's arrays, reused

    @property
    def dtype(self) -> np.dtype:
        return self.obs.dtype

    def add(self, obs: np.ndarray, actions: Any, rewards: Any, next_obs: np.ndarray, dones: Any) -> None:
        i = self.pos
        self.obs[:, i] = obs
        self.next_obs[:, i] = next_obs
        self.scal[:, i, 0] = actions
        self.scal[:, i, 1] = rewards
        self.scal[:, i, 2] = dones
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rngs: Sequence[np.random.Generator], batch: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, NextObs, np.ndarray]:
        """A batch per run, each drawn uniformly with replacement with that run's generator:
        obs (R, B, D), actions (R, B), rewards (R, B), next_obs (a :class:`NextObs`),
        terminated (R, B). The arrays are the buffer's own, overwritten by its next sample
        (the learner's update reads them and keeps none): no fresh arrays every step."""
        out = self._out
        if out is None or out[0].shape[1] != batch:
            R, dt = self.R, self.scal.dtype
            u = np.empty((R, batch))
            out = self._out = (u, np.empty((R, batch, self.obs.shape[2]), dtype=self.obs.dtype),
                               np.empty((R, batch), dtype=np.intp), np.empty((R, batch), dtype=dt),
                               np.empty((R, batch), dtype=dt), np.empty((R, batch), dtype=np.intp),
                               [u[r] for r in range(R)])  # u's rows, each a generator's out= target
        u, X, A, Rw, D, idx, u_rows = out
        for rng, row in zip(rngs, u_rows):
            rng.random(out=row)  # uniform [0, 1): floor(u * size) is uniform on 0..size-1
        _gathers().sample(u, self.size, self.obs, self.scal, X, A, Rw, D, idx)
        return X, A, Rw, NextObs(self.next_obs, idx), D

    def get_state(self, r: int) -> dict[str, Any]:
        n = self.size
        return {"obs": self.obs[r, :n].copy(), "next_obs": self.next_obs[r, :n].copy(),
                "actions": self.scal[r, :n, 0].astype(np.int64), "rewards": self.scal[r, :n, 1].copy(),
                "dones": self.scal[r, :n, 2].copy(), "pos": self.pos}

    def set_state(self, r: int, state: dict[str, Any]) -> None:
        n = len(state["actions"])
        if n > self.capacity:
            raise ValueError(f"replay: {n} transitions do not fit a buffer of {self.capacity}")
        self.obs[r, :n] = state["obs"]
        self.next_obs[r, :n] = state["next_obs"]
        self.scal[r, :n, 0] = state["actions"]
        self.scal[r, :n, 1] = state["rewards"]
        self.scal[r, :n, 2] = state["dones"]
        self.size = n
        self.pos = int(state["pos"])

    def take(self, rows: Sequence[int]) -> Replay:
        rows = list(rows)
        out = Replay.__new__(Replay)
        out.capacity, out.R, out.pos, out.size = self.capacity, len(rows), self.pos, self.size
        for name in self._FIELDS:
            setattr(out, name, getattr(self, name)[rows])  # indexing with a list copies already
        out._rows = np.arange(out.R)[:, None]
        out._out = None
        return out

    def keep(self, rows: Sequence[int]) -> None:
        """Keep only the runs ``rows`` (ascending), in place: each kept run's transitions moved
        down to its new row, the arrays then cut to the first rows (views, no fresh buffers:
        :meth:`take` of the runs that go on copied every run's whole buffer into new memory
        each time a run finished)."""
        rows = list(rows)
        if rows != sorted(set(rows)):
            raise ValueError(f"rows: must ascend without repeats (got {rows})")
        n = self.size
        for name in self._FIELDS:
            array = getattr(self, name)
            for k, r in enumerate(rows):
                if k != r:  # k < r: row k's old run is dropped or already moved down
                    array[k, :n] = array[r, :n]
            setattr(self, name, array[:len(rows)])
        self.R = len(rows)
        self._rows = np.arange(self.R)[:, None]
        self._out = None

    @classmethod
    def concat(cls, buffers: Sequence[Replay]) -> Replay:
        if len({(b.pos, b.size, b.capacity) for b in buffers}) != 1:
            raise ValueError("agents: runs to batch must have collected the same number of transitions")
        out = cls.__new__(cls)
        first = buffers[0]
        out.capacity, out.pos, out.size = first.capacity, first.pos, first.size
        out.R = sum(b.R for b in buffers)
        n = first.size  # only the transitions held are read: the rest stays zeros, paged in lazily
        for name in cls._FIELDS:
            array = getattr(first, name)
            joined = np.zeros((out.R, *array.shape[1:]), dtype=array.dtype)
            joined[:, :n] = np.concatenate([getattr(b, name)[:, :n] for b in buffers], axis=0)
            setattr(out, name, joined)
        out._rows = np.arange(out.R)[:, None]
        out._out = None
        return out



__all__ = ["NextObs", "Replay"]
