"""Fig. 8 and the validation report (markdown, self-contained HTML, JSON), beside the paper's figures."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.reporting import paper
from rlbam.files.atomic_io import atomic_savefig, write_json
from rlbam.reporting.document import Bullets, Doc, Heading, Image, Para, Table, write_documents
from rlbam.reporting.numbers import DASH, fmt_pct, p_equals
from rlbam.reporting.provenance import code_version
from rlbam.runtime.decision import QPolicy
from rlbam.world.saliency import PAPER, SaliencyProfile
from rlbam.validation.analysis import analyse, confusion, gap_decomposition, paper_consistency
from rlbam.validation.protocol import TrialResult, ValidationConfig, draw_trials, run_trials


# --------------------------------------------------------------------------------- figure


def _label(target: str) -> str:
    return f"person {target[6:]}" if target.startswith("person") else target


def draw_confusion(conf: Mapping[str, Any], path: str | Path, title: str | None = None) -> Path:
    """Fig. 8 from a :func:`confusion` dict: counts in the cells, colour = share of the row
    (recall), rows the ground truth. Classes that are neither a truth nor a decision are left
    out, except the object and the environment (the paper's classes)."""
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from rlbam.reporting.figure_style import DPI, STYLE

    labels = list(conf["labels"])
    m = np.asarray(conf["matrix"], dtype=int)
    keep = [i for i, t in enumerate(labels) if m[i].sum() or m[:, i].sum() or t in ("object", "environment")]
    m = m[np.ix_(keep, keep)]
    names = [_label(labels[i]) for i in keep]
    rows = m.sum(axis=1, keepdims=True)
    share = np.divide(m, rows, out=np.zeros(m.shape, dtype=float), where=rows > 0)
    k = len(keep)
    with rc_context({**STYLE, "axes.spines.top": True, "axes.spines.right": True}):
        fig = Figure(figsize=(1.0 * k + 2.6, 0.85 * k + 1.9), dpi=DPI)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        im = ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0, aspect="equal")
        for i in range(k):
            for j in range(k):
                if m[i, j] == 0 and (i != j or rows[i, 0] == 0):
                    continue
                dark = share[i, j] > 0.55
                ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=11 if k <= 6 else 9.5,
                        fontweight="bold" if i == j else "normal", color="white" if dark else "#1d1d1f")
        ax.set_xticks(range(k), names, rotation=35, ha="right", rotation_mode="anchor")
        ax.set_yticks(range(k), [f"{n}  (n={int(rows[i, 0])})" for i, n in enumerate(names)])
        ax.set_xlabel("predicted gaze target (the policy's decision)")
        ax.set_ylabel("ground truth (EA formula)")
        ax.set_xticks(np.arange(-0.5, k, 1), minor=True)
        ax.set_yticks(np.arange(-0.5, k, 1), minor=True)
        ax.grid(which="minor", color="white", linewidth=1.5)
        ax.tick_params(which="minor", length=0)
        total, correct = int(m.sum()), int(np.trace(m))
        acc = f"{correct / total:.1%}" if total else "n/a"
        ax.set_title(title or f"Fig. 8: confusion matrix, {total} trials, accuracy {acc}")
        bar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
        bar.set_label("share of the row (recall)")
        path = atomic_savefig(fig, path, dpi=DPI, bbox_inches="tight")
    return path


def fig8_confusion(results: Sequence[TrialResult], path: str | Path, title: str | None = None) -> Path:
    """Fig. 8: the confusion matrix of ``results`` as a PNG (matplotlib Agg)."""
    return draw_confusion(confusion(results), path, title)


# --------------------------------------------------------------------------------- report


def _ci(ci: Sequence[float | None] | None) -> str:
    if not ci or ci[0] is None or ci[1] is None:
        return DASH
    return f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] %"


def _n3(x: float | None, digits: int = 3) -> str:
    return DASH if x is None else f"{x:.{digits}f}"


def _peq(p: float | None) -> str:
    """``p = 0.012`` or ``p < 0.001`` (``p = —`` when undefined)."""
    return p_equals(p, missing=DASH)


def _ms(d: Mapping[str, Any], digits: int = 3) -> str:
    if d.get("mean") is None:
        return DASH
    return f"{d['mean']:.{digits}f}" + (f" ± {d['sd']:.{digits}f}" if d.get("sd") is not None else "") + f" (n={d['n']})"


