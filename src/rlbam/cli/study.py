"""Commands of the ablation study: run it (resumably) and rebuild its report."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.markup import escape

from rlbam.cli.common import (
    bar_column,
    PROFILE_HELP,
    SPLIT_SEED_OPTION,
    TEST_FRACTION_OPTION,
    exit_error,
    option_message,
    profile_option,
    require_kind,
    scenes_option,
    app,
    console,
    out_error,
)

if TYPE_CHECKING:
    from rlbam.files.run_record import RunRecord


def print_warning(message: str) -> None:
    console.print(f"[yellow]warning:[/yellow] {escape(message)}", highlight=False)


def parse_list(text: str | None) -> tuple[str, ...] | None:
    """``dql,vql`` -> ('dql', 'vql'); None stays None (not given)."""
    if text is None:
        return None
    return tuple(v.strip() for v in text.split(",") if v.strip())


def parse_seeds(text: str | None) -> tuple[int, ...] | None:
    """``0-8``, ``0,1,5`` or ``3`` (ranges and single seeds, comma-separated; ASCII digits only).
    Each bound is checked, and the count, before a range is expanded."""
    import re

    from rlbam.world.data.draw import RUN_SEED_LIMIT
    from rlbam.study.settings_check import MAX_SEEDS

    if text is None:
        return None
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        match = re.fullmatch(r"(0|[1-9][0-9]*)(?:-(0|[1-9][0-9]*))?", part)
        if not match:
            if part:
                exit_error(f"--seeds: expected e.g. 0-8 or 0,1,2 (got {text!r}; {part!r} is not a seed or a range of them)")
            continue
        lo = int(match.group(1))
        hi = lo if match.group(2) is None else int(match.group(2))
        for bound in (lo, hi):
            if bound >= RUN_SEED_LIMIT:
                exit_error(f"--seeds: a seed must be an integer 0..{RUN_SEED_LIMIT - 1:,} (got {bound} in {text!r})")
        if hi < lo:
            exit_error(f"--seeds: the range {part!r} runs backwards; write it low-high")
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            exit_error(f"--seeds: at most {MAX_SEEDS} seeds in a study (got {text!r})")
        seeds.extend(range(lo, hi + 1))
    return tuple(seeds)


def _parse_ints(text: str | None, option: str) -> tuple[int, ...] | None:
    """``10,30,50`` -> (10, 30, 50); None stays None (not given)."""
    if text is None:
        return None
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        exit_error(f"{option}: expected comma-separated integers, e.g. 10,30,50 (got {text!r})")


def _write_study_report(study_dir: Path, runs: Sequence[RunRecord] | None = None) -> tuple[Path, Path]:
    """The report of a study directory, from its stored results (``runs``: those ``run_study``
    just returned, the same records, not read a second time)."""
    from rlbam.files import jsonio
    from rlbam.study.report import write_report
    from rlbam.study.runner import BASELINES_FILE, load_study, load_study_config

    if runs is None:
        config, _, runs = load_study(study_dir, warn=print_warning)
    else:
        config = load_study_config(study_dir)
    baselines_path = study_dir / BASELINES_FILE
    base = None
    if baselines_path.exists():
        try:
            data = jsonio.load(baselines_path)
            base = data["policies"] if isinstance(data, dict) and isinstance(data.get("policies"), dict) else None
        except (OSError, ValueError) as exc:
            print_warning(f"{baselines_path}: {exc}; the report goes without the baselines")
        else:
            if base is None:
                print_warning(f"{baselines_path}: no policies object; the report goes without the baselines")
    return write_report(study_dir, runs, base, config.to_dict())


def _own_scenes_and_profile(config, scenes: str | None, test_fraction: float, split_seed: int,
                            profile: str | None) -> None:
    """A scene file (flag or the TOML's ``scenes``) and a profile (flag, or ``[env] profile`` as a
    file name or a table) into the config's env settings, as the runs record them."""
    from rlbam.world.profile_file import env_settings

    source = scenes if scenes is not None else config.scenes
    if source is not None and (source != "file" or "scene_file" not in config.env):
        name, env = scenes_option(source, test_fraction, split_seed)
        config.scenes = name
        config.env = {k: v for k, v in config.env.items() if k != "scene_file"} | env
    given = profile if profile is not None else config.env.get("profile")
    if given is not None:
        prof = profile_option(given) if isinstance(given, str) else _profile_option_data(given)
        config.env = {k: v for k, v in config.env.items() if k != "profile"} | env_settings(prof)


def _profile_option_data(data):
    from rlbam.world.saliency import get_profile

    try:
        return get_profile(data)
    except ValueError as exc:
        exit_error(f"--config [env] profile: {exc}")


