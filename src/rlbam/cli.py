"""The ``rlbam`` command line: one verb per stage of the pipeline."""

from __future__ import annotations

import json
from pathlib import Path
from typing import NoReturn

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


def _fail(message: str) -> NoReturn:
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
    heldout: int = typer.Option(1020, min=0, help="Fresh simulator frames to score as well (those with somebody in them); 0 skips."),
    out: Path = typer.Option(Path("out/baselines.json"), help="Where to write the results as JSON."),
) -> None:
    """Score the random policy and the rule-based controller on the test states, beside the paper's figures."""
    from rich.progress import Progress

    from rlbam.evaluation import baselines as run_baselines
    from rlbam.atomic_io import write_json

    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("episodes", total=None)
        result = run_baselines(iterations=iterations, seed=seed, heldout=heldout, progress=lambda n: bar.advance(task, n))
    table = Table(title=f"Baselines on the 51 test states x {iterations} iterations (seed {seed})")
    cols = ["policy", "first gaze", "paper", "success", "stuck", "steps"]
    if heldout:
        cols.append("fresh scenes")
    for col in cols:
        table.add_column(col, justify="left" if col == "policy" else "right")
    for name, res in result["policies"].items():
        o = res["overall"]
        steps = "-" if o["avg_steps"] is None else f"{o['avg_steps']:.2f}"
        row = [name, f"{o['first_gaze_accuracy']:.1%}", f"{result['paper'][name]:.1%}",
               f"{o['success_rate']:.1%}", str(o["stuck"]), steps]
        if heldout:
            g = res["generalisation"]
            row.append(f"{g['first_gaze_accuracy']:.1%} of {g['episodes']}")
        table.add_row(*row)
    console.print(table)
    console.print("first gaze = the first decision is the goal (the paper's sense); success = goal within "
                  "50 steps; fresh scenes = held-out simulator frames with somebody present, first gaze.")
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


_NOISE_OPTIONS = {
    "miss_rate": "--miss-rate",
    "distance_sigma_m": "--distance-sigma",
    "activity_confusion": "--activity-confusion",
    "orientation_sigma_deg": "--orientation-sigma",
}


