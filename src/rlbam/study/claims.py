"""The paper's claims (Sec. VI.B, VII), each with a verdict from the data (docs/design.md#statistics).

The tests and tables are :mod:`rlbam.study.stats`'s; this module states what the paper claims,
which of those tests answers each claim, the verdict, and the evidence in words (the text
``statistics.json`` and the report show). :data:`CLAIMS` lists the claims in the paper's
order, one function each; :func:`claims` answers them all.

Verdict rules
-------------
Each claim has ``verdict`` in ``"holds"``, ``"does not hold"``, ``"not significant"`` and, where
the data needed are missing (a method or mode absent, fewer than two runs), ``"not testable"``.

* A directional claim (A better than B) **holds** when the observed difference is in the
  claimed direction and significant; it **does not hold** when the difference is in the
  opposite direction and significant; otherwise (not significant in either direction, or no
  difference at all) it is **not significant**, and the evidence says which way the data lean.
  Significance: Holm-adjusted p < 0.05 over **the claim's own tests** (its family,
  :mod:`rlbam.study.families`; a claim of one test is uncorrected), from each test's plain p:
  the paired t of a Table IV row (HAB vs EPS within a method), Welch's t-test between
  configurations, a one-sample t-test against a baseline's single score, Levene's test for
  variances, the ANOVAs. Where a t statistic would be infinite (no variance), its rank or sign
  counterpart gives p (Mann-Whitney U, sign test).
* A threshold claim **holds** when the threshold is met and **does not hold** otherwise: (1) every
  DQL test episode succeeds in both modes; the ratio in (7) ("<<": MOL's mean resets at least
  10 x VQL's, which with DQL < VQL also puts MOL at least 10 x DQL); "far above" in (10): a large
  effect, Cohen's d >= 0.8, on top of a significant difference.
* A compound claim combines its parts: "does not hold" if any part does not hold, else "not
  testable" if any part is not testable, else "not significant" if any part is not
  significant, else "holds".
* The null claim (6), habituation has no effect on VQL (steps, confidence, transfer, the metrics
  of Table IV's VQL rows), is judged by equivalence (:mod:`rlbam.study.equivalence`): a paired
  TOST per metric within the margin the paper's own DQL effect sets. "holds" if every metric is
  equivalent (no correction: all must reject, the intersection-union principle); "does not
  hold" if any differs significantly beyond its margin; else **"inconclusive"**, with the power
  at n = 9 and the seeds that would settle it.
* (12) the ANOVA claim (method matters for every metric of Table V in both modes): "holds" when
  every test is significant (Holm over its ten), "not significant" otherwise.

The claims: (1) DQL 100 % success in both modes; (2)-(4) DQL-HAB beats DQL-EPS on steps
(fewer), confidence, transfer score (Table IV rows, Holm); (5) habituation degrades MOL:
success lower, steps higher, transfer lower under HAB (three Table IV parts); (6) no effect of
habituation on VQL; (7) HAB resets DQL < VQL << MOL (Welch on reset episodes, ratio MOL/VQL >=
10); (8) every configuration above this study's rule-based controller on first-gaze accuracy
and success (one-sample t against its single score); (9) both DQL configurations above every
VQL and MOL configuration on transfer score (Welch); (10) DQL's confidence far above VQL's and
MOL's (Welch and d >= 0.8); (11) DQL-HAB's transfer-score SD below DQL-EPS's (Levene); (12)
Table V's ANOVAs all significant. Table IV's own Holm p (within the paper's rows, or within
ours) is shown in the evidence; the verdicts use the claim's family.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

from rlbam.files.run_record import RunRecord
from rlbam.reporting import paper
from rlbam.reporting.numbers import fmt_num, p_equals, p_text, paper_p
from rlbam.study import stats
from rlbam.study.baselines import baseline_overall
from rlbam.study.equivalence import EQUIVALENT, NOT_EQUIVALENT, equivalence_text, paired_equivalence, paper_margin
from rlbam.study.equivalence import NOT_TESTABLE as EQ_NOT_TESTABLE
from rlbam.study.families import correct_claim
from rlbam.study.stats import ALPHA, DECIMALS, METHODS, METRICS, MODE_NAMES, MODES, describe, label, num

HOLDS, FAILS, NOT_SIGNIFICANT, NOT_TESTABLE = "holds", "does not hold", "not significant", "not testable"


def verdict_count(verdict: str, n: int) -> str:
    """``3 do not hold`` / ``1 holds`` / ``2 not significant``: a count of claims with a verdict, in English."""
    return f"{n} {verdict if n == 1 else {HOLDS: 'hold', FAILS: 'do not hold'}.get(verdict, verdict)}"
INCONCLUSIVE = "inconclusive"  # a claim of no effect whose equivalence tests settle nothing
VERDICTS = (HOLDS, NOT_SIGNIFICANT, INCONCLUSIVE, FAILS, NOT_TESTABLE)
FAR_RATIO = 10.0  # "<<" in claim (7)
LARGE_D = 0.8  # "far above" in claim (10)
NEGLIGIBLE_D = 0.2  # |d| below this is no effect, in the null claim (6)


# ----------------------------------------------------------------------------- verdicts


def verdict(sign: int | None, p: float | None, alpha: float = ALPHA) -> str:
    """A directional verdict. sign +1: claimed direction, -1: opposite, 0: no difference,
    None: not testable."""
    if sign is None:
        return NOT_TESTABLE
    if p is None or p >= alpha or sign == 0:
        return NOT_SIGNIFICANT
    return HOLDS if sign > 0 else FAILS


def combine(verdicts: Iterable[str]) -> str:
    """A compound claim's verdict from its parts' (module docstring)."""
    vs = list(verdicts)
    for v in (FAILS, NOT_TESTABLE, NOT_SIGNIFICANT):
        if v in vs:
            return v
    return HOLDS if vs else NOT_TESTABLE


def sign(x: float | None) -> int | None:
    """-1, 0 or +1; None for an undefined difference."""
    if x is None:
        return None
    return 0 if x == 0 else (1 if x > 0 else -1)


def make_claim(cid: int | str, text: str, source: str, rule: str, parts: list[dict[str, Any]],
               numbers: dict[str, Any], verdict: str | None = None) -> dict[str, Any]:
    """A claim's entry: its parts' verdicts, Holm-corrected over the claim's own tests (its
    family, :mod:`rlbam.study.families`), combined (unless ``verdict`` is given), and evidence."""
    family = correct_claim(parts, ALPHA)
    return {
        "id": cid, "claim": text, "source": source, "rule": rule,
        "verdict": verdict if verdict is not None else combine(p["verdict"] for p in parts),
        "family": family,
        "evidence": "; ".join(p["evidence"] for p in parts) if parts else "no data",
        "parts": [{"part": p["part"], "verdict": p["verdict"], "evidence": p["evidence"],
                   **{k: p[k] for k in ("p", "p_claim", "equivalence") if k in p}} for p in parts],
        "numbers": numbers,
    }


def _directional(s: int | None, p: float | None, **extra: Any) -> dict[str, Any]:
    """A directional part's test: its plain p and how the claim-family-adjusted p decides it."""
    return {"p": p, "judge": partial(verdict, s), **extra}


