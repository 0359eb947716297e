"""Statistics of the ablation study from stored run results (docs/design.md#statistics; paper Sec. V, VI.B, VII).

Input: a list of run records (:class:`rlbam.files.run_record.RunRecord`, as the run store reads
them), read by their fields: ``method``, ``mode``, ``seed``, ``evaluation.metrics`` (greedy
evaluation on the test states, 1,020 episodes at paper scale), ``evaluation.generalisation``
(fresh held-out scenes) and ``training`` (reset counts, epsilon per episode, ...); a metric is
read at its field path in the metric table (:mod:`rlbam.reporting.metrics`). The baselines' tables are in
:mod:`rlbam.study.baselines`.

Every function returns plain dicts and lists of str / int / float / bool / None (JSON-ready; no
NaN or infinity: an undefined statistic is ``None`` and the row's ``note`` says why). The
paper's numbers stand beside ours under a ``paper`` key; they come from :mod:`rlbam.reporting.paper`, or,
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
  correction runs within two families (:mod:`rlbam.study.families`): the paper's own rows of
  its Table IV, and the rows this study adds.
* Degenerate cases in Table IV: no pairs or one pair -> no test (``t = p = None``); every
  difference zero -> "no variance" (``t = p = d_z = None``; d is 0 when the runs vary but each
  pair is equal, ``None`` when every value is the same); every difference the same non-zero
  value -> t would be infinite, so the exact sign test (``scipy.stats.binomtest``) gives p
  (``test = "sign test"``, ``t = d_z = None``) and the row joins the Holm family.
* Seeds for 80 % power: for every row not significant after Holm (so every non-significant DQL
  effect), ``TTestPower().solve_power(effect_size=|d_z|, alpha=0.05, power=0.8,
  alternative="two-sided")``, rounded up, at least 2; ``None`` when d_z is 0 or undefined. Where
  the solver fails for a very large d_z, the smallest n in 2..10 whose power reaches 80 %.
* Between configurations: Welch's t (``ttest_ind(equal_var=False)``), or Mann-Whitney U when
  neither side varies; against a single score, the one-sample t, or the exact sign test when
  the runs do not vary; SDs by Levene's test, median-centred (Brown-Forsythe).
* Table V: ``f_oneway`` across the methods with data, within a mode. Fewer than two methods ->
  no test; every run equal -> "no variance"; no variance within any method but different
  methods -> F infinite, so the Kruskal-Wallis test gives p (``test = "Kruskal-Wallis"``).

The paper's claims and their verdicts, computed from these tables and tests, are in
:mod:`rlbam.study.claims`; where ours differ from the paper's numbers, in
:mod:`rlbam.study.differences`; everything together (``statistics.json``), in
:mod:`rlbam.study.summary`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps
from statsmodels.stats.power import TTestPower

from rlbam.files.run_record import RunRecord, value_at
from rlbam.reporting import metrics as metric_table
from rlbam.reporting import paper
from rlbam.agents.registry import STUDY_METHODS, SpecField
from rlbam.study.families import correct_table_iv

METHODS = STUDY_METHODS
MODES = ("eps", "hab")
#: Display names of every registered learner (the registry's, read live: a learner registered later is in it).
METHOD_NAMES: Mapping[str, str] = SpecField("name")
METHOD_LONG_NAMES: Mapping[str, str] = SpecField("long_name")
MODE_NAMES = {"eps": "EPS", "hab": "HAB", "ahab": "AHAB"}

# The metric table's views (rlbam.reporting.metrics: one row per metric, read here, not redefined).
#: Metric keys in display order, with display names: the test set's scores, Table IV's family.
METRICS: dict[str, str] = metric_table.TESTED
#: Table II also shows these, taken from training: the paper does not say whether its step
#: figures are test or training episode lengths, so both are shown. Not in Table IV's family.
TRAINING_METRICS: dict[str, str] = metric_table.TABLE_II_TRAINING
#: Where a metric lives in a run record: its field path (rlbam.files.run_record.value_at).
METRIC_SOURCES: dict[str, str] = metric_table.SOURCES
#: Metrics where lower is better.
LOWER_IS_BETTER: frozenset[str] = metric_table.LOWER_IS_BETTER
#: Decimals for display.
DECIMALS: dict[str, int] = metric_table.DECIMALS
#: Our metric key -> the key of ``paper.TABLE_II``.
PAPER_TABLE_II_KEYS: dict[str, str] = metric_table.PAPER_KEYS
#: The paper's step count appears to be ours + 1 (docs/design.md#step-counts): its efficiency
#: works out as 1 - steps/50 and it writes "2 steps x 33 ms" for a policy right at once. A
#: comparison of steps with the paper adds this to ours first (like with like).
PAPER_STEP_OFFSET = 1.0


def paper_count(key: str, value: float | None) -> float | None:
    """Our mean of metric ``key`` on the paper's count: steps + :data:`PAPER_STEP_OFFSET`, others as they are."""
    return value + PAPER_STEP_OFFSET if value is not None and key == "avg_steps" else value