def _pts(x: float | None) -> str:
    return DASH if x is None else f"{x:+.1f}" if x < 0 else f"{x:.1f}"


def table_vi_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    """Table VI as text rows: category, trials, accuracy, CI, then the paper's three."""
    t6 = analysis["table_vi"]
    out = []
    for row in [*t6["rows"], t6["overall"]]:
        pp = row["paper"]
        out.append([row["category"], str(row["n"]), fmt_pct(row["accuracy"]), _ci(row["ci"]), _n3(row["mean_confidence"]),
                    str(pp["n"]) if pp else DASH, fmt_pct(pp["accuracy"]) if pp else DASH, _ci(pp["ci"]) if pp else DASH])
    return out


TABLE_VI_HEADERS = ["Category", "Trials", "Accuracy", "95 % CI", "Mean conf.", "paper n", "paper acc.", "paper 95 % CI"]
TABLE_VII_HEADERS = ["Action class", "Precision", "Recall", "F1", "Support", "Predicted", "paper P", "paper R", "paper F1",
                     "paper support"]


def table_vii_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    t7 = analysis["table_vii"]
    out = []
    for row in t7["rows"]:
        pp = row["paper"]
        name = _label(row["class"]) + ("" if row["in_macro"] else " (no trials)")
        out.append([name, _n3(row["precision"]), _n3(row["recall"]), _n3(row["f1"]), str(row["support"]), str(row["predicted"]),
                    *([_n3(pp["precision"]), _n3(pp["recall"]), _n3(pp["f1"]), str(pp["support"])] if pp else [DASH] * 4)])
    m, pm = t7["macro"], t7["paper_macro"]
    out.append([f"Macro average ({len(m['classes'])} classes)", _n3(m["precision"]), _n3(m["recall"]), _n3(m["f1"]),
                str(m["support"]), "", _n3(pm["precision"]), _n3(pm["recall"]), _n3(pm["f1"]), str(pm["support"])])
    return out


def confidence_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    c = analysis["confidence"]
    pp = c["paper"]
    df = f", df {c['df']:.1f}" if c.get("df") is not None else ""
    return [
        ["Softmax confidence, correct", _ms(c["correct"]), f"{pp['correct']['mean']:.3f} ± {pp['correct']['sd']:.3f}"],
        ["Softmax confidence, incorrect", _ms(c["incorrect"]), f"{pp['incorrect']['mean']:.3f} ± {pp['incorrect']['sd']:.3f}"],
        ["Welch's t (correct vs incorrect)", f"t = {_n3(c['t'], 2)}{df}, {_peq(c['p'])}", f"t = {pp['t']:.2f}, p = {pp['p_text']}"],
        ["Q-margin, correct (mean)", _ms(c["margin_correct"]), f"{pp['margin_correct']:.3f}"],
        ["Q-margin, incorrect (mean)", _ms(c["margin_incorrect"]), f"{pp['margin_incorrect']:.3f}"],
        ["Q-margin ratio correct / incorrect", DASH if c["margin_ratio"] is None else f"{c['margin_ratio']:.2f}x",
         f"{pp['margin_ratio']:.2f}x"],
        ["Spearman rho (confidence vs correctness)", f"{_n3(c['spearman_rho'], 2)}, {_peq(c['spearman_p'])}",
         f"{pp['spearman_rho']:.2f}, p {pp['spearman_p_text'].replace('<', '< ')}"],
        ["Decisions with confidence > 0.70", fmt_pct(c["share_above_070"], 0), fmt_pct(pp["share_above_070"], 0)],
        ["Decisions with confidence 0.40-0.60", fmt_pct(c["share_040_060"], 0), fmt_pct(pp["share_040_060"], 0)],
    ]


def oversight_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    o = analysis["oversight"]
    return [
        ["Decisions flagged", f"{o['flagged']} of {o['n']} ({fmt_pct(o['flag_rate'])})"],
        ["Errors caught (recall on errors)", f"{o['caught']} of {o['errors']} ({fmt_pct(o['recall_on_errors'])})"],
        ["Errors missed", str(o["missed"])],
        ["Correct decisions flagged (the cost)", f"{o['cost']} of {o['n'] - o['errors']} ({fmt_pct(o['cost_share'])})"],
        ["Precision of the flag (flags that are errors)", fmt_pct(o["precision"])],
        ["Accuracy of unflagged decisions", fmt_pct(o["unflagged_accuracy"])],
    ]