def _untestable(name: str, why: str) -> dict[str, Any]:
    return {"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable ({why})"}


# ----------------------------------------------------------------------------- evidence


def stat_text(r: Mapping[str, Any], holm: bool = False) -> str:
    """A test's result in words: t, p (and Table IV's Holm, within the row's family), d, d_z and the note."""
    parts = []
    if r.get("t") is not None:
        parts.append(f"t = {r['t']:.2f}")
    if r.get("p") is not None:
        family = f" in Table IV's {r['family']} family" if r.get("family") else ""
        parts.append(p_equals(r["p"]) + (f" (Holm {p_text(r.get('p_holm'))}{family})" if holm else "") + (
            f" [{r['test']}]" if r.get("test") not in (None, "paired t", "Welch t", "one-sample t") else ""))
    if r.get("d") is not None:
        parts.append(f"d = {r['d']:.2f}" + (f" ({r['d_label']})" if r.get("d_label") else ""))
    if r.get("d_z") is not None:
        parts.append(f"d_z = {r['d_z']:.2f}")
    if r.get("note"):
        parts.append(r["note"])
    return ", ".join(parts)


def _row_evidence(row: Mapping[str, Any], key: str) -> str:
    d = DECIMALS.get(key, 3)
    lean = "no difference" if row["mean_diff"] == 0 else ("HAB higher" if row["mean_diff"] < 0 else "HAB lower")
    evidence = (f"HAB {fmt_num(row['mean_hab'], d)} ± {fmt_num(row['sd_hab'], d)} vs EPS {fmt_num(row['mean_eps'], d)} ± "
                f"{fmt_num(row['sd_eps'], d)} ({row['n_pairs']} pairs, {lean}); {stat_text(row, holm=True)}")
    if row.get("paper"):
        pp = row["paper"]
        evidence += f"; paper: t = {pp['t']:.2f}, {paper_p(pp['p_text'])}, d = {pp['d']:.2f} ({pp['label']})"
    return evidence


