"""Scoring validation trials: Tables VI and VII, the confusion matrix, the confidence analysis, the gap decomposition."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from rlbam.reporting import paper
from rlbam.world.perception import NOISE_FREE, NOISE_SOURCES, PerceptionNoise
from rlbam.runtime.decision import QPolicy
from rlbam.world.saliency import PAPER, SaliencyProfile
from rlbam.world.scene import (
    N_ACTIONS,
    TARGETS,
)
from rlbam.study.stats import describe, num
from rlbam.validation.protocol import (
    AMBIGUOUS_BAND,
    LOW_SALIENCY,
    CATEGORIES,
    HIGH_CONFIDENCE,
    OVERALL,
    Trial,
    TrialResult,
    ValidationConfig,
    draw_trials,
    perceive_trials,
    run_trials,
)


# ------------------------------------------------------------------------------- analysis


def wilson(k: int, n: int) -> tuple[float | None, float | None]:
    """Wilson score 95 % CI of k successes in n (statsmodels); (None, None) for n = 0."""
    from statsmodels.stats.proportion import proportion_confint

    if n == 0:
        return None, None
    lo, hi = proportion_confint(k, n, alpha=0.05, method="wilson")
    return float(lo), float(hi)


def _categories_in(results: Sequence[TrialResult]) -> list[str]:
    seen = list(dict.fromkeys(r.category for r in results))
    return [c for c in CATEGORIES if c in seen] + [c for c in seen if c not in CATEGORIES]


def _accuracy_row(category: str, rs: Sequence[TrialResult]) -> dict[str, Any]:
    n, k = len(rs), sum(r.correct for r in rs)
    lo, hi = wilson(k, n)
    confs = [r.confidence for r in rs if r.confidence is not None]
    pp = paper.TABLE_VI.get(category)
    return {"category": category, "n": n, "correct": k, "accuracy": k / n if n else None, "ci": [lo, hi],
            "mean_confidence": float(np.mean(confs)) if confs else None,
            "paper": {"n": pp["n"], "accuracy": pp["accuracy"], "ci": list(pp["ci"])} if pp else None}


def table_vi(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Accuracy per category and overall, with Wilson 95 % CIs, beside the paper's Table VI."""
    rows = [_accuracy_row(c, [r for r in results if r.category == c]) for c in _categories_in(results)]
    return {"rows": rows, "overall": _accuracy_row(OVERALL, results)}


