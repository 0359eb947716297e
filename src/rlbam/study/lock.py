"""One writer per study directory, leftovers of a killed writer removed, signals that stop cleanly.

* :func:`study_lock` holds an exclusive ``flock`` on ``DIR/.lock`` while a study writes there.
  A second study on the same directory is refused at once, naming the process that holds it.
  The kernel drops the lock when its process dies, however it dies, so a killed study never
  leaves a stale lock behind (docs/design.md#one-writer-per-study-directory).
* :func:`remove_stale_parts` deletes the ``.*.part`` temp files that a kill in the middle of an
  atomic write leaves; only the lock holder may call it (another writer's temp files are live).
* :func:`signals_interrupt` turns SIGTERM and SIGHUP (and a SIGINT sent to the main process alone) into
  :class:`StudyInterrupted`, so the runner's ``finally`` stops the workers instead of the
  process dying around them.
"""

from __future__ import annotations

import fcntl
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK_FILE = ".lock"
#: Folders of a study directory that atomic writes put temp files in.
PART_DIRS = (".", "runs", "agents", "figures")


class StudyLockedError(RuntimeError):
    """Another process is writing the same study directory."""


class StudyInterrupted(KeyboardInterrupt):
    """The study was told to stop (SIGINT or SIGTERM); what is finished is kept."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


@contextmanager
def study_lock(study_dir: str | Path) -> Iterator[Path]:
    """Hold the study directory's lock; raise :class:`StudyLockedError` if another process does."""
    study_dir = Path(study_dir)
    study_dir.mkdir(parents=True, exist_ok=True)
    path = study_dir / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "another process"
            raise StudyLockedError(
                f"study: {study_dir} is being written by process {holder}; wait for it to finish "
                "(the same command then resumes) or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # closing drops the flock


def remove_stale_parts(study_dir: str | Path) -> list[Path]:
    """Delete the temp files (``.NAME.*.part``) of atomic writes that a kill interrupted."""
    study_dir = Path(study_dir)
    removed = []
    for sub in PART_DIRS:
        folder = study_dir / sub
        if not folder.is_dir():
            continue
        for part in folder.glob(".*.part"):
            try:
                part.unlink()
                removed.append(part)
            except FileNotFoundError:
                pass
    return removed


@contextmanager
def signals_interrupt() -> Iterator[None]:
    """While inside, SIGINT, SIGTERM and SIGHUP (a dropped ssh connection) raise
    :class:`StudyInterrupted` in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return

    def handler(signum: int, frame: object) -> None:
        raise StudyInterrupted(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


__all__ = ["LOCK_FILE", "StudyInterrupted", "StudyLockedError", "remove_stale_parts", "signals_interrupt", "study_lock"]
