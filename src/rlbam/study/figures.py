"""Figures 2-7 of the paper, drawn from stored run records (matplotlib, Agg, object API, PNG).

One colour per method (DQL blue, VQL orange, MOL green); EPS is the solid colour, HAB a lighter
shade of it with hatching (bars) or a diamond marker (Fig. 7). Error bars are +-1 SD over the
runs (ddof = 1), except Fig. 7's 95 % t-based confidence intervals. Every figure function takes
the runs and an output path and returns the path; a configuration without runs is marked "n/a"
rather than failing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter, PercentFormatter

from rlbam.agents.registry import SpecField
from rlbam.files.run_record import RunRecord
from rlbam.reporting import metrics as metric_table
from rlbam.reporting import paper
from rlbam.reporting.figure_style import DPI, STYLE
from rlbam.reporting.legibility import save_legible
from rlbam.reporting.value_labels import ValueLabels, place_labels
from rlbam.study import stats
from rlbam.study.baselines import baseline_overall

#: Every registered learner's colour (the registry's ``color``, read live).
COLORS: Mapping[str, str] = SpecField("color")
OTHER_COLOR = "#7f7f7f"  # a method no learner of the registry names
HAB_HATCH = "///"
MAX_POINTS = 500  # Fig. 5: at most this many points per curve (block means)

Runs = Sequence[RunRecord]


def color(method: str) -> str:
    return COLORS.get(method, OTHER_COLOR)


def shade(method: str, mode: str) -> tuple[float, float, float]:
    """The method's colour for EPS; a lighter shade of it for HAB."""
    rgb = np.asarray(to_rgb(color(method)))
    return tuple(rgb if mode == "eps" else 1 - 0.55 * (1 - rgb))


