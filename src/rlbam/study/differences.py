"""Where this reproduction differs from the paper (docs/design.md#statistics), worded as findings.

A mean differs when it is more than 2 SD (of our runs) or 10 % (of the paper's value) away from
the paper's: Table II's five metrics, Table III's resets and the two baselines (one evaluation
each: the 10 % rule alone). A significance verdict differs when a row of Table IV or V is
significant here and not in the paper, or the other way round.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rlbam.files.run_record import RunRecord
from rlbam.reporting.numbers import fmt_num, p_equals, paper_p, printed_decimals
from rlbam.study import stats
from rlbam.study.baselines import baselines_table
from rlbam.reporting.metrics import DECIMALS, PAPER_KEYS
from rlbam.reporting.metrics import TESTED as METRICS
from rlbam.study.stats import ALPHA, METHOD_NAMES, MODE_NAMES, label


def differences(runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None = None, *,
                tables: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every difference from the paper (module docstring); each item has ``text``, worded as a
    finding. ``tables`` may hold already computed tables II-V of the same runs."""
    tables = tables or {}
    found: list[dict[str, Any]] = []

    def check(what: str, ours: float | None, sd: float | None, quoted: float | None, digits: int, n: int,
              metric: str | None = None, method: str | None = None) -> None:
        if ours is None or quoted is None:
            return
        diff = ours - quoted
        by_sd = sd is not None and abs(diff) > 2 * sd
        by_rel = abs(diff) > 0.10 * abs(quoted)
        if not (by_sd or by_rel) or diff == 0:
            return
        rel = f"{100 * diff / quoted:+.0f} %" if quoted else "paper 0"
        sds = f", {abs(diff) / sd:.1f} SD" if sd else (", SD 0" if sd == 0 else "")
        spread = f" ± {fmt_num(sd, digits)}" if sd is not None else ""
        found.append({
            "what": what, "metric": metric, "method": method, "ours": ours, "sd": sd, "paper": quoted, "n": n, "rules": [r for r, ok in (("2 SD", by_sd), ("10 %", by_rel)) if ok],
            "text": f"{what}: {fmt_num(ours, digits)}{spread} here (n = {n}) against "
                    f"{fmt_num(quoted, max(digits, printed_decimals(quoted)))} "
                    f"in the paper ({rel}{sds}): {'higher' if diff > 0 else 'lower'} than the paper reports.",
        })

    for row in (tables.get("table_ii") or stats.table_ii(runs))["rows"]:
        for key in PAPER_KEYS:
            v = row["values"][key]
            # steps: ours on the paper's apparent count (ours + 1, every episode), like with like
            what = (f"{row['label']} avg steps on the paper's count (ours over all episodes + "
                    f"{stats.PAPER_STEP_OFFSET:g})" if key == "avg_steps" else f"{row['label']} {METRICS[key].lower()}")
            check(what, stats.paper_count(key, v["mean"]), v["sd"], v["paper"], DECIMALS[key], v["n"], key, row.get("method"))
    for row in (tables.get("table_iii") or stats.table_iii(runs))["rows"]:
        r = row["reset_episodes"]
        check(f"{row['name']}-HAB habituation resets per run", r["mean"], r["sd"], row["paper"]["mean"], 1, r["n"],
              "resets", row.get("method"))
    for row in baselines_table(baselines)["rows"]:
        check(f"{row['policy']} baseline first-gaze accuracy", row["first_gaze_accuracy"], None, row["paper"], 3, 1,
              "first_gaze_accuracy")
    for row in (tables.get("table_iv") or stats.table_iv(runs))["rows"]:
        pp = row["paper"]
        if not pp or row["n_pairs"] < 2:
            continue
        ours_sig, paper_sig = row["significant"], pp["p"] < ALPHA
        if ours_sig != paper_sig:
            found.append({"what": f"Table IV {label(row['method'], 'hab')} vs EPS {row['name'].lower()}", "rules": ["significance"],
                          "metric": row.get("metric"), "method": row.get("method"),
                          "text": f"Table IV, {METHOD_NAMES.get(row['method'], row['method'])} {row['name'].lower()}: "
                                  f"{'significant' if ours_sig else 'not significant'} here ({p_equals(row['p_holm'], 'Holm p')}, "
                                  f"d = {fmt_num(row['d'], 2)}) where the paper reports "
                                  f"{'a significant' if paper_sig else 'no significant'} effect ({paper_p(pp['p_text'])}, d = {pp['d']:.2f})."})
    for row in (tables.get("table_v") or stats.table_v(runs))["rows"]:
        for mode, e in row["modes"].items():
            pp = e["paper"]
            if not pp or e["df_between"] is None:
                continue
            ours_sig = e["p"] is not None and e["p"] < ALPHA
            if ours_sig != (pp["p"] < ALPHA):
                found.append({"what": f"Table V {row['name'].lower()} {mode}", "rules": ["significance"], "metric": row.get("metric"),
                              "text": f"Table V, {row['name'].lower()} ({MODE_NAMES[mode]}): methods "
                                      f"{'differ significantly' if ours_sig else 'do not differ significantly'} here "
                                      f"({p_equals(e['p'])}) where the paper reports F = {pp['F']:.2f}, {paper_p(pp['p_text'])}."})
    return found