def _iv_part(rows: Mapping[tuple[str, str], Mapping[str, Any]], method: str, key: str, hab_higher: bool) -> dict[str, Any]:
    """A Table IV row as a directional part: HAB higher (or lower) than EPS on ``key``."""
    row = rows.get((method, key))
    name = f"{label(method, 'hab')} {'>' if hab_higher else '<'} {label(method, 'eps')} on {METRICS.get(key, key)}"
    if row is None or row["n_pairs"] < 2:
        return {**_untestable(name, row["note"] if row else "no runs"), "row": row}
    s = sign(row["mean_diff"])
    s = -s if hab_higher and s is not None else s  # mean_diff is EPS - HAB
    # decided on the claim's own family (make_claim), from the row's plain p
    return {"part": name, "verdict": verdict(s, row["p"]), "evidence": f"{name}: " + _row_evidence(row, key),
            "row": row, **_directional(s, row["p"])}


def _welch_part(name: str, a: Sequence[float], b: Sequence[float], digits: int = 3, large_d: bool = False) -> dict[str, Any]:
    """Directional part "a > b" by Welch's t (plain p); with ``large_d`` also needs d >= 0.8."""
    res = stats.welch(a, b)
    if res["diff"] is None:
        return {**_untestable(name, res["note"]), "test": res}
    s = sign(res["diff"])

    def judge(p: float | None) -> str:
        v = verdict(s, p)
        if large_d and v == HOLDS and res["d"] is not None and res["d"] < LARGE_D:
            return FAILS  # significant but not far above
        return v
    if large_d and res["d"] is not None and res["d"] < LARGE_D and s == 1:
        res["note"] = "; ".join(filter(None, [res["note"], f"d < {LARGE_D}: not far above even if significant"]))
    sa, sb = describe(a), describe(b)
    evidence = (f"{name}: {fmt_num(sa['mean'], digits)} ± {fmt_num(sa['sd'], digits)} vs {fmt_num(sb['mean'], digits)} ± "
                f"{fmt_num(sb['sd'], digits)}; {stat_text(res)}")
    return {"part": name, "verdict": judge(res["p"]), "evidence": evidence, "test": res, "p": res["p"], "judge": judge}


