"""One checkpoint format for every learner: ``rlbam-checkpoint/1`` (docs/design.md#checkpoints).

A checkpoint is one ``.npz`` (written by :func:`rlbam.files.npz_file.write`, atomically) holding

* ``meta``: a JSON record ``{"format": "rlbam-checkpoint/1", "learner": NAME, "config": {...},
  "state": {...}}`` -- the learner's method name (the registry's key), its config dataclass as a
  dict, and every part of its state that is not an array (counters, the generator's state);
* one array per array of the state, named by its path in the state: ``params/W1``,
  ``target/W1``, ``adam_m/W1``, ``adam_v/W1``, ``replay/obs``, ``keys``, ``q`` ... Every network
  stores its weights, target weights and Adam moments the same way: ``W`` as [in, out].

A learner gives its state as a nested dict (``state_dict``); :func:`write` splits it into the
arrays and the record, :func:`read` puts it back together. :class:`Checkpointed` is the
``save``/``load`` pair every learner inherits.

Files written before this format (``meta`` with an ``"agent"`` key and no ``"format"``: DQL's
``group/name`` arrays, the tabular ``keys``/``q``, the set network's torch-layout Adam moments)
are read too, so the checkpoints in existing run directories keep loading.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rlbam.files import npz_file

FORMAT = "rlbam-checkpoint/1"
#: The array kinds a checkpoint may hold: numbers, and strings (the tabular keys, decimal).
_KINDS = "biufU"


@dataclass
class Checkpoint:
    """A checkpoint as read: the learner's name, its config (a dict) and its nested state.

    ``legacy`` marks a file written before ``rlbam-checkpoint/1`` (its state is in the old
    learner's own layout; :meth:`Checkpointed.upgrade_legacy` converts it).
    """

    learner: str
    config: dict[str, Any]
    state: dict[str, Any]
    legacy: bool = False


def _split(state: Mapping[str, Any], prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The non-array part of ``state``; its arrays go into ``arrays`` under their paths."""
    record: dict[str, Any] = {}
    for key, value in state.items():
        if not isinstance(key, str) or not key or "/" in key or (not prefix and key == "meta"):
            raise ValueError(f"state: {prefix}{key!r} cannot name an array (a non-empty name without '/')")
        if isinstance(value, np.ndarray):
            arrays[prefix + key] = value
        elif isinstance(value, Mapping):
            sub = _split(value, f"{prefix}{key}/", arrays)
            if sub or not any(k.startswith(f"{prefix}{key}/") for k in arrays):
                record[key] = sub
        else:
            record[key] = value
    return record


def _put(state: dict[str, Any], path: str, value: np.ndarray) -> None:
    *groups, name = path.split("/")
    for group in groups:
        state = state.setdefault(group, {})
        if not isinstance(state, dict):
            raise TypeError(f"{path}: {group} is not a group")
    state[name] = value


def write(path: str | Path, learner: str, config: Any, state: Mapping[str, Any]) -> Path:
    """Write one checkpoint of ``learner`` (its config: a dataclass or a dict) to ``path``."""
    arrays: dict[str, np.ndarray] = {}
    record = _split(state, "", arrays)
    config = asdict(config) if not isinstance(config, Mapping) else dict(config)
    return npz_file.write(path, arrays, {"format": FORMAT, "learner": learner, "config": config, "state": record})


def _legacy(data: Any, meta: dict[str, Any], path: str | Path) -> Checkpoint:
    """A checkpoint written before ``rlbam-checkpoint/1``: ``meta`` held the learner as
    ``"agent"``, its config and its scalars, ``"group/name"`` keys one level deep; arrays were
    ``group/name`` (DQL, set) or bare (the tabular ``keys`` and ``q``)."""
    state: dict[str, Any] = {}
    for key, value in meta.items():
        if key in ("agent", "config"):
            continue
        outer, _, sub = key.partition("/")
        if sub:
            state.setdefault(outer, {})[sub] = value
        else:
            state[key] = value
    for key in data.files:
        if key != "meta":
            with npz_file.part(path, key):
                _put(state, key, npz_file.array(data, key, path, kinds=_KINDS))
    return Checkpoint(str(meta["agent"]), meta.get("config"), state, legacy=True)  # type: ignore[arg-type]


def _record(data: Any, path: str | Path) -> dict[str, Any]:
    meta = npz_file.meta(data, path)
    fmt = meta.get("format")
    if fmt is None and "agent" in meta:
        return meta  # the earlier layout
    if fmt is None:
        raise npz_file.NpzFileError(path, "meta.format", f"missing: not an rlbam checkpoint (expected {FORMAT!r})")
    if fmt != FORMAT:
        from rlbam.agents.policy_file import FORMAT as MLP_FORMAT, SET_FORMAT

        if fmt in (MLP_FORMAT, SET_FORMAT):
            raise npz_file.NpzFileError(path, "meta.format", f"{fmt!r} is an exported policy file, not a training "
                                        "checkpoint: give it to `rlbam run`, `rlbam ros` or `rlbam validate --policy`")
        raise npz_file.NpzFileError(path, "meta.format", f"{fmt!r} is not a checkpoint this rlbam reads (it reads "
                                    f"{FORMAT!r} and the earlier layout); a newer rlbam may have written it")
    for key, kind in (("learner", str), ("config", dict), ("state", dict)):
        if not isinstance(meta.get(key), kind):
            raise npz_file.NpzFileError(path, f"meta.{key}", f"must be a JSON {'string' if kind is str else 'object'} "
                                        f"(got {meta.get(key)!r})")
    return meta


def learner_of(path: str | Path) -> str:
    """The method name of the learner that wrote the checkpoint ``path`` (its record says)."""
    with npz_file.open_npz(path) as data:
        meta = _record(data, path)
    return str(meta["learner"] if "format" in meta else meta["agent"])


def read(path: str | Path, learner: str | None = None) -> Checkpoint:
    """The checkpoint in ``path`` (either layout); with ``learner``, refused unless it is that
    learner's. A damaged file is one :class:`~rlbam.files.npz_file.NpzFileError` naming the part."""
    with npz_file.open_npz(path) as data:
        meta = _record(data, path)
        if "format" not in meta:
            checkpoint = _legacy(data, meta, path)
        else:
            state = meta["state"]
            for key in data.files:
                if key != "meta":
                    with npz_file.part(path, key):
                        _put(state, key, npz_file.array(data, key, path, kinds=_KINDS))
            checkpoint = Checkpoint(meta["learner"], meta["config"], state)
    if learner is not None and checkpoint.learner != learner:
        raise npz_file.NpzFileError(path, "meta.learner", f"the checkpoint is of {checkpoint.learner!r}, not {learner!r}")
    if not isinstance(checkpoint.config, dict):
        raise npz_file.NpzFileError(path, "meta.config", f"must be an object (got {checkpoint.config!r})")
    return checkpoint


class Checkpointed:
    """``save`` and ``load`` in :data:`FORMAT` for a learner with ``name``, ``config_class``,
    ``state_dict()`` and ``load_state_dict(state)`` (whose state names ``agent`` and ``config``)."""

    name: ClassVar[str]
    config_class: ClassVar[type]
    config: Any

    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        raise NotImplementedError

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    def save(self, path: str | Path, include_replay: bool = False) -> Path:
        """Write the learner to ``path`` (npz, exactly that name), atomically (docs/design.md#checkpoints).

        The file restores how the learner acts exactly. With ``include_replay`` it also holds
        the replay buffer of a learner that has one, so that training resumes exactly too
        (a tabular learner's table is all it learns from: it has none).
        """
        state = {k: v for k, v in self.state_dict(include_replay=include_replay).items() if k not in ("agent", "config")}
        return write(path, self.name, self.config, state)

    @classmethod
    def upgrade_legacy(cls, state: dict[str, Any]) -> dict[str, Any]:
        """The state of a pre-``rlbam-checkpoint/1`` file in this learner's current layout."""
        return state

    @classmethod
    def load(cls, path: str | Path, **config: Any) -> Any:
        """The learner saved in ``path``; it continues exactly as the saved one would. ``config``
        overrides fields of the saved config (e.g. DQL's ``backend``)."""
        checkpoint = read(path, cls.name)
        with npz_file.part(path, "meta.config"):
            agent = cls(cls.config_class(**{**checkpoint.config, **config}))  # type: ignore[call-arg]  # a mixin: the learner's __init__ takes its config
        state = cls.upgrade_legacy(checkpoint.state) if checkpoint.legacy else checkpoint.state
        with npz_file.part(path, "state"):
            agent.load_state_dict({"agent": checkpoint.learner, "config": checkpoint.config, **state})
        return agent


__all__ = ["FORMAT", "Checkpoint", "Checkpointed", "learner_of", "read", "write"]