def new_figure(width: float, height: float, ncols: int = 1, sharey: bool = False) -> tuple[Figure, list]:
    """A figure of ``ncols`` axes in a row, at the report's DPI, drawn off-screen (Agg)."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained" if ncols > 1 else None)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, ncols, squeeze=False, sharey=sharey)[0].tolist()
    return fig, axes


def save_figure(fig: Figure, path: str | Path) -> Path:
    """The figure as a PNG at ``path``, written atomically (a kill leaves the old figure or the
    new), its smallest font recorded for the legibility check (rlbam.reporting.legibility)."""
    return save_legible(fig, path, DPI)


def _methods(groups) -> list[str]:
    return stats.methods_in(groups)


def _mode_legend(ax, extra: Sequence[Any] = (), below: float = -0.17) -> None:
    """EPS / HAB legend in a row below the axes (never over the bars)."""
    handles = [Patch(facecolor="#9a9a9a", edgecolor="#444444", label="EPS (epsilon decay)"),
               Patch(facecolor="#e6e6e6", edgecolor="#444444", hatch=HAB_HATCH, label="HAB (habituation)"), *extra]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, below), ncol=len(handles), frameon=False)


PAPER_MARKER = {"marker": "D", "s": 30, "facecolor": "white", "edgecolor": "#222222", "linewidth": 1.1, "zorder": 5}


def _paper_handle(label: str = "paper's mean (Table II)") -> Line2D:
    return Line2D([], [], marker="D", linestyle="none", markerfacecolor="white", markeredgecolor="#222222", label=label)


LABEL_PT = 11.0  # a bar's value label


def _bars(ax, groups, key: str, *, fmt: str, percent: bool = False, ylim: tuple[float, float] | None = None,
          paper_shift: float = 0.0, width: float = 0.38) -> ValueLabels:
    """Grouped bars, method x mode, mean +- 1 SD with the mean written above each bar, and the
    paper's Table II mean as a white diamond on each bar that has one (``marks``: none drawn
    when empty). The labels start above their error bars; :func:`place_labels` moves them clear."""
    methods = _methods(groups)
    tops, entries = [], []
    for i, method in enumerate(methods):
        for j, mode in enumerate(stats.MODES):
            x = i + (j - 0.5) * width
            st = stats.describe(stats.series(groups.get((method, mode), {}), key).values())
            entries.append((x, method, mode, st))
            if st["n"]:
                tops.append(st["mean"] + (st["sd"] or 0.0))
            pv = stats.paper_ii(method, mode, key)
            if pv is not None and method in methods:
                tops.append(pv)
    top = max(tops) if tops else 1.0
    if ylim is None:
        ylim = (0.0, top * 1.18 if top > 0 else 1.0)
    ax.set_ylim(*ylim)
    ax.set_xlim(-0.6, len(methods) - 0.4)
    span = ylim[1] - ylim[0]
    out = ValueLabels(ax)
    for x, method, mode, st in entries:
        pv = stats.paper_ii(method, mode, key)
        pv = None if pv is None else pv - paper_shift  # on our count (steps: the paper's minus its offset)
        if pv is not None:  # at the bar's right edge: clear of the value written above the bar's centre
            out.marks.append(ax.scatter([x + 0.36 * width], [min(pv, ylim[1])], **PAPER_MARKER))
        if not st["n"]:
            ax.text(x, ylim[0] + 0.02 * span, "n/a", ha="center", va="bottom", fontsize=11, color="#555555")
            continue
        ax.bar(x, st["mean"], width * 0.92, color=shade(method, mode), edgecolor=color(method), linewidth=1.2,
               hatch=HAB_HATCH if mode == "hab" else None, zorder=2)
        if st["sd"]:
            ax.errorbar(x, st["mean"], yerr=st["sd"], fmt="none", ecolor="#222222", elinewidth=1.1, capsize=4, zorder=3)
        value = st["mean"] * (100 if percent else 1)
        label_y = min(st["mean"] + (st["sd"] or 0.0), ylim[1]) + 0.012 * span  # just above the error bar
        out.texts.append(ax.text(x, label_y, fmt.format(value) + (" %" if percent else ""), ha="center",
                                 va="bottom", fontsize=LABEL_PT, zorder=6))
    for artist in (*out.texts, *out.marks):  # the layout is computed without them, so placing them cannot move it
        artist.set_in_layout(False)
    ax.set_xticks(range(len(methods)))
    ax.set_xticklabels([stats.METHOD_LONG_NAMES.get(m, m.upper()).replace(" ", "\n", 1) for m in methods])
    if percent:
        ax.yaxis.set_major_formatter(PercentFormatter(1.0, decimals=0))
    ax.grid(axis="y", color="#dddddd", linewidth=0.8, zorder=0)
    ax.set_axisbelow(True)
    return out


def _n_text(groups) -> str:
    ns = sorted({len(v) for v in groups.values()})
    if not ns:
        return "no runs"
    return f"{seeds_text(ns[0])} per configuration" if len(ns) == 1 else f"{ns[0]}-{ns[-1]} seeds per configuration"


def seeds_text(n: int) -> str:
    """``1 seed`` / ``n seeds``."""
    return f"{n} seed" if n == 1 else f"{n} seeds"


def fig2_success(runs: Runs, path: str | Path, baselines: Mapping[str, Any] | None = None) -> Path:
    """Fig. 2: success rate per method x mode, mean +- 1 SD; the rule-based controller's as a line."""
    groups = stats.group_runs(runs)
    with rc_context(STYLE):
        fig, (ax,) = new_figure(8.0, 5.0)
        labels = _bars(ax, groups, "success_rate", fmt="{:.1f}", percent=True, ylim=(0.0, 1.16))
        extra = [_paper_handle()] if labels.marks else []
        # the random policy's too: success within 50 steps says little alone
        for name, shown, style in (("rule-based", "rule-based controller", ":"), ("random", "random policy", "--")):
            rb = baseline_overall(baselines, name)
            if rb and stats.num(rb.get("success_rate")) is not None:
                ax.axhline(rb["success_rate"], color="#333333", linestyle=style, linewidth=1.4, zorder=5)
                extra.append(Line2D([], [], color="#333333", linestyle=style, linewidth=1.4,  # type: ignore[arg-type]  # ":" or "--", two of the stub's Literal styles
                                    label=f"{shown} ({100 * rb['success_rate']:.1f} %)"))
        ax.set_ylabel("Success rate (goal within 50 steps)")
        ax.set_title(f"Fig. 2  Success rate on the test episodes (mean ± 1 SD, {_n_text(groups)})")
        _mode_legend(ax, extra)
        place_labels(fig, [labels], PAPER_MARKER)
        return save_figure(fig, path)


