"""Warm numba's on-disk cache of the compiled kernels before they are needed (docs/design.md#compiled-kernels-the-first-run).

Right after an install numba's cache is cold: the first tabular run compiles its kernel
(:func:`rlbam.agents.tabular_kernel.train_run`, ~3 s of CPU) and the first evaluation its walks
(:mod:`rlbam.learning.walk_kernel`, ~0.5 s), in every process that meets them while the cache
is still empty. :func:`warm` calls each kernel once on tiny inputs of exactly the types its real
caller passes (:mod:`rlbam.learning.tabular_fast`, :mod:`rlbam.learning.episode_runner`), so
the one specialisation training uses is compiled and written to the cache (or, when the cache is
already warm, loaded: a few hundredths of a second). :func:`warm_in_background` does it in a
forked process, so that a study's workers, busy with their first jobs meanwhile, load the
kernels from the cache instead of each compiling them.

The DQL kernels (:mod:`rlbam.agents.dql.kernels`, :mod:`rlbam.agents.dql.adam`) are not warmed
here: their dtype follows the run's config, so which specialisation a study needs is the
study's to say.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

#: The kernels :func:`warm` knows, by name.
KERNELS = ("tabular", "walks")


def _warm_tabular() -> None:
    from rlbam.agents import tabular_kernel as kernel

    # one run of one episode on one trial of one scene: the types of tabular_fast.train_compiled's call
    rng = np.random.default_rng(0)
    agent_gen, env_gen = kernel.pack_generator(rng), kernel.pack_generator(rng)
    goal = np.zeros(1, dtype=np.int64)
    table = np.zeros((1, 8))
    q = np.zeros((9, 8, 6))
    slots = np.zeros((1, 8), dtype=np.int64)
    order = np.full(9, -1, dtype=np.int64)
    xf, pf = np.array([0.0, 1.0]), np.array([0.05, 0.9])
    xi, pi = np.array([3, 0, 0, 0, 0], dtype=np.int64), np.array([2, 0, 1, 0], dtype=np.int64)
    lengths, tau_table = np.zeros(1, dtype=np.int64), np.full(9, 3, dtype=np.int64)
    ints = [np.zeros(1, dtype=np.int64) for _ in range(4)]
    floats = [np.zeros(1) for _ in range(2)]
    out = np.array([0, 0, 0, 1, 0], dtype=np.int64)
    kernel.train_run(
        agent_gen, env_gen, 1, 8, 0, 0,
        goal, table, table, table, table, table, np.zeros(1, dtype=np.int64), 1, 0,
        0.5, 8, 1.0, 0.0, 1.0, 1.0, True,
        q, slots, order, 0.1, 0.9, np.ones(6),
        xf, xi, pf, pi, lengths, tau_table,
        floats[0], ints[0], ints[1], ints[2], np.zeros(1, dtype=bool), ints[3], floats[1], out)


def _warm_walks() -> None:
    from rlbam.learning import walk_kernel

    # one episode, one step to its goal: the types of EpisodeRunner's calls
    n = 8
    walk = np.full((1, n), -1, dtype=np.int64)
    walk[0, 1] = 0
    ints = [np.zeros(1, dtype=np.int64) for _ in range(4)]
    ep_gaze = np.ones(1, dtype=np.int64)
    gen = np.zeros(6, dtype=np.uint64)
    walk_kernel.play_walks(
        0, ints[0], ep_gaze, ints[1], walk, np.zeros(1, dtype=bool), ints[2], ints[3],
        np.zeros((1, n), dtype=np.int64), np.zeros((1, n)), np.zeros(1), np.zeros(1), 5, True,
        gen, np.zeros_like(gen), np.zeros(1, dtype=np.int64), np.zeros((1, 7)), np.zeros((3, 5)), np.zeros(5, dtype=np.int64))
    walk_kernel.sum_returns(np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64), np.ones(1), np.zeros(1))


_WARMERS = {"tabular": _warm_tabular, "walks": _warm_walks}


def warm(names: Iterable[str] | None = None) -> None:
    """Compile (cold cache) or load (warm cache) the kernels ``names`` (default: all of
    :data:`KERNELS`) in this process, writing numba's cache as a side effect (and, having
    warmed every kernel, :func:`is_warm`'s mark)."""
    chosen = KERNELS if names is None else tuple(names)
    unknown = sorted(set(chosen) - set(KERNELS))
    if unknown:
        raise ValueError(f"warm: unknown kernels {unknown} (known: {list(KERNELS)})")
    for name in chosen:
        _WARMERS[name]()
    if set(chosen) == set(KERNELS):
        path, text = _mark()
        try:
            path.write_text(text)
        except OSError:  # numba's cache is elsewhere (an unwritable install): no mark, warmed every time
            pass


#: The kernels' source files (beside this module's package), whose numba caches warm() writes
#: (``__pycache__/STEM.*.nbi`` index files beside each).
SOURCES = (Path("..") / "agents" / "tabular_kernel.py", Path("walk_kernel.py"), Path("walk_tables.py"))  # walk_tables: pairwise_mean is compiled into the walks


def _mark() -> tuple[Path, str]:
    """Where the mark of a warm cache is kept (beside the walks' cache) and what it must say: the
    kernels' sources and numba's index files of them (names, sizes, modification times), numba's
    and Python's versions, the machine and ``NUMBA_CACHE_DIR``. Any of them changed (a kernel
    edited, its cache deleted or rewritten, another numba), the mark is stale."""
    import json
    import os
    import platform
    import sys
    from importlib.metadata import version

    here = Path(__file__).resolve().parent
    files: list[Path] = []
    for name in SOURCES:
        source = (here / name).resolve()
        files += [source, *sorted((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi"))]
    facts = [[str(f), f.stat().st_size, f.stat().st_mtime_ns] for f in files if f.is_file()]
    text = json.dumps({"files": facts, "numba": version("numba"), "python": sys.version, "machine": platform.machine(),
                       "cache_dir": os.environ.get("NUMBA_CACHE_DIR")}, sort_keys=True)
    return here / "__pycache__" / "rlbam-kernels-warm.json", text


def is_warm() -> bool:
    """Whether numba's cache held every kernel when :func:`warm` last warmed them all, and nothing
    it depends on has changed since (:func:`_mark`; without numba's import, which costs more
    than loading the kernels). Only a warm-up is skipped on it: a stale cache compiles where a
    kernel is first called, as it does without a warm-up."""
    path, text = _mark()
    try:
        return path.read_text() == text
    except OSError:
        return False


def _warm_after(before: Callable[[], None] | None, names: tuple[str, ...]) -> None:
    if before is not None:
        before()
    warm(names)


def warm_in_background(names: Iterable[str] | None = None,
                       before: Callable[[], None] | None = None) -> multiprocessing.process.BaseProcess | None:
    """:func:`warm` in a forked daemon process (started, not joined; the caller may ``join`` it);
    None where processes cannot be forked (spawning one would cost as much as it saves).
    ``before``: called first in that process (``rlbam study`` makes it end with its driver)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    chosen = KERNELS if names is None else tuple(names)
    unknown = sorted(set(chosen) - set(KERNELS))
    if unknown:
        raise ValueError(f"warm_in_background: unknown kernels {unknown} (known: {list(KERNELS)})")
    if set(chosen) == set(KERNELS) and is_warm():  # nothing to compile: numba's import would be the whole cost
        return None
    process = multiprocessing.get_context("fork").Process(target=_warm_after, args=(before, chosen), name="rlbam-warm",
                                                          daemon=True)
    process.start()
    return process


__all__ = ["KERNELS", "SOURCES", "is_warm", "warm", "warm_in_background"]
