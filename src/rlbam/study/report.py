"""The study report: ``report.md`` and a self-contained ``report.html`` from stored results.

Both are rendered from one :class:`rlbam.reporting.document.Doc` (headings, paragraphs, tables,
bullet lists, figures), so they hold the same tables. Every number is computed from the runs
(:mod:`rlbam.study.summary`) except the paper's, which are quoted beside ours; this module writes
the words around them (section texts, captions, the verdict rules). Beside the two reports the
study directory gets ``figures/*.png`` and ``statistics.json`` (everything
:func:`rlbam.study.summary.summary` returns).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rlbam.envs import pool_cache
from rlbam.reporting import paper
from rlbam.files.atomic_io import write_json
from rlbam.files.run_record import RunRecord
from rlbam.reporting.document import Banner, Bullets, Doc, Heading, Para, Table, relative_image, write_documents
from rlbam.reporting.numbers import DASH, fmt_cell, fmt_mean_sd, fmt_p, fmt_pct, fmt_quoted
from rlbam.reporting.provenance import code_version, describe_numerics
from rlbam.study import (adaptive, adaptive_figures, claims, completeness, coverage, families, figures, overview,
                         protocols, stats)
from rlbam.study.parallel import ReportJobs
from rlbam.study.runner import POOL_CACHE
from rlbam.study.report_summary import (differences_kind, profile_text, protocol_text, scale_banner, scenes_text,
                                        sources_phrase, summary_section)
from rlbam.study.summary import summary

# ----------------------------------------------------------------------------- sections


def random_success(bt: Mapping[str, Any]) -> float | None:
    """The random policy's success rate on the test episodes (the baselines' table), None without it."""
    return next((r["success_rate"] for r in bt.get("rows", []) if r["policy"] == "random"), None)


def _flatten(config: Any, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(config, Mapping):
        out = []
        for k, v in config.items():
            out.extend(_flatten(v, f"{prefix}{k}."))
        return out
    if hasattr(config, "__dataclass_fields__"):
        from dataclasses import asdict

        return _flatten(asdict(config), prefix)
    return [(prefix.rstrip("."), _setting_text(config))]


def _setting_text(value: Any) -> str:
    """A setting as a reader reads it: ``a, b`` (``none`` if empty), ``yes``/``no``, a dash if unset (not ``None``)."""
    if isinstance(value, (list, tuple)):
        return ", ".join(json.dumps(v) if isinstance(v, (list, tuple, Mapping)) else _setting_text(v) for v in value) or "none"
    return "— (default)" if value is None else ("yes" if value else "no") if isinstance(value, bool) else str(value)


def _config_section(doc: Doc, runs: Sequence[RunRecord], config: Any, issues: list[str],
                    src: Mapping[str, Any] | None = None) -> None:
    groups = stats.group_runs(runs)  # every protocol together: methods, modes and seeds present
    methods = sorted({m for m, _ in groups}, key=lambda m: (stats.METHODS + (m,)).index(m))
    modes = sorted({mode for _, mode in groups}, key=lambda m: (stats.MODES + (m,)).index(m))
    seeds = sorted({s for by_seed in groups.values() for s in by_seed}, key=stats.seed_key)
    grid_methods = list(dict.fromkeys(list(stats.METHODS) + methods))
    grid_modes = list(dict.fromkeys(list(stats.MODES) + modes))
    expected = len(grid_methods) * len(grid_modes) * len(seeds)
    n_runs = len(runs)
    expected *= max(1, len(protocols.split(runs)))
    train = sorted({int(v) for r in runs if (v := stats.training_value(r, "episodes")) is not None})
    tests = sorted({int(v) for r in runs if (v := stats.num(stats.scores(r).get("episodes"))) is not None})
    wall = [v for r in runs if (v := stats.num(r.timing.wall_time_s))]  # a 0 s (unknown) wall time left out
    version = code_version()
    code = f"rlbam {version['version']}"
    if version["commit"]:
        code += f", commit {version['commit'][:12]}" + (" (working tree with uncommitted changes)" if version["dirty"] else "")
    else:
        code += " (no git commit found)"
    by_protocol = protocols.split(runs)
    rows = [
        ["Protocols", "; ".join(f"{protocol_text(p, src)}: {len(rs)} runs" for p, rs in by_protocol.items()) or DASH],
        ["Scenes", scenes_text(src) if src else DASH],
        ["Saliency profile", profile_text(src) if src else DASH],
        ["Methods", ", ".join(f"{stats.METHOD_LONG_NAMES.get(m, m)} ({stats.METHOD_NAMES.get(m, m)})" for m in methods) or DASH],
        ["Modes", ", ".join(stats.MODE_NAMES.get(m, m) for m in modes) or DASH],
        ["Seeds", ", ".join(str(s) for s in seeds) or DASH],
        ["Runs", f"{n_runs} of {expected} ({len(grid_methods)} methods x {len(grid_modes)} modes x {len(seeds)} "
                 f"seed{'s' if len(seeds) != 1 else ''}" + (f" x {len(by_protocol)} protocols" if len(by_protocol) > 1 else "") + ")"],
        ["Training episodes per run", ", ".join(str(t) for t in train) or DASH],
        ["Test episodes per run", ", ".join(str(t) for t in tests) or DASH],
        ["Training wall time", (f"{sum(wall) / 3600:.2f} h in total, {sum(wall) / len(wall) / 60:.1f} min per run"
                                if sum(wall) >= 600 else f"{sum(wall):.1f} s in total, {sum(wall) / len(wall):.1f} s per run")
                               if wall else DASH],
        ["Code", code],
        ["Numerics", _numerics_row(runs)],
    ]
    doc.add(Heading(2, "1. Study"), Table(["", "value"], rows))
    missing = [stats.label(m, mode) for m in stats.METHODS for mode in stats.MODES if (m, mode) not in groups]
    if missing:
        issues = [f"no runs of {', '.join(missing)}"] + list(issues)
    if issues:
        doc.add(Para("Data issues:"), Bullets(issues))
    if config:
        doc.add(Para("Configuration of the study:"), Table(["setting", "value"], [[k, v] for k, v in _flatten(config)]))
    else:
        doc.add(Para("No study configuration was given."))


def _numerics_row(runs: Sequence[RunRecord]) -> str:
    """What computed the runs (numpy, BLAS and its kernel, torch, CPU), from their records: one
    line when every run says the same, else each with its count (numbers are bit-identical only
    on one kernel and build: docs/design.md#identical-numbers)."""
    counts: dict[str, int] = {}
    for r in runs:
        numerics = (r.provenance or {}).get("numerics")
        key = describe_numerics(numerics) if numerics else "not recorded (an older run record)"
        counts[key] = counts.get(key, 0) + 1
    if len(counts) <= 1:
        return next(iter(counts), DASH)
    return "; ".join(f"{k}: {n} runs" for k, n in sorted(counts.items(), key=lambda kv: -kv[1])) + \
        " (runs computed under different numeric stacks may differ in their last bits)"


def _table_ii_section(doc: Doc, t2: Mapping[str, Any], runs: Sequence[RunRecord], protocol: str,
                      random_success: float | None = None) -> None:
    counts = sorted({int(v) for r in runs if (v := stats.num(stats.scores(r).get("episodes")))})
    episodes = " or ".join(f"{n:,}" for n in counts) or "the"
    doc.add(Heading(2, "2. Table II: results per method and mode"),
            Para("Mean ± SD (ddof = 1) over the seeds; *paper* is the paper's Table II mean (over 1,020 test "
                 f"episodes per run). Our numbers are on the {episodes} greedy test episodes of each run, protocol "
                 f"{protocol}. *Avg steps (all episodes)* is the headline: every test episode, a failure counted as "
                 "its 50 steps; *Avg steps (successful episodes only)* leaves the failures out (the earlier headline; "
                 "a stuck policy looks fast under it). Our count is the decisions made, 1 for a policy right at "
                 f"once; the paper's appears to be ours + {stats.PAPER_STEP_OFFSET:g} (its transfer scores work out "
                 "with efficiency 1 − steps/50 and it writes \"2 steps × 33 ms\"; docs/design.md#step-counts), so "
                 "section 9 compares the paper's steps with ours + 1. The paper does not say whether its step "
                 "figures are test or training episode lengths: *Training episode length* is the mean over all "
                 "training episodes of the run. *random policy*: the success rate of the random policy on the same "
                 "test episodes (success within 50 steps says little alone)."))
    keys = list(stats.PAPER_TABLE_II_KEYS)
    headers = ["Configuration", "n"]
    for k in keys:
        headers += [stats.METRICS[k], "paper"]
        if k == "success_rate":
            headers.append("random policy")
        if k == "avg_steps":
            headers += [stats.METRICS["avg_steps_success"], stats.TRAINING_METRICS["train_mean_steps"]]
    rows = []
    for row in t2["rows"]:
        cells = [row["label"], str(row["n"])]
        for k in keys:
            v = row["values"][k]
            column = [r["values"][k]["paper"] for r in t2["rows"]]
            cells += [fmt_mean_sd(v, stats.DECIMALS[k]), fmt_quoted(v["paper"], stats.DECIMALS[k], column)]
            if k == "success_rate":
                cells.append(fmt_cell(random_success, 3))
            if k == "avg_steps":
                cells += [fmt_mean_sd(row["values"]["avg_steps_success"], 2),
                          fmt_mean_sd(row["values"]["train_mean_steps"], 2)]
        rows.append(cells)
    doc.add(Table(headers, rows, f"Table II (the paper's metrics; protocol {protocol})"))
    others = [k for k in stats.METRICS if k not in stats.PAPER_TABLE_II_KEYS and k != "avg_steps_success"]
    rows = [[row["label"], str(row["n"])] + [fmt_mean_sd(row["values"][k], stats.DECIMALS[k]) for k in others] for row in t2["rows"]]
    doc.add(Table(["Configuration", "n"] + [stats.METRICS[k] for k in others], rows,
                  f"Table II, continued: metrics the paper does not tabulate (generalisation: fresh held-out scenes; "
                  f"protocol {protocol})"))
    notes = [f"{row['label']}: {row['note']}" for row in t2["rows"] if row["note"]]
    if notes:
        doc.add(Bullets(notes))


def _table_iii_section(doc: Doc, t3: Mapping[str, Any], protocol: str, src: Mapping[str, Any] | None = None) -> None:
    other = (f"on the train scenes of {src['scenes']['name']}" if src and src["scenes"]["source"] == "file"
             else "on fresh simulator scenes")
    doc.add(Heading(2, "3. Table III: habituation resets (HAB runs)"),
            Para("Reset episodes per run: training episodes in which at least one habituation reset happened; "
                 f"split by episodes on test states and {other}; total resets counts every "
                 "reset. The paper's ratio and share are computed from its quoted means."))
    rows = []
    for row in t3["rows"]:
        pp = row["paper"]
        rows.append([
            row["name"], str(row["n"]), fmt_mean_sd(row["reset_episodes"], 1),
            f"{fmt_quoted(pp['mean'], 1)} ± {fmt_quoted(pp['sd'], 1)}" if pp["mean"] is not None else DASH,
            f"{row['ratio_to_dql']:.1f}x" if row["ratio_to_dql"] is not None else DASH,
            f"{pp['ratio_to_dql']:.1f}x" if pp["ratio_to_dql"] is not None else DASH,
            fmt_pct(row["share"]["mean"]), fmt_pct(pp["share"]),
            fmt_mean_sd(row["reset_episodes_test"], 1), fmt_mean_sd(row["reset_episodes_fresh"], 1), fmt_mean_sd(row["total_resets"], 1),
            row["note"] or "",
        ])
    doc.add(Table(["Method", "HAB runs", "Reset episodes / run", "paper", "Ratio to DQL", "paper",
                   "Share of episodes", "paper", "on test states", "on fresh scenes", "Total resets / run", "note"],
                  rows, f"Table III (protocol {protocol})"))


def _table_iv_section(doc: Doc, t4: Mapping[str, Any], protocol: str) -> None:
    doc.add(Heading(2, "4. Table IV: HAB vs EPS within each method (paired by seed)"),
            Para(f"Paired t-test (scipy.stats.ttest_rel); signed statistics are EPS − HAB, the paper's orientation "
                 f"(t > 0: EPS higher). d: Cohen's d with the pooled SD, labelled N/S/M/L at |d| 0.2/0.5/0.8; d_z: "
                 f"mean difference / SD of the differences. Holm correction within two families "
                 f"(docs/design.md#holm-families): {families.describe_families(t4.get('families') or [])}; a row "
                 f"added to one family never moves the other's p-values, so our added rows do not decide the "
                 f"paper's. Seeds for 80 % power (alpha 0.05, two-sided, effect d_z) for the "
                 f"effects not significant after Holm. *paper*: the paper's Table IV where it reports the row."))
    rows = []
    for r in t4["rows"]:
        d = stats.DECIMALS.get(r["metric"], 3)
        pp = r["paper"] or {}
        rows.append([
            stats.METHOD_NAMES.get(r["method"], r["method"]), r["name"], str(r["n_pairs"]),
            fmt_mean_sd({"mean": r["mean_eps"], "sd": r["sd_eps"]}, d), fmt_mean_sd({"mean": r["mean_hab"], "sd": r["sd_hab"]}, d),
            fmt_cell(r["t"], 2), fmt_quoted(pp.get("t"), 2), fmt_p(r["p"]), fmt_p(r["p_holm"]), r.get("family") or DASH,
            pp.get("p_text", DASH),
            f"{fmt_cell(r['d'], 2)} ({r['d_label']})" if r["d"] is not None else DASH,
            f"{pp['d']:.2f} ({pp['label']})" if pp else DASH,
            fmt_cell(r["d_z"], 2), fmt_cell(r["seeds_for_80_power"]),
            "; ".join(filter(None, [r["test"] if r["test"] not in (None, "paired t") else None, r["note"], r["power_note"]])),
        ])
    doc.add(Table(["Method", "Metric", "pairs", "EPS", "HAB", "t", "paper t", "p", "p (Holm)", "Holm family", "paper p", "d", "paper d",
                   "d_z", "seeds for 80 % power", "note"], rows, f"Table IV (protocol {protocol})"))


def _table_v_section(doc: Doc, t5: Mapping[str, Any], protocol: str) -> None:
    doc.add(Heading(2, "5. Table V: one-way ANOVA across methods within each mode"),
            Para("scipy.stats.f_oneway across DQL, VQL and MOL, per metric and mode; *paper*: the paper's Table V."))
    rows = []
    for row in t5["rows"]:
        cells = [row["name"]]
        notes = []
        for mode in stats.MODES:
            e = row["modes"][mode]
            pp = e["paper"] or {}
            cells += [fmt_cell(e["F"], 2), fmt_p(e["p"]), fmt_quoted(pp.get("F"), 2), pp.get("p_text", DASH)]
            if e["note"]:
                notes.append(f"{stats.MODE_NAMES[mode]}: {e['note']}")
        rows.append(cells + ["; ".join(notes)])
    doc.add(Table(["Metric", "EPS F", "EPS p", "paper F", "paper p", "HAB F", "HAB p", "paper F", "paper p", "note"],
                  rows, f"Table V (protocol {protocol})"))


def _baselines_section(doc: Doc, bt: Mapping[str, Any]) -> None:
    doc.add(Heading(2, "6. Baselines"),
            Para("The paper's baselines (random 12.5 %, rule-based controller 94.2 %) are in the first-gaze sense: "
                 "the first decision is the goal. *rule-based* is the paper's controller, elicited attention "
                 "without its memory term (F + P(d) + O(θ), the ground truth's tie rules); *rule-based-s* is Eq. 4's "
                 "S = F + P(d) alone with ties to the lower slot (docs/design.md#rule-based-controllers). Success "
                 "rate (goal within 50 steps) and stuck episodes on the test set, and first-gaze accuracy on the "
                 "stress set, are shown beside it. Baselines do not train, so they are the same under every protocol."))
    rows = []
    for r in bt["rows"]:
        rows.append([r["policy"], fmt_pct(r["first_gaze_accuracy"]), fmt_pct(r["paper"]), fmt_pct(r["success_rate"]),
                     fmt_cell(r["stuck"]), fmt_cell(r["episodes"]), fmt_cell(r["avg_steps"], 2),
                     fmt_cell(r.get("avg_steps_success"), 2), fmt_pct(r.get("stress_first_gaze_accuracy")),
                     r["note"] or ""])
    doc.add(Table(["Policy", "First-gaze accuracy", "paper", "Success rate", "Stuck episodes", "Episodes",
                   "Avg steps (all episodes)", "Avg steps (successful only)", "Stress set first gaze", "note"],
                  rows, "Baselines"))


def _stress_section(doc: Doc, st: Mapping[str, Any], protocol: str) -> None:
    counts = ", ".join(f"{f} {n}" for f, n in (st.get("states") or {}).items())
    doc.add(Heading(2, "6b. The stress set, per deciding factor"),
            Para("First-gaze accuracy on the hand-built stress set (51 states of exact ties and hard cases, "
                 "docs/design.md#test-sets), by what decides each state's target: *ea* a plain argmax, *priority* and "
                 "*distance* an exact EA tie broken by that rule, *eam* and *orientation* a target that S = F + P(d) "
                 "alone would miss. Learners: mean ± SD over seeds, protocol " + protocol + "; baselines: one "
                 "evaluation each." + (f" States per factor: {counts}." if counts else "")))
    headers = ["Policy", "n"] + ["overall" if f == "overall" else f"decided by {f}" for f in st["factors"]]
    rows = [[r["label"], str(r["n"])] + [fmt_mean_sd(r["values"][f], 3) for f in st["factors"]] for r in st["rows"]]
    doc.add(Table(headers, rows, f"Stress set (protocol {protocol})"))


def _mol_section(doc: Doc, config: Any) -> None:
    weights = ((config or {}).get("mol") or {}).get("weights") if isinstance(config, Mapping) else None
    from rlbam.envs.gaze import OBJECTIVES

    shown = weights if weights is not None else [round(1 / len(OBJECTIVES), 4)] * len(OBJECTIVES)
    doc.add(Heading(2, "6c. MOL's objectives are ours"),
            Para("The paper names MOL's six objectives and gives no formula, weight or scalarisation; the formulas and "
                 "the weights are this project's choice (docs/design.md#mols-objectives), settable in a study config "
                 "(`[mol] weights = [...]`). This study's weights: " + ", ".join(
                     f"{name.replace('_', ' ')} {w}" for name, w in zip(OBJECTIVES, shown))
                 + (" (the default: equal)." if weights is None else ".")))


def _sensitivity_section(doc: Doc, sens: Mapping[str, Any]) -> None:
    ps = sens["protocols"]
    doc.add(Heading(2, "10. Protocol sensitivity"),
            Para("The same grid under each protocol (docs/design.md#study-protocols): every Table II mean and every "
                 "claim verdict side by side. A mean *changes* when the protocols' means differ by more than their "
                 "two SDs added; a claim *flips* when its verdict differs. "
                 + (f"Flipped claims: {', '.join(f'({i})' for i in sens['flipped'])}." if sens["flipped"]
                    else "No claim flips.")))
    rows = [[str(c["id"]), c["claim"]] + [c["verdicts"].get(p, DASH) for p in ps] + ["**yes**" if c["flips"] else "no"]
            for c in sens["claims"]]
    doc.add(Table(["#", "Claim"] + ps + ["flips"], rows, "Claim verdicts per protocol"))
    rows = []
    for r in sens["table_ii"]:
        digits = stats.DECIMALS.get(r["metric"], 3)
        rows.append([r["label"], r["name"]] + [fmt_mean_sd(r["values"].get(p, {}), digits) for p in ps]
                    + [DASH if r["changes"] is None else ("**yes**" if r["changes"] else "no")])
    doc.add(Table(["Configuration", "Metric"] + ps + ["changes"], rows, "Table II means per protocol"))


def _adaptive_section(doc: Doc, ad: Mapping[str, Any], protocol: str, number: int,
                      figs: Mapping[str, Path], study_dir: Path, random_success: float | None = None) -> None:
    """AHAB vs EPS and HAB, the tau sweep, and the paper's question (rlbam.study.adaptive)."""
    settings = ad.get("settings") or {}
    rule = (f"tau = clamp(ceil({fmt_cell(settings.get('multiplier'), 2)} x the {fmt_cell(settings.get('percentile'), 0)}th percentile "
            f"of the last {settings.get('window')} reset-free successful training episodes' lengths), "
            f"{settings.get('tau_min')}, {settings.get('tau_max')}), starting at {settings.get('tau')}"
            if settings else "no AHAB runs")
    doc.add(Heading(2, f"{number}. Adaptive habituation and MOL's threshold"),
            Para("The paper's open question (Sec. VI.B, VII): the fixed threshold tau = 10 resets MOL as if stuck; "
                 "\"increasing it substantially, perhaps to 30-50 steps, or making it adaptive could potentially "
                 f"salvage the approach\". AHAB (docs/design.md#adaptive-habituation) is HAB with {rule}. "
                 + (f"The tau sweep adds {ad['sweep_runs']} HAB runs at fixed thresholds. " if ad["sweep_runs"] else "")
                 + f"Protocol {protocol}; every number is computed from the runs."))
    keys = adaptive.TABLE_KEYS
    rows = []
    for r in ad["configurations"]:
        tau = r["tau"]
        if r["mode"] == "ahab":
            tau_text = f"adaptive: mean {fmt_mean_sd(tau['mean'], 1)}, final {fmt_mean_sd(tau['final'], 1)}, max {fmt_mean_sd(tau['max'], 1)}"
        else:
            tau_text = DASH if tau["fixed"] is None else str(tau["fixed"])
        cells = [r["label"], str(r["n"]), tau_text]
        for k in keys:
            cells.append(fmt_mean_sd(r["values"][k], adaptive.DECIMALS[k]))
            if k == "success_rate":  # beside every test success: what chance reaches (random policy)
                cells.append(fmt_cell(random_success, 3))
        rows.append(cells)
    headers = ["Configuration", "n", "tau"]
    for k in keys:
        headers.append(adaptive.KEYS[k])
        if k == "success_rate":
            headers.append("random policy")
    doc.add(Table(headers, rows, f"Configurations, mean ± SD over seeds (protocol {protocol}; *random policy*: its "
                                 "test success on the same episodes)"))
    for title, table in (("AHAB vs EPS and HAB", ad["ahab_tests"]), ("Tau sweep vs EPS and HAB", ad["sweep_tests"])):
        if not table["rows"]:
            continue
        rows = []
        for r in table["rows"]:
            d = adaptive.DECIMALS.get(r["metric"], 3)
            rows.append([r["candidate"], r["reference"], r["name"], str(r["n_pairs"]),
                         fmt_mean_sd({"mean": r["mean_cand"], "sd": r["sd_cand"]}, d), fmt_mean_sd({"mean": r["mean_ref"], "sd": r["sd_ref"]}, d),
                         fmt_cell(r["t"], 2), fmt_p(r["p"]), fmt_p(r["p_holm"]),
                         f"{fmt_cell(r['d'], 2)} ({r['d_label']})" if r["d"] is not None else DASH, fmt_cell(r["seeds_for_80_power"]),
                         "; ".join(filter(None, [r["test"] if r["test"] not in (None, "paired t") else None, r["note"],
                                                 r["power_note"]]))])
        doc.add(Table(["Candidate", "Reference", "Metric", "pairs", "candidate", "reference", "t", "p", "p (Holm)", "d",
                       "seeds for 80 % power", "note"], rows,
                      f"{title}: paired by seed, signed as reference − candidate, Holm over these "
                      f"{table['family_size']} tests (protocol {protocol})"))
    qs = ad["questions"]
    if qs:
        doc.add(Table(["#", "Question", "Verdict", "Rule"], [[q["id"], q["claim"], f"**{q['verdict']}**", q["rule"]] for q in qs],
                      f"The paper's question, answered (protocol {protocol})"))
        for q in qs:
            doc.add(Para(f"**({q['id']}) {q['claim']}: {q['verdict']}.** {q['context']}."),
                    Bullets([f"{p['evidence']} — *{p['verdict']}*" for p in q["parts"]] or ["no data"]))
        doc.add(Para("Verdict rules: a *better* part holds when the difference is in its direction and Holm p < 0.05, "
                     "does not hold when significant the other way, else is not significant; a *not significantly "
                     "worse* part holds unless the candidate is significantly worse (Holm p < 0.05). Parts combine as "
                     "in section 7."))
    for name, path in figs.items():
        doc.add(relative_image(path, study_dir, f"{ADAPTIVE_CAPTIONS.get(name, name)} Protocol {protocol}."))


ADAPTIVE_CAPTIONS = {
    "fig_adaptive_tau": "AHAB's threshold tau during training, mean ±1 SD over seeds per method (block-averaged).",
    "fig_adaptive_resets": "Reset episodes per run of each habituation configuration (log scale): seeds and mean.",
}


RULES = [
    "**holds**: a directional claim whose difference is in the claimed direction and significant (Holm-adjusted "
    "p < 0.05 over the claim's own tests, its family: a claim of one test is uncorrected), or a threshold claim "
    "whose threshold is met.",
    "**does not hold**: the difference is significant and opposite to the claim, or a threshold fails (100 % "
    "success; MOL's resets at least 10x VQL's for \"<<\"; Cohen's d >= 0.8 for \"far above\").",
    "**not significant**: not significant in either direction, or no difference at all; the evidence says which "
    "way the data lean.",
    "**not testable**: data missing (a configuration without runs, fewer than two runs).",
    "A compound claim does not hold if any part does not hold; else it is not testable, not significant or holds "
    "as its weakest part.",
    "**The null claim on VQL** (6) is judged by equivalence, not by the absence of significance: a paired TOST per "
    "metric (statsmodels ttost_paired) within a margin fixed before the results, the paper's own DQL-HAB − DQL-EPS "
    "difference of its Table II (docs/design.md#equivalence-margins). It holds when every metric is *equivalent* "
    "(90 % CI inside the margin), does not hold when one is *not equivalent* (90 % CI wholly outside), and is "
    "**inconclusive** otherwise; the power at n = 9 and the seeds that would settle it are given.",
    "Tests: paired t by seed for HAB vs EPS; Welch's t between configurations; one-sample t against the "
    "rule-based controller's single score; Levene (median-centred) for SDs; one-way ANOVA. Where a t or F "
    "statistic would be infinite (no variance), the sign test, Mann-Whitney U or Kruskal-Wallis gives p.",
]


def family_text(c: Mapping[str, Any]) -> str:
    """A claim's Holm family in a table cell."""
    f = c.get("family") or {}
    if f.get("correction") == "intersection-union":
        return f"equivalence: all {f.get('tests')} TOSTs must reject (no correction)"
    n = f.get("tests", 0)
    return f"Holm over its {n} tests" if n > 1 else "one test (uncorrected)" if n == 1 else DASH


def equivalence_table(doc: Doc, cl: Sequence[Mapping[str, Any]], protocol: str) -> None:
    """The equivalence tests of the null claim: margin, difference, 90 % CI, TOST p, power, seeds to settle it."""
    rows = []
    for c in cl:
        for key, r in ((c.get("numbers") or {}).get("equivalence") or {}).items():
            ci = r.get("ci90")
            d = stats.DECIMALS.get(key, 3) + 1
            rows.append([f"({c['id']})", stats.METRICS.get(key, key), fmt_cell(r["margin"], d), str(r["n_pairs"]),
                         fmt_cell(r["mean_diff"], d), f"[{ci[0]:.{d}f}, {ci[1]:.{d}f}]" if ci else DASH,
                         fmt_p(r["p"]), fmt_pct(r["power"]), fmt_cell(r["pairs_for_80_power"]), f"**{r['verdict']}**"])
    if rows:
        doc.add(Table(["Claim", "Metric", "margin (±)", "pairs", "EPS − HAB", "90 % CI", "TOST p", "power at n",
                       "pairs for 80 % power", "verdict"], rows,
                      f"Equivalence tests of the no-effect claim (paired TOST; protocol {protocol})"))


def _claims_section(doc: Doc, cl: Sequence[Mapping[str, Any]], protocol: str,
                    ov: Mapping[str, Any] | None = None) -> None:
    counts = {v: sum(c["verdict"] == v for c in cl) for v in claims.VERDICTS}
    doc.add(Heading(2, "7. The paper's claims, tested"))
    if ov is not None and not ov["scale"]["paper_scale"]:
        doc.add(Banner(scale_banner(ov["scale"])))
    doc.add(Para(f"{len(cl)} claims of Sections VI.B and VII: " + ", ".join(claims.verdict_count(v, n) for v, n in counts.items() if n) + ". "
                 "Each claim is its own Holm family (*family*: the tests corrected together)."),
            Table(["#", "Claim", "Source", "Verdict", "Family", "Rule"],
                  [[str(c["id"]), c["claim"], c["source"], f"**{c['verdict']}**", family_text(c), c["rule"]] for c in cl],
                  f"Claims (protocol {protocol})"))
    equivalence_table(doc, cl, protocol)
    for c in cl:
        items = [f"{p['evidence']} — *{p['verdict']}*" if p["verdict"] not in (c["verdict"],) or len(c["parts"]) > 1
                 else p["evidence"] for p in c["parts"]]
        doc.add(Para(f"**({c['id']}) {c['claim']}: {c['verdict']}.**"), Bullets(items or ["no data"]))
    doc.add(Para("Verdict rules:"), Bullets(RULES))


def _figures_section(doc: Doc, figs: Mapping[str, Path], study_dir: Path, protocol: str) -> None:
    captions = {
        "fig2_success": "Fig. 2: success rate per method and mode, ±1 SD over seeds; the random policy's and the "
                        "rule-based controller's as lines.",
        "fig3_steps": "Fig. 3: average steps over every test episode (a failure as 50), ±1 SD; the paper's means "
                      f"minus {stats.PAPER_STEP_OFFSET:g}, on our count.",
        "fig4_confidence": "Fig. 4: softmax confidence, Q-margin and action certainty, ±1 SD.",
        "fig5_epsilon": "Fig. 5: epsilon during training, mean ±1 SD over seeds.",
        "fig6_resets": "Fig. 6: habituation reset episodes per HAB run (log scale), seeds and mean, paper's mean.",
        "fig7_transfer": "Fig. 7: transfer-score ranking with t-based 95 % confidence intervals.",
        "learning_curves": "Learning curves per method and mode (not in the paper): share of episodes whose first "
                           "decision is the goal, steps per episode and epsilon, trailing mean of 100 episodes, "
                           "mean ±1 SD over seeds.",
    }
    doc.add(Heading(2, "8. Figures"))
    for name, path in figs.items():  # every caption names the protocol its runs were trained under
        doc.add(relative_image(path, study_dir, f"{captions.get(name, name)} Protocol {protocol}."))


def _differences_section(doc: Doc, diffs: Sequence[Mapping[str, Any]], ov: Mapping[str, Any] | None = None) -> None:
    doc.add(Heading(2, "9. Differences from the paper"))
    if ov is not None and not ov["scale"]["paper_scale"]:
        doc.add(Banner(scale_banner(ov["scale"])))
    if not diffs:
        doc.add(Para("None of our means differs from the paper's by more than 2 SD of our runs or 10 % of the paper's "
                     "value, and no significance verdict of Tables IV-V disagrees with the paper's."))
        return
    by_value = [d for d in diffs if "significance" not in d["rules"]]
    by_sig = [d for d in diffs if "significance" in d["rules"]]
    text = (f"{len(by_value)} of our means differ from the paper's by more than 2 SD of our runs or 10 % of the paper's "
            f"value" + (f", and {len(by_sig)} significance verdicts of Tables IV-V disagree with the paper's" if by_sig else "")
            + f". {differences_kind(ov)}:")
    doc.add(Para(text), Bullets([d["text"] for d in diffs]))


# ----------------------------------------------------------------------------- the summary


def build(study_dir: Path, runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None, config: Any,
          summaries: Mapping[str, Mapping[str, Any]], figs: Mapping[str, Path],
          adaptive_summary: Mapping[str, Any] | None = None, adaptive_figs: Mapping[str, Path] | None = None,
          coverage_summary: Mapping[str, Any] | None = None) -> Doc:
    """The report: sections 2-9 for the main protocol (the first), section 10 comparing protocols,
    then adaptive habituation (if run) and the training scenes' sections (:mod:`rlbam.study.coverage`)."""
    main = next(iter(summaries))
    results = summaries[main]
    main_runs = protocols.split(runs).get(main, [])
    ov = overview.overview(main_runs, results, config)
    src = {"scenes": ov["scenes"], "profile": ov["profile"]}
    doc = Doc()
    what = ("Reproduction of the RLBAM ablation study (paper Sec. V-VII)" if not ov["own_sources"] else
            f"The RLBAM ablation study (paper Sec. V-VII) run on {sources_phrase(src)}")
    summary_section(doc, ov, main)
    doc.add(Para(f"{what}, from {len(runs)} stored run results. "
                 "Every number is computed from the runs, except those marked *paper*, quoted from the paper. "
                 f"Sections 2 to 9 are for protocol {protocol_text(main, src)}"
                 + (", section 10 compares the protocols." if len(summaries) > 1 else ".")
                 + (f" Section {10 + (len(summaries) > 1)} is on adaptive habituation and MOL's threshold."
                    if adaptive_summary else "")))
    _config_section(doc, runs, config, results["issues"], src)
    _table_ii_section(doc, results["table_ii"], main_runs, main, random_success(results["baselines"]))
    _table_iii_section(doc, results["table_iii"], main, src)
    _table_iv_section(doc, results["table_iv"], main)
    _table_v_section(doc, results["table_v"], main)
    _baselines_section(doc, results["baselines"])
    _stress_section(doc, results["stress"], main)
    _mol_section(doc, config)
    _claims_section(doc, results["claims"], main, ov)
    _figures_section(doc, figs, study_dir, main)
    _differences_section(doc, results["differences"], ov)
    if results.get("completeness"):
        completeness.report_section(doc, results["completeness"], main)
    if len(summaries) > 1:
        _sensitivity_section(doc, protocols.sensitivity(summaries))
    if adaptive_summary:
        _adaptive_section(doc, adaptive_summary, main, 10 + (len(summaries) > 1), adaptive_figs or {}, study_dir,
                          random_success(results["baselines"]))
    if coverage_summary:
        coverage.add_sections(doc, coverage_summary, 10 + (len(summaries) > 1) + bool(adaptive_summary))
    return doc


def write_report(study_dir: str | Path, runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None = None,
                 config: Any = None, *, jobs: int | None = None,
                 timings: dict[str, float] | None = None) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.html``, ``statistics.json`` and ``figures/`` into ``study_dir``.

    Runs are split by protocol (the config's order first); tables and figures are those of the
    main protocol, ``statistics.json`` holds every protocol's summary and their comparison.
    The figures and the training pools of the completeness statistics are drawn and rebuilt in
    ``jobs`` worker processes (default: every core; :mod:`rlbam.study.parallel`) while this process
    computes the statistics. ``timings``, when given, gets the wall seconds of each part and the
    workers' CPU seconds (``benchmarks/study_wall.py`` prints them).
    """
    clock = time.perf_counter
    start = clock()
    study_dir = Path(study_dir)
    study_dir.mkdir(parents=True, exist_ok=True)
    # the tau sweep's runs (docs/design.md#adaptive-habituation) stay out of the paper's tables
    runs, sweep = adaptive.split_sweep(runs)
    order = tuple((config or {}).get("protocol") or ()) if isinstance(config, Mapping) else ()
    by_protocol = protocols.split(runs, order) or {(order or (protocols.DEFAULT_PROTOCOL,))[0]: []}
    main = next(iter(by_protocol))
    main_sweep = protocols.split(sweep).get(main, [])
    adaptive_runs = list(by_protocol[main]) + main_sweep
    # The pools the completeness statistics rebuild are the study's training pools: read them from
    # the study's pool cache when its runs left one there (docs/design.md#scene-pool-cache). Set
    # before the workers fork, so that they read it too.
    kept_pools = pool_cache.folder()
    if (study_dir / POOL_CACHE).is_dir():
        pool_cache.use(study_dir / POOL_CACHE)
    try:
        with ReportJobs(jobs) as work:
            # the pools first: the statistics below wait for them, the figures are wanted only at the end
            pools = {js: work.submit("pools", completeness.pool_keys, js)
                     for js in dict.fromkeys(js for rs in by_protocol.values() for js in completeness.pool_jsons(rs))}
            fig_jobs = figures.submit_all(work, by_protocol[main], study_dir / "figures", baselines)
            adaptive_summary = adaptive.summary(adaptive_runs)
            adaptive_jobs = adaptive_figures.submit_all(work, adaptive_runs, study_dir / "figures") if adaptive_summary else {}
            submitted = clock()
            for js, job in pools.items():
                try:
                    completeness.remember_pool_keys(js, job.result())
                except (ValueError, TypeError, KeyError):  # a record this version cannot rebuild: key_overlap notes it
                    pass
            pooled = clock()
            summaries = {p: summary(rs, baselines) for p, rs in by_protocol.items()}
            cov = coverage.summary(runs, baselines, list(summaries))
            computed = clock()
            figs = {name: job.result() for name, job in fig_jobs.items()}
            adaptive_figs = {name: job.result() for name, job in adaptive_jobs.items()}
            drawn = clock()
            workers = work.jobs if work.parallel else 0
    finally:
        pool_cache.use(kept_pools)
    doc = build(study_dir, runs, baselines, config, summaries, figs, adaptive_summary, adaptive_figs, cov)
    md_path, html_path = write_documents(doc, "RLBAM ablation study: report", study_dir)
    extra: dict[str, Any] = {"protocol": main, "coverage": cov,
                             "overview": overview.overview(by_protocol[main], summaries[main], config)}
    if len(summaries) > 1:
        extra["protocols"] = summaries
        extra["sensitivity"] = protocols.sensitivity(summaries)
    if adaptive_summary:
        extra["adaptive"] = adaptive_summary
    write_json(study_dir / "statistics.json", {"paper": {"table_ii": {f"{m}-{mode}": v for (m, mode), v in paper.TABLE_II.items()},
                                                         "table_iii_resets": paper.TABLE_III_RESETS},
                                               **summaries[main], **extra}, nonfinite="null")  # an undefined statistic is null
    if timings is not None:
        timings.update({"start": submitted - start, "waiting for the pools": pooled - submitted,
                        "statistics": computed - pooled, "waiting for the figures": drawn - computed,
                        "documents": clock() - drawn, "total": clock() - start, "workers": float(workers),
                        **{f"cpu {kind}": seconds for kind, seconds in work.cpu.items()}})
    return md_path, html_path
