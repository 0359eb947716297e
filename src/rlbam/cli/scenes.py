"""Commands on scenes: saliency ranking, the simulator's streams, the top-view drawing."""

from __future__ import annotations

from pathlib import Path

import typer

from rlbam.cli.common import (
    PROFILE_HELP,
    new_table,
    ACTIVITY_CONFUSION_OPTION,
    DISTANCE_SIGMA_OPTION,
    MISS_RATE_OPTION,
    ORIENTATION_SIGMA_OPTION,
    PERSONS_OPTION,
    SEED_OPTION,
    SIMULATE_OPTIONS,
    exit_error,
    option_message,
    perception_noise,
    profile_option,
    app,
    console,
)


@app.command()
def saliency(
    scene_path: Path = typer.Argument(..., metavar="SCENE.json", help="A scene in rlbam's JSON format (docs/design.md#the-scene)."),
    as_json: bool = typer.Option(False, "--json", help='Print {"target": ..., "ranking": [...]} instead of a table.'),
    profile: str = typer.Option("paper", metavar="paper|FILE.toml", help=PROFILE_HELP),
    max_persons: int = typer.Option(6, "--max-persons", help="Person slots the scene may use: 6 (the paper's) or more for a crowd scene (docs/design.md#crowds-beyond-six)."),
) -> None:
    """Rank the gaze targets of a scene by Elicited-Attention saliency EA = F + P(d) + O(theta) + EAM."""
    from rlbam.files import jsonio
    from rlbam.world.profile_file import resolve_profile as get_profile
    from rlbam.world.saliency import deciding_factor, ranking
    from rlbam.world.scene import SceneError, load_scene

    try:
        prof = get_profile(profile)
        scene = load_scene(scene_path, max_persons)
    except (SceneError, ValueError, OSError) as exc:
        exit_error(option_message(str(exc), {"max_persons": "--max-persons"}))
    ranked = ranking(scene, prof)
    if as_json:
        print(jsonio.dumps({"target": ranked[0].target, "ranking": [r.to_dict() for r in ranked]}))
        return
    table = new_table(title=f"Elicited attention of {scene_path.name} (profile {prof.name})")
    for col in ("rank", "target", "cue", "F", "P(d)", "O(θ)", "EAM", "EA"):
        table.add_column(col, justify="right" if col not in ("target", "cue") else "left")
    for i, r in enumerate(ranked, 1):
        obj = scene.object_action
        cue = r.cue if r.action < obj else (f"{r.attending} attending" if r.action == obj else "")
        style = "bold green" if i == 1 else None
        table.add_row(str(i), r.target, cue, f"{r.f:g}", f"{r.p:g}", f"{r.o:g}", f"{r.eam:.1f}", f"{r.ea:.1f}", style=style)
    console.print(table)
    console.print(f"target: [bold]{ranked[0].target}[/bold] (decided by {deciding_factor(scene, prof)})")