def fig3_steps(runs: Runs, path: str | Path) -> Path:
    """Fig. 3: average steps over every test episode (a failure as 50), mean +- 1 SD; the paper's
    means moved onto our count (minus its apparent offset of one, docs/design.md#step-counts)."""
    groups = stats.group_runs(runs)
    with rc_context(STYLE):
        fig, (ax,) = new_figure(8.0, 5.0)
        labels = _bars(ax, groups, "avg_steps", fmt=f"{{:.{metric_table.DECIMALS['avg_steps']}f}}",
                       paper_shift=stats.PAPER_STEP_OFFSET)
        ax.set_ylabel("Average steps (decisions; every episode, a failure as 50)")
        ax.set_title(f"Fig. 3  Average steps per test episode (mean ± 1 SD, {_n_text(groups)})")
        handle = _paper_handle(f"paper's mean (Table II) − {stats.PAPER_STEP_OFFSET:g}, on our count")
        _mode_legend(ax, [handle] if labels.marks else [])
        place_labels(fig, [labels], PAPER_MARKER)
        return save_figure(fig, path)


def fig4_confidence(runs: Runs, path: str | Path) -> Path:
    """Fig. 4: softmax confidence, Q-margin and action certainty, three panels."""
    groups = stats.group_runs(runs)
    panels = (("confidence", "p(chosen action), 0-1", (0.0, 1.15)),
              ("q_margin", "best − second-best Q (reward units)", None),
              ("certainty", "1 − H(softmax) / log 8, 0-1", (0.0, 1.15)))
    with rc_context(STYLE):
        fig, axes = new_figure(15.0, 4.8, ncols=3)
        placed = []
        for ax, (key, ylabel, ylim) in zip(axes, panels):
            row = metric_table.metric(key)  # its label and decimals
            # wider bars than Fig. 2's: a third of the width each, and two three-decimal labels side by side
            placed.append(_bars(ax, groups, key, fmt=f"{{:.{row.decimals}f}}", ylim=ylim, width=0.43))
            ax.set_title(row.label + ("" if stats.paper_ii("dql", "eps", key) is not None else " (no paper value)"))
            ax.set_ylabel(ylabel)
        _mode_legend(axes[1], [_paper_handle()] if any(p.marks for p in placed) else [], below=-0.2)
        fig.suptitle(f"Fig. 4  Decision confidence on the test episodes (mean ± 1 SD, {_n_text(groups)})")
        place_labels(fig, placed, PAPER_MARKER)
        return save_figure(fig, path)


