"""The ``rlbam`` command line: one verb per stage of the pipeline."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(
    help="rlbam: teach a social robot where to look (RLBAM: reinforcement learning with habituation).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()


def _fail(message: str) -> None:
    console.print(f"[red]error:[/red] {message}")
    raise typer.Exit(code=2)


@app.command()
def saliency(
    scene_path: Path = typer.Argument(..., metavar="SCENE.json", help="A scene in rlbam's JSON format (SPEC 2)."),
    as_json: bool = typer.Option(False, "--json", help='Print {"target": ..., "ranking": [...]} instead of a table.'),
    profile: str = typer.Option("paper", help="Saliency profile (the EA tables); 'paper' is the paper's."),
) -> None:
    """Rank the gaze targets of a scene by Elicited-Attention saliency EA = F + P(d) + O(theta) + EAM."""
    from rlbam.saliency import deciding_factor, get_profile, ranking
    from rlbam.scene import SceneError, load_scene

    try:
        prof = get_profile(profile)
        scene = load_scene(scene_path)
    except (SceneError, ValueError, OSError) as exc:
        _fail(str(exc))
    ranked = ranking(scene, prof)
    if as_json:
        print(json.dumps({"target": ranked[0].target, "ranking": [r.to_dict() for r in ranked]}))
        return
    table = Table(title=f"Elicited attention of {scene_path.name} (profile {prof.name})")
    for col in ("rank", "target", "cue", "F", "P(d)", "O(θ)", "EAM", "EA"):
        table.add_column(col, justify="right" if col not in ("target", "cue") else "left")
    for i, r in enumerate(ranked, 1):
        cue = r.cue if r.action < 6 else (f"{r.attending} attending" if r.action == 6 else "")
        style = "bold green" if i == 1 else None
        table.add_row(str(i), r.target, cue, f"{r.f:g}", f"{r.p:g}", f"{r.o:g}", f"{r.eam:.1f}", f"{r.ea:.1f}", style=style)
    console.print(table)
    console.print(f"target: [bold]{ranked[0].target}[/bold] (decided by {deciding_factor(scene, prof)})")


@app.command()
def baselines(
    iterations: int = typer.Option(20, min=1, help="Passes over the 51 test states (paper: 20, i.e. 1,020 episodes)."),
    seed: int = typer.Option(0, help="Seed of the initial gazes and of the random policy."),
    out: Path = typer.Option(Path("out/baselines.json"), help="Where to write the results as JSON."),
) -> None:
    """Score the random policy and the rule-based controller on the test states, beside the paper's figures."""
    from rich.progress import Progress

    from rlbam.evaluation import baselines as run_baselines
    from rlbam.atomic_io import write_json

    total = 2 * iterations * 51
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("test episodes", total=total)
        result = run_baselines(iterations=iterations, seed=seed, progress=lambda n: bar.advance(task, n))
    table = Table(title=f"Baselines on the 51 test states x {iterations} iterations (seed {seed})")
    for col in ("policy", "first-gaze accuracy", "paper (first gaze)", "success rate", "stuck", "avg steps"):
        table.add_column(col, justify="left" if col == "policy" else "right")
    for name, res in result["policies"].items():
        o = res["overall"]
        steps = "-" if o["avg_steps"] is None else f"{o['avg_steps']:.2f}"
        table.add_row(name, f"{o['first_gaze_accuracy']:.1%}", f"{result['paper'][name]:.1%}",
                      f"{o['success_rate']:.1%}", str(o["stuck"]), steps)
    console.print(table)
    by = Table(title="First-gaze accuracy per category")
    by.add_column("category")
    for name in result["policies"]:
        by.add_column(name, justify="right")
    rnd, rule = (result["policies"][k] for k in ("random", "rule-based"))
    for group, label in (("by_persons", "persons: "), ("by_decided_by", "decided by: ")):
        for cat in rule[group]:
            by.add_row(label + cat, f"{rnd[group][cat]['first_gaze_accuracy']:.1%}",
                       f"{rule[group][cat]['first_gaze_accuracy']:.1%}")
    console.print(by)
    misses = result["rule_based_misses"]
    miss = Table(title=f"The {len(misses)} states the rule-based controller misses "
                 "(it ignores orientation and memory, and breaks ties to the lower slot)")
    for col in ("state", "decided by", "goal", "chose"):
        miss.add_column(col)
    for m in misses:
        miss.add_row(m["state"], m["decided_by"], m["goal"], m["chose"])
    console.print(miss)
    console.print("Paper: random 12.5 %, rule-based 94.2 %. The numbers above are computed here; "
                  "where they differ from the paper's, that is a finding.")
    write_json(out, result)
    console.print(f"wrote {out}")


if __name__ == "__main__":
    app()
