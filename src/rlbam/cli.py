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


if __name__ == "__main__":
    app()
