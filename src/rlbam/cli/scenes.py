"""Commands on scenes: saliency ranking, the simulator's streams, the top-view drawing."""

from __future__ import annotations

from collections.abc import Iterable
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




MAX_STREAMS = 100_000  # seeds x scenarios tried before giving up on reaching --count


@app.command("scenes")
def scenes_command(
    out: Path = typer.Option(..., "--out", "-o", metavar="FILE.jsonl", help="The scene file to write: one scene JSON per line, each with its stream as `group` (what --scenes takes)."),
    count: int = typer.Option(500, "--count", "-n", min=1, help="Scenes in the set (with --from: at most this many)."),
    recordings: list[Path] | None = typer.Option(None, "--from", metavar="RECORDED.jsonl", help="Thin recorded scene files (e.g. rlbam bag2jsonl's) instead of simulating: each stream (a line's `group`, else frames at most 1 s apart) thinned alike, its group kept or named FILE/k. Repeatable."),
    scenarios: str | None = typer.Option(None, "--scenarios", help="Comma-separated scenarios (default: the paper's six; see rlbam simulate --list; crowd for 7-12 persons)."),
    seeds: str | None = typer.Option(None, "--seeds", help="Seeds of the streams, as 0-49 or 0,1,2: each seed streams every scenario once (default: 0, 1, 2, ... until --count is reached)."),
    seconds: float = typer.Option(20.0, "--seconds", help="Length of each simulated stream in seconds (30 frames per second)."),
    min_spacing: float = typer.Option(1.0, "--min-spacing", help="Seconds between two kept frames of a stream (0: every frame; 30 Hz neighbours are near-duplicates)."),
    thin_rule: str = typer.Option("every", "--thin", help="every: a frame each --min-spacing seconds; target: only frames whose EA target differs from the last kept one (the moments a gaze must change), at least --min-spacing apart. A frame equal to the last kept one is always dropped."),
    profile: str = typer.Option("paper", "--profile", metavar="paper|FILE.toml", help="Saliency profile of the streams' EAM and gaze, and of the printed targets and deciding factors. " + PROFILE_HELP),
    persons: int | None = PERSONS_OPTION,
    miss_rate: float = MISS_RATE_OPTION,
    distance_sigma: float = DISTANCE_SIGMA_OPTION,
    activity_confusion: float = ACTIVITY_CONFUSION_OPTION,
    orientation_sigma: float = ORIENTATION_SIGMA_OPTION,
    test_fraction: float = typer.Option(0.2, "--test-fraction", help="For the printed preview of the held-out split that --scenes FILE will make (same default)."),
    split_seed: int = typer.Option(0, "--split-seed", help="For the printed preview of the held-out split (same default as --scenes)."),
) -> None:
    """Build a training set of scenes from simulated streams: thinned, grouped by stream, its distribution printed.

    Streams each scenario for each seed in turn, keeps frames at least --min-spacing seconds
    apart (or only where the target changes: --thin target), and writes them as JSON lines with
    a `group` per stream, so that `--scenes FILE` keeps each stream on one side of its held-out
    split. Prints the persons per scene, the deciding factors (what decides each target) and
    the split. Train on it: rlbam train --scenes FILE, rlbam study --scenes FILE.
    """
    from rlbam.files import jsonio
    from rlbam.files.atomic_io import atomic_write_text
    from rlbam.runtime.sources import perceive_stream
    from rlbam.world.scene_sets import RULES, SetScene, distribution, stream_order, thin
    from rlbam.world.simulator import CROWD_SCENARIOS, SCENARIOS, simulate
    from rlbam.world.user_scenes import split_indices

    known = {**SCENARIOS, **CROWD_SCENARIOS}
    names = [s.strip() for s in (scenarios or ",".join(SCENARIOS)).split(",") if s.strip()]
    unknown = [s for s in names if s not in known]
    if unknown or not names:
        exit_error(f"--scenarios: {', '.join(unknown) or 'none given'} is not a scenario; expected some of "
                   f"{', '.join(known)} (see rlbam simulate --list)")
    if thin_rule not in RULES:
        exit_error(f"--thin: must be one of {', '.join(RULES)} (got {thin_rule!r})")
    if not (seconds > 0 and min_spacing >= 0) or seconds != seconds or min_spacing != min_spacing:
        exit_error(f"--seconds must be > 0 and --min-spacing >= 0 (got {seconds:g} and {min_spacing:g})")
    if not 0.0 < test_fraction < 1.0:
        exit_error(f"--test-fraction: must be between 0 and 1, exclusive (got {test_fraction:g})")
    from rlbam.cli.study import parse_seeds

    seed_list = parse_seeds(seeds)
    try:
        noise = perception_noise(miss_rate, distance_sigma, activity_confusion, orientation_sigma)
    except ValueError as exc:
        exit_error(str(exc))
    prof = profile_option(profile)
    kept: list[SetScene] = []
    streams = 0
    per_file: dict[str, tuple[int, int]] = {}  # --from: scenes kept and streams of each recording
    if recordings:
        if scenarios is not None or seeds is not None:
            exit_error("--from: thins recordings; --scenarios and --seeds are for simulated streams (give one or the other)")
        from rlbam.world.scene_sets import recorded_streams
        from rlbam.world.user_scenes import SceneFileError

        for path in recordings:
            try:
                found = recorded_streams(path)
            except (SceneFileError, OSError) as exc:
                exit_error(f"--from: {exc}")
            before = len(kept)
            for name, frames in found:
                kept.extend(SetScene(s, name) for s in thin(frames, min_spacing, thin_rule, prof)[:count - len(kept)])
                streams += 1
            per_file[path.name] = (len(kept) - before, len(found))
        count = min(count, len(kept))
    order: Iterable[tuple[str, int]] = () if recordings else stream_order(names, seed_list if seed_list is not None else range(MAX_STREAMS // len(names)))
    with console.status("streaming the scenarios") as status:
        for scenario, seed in order:
            if len(kept) >= count:
                break
            try:
                frames = simulate(scenario, seconds, seed, n_persons=persons, profile=prof)
            except ValueError as exc:
                exit_error(option_message(str(exc), SIMULATE_OPTIONS))
            frames = perceive_stream(frames, noise, seed)  # its own generator: the scenario is the same without noise
            kept.extend(SetScene(s, scenario, seed) for s in thin(frames, min_spacing, thin_rule, prof)[:count - len(kept)])
            streams += 1
            status.update(f"streaming the scenarios: {len(kept):,} of {count:,} scenes from {streams:,} streams")
    if len(kept) < count:
        exit_error(f"--count: {count:,} scenes asked for, the {streams:,} streams of --seeds {seeds} give {len(kept):,}; "
                   "give more --seeds, longer --seconds or a smaller --min-spacing")
    try:
        atomic_write_text(out, "".join(jsonio.dumps(s.to_line(), separators=(",", ":")) + "\n" for s in kept))
    except OSError as exc:
        exit_error(f"--out: cannot write {out} ({exc.strerror or exc})")
    scenes = [s.scene for s in kept]
    dist = distribution(scenes, prof)
    groups = [s.group for s in kept]
    train, test = split_indices(scenes, test_fraction, split_seed, groups)
    made = (f"recorded streams of {', '.join(per_file)}" if recordings else
            f"{seconds:g} s simulated streams; noise: {noise.describe()}")
    console.print(f"wrote {len(kept):,} scenes from {streams:,} streams ({len(set(groups)):,} groups) to {out}; "
                  f"{made}; frames at least {min_spacing:g} s apart, thinning: {thin_rule}; profile {prof.name}")
    per = new_table(title="Scenes per recording" if recordings else "Scenes per scenario")
    per.add_column("recording" if recordings else "scenario")
    per.add_column("scenes", justify="right")
    per.add_column("streams", justify="right")
    if not recordings:
        for name in names:
            mine = [s for s in kept if s.scenario == name]
            per_file[name] = (len(mine), len({s.group for s in mine}))
    for name, (n_scenes, n_streams) in per_file.items():
        per.add_row(name, f"{n_scenes:,}", f"{n_streams:,}")
    console.print(per)
    for title, key in (("Persons per scene", "persons"), ("Deciding factor of the target", "factors")):
        table = new_table(title=title)
        table.add_column(key[:-1] if key == "factors" else "persons")
        table.add_column("share", justify="right")
        table.add_column("scenes", justify="right")
        for name, share in dist[key].items():
            if share:
                table.add_row(name, f"{100 * share:.1f} %", f"{round(share * len(scenes)):,}")
        console.print(table)
    console.print(f"distinct frames {dist['distinct_frames']:,}, distinct observations {dist['distinct_observations']:,}; "
                  f"largest share of one observation {100 * dist['largest_observation_share']:.1f} %")
    in_train, in_test = {groups[i] for i in train}, {groups[i] for i in test}
    both = (f"; {len(in_train & in_test)} streams on both sides by the frames they share with another stream "
            "(an empty room), which go by their content" if in_train & in_test else "")
    console.print(f"held-out split (--test-fraction {test_fraction:g}, --split-seed {split_seed}): "
                  f"{len(train):,} train scenes from {len(in_train):,} streams, "
                  f"{len(test):,} test scenes from {len(in_test):,} streams{both}")
    console.print(f"train on it: rlbam train --scenes {out} ... or rlbam study --scenes {out} --profile {profile}")
