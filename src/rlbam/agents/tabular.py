"""What the tabular learners (VQL, MOL) share: the state key, the table, ties, rng, checkpoints.

The table maps the discretised state of docs/design.md#tabular-key, ``tabular_key(obs) = scene_key(obs) * 8 + gaze``,
to a row of Q-values (a missing key reads as ``init_q``). Keys are Python ints: the mixed
radix of ``scene_key`` exceeds 64 bits for some scenes, so checkpoints store them as decimal
strings.

Speed: ``scene_key`` walks six slots in Python. The scene is fixed during an episode and
only the gaze one-hot (the last 8 entries of the observation) changes, so the scene part is
keyed by its bytes in a cache and ``scene_key`` runs once per distinct scene; the whole
observation's key is cached too (training keys each observation three times). A key is a
function of the observation's bytes alone, so the caches are the process's, shared by every
agent (a study's worker scores every run on the same test, stress and draw states): an
observation that differs in any bit is another entry, so a cached key is never stale.

Ties between equal Q-values break uniformly at random with the agent's own seeded
generator, never towards the lowest index (docs/design.md#tabular-key): on a fresh table every action is
equally likely, so no target is favoured by its position in ``TARGETS``.
"""

from __future__ import annotations

import copy
from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np

from rlbam.agents.checkpoint import Checkpointed
from rlbam.agents.policy import greedy_random_ties
from rlbam.files.checks import check_int, check_number
from rlbam.world.observation import GAZE_OFFSET, scene_key
from rlbam.world.scene import N_ACTIONS

_SCENE_CACHE_MAX = 200_000  # distinct scenes cached before the cache is cleared (memory bound)

# The process's keys (see the module docstring): float32 bytes of the scene part / of the whole
# observation -> key. Cleared together when the scenes reach _SCENE_CACHE_MAX (memory bound).
_SCENE_KEYS: dict[bytes, int] = {}
_KEYS: dict[bytes, int] = {}  # at most N_ACTIONS per cached scene


def _new_key(obs: np.ndarray, whole: bytes) -> int:
    """The tabular key of float32 ``obs`` (bytes ``whole``), not cached yet; cached now."""
    if len(_KEYS) >= N_ACTIONS * _SCENE_CACHE_MAX:
        _KEYS.clear()
    scene_bytes = obs[:GAZE_OFFSET].tobytes()
    skey = _SCENE_KEYS.get(scene_bytes)
    if skey is None:
        if len(_SCENE_KEYS) >= _SCENE_CACHE_MAX:
            _SCENE_KEYS.clear()
            _KEYS.clear()
        skey = _SCENE_KEYS[scene_bytes] = scene_key(obs)
    key = _KEYS[whole] = skey * N_ACTIONS + int(obs[GAZE_OFFSET:].argmax())  # the method: np.argmax() costs 4x its call overhead here
    return key


def key_cache_size() -> tuple[int, int]:
    """How many scenes and whole observations the process's key cache holds."""
    return len(_SCENE_KEYS), len(_KEYS)


def clear_key_cache() -> None:
    """Forget the process's cached keys (they are never stale; this frees their memory)."""
    _SCENE_KEYS.clear()
    _KEYS.clear()


def validate_common(config: Any) -> None:
    """Check alpha, gamma, init_q and seed of a tabular config (ValueError naming the field)."""
    alpha = check_number("alpha", config.alpha, lo=0.0, hi=1.0, lo_open=True, expected="in (0, 1]")
    gamma = check_number("gamma", config.gamma, lo=0.0, hi=1.0, expected="in [0, 1]")
    init_q = check_number("init_q", config.init_q, finite=True)
    check_int("seed", config.seed, lo=0)
    config.alpha, config.gamma, config.init_q = float(alpha), float(gamma), float(init_q)