def slim(row: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """A Table IV row with the keys a claim's numbers keep."""
    if row is None:
        return None
    keys = ("method", "metric", "n_pairs", "mean_eps", "sd_eps", "mean_hab", "sd_hab", "mean_diff", "test", "t", "p",
            "p_holm", "family", "d", "d_label", "d_z", "seeds_for_80_power", "note", "paper")
    return {k: row.get(k) for k in keys}


# ----------------------------------------------------------------------------- the data


@dataclass(frozen=True)
class ClaimData:
    """What the claims are tested on: the runs by configuration and seed, Table IV's rows by
    (method, metric), Table V and the baselines."""

    groups: Mapping[tuple[str, str], Mapping[Any, RunRecord]]
    table_iv: Mapping[tuple[str, str], Mapping[str, Any]]
    table_v: Mapping[str, Any]
    baselines: Mapping[str, Any] | None = None

    @classmethod
    def of(cls, runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None = None,
           tables: Mapping[str, Any] | None = None) -> ClaimData:
        """From the runs; ``tables`` may hold already computed ``table_iv`` / ``table_v`` of them."""
        tables = tables or {}
        iv = tables.get("table_iv") or stats.table_iv(runs)
        return cls(groups=stats.group_runs(runs), table_iv={(r["method"], r["metric"]): r for r in iv["rows"]},
                   table_v=tables.get("table_v") or stats.table_v(runs), baselines=baselines)

    def runs(self, method: str, mode: str) -> Mapping[Any, RunRecord]:
        return self.groups.get((method, mode), {})

    def values(self, method: str, mode: str, key: str) -> list[float]:
        """A configuration's values of a metric key, one per run that has it."""
        return list(stats.series(self.runs(method, mode), key).values())


# ----------------------------------------------------------------------------- the claims


def dql_perfect_success(data: ClaimData) -> dict[str, Any]:
    """(1) DQL reaches 100 % success in both modes."""
    parts, numbers = [], {}
    for mode in MODES:
        by_seed = data.runs("dql", mode)
        name = f"{label('dql', mode)} success = 100 %"
        if not by_seed:
            parts.append(_untestable(name, "no runs"))
            continue
        rates = [stats.metric_value(r, "success_rate") for r in by_seed.values()]
        failed = 0
        for r in by_seed.values():
            m = stats.scores(r)
            stuck = num(m.get("stuck"))
            if stuck is None and num(m.get("success_rate")) is not None and num(m.get("episodes")):
                stuck = round((1 - m["success_rate"]) * m["episodes"])
            failed += int(stuck or 0)
        episodes = sum(int(num(stats.scores(r).get("episodes")) or 0) for r in by_seed.values())
        ok = all(x is not None and x >= 1.0 for x in rates) and failed == 0
        st = describe(rates)
        numbers[mode] = {"runs": len(by_seed), "episodes": episodes, "failed_episodes": failed,
                         "mean": st["mean"], "min": st["min"]}
        parts.append({"part": name, "verdict": HOLDS if ok else FAILS,
                      "evidence": f"{name}: {len(by_seed)} runs, {failed} failed of {episodes} test episodes, "
                                  f"mean {fmt_num(st['mean'])}, lowest run {fmt_num(st['min'])}"})
    return make_claim(1, "DQL reaches 100 % success in both modes", "Sec. VI.B, VII",
                      "threshold: every DQL test episode in both modes succeeds", parts, numbers)


def dql_hab_beats_eps(cid: int, key: str, hab_higher: bool, text: str, data: ClaimData) -> dict[str, Any]:
    """(2)-(4) DQL-HAB beats DQL-EPS on one metric (Table IV's row)."""
    part = _iv_part(data.table_iv, "dql", key, hab_higher=hab_higher)
    return make_claim(cid, text, "Sec. VI.B (Table IV), VII", "directional, paired by seed, p < 0.05 (one test: its own family)",
                      [part], {"table_iv": slim(part.get("row"))})


def habituation_degrades_mol(data: ClaimData) -> dict[str, Any]:
    """(5) Under HAB, MOL has lower success, more steps and a lower transfer score."""
    parts = [_iv_part(data.table_iv, "mol", "success_rate", hab_higher=False),
             _iv_part(data.table_iv, "mol", "avg_steps", hab_higher=True),
             _iv_part(data.table_iv, "mol", "transfer_score", hab_higher=False)]
    return make_claim(5, "Habituation degrades MOL: lower success, more steps, lower transfer under HAB",
                      "Sec. VI.B (Table IV), VII", "compound of three directional parts, paired, Holm over the three p < 0.05",
                      parts, {"table_iv": [slim(p.get("row")) for p in parts]})


NULL_KEYS = ("avg_steps", "confidence", "transfer_score")  # the metrics of Table IV's VQL rows


def no_effect_on_vql(data: ClaimData) -> dict[str, Any]:
    """(6) The null claim: habituation has no effect on VQL (steps, confidence, transfer), judged
    by paired equivalence tests (TOST) within the margins of :mod:`rlbam.study.equivalence`."""
    parts = []
    results = {}
    for key in NULL_KEYS:
        row = data.table_iv.get(("vql", key))
        name = f"VQL HAB ≈ EPS on {METRICS.get(key, key)}"
        eq = paired_equivalence(stats.series(data.runs("vql", "eps"), key), stats.series(data.runs("vql", "hab"), key),
                                paper_margin(key))
        results[key] = eq
        if eq["verdict"] == EQ_NOT_TESTABLE:
            parts.append({**_untestable(name, eq["note"]), "equivalence": eq})
            continue
        v = HOLDS if eq["verdict"] == EQUIVALENT else FAILS if eq["verdict"] == NOT_EQUIVALENT else INCONCLUSIVE
        evidence = f"{name}: {equivalence_text(eq, DECIMALS.get(key, 3))}"
        if row is not None and row["n_pairs"] >= 2:
            evidence += f"; the difference test: {stat_text(row, holm=True)}"
        parts.append({"part": name, "verdict": v, "evidence": evidence, "equivalence": eq})
    verdicts = [p["verdict"] for p in parts]
    v = (FAILS if FAILS in verdicts else NOT_TESTABLE if NOT_TESTABLE in verdicts
         else INCONCLUSIVE if INCONCLUSIVE in verdicts else HOLDS)
    claim = make_claim(6, "Habituation has no effect on VQL (steps, confidence, transfer)", "Sec. VI.B (Table IV)",
                      "null claim, by equivalence: every metric's paired TOST (alpha 0.05) within its margin (the "
                      "paper's DQL-HAB − DQL-EPS difference) holds; one significantly beyond it does not hold; else "
                      "inconclusive", parts,
                      {"table_iv": [slim(data.table_iv.get(("vql", k))) for k in NULL_KEYS], "equivalence": results},
                      verdict=v)
    # every TOST must reject for the claim to hold: the intersection-union test needs no correction
    claim["family"] = {"correction": "intersection-union", "tests": len(parts)}
    return claim


def reset_ordering(data: ClaimData) -> dict[str, Any]:
    """(7) Habituation resets: DQL < VQL << MOL."""
    resets = {m: [x for x in (stats.training_value(r, "reset_episodes") for r in data.runs(m, "hab").values())
                  if x is not None] for m in METHODS}
    means = {m: describe(v)["mean"] for m, v in resets.items()}
    parts = [_welch_part("VQL-HAB resets > DQL-HAB resets", resets["vql"], resets["dql"], 1),
             _welch_part("MOL-HAB resets > VQL-HAB resets", resets["mol"], resets["vql"], 1)]
    ratio_mv = means["mol"] / means["vql"] if means["mol"] is not None and means["vql"] else None
    ratio_md = means["mol"] / means["dql"] if means["mol"] is not None and means["dql"] else None
    name = f"MOL/VQL mean resets >= {FAR_RATIO:g}"
    if ratio_mv is None:
        parts.append(_untestable(name, "no data" if means["mol"] is None or means["vql"] is None else "VQL-HAB has no resets"))
    else:
        parts.append({"part": name, "verdict": HOLDS if ratio_mv >= FAR_RATIO else FAILS,
                      "evidence": f"{name}: MOL/VQL = {ratio_mv:.1f}x, MOL/DQL = "
                                  f"{'n/a' if ratio_md is None else f'{ratio_md:.1f}x'}"})
    pm = {m: paper.TABLE_III_RESETS.get(m, (None,))[0] for m in METHODS}
    return make_claim(7, "Habituation resets: DQL < VQL << MOL", "Sec. VI.B (Table III, Fig. 6), VII",
                      f"two directional parts (Welch t on HAB runs' reset episodes, p < 0.05) and a threshold: "
                      f"MOL's mean at least {FAR_RATIO:g}x VQL's", parts,
                      {"means": means, "ratio_mol_vql": ratio_mv, "ratio_mol_dql": ratio_md, "paper_means": pm})


def above_rule_based(data: ClaimData) -> dict[str, Any]:
    """(8) Every learner is above the rule-based controller (first-gaze accuracy and success)."""
    rb = baseline_overall(data.baselines, "rule-based")
    parts = []
    for key in ("first_gaze_accuracy", "success_rate"):
        ref = num(rb.get(key)) if rb else None
        for method, mode in stats.configs_in(data.groups):
            name = f"{label(method, mode)} {METRICS[key]} > rule-based"
            x = data.values(method, mode, key)
            if ref is None or len(x) < 2:
                parts.append(_untestable(name, "no rule-based result" if ref is None else "fewer than two runs"))
                continue
            res = stats.one_sample(x, ref)
            st = describe(x)
            parts.append({"part": name, "verdict": verdict(sign(res["diff"]), res["p"]),
                          "evidence": f"{name}: {fmt_num(st['mean'])} ± {fmt_num(st['sd'])} vs {fmt_num(ref)}; "
                                      f"{stat_text(res)}", **_directional(sign(res["diff"]), res["p"])})
    return make_claim(8, "Every learner is above the rule-based controller (first-gaze accuracy and success)",
                      "Sec. V, VI.B", "directional per configuration and metric, one-sample t against the "
                      "rule-based controller's score, p < 0.05", parts,
                      {"rule_based": {k: num(rb.get(k)) if rb else None for k in ("first_gaze_accuracy", "success_rate")},
                       "paper_rule_based": paper.RULE_BASED_ACCURACY})


def dql_best_transfer(data: ClaimData) -> dict[str, Any]:
    """(9) DQL has the highest transfer score: both DQL configurations above every other."""
    transfer = {(m, mode): data.values(m, mode, "transfer_score") for m, mode in stats.configs_in(data.groups)}
    ranking = sorted(((label(m, mode), describe(v)["mean"]) for (m, mode), v in transfer.items() if v),
                     key=lambda kv: -kv[1])
    parts = []
    for mode in MODES:
        for (m, other_mode), v in transfer.items():
            if m == "dql":
                continue
            parts.append(_welch_part(f"{label('dql', mode)} transfer > {label(m, other_mode)}",
                                     transfer[("dql", mode)], v))
    return make_claim(9, "DQL has the highest transfer score (both DQL configurations above every other)",
                      "Sec. VI.B (Fig. 7), VII", "directional, Welch t per pair of configurations, p < 0.05", parts,
                      {"ranking": [{"config": k, "mean": v} for k, v in ranking],
                       "best": ranking[0][0] if ranking else None})


def dql_far_more_confident(data: ClaimData) -> dict[str, Any]:
    """(10) DQL's confidence is far above the tabular methods' (VQL, MOL)."""
    parts = []
    for mode in MODES:
        for m in ("vql", "mol"):
            for other_mode in MODES:
                parts.append(_welch_part(f"{label('dql', mode)} confidence > {label(m, other_mode)}",
                                         data.values("dql", mode, "confidence"),
                                         data.values(m, other_mode, "confidence"), large_d=True))
    conf_means = {label(m, mode): describe(data.values(m, mode, "confidence"))["mean"]
                  for m, mode in stats.configs_in(data.groups)}
    return make_claim(10, "DQL's confidence is far above the tabular methods' (VQL, MOL)", "Sec. VI.B (Fig. 4)",
                      f"directional (Welch t, p < 0.05) and threshold: Cohen's d >= {LARGE_D:g} for 'far'", parts,
                      {"means": conf_means})


def dql_hab_consistent(data: ClaimData) -> dict[str, Any]:
    """(11) DQL-HAB is more consistent than DQL-EPS: a lower transfer-score SD."""
    te, th = data.values("dql", "eps", "transfer_score"), data.values("dql", "hab", "transfer_score")
    name = "SD of DQL-HAB transfer < SD of DQL-EPS"
    if len(te) < 2 or len(th) < 2:
        part = _untestable(name, "fewer than two runs")
        numbers = {}
    else:
        res = stats.sd_comparison(th, te)
        sd_h, sd_e, p, note = res["sd_a"], res["sd_b"], res["p"], res["note"]
        s = 0 if sd_e == sd_h else (1 if sd_h < sd_e else -1)
        numbers = {"sd_eps": sd_e, "sd_hab": sd_h, "levene_p": p,
                   "sd_steps": {mode: describe(data.values("dql", mode, "avg_steps"))["sd"] for mode in MODES},
                   "sd_confidence": {mode: describe(data.values("dql", mode, "confidence"))["sd"] for mode in MODES}}
        part = {"part": name, "verdict": verdict(s, p),
                "evidence": f"{name}: {sd_h:.4f} vs {sd_e:.4f} (ratio {('n/a' if sd_e == 0 else f'{sd_h / sd_e:.2f}')}); "
                            f"Levene (Brown-Forsythe) {p_equals(p)}" + (f", {note}" if note else ""),
                **_directional(s, p)}
    return make_claim(11, "DQL-HAB is more consistent than DQL-EPS (lower transfer-score SD)", "Sec. VI.B, VII",
                      "directional on the SD, Levene's test (median-centred), p < 0.05", [part], numbers)


def method_matters(data: ClaimData) -> dict[str, Any]:
    """(12) Method selection significantly affects every metric of Table V, in both modes."""
    parts = []
    for row in data.table_v["rows"]:
        if row["metric"] not in paper.TABLE_V:
            continue
        for mode in MODES:
            e = row["modes"][mode]
            name = f"ANOVA {row['name']} ({MODE_NAMES[mode]})"
            if e["p"] is None and e["df_between"] is None:
                parts.append(_untestable(name, e["note"]))
                continue
            ok = e["p"] is not None and e["p"] < ALPHA
            stat = f"F = {e['F']:.2f}, " if e["F"] is not None else ""
            parts.append({"part": name, "verdict": HOLDS if ok else NOT_SIGNIFICANT,
                          "evidence": f"{name}: {stat}{p_equals(e['p'])}" + (f" ({e['note']})" if e["note"] else "")
                                      + f"; paper F = {e['paper']['F']:.2f}, {paper_p(e['paper']['p_text'])}",
                          "p": e["p"], "judge": lambda q: HOLDS if q < ALPHA else NOT_SIGNIFICANT})
    return make_claim(12, "Method selection significantly affects every metric of Table V in both modes",
                      "Sec. VI.B (Table V)", "every one-way ANOVA p < 0.05", parts, {})


#: The claims in the paper's order, each answered from :class:`ClaimData`.
CLAIMS: tuple[Callable[[ClaimData], dict[str, Any]], ...] = (
    dql_perfect_success,
    partial(dql_hab_beats_eps, 2, "avg_steps", False, "DQL-HAB needs fewer steps than DQL-EPS"),
    partial(dql_hab_beats_eps, 3, "confidence", True, "DQL-HAB is more confident than DQL-EPS"),
    partial(dql_hab_beats_eps, 4, "transfer_score", True, "DQL-HAB has a higher transfer score than DQL-EPS"),
    habituation_degrades_mol,
    no_effect_on_vql,
    reset_ordering,
    above_rule_based,
    dql_best_transfer,
    dql_far_more_confident,
    dql_hab_consistent,
    method_matters,
)


def claims(runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None = None, *,
           tables: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every claim of :data:`CLAIMS` with its verdict (rules: module docstring).

    ``tables`` may hold already computed ``table_iv`` / ``table_v`` of the same runs.
    """
    data = ClaimData.of(runs, baselines, tables)
    return [answer(data) for answer in CLAIMS]
