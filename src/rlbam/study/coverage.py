"""What the runs trained on and how they do where the hard rules decide (docs/design.md#training-scenes).

Three report sections beside the paper's tables, every number computed from the stored runs
and baselines:

* the training distribution of one run per method and protocol, beside the test set's composition;
* the K further draws of 51 (docs/design.md#further-draws): mean ± SE over the draws, overall and per
  deciding factor, for every configuration and both controllers;
* the learners and controllers per training pool: test set, stress set (overall and the hard
  factors), the K draws and fresh simulator frames by person count, one column group per protocol.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rlbam.files.run_record import RunRecord, value_at
from rlbam.reporting.document import Doc, Heading, Para, Table
from rlbam.reporting.numbers import DASH, fmt_cell, fmt_mean_sd, fmt_pct
from rlbam.study import protocols, stats

CONTROLLERS: tuple[str, ...] = ("rule-based", "rule-based-s")
#: Factors of the K-draw and training tables (rlbam.world.training_distribution.FACTORS, less slot).
FACTORS: tuple[str, ...] = ("ea", "priority", "memory", "orientation", "distance", "object", "environment")
STRESS_FACTORS: tuple[str, ...] = ("priority", "eam", "orientation", "distance")


def _get(d: Any, *path: str) -> Any:
    for key in path:
        if not isinstance(d, Mapping):
            return None
        d = d.get(key)
    return d


def _mean_sd(values: Sequence[float | None]) -> dict[str, Any]:
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return {"mean": None, "sd": None, "n": 0}
    return {"mean": float(np.mean(vals)), "sd": float(np.std(vals, ddof=1)) if len(vals) > 1 else None, "n": len(vals)}


def _mean_se(values: Sequence[float]) -> dict[str, Any]:
    vals = [float(v) for v in values]
    if not vals:
        return {"mean": None, "se": None, "n": 0}
    se = float(np.std(vals, ddof=1) / np.sqrt(len(vals))) if len(vals) > 1 else None
    return {"mean": float(np.mean(vals)), "se": se, "n": len(vals)}


def _draws_of(runs: Sequence[RunRecord]) -> dict[str, Any] | None:
    """Mean ± SE over the K draws of each draw's first-gaze accuracy averaged over ``runs``
    (overall and per factor); None when no run holds draws."""
    per_run = [p for r in runs if (p := value_at(r, "evaluation.draws.per_draw"))]
    if not per_run:
        return None
    k = min(len(p) for p in per_run)

    def over_draws(pick: Any) -> dict[str, Any]:
        cols = []
        for d in range(k):
            vals = [v for p in per_run if (v := pick(p[d])) is not None]
            if vals:
                cols.append(float(np.mean(vals)))
        return _mean_se(cols)

    out = {"overall": over_draws(lambda row: row["first_gaze_accuracy"]), "runs": len(per_run), "draws": k}
    for f in FACTORS:
        out[f] = over_draws(lambda row, f=f: row["by_factor"].get(f))
    return out


def summary(runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None,
            order: Sequence[str] = ()) -> dict[str, Any]:
    """Everything the three sections show (also what ``statistics.json`` keeps under ``coverage``)."""
    from rlbam.world.data import load_test_states
    from rlbam.world.training_distribution import of_states

    by_protocol = protocols.split(runs, order)
    test_comp = {name: of_states(load_test_states(name=name)) for name in ("test", "stress")}
    from rlbam.world.data.draws import load_draws

    draws_comp = of_states([s for d in load_draws() for s in d])
    distributions: dict[str, list[dict[str, Any]]] = {}
    table: dict[str, list[dict[str, Any]]] = {}
    draws: dict[str, list[dict[str, Any]]] = {}
    for p, rs in by_protocol.items():
        groups = stats.group_runs(rs)
        dist_rows = []
        for method in dict.fromkeys(m for m, _ in groups):
            mode = next(mode for m, mode in groups if m == method)
            seed = sorted(groups[(method, mode)], key=stats.seed_key)[0]
            run = groups[(method, mode)][seed]
            d = run.training.distribution
            if d:
                dist_rows.append({"run": run.name or f"{method}-{mode}-s{seed}", "method": method,
                                  "distribution": d})
        distributions[p] = dist_rows
        rows, drows = [], []
        for (method, mode), by_seed in groups.items():
            group = list(by_seed.values())
            row = {"label": stats.label(method, mode), "n": len(group),
                   "test": _mean_sd([value_at(r, "evaluation.metrics.first_gaze_accuracy") for r in group]),
                   "stress": _mean_sd([value_at(r, "evaluation.stress.overall.first_gaze_accuracy") for r in group])}
            for f in STRESS_FACTORS:
                row[f"stress_{f}"] = _mean_sd([value_at(r, f"evaluation.stress.by_decided_by.{f}.first_gaze_accuracy") for r in group])
            row["draws"] = _mean_sd([value_at(r, "evaluation.draws.first_gaze_accuracy.mean") for r in group])
            for bucket in ("3", "4-6"):
                row[f"fresh_{bucket}"] = _mean_sd([value_at(r, f"evaluation.generalisation.by_persons.{bucket}.first_gaze_accuracy")
                                                  for r in group])
            row["fresh"] = _mean_sd([value_at(r, "evaluation.generalisation.first_gaze_accuracy") for r in group])
            rows.append(row)
            dr = _draws_of(group)
            if dr:
                drows.append({"label": stats.label(method, mode), **dr})
        table[p] = rows
        draws[p] = drows
    controllers, controller_draws = [], []
    for name in CONTROLLERS:
        b = (baselines or {}).get(name)
        if not b:
            continue
        row = {"label": name, "n": 1, "test": {"mean": _get(b, "overall", "first_gaze_accuracy")},
               "stress": {"mean": _get(b, "stress", "overall", "first_gaze_accuracy")},
               "draws": {"mean": _get(b, "draws", "first_gaze_accuracy", "mean")},
               "fresh": {"mean": _get(b, "generalisation", "first_gaze_accuracy")}}
        for f in STRESS_FACTORS:
            row[f"stress_{f}"] = {"mean": _get(b, "stress", "by_decided_by", f, "first_gaze_accuracy")}
        for bucket in ("3", "4-6"):
            row[f"fresh_{bucket}"] = {"mean": _get(b, "generalisation", "by_persons", bucket, "first_gaze_accuracy")}
        controllers.append(row)
        dr = b.get("draws")
        if dr:
            controller_draws.append({"label": name, "runs": 1, "draws": dr["draws"], "overall": dr["first_gaze_accuracy"],
                                     **{f: dr["by_factor"].get(f, {"mean": None}) for f in FACTORS}})
    return {"protocols": list(by_protocol), "test_composition": test_comp, "draws_composition": draws_comp,
            "distributions": distributions, "table": table, "controllers": controllers, "draws": draws,
            "controller_draws": controller_draws}


def _share(d: Mapping[str, Any], part: str, key: str) -> str:
    v = _get(d, part, key)
    return fmt_pct(v) if v is not None else DASH


def _mean_pm_se(e: Mapping[str, Any] | None) -> str:
    if not e or e.get("mean") is None:
        return DASH
    return fmt_cell(e["mean"], 3) + ("" if e.get("se") is None else f" ± {fmt_cell(e['se'], 3)}")


def add_sections(doc: Doc, cov: Mapping[str, Any], first: int) -> None:
    """The three sections, numbered from ``first``."""
    ps = cov["protocols"]
    n = first
    # -- the training distribution
    doc.add(Heading(2, f"{n}. Training scenes: what the runs trained on"),
            Para("Counted over each run's training episodes (docs/design.md#training-scenes): the share of each person "
                 "count and deciding factor (the object and the environment when they are the target), the distinct "
                 "frames and observations met, and the largest share of one frame. One run per method and protocol "
                 "(its first mode and seed); the test set's, the K draws' and the stress set's composition (each state "
                 "once) beside them."))
    columns: list[tuple[str, Mapping[str, Any]]] = []
    for p in ps:
        for row in cov["distributions"].get(p, []):
            columns.append((f"{row['run']}", row["distribution"]))
    columns += [("test set", cov["test_composition"]["test"]), ("K draws", cov["draws_composition"]),
                ("stress set", cov["test_composition"]["stress"])]
    rows = [[f"{c} person{'s' if c != '1' else ''}"] + [_share(d, "persons", c) for _, d in columns]
            for c in ("0", "1", "2", "3", "4", "5", "6")]
    rows += [[f"decided by {f}" if f not in ("object", "environment") else f"target: {f}"]
             + [_share(d, "factors", f) for _, d in columns] for f in FACTORS]
    rows.append(["episodes (states)"] + [fmt_cell(d.get("episodes")) for _, d in columns])
    rows.append(["distinct frames"] + [fmt_cell(d.get("distinct_frames")) for _, d in columns])
    rows.append(["distinct observations"] + [fmt_cell(d.get("distinct_observations")) for _, d in columns])
    rows.append(["largest share of one frame"] + [fmt_pct(d.get("largest_frame_share"), 2) for _, d in columns])
    rows.append(["pool"] + [str(d.get("scene_pool") or DASH) for _, d in columns])
    if any(p for p in cov["distributions"].values()):
        doc.add(Table(["", *[name for name, _ in columns]], rows, "Training distribution beside the test sets' composition"))
    else:
        doc.add(Para("No run record holds its training distribution (records written before issue 19)."))
    n += 1
    # -- the K draws
    doc.add(Heading(2, f"{n}. The K further draws of 51"),
            Para("First-gaze accuracy on K independent draws of 51 states (docs/design.md#further-draws), drawn as the "
                 "test set is, each with states of every hard factor: mean ± SE over the draws (each draw's accuracy "
                 "averaged over a configuration's seeds), overall and per deciding factor. Controllers: one "
                 "evaluation each. The shipped test set is one more such draw, but with no memory or priority state."))
    headers = ["Protocol", "Policy", "runs", "draws", "overall"] + list(FACTORS)
    rows = []
    for p in ps:
        for r in cov["draws"].get(p, []):
            rows.append([p, r["label"], str(r["runs"]), str(r["draws"]), _mean_pm_se(r["overall"])]
                        + [_mean_pm_se(r.get(f)) for f in FACTORS])
    for r in cov["controller_draws"]:
        rows.append(["—", r["label"], "1", str(r["draws"]), _mean_pm_se(r["overall"])] + [_mean_pm_se(r.get(f)) for f in FACTORS])
    if rows:
        doc.add(Table(headers, rows, "K further draws: first-gaze accuracy, mean ± SE over draws"))
    else:
        doc.add(Para("No run or baseline was scored on the K draws (the study's `draws` is 0, or its records predate them)."))
    n += 1
    # -- learners and controllers per pool
    doc.add(Heading(2, f"{n}. Learners and controllers per training pool"),
            Para("First-gaze accuracy, mean ± SD over seeds, per protocol (held-out: the stratified pool; "
                 "held-out-2000: the earlier 2,000-frame pool; docs/design.md#training-scenes): the test set, the stress "
                 "set overall and where priority, memory (eam), orientation or distance decides, the K draws' mean, and "
                 "fresh simulator frames overall and with 3 and 4-6 persons. Controllers do not train: one row each."))
    keys = ["test", "stress"] + [f"stress_{f}" for f in STRESS_FACTORS] + ["draws", "fresh", "fresh_3", "fresh_4-6"]
    names = ["test set", "stress set"] + [f"stress: {f}" for f in STRESS_FACTORS] + ["K draws", "fresh frames",
                                                                                     "fresh: 3 persons", "fresh: 4-6"]
    rows = []
    for p in ps:
        for r in cov["table"].get(p, []):
            rows.append([p, r["label"], str(r["n"])] + [fmt_mean_sd(r[k], 3) for k in keys])
    for r in cov["controllers"]:
        rows.append(["—", r["label"], "1"] + [fmt_mean_sd(r[k], 3) for k in keys])
    if rows:
        doc.add(Table(["Protocol", "Policy", "n", *names], rows, "Learners and controllers per training pool"))


__all__ = ["add_sections", "summary"]