ALPHA = 0.05
POWER = 0.80
EFFECT_LABELS = ((0.8, "L"), (0.5, "M"), (0.2, "S"))  # |d| thresholds; below 0.2: N


# ----------------------------------------------------------------------------- basics


def num(value: Any) -> float | None:
    """A finite float, or None (None, NaN, infinity, non-numbers)."""
    if value is None:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def seed_key(seed: Any) -> tuple[int, Any]:
    """Sort key of a run's seed: numbers in order, then any other seed by its text."""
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
    xs = [x for x in (num(v) for v in values) if x is not None]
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
    xs = np.asarray([x for x in (num(v) for v in values) if x is not None], dtype=float)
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



def check_runs(runs: Iterable[RunRecord]) -> list[str]:
    """Problems with the run set, in words: duplicates, runs without method/mode/metrics."""
    issues: list[str] = []
    seen: set[tuple[str, str, Any]] = set()
    for k, run in enumerate(runs):
        method, mode = run.method.lower(), run.mode.lower()
        if not method or not mode:
            issues.append(f"run #{k} has no method or mode: left out")
            continue
        key = (method, mode, run.seed)
        if key in seen:
            issues.append(f"{label(method, mode)} seed {run.seed!r} appears more than once: the first is used")
        seen.add(key)
        if run.evaluation is None or not isinstance(run.evaluation.metrics, Mapping):
            issues.append(f"{label(method, mode)} seed {run.seed!r} has no metrics")
    return issues


def group_runs(runs: Iterable[RunRecord]) -> dict[tuple[str, str], dict[Any, RunRecord]]:
    """{(method, mode): {seed: run}}, method and mode lower-cased; the first of duplicates wins."""
    groups: dict[tuple[str, str], dict[Any, RunRecord]] = {}
    for run in runs:
        method, mode = run.method.lower(), run.mode.lower()
        if not method or not mode:
            continue
        groups.setdefault((method, mode), {}).setdefault(run.seed, run)
    for key, by_seed in groups.items():
        groups[key] = dict(sorted(by_seed.items(), key=lambda kv: seed_key(kv[0])))
    return groups


def methods_in(groups: Mapping[tuple[str, str], Any]) -> list[str]:
    """The canonical methods, then any other method present, in order of appearance."""
    extra = [m for m, _ in groups if m not in METHODS]
    return list(METHODS) + list(dict.fromkeys(extra))


def configs_in(groups: Mapping[tuple[str, str], Any]) -> list[tuple[str, str]]:
    """Every canonical (method, mode) of the grid, then any other configuration present."""
    grid = [(m, mode) for m in METHODS for mode in MODES]
    return grid + [k for k in groups if k not in grid]


