"""Holm families (docs/design.md#holm-families): which tests are corrected together.

A multiple-testing correction is only as meaningful as its family. Correcting the paper's own
Table IV rows together with every row this study adds would let our additions decide the paper's
results (its MOL transfer p = 0.007 reads Holm p ~ 0.17 among 26 tests). So:

* **Table IV** has two families: the rows the paper reports (:data:`rlbam.reporting.paper.TABLE_IV`'s
  nine (method, metric) pairs), and the rows this study adds (every other metric of
  :data:`rlbam.study.stats.METRICS` for every method). Holm runs within each; a row added to
  one family never moves a p-value of the other (tested).
* **A claim** is its own family: Holm over the tests the claim itself makes (claim 5's three
  Table IV rows, claim 8's one-sample tests, ...), whatever else the study tests. A claim of
  one test is uncorrected. Equivalence claims need none: every part must reject for the claim to
  hold (the intersection-union principle), which keeps the error rate at alpha.

statsmodels' ``multipletests(method="holm")`` adjusts; this module only says who is in which family.
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Mapping, MutableMapping, Sequence
from typing import Any

from statsmodels.stats.multitest import multipletests

from rlbam.reporting import paper
from rlbam.reporting.numbers import p_equals

PAPER_FAMILY = "paper"
ADDED_FAMILY = "added"
FAMILY_NAMES = {PAPER_FAMILY: "the paper's rows (its Table IV)", ADDED_FAMILY: "the rows this study adds"}


def holm(ps: Sequence[float], alpha: float = 0.05) -> list[float]:
    """Holm-adjusted p-values of one family, in order (statsmodels)."""
    if not ps:
        return []
    # statsmodels' Holm ends with a full gc.collect(); with a study's runs in memory that walks
    # millions of objects, a quarter of a second a call (most of the statistics' time). Frozen
    # objects are left out of a collection: the same p-values, without the walk.
    ours = gc.get_freeze_count() == 0  # (objects someone else froze stay frozen)
    gc.freeze()
    try:
        return [float(p) for p in multipletests(list(ps), alpha=alpha, method="holm")[1]]
    finally:
        if ours:
            gc.unfreeze()


def table_iv_family(method: str, metric: str) -> str:
    """The Table IV family of a row: the paper's own rows, or ours."""
    return PAPER_FAMILY if (method, metric) in paper.TABLE_IV else ADDED_FAMILY


def correct_table_iv(rows: Sequence[MutableMapping[str, Any]], alpha: float = 0.05) -> list[dict[str, Any]]:
    """Set each row's ``family``, ``p_holm`` (within its family; None untested) and ``significant``;
    return the families: name, description, size (tested rows) and the rows' labels."""
    out = []
    for family in (PAPER_FAMILY, ADDED_FAMILY):
        members = [r for r in rows if table_iv_family(r["method"], r["metric"]) == family]
        tested = [r for r in members if r.get("p") is not None]
        for row in members:
            row["family"], row["p_holm"], row["significant"] = family, None, False
        for row, q in zip(tested, holm([r["p"] for r in tested], alpha)):
            row["p_holm"], row["significant"] = q, bool(q < alpha)
        out.append({"name": family, "description": FAMILY_NAMES[family], "size": len(tested),
                    "rows": [f"{r['method']}:{r['metric']}" for r in tested]})
    return out


def correct_claim(parts: Sequence[MutableMapping[str, Any]], alpha: float = 0.05) -> dict[str, Any]:
    """Holm over one claim's own tests: every part with a ``p`` (its plain p-value) and a ``judge``
    (adjusted p -> the part's verdict) gets ``p_claim`` and its verdict from it; the evidence
    says so when the claim has more than one test. Returns the claim's family."""
    tested = [p for p in parts if p.get("p") is not None and p.get("judge") is not None]
    adjusted = holm([p["p"] for p in tested], alpha)
    for part, q in zip(tested, adjusted):
        part["p_claim"] = q
        judge: Callable[[float], str] = part["judge"]
        part["verdict"] = judge(q)
        if len(tested) > 1:
            part["evidence"] += f"; Holm over this claim's {len(tested)} tests: {p_equals(q)}"
    return {"correction": "holm" if len(tested) > 1 else "none (one test)" if tested else "none",
            "tests": len(tested)}


def describe_families(families: Sequence[Mapping[str, Any]]) -> str:
    """The families of Table IV in words, for the report."""
    return "; ".join(f"{f['description']} ({f['size']} test{'s' if f['size'] != 1 else ''})" for f in families)