@app.command("simulate")
def simulate_command(
    scenario: str | None = typer.Option(
        None, "--scenario", "-s", help="Scenario to stream: empty_room, single_entry, passive_object, "
        "active_engagement, departure_reentry or multiparty (see --list)."
    ),
    seconds: float = typer.Option(10.0, help="Length of the stream in seconds (30 frames per second)."),
    seed: int = typer.Option(0, help="Seed of the scenario and of the perception noise: the same seed gives the same stream."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Where to write the stream: JSON lines, one scene (SPEC 2) per frame."),
    persons: int | None = typer.Option(None, "--persons", help="multiparty only: how many persons, 1..6 (default: random 2..6)."),
    miss_rate: float = typer.Option(0.0, "--miss-rate", help="Perception noise: probability that a present person is not detected in a frame, 0..1."),
    distance_sigma: float = typer.Option(0.0, "--distance-sigma", help="Perception noise: SD (metres) of Gaussian noise on a person's distance (bearing kept)."),
    activity_confusion: float = typer.Option(0.0, "--activity-confusion", help="Perception noise: probability that a person's social cue is read as another one, 0..1."),
    orientation_sigma: float = typer.Option(0.0, "--orientation-sigma", help="Perception noise: SD (degrees) of Gaussian noise on a person's orientation theta."),
    list_scenarios: bool = typer.Option(False, "--list", help="List the scenarios with their descriptions, and exit."),
) -> None:
    """Write a simulated 30 Hz scenario stream (persons, cues, EAM, ideal-follower gaze), optionally through perception noise."""
    import numpy as np

    from rlbam.perception import PerceptionNoise
    from rlbam.scene import write_jsonl
    from rlbam.simulator import SCENARIOS, simulate

    if list_scenarios:
        table = Table(title="Scenarios (the paper's validation protocol, Sec. VI.C)")
        table.add_column("scenario")
        table.add_column("what happens")
        for name, description in SCENARIOS.items():
            table.add_row(name, description)
        console.print(table)
        return
    if scenario is None:
        _fail(f"--scenario: required (one of {', '.join(SCENARIOS)}; see --list)")
    if out is None:
        _fail("--out: required (the JSON-lines file to write)")
    try:
        noise = PerceptionNoise(
            miss_rate=miss_rate,
            distance_sigma_m=distance_sigma,
            activity_confusion=activity_confusion,
            orientation_sigma_deg=orientation_sigma,
        )
    except ValueError as exc:
        message = str(exc)
        field, _, rest = message.partition(":")
        _fail(f"{_NOISE_OPTIONS[field]} ({field}):{rest}" if field in _NOISE_OPTIONS else message)
    try:
        frames = simulate(scenario, seconds, seed, n_persons=persons)
    except ValueError as exc:
        message = str(exc)
        for name, option in (("scenario", "--scenario"), ("seconds", "--seconds"), ("seed", "--seed"), ("n_persons", "--persons")):
            if message.startswith(name + ":"):
                message = f"{option} ({name}){message[len(name):]}"
                break
        _fail(message)
    # The noise has its own generator (seeded from --seed) so the scenario is the same with or without it.
    rng = np.random.default_rng([seed, 1])
    perceived = [noise.perceive(scene, rng) for scene in frames]
    try:
        written = write_jsonl(perceived, out)
    except OSError as exc:
        _fail(f"--out: cannot write {out} ({exc.strerror or exc})")
    at_once = max((len(s.persons) for s in frames), default=0)
    appearances = sum(
        1 for prev, cur in zip([None, *frames], frames) for p in cur.persons if prev is None or prev.person(p.slot) is None
    )
    console.print(
        f"{scenario}: wrote {written} frames ({seconds:g} s at 30 Hz) to {out}; persons seen: "
        f"up to {at_once} at once, {appearances} appearance{'s' if appearances != 1 else ''}; noise: {noise.describe()}"
    )


@app.command("render")
def render_command(
    scene_path: Path = typer.Argument(..., metavar="SCENE.json", help="A scene (JSON, SPEC 2) or a stream (JSON lines, one scene per line)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="PNG to write (default: the input's name with .png)."),
    frame: int | None = typer.Option(None, "--frame", min=0, help="For a JSON-lines stream: the frame to draw, 0 = the first (default 0)."),
    title: str | None = typer.Option(None, help="Title above the room (default: time, persons and target)."),
    profile: str = typer.Option("paper", help="Saliency profile used to find the target; 'paper' is the paper's."),
) -> None:
    """Draw a scene top-down: robot, proxemic zones, persons and cues, joint attention, the EA target and the gaze."""
    from rlbam.render import render_scene
    from rlbam.saliency import get_profile, ground_truth
    from rlbam.scene import TARGETS, SceneError, parse_scene_json

    try:
        prof = get_profile(profile)
        text = scene_path.read_text()
    except (ValueError, OSError) as exc:
        _fail(str(exc))
    is_stream = frame is not None or scene_path.suffix.lower() in (".jsonl", ".ndjson")
    if not is_stream:
        try:
            json.loads(text)
        except json.JSONDecodeError:
            is_stream = sum(1 for line in text.splitlines() if line.strip()) > 1
    try:
        if is_stream:
            index = frame or 0
            lines = [(number, line) for number, line in enumerate(text.splitlines(), 1) if line.strip()]
            if index >= len(lines):
                _fail(f"--frame: {index} is out of range; {scene_path} holds {len(lines)} frame(s) (0..{len(lines) - 1})")
            number, line = lines[index]
            try:
                scene = parse_scene_json(line)
            except SceneError as exc:
                raise exc.at_line(number) from None
        else:
            scene = parse_scene_json(text)
    except SceneError as exc:
        _fail(f"{scene_path}: {exc}")
    if out is None:
        out = scene_path.with_name(scene_path.stem + (f"-frame{frame}" if frame is not None else "") + ".png")
    try:
        written = render_scene(scene, out, profile=prof, title=title)
    except OSError as exc:
        _fail(f"--out: cannot write {out} ({exc.strerror or exc})")
    console.print(f"wrote {written} (t = {scene.t:.2f} s, {len(scene.persons)} person{'s' if len(scene.persons) != 1 else ''}, target {TARGETS[ground_truth(scene, prof)]})")


if __name__ == "__main__":
    app()
