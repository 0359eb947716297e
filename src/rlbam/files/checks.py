"""Checks of user-given settings: one integer, number or flag, refused with a message that names
the field and the value (``seed: must be an integer >= 0 (got -1)``).

Python's ``bool`` is an ``int``: ``True`` would pass for 1 as a seed or a count and ``False`` for
0.0 as a threshold. Every check here refuses a bool wherever a number is asked for, and asks for
a real bool where a flag is. ``numpy=True`` also takes numpy's integer (and, for numbers,
floating) scalars, for settings that come from arrays; without it the value must be a plain
Python ``int`` or ``float`` (a setting that is written to JSON as it is).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_INTS: tuple[type, ...] = (int,)
_INTS_NP: tuple[type, ...] = (int, np.integer)
_NUMBERS: tuple[type, ...] = (int, float)
_NUMBERS_NP: tuple[type, ...] = (int, float, np.integer, np.floating)


def is_int(value: Any, *, numpy: bool = False) -> bool:
    """An integer, never a bool (numpy's integer scalars too with ``numpy=True``)."""
    return not isinstance(value, bool) and isinstance(value, _INTS_NP if numpy else _INTS)


def is_number(value: Any, *, numpy: bool = False) -> bool:
    """An int or a float, never a bool (numpy's scalars too with ``numpy=True``); NaN and
    infinity are numbers here (see ``finite`` of :func:`check_number`)."""
    return not isinstance(value, bool) and isinstance(value, _NUMBERS_NP if numpy else _NUMBERS)


def _show(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _bounds(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{_show(lo)}, {_show(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {_show(lo)}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {_show(hi)}"
    return ""


def _refuse(name: str, expected: str, value: Any) -> ValueError:
    return ValueError(f"{name}: must be {expected} (got {value!r})")


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None, *, numpy: bool = False,
              expected: str | None = None) -> Any:
    """``value`` if it is an integer in ``lo..hi`` (either bound optional, both inclusive); else
    ValueError ``name: must be an integer >= lo (got value)`` (or ``lo..hi``, ``<= hi``), or
    ``must be <expected>`` when given."""
    ok = is_int(value, numpy=numpy) and (lo is None or value >= lo) and (hi is None or value <= hi)
    if not ok:
        if expected is None:
            bound = f" {lo}..{hi}" if lo is not None and hi is not None else _bounds(lo, hi, False, False)
            expected = f"an integer{bound}"
        raise _refuse(name, expected, value)
    return value


def check_number(name: str, value: Any, lo: float | None = None, hi: float | None = None, *,
                 lo_open: bool = False, hi_open: bool = False, finite: bool = False, numpy: bool = False,
                 expected: str | None = None) -> Any:
    """``value`` if it is a number within the bounds (``lo_open`` / ``hi_open``: the bound itself
    is out; NaN is always out when a bound is given; ``finite``: no NaN or infinity); else
    ValueError ``name: must be a [finite ]number > 0 (got value)`` (or ``in [lo, hi]``, ...), or
    ``must be <expected>`` when given."""
    ok = is_number(value, numpy=numpy) and (not finite or math.isfinite(value))
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        if expected is None:
            expected = f"a {'finite ' if finite else ''}number{_bounds(lo, hi, lo_open, hi_open)}"
        raise _refuse(name, expected, value)
    return value


def check_bool(name: str, value: Any) -> bool:
    """``value`` if it is ``True`` or ``False`` (not 0, 1 or a string); else ValueError
    ``name: must be true or false (got value)``."""
    if not isinstance(value, bool):
        raise _refuse(name, "true or false", value)
    return value