@app.command("study")
def study_command(
    scale: str = typer.Option("paper", "--scale", help="paper: 3 methods x 2 modes x 9 seeds, 10,000 episodes, 51 x 20 test episodes (the paper's study); quick: every cell, 3 seeds, fewer episodes (about 10 s on 2 cores)."),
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
    scenes: str | None = typer.Option(None, "--scenes", metavar="FILE.jsonl", help="Train every run on a FILE.jsonl of your own scenes (its train part trained on, its held-out test part scored; the file's content hash is part of every run's config). Default: each protocol's scenes."),
    test_fraction: float = TEST_FRACTION_OPTION,
    split_seed: int = SPLIT_SEED_OPTION,
    profile: str | None = typer.Option(None, "--profile", metavar="paper|FILE.toml", help=PROFILE_HELP + " Part of every run's config (and hash); the baselines are scored with it too."),
) -> None:
    """Run the 54-run ablation (methods x modes x seeds, per protocol; 81 with --modes eps,hab,ahab; plus any --tau sweep), its baselines, statistics, figures and report; resumable.

    Each run trains on its own simulator scene pool (seeded by its seed) and is scored on the 51
    test states drawn from the simulator, on the hand-built stress set and on fresh scenes.
    With --scenes FILE.jsonl every run trains on the file's train part and is scored on its
    held-out test part instead; --profile scores every scene with your own tables.
    """
    from rich.progress import MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from rlbam.study.grid import build_config
    from rlbam.study.parallel import exit_without_collecting, import_in_background, warm_kernels_in_background
    from rlbam.study.runner import run_study

    exit_without_collecting()

    try:
        config = build_config(scale, config_file, protocol=parse_list(protocol), methods=parse_list(methods),
                              modes=parse_list(modes), seeds=parse_seeds(seeds), episodes=episodes,
                              tau_sweep=_parse_ints(tau, "--tau"), sweep_methods=parse_list(sweep_methods))
    except (ValueError, OSError) as exc:
        # name where the setting came from: the flag when it was given, else the --config file
        flags = {"scale": ("--scale", scale), "protocol": ("--protocol", protocol), "methods": ("--methods", methods),
                 "modes": ("--modes", modes), "seeds": ("--seeds", seeds), "episodes": ("--episodes", episodes),
                 "tau_sweep": ("--tau", tau), "sweep_methods": ("--sweep-methods", sweep_methods)}
        field = str(exc).partition(":")[0]
        if field in flags and flags[field][1] is not None:
            exit_error(option_message(str(exc), {field: flags[field][0]}))
        from_file = isinstance(exc, ValueError) and config_file is not None and not str(exc).startswith("-")
        exit_error(f"--config {config_file}: {exc}" if from_file else str(exc))  # a flag's own parse error names it
    _own_scenes_and_profile(config, scenes, test_fraction, split_seed, profile)
    study_dir = out or Path("studies") / scale
    n = len(config.specs())
    protocols = f" x protocol {', '.join(config.protocol)}"
    sweep = (f" + tau sweep {', '.join(map(str, config.sweep_taus()))} for {', '.join(config.sweep_methods)}"
             if config.sweep_taus() else "")
    console.print(f"study: {n} runs ({', '.join(config.methods)} x {', '.join(config.modes)} x {len(config.seeds)} seeds"
                  f"{protocols}{sweep}), {config.episodes:,} episodes each, into {study_dir}")
    columns = (TextColumn("{task.description}"), bar_column(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("ETA"), TimeRemainingColumn())
    # numba's kernels compiled once, beside the workers' first jobs, on a study's first run after an install
    if backend == "local":
        warm_kernels_in_background()
    # the report's modules (matplotlib, scipy, statsmodels: about a second) load while the runs run
    loading = import_in_background("rlbam.study.report") if report else None
    with Progress(*columns, console=console) as bar:
        task = bar.add_task("runs", total=n)

        def show(p) -> None:
            bar.update(task, completed=p.done,
                       description=f"runs: {p.done} done ({p.skipped} from before), {p.running} running, {p.left} left")

        try:
            # the baselines (baselines.json) are scored in a worker beside the runs
            runs = run_study(config, study_dir, workers=workers, backend=backend, address=address, progress=show,
                             warn=print_warning, baselines=True)
        except (ValueError, RuntimeError) as exc:
            exit_error(str(exc))
        except OSError as exc:
            exit_error(out_error("--out", study_dir, exc))
        except KeyboardInterrupt as exc:
            bar.stop()
            console.print(f"study: stopped ({exc or 'interrupted'}); the finished runs are kept, the same command resumes")
            raise typer.Exit(code=130) from None
    try:
        if report:
            with console.status("statistics, figures, report"):
                if loading is not None:
                    loading.join()  # the report's workers are forked: no thread but the spinner's then
                md, html = _write_study_report(study_dir, runs)
    except OSError as exc:
        exit_error(out_error("--out", study_dir, exc))
    if report:
        console.print(f"report: {html} (and {md.name})")


@app.command("report")
def report_command(
    study_dir: Path = typer.Argument(..., metavar="STUDY_DIR", help="A study directory written by rlbam study."),
) -> None:
    """Rebuild a study's statistics, figures, report.md and report.html from its stored results alone."""
    from rlbam.study.parallel import exit_without_collecting

    exit_without_collecting()
    try:
        md, html = _write_study_report(study_dir)
    except (FileNotFoundError, ValueError) as exc:
        exit_error(str(exc))
    except OSError as exc:
        exit_error(out_error("STUDY_DIR", study_dir, exc))
    console.print(f"report: {html} (and {md.name})")




@app.command("compare")
def compare_command(
    first: Path = typer.Argument(..., metavar="STUDY_A", help="A study directory (or rlbam train --out run store)."),
    second: Path = typer.Argument(..., metavar="STUDY_B", help="Another one, e.g. the same study resumed or run with other workers."),
    limit: int = typer.Option(10, "--limit", min=1, help="Differences to list per run."),
) -> None:
    """Check that two studies gave identical numbers: every run file of the same name (method, mode, seed, protocol, config hash) compared field by field, apart from timing and provenance. Exit 0 if identical, 1 if not."""
    from rlbam.study.compare import compare_studies

    try:
        result = compare_studies(first, second, limit=limit)
    except (FileNotFoundError, ValueError) as exc:
        exit_error(str(exc))
    for name in result.only_a:
        console.print(f"only in {escape(str(first))}: {escape(name)}")
    for name in result.only_b:
        console.print(f"only in {escape(str(second))}: {escape(name)}")
    for name, found in result.differences.items():
        console.print(f"{escape(name)}: differs")
        for line in found:
            console.print(f"  {escape(line)}")
    same = len(result.common) - len(result.differences)
    console.print(f"{same} of {len(result.common)} common runs identical (timing and provenance aside); "
                  f"{len(result.only_a)} only in the first, {len(result.only_b)} only in the second")
    raise typer.Exit(0 if result.identical else 1)


@app.command("plot")
def plot_command(
    target: Path = typer.Argument(..., metavar="RUN_OR_STUDY", help="A training run directory (rlbam train --out), a study directory, or a run record (runs/*.json of either)."),
    out: Path | None = typer.Option(None, "--out", help="PNG to write (default: RUN/learning_curves.png, or STUDY/figures/learning_curves.png)."),
) -> None:
    """Draw learning curves: first decision correct, steps per episode and epsilon over training (trailing mean of 100 episodes; a study's: mean ± 1 SD over seeds per method x mode)."""
    from rlbam.study.figures import learning_curves

    kind = require_kind(target, "run-or-study", ("run", "study", "run-record"), "RUN_OR_STUDY")
    runs: Sequence[RunRecord]
    try:
        if kind.kind == "study":
            from rlbam.study.runner import load_study

            from rlbam.study import protocols

            config, _, runs = load_study(target)
            by_protocol = protocols.split(runs, config.protocol)  # one protocol's runs per figure: the main one
            main = next(iter(by_protocol), None)
            runs = by_protocol[main] if main is not None else []
            default = target / "figures" / "learning_curves.png"
            title = None if len(by_protocol) < 2 else (
                f"Learning curves, protocol {main} (trailing mean of 100 episodes; mean ± 1 SD over seeds)")
        else:
            from rlbam.files import jsonio
            from rlbam.files.run_record import V1_FORMAT, RunRecord, from_v1
            from rlbam.files.run_store import RunStore

            if kind.kind == "run":
                runs = [RunStore(target).only()[1]]
            else:
                record = jsonio.load(target)
                if isinstance(record, dict) and record.get("format") == V1_FORMAT:
                    record = from_v1(record, target)
                runs = [RunRecord.from_dict(record, target)]  # RecordError (a ValueError) names the field
            default = (target if kind.kind == "run" else target.parent) / (
                "learning_curves.png" if kind.kind == "run" else f"{target.stem}.learning_curves.png")
            title = f"Learning curves of {runs[0].name or target.stem} (trailing mean of 100 episodes)"
    except (OSError, ValueError) as exc:
        exit_error(f"RUN_OR_STUDY: cannot read {target} ({exc})")
    if not runs:
        exit_error(f"RUN_OR_STUDY: {target} holds no finished runs yet")
    try:
        written = learning_curves(runs, out or default, title=title)
    except OSError as exc:
        exit_error(f"--out: cannot write {out or default} ({exc.strerror or exc})")
    console.print(f"wrote {written} ({len(runs)} run{'s' if len(runs) != 1 else ''})")