def steps_of(block: Mapping[str, Any], name: str, t_max: int = 50) -> float | None:
    """``avg_steps`` / ``avg_steps_success`` of a metrics block. A block scored before steps
    counted failures has no ``avg_steps_success`` and its ``avg_steps`` is the success-only mean;
    the all-episode mean follows from it exactly (a failure is ``t_max`` steps), so stored runs
    of an earlier rlbam are read in today's sense (docs/design.md#step-counts)."""
    if "avg_steps_success" in block or "success_rate" not in block:  # today's block, or nothing to upgrade from
        return num(block.get(name))
    success_only, rate = num(block.get("avg_steps")), num(block.get("success_rate"))
    if name == "avg_steps_success":
        return success_only
    if rate is None:
        return None
    if success_only is None:  # no success at all: every episode ran to the cut
        return float(t_max) if rate == 0 else None
    return rate * success_only + (1.0 - rate) * t_max


def metric_value(run: RunRecord, key: str) -> float | None:
    """A run's value for a metric key of :data:`METRICS`, read at the metric table's field path
    (None when absent or undefined)."""
    path = METRIC_SOURCES.get(key, f"evaluation.metrics.{key}")
    where, name = path.rsplit(".", 1)
    block = value_at(run, where)
    if name in ("avg_steps", "avg_steps_success") and isinstance(block, Mapping):
        t_max = (((run.config.get("train") or {}).get("env") or {}).get("t_max")) or 50
        return steps_of(block, name, int(t_max))
    return num(value_at(block, name))


def scores(run: RunRecord) -> Mapping[str, Any]:
    """A run's scores on the test set (its ``evaluation.metrics``); {} for a run never scored."""
    return run.evaluation.metrics if run.evaluation is not None else {}


def training_value(run: RunRecord, key: str) -> float | None:
    """A number of a run's training totals (a field of rlbam.files.run_record.TrainingRecord), None when absent."""
    return num(value_at(run.training, key))


def training_series(run: RunRecord, key: str) -> list[Any]:
    """A per-episode series of a run's training (a TrainingRecord field); [] when absent."""
    value = value_at(run.training, key)
    return value if isinstance(value, list) else []


def series(by_seed: Mapping[Any, RunRecord], key: str,
           value: Callable[[RunRecord, str], float | None] | None = None) -> dict[Any, float]:
    """{seed: value} of a metric over runs, leaving out runs where it is undefined; ``value``
    reads a run's value of ``key`` (default :func:`metric_value`)."""
    read = value or metric_value
    out = {}
    for seed, run in by_seed.items():
        v = read(run, key)
        if v is not None:
            out[seed] = v
    return out


def paper_ii(method: str, mode: str, key: str) -> float | None:
    """The paper's Table II mean of a configuration on a metric key, None where it has none."""
    pkey = PAPER_TABLE_II_KEYS.get(key)
    return paper.TABLE_II.get((method, mode), {}).get(pkey) if pkey else None


# ----------------------------------------------------------------------------- Table II


def table_ii(runs: Sequence[RunRecord]) -> dict[str, Any]:
    """Mean +- SD (ddof=1) of every metric per method x mode, with n and the paper's mean."""
    groups = group_runs(runs)
    rows = []
    for method, mode in configs_in(groups):
        by_seed = groups.get((method, mode), {})
        values = {}
        for key in {**METRICS, **TRAINING_METRICS}:
            entry = describe(series(by_seed, key).values())
            entry["paper"] = paper_ii(method, mode, key)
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


def table_iii(runs: Sequence[RunRecord]) -> dict[str, Any]:
    """HAB runs' habituation resets per run, per method, beside the paper's Table III."""
    groups = group_runs(runs)
    rows: list[dict[str, Any]] = []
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


