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

import errno
import fcntl
import os
import signal
import stat
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK_FILE = ".lock"
#: Folders of a study directory that atomic writes put temp files in.
PART_DIRS = (".", "runs", "agents", "figures", "cache/pools")


class StudyLockedError(RuntimeError):
    """Another process is writing the same study directory."""


class StudyInterrupted(KeyboardInterrupt):
    """The study was told to stop (SIGINT or SIGTERM); what is finished is kept."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


@contextmanager
def study_lock(study_dir: str | Path, what: str = "study") -> Iterator[Path]:
    """Hold the directory's lock; raise :class:`StudyLockedError` if another process does.

    The lock file is opened without following a symbolic link (``O_NOFOLLOW``) and must be a
    regular file: a ``.lock`` planted as a link to another file would otherwise have that file
    truncated and overwritten with the process id (docs/design.md#outputs-never-destroy-data)."""
    study_dir = Path(study_dir)
    study_dir.mkdir(parents=True, exist_ok=True)
    path = study_dir / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise StudyLockedError(f"{what}: {path} is a symbolic link; rlbam never writes through one "
                                   "(remove it, then run the same command again)") from None
        raise
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise StudyLockedError(f"{what}: {path} is not a regular file; remove it, then run the same command again")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "another process"
            raise StudyLockedError(
                f"{what}: {study_dir} is being written by process {holder}; wait for it to finish "
                "(the same command then resumes) or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # closing drops the flock


def remove_stale_parts(study_dir: str | Path) -> list[Path]:
    """Delete the temp files (``.NAME.*.part``) of atomic writes that a kill interrupted; a
    sub-folder that is a symbolic link is not entered (its target is someone else's)."""
    study_dir = Path(study_dir)
    removed = []
    for sub in PART_DIRS:
        folder = study_dir / sub
        if sub != "." and folder.is_symlink() or not folder.is_dir():
            continue
        for part in folder.glob(".*.part"):
            if part.is_dir() and not part.is_symlink():
                continue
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
