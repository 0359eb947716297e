"""Simulator scene pools kept on disk, keyed by what they are made of (docs/design.md#scene-pool-cache).

A study's runs share their training pools (2,000 simulator frames per pool seed) and their
generalisation pools (the held-out frames per run seed). Each worker process keeps the pools it
built (``rlbam.envs.gaze``'s in-process cache), but every process of a study builds them again:
the DQL jobs of two workers and the VQL and MOL jobs each need every seed's pool. With a cache
folder (:func:`use`; a study puts it in ``STUDY/cache/pools``), the first process to build a pool
writes it as an ``.npz`` and the others read it: the trials' arrays and their scenes' numbers,
which give back equal trials, float for float.

The file's name and its ``meta`` record hold a hash of the pool's key: the pool kind, seed,
frames, saliency profile, scene pool and hard-rule shares, and the code that makes pools (the
sources of :mod:`rlbam.world` and :mod:`rlbam.envs.gaze`, numpy's and Python's versions). A file
whose key, arrays or digest do not match is never trusted: the pool is built and the file
rewritten (atomically, :func:`rlbam.files.npz_file.write`). Two processes building the same
pool at once both write the same bytes; the rename keeps one.
"""

from __future__ import annotations

import functools
import hashlib
import json
import platform
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.files import npz_file
from rlbam.world.scene import ACTIVITIES, Person, Scene, SceneObject, targets

Trial = Any  # rlbam.envs.gaze.Trial (which imports this module: given to it, not imported)

#: The format of a cached pool; bump it when the arrays below change.
FORMAT = 1
_FOLDER: list[Path | None] = [None]  # this process's cache folder (None: pools are not kept on disk)
_INT = ("n_persons", "slot", "activity", "has_object", "gaze", "max_persons", "goal")
_FLOAT = ("x", "y", "theta", "eam", "object_xy", "t", "ea", "azimuth", "proxemics", "social", "base_obs")


def use(folder: str | Path | None) -> None:
    """Keep this process's simulator pools in ``folder`` (created when missing; ``None``: none)."""
    _FOLDER[0] = None if folder is None else Path(folder)


