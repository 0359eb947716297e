"""Equivalence tests for the paper's "no effect" claims (docs/design.md#equivalence-margins).

"Not significant" is not evidence of no effect: with 9 seeds and no true effect, every |d| of
three metrics falls below 0.2 only 4-10 % of the time, and a real effect often goes unseen. A
claim of no effect is therefore judged with two one-sided tests (TOST, paired by seed,
``statsmodels.stats.weightstats.ttost_paired``) against a margin fixed before the results:

* The margin of a metric is, in the metric's own units, the size of the effect the paper itself
  presents as habituation's benefit for DQL: |DQL-HAB - DQL-EPS| of its Table II (steps 0.23,
  confidence 0.030, transfer score 0.007), computed from :data:`rlbam.reporting.paper.TABLE_II`. An effect
  the paper calls an improvement for DQL cannot be "no effect" for VQL.
* Verdicts: **equivalent** when both one-sided tests reject at alpha = 0.05 (the 90 % CI of the
  mean difference lies inside +-margin); **not equivalent** when the 90 % CI lies wholly outside
  the margin (the difference is significantly larger than the margin, one-sided alpha); else
  **inconclusive**.
* Power at n (the pairs we have) against no true difference, with the SD of the differences as
  observed: ``2 * TTestPower().power(margin / SD, n, alpha, "larger") - 1`` (each one-sided test
  must reject; the bound is tight when power is high), and the n that would settle it: the n
  where that reaches 80 % (``TTestPower().solve_power(..., power=0.9, alternative="larger")``).
* With no variance in the differences the test is exact: the difference itself against the margin.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy import stats as sps
from statsmodels.stats.power import TTestPower
from statsmodels.stats.weightstats import ttost_paired

from rlbam.reporting import paper
from rlbam.reporting.numbers import p_equals
from rlbam.study.stats import ALPHA, PAPER_TABLE_II_KEYS, POWER, num, seed_key

EQUIVALENT, NOT_EQUIVALENT, INCONCLUSIVE, NOT_TESTABLE = "equivalent", "not equivalent", "inconclusive", "not testable"


def paper_margin(metric: str) -> float | None:
    """The equivalence margin of ``metric``: |DQL-HAB - DQL-EPS| of the paper's Table II (module docstring)."""
    key = PAPER_TABLE_II_KEYS.get(metric)
    hab, eps = paper.TABLE_II.get(("dql", "hab"), {}).get(key or ""), paper.TABLE_II.get(("dql", "eps"), {}).get(key or "")
    if hab is None or eps is None or hab == eps:
        return None
    return round(abs(hab - eps), 10)  # the printed decimals' difference, without float noise


def _quiet(fn: Any, *args: Any, **kwargs: Any) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


def tost_power(margin_sd: float, n: int, alpha: float = ALPHA) -> float | None:
    """Power of the paired TOST at n pairs against no true difference, margin in SDs of the differences."""
    if n < 2 or margin_sd <= 0:
        return None
    one_sided = num(_quiet(TTestPower().power, effect_size=margin_sd, nobs=n, alpha=alpha, alternative="larger"))
    return None if one_sided is None else max(0.0, 2.0 * one_sided - 1.0)


def pairs_to_settle(margin_sd: float, alpha: float = ALPHA, power: float = POWER) -> int | None:
    """Pairs at which the TOST reaches ``power`` against no true difference (None if the solver fails)."""
    if margin_sd <= 0:
        return None
    try:
        n = _quiet(TTestPower().solve_power, effect_size=margin_sd, nobs=None, alpha=alpha,
                   power=(1.0 + power) / 2.0, alternative="larger")
    except (ValueError, RuntimeError):
        return None
    n = num(np.asarray(n, dtype=float).ravel()[0]) if n is not None else None
    return max(2, math.ceil(n)) if n is not None and n > 0 else None


def paired_equivalence(eps: Mapping[Any, float], hab: Mapping[Any, float], margin: float | None,
                       alpha: float = ALPHA) -> dict[str, Any]:
    """TOST of HAB vs EPS paired by seed (difference EPS - HAB) within +-``margin``."""
    seeds = sorted(set(eps) & set(hab), key=seed_key)
    n = len(seeds)
    out: dict[str, Any] = {"test": "paired TOST", "margin": margin, "n_pairs": n, "mean_diff": None, "sd_diff": None,
                           "ci90": None, "p_lower": None, "p_upper": None, "p": None, "margin_sd": None,
                           "power": None, "pairs_for_80_power": None, "verdict": NOT_TESTABLE, "note": None}
    if margin is None or margin <= 0:
        out["note"] = "no margin"
        return out
    if n < 2:
        out["note"] = "fewer than two pairs"
        return out
    a = np.asarray([eps[s] for s in seeds], dtype=float)
    b = np.asarray([hab[s] for s in seeds], dtype=float)
    diff = a - b
    mean, sd = float(diff.mean()), float(diff.std(ddof=1))
    out["mean_diff"], out["sd_diff"] = mean, sd
    if sd <= 1e-12 * max(1.0, float(np.max(np.abs(a)))):  # no variance: the difference is known exactly
        out["ci90"] = [mean, mean]
        out["verdict"] = EQUIVALENT if abs(mean) < margin else NOT_EQUIVALENT
        out["note"] = "no variance in the differences: the difference itself against the margin"
        return out
    p, lower, upper = _quiet(ttost_paired, a, b, -margin, margin)
    out["p"], out["p_lower"], out["p_upper"] = num(p), num(lower[1]), num(upper[1])
    lo, hi = sps.t.interval(1.0 - 2.0 * alpha, n - 1, loc=mean, scale=sd / math.sqrt(n))
    out["ci90"] = [float(lo), float(hi)]
    if out["p"] is not None and out["p"] < alpha:
        out["verdict"] = EQUIVALENT
    elif lo > margin or hi < -margin:
        out["verdict"] = NOT_EQUIVALENT
    else:
        out["verdict"] = INCONCLUSIVE
    out["margin_sd"] = margin / sd
    out["power"] = tost_power(out["margin_sd"], n, alpha)
    out["pairs_for_80_power"] = pairs_to_settle(out["margin_sd"], alpha)
    return out


def equivalence_text(r: Mapping[str, Any], digits: int = 3) -> str:
    """A TOST result in words."""
    if r["verdict"] == NOT_TESTABLE:
        return f"TOST not testable ({r['note']})"
    ci = r["ci90"]
    d = digits + 1  # one more than the metric's: the CI is compared with the margin
    text = (f"TOST within ±{r['margin']:g}: mean difference {r['mean_diff']:.{d}f}, 90 % CI "
            f"[{ci[0]:.{d}f}, {ci[1]:.{d}f}]")
    if r["p"] is not None:
        text += f", TOST {p_equals(r['p'])}"
    if r["power"] is not None:
        text += f", power at n = {r['n_pairs']}: {100 * r['power']:.0f} %"
    if r["pairs_for_80_power"] is not None:
        text += f", pairs for 80 %: {r['pairs_for_80_power']}"
    if r["note"]:
        text += f" ({r['note']})"
    return text + f": {r['verdict']}"