@app.command("simulate")
def simulate_command(
    scenario: str | None = typer.Option(
        None, "--scenario", "-s", help="Scenario to stream: empty_room, single_entry, passive_object, "
        "active_engagement, departure_reentry, multiparty, or crowd (7-12 persons, beyond the paper; see --list)."
    ),
    seconds: float = typer.Option(10.0, help="Length of the stream in seconds (30 frames per second)."),
    seed: int = SEED_OPTION,
    out: Path | None = typer.Option(None, "--out", "-o", help="Where to write the stream: JSON lines, one scene (docs/design.md#the-scene) per frame."),
    persons: int | None = PERSONS_OPTION,
    miss_rate: float = MISS_RATE_OPTION,
    distance_sigma: float = DISTANCE_SIGMA_OPTION,
    activity_confusion: float = ACTIVITY_CONFUSION_OPTION,
    orientation_sigma: float = ORIENTATION_SIGMA_OPTION,
    list_scenarios: bool = typer.Option(False, "--list", help="List the scenarios with their descriptions, and exit."),
    profile: str = typer.Option("paper", "--profile", metavar="paper|FILE.toml", help="Saliency profile of the EAM decay and the ideal follower's gaze. " + PROFILE_HELP),
) -> None:
    """Write a simulated 30 Hz scenario stream (persons, cues, EAM, ideal-follower gaze), optionally through perception noise."""
    from rlbam.runtime.sources import perceive_stream
    from rlbam.world.scene import write_jsonl
    from rlbam.world.simulator import CROWD_SCENARIOS, SCENARIOS, simulate

    if list_scenarios:
        table = new_table(title="Scenarios (the paper's validation protocol, Sec. VI.C; crowd: beyond six persons)")
        table.add_column("scenario")
        table.add_column("what happens")
        for name, description in {**SCENARIOS, **CROWD_SCENARIOS}.items():
            table.add_row(name, description)
        console.print(table)
        return
    if scenario is None:
        exit_error(f"--scenario: required (one of {', '.join(SCENARIOS)}; see --list)")
    if out is None:
        exit_error("--out: required (the JSON-lines file to write)")
    try:
        noise = perception_noise(miss_rate, distance_sigma, activity_confusion, orientation_sigma)
    except ValueError as exc:
        exit_error(str(exc))
    prof = profile_option(profile)
    try:
        frames = simulate(scenario, seconds, seed, n_persons=persons, profile=prof)
    except ValueError as exc:
        exit_error(option_message(str(exc), SIMULATE_OPTIONS))
    # The noise has its own generator (seeded from --seed) so the scenario is the same with or
    # without it; `rlbam run --source sim:...` perceives the same way.
    perceived = perceive_stream(frames, noise, seed)
    try:
        written = write_jsonl(perceived, out)
    except OSError as exc:
        exit_error(f"--out: cannot write {out} ({exc.strerror or exc})")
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
    scene_path: Path = typer.Argument(..., metavar="SCENE.json", help="A scene (JSON, docs/design.md#the-scene) or a stream (JSON lines, one scene per line)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="PNG to write (default: the input's name with .png)."),
    frame: int | None = typer.Option(None, "--frame", min=0, help="For a JSON-lines stream: the frame to draw, 0 = the first (default 0)."),
    title: str | None = typer.Option(None, help="Title above the room (default: time, persons and target)."),
    profile: str = typer.Option("paper", metavar="paper|FILE.toml", help="Used to find the target. " + PROFILE_HELP),
) -> None:
    """Draw a scene top-down: robot, proxemic zones, persons and cues, joint attention, the EA target and the gaze."""
    from rlbam.world.render import render_scene
    from rlbam.world.profile_file import resolve_profile as get_profile
    from rlbam.world.saliency import ground_truth
    from rlbam.world.scene import TARGETS, SceneError, parse_scene_json

    from rlbam.files import jsonio

    try:
        prof = get_profile(profile)
        text = scene_path.read_bytes()
    except (ValueError, OSError) as exc:
        exit_error(str(exc))
    is_stream = frame is not None or scene_path.suffix.lower() in (".jsonl", ".ndjson")
    if not is_stream:
        try:
            jsonio.loads(text)
        except jsonio.JsonError:
            is_stream = sum(1 for line in jsonio.split_lines(text) if line.strip()) > 1
    try:
        if is_stream:
            index = frame or 0
            lines = [(number, line) for number, line in enumerate(jsonio.split_lines(text), 1) if line.strip()]
            if index >= len(lines):
                exit_error(f"--frame: {index} is out of range; {scene_path} holds {len(lines)} frame(s) (0..{len(lines) - 1})")
            number, line = lines[index]
            try:
                scene = parse_scene_json(line)
            except SceneError as exc:
                raise exc.at_line(number) from None
        else:
            scene = parse_scene_json(text)
    except SceneError as exc:
        exit_error(f"{scene_path}: {exc}")
    if out is None:
        out = scene_path.with_name(scene_path.stem + (f"-frame{frame}" if frame is not None else "") + ".png")
    try:
        written = render_scene(scene, out, profile=prof, title=title)
    except OSError as exc:
        exit_error(f"--out: cannot write {out} ({exc.strerror or exc})")
    console.print(f"wrote {written} (t = {scene.t:.2f} s, {len(scene.persons)} person{'s' if len(scene.persons) != 1 else ''}, target {TARGETS[ground_truth(scene, prof)]})")