GAP_HEADERS = ["Setting", "Accuracy", "95 % CI", "Drop from noise-free (points)", "What it models"]


def gap_rows(gap: Mapping[str, Any], details: bool = True) -> list[list[str]]:
    """The gap table as text rows; ``details`` adds the last column (what each setting models)."""
    out = []
    for s in gap["settings"]:
        noise = ", ".join(f"{k}={v:g}" for k, v in s["noise"].items() if v) or "no perception noise: the true scenes"
        out.append([s["label"], fmt_pct(s["accuracy"]), _ci(s["ci"]), _pts(s["drop_points"]),
                    (s["meaning"] + f" [{noise}]") if s["meaning"] else noise])
    a = gap["attribution"]
    out.append(["sum of single sources", "", "", _pts(a["sum_of_single_sources"]), ""])
    out.append(["interaction (all minus sum)", "", "", _pts(a["interaction"]),
                "negative: several sources break the same trials (and the draws differ); positive: they compound"])
    return out if details else [row[:-1] for row in out]


ATTRIBUTION_HEADERS = ["Part of the gap (paper's term)", "paper (points)", "ours (points)", "our counterpart"]


def attribution_rows(gap: Mapping[str, Any], details: bool = True) -> list[list[str]]:
    """The paper's three parts beside ours; ``details`` adds which of our parts is which."""
    a, pp, mp = gap["attribution"], gap["paper"], gap["mapping"]
    out = [
        ["Sensor noise and perception errors", f"{pp['sensor_noise']:.1f}", _pts(a["sensor_noise"]), mp["sensor_noise"]],
        ["Environmental distribution shift (lighting, layout)", f"{pp['distribution_shift']:.1f}", "not modelled",
         mp["distribution_shift"]],
        ["Genuine policy limitations", f"{pp['policy_limitations']:.1f}", _pts(a["policy_limitations"]), mp["policy_limitations"]],
        ["Total gap from 100 %", f"{pp['total']:.1f}", _pts(a["total"]), "100 % minus the accuracy with all noise sources"],
    ]
    return out if details else [row[:-1] for row in out]


def consistency_notes() -> list[str]:
    c = paper_consistency()
    ok = all(r["matches"] for r in c["table_vi_wilson"])
    mac = c["macro_over_four_classes"]
    return [
        ("Table VI's 95 % CIs are the Wilson intervals of its counts (e.g. 426 of 448 correct overall)" if ok else
         "Some of Table VI's CIs differ from the Wilson intervals of its counts: "
         + "; ".join(f"{r['category']} {r['k']}/{r['n']}: {_ci(r['ci'])} vs {_ci(r['paper_ci'])}" for r in c["table_vi_wilson"]
                     if not r["matches"])) + ".",
        f"Table VII's recalls and supports imply {c['table_vii_implied_correct']:.0f} correct of 448 "
        f"({fmt_pct(c['table_vii_implied_accuracy'])}), not the 95.1 % of Table VI; its environment recall "
        f"{c['environment_recall_vs_low_saliency'][0]:.3f} (support 67) cannot be the Low Saliency accuracy "
        f"{fmt_pct(c['environment_recall_vs_low_saliency'][1])} if those 67 states' ground truth is the environment. "
        "We put our numbers beside both tables as printed.",
        f"Table VII's macro average is the mean over its four classes without the unseen object class "
        f"({mac['precision']:.3f} / {mac['recall']:.3f} / {mac['f1']:.3f}); ours is over the classes that occur.",
        f"From the quoted confidences (0.752 ± 0.221, n = {c['n_correct']}; 0.562 ± 0.318, n = {c['n_incorrect']}) Welch's "
        f"t is {c['welch_t']:.2f} ({_peq(c['welch_p'])}) and Student's t {c['student_t']:.2f} ({_peq(c['student_p'])}); "
        "neither is the printed t = 3.21, p = 0.002.",
        f"The two confidence means imply an overall mean of {c['overall_confidence_implied']:.4f}; Sec. VII prints 0.742.",
    ]


