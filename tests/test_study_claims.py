"""rlbam.study.claims: the verdict rules, and the claims answered from computed tables.

The claims read Table IV's rows and Table V's ANOVAs; here those come from the real tests of
:mod:`rlbam.study.stats` on chosen values, so each claim's verdict rule is checked on its own,
without building run records (tests/test_study_stats.py checks the claims on whole studies).
"""

from __future__ import annotations

from rlbam.reporting import paper
from rlbam.study import claims, stats
from rlbam.study.claims import FAILS, HOLDS, NOT_SIGNIFICANT, NOT_TESTABLE, ClaimData
from run_records import make_record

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
    assert all(set(c) == {"id", "claim", "source", "rule", "verdict", "family", "evidence", "parts", "numbers"} for c in answered)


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


def vql_data(eps: dict[str, list[float]], hab: dict[str, list[float]]) -> ClaimData:
    """VQL runs by seed with the given metric values (the equivalence tests read the runs)."""
    def runs(values: dict[str, list[float]]) -> dict:
        n = len(next(iter(values.values())))
        return {seed: make_record("vql", "eps", seed, metrics={k: v[seed] for k, v in values.items()})
                for seed in range(n)}
    return ClaimData(groups={("vql", "eps"): runs(eps), ("vql", "hab"): runs(hab)}, table_iv={}, table_v={"rows": []})


NULL_KEYS = ("avg_steps", "confidence", "transfer_score")
BASE = {"avg_steps": [2.0, 2.4, 1.9, 2.2, 2.1, 2.3, 2.0, 1.8, 2.5], "confidence": [0.2 + 0.01 * i for i in range(9)],
        "transfer_score": [0.75 + 0.002 * (i % 4) for i in range(9)]}


def test_the_null_claim_on_vql_is_judged_by_equivalence_within_the_papers_margins():
    from rlbam.study.equivalence import paper_margin

    margins = {k: paper_margin(k) for k in NULL_KEYS}
    assert margins == {"avg_steps": 0.23, "confidence": 0.03, "transfer_score": 0.007}  # from the paper's Table II
    wobble = [(-1) ** i * (0.5 + 0.1 * (i % 3)) for i in range(9)]  # zero-mean-ish, in units of 1
    close = {k: [x + 0.05 * margins[k] * w for x, w in zip(v, wobble)] for k, v in BASE.items()}
    c = claims.no_effect_on_vql(vql_data(BASE, close))
    assert c["verdict"] == HOLDS and all(p["equivalence"]["verdict"] == "equivalent" for p in c["parts"])
    assert c["family"] == {"correction": "intersection-union", "tests": 3}  # every TOST must reject: no correction
    # the same mean difference, but seeds too noisy to tell: neither equivalent nor shown different
    noisy = dict(close, confidence=[x + 3 * margins["confidence"] * w for x, w in zip(BASE["confidence"], wobble)])
    c = claims.no_effect_on_vql(vql_data(BASE, noisy))
    eq = c["numbers"]["equivalence"]["confidence"]
    assert c["verdict"] == claims.INCONCLUSIVE and eq["verdict"] == "inconclusive"
    assert eq["power"] is not None and eq["power"] < 0.8 and eq["pairs_for_80_power"] > 9
    assert f"pairs for 80 %: {eq['pairs_for_80_power']}" in c["parts"][1]["evidence"]
    # HAB one step slower on every seed: significantly beyond the 0.23-step margin
    slower = dict(close, avg_steps=[x - 1.0 + 0.1 * w for x, w in zip(BASE["avg_steps"], wobble)])
    assert claims.no_effect_on_vql(vql_data(BASE, slower))["verdict"] == FAILS
    missing = claims.no_effect_on_vql(vql_data({k: BASE[k] for k in NULL_KEYS[:2]}, {k: close[k] for k in NULL_KEYS[:2]}))
    assert missing["verdict"] == NOT_TESTABLE


def test_a_claims_family_is_its_own_tests():
    from statsmodels.stats.multitest import multipletests

    rows = [iv_row("mol", "success_rate", SAME_STEPS, [x - 0.3 for x in SAME_STEPS[::-1]]),
            iv_row("mol", "avg_steps", FEWER_STEPS, EPS_STEPS),
            iv_row("mol", "transfer_score", EPS_STEPS, FEWER_STEPS)]
    c = claims.habituation_degrades_mol(data(*rows))
    raw = [r["p"] for r in rows]
    assert [p["p_claim"] for p in c["parts"]] == list(multipletests(raw, method="holm")[1])
    assert c["family"] == {"correction": "holm", "tests": 3}
    # a claim of one test is uncorrected, whatever Table IV's family holds
    one = claims.dql_hab_beats_eps(2, "avg_steps", False, "t", data(iv_row("dql", "avg_steps", EPS_STEPS, FEWER_STEPS)))
    assert one["parts"][0]["p_claim"] == one["parts"][0]["p"] and one["family"]["tests"] == 1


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
