"""How reports write numbers: fixed decimals, p-values, percentages, mean ± SD, and the paper's
quoted figures at the precision the paper printed them with."""

from __future__ import annotations

import math

from collections.abc import Iterable, Mapping
from typing import Any

#: An undefined number in running text (claim evidence, findings).
NA = "n/a"
#: An empty or undefined table cell.
DASH = "—"


def fmt_num(x: Any, digits: int = 3) -> str:
    """``x`` with ``digits`` decimals (an int as it is; ``n/a`` for None); a non-zero number too
    small for the decimals gets two significant digits instead of printing as zero, written out
    (0.00011, 0.000089: one column reads alike) down to 1e-6, in exponent form below."""
    if x is None:
        return NA
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    x = float(x)
    if x != 0 and abs(x) < 0.5 * 10 ** (-digits):
        two = float(f"{x:.2g}")  # rounded to two significant digits first: 9.96e-5 is 0.00010
        if abs(two) < 1e-6 or not math.isfinite(two):
            return f"{x:.2g}"
        return f"{two:.{1 - math.floor(math.log10(abs(two)))}f}"
    return f"{x:.{digits}f}"


def fmt_cell(x: Any, digits: int = 3) -> str:
    """A table cell: :func:`fmt_num`, with a dash for None and yes / no for a bool."""
    if x is None:
        return DASH
    if isinstance(x, bool):
        return "yes" if x else "no"
    return fmt_num(x, digits)


def p_text(p: float | None) -> str:
    """A p-value: ``0.123``, ``< 0.001``, ``n/a``."""
    if p is None:
        return NA
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def fmt_p(p: float | None) -> str:
    """A p-value in a table cell: :func:`p_text`, a dash when undefined."""
    return p_text(p) if p is not None else DASH


def p_equals(p: float | None, name: str = "p", missing: str = NA) -> str:
    """``p = 0.123`` / ``p < 0.001`` / ``p = n/a`` (``missing`` for an undefined p)."""
    text = p_text(p) if p is not None else missing
    return f"{name} {text}" if text.startswith("<") else f"{name} = {text}"


def paper_p(text: str) -> str:
    """The paper's printed p (``"0.032"``, ``"<0.001"``) as ``p = 0.032`` / ``p < 0.001``."""
    return f"p {text[0]} {text[1:]}" if text.startswith("<") else f"p = {text}"


def printed_decimals(x: float) -> int:
    """The decimals of a quoted number as written (0.942 -> 3, 5.4 -> 1)."""
    text = repr(float(x))
    return len(text.split(".")[1]) if "." in text and "e" not in text else 0


def fmt_quoted(x: float | None, digits: int, column: Iterable[float | None] = ()) -> str:
    """A number quoted from the paper, at ``digits`` decimals or the paper's own, if more. A zero
    keeps no decimals of its own as a float, so it takes the finest of its ``column`` (the
    paper's other values of the same quantity): MOL-HAB's Q-margin, printed 0.000 beside
    MOL-EPS's 0.001, is quoted 0.000, not 0.00."""
    if x is None:
        return DASH
    decimals = max(digits, printed_decimals(x))
    if x == 0:
        decimals = max([decimals, *(printed_decimals(c) for c in column if c)])
    return f"{x:.{decimals}f}"


def fmt_mean_sd(entry: Mapping[str, Any], digits: int) -> str:
    """``mean ± SD`` from a dict with ``mean`` and ``sd`` (the mean alone without an SD)."""
    if entry.get("mean") is None:
        return DASH
    if entry.get("sd") is None:
        return fmt_cell(entry["mean"], digits)
    sd = entry["sd"]
    # equal values give an SD of float rounding (1.4e-16 for three 0.928s): that is an SD of 0
    sd = 0.0 if abs(sd) <= 1e-12 * max(1.0, abs(entry["mean"])) else sd
    return f"{fmt_cell(entry['mean'], digits)} ± {fmt_cell(sd, digits)}"


def fmt_pct(x: float | None, digits: int = 1) -> str:
    """A share as a percentage: ``94.2 %``."""
    return DASH if x is None else f"{100 * x:.{digits}f} %"