def build_report(analysis: Mapping[str, Any], gap: Mapping[str, Any] | None, config: ValidationConfig | None,
                 fig_path: Path, source: str | None = None, version: Mapping[str, Any] | None = None,
                 ticks: Mapping[str, Any] | None = None):
    doc = Doc()
    n = analysis["n"]
    doc.add(Para(f"Real-world validation protocol of the paper (Sec. VI.C): {n} trials"
                 + (f" from {source}" if source else "") + ". Every number is computed here, except those marked *paper*, "
                 "quoted from the paper (Tables VI-VII, Sec. VI.C and VII)."))
    version = version or code_version()
    rows = [["Source", source or DASH], ["Trials", str(n)],
            ["Code", f"rlbam {version['version']}" + (f", commit {version['commit'][:12]}" if version["commit"] else "")]]
    if config is not None:
        rows += [["Trials per category", ", ".join(f"{k} {v}" for k, v in config.counts.items())],
                 ["Perception noise", config.noise.describe()], ["Seed", str(config.seed)],
                 ["Initial gaze", config.initial_gaze],
                 ["Oversight thresholds", f"confidence < {config.min_confidence:g} or margin < {config.min_margin:g}"],
                 ["Trials per simulated stream", f"up to {config.trials_per_stream}, frames >= {config.min_frame_gap_s:g} s apart, "
                                                 f"{config.stream_seconds:g} s streams"]]
    doc.add(Heading(2, "1. Protocol"), Table(["", "value"], rows))
    if config is not None:
        doc.add(Para("Trials are frames of the simulator's protocol scenarios with exactly 1, 2 or 3 persons present, and "
                     "empty rooms for low saliency. Ground truth: the EA argmax of the true scene (Eq. 3); the decision: the "
                     "policy on the perceived scene (the true one through the perception-noise model), through the robot's "
                     "GazeDecider, once per trial."))
    if analysis["notes"]:
        doc.add(Bullets(list(analysis["notes"])))
    if ticks is not None:
        from rlbam.validation.robot_ticks import TICK_HEADERS, tick_rows

        doc.add(Heading(2, "Robot log: ticks and trials"),
                Para("The log's lines are ticks of the 30 Hz loop. Consecutive policy/hold ticks with the same true target "
                     "form one trial (its decision: the target looked at for most of its ticks); the tables below score "
                     "those trials, so that their intervals do not treat correlated ticks as independent. Stale, empty "
                     "and fallback ticks are counted apart with their own checks, never as a wrong gaze "
                     "(docs/design.md#robot-logs-scored-as-trials)."),
                Table(TICK_HEADERS, tick_rows(ticks), "Tick-level and trial-level accuracy, and the fallback checks"))
    seen = analysis.get("training_overlap")
    if seen:  # trials on a scene the policy trained on (the empty room of every simulator pool)
        if seen["equal"] is None:
            doc.add(Para(f"Trials equal to a training scene: not checked ({seen['pool']})."))
        else:
            doc.add(Para(f"**Trials equal to a training scene**: {seen['equal']} of {seen['n']} perceived trial scenes are "
                         f"scenes of the policy's training pool ({seen['pool']}); on them the policy is scored on what it "
                         "trained on. Accuracy with them, without them, and on them alone:"),
                    Table(["", "trials", "accuracy"],
                          [["all trials", str(seen["n"]), fmt_pct(seen["accuracy"])],
                           ["without the training scenes", str(seen["n"] - seen["equal"]), fmt_pct(seen["accuracy_without"])],
                           ["the training scenes alone", str(seen["equal"]), fmt_pct(seen["accuracy_of_equal"])]],
                          "Validation trials that equal a training scene"))
    doc.add(Heading(2, "2. Table VI: accuracy by state category"),
            Table(TABLE_VI_HEADERS, table_vi_rows(analysis), "Table VI (ours beside the paper's)"))
    doc.add(Heading(2, "3. Fig. 8: confusion matrix"), Image(fig_path, fig_path.name,
            "Fig. 8: rows the ground truth, columns the decision; counts in the cells, colour the share of the row."))
    t7 = analysis["table_vii"]
    doc.add(Heading(2, "4. Table VII: per-class metrics"),
            Para("Precision, recall, F1 and support per gaze target (scikit-learn). The paper's experimenter k is our "
                 "person k."), Table(TABLE_VII_HEADERS, table_vii_rows(analysis), "Table VII (ours beside the paper's)"))
    if t7["notes"]:
        doc.add(Bullets(list(t7["notes"])))
    c = analysis["confidence"]
    doc.add(Heading(2, "5. Confidence analysis"),
            Para("Softmax confidence (temperature 1) at the chosen target and Q-margin (best minus second-best Q), correct "
                 "vs incorrect decisions; Welch's t-test (scipy), Spearman rho of confidence against correctness (0/1)."),
            Table(["Metric", "ours", "paper"], confidence_rows(analysis), "Confidence (ours beside the paper's)"))
    if c["notes"]:
        doc.add(Bullets(list(c["notes"])))
    o = analysis["oversight"]
    doc.add(Heading(2, "6. The oversight flag as an error detector"),
            Para("The paper proposes asking a human when confidence < 0.60 or the Q-margin < 1.5 (Sec. VI.C) but reports "
                 "no figures for it; here is what the flag catches and what it costs."),
            Table(["Metric", "ours"], oversight_rows(analysis), "Oversight flag"))
    if o["notes"]:
        doc.add(Bullets(list(o["notes"])))
    if gap is not None:
        doc.add(Heading(2, "7. Sim-to-real gap decomposition"),
                Para(f"The same {gap['n']} true trials, perceived noise-free, through each noise source alone and through "
                     "all together (each trial's noise generator is the same in every setting). The paper decomposes its "
                     "4.9-point gap (100 % in simulation, 95.1 % on ARI) into sensor noise 2.5, distribution shift 1.5 "
                     "and policy limitations 0.9 points."),
                Table(GAP_HEADERS, gap_rows(gap), "Accuracy per perception setting"),
                Table(ATTRIBUTION_HEADERS, attribution_rows(gap), "The gap, ours beside the paper's"))
    doc.add(Heading(2, "8. Notes on the paper's numbers"),
            Para("Recomputed from the quoted values (rlbam.reporting.paper), not from our trials:"), Bullets(consistency_notes()))
    return doc


