"""``rlbam profiles``: the culture-specific saliency profiles compared (docs/design.md#culture-specific-profiles)."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from rlbam.cli.common import bar_column, exit_error, app, console, out_error
from rlbam.cli.study import parse_list, parse_seeds, print_warning


@app.command("profiles")
def profiles_command(
    config_file: Path | None = typer.Option(None, "--config", metavar="PROFILES.toml", help="A TOML file of the comparison (see examples/profiles_study.toml): its profiles table (names, scenario_scenes, examples), its study table (modes, seeds, episodes, iterations, heldout) and env, exploration and dql tables as in a study config. Flags win over it."),
    profiles: str | None = typer.Option(None, "--profiles", help="Comma-separated profiles to compare, at least two: named ones (paper, low-contact, high-contact) or profile .toml files. Default: paper,low-contact,high-contact."),
    modes: str | None = typer.Option(None, "--modes", help="Comma-separated DQL exploration modes to train under each profile (eps, hab). Default: hab."),
    seeds: str | None = typer.Option(None, "--seeds", help="Seeds as a range or list: 0-2, 0,1,2. Default: 0-2."),
    episodes: int | None = typer.Option(None, "--episodes", help="Training episodes per run. Default: 10,000 (the paper's)."),
    iterations: int | None = typer.Option(None, "--iterations", help="Passes over the 51 test states (and the stress set) when scoring. Default: 20."),
    heldout: int | None = typer.Option(None, "--heldout", help="Fresh simulator scenes each policy is also scored on (0: none). Default: 1020."),
    scenario_scenes: int | None = typer.Option(None, "--scenario-scenes", help="Fresh simulator scenes per scenario on which the ground truths are compared. Default: 300."),
    examples: int | None = typer.Option(None, "--examples", help="Example scenes whose ground truths differ, drawn into the report. Default: 4."),
    out: Path = typer.Option(Path("studies/profiles"), "--out", help="Directory of the comparison: one resumable study directory per profile, then profiles.json, report.md, report.html and examples/. Re-running the same command resumes."),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default: every core), one thread each."),
    list_only: bool = typer.Option(False, "--list", help="Print the named profiles and what each encodes, and stop."),
) -> None:
    """Train and score DQL under each saliency profile and compare them: where the ground truths differ, and how every learned policy scores under every profile's ground truth.

    Each profile gets its own study directory (OUT/PROFILE, as `rlbam study` writes it, resumable). The report lists the share of test states, stress states and fresh scenes per simulator scenario whose elicited-attention target changes between each pair of profiles, the cross-profile matrix (mean ± SD over seeds) and example scenes drawn with rlbam render (docs/design.md#culture-specific-profiles).
    """
    from rlbam.world.saliency import PROFILE_NOTES, PROFILES, profile_summary

    if list_only:
        for name, prof in PROFILES.items():
            console.print(f"{name}: {profile_summary(prof)}; {PROFILE_NOTES.get(name, '')}", highlight=False)
        return
    from rich.progress import MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rlbam.cross_profile.experiment import compare, load_config, run_profiles, slug, write_report

    try:
        config = load_config(config_file, profiles=parse_list(profiles), modes=parse_list(modes),
                             seeds=parse_seeds(seeds), episodes=episodes, iterations=iterations, heldout=heldout,
                             scenario_scenes=scenario_scenes, examples=examples)
    except (ValueError, OSError) as exc:
        exit_error(str(exc))
    names = [p.name for p in config.resolved()]
    per = len(config.modes) * len(config.seeds)
    console.print(f"profiles: {', '.join(names)}; DQL x {', '.join(config.modes)} x {len(config.seeds)} seeds, "
                  f"{config.episodes:,} episodes each ({per * len(names)} runs), into {out}")
    start = time.perf_counter()
    columns = (TextColumn("{task.description}"), bar_column(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console) as bar:
        tasks = {name: bar.add_task(f"{name}: runs", total=per) for name in names}

        def show(name, p) -> None:
            bar.update(tasks[name], completed=p.done,
                       description=f"{name}: {p.done} done ({p.skipped} from before), {p.running} running")

        try:
            run_profiles(config, out, workers=workers, progress=show, warn=print_warning)
        except (ValueError, RuntimeError) as exc:
            exit_error(str(exc))
        except OSError as exc:
            exit_error(out_error("--out", out, exc))
        except KeyboardInterrupt as exc:
            bar.stop()
            console.print(f"profiles: stopped ({exc or 'interrupted'}); the finished runs are kept, the same command resumes")
            raise typer.Exit(code=130) from None
        scoring = bar.add_task("comparison", total=per * len(names) ** 2 + 1 + config.examples)

        def step(what: str) -> None:
            bar.update(scoring, advance=1, description=f"comparison: {what}")

        try:
            data = compare(config, out, progress=step)
            json_path, md, html = write_report(data, out)
        except OSError as exc:
            exit_error(out_error("--out", out, exc))
    console.print(f"wall time {time.perf_counter() - start:.0f} s; report: {html} (and {md.name}, {json_path.name}); "
                  f"studies: {', '.join(str(out / slug(n)) for n in names)}")
