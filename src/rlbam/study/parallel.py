"""The report's independent pieces of work in worker processes (docs/design.md#the-reports-time).

Each figure of the report, and each training pool that the completeness statistics rebuild, is
a job of its own: nothing one computes is read by another. :class:`ReportJobs` runs them in a
pool of worker processes *forked* from the report's process, so the workers start at once with
the runs already in memory (no pickling of the records, no second import of matplotlib), while
the report's process computes the statistics. The results are the same as in one process: a
figure is drawn by the same code on the same data, with the same matplotlib and fonts, into
its own PNG (byte for byte the same file).

Where there is no ``fork`` (macOS and Windows start processes by spawning: every worker would
import the package again and receive the runs by pickle) or only one core, or ``jobs=1``, each
job runs in this process when it is submitted, in order.

The only other thread a report's process may have is ``rlbam study``'s status spinner (rich);
the forked workers touch neither the console nor its locks. Each worker ends when its parent
dies (:func:`rlbam.study.orphans.watch_parent`).
"""

from __future__ import annotations

import atexit
import functools
import gc
import importlib
import multiprocessing
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, TypeVar

from rlbam.study.orphans import watch_parent

T = TypeVar("T")


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether the report's workers can be forked here (Linux)."""
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


class ReportJobs:
    """Independent jobs for the report: in ``jobs`` forked workers, or in this process.

    ``jobs``: worker processes (default: every available core; 1: none, each job runs in this
    process when submitted). Use as a context manager; :meth:`submit` returns a
    :class:`~concurrent.futures.Future` either way.
    """

    def __init__(self, jobs: int | None = None) -> None:
        if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
            raise ValueError(f"jobs: must be an integer >= 1, or None for every core (got {jobs!r})")
        self.jobs = available_cores() if jobs is None else jobs
        #: CPU seconds of the finished jobs by kind (``figures``, ``pools``), wherever they ran.
        self.cpu: dict[str, float] = {}
        self._pool: ProcessPoolExecutor | None = None
        if self.jobs > 1 and can_fork():
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=multiprocessing.get_context("fork"),
                                             initializer=watch_parent, initargs=(os.getpid(),))

    @property
    def parallel(self) -> bool:
        return self._pool is not None

    def submit(self, kind: str, fn: Callable[..., T], *args: Any) -> Future[T]:
        """``fn(*args)`` as a job; its CPU seconds are added to :attr:`cpu` [``kind``] when it ends."""
        done: Future[T] = Future()
        if self._pool is None:
            _finish(done, self.cpu, kind, _timed, fn, args)
            return done
        with warnings.catch_warnings():  # Python 3.12 warns on forking beside a thread (the CLI's spinner)
            warnings.simplefilter("ignore", DeprecationWarning)
            job = self._pool.submit(_timed, fn, args)
        job.add_done_callback(lambda j: _finish(done, self.cpu, kind, j.result))
        return done

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> ReportJobs:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def exit_without_collecting() -> None:
    """Let this process end without its last garbage collections: its objects are frozen at exit
    (``gc.freeze``), so the interpreter's final collections have nothing to walk (docs/design.md#the-reports-time).
    A study's worker spent a second there with numba's compiled code loaded, ``rlbam study``'s
    process about as long with the report's modules; the memory goes back to the system at exit
    either way. Files are closed by their ``with`` blocks before then, not by a collection."""
    atexit.unregister(gc.freeze)  # once, however often asked
    atexit.register(gc.freeze)


def import_in_background(module: str) -> threading.Thread:
    """Import ``module`` in a thread (started; join it before forking :class:`ReportJobs`):
    ``rlbam study`` loads the report's modules while its runs run in worker processes. An
    error is left for the import where the module is used to raise."""

    def load() -> None:
        try:
            importlib.import_module(module)
        except Exception:  # noqa: BLE001 - raised again, with its traceback, by the real import
            pass

    thread = threading.Thread(target=load, name=f"import {module}", daemon=True)
    thread.start()
    return thread


def warm_kernels_in_background() -> multiprocessing.process.BaseProcess | None:
    """Compile (cold cache) or load (warm cache) numba's tabular and walk kernels in a forked
    daemon process while the study's workers train their DQL jobs, so that they find the kernels
    in numba's cache when they reach their tabular runs and evaluations instead of each compiling
    them (:func:`rlbam.learning.kernels.warm_in_background`; docs/design.md#compiled-kernels-the-first-run).
    The process ends with this one, as a worker does (docs/design.md#no-orphan-workers). Call it
    before any thread starts (a fork copies no thread but its own). None where this process cannot fork."""
    from rlbam.learning.kernels import warm_in_background
    from rlbam.study.orphans import watch_parent

    return warm_in_background(before=functools.partial(watch_parent, os.getpid())) if can_fork() else None


def _timed(fn: Callable[..., T], args: tuple) -> tuple[T, float]:
    start = time.process_time()
    value = fn(*args)
    return value, time.process_time() - start


def _finish(done: Future, cpu: dict[str, float], kind: str, get: Callable[..., tuple[Any, float]], *args: Any) -> None:
    try:
        value, seconds = get(*args)
    except Exception as exc:  # raised again by done.result(), as from a worker
        done.set_exception(exc)
        return
    cpu[kind] = cpu.get(kind, 0.0) + seconds
    done.set_result(value)


__all__ = ["ReportJobs", "available_cores", "can_fork", "exit_without_collecting", "import_in_background",
           "warm_kernels_in_background"]