class TabularAgent(Checkpointed):
    """Base of the tabular learners. Subclasses set ``name``, ``config_class`` and ``row_shape``
    and implement :meth:`q_values` (the scalar Q used for acting) and :meth:`observe`.
    ``save``/``load`` are :class:`~rlbam.agents.checkpoint.Checkpointed`'s: the arrays ``keys``
    (decimal strings) and ``q`` and the generator's state (docs/design.md#checkpoints).
    """

    name: ClassVar[str] = "tabular"
    config_class: ClassVar[type[Any]]
    row_shape: ClassVar[tuple[int, ...]] = (N_ACTIONS,)

    def __init__(self, config: Any = None) -> None:
        self.config = config if config is not None else self.config_class()
        if not isinstance(self.config, self.config_class):
            raise TypeError(f"config: expected {self.config_class.__name__} (got {type(self.config).__name__})")
        self.rng = np.random.default_rng(self.config.seed)
        self.table: dict[int, np.ndarray] = {}
        # A read-only row for unseen states, so reading never grows the table.
        self._default = np.full(self.row_shape, self.config.init_q, dtype=np.float64)
        self._default.flags.writeable = False

    # -- keys and rows ---------------------------------------------------------------------
    def key(self, obs: np.ndarray) -> int:
        """The tabular key (docs/design.md#tabular-key) of ``obs`` (equal to ``features.tabular_key(obs)``), cached by scene."""
        obs = np.asarray(obs, dtype=np.float32)
        whole = obs.tobytes()  # training keys each observation 3 times (select, observe twice)
        key = _KEYS.get(whole)
        return key if key is not None else _new_key(obs, whole)

    def row(self, key: int) -> np.ndarray:
        """The stored row of ``key`` for reading (the shared init row if unseen)."""
        return self.table.get(key, self._default)

    def row_for_update(self, key: int) -> np.ndarray:
        """The stored row of ``key`` for writing (created at ``init_q`` if unseen)."""
        row = self.table.get(key)
        if row is None:
            row = self.table[key] = np.full(self.row_shape, self.config.init_q, dtype=np.float64)
        return row

    def __len__(self) -> int:
        """States visited (rows stored)."""
        return len(self.table)

    # -- acting ----------------------------------------------------------------------------
    def greedy(self, q: np.ndarray) -> int:
        """argmax of ``q`` with ties broken uniformly at random (never towards index 0)."""
        return greedy_random_ties(q, self.rng)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """The 8 Q-values acting maximises (float64; a copy)."""
        raise NotImplementedError

    def scalar_q(self, key: int) -> np.ndarray:
        """The one Q-value per action that acting maximises at ``key`` (each learner's hook)."""
        raise NotImplementedError

    def act(self, obs: np.ndarray) -> int:
        """The greedy gaze action, ties at random."""
        return self.greedy(self.scalar_q(self.key(obs)))

    def select(self, obs: np.ndarray, epsilon: float) -> int:
        """Epsilon-greedy: a uniform action with probability ``epsilon``, else greedy."""
        if self.rng.random() < epsilon:
            return int(self.rng.integers(N_ACTIONS))
        return self.act(obs)

    def observe(self, obs: np.ndarray, action: int, reward: Any, next_obs: np.ndarray, terminated: bool) -> Any:
        raise NotImplementedError

    def end_episode(self) -> None:
        """Nothing to do at the end of an episode for a tabular learner (kept for the common verbs)."""

    def training_totals(self) -> dict[str, Any]:
        """A tabular learner adds nothing to a run's totals (no gradient steps)."""
        return {}

    # -- checkpoints -----------------------------------------------------------------------
    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        """The agent as plain Python/numpy: config, keys (decimal strings), Q rows, rng state
        (``include_replay`` changes nothing: a tabular learner has no replay buffer)."""
        keys = list(self.table)
        rows = np.stack([self.table[k] for k in keys]) if keys else np.zeros((0, *self.row_shape))
        return {
            "agent": self.name,
            "config": asdict(self.config),
            "keys": np.array([str(k) for k in keys], dtype=np.str_),
            "q": rows.astype(np.float64),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must be this agent's)."""
        if state.get("agent") != self.name:
            raise ValueError(f"agent: the state is of {state.get('agent')!r}, not {self.name!r}")
        config = self.config_class(**state["config"])
        if config != self.config:
            raise ValueError(f"config: the saved agent's config {config!r} differs from {self.config!r}")
        keys = [int(k) for k in np.asarray(state["keys"]).tolist()]
        rows = np.asarray(state["q"], dtype=np.float64)
        if rows.shape != (len(keys), *self.row_shape):
            raise ValueError(f"q: expected shape {(len(keys), *self.row_shape)} (got {rows.shape})")
        self.table = {k: rows[i].copy() for i, k in enumerate(keys)}
        self.rng.bit_generator.state = state["rng"]

    def __deepcopy__(self, memo: dict[int, Any]) -> TabularAgent:
        """A deep copy (what ``evaluate_run`` scores): every attribute deep-copied, the table's
        rows each by ``ndarray.copy`` (deepcopy's bookkeeping per row costs several times the copy)."""
        new = object.__new__(type(self))
        memo[id(self)] = new
        for name, value in self.__dict__.items():
            if name == "table" and type(value) is dict and id(value) not in memo:
                table = memo[id(value)] = {}  # in the memo as deepcopy would put it (shared references stay shared)
                for k, row in value.items():
                    found = memo.get(id(row))
                    table[k] = found if found is not None else memo.setdefault(id(row), row.copy())
                new.__dict__[name] = table
            else:
                new.__dict__[name] = copy.deepcopy(value, memo)
        return new

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config!r}, states={len(self)})"