def block_means(x: np.ndarray, size: int) -> np.ndarray:
    """Means of consecutive blocks of ``size`` values (the last block may be shorter)."""
    n = (x.size // size) * size
    head = x[:n].reshape(-1, size).mean(axis=1)
    return np.concatenate([head, [x[n:].mean()]]) if n < x.size else head


def epsilon_curves(runs: Runs) -> dict[tuple[str, str], dict[str, Any]]:
    """Per (method, mode): episode index, mean and SD of epsilon over runs, block-averaged."""
    groups = stats.group_runs(runs)
    out = {}
    for key, by_seed in groups.items():
        series = [np.asarray(stats.training_series(r, "epsilons"), dtype=float) for r in by_seed.values()]
        series = [s for s in series if s.size]
        if not series:
            continue
        length = min(s.size for s in series)
        mat = np.vstack([s[:length] for s in series])
        mean = mat.mean(axis=0)
        sd = mat.std(axis=0, ddof=1) if mat.shape[0] > 1 else np.zeros(length)
        block = max(1, int(np.ceil(length / MAX_POINTS)))
        x = block_means(np.arange(1, length + 1, dtype=float), block)
        out[key] = {"episode": x, "mean": block_means(mean, block), "sd": block_means(sd, block),
                    "runs": mat.shape[0], "block": block, "length": length}
    return out


EPS_FLOOR_EPISODE = 1000  # Fig. 5's lower row starts here: by then EPS has decayed to its floor


def fig5_epsilon(runs: Runs, path: str | Path) -> Path:
    """Fig. 5: epsilon over training episodes, mean line +- 1 SD band, one column per method.

    The upper row is the whole run on a log axis (the decay, as the paper draws it); there
    EPS and HAB coincide once EPS reaches its floor. The lower row zooms into the rest of
    training on a linear axis fitted to it, where HAB's resets lift its mean above EPS's floor.
    """
    groups = stats.group_runs(runs)
    curves = epsilon_curves(runs)
    methods = _methods(groups)
    blocks = sorted({c["block"] for c in curves.values()})
    runs_n: set[int] = set()
    tail_top = 0.0
    for curve in curves.values():
        late = curve["episode"] > EPS_FLOOR_EPISODE
        if late.any():
            tail_top = max(tail_top, float(np.max((curve["mean"] + curve["sd"])[late])))
    with rc_context(STYLE):
        fig = Figure(figsize=(5.0 * len(methods), 7.4), dpi=DPI, layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.subplots(2, len(methods), squeeze=False, sharey="row", height_ratios=[1.0, 0.9])
        for col, method in enumerate(methods):
            top, bottom = grid[0][col], grid[1][col]
            drawn = False
            for mode, style in (("eps", "--"), ("hab", "-")):
                c = curves.get((method, mode))
                if c is None:
                    continue
                lo = np.clip(c["mean"] - c["sd"], 0.005, None)
                hi = np.clip(c["mean"] + c["sd"], None, 1.0)
                for ax in (top, bottom):
                    ax.fill_between(c["episode"], lo, hi, color=shade(method, mode),
                                    alpha=0.35 if mode == "hab" else 0.25, linewidth=0)
                    ax.plot(c["episode"], c["mean"], style, color=color(method),
                            linewidth=1.6 if mode == "hab" else 1.3)
                drawn = True
                runs_n.add(c["runs"])
            top.set_yscale("log")
            top.set_ylim(0.005, 1.3)
            top.set_title(stats.METHOD_LONG_NAMES.get(method, method.upper()))
            top.set_xlabel("Training episode")
            length = max((c["length"] for (m, _), c in curves.items() if m == method), default=0)
            if length > EPS_FLOOR_EPISODE:
                bottom.set_xlim(EPS_FLOOR_EPISODE, length)
                bottom.xaxis.set_major_locator(MaxNLocator(6, steps=[1, 2, 5, 10]))  # ten labels from 1,000 to 10,000 ran together
                bottom.set_ylim(0.0, max(tail_top * 1.15, 0.03))
                # inside its own panel (a title there read as the upper row's axis label)
                bottom.text(0.98, 0.95, f"after episode {EPS_FLOOR_EPISODE:,}, linear scale", transform=bottom.transAxes,
                            ha="right", va="top", bbox={"facecolor": "white", "edgecolor": "#bbbbbb", "pad": 3})
            else:
                bottom.set_visible(False)
            bottom.set_xlabel("Training episode")
            for ax in (top, bottom):
                ax.grid(color="#e3e3e3", linewidth=0.7)
            if not drawn:
                top.text(0.5, 0.5, "no runs", transform=top.transAxes, ha="center", color="#555555")
        grid[0][0].set_ylabel("ε, exploration rate (log scale)")
        grid[1][0].set_ylabel(f"ε after episode {EPS_FLOOR_EPISODE:,}")
        note = f"; block means of {blocks[-1]} episodes" if blocks and blocks[-1] > 1 else ""
        if not runs_n:
            over = "no runs"
        elif len(runs_n) == 1:
            over = f"mean over {seeds_text(min(runs_n))}, band ± 1 SD"
        else:
            over = f"mean over {min(runs_n)}-{max(runs_n)} seeds, band ± 1 SD"
        fig.suptitle(f"Fig. 5  Epsilon during training ({over}{note})")
        handles = [Line2D([], [], color="#444444", linestyle="--", linewidth=1.3, label="EPS (epsilon decay)"),
                   Line2D([], [], color="#444444", linestyle="-", linewidth=1.6, label="HAB (habituation)"),
                   Patch(facecolor="#cccccc", label="± 1 SD over seeds")]
        fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False)
        return save_figure(fig, path)


def fig6_resets(runs: Runs, path: str | Path) -> Path:
    """Fig. 6: HAB runs' reset episodes per run, points per seed and the mean, log scale.

    A log axis cannot show 0: when any run has no reset, every value is plotted +1 and the
    axis label says so.
    """
    groups = stats.group_runs(runs)
    methods = _methods(groups)
    values = {m: [v for v in (stats.training_value(r, "reset_episodes") for r in groups.get((m, "hab"), {}).values())
                  if v is not None] for m in methods}
    shift = 1.0 if any(v <= 0 for vs in values.values() for v in vs) else 0.0
    with rc_context(STYLE):
        fig, (ax,) = new_figure(7.5, 5.0)
        ax.set_yscale("log")
        all_vals = [v + shift for vs in values.values() for v in vs] + [
            paper.TABLE_III_RESETS[m][0] for m in methods if m in paper.TABLE_III_RESETS]
        lo, hi = (min(all_vals), max(all_vals)) if all_vals else (1.0, 10.0)
        ax.set_ylim(max(0.5, lo / 3), hi * 4)
        rng = np.random.default_rng(0)  # fixed jitter
        for i, m in enumerate(methods):
            vs = np.asarray(values[m], dtype=float) + shift
            if vs.size:
                jitter = rng.uniform(-0.12, 0.12, size=vs.size)
                ax.scatter(i + jitter, vs, s=36, color=shade(m, "hab"), edgecolor=color(m), linewidth=1.1, zorder=3)
                mean = float(np.mean(values[m]))
                ax.hlines(mean + shift, i - 0.28, i + 0.28, color=color(m), linewidth=2.6, zorder=4)
            else:
                ax.text(i, np.sqrt(ax.get_ylim()[0] * ax.get_ylim()[1]), "no HAB runs", ha="center", color="#555555")
            if m in paper.TABLE_III_RESETS:
                ax.scatter([i - 0.36], [paper.TABLE_III_RESETS[m][0] + shift], marker="D", s=34, facecolor="white",
                           edgecolor="#444444", linewidth=1.1, zorder=4)
        ax.set_xticks(range(len(methods)))
        # the numbers go under the axis, where no point or marker can sit on them
        ax.set_xticklabels([stats.METHOD_LONG_NAMES.get(m, m.upper()).replace(" ", "\n", 1) + "\n"
                            + (f"mean {np.mean(values[m]):,.1f}" if values[m] else "no HAB runs")
                            + (f"\npaper {paper.TABLE_III_RESETS[m][0]:,.1f}" if m in paper.TABLE_III_RESETS else "")
                            for m in methods])
        ax.set_xlim(-0.6, len(methods) - 0.4)
        ylabel = "Reset episodes per run" + (" + 1" if shift else "") + " (log scale)"
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", which="major", color="#dddddd", linewidth=0.8)
        ax.set_axisbelow(True)
        handles = [Line2D([], [], marker="o", linestyle="none", markerfacecolor="#e6e6e6", markeredgecolor="#444444",
                          label="one seed (HAB run)"),
                   Line2D([], [], color="#444444", linewidth=2.6, label="mean over seeds"),
                   Line2D([], [], marker="D", linestyle="none", markerfacecolor="white", markeredgecolor="#444444",
                          label="paper's mean (Table III)")]
        ax.legend(handles=handles, loc="upper left", frameon=False)
        n = sorted({len(v) for v in values.values() if v})
        ax.set_title("Fig. 6  Training episodes with a habituation reset, per run"
                     + (f" ({seeds_text(n[0])})" if len(n) == 1 else ""))
        return save_figure(fig, path)


def transfer_ranking(runs: Runs) -> list[dict[str, Any]]:
    """Configurations ranked by mean transfer score, best first, with 95 % CIs."""
    groups = stats.group_runs(runs)
    rows = []
    for (method, mode), by_seed in groups.items():
        xs = list(stats.series(by_seed, "transfer_score").values())
        if not xs:
            continue
        lo, hi = stats.ci95(xs)
        rows.append({"method": method, "mode": mode, "label": stats.label(method, mode), "n": len(xs),
                     "mean": float(np.mean(xs)), "lo": lo, "hi": hi,
                     "paper": stats.paper_ii(method, mode, "transfer_score")})
    return sorted(rows, key=lambda r: -r["mean"])


def fig7_transfer(runs: Runs, path: str | Path) -> Path:
    """Fig. 7: transfer-score ranking, best first, with t-based 95 % CIs (horizontal)."""
    ranking = transfer_ranking(runs)
    with rc_context(STYLE):
        height = 1.2 + 0.62 * max(len(ranking), 2)
        fig, (ax,) = new_figure(8.5, height)
        if not ranking:
            ax.text(0.5, 0.5, "no runs with a transfer score", transform=ax.transAxes, ha="center")
            ax.set_yticks([])
        for y, row in enumerate(ranking):
            m, mode = row["method"], row["mode"]
            if row["lo"] is not None:
                ax.hlines(y, row["lo"], row["hi"], color=color(m), linewidth=2.2, zorder=2)
                ax.vlines([row["lo"], row["hi"]], y - 0.15, y + 0.15, color=color(m), linewidth=1.6, zorder=2)
            ax.scatter([row["mean"]], [y], marker="o" if mode == "eps" else "D", s=70, facecolor=shade(m, mode),
                       edgecolor=color(m), linewidth=1.5, zorder=3)
            if row["paper"] is not None:
                ax.scatter([row["paper"]], [y], marker="x", s=40, color="#444444", linewidth=1.3, zorder=4)
        ax.set_yticks(range(len(ranking)))
        ax.set_yticklabels([
            f"{r['label']}  {r['mean']:.3f}" + (f" [{r['lo']:.3f}, {r['hi']:.3f}]" if r["lo"] is not None else " (n = 1)")
            for r in ranking])
        ax.invert_yaxis()  # best on top
        if ranking:
            xs = [v for r in ranking for v in (r["lo"], r["hi"], r["mean"], r["paper"]) if v is not None]
            pad = 0.06 * (max(xs) - min(xs) or 0.1)
            ax.set_xlim(min(xs) - pad, max(xs) + pad)
            ax.set_ylim(len(ranking) - 0.5, -0.5)
        ax.set_xlabel("Transfer score (0.4 success + 0.3 efficiency + 0.2 confidence + 0.1 normalised reward)")
        ax.grid(axis="x", color="#dddddd", linewidth=0.8)
        ax.set_axisbelow(True)
        handles = [Line2D([], [], marker="o", linestyle="none", markerfacecolor="#9a9a9a", markeredgecolor="#444444", label="EPS mean"),
                   Line2D([], [], marker="D", linestyle="none", markerfacecolor="#e6e6e6", markeredgecolor="#444444", label="HAB mean"),
                   Line2D([], [], color="#444444", linewidth=2.2, label="95 % CI (t)"),
                   Line2D([], [], marker="x", linestyle="none", color="#444444", label="paper's mean")]
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.62 / (0.77 * height)),
                  ncol=4, frameon=False)
        ax.set_title("Fig. 7  Transfer-score ranking (mean, 95 % CI over seeds)")
        return save_figure(fig, path)