def folder() -> Path | None:
    """The cache folder in use in this process, if any."""
    return _FOLDER[0]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of what makes a pool: the sources and data of :mod:`rlbam.world`, :mod:`rlbam.envs.gaze`
    (the trial), rlbam's, numpy's and Python's versions and the machine (a changed file makes
    every cached pool stale)."""
    import rlbam
    import rlbam.world as world

    digest = hashlib.sha256(json.dumps([rlbam.__version__, np.__version__, platform.python_version(),
                                        platform.machine(), FORMAT]).encode())
    root = Path(world.__file__).parent
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".py", ".json"))
    for path in [*files, Path(__file__).with_name("gaze.py")]:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def pool_key(source: str, frames: int, seed: int, profile: dict[str, Any], scene_pool: str,
             hard: Sequence[tuple[str, float]]) -> dict[str, Any]:
    """What a pool is a function of (a held-out pool is ``sample_frames``', whatever the scene pool)."""
    key: dict[str, Any] = {"format": FORMAT, "source": source, "frames": int(frames), "seed": int(seed),
                           "profile": profile, "code": code_version()}
    if source != "heldout":
        key.update(scene_pool=scene_pool, hard=[[rule, float(share)] for rule, share in hard])
    return key


def cached(key: dict[str, Any], build: Callable[[], tuple[Trial, ...]], trial: Callable[..., Trial]) -> tuple[Trial, ...]:
    """The pool of ``key``: read from the cache folder when a file there matches it (its trials
    made by ``trial``, the Trial class), else ``build()`` (then written there). Without a cache
    folder, ``build()``."""
    where = _FOLDER[0]
    if where is None:
        return build()
    text = json.dumps(key, sort_keys=True)
    name = hashlib.sha256(text.encode()).hexdigest()[:24]
    path = where / f"{key['source']}-{key['seed']}-{name}.npz"
    found = load(path, text, trial)
    if found is not None:
        return found
    trials = build()
    arrays = _arrays(trials)
    if arrays is not None:
        try:
            npz_file.write(path, arrays, {"key": text, "digest": _digest(arrays), "source": _source(trials)})
        except OSError:  # a read-only or full disk: the pool is still good, just not kept
            pass
    return trials


def load(path: Path, key_text: str, trial: Callable[..., Trial]) -> tuple[Trial, ...] | None:
    """The trials stored at ``path`` if the file is whole and made for ``key_text``; else None."""
    if not path.is_file():
        return None
    try:
        with npz_file.open_npz(path) as data:
            meta = npz_file.meta(data, path)
            if meta.get("key") != key_text:
                return None
            arrays = {name: npz_file.array(data, name, path, finite=False) for name in (*_INT, *_FLOAT)}
        if meta.get("digest") != _digest(arrays):
            return None
        return _trials(arrays, str(meta["source"]), trial)
    except (npz_file.NpzFileError, ValueError, TypeError, KeyError, IndexError):
        return None  # damaged: rebuilt by the caller


def _source(trials: Sequence[Trial]) -> str:
    return trials[0].source if trials else "sim"


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _arrays(trials: Sequence[Trial]) -> dict[str, np.ndarray] | None:
    """The pool as arrays, or None when it cannot be stored so (mixed sources or action counts)."""
    if not trials or len({t.source for t in trials}) != 1 or len({len(t.ea) for t in trials}) != 1:
        return None
    persons = [p for t in trials for p in t.scene.persons]
    scenes = [t.scene for t in trials]
    return {
        "n_persons": np.array([len(s.persons) for s in scenes], dtype=np.int64),
        "slot": np.array([p.slot for p in persons], dtype=np.int64),
        "activity": np.array([ACTIVITIES.index(p.activity) for p in persons], dtype=np.int64),
        "x": np.array([p.x for p in persons], dtype=np.float64),
        "y": np.array([p.y for p in persons], dtype=np.float64),
        "theta": np.array([p.theta_deg for p in persons], dtype=np.float64),
        "eam": np.array([p.eam for p in persons], dtype=np.float64),
        "has_object": np.array([s.object is not None for s in scenes], dtype=np.int64),
        "object_xy": np.array([(s.object.x, s.object.y) if s.object is not None else (0.0, 0.0) for s in scenes],
                              dtype=np.float64).reshape(len(scenes), 2),
        "gaze": np.array([s.targets.index(s.gaze) for s in scenes], dtype=np.int64),
        "t": np.array([s.t for s in scenes], dtype=np.float64),
        "max_persons": np.array([s.max_persons for s in scenes], dtype=np.int64),
        "goal": np.array([t.goal for t in trials], dtype=np.int64),
        "ea": np.stack([t.ea for t in trials]),
        "azimuth": np.stack([t.azimuth for t in trials]),
        "proxemics": np.stack([t.proxemics for t in trials]),
        "social": np.stack([t.social for t in trials]),
        "base_obs": np.stack([t.base_obs for t in trials]),
    }


def _trials(a: dict[str, np.ndarray], source: str, trial: Callable[..., Trial]) -> tuple[Trial, ...]:
    """The trials of :func:`_arrays`' arrays (ValueError, IndexError or SceneError when they disagree)."""
    n = len(a["n_persons"])
    if a["object_xy"].shape != (n, 2) or any(len(a[k]) != n for k in ("has_object", "gaze", "t", "max_persons",
                                                                       "goal", "ea", "base_obs")):
        raise ValueError("cached pool: arrays of different lengths")
    counts = a["n_persons"].tolist()
    if sum(counts) != len(a["slot"]) or min(counts, default=0) < 0:
        raise ValueError("cached pool: person counts do not add up")
    slot, act = a["slot"].tolist(), a["activity"].tolist()
    x, y, theta, eam = (a[k].tolist() for k in ("x", "y", "theta", "eam"))
    obj, has_obj = a["object_xy"].tolist(), a["has_object"].tolist()
    gaze, t, cap, goal = a["gaze"].tolist(), a["t"].tolist(), a["max_persons"].tolist(), a["goal"].tolist()
    out, i = [], 0
    for k in range(n):
        persons = tuple(Person(slot=slot[j], x=x[j], y=y[j], activity=ACTIVITIES[act[j]], theta_deg=theta[j], eam=eam[j])
                        for j in range(i, i + counts[k]))
        i += counts[k]
        scene = Scene(persons=persons, object=SceneObject(*obj[k]) if has_obj[k] else None,
                      gaze=targets(cap[k])[gaze[k]], t=t[k], max_persons=cap[k])
        out.append(trial(scene=scene, goal=goal[k], ea=a["ea"][k].copy(), azimuth=a["azimuth"][k].copy(),
                         proxemics=a["proxemics"][k].copy(), social=a["social"][k].copy(),
                         base_obs=a["base_obs"][k].copy(), source=source))
    return tuple(out)


__all__ = ["FORMAT", "cached", "code_version", "folder", "load", "pool_key", "use"]
