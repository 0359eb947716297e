"""Adaptive habituation in the study (docs/design.md#adaptive-habituation): AHAB against EPS and
HAB, the fixed-tau sweep for MOL, and the paper's open question answered with verdicts.

The paper (Sec. VI.B, VII) finds the fixed threshold tau = 10 pathological for MOL and suggests
"increasing it substantially, perhaps to 30-50 steps, or making it adaptive". This module takes
the runs of one protocol -- the grid's (EPS, HAB and AHAB) and the tau sweep's (HAB at a fixed
tau other than the grid's, marked by the run record's ``variant``, e.g. ``tau30``) -- and gives

* :func:`configurations`: mean +- SD per configuration (method x EPS / HAB at each tau / AHAB):
  resets, training success and length, the test metrics, and the tau each ran with;
* :func:`ahab_tests`: AHAB vs EPS and AHAB vs HAB within each method, on every metric of
  Table IV plus the training episode length, training success and (against HAB) the reset
  episodes, runs paired by seed, Holm-corrected over this whole table (its own family; the
  paper's Table IV, HAB vs EPS, is left as it is);
* :func:`sweep_tests`: each swept fixed tau vs EPS and vs the grid's HAB, the same way (its own
  Holm family);
* :func:`questions`: the verdicts, in the rules of :mod:`rlbam.study.claims`.

Orientation: every test here is ``reference - candidate`` (``mean_diff``, t, d), where the
candidate is AHAB (or the swept tau) and the reference EPS or HAB; the test itself is
:func:`rlbam.study.stats.paired_comparison` (paired t, or the sign test when every pair differs
by the same amount), so degenerate cases behave as in Table IV.

Verdict rules of :func:`questions`
----------------------------------
A *better* part (candidate better than reference on a metric: higher, or lower for steps and
resets) holds when the difference is in that direction and Holm p < 0.05, does not hold when it
is significant the other way, else is not significant. A *not worse* part holds unless the
candidate is significantly worse (Holm p < 0.05; "not significantly worse" is all it claims,
and the evidence gives the difference and d). Parts combine as in the paper's claims: any "does
not hold" -> does not hold, else any "not testable", else any "not significant", else holds.

* **Does adaptive tau rescue MOL?** MOL-AHAB has fewer reset episodes than MOL-HAB (better);
  on test success, test steps and training episode length it is not worse than MOL-EPS and not
  worse than MOL-HAB; and on each of those where MOL-HAB is significantly worse than MOL-EPS
  (Table IV's test, with the training episode length added to its family), MOL-AHAB is better
  than MOL-HAB. Where HAB does MOL no significant harm, the numbers say so: there is then
  nothing to rescue on that metric.
* **Does AHAB keep what HAB gives DQL?** On the metrics of the paper's claims (2)-(4) (steps,
  confidence, transfer score) DQL-AHAB is not worse than DQL-HAB, and on each of them where
  DQL-HAB is significantly better than DQL-EPS (Table IV), DQL-AHAB is also better than DQL-EPS.
* **Does a fixed tau of T rescue MOL?** (one per swept tau) the rescue rule above with MOL-HAB at
  tau T as the candidate and the sweep's Holm family.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from statsmodels.stats.multitest import multipletests

from rlbam.files.run_record import RunRecord
from rlbam.learning.exploration import ADAPTIVE_FIELDS
from rlbam.reporting import metrics as metric_table
from rlbam.reporting.numbers import fmt_num
from rlbam.study import claims, stats

#: Metrics compared here: Table IV's, then three from training (the metric table's rows, in its order).
KEYS: dict[str, str] = {m.key: m.label for m in metric_table.TABLE}
LOWER_IS_BETTER = metric_table.LOWER_IS_BETTER
DECIMALS = metric_table.DECIMALS
#: What the rescue question looks at (besides the resets): the paper's "success, steps".
RESCUE_KEYS = ("success_rate", "avg_steps", "train_mean_steps")
#: What HAB gives DQL in the paper (claims 2-4).
KEEP_KEYS = ("avg_steps", "confidence", "transfer_score")
#: Shown in the configurations table, in this order.
TABLE_KEYS = ("reset_episodes", "train_success_rate", "train_mean_steps", "success_rate", "avg_steps",
              "confidence", "transfer_score")


# ----------------------------------------------------------------------------- runs


def is_sweep(run: RunRecord) -> bool:
    """A run of the tau sweep (its record names a ``variant``), not of the grid."""
    return bool(run.variant)


def split_sweep(runs: Iterable[RunRecord]) -> tuple[list[RunRecord], list[RunRecord]]:
    """(the grid's runs, the tau sweep's runs)."""
    grid: list[RunRecord] = []
    sweep: list[RunRecord] = []
    for run in runs:
        (sweep if is_sweep(run) else grid).append(run)
    return grid, sweep


def run_tau(run: RunRecord) -> int | None:
    """The fixed tau a run was configured with (AHAB: its starting tau)."""
    try:
        return int(run.config["train"]["exploration"]["tau"])
    except (KeyError, TypeError, ValueError):
        return None


def value(run: RunRecord, key: str) -> float | None:
    """A run's value for a key of :data:`KEYS` (where the metric table's ``source`` says)."""
    return stats.metric_value(run, key)


def series(by_seed: Mapping[Any, RunRecord], key: str) -> dict[Any, float]:
    """{seed: value} of a key of :data:`KEYS` over runs (stats.series with this module's reader)."""
    return stats.series(by_seed, key, value)


def tau_trace(run: RunRecord) -> dict[str, float | None]:
    """An AHAB run's tau: mean over its episodes, final, highest (None when not recorded)."""
    taus = stats.training_series(run, "thresholds")
    if not taus:
        return {"mean": None, "final": None, "max": None}
    return {"mean": sum(taus) / len(taus), "final": float(taus[-1]), "max": float(max(taus))}


def configurations(grid: Sequence[RunRecord], sweep: Sequence[RunRecord] = ()) -> dict[str, dict[str, Any]]:
    """{label: {method, mode, tau, runs by seed}}: EPS, HAB at the grid's tau, HAB at each swept
    tau, AHAB, per method (those with runs)."""
    groups = stats.group_runs(grid)
    swept: dict[tuple[str, int], dict[Any, RunRecord]] = {}
    for run in sweep:
        tau = run_tau(run)
        if tau is not None:
            swept.setdefault((run.method.lower(), tau), {}).setdefault(run.seed, run)
    out: dict[str, dict[str, Any]] = {}
    for method in stats.methods_in(groups) + sorted({m for m, _ in swept} - set(stats.methods_in(groups))):
        hab = groups.get((method, "hab"), {})
        hab_tau = next((t for t in (run_tau(r) for r in hab.values()) if t is not None), None)
        entries = [("eps", None, groups.get((method, "eps"), {})), ("hab", hab_tau, hab)]
        entries += [("hab", tau, runs) for (m, tau), runs in sorted(swept.items()) if m == method]
        entries.append(("ahab", None, groups.get((method, "ahab"), {})))
        for mode, tau, by_seed in entries:
            if not by_seed:
                continue
            name = stats.label(method, mode) + (f" (tau {tau})" if mode == "hab" and tau is not None else "")
            out[name] = {"method": method, "mode": mode, "tau": tau, "runs": dict(sorted(
                by_seed.items(), key=lambda kv: stats.seed_key(kv[0])))}
    return out


# ----------------------------------------------------------------------------- tables


def describe_configurations(configs: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Mean +- SD of :data:`TABLE_KEYS` per configuration, and the tau it ran with."""
    rows = []
    for name, c in configs.items():
        runs = c["runs"]
        values = {k: stats.describe(series(runs, k).values()) for k in TABLE_KEYS}
        tau: dict[str, Any] = {"fixed": c["tau"] if c["mode"] == "hab" else None}
        if c["mode"] == "ahab":
            traces = [tau_trace(r) for r in runs.values()]
            tau.update({k: stats.describe(t[k] for t in traces) for k in ("mean", "final", "max")})
        rows.append({"label": name, "method": c["method"], "mode": c["mode"], "n": len(runs),
                     "seeds": list(runs), "tau": tau, "values": values})
    return rows


def compare(reference: Mapping[Any, float], candidate: Mapping[Any, float]) -> dict[str, Any]:
    """Candidate vs reference, paired by seed (``reference - candidate``), Table IV's test."""
    row = stats.paired_comparison(reference, candidate)
    out = {k: v for k, v in row.items() if k not in ("mean_eps", "sd_eps", "mean_hab", "sd_hab")}
    out.update(mean_ref=row["mean_eps"], sd_ref=row["sd_eps"], mean_cand=row["mean_hab"], sd_cand=row["sd_hab"])
    if row["n_pairs"] == 0:
        out["note"] = "no pairs (no runs of " + ("the reference" if not reference else "the candidate" if not candidate
                                                 else "a seed in both") + ")"
    return out


def _family(comparisons: list[tuple[str, str, str, Mapping[Any, Any], Mapping[Any, Any], Sequence[str]]]) -> dict[str, Any]:
    """Rows of (method, candidate, reference, their runs, keys) with Holm over every tested row."""
    rows = []
    for method, cand, ref, cand_runs, ref_runs, keys in comparisons:
        for key in keys:
            rows.append({"method": method, "candidate": cand, "reference": ref, "metric": key, "name": KEYS[key],
                         **compare(series(ref_runs, key), series(cand_runs, key))})
    tested = [i for i, r in enumerate(rows) if r["p"] is not None]
    adjusted = multipletests([rows[i]["p"] for i in tested], alpha=stats.ALPHA, method="holm")[1] if tested else []
    for row in rows:
        row["p_holm"], row["significant"] = None, False
    for i, p_adj in zip(tested, adjusted):
        rows[i]["p_holm"], rows[i]["significant"] = float(p_adj), bool(p_adj < stats.ALPHA)
    for row in rows:
        row["seeds_for_80_power"], row["power_note"] = None, None
        if row["p"] is not None and not row["significant"]:
            row["seeds_for_80_power"], row["power_note"] = stats.seeds_for_power(row["d_z"])
    return {"orientation": "reference - candidate", "correction": "holm", "alpha": stats.ALPHA,
            "family_size": len(tested), "rows": rows}


def _keys_against(ref_mode: str) -> list[str]:
    # EPS never resets: a reset comparison against it says nothing
    return [k for k in KEYS if not (k == "reset_episodes" and ref_mode == "eps")]


def reference(configs: Mapping[str, Mapping[str, Any]], method: str, mode: str) -> str | None:
    """The name of a method's EPS configuration, or of its grid HAB (the first HAB listed:
    :func:`configurations` puts the sweep's after it); None when it has no runs."""
    return next((n for n, c in configs.items() if c["method"] == method and c["mode"] == mode), None)


def _comparison(configs: Mapping[str, Mapping[str, Any]], cand: str, ref_mode: str) -> tuple:
    method = configs[cand]["method"]
    ref = reference(configs, method, ref_mode)
    return (method, cand, ref or stats.label(method, ref_mode), configs[cand]["runs"],
            configs[ref]["runs"] if ref else {}, _keys_against(ref_mode))


def ahab_tests(configs: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """AHAB vs EPS and AHAB vs HAB (the grid's tau) per method, one Holm family."""
    return _family([_comparison(configs, cand, ref_mode) for cand, c in configs.items() if c["mode"] == "ahab"
                    for ref_mode in ("eps", "hab")])


def is_swept(configs: Mapping[str, Mapping[str, Any]], name: str) -> bool:
    """A HAB configuration of the tau sweep (not the method's grid HAB)."""
    c = configs[name]
    return c["mode"] == "hab" and reference(configs, c["method"], "hab") != name


def sweep_tests(configs: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Each swept fixed tau vs EPS and vs the grid's HAB, per method, one Holm family."""
    return _family([_comparison(configs, cand, ref_mode) for cand in configs if is_swept(configs, cand)
                    for ref_mode in ("eps", "hab")])


# ----------------------------------------------------------------------------- verdicts


def _find(table: Mapping[str, Any], cand: str, ref: str, key: str) -> Mapping[str, Any] | None:
    return next((r for r in table["rows"] if r["candidate"] == cand and r["reference"] == ref and r["metric"] == key), None)


def _evidence(row: Mapping[str, Any], key: str) -> str:
    d = DECIMALS.get(key, 3)
    f = fmt_num
    return (f"{f(row['mean_cand'], d)} ± {f(row['sd_cand'], d)} vs {f(row['mean_ref'], d)} ± {f(row['sd_ref'], d)} "
            f"({row['n_pairs']} pairs); {claims.stat_text(row, holm=True) or 'no test'}")


def _part(row: Mapping[str, Any] | None, cand: str, ref: str, key: str, kind: str) -> dict[str, Any]:
    """A "better" or "not worse" part from a row of a family (module docstring)."""
    lower = key in LOWER_IS_BETTER
    name = (f"{cand} {'<' if lower else '>'} {ref} on {KEYS[key]}" if kind == "better"
            else f"{cand} not significantly worse than {ref} on {KEYS[key]}")
    if row is None or row["n_pairs"] < 2:
        why = row["note"] if row else "no runs"
        return {"part": name, "verdict": claims.NOT_TESTABLE, "evidence": f"{name}: not testable ({why})"}
    gain = claims.sign(row["mean_diff"])  # reference - candidate: positive when the candidate is lower
    gain = gain if lower or gain is None else -gain  # now positive when the candidate is better
    if kind == "better":
        verdict = claims.verdict(gain, row["p_holm"])
    else:
        verdict = claims.FAILS if row["significant"] and gain is not None and gain < 0 else claims.HOLDS
    return {"part": name, "verdict": verdict, "evidence": f"{name}: {_evidence(row, key)}"}


def _harm_rows(grid: Sequence[RunRecord]) -> dict[tuple[str, str], Mapping[str, Any]]:
    """HAB vs EPS per method: Table IV's test, the training episode length added to its family."""
    iv = stats.table_iv(grid, metrics=list(stats.METRICS) + ["train_mean_steps"])
    return {(r["method"], r["metric"]): r for r in iv["rows"]}


def _hab_effect(row: Mapping[str, Any] | None, key: str) -> int:
    """+1 when HAB is significantly better than EPS on ``key`` (Table IV), -1 worse, 0 neither."""
    if row is None or not row["significant"] or not row["mean_diff"]:
        return 0
    hab_lower = row["mean_diff"] > 0  # EPS - HAB
    return 1 if hab_lower == (key in LOWER_IS_BETTER) else -1


def _rescue(qid: str, text: str, method: str, cand: str, configs: Mapping[str, Any], table: Mapping[str, Any],
            harm: Mapping[tuple[str, str], Mapping[str, Any]], family: str) -> dict[str, Any]:
    eps = stats.label(method, "eps")
    hab = reference(configs, method, "hab") or stats.label(method, "hab")
    parts = [_part(_find(table, cand, hab, "reset_episodes"), cand, hab, "reset_episodes", "better")]
    harmed = []
    for key in RESCUE_KEYS:
        parts.append(_part(_find(table, cand, eps, key), cand, eps, key, "not worse"))
        parts.append(_part(_find(table, cand, hab, key), cand, hab, key, "not worse"))
        if _hab_effect(harm.get((method, key)), key) < 0:
            harmed.append(KEYS[key])
            parts.append(_part(_find(table, cand, hab, key), cand, hab, key, "better"))
    resets = {n: stats.describe(series(configs[n]["runs"], "reset_episodes").values())["mean"]
              for n in (hab, cand) if n in configs}
    share = (1 - resets[cand] / resets[hab]) if resets.get(hab) and resets.get(cand) is not None else None
    numbers = {"harmed_by_hab": harmed, "mean_resets": resets, "resets_removed": share}
    harm_text = (f"{hab} is significantly worse than {eps} (Table IV, Holm) on {', '.join(harmed)}"
                 if harmed else f"{hab} is significantly worse than {eps} on none of {', '.join(KEYS[k] for k in RESCUE_KEYS)} "
                 "(Table IV, Holm): nothing there to rescue")
    rule = (f"fewer reset episodes than {hab}; not significantly worse than {eps} or {hab} on "
            f"{', '.join(KEYS[k] for k in RESCUE_KEYS)}; better than {hab} where {hab} is worse than {eps} "
            f"(paired by seed, Holm over the {family})")
    claim = claims.make_claim(qid, text, "paper Sec. VI.B and VII", rule, parts, numbers)
    claim["context"] = harm_text + (f"; {cand} removes {100 * share:.0f} % of {hab}'s reset episodes" if share is not None else "")
    same = _same_training(configs.get(cand, {}).get("runs", {}), configs.get(eps, {}).get("runs", {}))
    numbers["trained_as_eps"] = same
    if same:
        claim["context"] += (f"; no reset fired in any {cand} run, and its training episodes are those of {eps}, "
                             "seed for seed (a threshold at or above the episode limit never fires)")
    return claim


def _same_training(cand: Mapping[Any, RunRecord], eps: Mapping[Any, RunRecord]) -> bool:
    """Every candidate run has no reset and the same per-episode steps and epsilons as EPS's run of its seed."""
    if not cand or set(cand) - set(eps):
        return False
    for seed, run in cand.items():
        if stats.training_value(run, "reset_episodes") != 0:
            return False
        for key in ("steps", "epsilons"):
            a, b = stats.training_series(run, key), stats.training_series(eps[seed], key)
            if not a or a != b:
                return False
    return True


def _keep(qid: str, configs: Mapping[str, Any], table: Mapping[str, Any],
          harm: Mapping[tuple[str, str], Mapping[str, Any]]) -> dict[str, Any]:
    method = "dql"
    cand, eps = stats.label(method, "ahab"), stats.label(method, "eps")
    hab = reference(configs, method, "hab") or stats.label(method, "hab")
    parts, gains = [], []
    for key in KEEP_KEYS:
        parts.append(_part(_find(table, cand, hab, key), cand, hab, key, "not worse"))
        if _hab_effect(harm.get((method, key)), key) > 0:
            gains.append(KEYS[key])
            parts.append(_part(_find(table, cand, eps, key), cand, eps, key, "better"))
    traces = [tau_trace(r) for r in configs.get(cand, {}).get("runs", {}).values()]
    numbers: dict[str, Any] = {"gains_of_hab": gains,
                               "tau": {k: stats.describe(t[k] for t in traces) for k in ("mean", "final", "max")}}
    rule = (f"not significantly worse than {hab} on {', '.join(KEYS[k] for k in KEEP_KEYS)} (claims 2-4), and "
            f"better than {eps} on each of them where {hab} is (Table IV); paired by seed, Holm over the AHAB family")
    claim = claims.make_claim(qid, "Adaptive tau keeps what habituation gives DQL", "paper Sec. VI.B, claims (2)-(4)",
                         rule, parts, numbers)
    tau = numbers["tau"]["mean"]
    claim["context"] = ((f"{hab} is significantly better than {eps} (Table IV, Holm) on {', '.join(gains)}" if gains
                         else f"{hab} is significantly better than {eps} on none of them (Table IV, Holm)")
                        + (f"; {cand}'s tau averages {tau['mean']:.1f} over training" if tau["mean"] is not None else ""))
    return claim


def questions(grid: Sequence[RunRecord], configs: Mapping[str, Any], ahab: Mapping[str, Any],
              sweep: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The paper's question about habituation's threshold, answered with verdicts (module doc)."""
    harm = _harm_rows(grid)
    out = []
    if stats.label("mol", "ahab") in configs:
        out.append(_rescue("A1", "Adaptive tau rescues MOL", "mol", stats.label("mol", "ahab"), configs, ahab, harm,
                           "AHAB family"))
    if stats.label("dql", "ahab") in configs:
        out.append(_keep("A2", configs, ahab, harm))
    for name, c in configs.items():
        if is_swept(configs, name) and c["method"] == "mol":
            out.append(_rescue(f"T{c['tau']}", f"A fixed tau of {c['tau']} rescues MOL", "mol", name, configs, sweep,
                               harm, "tau-sweep family"))
    return out


def summary(runs: Sequence[RunRecord]) -> dict[str, Any] | None:
    """Everything above for one protocol's runs (grid and sweep); None without AHAB or sweep runs."""
    grid, sweep = split_sweep(runs)
    if not sweep and not any(r.mode.lower() == "ahab" for r in grid):
        return None
    configs = configurations(grid, sweep)
    ahab, swept = ahab_tests(configs), sweep_tests(configs)
    first = next((r for r in grid if r.mode.lower() == "ahab"), None)
    settings = None
    if first is not None:
        exploration = first.config.get("train", {}).get("exploration") or {}
        settings = {k: exploration.get(k) for k in ("tau", *ADAPTIVE_FIELDS)}
    return {
        "settings": settings,
        "configurations": describe_configurations(configs),
        "ahab_tests": ahab,
        "sweep_tests": swept,
        "questions": questions(grid, configs, ahab, swept),
        "sweep_runs": len(sweep),
    }
