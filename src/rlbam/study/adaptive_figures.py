"""The adaptive-habituation figures (docs/design.md#adaptive-habituation), in the style of
:mod:`rlbam.study.figures`: AHAB's tau during training, and every habituation configuration's
reset episodes per run (HAB at each tau, AHAB)."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context

from rlbam.files.run_record import RunRecord
from rlbam.reporting.figure_style import STYLE
from rlbam.study import adaptive, stats
from rlbam.study.figures import MAX_POINTS, block_means, color, new_figure, save_figure, seeds_text, shade

Runs = Sequence[RunRecord]


def tau_curves(runs: Runs) -> dict[str, dict[str, Any]]:
    """Per method with AHAB runs: episode index, mean and SD of tau over seeds, block-averaged."""
    groups = stats.group_runs(adaptive.split_sweep(runs)[0])
    out = {}
    for (method, mode), by_seed in groups.items():
        if mode != "ahab":
            continue
        series = [np.asarray(stats.training_series(r, "thresholds"), dtype=float) for r in by_seed.values()]
        series = [s for s in series if s.size]
        if not series:
            continue
        length = min(s.size for s in series)
        mat = np.vstack([s[:length] for s in series])
        sd = mat.std(axis=0, ddof=1) if mat.shape[0] > 1 else np.zeros(length)
        block = max(1, int(np.ceil(length / MAX_POINTS)))
        out[method] = {"episode": block_means(np.arange(1, length + 1, dtype=float), block),
                       "mean": block_means(mat.mean(axis=0), block), "sd": block_means(sd, block),
                       "runs": mat.shape[0], "block": block}
    return out


def fig_adaptive_tau(runs: Runs, path: str | Path) -> Path:
    """AHAB's threshold over training, one line per method, mean +- 1 SD over seeds."""
    curves = tau_curves(runs)
    with rc_context(STYLE):
        fig, (ax,) = new_figure(7.5, 4.6)
        for method, c in curves.items():
            ax.fill_between(c["episode"], c["mean"] - c["sd"], c["mean"] + c["sd"], color=shade(method, "hab"),
                            alpha=0.35, linewidth=0)
            ax.plot(c["episode"], c["mean"], color=color(method), linewidth=1.6,
                    label=f"{stats.label(method, 'ahab')} ({seeds_text(c['runs'])})")
        if not curves:
            ax.text(0.5, 0.5, "no AHAB runs", transform=ax.transAxes, ha="center", color="#555555")
        else:
            ax.legend(loc="upper right", frameon=False)
        ax.set_xlabel("Training episode")
        ax.set_ylabel("Habituation threshold tau (steps)")
        ax.grid(color="#e3e3e3", linewidth=0.7)
        ax.set_title("AHAB's tau during training (mean ± 1 SD over seeds)")
        return save_figure(fig, path)


def fig_adaptive_resets(runs: Runs, path: str | Path) -> Path:
    """Reset episodes per run of every habituation configuration (log scale; +1 if any run has 0)."""
    configs = adaptive.configurations(*adaptive.split_sweep(runs))
    names = [n for n, c in configs.items() if c["mode"] != "eps"]
    values = {n: [v for v in (stats.training_value(r, "reset_episodes") for r in configs[n]["runs"].values())
                  if v is not None] for n in names}
    shift = 1.0 if any(v <= 0 for vs in values.values() for v in vs) else 0.0
    with rc_context(STYLE):
        fig, (ax,) = new_figure(max(6.0, 1.3 * len(names) + 2), 4.8)
        ax.set_yscale("log")
        rng = np.random.default_rng(0)  # fixed jitter
        for i, n in enumerate(names):
            vs = np.asarray(values[n], dtype=float) + shift
            method = configs[n]["method"]
            if vs.size:
                ax.scatter(i + rng.uniform(-0.12, 0.12, size=vs.size), vs, s=32, color=shade(method, "hab"),
                           edgecolor=color(method), linewidth=1.0, zorder=3)
                mean = float(np.mean(values[n]))
                ax.hlines(mean + shift, i - 0.28, i + 0.28, color=color(method), linewidth=2.4, zorder=4)
                ax.text(i + 0.3, mean + shift, f"{mean:,.0f}", va="center", fontsize=11)
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels([n.replace(" (", "\n(") for n in names], fontsize=11)
        ax.set_xlim(-0.6, len(names) - 0.2)
        ax.set_ylabel("Reset episodes per run" + (" + 1" if shift else "") + " (log scale)")
        ax.grid(axis="y", color="#dddddd", linewidth=0.8)
        ax.set_axisbelow(True)
        ax.set_title("Training episodes with a habituation reset, per run")
        return save_figure(fig, path)


FIGURES = {"fig_adaptive_tau": fig_adaptive_tau, "fig_adaptive_resets": fig_adaptive_resets}


def draw(name: str, runs: Runs, out_dir: str | Path) -> Path:
    """Draw figure ``name`` of :data:`FIGURES` into ``out_dir`` as ``<name>.png``."""
    return FIGURES[name](runs, Path(out_dir) / f"{name}.png")


def submit_all(jobs: Any, runs: Runs, out_dir: str | Path) -> dict[str, Future[Path]]:
    """Both figures as jobs of ``jobs`` (a :class:`rlbam.study.parallel.ReportJobs`); {name: future of its path}."""
    runs = list(runs)
    return {name: jobs.submit("figures", draw, name, runs, out_dir) for name in FIGURES}


def make_all(runs: Runs, out_dir: str | Path) -> dict[str, Path]:
    """Draw both figures into ``out_dir`` as ``<name>.png``; {name: path}."""
    runs = list(runs)
    return {name: draw(name, runs, out_dir) for name in FIGURES}
