"""Statistics of the ablation study from stored run results (docs/design.md#statistics; paper Sec. V, VI.B, VII).

Input: a list of run results (dicts, as stored in JSON) with ``method``, ``mode``, ``seed``,
``metrics`` (greedy evaluation on the test states, 1,020 episodes at paper scale), ``generalisation`` (fresh held-out
scenes) and ``training`` (reset counts, epsilon per episode, ...), and optionally the study's
``baselines`` (``{"random": {"overall": {...}}, "rule-based": {"overall": {...}}}``, or the
output of :func:`rlbam.evaluation.baselines`, whose ``policies`` entry has that shape).

Every function returns plain dicts and lists of str / int / float / bool / None (JSON-ready; no
NaN or infinity: an undefined statistic is ``None`` and the row's ``note`` says why). The
paper's numbers stand beside ours under a ``paper`` key; they come from :mod:`rlbam.paper`, or,
for Tables IV and V, from the quoted tables below. Nothing else here is a typed-in result.

Conventions
-----------
* SD is the sample SD (ddof = 1); with one run it is undefined (``None``).
* Table IV compares HAB with EPS within a method, runs paired by seed (seeds present in both
  modes with a value for the metric; unpaired runs are left out and counted in the note). Signed
  quantities use the paper's orientation, **EPS - HAB**: the paper's t is positive where EPS is
  higher (MOL success 4.89) and negative where HAB is higher (MOL steps -5.40). So
  ``t = ttest_rel(eps, hab)``, ``mean_diff = mean(eps - hab)``, ``d = (mean_eps - mean_hab) /
  pooled SD`` (pooled SD = sqrt((s_eps^2 + s_hab^2) / 2), the equal-n pooled SD), ``d_z =
  mean_diff / SD(eps - hab)``. The label (N/S/M/L) is on |d| at 0.2 / 0.5 / 0.8. The Holm
  correction runs over every row of the table with a p-value (the whole table is the family).
* Degenerate cases in Table IV: no pairs or one pair -> no test (``t = p = None``); every
  difference zero -> "no variance" (``t = p = d_z = None``; d is 0 when the runs vary but each
  pair is equal, ``None`` when every value is the same); every difference the same non-zero
  value -> t would be infinite, so the exact sign test (``scipy.stats.binomtest``) gives p
  (``test = "sign test"``, ``t = d_z = None``) and the row joins the Holm family.
* Seeds for 80 % power: for every row not significant after Holm (so every non-significant DQL
  effect), ``TTestPower().solve_power(effect_size=|d_z|, alpha=0.05, power=0.8,
  alternative="two-sided")``, rounded up, at least 2; ``None`` when d_z is 0 or undefined. Where
  the solver fails for a very large d_z, the smallest n in 2..10 whose power reaches 80 %.
* Table V: ``f_oneway`` across the methods with data, within a mode. Fewer than two methods ->
  no test; every run equal -> "no variance"; no variance within any method but different
  methods -> F infinite, so the Kruskal-Wallis test gives p (``test = "Kruskal-Wallis"``).

Verdict rules of :func:`claims`
-------------------------------
Each claim has ``verdict`` in ``"holds"``, ``"does not hold"``, ``"not significant"`` and, where
the data needed are missing (a method or mode absent, fewer than two runs), ``"not testable"``.

* A directional claim (A better than B) **holds** when the observed difference is in the
  claimed direction and significant; it **does not hold** when the difference is in the
  opposite direction and significant; otherwise (not significant in either direction, or no
  difference at all) it is **not significant**, and the evidence says which way the data lean.
  Significance: Holm-adjusted p < 0.05 for claims tested in Table IV (HAB vs EPS within a
  method, paired); plain p < 0.05 otherwise (Welch's t-test between configurations, a one-sample
  t-test against a baseline's single score, Levene's test for variances). Where a t statistic
  would be infinite (no variance), its rank or sign counterpart gives p (Mann-Whitney U,
  sign test).
* A threshold claim **holds** when the threshold is met and **does not hold** otherwise: (1) every
  DQL test episode succeeds in both modes; the ratio in (7) ("<<": MOL's mean resets at least
  10 x VQL's, which with DQL < VQL also puts MOL at least 10 x DQL); "far above" in (10): a large
  effect, Cohen's d >= 0.8, on top of a significant difference.
* A compound claim combines its parts: "does not hold" if any part does not hold, else "not
  testable" if any part is not testable, else "not significant" if any part is not
  significant, else "holds".
* The null claim (6), habituation has no effect on VQL (steps, confidence, transfer, the metrics
  of Table IV's VQL rows): "does not hold" if any of them differs significantly (Holm);
  "holds" if none does and every |d| < 0.2 (negligible, the paper's own criterion); "not
  significant" if none does but some |d| >= 0.2 (no evidence of an effect, but effects of a
  size these seeds cannot exclude).
* (12) the ANOVA claim (method matters for every metric of Table V in both modes): "holds" when
  every test is significant, "not significant" otherwise.

The claims: (1) DQL 100 % success in both modes; (2)-(4) DQL-HAB beats DQL-EPS on steps
(fewer), confidence, transfer score (Table IV rows, Holm); (5) habituation degrades MOL:
success lower, steps higher, transfer lower under HAB (three Table IV parts); (6) no effect of
habituation on VQL; (7) HAB resets DQL < VQL << MOL (Welch on reset episodes, ratio MOL/VQL >=
10); (8) every configuration above this study's rule-based controller on first-gaze accuracy
and success (one-sample t against its single score); (9) both DQL configurations above every
VQL and MOL configuration on transfer score (Welch); (10) DQL's confidence far above VQL's and
MOL's (Welch and d >= 0.8); (11) DQL-HAB's transfer-score SD below DQL-EPS's (Levene); (12)
Table V's ANOVAs all significant. The Holm family of (2)-(6) is all of Table IV: every metric
of :data:`METRICS` for every method, so it is larger than the paper's nine rows.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.power import TTestPower

from rlbam import paper
from rlbam.agents.registry import STUDY_METHODS

METHODS = STUDY_METHODS
MODES = ("eps", "hab")
METHOD_NAMES = {"dql": "DQL", "vql": "VQL", "mol": "MOL"}
METHOD_LONG_NAMES = {"dql": "Deep Q-Learning", "vql": "Vanilla Q-Learning", "mol": "Multi-Objective QL"}
MODE_NAMES = {"eps": "EPS", "hab": "HAB", "ahab": "AHAB"}

#: Metric keys in display order, with display names.
METRICS: dict[str, str] = {
    "success_rate": "Success rate",
    "first_gaze_accuracy": "First-gaze accuracy",
    "avg_steps": "Avg steps",
    "confidence": "Softmax confidence",
    "q_margin": "Q-margin",
    "certainty": "Action certainty",
    "transfer_score": "Transfer score",
    "normalised_reward": "Normalised reward",
    "gen_first_gaze_accuracy": "Generalisation first-gaze accuracy",
}
#: Table II also shows these, taken from training: the paper does not say whether its step
#: figures are test or training episode lengths, so both are shown. Not in Table IV's family.
TRAINING_METRICS: dict[str, str] = {"train_mean_steps": "Training episode length"}
#: Where a metric lives in a run result: (section, key).
METRIC_SOURCES = {key: ("metrics", key) for key in METRICS}
METRIC_SOURCES["gen_first_gaze_accuracy"] = ("generalisation", "first_gaze_accuracy")
METRIC_SOURCES["train_mean_steps"] = ("training", "mean_steps")
#: Metrics where lower is better.
LOWER_IS_BETTER = frozenset({"avg_steps"})
#: Decimals for display.
DECIMALS = {
    "success_rate": 3, "first_gaze_accuracy": 3, "avg_steps": 2, "confidence": 3, "q_margin": 2,
    "certainty": 3, "transfer_score": 3, "normalised_reward": 3, "gen_first_gaze_accuracy": 3,
    "train_mean_steps": 2,
}
#: Our metric key -> the key of ``paper.TABLE_II``.
PAPER_TABLE_II_KEYS = {
    "success_rate": "success", "avg_steps": "steps", "confidence": "confidence",
    "q_margin": "margin", "transfer_score": "transfer",
}

ALPHA = 0.05
POWER = 0.80
EFFECT_LABELS = ((0.8, "L"), (0.5, "M"), (0.2, "S"))  # |d| thresholds; below 0.2: N
FAR_RATIO = 10.0  # "<<" in claim (7)
LARGE_D = 0.8  # "far above" in claim (10)

HOLDS, FAILS, NOT_SIGNIFICANT, NOT_TESTABLE = "holds", "does not hold", "not significant", "not testable"


# ----------------------------------------------------------------------------- basics


def _num(value: Any) -> float | None:
    """A finite float, or None (None, NaN, infinity, non-numbers)."""
    if value is None:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _seed_key(seed: Any) -> tuple[int, Any]:
    return (0, seed) if isinstance(seed, (int, float)) else (1, str(seed))


def label(method: str, mode: str) -> str:
    """``DQL-HAB`` etc."""
    return f"{METHOD_NAMES.get(method, method.upper())}-{MODE_NAMES.get(mode, mode.upper())}"


def effect_label(d: float | None) -> str | None:
    """N / S / M / L on |d| at 0.2 / 0.5 / 0.8; None for an undefined d."""
    if d is None:
        return None
    for bound, name in EFFECT_LABELS:
        if abs(d) >= bound:
            return name
    return "N"


def describe(values: Iterable[float | None]) -> dict[str, Any]:
    """n, mean, SD (ddof=1), min, max of the defined values."""
    xs = [x for x in (_num(v) for v in values) if x is not None]
    n = len(xs)
    if not n:
        return {"n": 0, "mean": None, "sd": None, "min": None, "max": None}
    arr = np.asarray(xs, dtype=float)
    return {
        "n": n,
        "mean": float(arr.mean()),
        "sd": float(arr.std(ddof=1)) if n >= 2 else None,
        "min": float(arr.min()),
        "max": float(arr.max()),
    }


def ci95(values: Iterable[float | None]) -> tuple[float | None, float | None]:
    """t-based 95 % CI of the mean (``scipy.stats.t.interval``); (None, None) with < 2 values.

    With no spread (SD 0) the interval is the mean itself.
    """
    xs = np.asarray([x for x in (_num(v) for v in values) if x is not None], dtype=float)
    if xs.size < 2:
        return (None, None)
    if _is_constant(xs):
        return (float(xs[0]), float(xs[0]))
    mean = float(xs.mean())
    sem = float(sps.sem(xs))
    lo, hi = sps.t.interval(0.95, xs.size - 1, loc=mean, scale=sem)
    return (float(lo), float(hi))


def _is_constant(arr: np.ndarray) -> bool:
    scale = max(1.0, float(np.max(np.abs(arr)))) if arr.size else 1.0
    return bool(arr.size and np.ptp(arr) <= 1e-12 * scale)


def _quiet(fn, *args, **kwargs):
    # record=True: statsmodels re-enables its ConvergenceWarning inside the solver, so only
    # capturing (not filtering) keeps degenerate cases quiet; the row's note says what happened.
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


# ----------------------------------------------------------------------------- runs


def _baseline_overall(baselines: Mapping[str, Any] | None, name: str) -> dict[str, Any] | None:
    if not baselines:
        return None
    policies = baselines.get("policies", baselines)
    entry = policies.get(name) if isinstance(policies, Mapping) else None
    if not isinstance(entry, Mapping):
        return None
    overall = entry.get("overall", entry)
    return dict(overall) if isinstance(overall, Mapping) else None


def check_runs(runs: Iterable[Mapping[str, Any]]) -> list[str]:
    """Problems with the run set, in words: duplicates, runs without method/mode/metrics."""
    issues: list[str] = []
    seen: set[tuple[str, str, Any]] = set()
    for k, run in enumerate(runs):
        method, mode = str(run.get("method", "")).lower(), str(run.get("mode", "")).lower()
        if not method or not mode:
            issues.append(f"run #{k} has no method or mode: left out")
            continue
        key = (method, mode, run.get("seed"))
        if key in seen:
            issues.append(f"{label(method, mode)} seed {run.get('seed')!r} appears more than once: the first is used")
        seen.add(key)
        if not isinstance(run.get("metrics"), Mapping):
            issues.append(f"{label(method, mode)} seed {run.get('seed')!r} has no metrics")
    return issues


def group_runs(runs: Iterable[Mapping[str, Any]]) -> dict[tuple[str, str], dict[Any, Mapping[str, Any]]]:
    """{(method, mode): {seed: run}}, method and mode lower-cased; the first of duplicates wins."""
    groups: dict[tuple[str, str], dict[Any, Mapping[str, Any]]] = {}
    for run in runs:
        method, mode = str(run.get("method", "")).lower(), str(run.get("mode", "")).lower()
        if not method or not mode:
            continue
        groups.setdefault((method, mode), {}).setdefault(run.get("seed"), run)
    for key, by_seed in groups.items():
        groups[key] = dict(sorted(by_seed.items(), key=lambda kv: _seed_key(kv[0])))
    return groups


def methods_in(groups: Mapping[tuple[str, str], Any]) -> list[str]:
    """The canonical methods, then any other method present, in order of appearance."""
    extra = [m for m, _ in groups if m not in METHODS]
    return list(METHODS) + list(dict.fromkeys(extra))


def configs_in(groups: Mapping[tuple[str, str], Any]) -> list[tuple[str, str]]:
    """Every canonical (method, mode) of the grid, then any other configuration present."""
    grid = [(m, mode) for m in METHODS for mode in MODES]
    return grid + [k for k in groups if k not in grid]


def metric_value(run: Mapping[str, Any], key: str) -> float | None:
    """A run's value for a metric key of :data:`METRICS` (None when absent or undefined)."""
    section, name = METRIC_SOURCES.get(key, ("metrics", key))
    block = run.get(section)
    return _num(block.get(name)) if isinstance(block, Mapping) else None