LEARNING_WINDOW = 100  # episodes in the trailing mean of a learning curve (the training bar's "recent")
LEARNING_PANELS = (
    ("first_correct", "First decision is the goal (share of the last 100 episodes)", "share", (0.0, 1.05)),
    ("steps", "Steps per episode (mean of the last 100, log scale)", "steps", None),
    ("epsilons", "Exploration rate ε at the episode's start (log scale)", "ε", (0.005, 1.3)),
)


def _trailing_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each index (fewer at the start)."""
    c = np.concatenate([[0.0], np.cumsum(x, dtype=float)])
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def run_series(run: RunRecord) -> dict[str, np.ndarray]:
    """A run's per-episode series for learning curves: first decision correct (success in one
    step), steps, epsilon; from a run record (a study's or rlbam train's: docs/design.md#run-records)."""
    success = np.asarray(stats.training_series(run, "success"), dtype=bool)
    steps = np.asarray(stats.training_series(run, "steps"), dtype=float)
    n = min(success.size, steps.size)
    out = {"first_correct": (success[:n] & (steps[:n] == 1)).astype(float), "steps": steps[:n],
           "epsilons": np.asarray(stats.training_series(run, "epsilons"), dtype=float)}
    return {k: v for k, v in out.items() if v.size}


def learning_curve_data(runs: Runs, window: int = LEARNING_WINDOW) -> dict[tuple[str, str], dict[str, Any]]:
    """Per (method, mode) and series: episode, mean and SD over seeds of the trailing mean."""
    groups: dict[tuple[Any, Any], list[dict[str, np.ndarray]]] = {}  # (method, mode), as the record names them
    for run in runs:
        groups.setdefault((run.method, run.mode), []).append(run_series(run))
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for key, series in groups.items():
        curves: dict[str, Any] = {"runs": len(series)}
        for name, *_ in LEARNING_PANELS:
            rows = [s[name] for s in series if name in s]
            if not rows:
                continue
            length = min(r.size for r in rows)
            mat = np.vstack([r[:length] if name == "epsilons" else _trailing_mean(r[:length], window) for r in rows])
            block = max(1, int(np.ceil(length / MAX_POINTS)))
            sd = mat.std(axis=0, ddof=1) if mat.shape[0] > 1 else np.zeros(length)
            curves[name] = {"episode": block_means(np.arange(1, length + 1, dtype=float), block),
                            "mean": block_means(mat.mean(axis=0), block), "sd": block_means(sd, block),
                            "n": mat.shape[0]}
        out[key] = curves
    return out


def learning_curves(runs: Runs, path: str | Path, title: str | None = None) -> Path:
    """Learning curves per method x mode: one row per method, one column per series (first
    decision correct, steps, epsilon), EPS dashed and HAB solid, mean +- 1 SD over seeds."""
    data = learning_curve_data(list(runs))
    methods = [m for m in (*stats.METHODS, *sorted({m for m, _ in data if m not in stats.METHODS})) if any(k[0] == m for k in data)]
    rows = max(1, len(methods))
    with rc_context(STYLE):
        fig = Figure(figsize=(14.0, 2.9 * rows + 1.0), dpi=DPI, layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.subplots(rows, len(LEARNING_PANELS), squeeze=False, sharex=True)
        if not methods:
            grid[0][0].text(0.5, 0.5, "no runs with per-episode series", transform=grid[0][0].transAxes, ha="center")
        seeds: set[int] = set()
        for r, method in enumerate(methods):
            for c, (name, panel_title, ylabel, ylim) in enumerate(LEARNING_PANELS):
                ax = grid[r][c]
                for mode, style in (("eps", "--"), ("hab", "-")):
                    curve = data.get((method, mode), {}).get(name)
                    if curve is None:
                        continue
                    lo, hi = curve["mean"] - curve["sd"], curve["mean"] + curve["sd"]
                    if name != "first_correct":
                        lo = np.clip(lo, 0.005 if name == "epsilons" else 1.0, None)
                    ax.fill_between(curve["episode"], lo, hi, color=shade(method, mode), alpha=0.3, linewidth=0)
                    ax.plot(curve["episode"], curve["mean"], style, color=color(method), linewidth=1.4)
                    seeds.add(curve["n"])
                if name != "first_correct":
                    ax.set_yscale("log")
                if name == "steps":  # plain numbers on the log axis (1, 2, 5, 10), not 10^0 (nor one lone "10")
                    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
                    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
                    ax.yaxis.set_minor_formatter(NullFormatter())
                if ylim is not None:
                    ax.set_ylim(*ylim)
                if name == "first_correct":
                    ax.yaxis.set_major_formatter(PercentFormatter(1.0, decimals=0))
                ax.grid(color="#e3e3e3", linewidth=0.7)
                if r == 0:
                    ax.set_title(panel_title, fontsize=11)
                if c == 0:
                    ax.set_ylabel(f"{stats.METHOD_NAMES.get(method, method.upper())}\n{ylabel}")
                else:
                    ax.set_ylabel(ylabel)
                if r == rows - 1:
                    ax.set_xlabel("Training episode")
        over = (f"mean over {seeds_text(min(seeds))}, band ± 1 SD" if len(seeds) == 1 and min(seeds) > 1
                else "one run" if seeds == {1} else f"mean over {min(seeds)}-{max(seeds)} seeds, band ± 1 SD" if seeds else "no runs")
        fig.suptitle(title or f"Learning curves (trailing mean of {LEARNING_WINDOW} episodes; {over})")
        handles = [Line2D([], [], color="#444444", linestyle="--", linewidth=1.3, label="EPS (epsilon decay)"),
                   Line2D([], [], color="#444444", linestyle="-", linewidth=1.4, label="HAB (habituation)"),
                   Patch(facecolor="#cccccc", label="± 1 SD over seeds")]
        fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False)
        return save_figure(fig, path)


FIGURES: dict[str, Callable[..., Path]] = {
    "fig2_success": fig2_success,
    "fig3_steps": fig3_steps,
    "fig4_confidence": fig4_confidence,
    "fig5_epsilon": fig5_epsilon,
    "fig6_resets": fig6_resets,
    "fig7_transfer": fig7_transfer,
    "learning_curves": learning_curves,
}


#: The slowest figures first, so that in parallel (rlbam.study.parallel) they start first.
SLOWEST_FIRST = ("learning_curves", "fig5_epsilon", "fig4_confidence", "fig6_resets", "fig2_success", "fig3_steps",
                 "fig7_transfer")


def draw(name: str, runs: Runs, out_dir: str | Path, baselines: Mapping[str, Any] | None = None) -> Path:
    """Draw figure ``name`` of :data:`FIGURES` into ``out_dir`` as ``<name>.png``."""
    target = Path(out_dir) / f"{name}.png"
    fn = FIGURES[name]
    return fn(runs, target, baselines) if name == "fig2_success" else fn(runs, target)


def submit_all(jobs: Any, runs: Runs, out_dir: str | Path,
               baselines: Mapping[str, Any] | None = None) -> dict[str, Future[Path]]:
    """Every figure as a job of ``jobs`` (a :class:`rlbam.study.parallel.ReportJobs`); {name:
    future of its path}, in :data:`FIGURES` order."""
    runs = list(runs)
    order = [n for n in SLOWEST_FIRST if n in FIGURES] + [n for n in FIGURES if n not in SLOWEST_FIRST]
    futures = {name: jobs.submit("figures", draw, name, runs, out_dir, baselines) for name in order}
    return {name: futures[name] for name in FIGURES}


def make_all(runs: Runs, out_dir: str | Path, baselines: Mapping[str, Any] | None = None) -> dict[str, Path]:
    """Draw every figure into ``out_dir`` as ``<name>.png``; {name: path}."""
    runs = list(runs)
    return {name: draw(name, runs, out_dir, baselines) for name in FIGURES}
