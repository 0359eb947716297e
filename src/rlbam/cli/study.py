"""Commands of the ablation study: run it (resumably) and rebuild its report."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from rlbam.cli.common import (
    _fail,
    app,
    console,
    out_error,
)


def _warn(message: str) -> None:
    console.print(f"[yellow]warning:[/yellow] {escape(message)}", highlight=False)


def _parse_list(text: str | None) -> tuple[str, ...] | None:
    """``dql,vql`` -> ('dql', 'vql'); None stays None (not given)."""
    if text is None:
        return None
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _parse_seeds(text: str | None) -> tuple[int, ...] | None:
    """``0-8``, ``0,1,5`` or ``3`` (ranges and single seeds, comma-separated)."""
    if text is None:
        return None
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                seeds.extend(range(lo, hi + 1))
            elif part:
                seeds.append(int(part))
    except ValueError:
        _fail(f"--seeds: expected e.g. 0-8 or 0,1,2 (got {text!r})")
    return tuple(seeds)


def _parse_ints(text: str | None, option: str) -> tuple[int, ...] | None:
    """``10,30,50`` -> (10, 30, 50); None stays None (not given)."""
    if text is None:
        return None
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        _fail(f"{option}: expected comma-separated integers, e.g. 10,30,50 (got {text!r})")


def _write_study_report(study_dir: Path) -> tuple[Path, Path]:
    from rlbam import jsonio
    from rlbam.study.report import write_report
    from rlbam.study.runner import BASELINES_FILE, load_study

    config, _, runs = load_study(study_dir, warn=_warn)
    baselines_path = study_dir / BASELINES_FILE
    base = None
    if baselines_path.exists():
        try:
            data = jsonio.load(baselines_path)
            base = data["policies"] if isinstance(data, dict) and isinstance(data.get("policies"), dict) else None
        except (OSError, ValueError) as exc:
            _warn(f"{baselines_path}: {exc}; the report goes without the baselines")
        else:
            if base is None:
                _warn(f"{baselines_path}: no policies object; the report goes without the baselines")
    return write_report(study_dir, runs, base, config.to_dict())


@app.command("study")
def study_command(
    scale: str = typer.Option("paper", "--scale", help="paper: 3 methods x 2 modes x 9 seeds, 10,000 episodes, 51 x 20 test episodes (the paper's study); quick: every cell, 3 seeds, fewer episodes (about a minute)."),
    config_file: Path | None = typer.Option(None, "--config", metavar="STUDY.toml", help="A TOML file with any study, env, exploration or learner setting (see rlbam.study.grid); flags win over it."),
    protocol: str | None = typer.Option(None, "--protocol", help="Comma-separated study protocols, each the whole grid: held-out (the default: training on simulator scenes only, never on a test state) and/or seen (half the training episodes are the test states, for comparison). With both, the report adds a protocol sensitivity section (docs/design.md#study-protocols)."),
    methods: str | None = typer.Option(None, "--methods", help="Comma-separated subset of dql,vql,mol."),
    modes: str | None = typer.Option(None, "--modes", help="Comma-separated subset of eps,hab,ahab (default eps,hab: the paper's 54 runs). ahab is adaptive habituation, tau following each run's successful episode lengths (3 x 3 x 9 = 81 runs; docs/design.md#adaptive-habituation)."),
    tau: str | None = typer.Option(None, "--tau", help="A tau sweep beside the grid: comma-separated fixed habituation thresholds, e.g. 10,30,50 (the paper's suggestion for MOL), each trained as HAB for every seed of --sweep-methods; tau 10 is the grid's own HAB run. The report compares them with AHAB."),
    sweep_methods: str | None = typer.Option(None, "--sweep-methods", help="Methods of the tau sweep (default: mol)."),
    seeds: str | None = typer.Option(None, "--seeds", help="Seeds as a range or list: 0-8, 0,1,2."),
    episodes: int | None = typer.Option(None, "--episodes", help="Training episodes per run (paper: 10,000)."),
    out: Path | None = typer.Option(None, "--out", help="Study directory (default: studies/SCALE). Re-running the same command there resumes: finished runs are kept, only the others run."),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default: every core), one thread each."),
    backend: str = typer.Option("local", "--backend", help="local (worker processes on this machine) or ray (a Ray cluster; pip install -e '.[ray]')."),
    address: str | None = typer.Option(None, "--address", help="--backend ray: the address of an existing cluster (default: start a local one)."),
    report: bool = typer.Option(True, "--report/--no-report", help="Write report.md and report.html when the runs are done."),
) -> None:
    """Run the 54-run ablation (methods x modes x seeds, per protocol; 81 with --modes eps,hab,ahab; plus any --tau sweep), its baselines, statistics, figures and report; resumable.

    Each run trains on its own simulator scene pool (seeded by its seed) and is scored on the 51
    test states drawn from the simulator, on the hand-built stress set and on fresh scenes.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from rlbam.atomic_io import write_json
    from rlbam.evaluation import baselines as run_baselines
    from rlbam.study.grid import build_config
    from rlbam.study.runner import BASELINES_FILE, run_study

    try:
        config = build_config(scale, config_file, protocol=_parse_list(protocol), methods=_parse_list(methods),
                              modes=_parse_list(modes), seeds=_parse_seeds(seeds), episodes=episodes,
                              tau_sweep=_parse_ints(tau, "--tau"), sweep_methods=_parse_list(sweep_methods))
    except (ValueError, OSError) as exc:
        _fail(str(exc))
    study_dir = out or Path("studies") / scale
    n = len(config.specs())
    protocols = f" x protocol {', '.join(config.protocol)}"
    sweep = (f" + tau sweep {', '.join(map(str, config.sweep_taus()))} for {', '.join(config.sweep_methods)}"
             if config.sweep_taus() else "")
    console.print(f"study: {n} runs ({', '.join(config.methods)} x {', '.join(config.modes)} x {len(config.seeds)} seeds"
                  f"{protocols}{sweep}), {config.episodes:,} episodes each, into {study_dir}")
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("ETA"), TimeRemainingColumn())
    with Progress(*columns, console=console) as bar:
        task = bar.add_task("runs", total=n)

        def show(p) -> None:
            bar.update(task, completed=p.done,
                       description=f"runs: {p.done} done ({p.skipped} from before), {p.running} running, {p.left} left")

        try:
            run_study(config, study_dir, workers=workers, backend=backend, address=address, progress=show, warn=_warn)
        except (ValueError, RuntimeError) as exc:
            _fail(str(exc))
        except OSError as exc:
            _fail(out_error("--out", study_dir, exc))
        except KeyboardInterrupt as exc:
            bar.stop()
            console.print(f"study: stopped ({exc or 'interrupted'}); the finished runs are kept, the same command resumes")
            raise typer.Exit(code=130) from None
    try:
        with console.status("baselines"):
            base = run_baselines(iterations=config.iterations, seed=0, heldout=config.heldout)
            write_json(study_dir / BASELINES_FILE, base, nonfinite="null")
        if report:
            with console.status("statistics, figures, report"):
                md, html = _write_study_report(study_dir)
    except OSError as exc:
        _fail(out_error("--out", study_dir, exc))
    if report:
        console.print(f"report: {html} (and {md.name})")


@app.command("report")
def report_command(
    study_dir: Path = typer.Argument(..., metavar="STUDY_DIR", help="A study directory written by rlbam study."),
) -> None:
    """Rebuild a study's statistics, figures, report.md and report.html from its stored results alone."""
    try:
        md, html = _write_study_report(study_dir)
    except (FileNotFoundError, ValueError) as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(out_error("STUDY_DIR", study_dir, exc))
    console.print(f"report: {html} (and {md.name})")