def training_value(run: Mapping[str, Any], key: str) -> float | None:
    """A number from a run record's ``training`` block (rlbam.run_record.TrainingRecord), None when absent."""
    block = run.get("training")
    return _num(block.get(key)) if isinstance(block, Mapping) else None


def training_series(run: Mapping[str, Any], key: str) -> list[Any]:
    """A per-episode list from a run record's ``training`` block; [] when absent."""
    block = run.get("training")
    value = block.get(key) if isinstance(block, Mapping) else None
    return value if isinstance(value, list) else []


def series(by_seed: Mapping[Any, Mapping[str, Any]], key: str,
           value: Callable[[Mapping[str, Any], str], float | None] | None = None) -> dict[Any, float]:
    """{seed: value} of a metric over runs, leaving out runs where it is undefined; ``value``
    reads a run's value of ``key`` (default :func:`metric_value`)."""
    read = value or metric_value
    out = {}
    for seed, run in by_seed.items():
        v = read(run, key)
        if v is not None:
            out[seed] = v
    return out


def _paper_ii(method: str, mode: str, key: str) -> float | None:
    pkey = PAPER_TABLE_II_KEYS.get(key)
    return paper.TABLE_II.get((method, mode), {}).get(pkey) if pkey else None


# ----------------------------------------------------------------------------- Table II