def table_vii(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Per-class precision, recall, F1 and support (sklearn) for the eight targets.

    Every class gets a row; one with no trials and no predictions shows 0.000 and support 0, as
    the paper's Table VII shows object gaze. The macro average is over the classes that occur
    as a truth or a prediction (sklearn's default label set; the paper's macro average of
    0.600 / 0.591 / 0.549 is the mean over its four classes other than the unseen object).
    """
    from sklearn.metrics import precision_recall_fscore_support

    y_true = [TARGETS.index(r.truth) for r in results]
    y_pred = [TARGETS.index(r.target) for r in results]
    labels = list(range(N_ACTIONS))
    notes = []
    if not results:
        rows = [{"class": t, "precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 0, "predicted": 0, "in_macro": False,
                 "paper": paper.TABLE_VII.get(t)} for t in TARGETS]
        return {"rows": rows, "macro": {"precision": None, "recall": None, "f1": None, "support": 0, "classes": []},
                "notes": ["no trials: nothing to score"], "paper_macro": paper.TABLE_VII_MACRO}
    p, r, f, s = precision_recall_fscore_support(y_true, y_pred, labels=labels, zero_division=0)
    predicted = np.bincount(y_pred, minlength=N_ACTIONS)
    present = sorted(set(y_true) | set(y_pred))
    mp, mr, mf, _ = precision_recall_fscore_support(y_true, y_pred, labels=present, average="macro", zero_division=0)
    rows = []
    for i, t in enumerate(TARGETS):
        rows.append({"class": t, "precision": float(p[i]), "recall": float(r[i]), "f1": float(f[i]), "support": int(s[i]),
                     "predicted": int(predicted[i]), "in_macro": i in present, "paper": paper.TABLE_VII.get(t)})
    if len(set(y_true)) == 1:
        notes.append(f"every trial's ground truth is {TARGETS[y_true[0]]}: one class only, so the other classes' recall "
                     "is undefined (shown as 0) and the macro average says little")
    absent = [t for i, t in enumerate(TARGETS) if i not in present]
    if absent:
        notes.append(f"no trials and no predictions for {', '.join(absent)}: shown as 0.000 with support 0, "
                     "left out of the macro average")
    wrong_only = [TARGETS[i] for i in present if s[i] == 0]
    if wrong_only:
        notes.append(f"predicted but never the truth: {', '.join(wrong_only)} (precision 0, recall undefined: 0)")
    return {"rows": rows, "macro": {"precision": float(mp), "recall": float(mr), "f1": float(mf), "support": len(results),
                                    "classes": [TARGETS[i] for i in present]},
            "notes": notes, "paper_macro": paper.TABLE_VII_MACRO}


def confusion(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Confusion matrix: rows the ground truth, columns the decision, in TARGETS order."""
    m = np.zeros((N_ACTIONS, N_ACTIONS), dtype=int)
    for r in results:
        m[TARGETS.index(r.truth), TARGETS.index(r.target)] += 1
    return {"labels": list(TARGETS), "matrix": m.tolist()}


def confidence_analysis(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Softmax confidence and Q-margin of correct vs incorrect decisions (Sec. VI.C).

    Welch's t-test (scipy ``ttest_ind(equal_var=False)``) on confidence; mean Q-margins and
    their ratio; Spearman rho of confidence against correctness (0/1); the share of decisions
    with confidence > 0.70 and in 0.40-0.60. Decisions without Q-values (logged fallbacks)
    are left out and counted. Undefined statistics are None with a note saying why.
    """
    from scipy import stats

    scored = [r for r in results if r.confidence is not None]
    notes: list[str] = []
    skipped = len(results) - len(scored)
    if skipped:
        notes.append(f"{skipped} decision(s) without confidence (fallbacks without Q-values) are left out")
    good = [c for r in scored if r.correct and (c := r.confidence) is not None]  # (scored: all have one)
    bad = [c for r in scored if not r.correct and (c := r.confidence) is not None]
    gm = [r.margin for r in scored if r.correct and r.margin is not None]
    bm = [r.margin for r in scored if not r.correct and r.margin is not None]
    out: dict[str, Any] = {"n": len(scored), "without_confidence": skipped,
                           "correct": describe(good), "incorrect": describe(bad),
                           "margin_correct": describe(gm), "margin_incorrect": describe(bm),
                           "t": None, "p": None, "df": None, "margin_ratio": None, "spearman_rho": None, "spearman_p": None,
                           "share_above_070": None, "share_040_060": None}
    if not scored:
        notes.append("no decision with a confidence: nothing to analyse")
        out["notes"] = notes
        out["paper"] = paper.VALIDATION_CONFIDENCE
        return out
    confs = np.array([r.confidence for r in scored], dtype=np.float64)
    out["share_above_070"] = float(np.mean(confs > HIGH_CONFIDENCE))
    lo, hi = AMBIGUOUS_BAND
    out["share_040_060"] = float(np.mean((confs >= lo) & (confs <= hi)))
    if len(good) < 2 or len(bad) < 2:
        why = "no incorrect decisions" if not bad else "no correct decisions" if not good else \
            f"only {min(len(good), len(bad))} {'incorrect' if len(bad) < 2 else 'correct'} decision"
        notes.append(f"Welch's t-test needs at least two decisions in each group: {why}")
    elif max(good) == min(good) and max(bad) == min(bad):
        notes.append("Welch's t-test undefined: confidence does not vary within either group "
                     f"(correct all {good[0]:.3f}, incorrect all {bad[0]:.3f})")
    else:
        res = stats.ttest_ind(good, bad, equal_var=False)
        out["t"], out["p"] = num(res.statistic), num(res.pvalue)
        out["df"] = num(getattr(res, "df", None))
    if gm and bm:
        mean_bad = float(np.mean(bm))
        if mean_bad > 0:
            out["margin_ratio"] = float(np.mean(gm)) / mean_bad
        else:
            notes.append("Q-margin ratio undefined: the incorrect decisions' mean margin is 0")
    elif not bm:
        notes.append("Q-margin ratio undefined: no incorrect decisions")
    correct = np.array([r.correct for r in scored], dtype=np.float64)
    if correct.min() == correct.max():
        notes.append(f"Spearman rho undefined: every decision is {'correct' if correct[0] else 'incorrect'}")
    elif confs.min() == confs.max():
        notes.append(f"Spearman rho undefined: confidence is constant ({confs[0]:.3f}) across decisions")
    else:
        rho, p = stats.spearmanr(confs, correct)
        out["spearman_rho"], out["spearman_p"] = num(rho), num(p)
    out["notes"] = notes
    out["paper"] = paper.VALIDATION_CONFIDENCE
    return out


def oversight_analysis(results: Sequence[TrialResult]) -> dict[str, Any]:
    """How the oversight flag does as an error detector.

    ``caught``: errors it flags (``recall_on_errors`` = caught / errors); ``cost``: correct
    decisions it flags (``cost_share`` = cost / correct decisions); ``precision``: the share of
    flags that are errors; ``unflagged_accuracy``: accuracy of the decisions left unflagged.
    """
    n = len(results)
    flagged = sum(r.oversight for r in results)
    errors = sum(not r.correct for r in results)
    caught = sum(r.oversight and not r.correct for r in results)
    cost = sum(r.oversight and r.correct for r in results)
    correct = n - errors
    unflagged = n - flagged
    notes = []
    if errors == 0:
        notes.append("no errors: the flag has nothing to catch (recall on errors undefined)")
    if flagged == 0:
        notes.append("no decision flagged: precision undefined")
    return {
        "n": n, "flagged": flagged, "flag_rate": flagged / n if n else None, "errors": errors, "caught": caught,
        "missed": errors - caught, "recall_on_errors": caught / errors if errors else None, "cost": cost,
        "cost_share": cost / correct if correct else None, "precision": caught / flagged if flagged else None,
        "unflagged_accuracy": (unflagged - (errors - caught)) / unflagged if unflagged else None, "notes": notes,
    }


def analyse(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Table VI, Table VII, the confusion matrix, the confidence analysis and the oversight
    flag's catch and cost, as one JSON-ready dict (``notes`` say why anything is undefined)."""
    results = list(results)
    notes = [] if results else ["no trials: nothing to analyse"]
    out = {
        "n": len(results),
        "table_vi": table_vi(results),
        "table_vii": table_vii(results),
        "confusion": confusion(results),
        "confidence": confidence_analysis(results),
        "oversight": oversight_analysis(results),
        "notes": notes,
    }
    return out


def paper_consistency() -> dict[str, Any]:
    """What the paper's own quoted numbers imply, recomputed (for the report's notes).

    Table VI's Wilson CIs from its counts; the accuracy Table VII's recalls and supports imply;
    the t of its confidence means and SDs (426 correct, 22 incorrect) by Welch and by Student.
    """
    from scipy import stats

    rows = []
    for cat, v in paper.TABLE_VI.items():
        k = round(v["accuracy"] * v["n"])
        lo, hi = wilson(k, v["n"])
        rows.append({"category": cat, "k": k, "n": v["n"], "ci": [lo, hi], "paper_ci": list(v["ci"]),
                     "matches": abs(lo - v["ci"][0]) < 0.0015 and abs(hi - v["ci"][1]) < 0.0015})
    implied_correct = sum(c["recall"] * c["support"] for c in paper.TABLE_VII.values())
    n = paper.TABLE_VI[OVERALL]["n"]
    k = round(paper.TABLE_VI[OVERALL]["accuracy"] * n)
    c, i = paper.VALIDATION_CONFIDENCE["correct"], paper.VALIDATION_CONFIDENCE["incorrect"]
    welch = stats.ttest_ind_from_stats(c["mean"], c["sd"], k, i["mean"], i["sd"], n - k, equal_var=False)
    student = stats.ttest_ind_from_stats(c["mean"], c["sd"], k, i["mean"], i["sd"], n - k, equal_var=True)
    overall_conf = (c["mean"] * k + i["mean"] * (n - k)) / n
    per_class = [paper.TABLE_VII[t] for t in ("person1", "person2", "person3", "environment")]
    return {
        "table_vi_wilson": rows,
        "table_vii_implied_correct": implied_correct,
        "table_vii_implied_accuracy": implied_correct / n,
        "environment_recall_vs_low_saliency": [paper.TABLE_VII["environment"]["recall"], paper.TABLE_VI[LOW_SALIENCY]["accuracy"]],
        "macro_over_four_classes": {m: float(np.mean([r[m] for r in per_class])) for m in ("precision", "recall", "f1")},
        "welch_t": float(welch.statistic), "welch_p": float(welch.pvalue),
        "student_t": float(student.statistic), "student_p": float(student.pvalue),
        "n_correct": k, "n_incorrect": n - k, "overall_confidence_implied": overall_conf,
    }


# ------------------------------------------------------------------------ gap decomposition


def gap_settings(noise: PerceptionNoise) -> list[tuple[str, PerceptionNoise]]:
    """Noise-free, each source of ``noise`` alone (those that are on), and all together."""
    out = [("noise-free", NOISE_FREE)]
    out += [(name, noise.with_only(name)) for name in NOISE_SOURCES if getattr(noise, name) != 0.0]
    out.append(("all sources", noise))
    return out


SOURCE_LABEL = {"noise-free": "noise-free", "miss_rate": "missed detections only", "distance_sigma_m": "distance noise only",
                "activity_confusion": "activity confusion only", "orientation_sigma_deg": "orientation noise only",
                "all sources": "all sources"}
SOURCE_MEANING = {
    "miss_rate": "missed detections (Kinect tracking failures, occlusion)",
    "distance_sigma_m": "distance noise (proxemic zone errors)",
    "activity_confusion": "activity confusions (misread social cues)",
    "orientation_sigma_deg": "orientation noise (facing / turned / away errors)",
}


def gap_decomposition(policy: QPolicy, config: ValidationConfig = ValidationConfig(), *, trials: Sequence[Trial] | None = None,
                      all_sources: Sequence[TrialResult] | None = None, profile: SaliencyProfile = PAPER,
                      progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """The validation repeated on the same true trials noise-free, with each noise source of
    ``config.noise`` alone, and with all together; the accuracy drop from noise-free of each.

    Against the paper's decomposition of its 4.9-point gap (100 % simulation -> 95.1 % on ARI):

    * "sensor noise and perception errors" (2.5 points) <- our perception-noise drop,
      noise-free minus all sources (with each source's own drop and their interaction);
    * "environmental distribution shift (lighting, spatial layout)" (1.5 points) <- not
      modelled: our simulator has no lighting and the same rooms in training and validation;
    * "genuine policy limitations" (0.9 points) <- 100 % minus the noise-free accuracy.

    ``all_sources``: the results of ``trials`` already run through ``config.noise`` (what
    :func:`~rlbam.validation.report.validate` has), reused instead of running them again.
    """
    if trials is None:
        trials = draw_trials(replace(config, noise=NOISE_FREE), profile=profile)
    settings = []
    for name, noise in gap_settings(config.noise):
        if name == "all sources" and all_sources is not None:
            results = list(all_sources)
        else:
            results = run_trials(policy, perceive_trials(trials, noise, config.seed), config, profile=profile,
                                 progress=progress)
        t6 = table_vi(results)
        settings.append({"setting": name, "label": SOURCE_LABEL[name], "noise": noise.to_dict(),
                         "meaning": SOURCE_MEANING.get(name, ""),
                         "accuracy": t6["overall"]["accuracy"], "ci": t6["overall"]["ci"], "correct": t6["overall"]["correct"],
                         "n": t6["overall"]["n"], "by_category": {r["category"]: r["accuracy"] for r in t6["rows"]}})
    free = settings[0]["accuracy"]
    for s in settings:
        s["drop_points"] = None if free is None or s["accuracy"] is None else 100.0 * (free - s["accuracy"])
    combined = settings[-1]
    singles = [s for s in settings[1:-1]]
    sum_single = sum(s["drop_points"] for s in singles if s["drop_points"] is not None)
    policy_pts = None if free is None else 100.0 * (1.0 - free)
    total = None if combined["accuracy"] is None else 100.0 * (1.0 - combined["accuracy"])
    return {
        "n": len(trials),
        "settings": settings,
        "attribution": {
            "sensor_noise": combined["drop_points"],
            "distribution_shift": None,
            "policy_limitations": policy_pts,
            "total": total,
            "per_source": {s["setting"]: s["drop_points"] for s in singles},
            "sum_of_single_sources": sum_single,
            "interaction": None if combined["drop_points"] is None else combined["drop_points"] - sum_single,
        },
        "mapping": {
            "sensor_noise": "all four perception-noise sources together (noise-free minus all sources): "
                            + "; ".join(SOURCE_MEANING[n] for n in NOISE_SOURCES),
            "distribution_shift": "not modelled: the simulator has no lighting, and validation scenes come from the "
                                  "same scenario generator as training scenes (no layout shift); 0 by construction",
            "policy_limitations": "100 % minus the noise-free accuracy: the policy's own errors on true scenes "
                                  "(fresh simulator frames, so this includes generalisation beyond training scenes)",
        },
        "paper": dict(paper.SIM_TO_REAL_GAP),
    }