def cohens_d(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> float | None:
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
    n = num(np.asarray(n, dtype=float).ravel()[0]) if n is not None else None
    if n is not None and n > 0:
        return max(2, math.ceil(n)), None
    for k in range(2, 11):  # the solver fails for very large effects: power at small n
        pk = num(_quiet(solver.power, effect_size=effect, nobs=k, alpha=alpha, alternative="two-sided"))
        if pk is not None and pk >= power:
            return k, "solver failed; smallest n reaching the power"
    return None, "power solver failed"


def paired_comparison(eps: Mapping[Any, float], hab: Mapping[Any, float]) -> dict[str, Any]:
    """HAB vs EPS, runs paired by seed; signed statistics as EPS - HAB (see module docstring)."""
    seeds = sorted(set(eps) & set(hab), key=seed_key)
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
        row["test"], row["t"], row["df"], row["p"] = "paired t", num(res.statistic), n - 1, num(res.pvalue)
        row["d_z"] = float(diff.mean() / diff.std(ddof=1))
    row["note"] = "; ".join(notes) or None
    return row


def table_iv(runs: Sequence[RunRecord], metrics: Iterable[str] | None = None) -> dict[str, Any]:
    """Per method, HAB vs EPS on each metric: paired t, p, Holm-adjusted p, d, d_z, power."""
    groups = group_runs(runs)
    keys = list(metrics) if metrics is not None else list(METRICS)
    rows: list[dict[str, Any]] = []
    for method in methods_in(groups):
        eps, hab = groups.get((method, "eps"), {}), groups.get((method, "hab"), {})
        if not eps and not hab:
            for key in keys:
                rows.append({"method": method, "metric": key, "name": METRICS.get(key, key),
                             **paired_comparison({}, {}), "note": "no runs of this method"})
            continue
        for key in keys:
            row: dict[str, Any] = {"method": method, "metric": key, "name": METRICS.get(key, key)}
            row.update(paired_comparison(series(eps, key), series(hab, key)))
            rows.append(row)
    # Holm within two families: the paper's own rows and ours (rlbam.study.families)
    families = correct_table_iv(rows, ALPHA)
    for row in rows:
        row["seeds_for_80_power"], row["power_note"] = None, None
        if row["p"] is not None and not row["significant"]:
            row["seeds_for_80_power"], row["power_note"] = seeds_for_power(row["d_z"])
        row["paper"] = paper.TABLE_IV.get((row["method"], row["metric"]))
    return {"orientation": "EPS - HAB", "correction": "holm", "alpha": ALPHA,
            "family_size": sum(f["size"] for f in families), "families": families, "rows": rows}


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
        out["test"], out["p"] = "Kruskal-Wallis", num(res.pvalue)
        notes.insert(0, "no variance within methods: F infinite, Kruskal-Wallis p")
    else:
        res = _quiet(sps.f_oneway, *present.values())
        out["test"], out["F"], out["p"] = "one-way ANOVA", num(res.statistic), num(res.pvalue)
    out["note"] = "; ".join(notes) or None
    return out


def table_v(runs: Sequence[RunRecord]) -> dict[str, Any]:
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


# ----------------------------------------------------------------------------- between configurations


def welch(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> dict[str, Any]:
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
            out["test"], out["p"] = "Mann-Whitney U", num(res.pvalue)
            out["note"] = "no variance within either group: t infinite, Mann-Whitney U"
        return out
    res = _quiet(sps.ttest_ind, a, b, equal_var=False)
    out["test"], out["t"], out["p"] = "Welch t", num(res.statistic), num(res.pvalue)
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
        out["test"], out["t"], out["p"] = "one-sample t", num(res.statistic), num(res.pvalue)
    return out


def sd_comparison(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    """SD of a vs SD of b (ddof=1) and Levene's test, median-centred (Brown-Forsythe); p None
    when neither varies. Needs two runs on each side."""
    sd_a, sd_b = float(np.std(a, ddof=1)), float(np.std(b, ddof=1))
    if sd_a == 0 and sd_b == 0:
        return {"sd_a": sd_a, "sd_b": sd_b, "p": None, "note": "no variance in either mode"}
    return {"sd_a": sd_a, "sd_b": sd_b, "p": num(_quiet(sps.levene, a, b, center="median").pvalue), "note": None}
