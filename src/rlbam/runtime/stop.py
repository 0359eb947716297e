"""How a run stops on a signal: cleanly, between two whole lines (docs/design.md#how-a-run-stops).

``rlbam run`` is stopped by Ctrl-C (SIGINT), by a supervisor (SIGTERM) or by a closed terminal
or ssh connection (SIGHUP). Each one, inside :func:`stop_on_signals`, raises
:class:`RunStopped` (a ``KeyboardInterrupt``) in the main thread, so the loop ends and the run
writes its stats. Two rules keep the outputs whole:

* a signal that arrives while a line is being written (:func:`whole_line`) is held until the
  line is out, so no log or decision line is ever cut in half;
* only the first signal stops the run; later ones are ignored while the stats are written.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: The signals a run stops on.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class RunStopped(KeyboardInterrupt):
    """The run was told to stop by ``signum``."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


class _State:
    active = False
    writing = 0
    pending: int | None = None
    stopped: int | None = None


_state = _State()


@contextmanager
def whole_line() -> Iterator[None]:
    """Around one line's write: a stop signal that arrives inside is raised after it."""
    _state.writing += 1
    try:
        yield
    finally:
        _state.writing -= 1
        if not _state.writing and _state.pending is not None:
            signum, _state.pending = _state.pending, None
            raise RunStopped(signum)


def _handler(signum: int, frame: object) -> None:
    if _state.stopped is not None:
        return  # already stopping: the stats are being written
    _state.stopped = signum
    if _state.writing:
        _state.pending = signum
    else:
        raise RunStopped(signum)


@contextmanager
def stop_on_signals(enabled: bool = True) -> Iterator[_State]:
    """While inside (main thread only), SIGINT, SIGTERM and SIGHUP raise :class:`RunStopped`
    once; ``stopped`` of the yielded state names the signal afterwards."""
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield _State()
        return
    _state.writing, _state.pending, _state.stopped, _state.active = 0, None, None, True
    old = {s: signal.signal(s, _handler) for s in STOP_SIGNALS}
    try:
        yield _state
    finally:
        _state.active = False
        for s, h in old.items():
            signal.signal(s, h)


def block_in_this_thread() -> None:
    """Called by a helper thread (a source's reader): the stop signals go to the main thread."""
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, set(STOP_SIGNALS))


__all__ = ["STOP_SIGNALS", "RunStopped", "block_in_this_thread", "stop_on_signals", "whole_line"]