def write_validation_report(out_dir: str | Path, analysis: Mapping[str, Any], gap: Mapping[str, Any] | None = None,
                            config: ValidationConfig | None = None, *, source: str | None = None,
                            ticks: Mapping[str, Any] | None = None) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.html`` (self-contained: the figure embedded),
    ``validation.json`` and ``fig8.png`` into ``out_dir``; return the two report paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = draw_confusion(analysis["confusion"], out_dir / "fig8.png")
    version = code_version()  # a few git calls: once
    doc = build_report(analysis, gap, config, fig, source, version, ticks)
    md, html = write_documents(doc, "RLBAM real-world validation protocol: report", out_dir)
    write_json(out_dir / "validation.json", {
        "source": source, "code": version, "config": config.to_dict() if config is not None else None,
        "analysis": analysis, "gap": gap, "robot_ticks": ticks,
        "paper": {"table_vi": paper.TABLE_VI, "table_vii": paper.TABLE_VII, "table_vii_macro": paper.TABLE_VII_MACRO,
                  "confidence": paper.VALIDATION_CONFIDENCE, "sim_to_real_gap": paper.SIM_TO_REAL_GAP,
                  "consistency": paper_consistency()},
    }, nonfinite="null")  # an undefined figure (e.g. precision of a class never chosen) is null
    return md, html


def validate(policy: QPolicy, config: ValidationConfig = ValidationConfig(), *, gap: bool = True, profile: SaliencyProfile = PAPER,
             progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Draw the trials, run them, analyse them and (``gap``) decompose the gap: ``{"trials",
    "results", "analysis", "gap"}``. ``progress(n)`` is called as trials are drawn and decided
    (total ``config.n_trials * (1 + settings)`` with the gap, else ``2 * n_trials``)."""
    trials = draw_trials(config, profile=profile, progress=progress)
    results = run_trials(policy, trials, config, profile=profile, progress=progress)
    out: dict[str, Any] = {"trials": trials, "results": results, "analysis": analyse(results), "gap": None}
    if gap:
        out["gap"] = gap_decomposition(policy, config, trials=trials, all_sources=results, profile=profile,
                                       progress=progress)
    return out
