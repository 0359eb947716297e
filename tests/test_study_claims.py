"""rlbam.study.claims: the verdict rules, and the claims answered from computed tables.

The claims read Table IV's rows and Table V's ANOVAs; here those come from the real tests of
:mod:`rlbam.study.stats` on chosen values, so each claim's verdict rule is checked on its own,
without building run records (tests/test_study_stats.py checks the claims on whole studies).
"""

from __future__ import annotations

from rlbam import paper
from rlbam.study import claims, stats
from rlbam.study.claims import FAILS, HOLDS, NOT_SIGNIFICANT, NOT_TESTABLE, ClaimData

EPS_STEPS = [3.0, 3.2, 3.1, 3.3, 3.05, 3.15]
FEWER_STEPS = [2.0, 2.1, 2.05, 2.2, 1.9, 2.15]  # paired with EPS_STEPS: lower by about 1 each
SAME_STEPS = [3.05, 3.1, 3.2, 3.2, 3.1, 3.1]  # paired with EPS_STEPS: no consistent difference


def iv_row(method: str, metric: str, eps: list[float], hab: list[float]) -> dict:
    """A Table IV row as stats.table_iv makes it, for a one-row Holm family (p_holm = p)."""
    row = {"method": method, "metric": metric, "name": stats.METRICS[metric],
           **stats.paired_comparison(dict(enumerate(eps)), dict(enumerate(hab)))}
    row["p_holm"] = row["p"]
    row["significant"] = row["p"] is not None and row["p"] < stats.ALPHA
    row["seeds_for_80_power"], row["power_note"] = None, None
    row["paper"] = paper.TABLE_IV.get((method, metric))
    return row


def data(*rows: dict, table_v: dict | None = None) -> ClaimData:
    return ClaimData(groups={}, table_iv={(r["method"], r["metric"]): r for r in rows},
                     table_v=table_v or {"rows": []})


def test_directional_verdicts():
    assert claims.verdict(1, 0.01) == HOLDS
    assert claims.verdict(-1, 0.01) == FAILS
    assert claims.verdict(1, 0.05) == NOT_SIGNIFICANT  # p < 0.05 is significant, 0.05 is not
    assert claims.verdict(0, 0.001) == NOT_SIGNIFICANT
    assert claims.verdict(1, None) == NOT_SIGNIFICANT
    assert claims.verdict(None, 0.01) == NOT_TESTABLE


def test_a_compound_claim_is_its_weakest_part():
    assert claims.combine([HOLDS, HOLDS]) == HOLDS
    assert claims.combine([HOLDS, NOT_SIGNIFICANT]) == NOT_SIGNIFICANT
    assert claims.combine([NOT_SIGNIFICANT, NOT_TESTABLE]) == NOT_TESTABLE
    assert claims.combine([NOT_TESTABLE, FAILS, HOLDS]) == FAILS
    assert claims.combine([]) == NOT_TESTABLE


def test_without_data_every_claim_is_not_testable_in_the_papers_order():
    answered = [answer(data()) for answer in claims.CLAIMS]
    assert [c["id"] for c in answered] == list(range(1, 13))
    assert {c["verdict"] for c in answered} == {NOT_TESTABLE}
    assert all(set(c) == {"id", "claim", "source", "rule", "verdict", "evidence", "parts", "numbers"} for c in answered)


def test_dql_hab_fewer_steps_holds_fails_or_is_not_significant():
    steps = claims.CLAIMS[1]  # claim (2)
    held = steps(data(iv_row("dql", "avg_steps", EPS_STEPS, FEWER_STEPS)))
    assert held["verdict"] == HOLDS
    assert "HAB lower" in held["evidence"] and "paper: t = 0.59, p = 0.573" in held["evidence"]
    assert held["numbers"]["table_iv"]["n_pairs"] == 6
    assert steps(data(iv_row("dql", "avg_steps", FEWER_STEPS, EPS_STEPS)))["verdict"] == FAILS
    assert steps(data(iv_row("dql", "avg_steps", EPS_STEPS, SAME_STEPS)))["verdict"] == NOT_SIGNIFICANT
    one_pair = steps(data(iv_row("dql", "avg_steps", EPS_STEPS[:1], FEWER_STEPS[:1])))
    assert one_pair["verdict"] == NOT_TESTABLE and "one pair" in one_pair["evidence"]


