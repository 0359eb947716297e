"""Waiting for a condition in tests that drive processes: a bound on how long, never a timing
that the test asserts (tests/test_orphans.py, tests/test_run_stops.py)."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_for(condition: Callable[[], bool], limit: float, every: float = 0.05) -> bool:
    """Poll ``condition`` until it holds or ``limit`` seconds have passed; its last value."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(every)
    return condition()