def table_ii(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Mean +- SD (ddof=1) of every metric per method x mode, with n and the paper's mean."""
    groups = group_runs(runs)
    rows = []
    for method, mode in configs_in(groups):
        by_seed = groups.get((method, mode), {})
        values = {}
        for key in {**METRICS, **TRAINING_METRICS}:
            entry = describe(series(by_seed, key).values())
            entry["paper"] = _paper_ii(method, mode, key)
            values[key] = entry
        notes = []
        if not by_seed:
            notes.append("no runs")
        elif len(by_seed) == 1:
            notes.append("one run: SD undefined")
        undefined = [METRICS.get(k) or TRAINING_METRICS[k] for k, v in values.items() if by_seed and v["n"] < len(by_seed)]
        if undefined:
            notes.append("undefined in some runs: " + ", ".join(undefined))
        rows.append({
            "method": method, "mode": mode, "label": label(method, mode), "n": len(by_seed),
            "seeds": list(by_seed), "values": values, "note": "; ".join(notes) or None,
        })
    return {"metrics": [{"key": k, "name": v} for k, v in {**METRICS, **TRAINING_METRICS}.items()], "rows": rows}


# ----------------------------------------------------------------------------- Table III


def table_iii(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """HAB runs' habituation resets per run, per method, beside the paper's Table III."""
    groups = group_runs(runs)
    rows = []
    for method in methods_in(groups):
        by_seed = groups.get((method, "hab"), {})
        per_run = {k: [training_value(r, k) for r in by_seed.values()]
                   for k in ("reset_episodes", "reset_episodes_test", "reset_episodes_fresh", "total_resets")}
        shares = []
        for run in by_seed.values():
            resets, episodes = training_value(run, "reset_episodes"), training_value(run, "episodes")
            shares.append(resets / episodes if resets is not None and episodes else None)
        pmean, psd = paper.TABLE_III_RESETS.get(method, (None, None))
        rows.append({
            "method": method, "name": METHOD_NAMES.get(method, method.upper()), "n": len(by_seed),
            "reset_episodes": describe(per_run["reset_episodes"]),
            "reset_episodes_test": describe(per_run["reset_episodes_test"]),
            "reset_episodes_fresh": describe(per_run["reset_episodes_fresh"]),
            "total_resets": describe(per_run["total_resets"]),
            "share": describe(shares),
            "ratio_to_dql": None,
            "paper": {"mean": pmean, "sd": psd, "ratio_to_dql": None,
                      "share": pmean / paper.TRAINING_EPISODES if pmean is not None else None},
            "note": "no HAB runs" if not by_seed else None,
        })
    dql = next((r for r in rows if r["method"] == "dql"), None)
    dql_mean = dql["reset_episodes"]["mean"] if dql else None
    pdql = paper.TABLE_III_RESETS.get("dql", (None,))[0]
    for row in rows:
        mean = row["reset_episodes"]["mean"]
        if mean is not None and dql_mean:
            row["ratio_to_dql"] = mean / dql_mean
        elif mean is not None:
            why = "no DQL-HAB runs" if dql_mean is None else "DQL-HAB has no resets"
            row["note"] = "; ".join(filter(None, [row["note"], f"ratio undefined: {why}"]))
        if row["paper"]["mean"] is not None and pdql:
            row["paper"]["ratio_to_dql"] = row["paper"]["mean"] / pdql
    return {"mode": "hab", "rows": rows}


# ----------------------------------------------------------------------------- Table IV


def cohens_d(a: Sequence[float], b: Sequence[float]) -> float | None:
    """(mean a - mean b) / pooled SD (ddof=1 within groups); None when undefined (n < 2, SD 0)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or b.size < 2:
        return None
    pooled = math.sqrt(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2))
    diff = float(a.mean() - b.mean())
    if pooled == 0.0:
        return None
    return diff / pooled


def seeds_for_power(d_z: float | None, alpha: float = ALPHA, power: float = POWER) -> tuple[int | None, str | None]:
    """Pairs needed for ``power`` at two-sided ``alpha`` with effect d_z (paired t); why if None."""
    if d_z is None:
        return None, "d_z undefined"
    if d_z == 0.0:
        return None, "d_z = 0: no number of seeds suffices"
    effect = abs(d_z)
    solver = TTestPower()
    n = _quiet(solver.solve_power, effect_size=effect, nobs=None, alpha=alpha, power=power, alternative="two-sided")
    n = _num(np.asarray(n, dtype=float).ravel()[0]) if n is not None else None
    if n is not None and n > 0:
        return max(2, math.ceil(n)), None
    for k in range(2, 11):  # the solver fails for very large effects: power at small n
        pk = _num(_quiet(solver.power, effect_size=effect, nobs=k, alpha=alpha, alternative="two-sided"))
        if pk is not None and pk >= power:
            return k, "solver failed; smallest n reaching the power"
    return None, "power solver failed"


def paired_comparison(eps: Mapping[Any, float], hab: Mapping[Any, float]) -> dict[str, Any]:
    """HAB vs EPS, runs paired by seed; signed statistics as EPS - HAB (see module docstring)."""
    seeds = sorted(set(eps) & set(hab), key=_seed_key)
    unpaired = len(set(eps) ^ set(hab))
    a = np.asarray([eps[s] for s in seeds], dtype=float)
    b = np.asarray([hab[s] for s in seeds], dtype=float)
    n = len(seeds)
    de, dh = describe(a), describe(b)
    row: dict[str, Any] = {
        "n_pairs": n, "seeds": seeds, "mean_eps": de["mean"], "sd_eps": de["sd"],
        "mean_hab": dh["mean"], "sd_hab": dh["sd"], "mean_diff": None, "sd_diff": None,
        "test": None, "t": None, "df": None, "p": None, "d": None, "d_label": None, "d_z": None,
    }
    notes = []
    if unpaired:
        notes.append(f"{unpaired} unpaired run(s) left out")
    if n == 0:
        why = "no EPS runs" if not eps else "no HAB runs" if not hab else "no seed in both modes"
        row["note"] = "; ".join([f"no pairs ({why})"] + notes)
        return row
    diff = a - b
    row["mean_diff"] = float(diff.mean())
    if n < 2:
        row["note"] = "; ".join(["one pair: no test"] + notes)
        return row
    row["sd_diff"] = float(diff.std(ddof=1))
    d = cohens_d(a, b)
    row["d"], row["d_label"] = d, effect_label(d)
    zero = _is_constant(diff) and abs(float(diff[0])) <= 1e-12 * max(1.0, float(np.max(np.abs(a))))
    if zero:
        row["mean_diff"] = 0.0
        notes.append("no variance: every pair equal, t undefined")
        if d is None:  # pooled SD 0 and no difference: every value the same
            notes.append("every value equal: d undefined")
    elif _is_constant(diff):
        k = int(np.sum(diff > 0))
        row["test"], row["p"] = "sign test", float(sps.binomtest(k, n, 0.5).pvalue)
        notes.append("every pair differs by the same amount: t infinite, exact sign test")
        if d is None:
            notes.append("no variance within either mode: d infinite")
    else:
        res = _quiet(sps.ttest_rel, a, b)
        row["test"], row["t"], row["df"], row["p"] = "paired t", _num(res.statistic), n - 1, _num(res.pvalue)
        row["d_z"] = float(diff.mean() / diff.std(ddof=1))
    row["note"] = "; ".join(notes) or None
    return row


def table_iv(runs: Sequence[Mapping[str, Any]], metrics: Iterable[str] | None = None) -> dict[str, Any]:
    """Per method, HAB vs EPS on each metric: paired t, p, Holm-adjusted p, d, d_z, power."""
    groups = group_runs(runs)
    keys = list(metrics) if metrics is not None else list(METRICS)
    rows = []
    for method in methods_in(groups):
        eps, hab = groups.get((method, "eps"), {}), groups.get((method, "hab"), {})
        if not eps and not hab:
            for key in keys:
                rows.append({"method": method, "metric": key, "name": METRICS.get(key, key),
                             **paired_comparison({}, {}), "note": "no runs of this method"})
            continue
        for key in keys:
            row = {"method": method, "metric": key, "name": METRICS.get(key, key)}
            row.update(paired_comparison(series(eps, key), series(hab, key)))
            rows.append(row)
    tested = [i for i, r in enumerate(rows) if r["p"] is not None]
    adjusted = multipletests([rows[i]["p"] for i in tested], alpha=ALPHA, method="holm")[1] if tested else []
    for row in rows:
        row["p_holm"], row["significant"] = None, False
    for i, p_adj in zip(tested, adjusted):
        rows[i]["p_holm"] = float(p_adj)
        rows[i]["significant"] = bool(p_adj < ALPHA)
    for row in rows:
        row["seeds_for_80_power"], row["power_note"] = None, None
        if row["p"] is not None and not row["significant"]:
            row["seeds_for_80_power"], row["power_note"] = seeds_for_power(row["d_z"])
        row["paper"] = paper.TABLE_IV.get((row["method"], row["metric"]))
    return {"orientation": "EPS - HAB", "correction": "holm", "alpha": ALPHA, "family_size": len(tested), "rows": rows}


# ----------------------------------------------------------------------------- Table V


def anova(groups: Mapping[str, Sequence[float]]) -> dict[str, Any]:
    """One-way ANOVA (``scipy.stats.f_oneway``) across the groups with data, degenerate-safe."""
    present = {k: np.asarray(v, dtype=float) for k, v in groups.items() if len(v)}
    missing = [k for k, v in groups.items() if not len(v)]
    out: dict[str, Any] = {"test": None, "F": None, "p": None, "df_between": None, "df_within": None,
                           "n": {k: int(v.size) for k, v in present.items()}, "means": {k: float(v.mean()) for k, v in present.items()}}
    notes = [f"no data: {', '.join(METHOD_NAMES.get(m, m) for m in missing)}"] if missing else []
    total = sum(v.size for v in present.values())
    if len(present) < 2:
        out["note"] = "; ".join(["fewer than two methods with data"] + notes)
        return out
    if total - len(present) < 1:
        out["note"] = "; ".join(["one run per method: no within-method degrees of freedom"] + notes)
        return out
    out["df_between"], out["df_within"] = len(present) - 1, total - len(present)
    within = sum(float(((v - v.mean()) ** 2).sum()) for v in present.values())
    everything = np.concatenate(list(present.values()))
    if _is_constant(everything):
        notes.insert(0, "no variance: every run equal")
    elif within <= 1e-24 * max(1.0, float(np.max(np.abs(everything)))) ** 2:
        res = _quiet(sps.kruskal, *present.values())
        out["test"], out["p"] = "Kruskal-Wallis", _num(res.pvalue)
        notes.insert(0, "no variance within methods: F infinite, Kruskal-Wallis p")
    else:
        res = _quiet(sps.f_oneway, *present.values())
        out["test"], out["F"], out["p"] = "one-way ANOVA", _num(res.statistic), _num(res.pvalue)
    out["note"] = "; ".join(notes) or None
    return out


def table_v(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One-way ANOVA across methods within each mode, per metric, beside the paper's Table V."""
    groups = group_runs(runs)
    methods = methods_in(groups)
    rows = []
    for key in METRICS:
        modes = {}
        for mode in MODES:
            data = {m: list(series(groups.get((m, mode), {}), key).values()) for m in methods
                    if m in METHODS or (m, mode) in groups}
            entry = anova(data)
            entry["paper"] = paper.TABLE_V.get(key, {}).get(mode)
            modes[mode] = entry
        rows.append({"metric": key, "name": METRICS[key], "modes": modes})
    return {"rows": rows}


# ----------------------------------------------------------------------------- baselines


#: The baselines' names, and the paper's first-gaze figure each is compared with.
BASELINES: dict[str, float | None] = {"random": paper.RANDOM_ACCURACY, "rule-based": paper.RULE_BASED_ACCURACY,
                                      "rule-based-s": None}


def _baseline_block(baselines: Mapping[str, Any] | None, name: str, block: str) -> dict[str, Any] | None:
    """A baseline's ``stress`` (or other) summary block, None when absent."""
    policies = (baselines or {}).get("policies", baselines or {})
    entry = policies.get(name) if isinstance(policies, Mapping) else None
    found = entry.get(block) if isinstance(entry, Mapping) else None
    return dict(found) if isinstance(found, Mapping) else None


def baselines_table(baselines: Mapping[str, Any] | None) -> dict[str, Any]:
    """Random and both rule-based controllers beside the paper's 12.5 % and 94.2 % (first-gaze
    sense), on the test set and on the stress set."""
    rows = []
    for name, quoted in BASELINES.items():
        overall = _baseline_overall(baselines, name)
        if overall is None and name == "rule-based-s":
            continue  # results made before the second controller existed
        row = {"policy": name, "paper": quoted, "note": None}
        for key in ("first_gaze_accuracy", "success_rate", "avg_steps", "transfer_score"):
            row[key] = _num(overall.get(key)) if overall else None
        row["stuck"] = overall.get("stuck") if overall else None
        row["episodes"] = overall.get("episodes") if overall else None
        stress = (_baseline_block(baselines, name, "stress") or {}).get("overall") or {}
        row["stress_first_gaze_accuracy"] = _num(stress.get("first_gaze_accuracy"))
        if overall is None:
            row["note"] = "no baseline results"
        rows.append(row)
    return {"rows": rows}


def stress_table(runs: Sequence[Mapping[str, Any]], baselines: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """First-gaze accuracy on the stress set per deciding factor: every configuration (mean +- SD
    over seeds) and the baselines (one evaluation each)."""
    from rlbam.data import DECIDERS, load_test_states

    groups = group_runs(runs)
    factors = ["overall", *DECIDERS]

    def value(block: Mapping[str, Any] | None, factor: str) -> float | None:
        if not isinstance(block, Mapping):
            return None
        rates = block.get("overall") if factor == "overall" else (block.get("by_decided_by") or {}).get(factor)
        return _num(rates.get("first_gaze_accuracy")) if isinstance(rates, Mapping) else None

    rows = []
    for method, mode in configs_in(groups):
        by_seed = groups.get((method, mode), {})
        if not by_seed:
            continue
        rows.append({"label": label(method, mode), "n": len(by_seed),
                     "values": {f: describe(value(r.get("stress"), f) for r in by_seed.values()) for f in factors}})
    for name in BASELINES:
        block = _baseline_block(baselines, name, "stress")
        if block is not None:
            rows.append({"label": name, "n": 1, "values": {f: describe([value(block, f)]) for f in factors}})
    states = load_test_states(name="stress")
    counts = {f: sum(s.decided_by == f for s in states) for f in DECIDERS}
    return {"factors": factors, "states": counts, "rows": rows}


# ----------------------------------------------------------------------------- claims


def _verdict(sign: int | None, p: float | None, alpha: float = ALPHA) -> str:
    """sign +1: claimed direction, -1: opposite, 0: no difference, None: not testable."""
    if sign is None:
        return NOT_TESTABLE
    if p is None or p >= alpha or sign == 0:
        return NOT_SIGNIFICANT
    return HOLDS if sign > 0 else FAILS


def _combine(verdicts: Iterable[str]) -> str:
    vs = list(verdicts)
    for v in (FAILS, NOT_TESTABLE, NOT_SIGNIFICANT):
        if v in vs:
            return v
    return HOLDS if vs else NOT_TESTABLE


def _sign(x: float | None) -> int | None:
    if x is None:
        return None
    return 0 if x == 0 else (1 if x > 0 else -1)


def _f(x: Any, digits: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    x = float(x)
    if x != 0 and abs(x) < 0.5 * 10 ** (-digits):  # too small for the fixed decimals: 2 significant digits
        return f"{x:.2g}"
    return f"{x:.{digits}f}"


def _fp(p: float | None) -> str:
    """A p-value for display: 0.123, < 0.001, n/a."""
    if p is None:
        return "n/a"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _peq(p: float | None, name: str = "p") -> str:
    """``p = 0.123`` / ``p < 0.001`` / ``p = n/a``."""
    text = _fp(p)
    return f"{name} {text}" if text.startswith("<") else f"{name} = {text}"


def _ppaper(text: str) -> str:
    """The paper's printed p: ``p = 0.032`` / ``p < 0.001``."""
    return f"p {text[0]} {text[1:]}" if text.startswith("<") else f"p = {text}"


def welch(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    """Welch's t-test of mean a vs mean b (diff = a - b), degenerate-safe."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out: dict[str, Any] = {"n_a": int(a.size), "n_b": int(b.size),
                           "mean_a": float(a.mean()) if a.size else None, "mean_b": float(b.mean()) if b.size else None,
                           "diff": None, "test": None, "t": None, "p": None, "d": None, "note": None}
    if a.size < 2 or b.size < 2:
        out["note"] = "fewer than two runs on a side"
        return out
    out["diff"] = float(a.mean() - b.mean())
    out["d"] = cohens_d(a, b)
    if _is_constant(a) and _is_constant(b):
        if abs(out["diff"]) <= 1e-12 * max(1.0, abs(float(a.mean()))):
            out["diff"], out["note"] = 0.0, "no variance: every run equal"
        else:
            res = _quiet(sps.mannwhitneyu, a, b, alternative="two-sided")
            out["test"], out["p"] = "Mann-Whitney U", _num(res.pvalue)
            out["note"] = "no variance within either group: t infinite, Mann-Whitney U"
        return out
    res = _quiet(sps.ttest_ind, a, b, equal_var=False)
    out["test"], out["t"], out["p"] = "Welch t", _num(res.statistic), _num(res.pvalue)
    return out


def one_sample(values: Sequence[float], reference: float) -> dict[str, Any]:
    """One-sample t-test of the runs' mean against a single reference score, degenerate-safe."""
    x = np.asarray(values, dtype=float)
    out: dict[str, Any] = {"n": int(x.size), "mean": float(x.mean()) if x.size else None, "reference": reference,
                           "diff": None, "test": None, "t": None, "p": None, "note": None}
    if x.size < 2:
        out["note"] = "fewer than two runs"
        return out
    d = x - reference
    out["diff"] = float(d.mean())
    if np.all(d == 0):
        out["diff"], out["note"] = 0.0, "every run equal to the reference"
    elif _is_constant(x):
        nz = d[d != 0]
        res = sps.binomtest(int(np.sum(nz > 0)), int(nz.size), 0.5)
        out["test"], out["p"] = "sign test", float(res.pvalue)
        out["note"] = "no variance: t infinite, exact sign test"
    else:
        res = _quiet(sps.ttest_1samp, x, reference)
        out["test"], out["t"], out["p"] = "one-sample t", _num(res.statistic), _num(res.pvalue)
    return out


def _stat_text(r: Mapping[str, Any], holm: bool = False) -> str:
    parts = []
    if r.get("t") is not None:
        parts.append(f"t = {r['t']:.2f}")
    if r.get("p") is not None:
        parts.append(_peq(r["p"]) + (f" (Holm {_fp(r.get('p_holm'))})" if holm else "") + (
            f" [{r['test']}]" if r.get("test") not in (None, "paired t", "Welch t", "one-sample t") else ""))
    if r.get("d") is not None:
        parts.append(f"d = {r['d']:.2f}" + (f" ({r['d_label']})" if r.get("d_label") else ""))
    if r.get("d_z") is not None:
        parts.append(f"d_z = {r['d_z']:.2f}")
    if r.get("note"):
        parts.append(r["note"])
    return ", ".join(parts)


def _iv_part(rows: Mapping[tuple[str, str], Mapping[str, Any]], method: str, key: str, hab_higher: bool) -> dict[str, Any]:
    """A Table IV row as a directional part: HAB higher (or lower) than EPS on ``key``."""
    row = rows.get((method, key))
    name = f"{label(method, 'hab')} {'>' if hab_higher else '<'} {label(method, 'eps')} on {METRICS.get(key, key)}"
    if row is None or row["n_pairs"] < 2:
        why = row["note"] if row else "no runs"
        return {"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable ({why})", "row": row}
    sign = _sign(row["mean_diff"])
    sign = -sign if hab_higher and sign is not None else sign  # mean_diff is EPS - HAB
    verdict = _verdict(sign, row["p_holm"])
    evidence = f"{name}: " + _row_evidence(row, key)
    return {"part": name, "verdict": verdict, "evidence": evidence, "row": row}


def _row_evidence(row: Mapping[str, Any], key: str) -> str:
    d = DECIMALS.get(key, 3)
    lean = "no difference" if row["mean_diff"] == 0 else ("HAB higher" if row["mean_diff"] < 0 else "HAB lower")
    evidence = (f"HAB {_f(row['mean_hab'], d)} ± {_f(row['sd_hab'], d)} vs EPS {_f(row['mean_eps'], d)} ± "
                f"{_f(row['sd_eps'], d)} ({row['n_pairs']} pairs, {lean}); {_stat_text(row, holm=True)}")
    if row.get("paper"):
        pp = row["paper"]
        evidence += f"; paper: t = {pp['t']:.2f}, {_ppaper(pp['p_text'])}, d = {pp['d']:.2f} ({pp['label']})"
    return evidence


def _welch_part(name: str, a: Sequence[float], b: Sequence[float], digits: int = 3, large_d: bool = False) -> dict[str, Any]:
    """Directional part "a > b" by Welch's t (plain p); with ``large_d`` also needs d >= 0.8."""
    res = welch(a, b)
    if res["diff"] is None:
        return {"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable ({res['note']})", "test": res}
    sign = _sign(res["diff"])
    verdict = _verdict(sign, res["p"])
    if large_d and verdict == HOLDS and res["d"] is not None and res["d"] < LARGE_D:
        verdict = FAILS
        res["note"] = "; ".join(filter(None, [res["note"], f"significant but d < {LARGE_D} (not far above)"]))
    sa, sb = describe(a), describe(b)
    evidence = (f"{name}: {_f(sa['mean'], digits)} ± {_f(sa['sd'], digits)} vs {_f(sb['mean'], digits)} ± "
                f"{_f(sb['sd'], digits)}; {_stat_text(res)}")
    return {"part": name, "verdict": verdict, "evidence": evidence, "test": res}


def _claim(cid: int, text: str, source: str, rule: str, parts: list[dict[str, Any]], numbers: dict[str, Any],
           verdict: str | None = None) -> dict[str, Any]:
    return {
        "id": cid, "claim": text, "source": source, "rule": rule,
        "verdict": verdict if verdict is not None else _combine(p["verdict"] for p in parts),
        "evidence": "; ".join(p["evidence"] for p in parts) if parts else "no data",
        "parts": [{"part": p["part"], "verdict": p["verdict"], "evidence": p["evidence"]} for p in parts],
        "numbers": numbers,
    }


def claims(runs: Sequence[Mapping[str, Any]], baselines: Mapping[str, Any] | None = None, *,
           tables: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """The paper's claims (Sec. VI.B, VII), each with a verdict from the data (rules: module doc).

    ``tables`` may hold already computed ``table_iv`` / ``table_v`` of the same runs.
    """
    tables = tables or {}
    groups = group_runs(runs)
    iv = tables.get("table_iv") or table_iv(runs)
    rows = {(r["method"], r["metric"]): r for r in iv["rows"]}
    out: list[dict[str, Any]] = []

    def vals(method: str, mode: str, key: str) -> list[float]:
        return list(series(groups.get((method, mode), {}), key).values())

    # (1) DQL reaches 100 % success in both modes.
    parts, numbers = [], {}
    for mode in MODES:
        by_seed = groups.get(("dql", mode), {})
        name = f"{label('dql', mode)} success = 100 %"
        if not by_seed:
            parts.append({"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable (no runs)"})
            continue
        rates = [metric_value(r, "success_rate") for r in by_seed.values()]
        failed = 0
        for r in by_seed.values():
            m = r.get("metrics") or {}
            stuck = _num(m.get("stuck"))
            if stuck is None and _num(m.get("success_rate")) is not None and _num(m.get("episodes")):
                stuck = round((1 - m["success_rate"]) * m["episodes"])
            failed += int(stuck or 0)
        episodes = sum(int(_num((r.get("metrics") or {}).get("episodes")) or 0) for r in by_seed.values())
        ok = all(x is not None and x >= 1.0 for x in rates) and failed == 0
        st = describe(rates)
        numbers[mode] = {"runs": len(by_seed), "episodes": episodes, "failed_episodes": failed,
                         "mean": st["mean"], "min": st["min"]}
        parts.append({"part": name, "verdict": HOLDS if ok else FAILS,
                      "evidence": f"{name}: {len(by_seed)} runs, {failed} failed of {episodes} test episodes, "
                                  f"mean {_f(st['mean'])}, lowest run {_f(st['min'])}"})
    out.append(_claim(1, "DQL reaches 100 % success in both modes", "Sec. VI.B, VII",
                      "threshold: every DQL test episode in both modes succeeds", parts, numbers))

    # (2)-(4) DQL-HAB beats DQL-EPS on steps, confidence, transfer.
    for cid, key, higher, text in (
        (2, "avg_steps", False, "DQL-HAB needs fewer steps than DQL-EPS"),
        (3, "confidence", True, "DQL-HAB is more confident than DQL-EPS"),
        (4, "transfer_score", True, "DQL-HAB has a higher transfer score than DQL-EPS"),
    ):
        part = _iv_part(rows, "dql", key, hab_higher=higher)
        out.append(_claim(cid, text, "Sec. VI.B (Table IV), VII", "directional, paired by seed, Holm-adjusted p < 0.05",
                          [part], {"table_iv": _slim(part.get("row"))}))

    # (5) Habituation degrades MOL.
    parts = [_iv_part(rows, "mol", "success_rate", hab_higher=False), _iv_part(rows, "mol", "avg_steps", hab_higher=True),
             _iv_part(rows, "mol", "transfer_score", hab_higher=False)]
    out.append(_claim(5, "Habituation degrades MOL: lower success, more steps, lower transfer under HAB",
                      "Sec. VI.B (Table IV), VII", "compound of three directional parts, paired, Holm-adjusted p < 0.05",
                      parts, {"table_iv": [_slim(p.get("row")) for p in parts]}))

    # (6) Habituation has no effect on VQL.
    parts = [_iv_part(rows, "vql", k, hab_higher=True) for k in ("avg_steps", "confidence", "transfer_score")]
    vrows = [p.get("row") for p in parts]
    if any(r is None or r["n_pairs"] < 2 for r in vrows):
        verdict = NOT_TESTABLE
    elif any(r["significant"] for r in vrows):
        verdict = FAILS
    elif all(r["d"] is None and r["mean_diff"] == 0.0 or r["d"] is not None and abs(r["d"]) < 0.2 for r in vrows):
        verdict = HOLDS
    else:
        verdict = NOT_SIGNIFICANT
    for p, r in zip(parts, vrows):  # parts are not directional here: significance and size count
        if r is not None and r["n_pairs"] >= 2:
            p["part"] = f"VQL HAB vs EPS on {r['name']}"
            p["evidence"] = f"{p['part']}: " + _row_evidence(r, r["metric"])
            small = r["d"] is None and r["mean_diff"] == 0.0 or r["d"] is not None and abs(r["d"]) < 0.2
            p["verdict"] = FAILS if r["significant"] else (HOLDS if small else NOT_SIGNIFICANT)
    out.append(_claim(6, "Habituation has no effect on VQL (steps, confidence, transfer)", "Sec. VI.B (Table IV)",
                      "null claim: no Holm-significant difference and every |d| < 0.2", parts,
                      {"table_iv": [_slim(r) for r in vrows]}, verdict=verdict))

    # (7) Resets DQL < VQL << MOL.
    resets = {m: [x for x in (training_value(r, "reset_episodes") for r in groups.get((m, "hab"), {}).values())
                  if x is not None] for m in METHODS}
    means = {m: describe(v)["mean"] for m, v in resets.items()}
    parts = [_welch_part("VQL-HAB resets > DQL-HAB resets", resets["vql"], resets["dql"], 1),
             _welch_part("MOL-HAB resets > VQL-HAB resets", resets["mol"], resets["vql"], 1)]
    ratio_mv = means["mol"] / means["vql"] if means["mol"] is not None and means["vql"] else None
    ratio_md = means["mol"] / means["dql"] if means["mol"] is not None and means["dql"] else None
    name = f"MOL/VQL mean resets >= {FAR_RATIO:g}"
    if ratio_mv is None:
        why = "no data" if means["mol"] is None or means["vql"] is None else "VQL-HAB has no resets"
        parts.append({"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable ({why})"})
    else:
        parts.append({"part": name, "verdict": HOLDS if ratio_mv >= FAR_RATIO else FAILS,
                      "evidence": f"{name}: MOL/VQL = {ratio_mv:.1f}x, MOL/DQL = "
                                  f"{'n/a' if ratio_md is None else f'{ratio_md:.1f}x'}"})
    pm = {m: paper.TABLE_III_RESETS.get(m, (None,))[0] for m in METHODS}
    out.append(_claim(7, "Habituation resets: DQL < VQL << MOL", "Sec. VI.B (Table III, Fig. 6), VII",
                      f"two directional parts (Welch t on HAB runs' reset episodes, p < 0.05) and a threshold: "
                      f"MOL's mean at least {FAR_RATIO:g}x VQL's", parts,
                      {"means": means, "ratio_mol_vql": ratio_mv, "ratio_mol_dql": ratio_md, "paper_means": pm}))

    # (8) All learners above the rule-based controller.
    rb = _baseline_overall(baselines, "rule-based")
    parts = []
    for key in ("first_gaze_accuracy", "success_rate"):
        ref = _num(rb.get(key)) if rb else None
        for method, mode in configs_in(groups):
            name = f"{label(method, mode)} {METRICS[key]} > rule-based"
            x = vals(method, mode, key)
            if ref is None or len(x) < 2:
                why = "no rule-based result" if ref is None else "fewer than two runs"
                parts.append({"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable ({why})"})
                continue
            res = one_sample(x, ref)
            st = describe(x)
            parts.append({"part": name, "verdict": _verdict(_sign(res["diff"]), res["p"]),
                          "evidence": f"{name}: {_f(st['mean'])} ± {_f(st['sd'])} vs {_f(ref)}; {_stat_text(res)}"})
    out.append(_claim(8, "Every learner is above the rule-based controller (first-gaze accuracy and success)",
                      "Sec. V, VI.B", "directional per configuration and metric, one-sample t against the "
                      "rule-based controller's score, p < 0.05", parts,
                      {"rule_based": {k: _num(rb.get(k)) if rb else None for k in ("first_gaze_accuracy", "success_rate")},
                       "paper_rule_based": paper.RULE_BASED_ACCURACY}))

    # (9) DQL has the highest transfer score.
    transfer = {(m, mode): vals(m, mode, "transfer_score") for m, mode in configs_in(groups)}
    ranking = sorted(((label(m, mode), describe(v)["mean"]) for (m, mode), v in transfer.items() if v),
                     key=lambda kv: -kv[1])
    parts = []
    for mode in MODES:
        for (m, other_mode), v in transfer.items():
            if m == "dql":
                continue
            parts.append(_welch_part(f"{label('dql', mode)} transfer > {label(m, other_mode)}",
                                     transfer[("dql", mode)], v))
    out.append(_claim(9, "DQL has the highest transfer score (both DQL configurations above every other)",
                      "Sec. VI.B (Fig. 7), VII", "directional, Welch t per pair of configurations, p < 0.05", parts,
                      {"ranking": [{"config": k, "mean": v} for k, v in ranking],
                       "best": ranking[0][0] if ranking else None}))

    # (10) DQL's confidence far above the tabular methods'.
    parts = []
    for mode in MODES:
        for m in ("vql", "mol"):
            for other_mode in MODES:
                parts.append(_welch_part(f"{label('dql', mode)} confidence > {label(m, other_mode)}",
                                         vals("dql", mode, "confidence"), vals(m, other_mode, "confidence"),
                                         large_d=True))
    conf_means = {label(m, mode): describe(vals(m, mode, "confidence"))["mean"] for m, mode in configs_in(groups)}
    out.append(_claim(10, "DQL's confidence is far above the tabular methods' (VQL, MOL)", "Sec. VI.B (Fig. 4)",
                      f"directional (Welch t, p < 0.05) and threshold: Cohen's d >= {LARGE_D:g} for 'far'", parts,
                      {"means": conf_means}))

    # (11) DQL-HAB has lower variance than DQL-EPS (transfer score SD).
    te, th = vals("dql", "eps", "transfer_score"), vals("dql", "hab", "transfer_score")
    name = "SD of DQL-HAB transfer < SD of DQL-EPS"
    if len(te) < 2 or len(th) < 2:
        part = {"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable (fewer than two runs)"}
        numbers = {}
    else:
        sd_e, sd_h = float(np.std(te, ddof=1)), float(np.std(th, ddof=1))
        if sd_e == 0 and sd_h == 0:
            p, note = None, "no variance in either mode"
        else:
            p, note = _num(_quiet(sps.levene, th, te, center="median").pvalue), None
        sign = 0 if sd_e == sd_h else (1 if sd_h < sd_e else -1)
        numbers = {"sd_eps": sd_e, "sd_hab": sd_h, "levene_p": p,
                   "sd_steps": {mode: describe(vals("dql", mode, "avg_steps"))["sd"] for mode in MODES},
                   "sd_confidence": {mode: describe(vals("dql", mode, "confidence"))["sd"] for mode in MODES}}
        part = {"part": name, "verdict": _verdict(sign, p),
                "evidence": f"{name}: {sd_h:.4f} vs {sd_e:.4f} (ratio {('n/a' if sd_e == 0 else f'{sd_h / sd_e:.2f}')}); "
                            f"Levene (Brown-Forsythe) {_peq(p)}" + (f", {note}" if note else "")}
    out.append(_claim(11, "DQL-HAB is more consistent than DQL-EPS (lower transfer-score SD)", "Sec. VI.B, VII",
                      "directional on the SD, Levene's test (median-centred), p < 0.05", [part], numbers))

    # (12) Method matters on every metric of Table V, in both modes.
    tv = tables.get("table_v") or table_v(runs)
    parts = []
    for row in tv["rows"]:
        if row["metric"] not in paper.TABLE_V:
            continue
        for mode in MODES:
            e = row["modes"][mode]
            name = f"ANOVA {row['name']} ({MODE_NAMES[mode]})"
            if e["p"] is None and e["df_between"] is None:
                parts.append({"part": name, "verdict": NOT_TESTABLE, "evidence": f"{name}: not testable ({e['note']})"})
                continue
            ok = e["p"] is not None and e["p"] < ALPHA
            stat = f"F = {e['F']:.2f}, " if e["F"] is not None else ""
            parts.append({"part": name, "verdict": HOLDS if ok else NOT_SIGNIFICANT,
                          "evidence": f"{name}: {stat}{_peq(e['p'])}" + (f" ({e['note']})" if e["note"] else "")
                                      + f"; paper F = {e['paper']['F']:.2f}, {_ppaper(e['paper']['p_text'])}"})
    out.append(_claim(12, "Method selection significantly affects every metric of Table V in both modes",
                      "Sec. VI.B (Table V)", "every one-way ANOVA p < 0.05", parts, {}))
    return out


def _slim(row: Mapping[str, Any] | None) -> dict[str, Any] | None:
    if row is None:
        return None
    keys = ("method", "metric", "n_pairs", "mean_eps", "sd_eps", "mean_hab", "sd_hab", "mean_diff", "test", "t", "p",
            "p_holm", "d", "d_label", "d_z", "seeds_for_80_power", "note", "paper")
    return {k: row.get(k) for k in keys}


# ----------------------------------------------------------------------------- differences


def differences(runs: Sequence[Mapping[str, Any]], baselines: Mapping[str, Any] | None = None, *,
                tables: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Where our mean differs from the paper's by more than 2 SD (ours) or 10 % (of the paper's).

    Covers Table II's five metrics, Table III's resets and the two baselines (one evaluation
    each: the 10 % rule alone), and rows of Tables IV and V whose significance disagrees with
    the paper's. Each item has ``text``, worded as a finding.
    """
    tables = tables or {}
    found: list[dict[str, Any]] = []

    def check(what: str, ours: float | None, sd: float | None, quoted: float | None, digits: int, n: int) -> None:
        if ours is None or quoted is None:
            return
        diff = ours - quoted
        by_sd = sd is not None and abs(diff) > 2 * sd
        by_rel = abs(diff) > 0.10 * abs(quoted)
        if not (by_sd or by_rel) or diff == 0:
            return
        rel = f"{100 * diff / quoted:+.0f} %" if quoted else "paper 0"
        sds = f", {abs(diff) / sd:.1f} SD" if sd else (", SD 0" if sd == 0 else "")
        spread = f" ± {_f(sd, digits)}" if sd is not None else ""
        found.append({
            "what": what, "ours": ours, "sd": sd, "paper": quoted, "n": n, "rules": [r for r, ok in (("2 SD", by_sd), ("10 %", by_rel)) if ok],
            "text": f"{what}: {_f(ours, digits)}{spread} here (n = {n}) against {_f(quoted, max(digits, _decimals(quoted)))} "
                    f"in the paper ({rel}{sds}): {'higher' if diff > 0 else 'lower'} than the paper reports.",
        })

    for row in (tables.get("table_ii") or table_ii(runs))["rows"]:
        for key in PAPER_TABLE_II_KEYS:
            v = row["values"][key]
            check(f"{row['label']} {METRICS[key].lower()}", v["mean"], v["sd"], v["paper"], DECIMALS[key], v["n"])
    for row in (tables.get("table_iii") or table_iii(runs))["rows"]:
        r = row["reset_episodes"]
        check(f"{row['name']}-HAB habituation resets per run", r["mean"], r["sd"], row["paper"]["mean"], 1, r["n"])
    for row in baselines_table(baselines)["rows"]:
        check(f"{row['policy']} baseline first-gaze accuracy", row["first_gaze_accuracy"], None, row["paper"], 3, 1)
    for row in (tables.get("table_iv") or table_iv(runs))["rows"]:
        pp = row["paper"]
        if not pp or row["n_pairs"] < 2:
            continue
        ours_sig, paper_sig = row["significant"], pp["p"] < ALPHA
        if ours_sig != paper_sig:
            found.append({"what": f"Table IV {label(row['method'], 'hab')} vs EPS {row['name'].lower()}", "rules": ["significance"],
                          "text": f"Table IV, {METHOD_NAMES.get(row['method'], row['method'])} {row['name'].lower()}: "
                                  f"{'significant' if ours_sig else 'not significant'} here ({_peq(row['p_holm'], 'Holm p')}, "
                                  f"d = {_f(row['d'], 2)}) where the paper reports "
                                  f"{'a significant' if paper_sig else 'no significant'} effect ({_ppaper(pp['p_text'])}, d = {pp['d']:.2f})."})
    for row in (tables.get("table_v") or table_v(runs))["rows"]:
        for mode, e in row["modes"].items():
            pp = e["paper"]
            if not pp or e["df_between"] is None:
                continue
            ours_sig = e["p"] is not None and e["p"] < ALPHA
            if ours_sig != (pp["p"] < ALPHA):
                found.append({"what": f"Table V {row['name'].lower()} {mode}", "rules": ["significance"],
                              "text": f"Table V, {row['name'].lower()} ({MODE_NAMES[mode]}): methods "
                                      f"{'differ significantly' if ours_sig else 'do not differ significantly'} here "
                                      f"({_peq(e['p'])}) where the paper reports F = {pp['F']:.2f}, {_ppaper(pp['p_text'])}."})
    return found


def _decimals(x: float) -> int:
    text = repr(float(x))
    return len(text.split(".")[1]) if "." in text and "e" not in text else 0


# ----------------------------------------------------------------------------- all


def summary(runs: Sequence[Mapping[str, Any]], baselines: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Everything above in one JSON-ready dict."""
    runs = list(runs)
    tables = {"table_ii": table_ii(runs), "table_iii": table_iii(runs), "table_iv": table_iv(runs), "table_v": table_v(runs)}
    return {
        "issues": check_runs(runs),
        **tables,
        "baselines": baselines_table(baselines),
        "stress": stress_table(runs, baselines),
        "claims": claims(runs, baselines, tables=tables),
        "differences": differences(runs, baselines, tables=tables),
    }