def test_mol_degradation_needs_all_three_parts():
    success_eps, success_hab = [0.9, 0.92, 0.91, 0.95, 0.9, 0.93], [0.7, 0.75, 0.72, 0.71, 0.74, 0.69]
    transfer_eps, transfer_hab = [0.6, 0.62, 0.61, 0.63, 0.6, 0.64], [0.5, 0.52, 0.5, 0.49, 0.53, 0.5]
    rows = [iv_row("mol", "success_rate", success_eps, success_hab),
            iv_row("mol", "avg_steps", FEWER_STEPS, EPS_STEPS),  # more steps under HAB
            iv_row("mol", "transfer_score", transfer_eps, transfer_hab)]
    c = claims.habituation_degrades_mol(data(*rows))
    assert c["verdict"] == HOLDS and [p["verdict"] for p in c["parts"]] == [HOLDS] * 3
    rows[1] = iv_row("mol", "avg_steps", EPS_STEPS, SAME_STEPS)
    assert claims.habituation_degrades_mol(data(*rows))["verdict"] == NOT_SIGNIFICANT
    rows[1] = iv_row("mol", "avg_steps", EPS_STEPS, FEWER_STEPS)  # fewer steps: the opposite
    assert claims.habituation_degrades_mol(data(*rows))["verdict"] == FAILS


def test_the_null_claim_on_vql_needs_negligible_effects():
    flat = [0.5, 0.6, 0.4, 0.55, 0.45, 0.5]
    nudged = [x + 0.005 * (-1) ** i for i, x in enumerate(flat)]  # |d| far below 0.2
    rows = [iv_row("vql", k, flat, nudged) for k in ("avg_steps", "confidence", "transfer_score")]
    c = claims.no_effect_on_vql(data(*rows))
    assert c["verdict"] == HOLDS and all(p["part"].startswith("VQL HAB vs EPS on") for p in c["parts"])
    shifted = [x + 0.06 * (i % 2) for i, x in enumerate(flat)]  # |d| about 0.35, not significant
    rows[1] = iv_row("vql", "confidence", flat, shifted)
    assert not rows[1]["significant"] and abs(rows[1]["d"]) >= 0.2
    assert claims.no_effect_on_vql(data(*rows))["verdict"] == NOT_SIGNIFICANT
    rows[1] = iv_row("vql", "confidence", EPS_STEPS, FEWER_STEPS)
    assert claims.no_effect_on_vql(data(*rows))["verdict"] == FAILS
    assert claims.no_effect_on_vql(data(*rows[:2]))["verdict"] == NOT_TESTABLE  # transfer missing


def _table_v(values: dict[str, list[float]]) -> dict:
    rows = []
    for key in stats.METRICS:
        modes = {mode: {**stats.anova(values), "paper": paper.TABLE_V.get(key, {}).get(mode)} for mode in stats.MODES}
        rows.append({"metric": key, "name": stats.METRICS[key], "modes": modes})
    return {"rows": rows}


def test_method_matters_on_every_anova_of_table_v():
    apart = {"dql": [1.0, 1.1, 0.9], "vql": [2.0, 2.1, 1.9], "mol": [3.0, 3.1, 2.9]}
    c = claims.method_matters(data(table_v=_table_v(apart)))
    assert c["verdict"] == HOLDS
    assert len(c["parts"]) == 2 * len(paper.TABLE_V)  # only the metrics the paper's Table V has
    assert "paper F = 4.00, p = 0.032" in c["parts"][0]["evidence"]
    together = {"dql": [1.0, 2.0, 3.0], "vql": [1.1, 2.1, 2.9], "mol": [0.9, 2.0, 3.1]}
    assert claims.method_matters(data(table_v=_table_v(together)))["verdict"] == NOT_SIGNIFICANT


def test_make_claim_keeps_the_parts_words_and_verdicts_only():
    parts = [{"part": "a", "verdict": HOLDS, "evidence": "a: yes", "row": {"x": 1}},
             {"part": "b", "verdict": NOT_SIGNIFICANT, "evidence": "b: maybe"}]
    c = claims.make_claim(99, "text", "Sec. X", "rule", parts, {"n": 1})
    assert c["verdict"] == NOT_SIGNIFICANT and c["evidence"] == "a: yes; b: maybe"
    assert c["parts"] == [{"part": "a", "verdict": HOLDS, "evidence": "a: yes"},
                          {"part": "b", "verdict": NOT_SIGNIFICANT, "evidence": "b: maybe"}]
    assert claims.make_claim(1, "t", "s", "r", parts, {}, verdict=FAILS)["verdict"] == FAILS
