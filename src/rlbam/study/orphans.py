"""A study's worker processes never outlive their driver (docs/design.md#no-orphan-workers).

A driver killed with SIGKILL, or by the SIGHUP of a dropped ssh connection, runs no ``finally``:
its process pool cannot stop the workers, which would finish their jobs and then block forever
writing their results into a pipe nobody reads. :func:`watch_parent` is the pool's worker
initializer; in each worker it

* asks Linux to send SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)`` through ctypes;
  immediate, but Linux only and tied to the thread that spawned the worker), and
* starts a daemon thread that checks every ``HEARTBEAT_S`` seconds that the parent is still the
  process that started it (``os.getppid()``: an orphan is re-parented to init or a subreaper),
  and ends the worker at once when it is not (portable; covers a missed signal).

The worker's unfinished job is dropped: its results were never stored, so the next ``rlbam
study`` on the directory redoes it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

#: How often a worker checks that its parent is alive; an orphan exits within this (plus a little).
HEARTBEAT_S = 1.0
_PR_SET_PDEATHSIG = 1
#: Exit status of a worker that found itself orphaned (EX_SOFTWARE would be a bug; this is not).
ORPHAN_EXIT = 70


def _parent_death_signal() -> bool:
    """Ask the kernel for SIGKILL when the parent dies (Linux); False where there is no prctl."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _exit_when_orphaned(parent: int, period: float) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(ORPHAN_EXIT)  # no cleanup: the job's results have nowhere to go
        time.sleep(period)


def watch_parent(parent: int, period: float = HEARTBEAT_S) -> None:
    """Make this process end when ``parent`` (the pid that started it) dies; see the module."""
    _parent_death_signal()
    if os.getppid() != parent:  # the parent died before the signal was asked for
        os._exit(ORPHAN_EXIT)
    threading.Thread(target=_exit_when_orphaned, args=(parent, period), name="rlbam-parent-watch",
                     daemon=True).start()


__all__ = ["HEARTBEAT_S", "ORPHAN_EXIT", "watch_parent"]
