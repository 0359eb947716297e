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
_SIMULATE_OPTIONS = {"scenario": "--scenario", "seconds": "--seconds", "seed": "--seed", "n_persons": "--persons"}

# Options that `simulate` and `run` share: declared once, so both explain them alike.
_SEED_OPTION = typer.Option(0, help="Seed of the scenario and of the perception noise: the same seed gives the same stream.")
_PERSONS_OPTION = typer.Option(None, "--persons", help="multiparty only: how many persons, 1..6 (default: random 2..6).")
_MISS_RATE_OPTION = typer.Option(0.0, "--miss-rate", help="Perception noise: probability that a present person is not detected in a frame, 0..1.")
_DISTANCE_SIGMA_OPTION = typer.Option(0.0, "--distance-sigma", help="Perception noise: SD (metres) of Gaussian noise on a person's distance (bearing kept).")
_ACTIVITY_CONFUSION_OPTION = typer.Option(0.0, "--activity-confusion", help="Perception noise: probability that a person's social cue is read as another one, 0..1.")
_ORIENTATION_SIGMA_OPTION = typer.Option(0.0, "--orientation-sigma", help="Perception noise: SD (degrees) of Gaussian noise on a person's orientation theta.")


def _option_message(message: str, options: dict[str, str]) -> str:
    """``field: reason`` -> ``--option (field): reason`` for the option that sets the field."""
    field, sep, rest = message.partition(":")
    return f"{options[field]} ({field}):{rest}" if sep and field in options else message


def _perception_noise(miss_rate: float, distance_sigma: float, activity_confusion: float, orientation_sigma: float):
    """The perception-noise model of the noise options; ValueError names the option."""
    from rlbam.perception import PerceptionNoise

    try:
        return PerceptionNoise(
            miss_rate=miss_rate,
            distance_sigma_m=distance_sigma,
            activity_confusion=activity_confusion,
            orientation_sigma_deg=orientation_sigma,
        )
    except ValueError as exc:
        raise ValueError(_option_message(str(exc), _NOISE_OPTIONS)) from None


@app.command("simulate")
def simulate_command(
    scenario: str | None = typer.Option(
        None, "--scenario", "-s", help="Scenario to stream: empty_room, single_entry, passive_object, "
        "active_engagement, departure_reentry or multiparty (see --list)."
    ),
    seconds: float = typer.Option(10.0, help="Length of the stream in seconds (30 frames per second)."),
    seed: int = _SEED_OPTION,
    out: Path | None = typer.Option(None, "--out", "-o", help="Where to write the stream: JSON lines, one scene (SPEC 2) per frame."),
    persons: int | None = _PERSONS_OPTION,
    miss_rate: float = _MISS_RATE_OPTION,
    distance_sigma: float = _DISTANCE_SIGMA_OPTION,
    activity_confusion: float = _ACTIVITY_CONFUSION_OPTION,
    orientation_sigma: float = _ORIENTATION_SIGMA_OPTION,
    list_scenarios: bool = typer.Option(False, "--list", help="List the scenarios with their descriptions, and exit."),
) -> None:
    """Write a simulated 30 Hz scenario stream (persons, cues, EAM, ideal-follower gaze), optionally through perception noise."""
    from rlbam.runtime.sources import perceive_stream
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
        noise = _perception_noise(miss_rate, distance_sigma, activity_confusion, orientation_sigma)
    except ValueError as exc:
        _fail(str(exc))
    try:
        frames = simulate(scenario, seconds, seed, n_persons=persons)
    except ValueError as exc:
        _fail(_option_message(str(exc), _SIMULATE_OPTIONS))
    # The noise has its own generator (seeded from --seed) so the scenario is the same with or
    # without it; `rlbam run --source sim:...` perceives the same way.
    perceived = perceive_stream(frames, noise, seed)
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


_RUN_OPTIONS = {
    "rate_hz": "--rate",
    "stale_after_s": "--stale-after",
    "min_confidence": "--min-confidence",
    "min_margin": "--min-margin",
    "scan_period_s": "--scan-period",
    "scan_amplitude_deg": "--scan-amplitude",
    "duration_s": "--seconds",
}
_SIM_SOURCE_OPTIONS = {"scenario": "--source", "seconds": "--seconds", "seed": "--seed", "n_persons": "--persons"}
_stderr = Console(stderr=True)


def _run_fail(message: str) -> NoReturn:
    # `run` writes decisions to stdout, so its errors go to stderr.
    _stderr.print(f"[red]error:[/red] {message}")
    raise typer.Exit(code=2)


def _print_run_stats(stats, config, log: Path | None) -> None:
    def ms(summary: dict) -> str:
        return " / ".join("-" if summary[k] is None else f"{summary[k]:.3f}" for k in ("p50", "p99", "max"))

    table = Table(title="rlbam run" + (" (lockstep)" if config.lockstep else f" at {config.rate_hz:g} Hz"))
    table.add_column("what")
    table.add_column("value", justify="right")
    d = stats.decisions
    table.add_row("ticks (decisions)", str(stats.ticks))
    table.add_row("  from the policy", str(d.get("policy", 0)))
    table.add_row("  empty scene -> scanning", str(d.get("empty", 0)))
    table.add_row("  stale perception -> scanning", str(d.get("stale", 0)))
    table.add_row("oversight flags", f"{stats.oversight_flags} (confidence < {config.min_confidence:g} or margin < {config.min_margin:g})")
    table.add_row("frames received", str(stats.frames))
    table.add_row("frames skipped (bad)", str(stats.skipped_frames))
    table.add_row("frames dropped (superseded)", str(stats.dropped_frames))
    table.add_row("decision latency p50 / p99 / max", ms(stats.latency_ms) + " ms")
    if not config.lockstep:
        table.add_row("loop jitter p50 / p99 / max", ms(stats.jitter_ms) + " ms")
        table.add_row("deadline misses", f"{stats.deadline_misses} ({stats.slots_skipped} slots skipped)")
    table.add_row("elapsed", f"{stats.elapsed_s:.3f} s" + (" (interrupted)" if stats.interrupted else "")
                  + (" (decision reader went away)" if stats.sink_closed else ""))
    _stderr.print(table)
    for frame in stats.first_skipped:
        _stderr.print(f"skipped line {frame.line}: {frame.field}: {frame.reason} (got {frame.value})", markup=False, highlight=False)
    if stats.skipped_frames > len(stats.first_skipped):
        _stderr.print(f"... {stats.skipped_frames - len(stats.first_skipped)} more skipped frames"
                      + (f"; all are in {log}" if log else "; --log records them all"))


@app.command("run")
def run_command(
    policy: Path = typer.Option(..., "--policy", metavar="POLICY.npz", help="The exported gaze policy (an MLP's weights, rlbam-mlp-policy/1), run with numpy alone."),
    source: str = typer.Option(..., "--source", metavar="SOURCE", help="Perception: sim:SCENARIO (the simulator through the noise options), a .jsonl file (replayed at its frames' timestamps; --lockstep: every frame at once) or - for stdin (live: the newest frame counts)."),
    sink: str = typer.Option("-", "--sink", metavar="SINK", help="Where the decisions go, one JSON line each, flushed: - for stdout, or a file path."),
    rate: float = typer.Option(30.0, "--rate", help="Fixed-rate mode: decisions per second (paper: 30 Hz)."),
    lockstep: bool = typer.Option(False, "--lockstep", help="One decision per good frame, in order, as fast as possible (replaying logged streams, tests); no clock and no staleness."),
    stale_after: float = typer.Option(0.5, "--stale-after", help="Fixed rate: with no new frame for this many seconds, perception is stale and the robot scans the room."),
    min_confidence: float = typer.Option(0.60, "--min-confidence", help="Oversight flag when the softmax confidence of the chosen target is below this (paper Sec. VI.C: 0.60)."),
    min_margin: float = typer.Option(1.5, "--min-margin", help="Oversight flag when the Q-margin (best minus second-best Q) is below this (paper: 1.5)."),
    scan_period: float = typer.Option(6.0, "--scan-period", help="Scanning gaze: seconds per left-right sweep."),
    scan_amplitude: float = typer.Option(30.0, "--scan-amplitude", help="Scanning gaze: azimuth amplitude in degrees (sweeps -A..+A, 0 = straight ahead)."),
    log: Path | None = typer.Option(None, "--log", help="Run log (JSON lines): every decision with its latency, every skipped frame (line, field, value, reason), the stats."),
    seconds: float | None = typer.Option(None, "--seconds", help="Fixed rate: stop after S seconds. sim: sources: also the length of the simulated stream (default 10)."),
    follow: bool = typer.Option(False, "--follow", help="A .jsonl file that is still being written: read it live, like tail -f (stop with Ctrl-C or --seconds)."),
    seed: int = _SEED_OPTION,
    persons: int | None = _PERSONS_OPTION,
    miss_rate: float = _MISS_RATE_OPTION,
    distance_sigma: float = _DISTANCE_SIGMA_OPTION,
    activity_confusion: float = _ACTIVITY_CONFUSION_OPTION,
    orientation_sigma: float = _ORIENTATION_SIGMA_OPTION,
) -> None:
    """Run the 30 Hz gaze runtime on the robot: perceived scenes in, one gaze decision (JSON line) per tick out.

    Every tick takes the newest perceived scene and asks the policy for a target. A decision carries t, target, action, look_at (x, y, z in the robot frame, metres), confidence (softmax at the target), margin (best minus second-best Q), oversight (true when confidence < --min-confidence or margin < --min-margin) and source: "policy", or "empty" (nobody present) or "stale" (no frame for --stale-after seconds), when the robot scans the room instead.

    Bad input lines are skipped, counted and logged (line number, field, value, reason); the run never stops on them. The seed, person and noise options apply to sim: sources only. At the end the run's statistics go to stderr: decisions per source, oversight flags, skipped frames, decision latency, loop jitter and deadline misses.
    """
    from rlbam.observation import OBS_DIM
    from rlbam.policy_file import MLPPolicy
    from rlbam.runtime.loop import RuntimeConfig, run
    from rlbam.runtime.sinks import JsonlSink, RunLog
    from rlbam.runtime.sources import JsonlSource, SimulatorSource

    try:
        config = RuntimeConfig(rate_hz=rate, stale_after_s=stale_after, min_confidence=min_confidence,
                               min_margin=min_margin, scan_period_s=scan_period,
                               scan_amplitude_deg=scan_amplitude, lockstep=lockstep,
                               duration_s=None if lockstep else seconds)
    except ValueError as exc:
        _run_fail(_option_message(str(exc), _RUN_OPTIONS))
    is_sim = source.startswith("sim:")
    if not is_sim:
        given = [opt for opt, value, default in (
            ("--seed", seed, 0), ("--persons", persons, None), ("--miss-rate", miss_rate, 0.0),
            ("--distance-sigma", distance_sigma, 0.0), ("--activity-confusion", activity_confusion, 0.0),
            ("--orientation-sigma", orientation_sigma, 0.0)) if value != default]
        if given:
            _run_fail(f"{given[0]}: applies to a sim:SCENARIO source only (got --source {source})")
        if lockstep and seconds is not None:
            _run_fail(f"--seconds: with --lockstep it only sets the length of a sim: stream (got --seconds {seconds:g} with --source {source})")
    if follow and (is_sim or source == "-"):
        _run_fail(f"--follow: applies to a .jsonl file source only (got --source {source})")
    try:
        gaze_policy = MLPPolicy.load(policy)
    except Exception as exc:  # noqa: BLE001 - a bad file in any way is an option error
        _run_fail(f"--policy: cannot load {policy} ({getattr(exc, 'strerror', None) or exc})")
    if gaze_policy.obs_dim != OBS_DIM:
        _run_fail(f"--policy: {policy} takes {gaze_policy.obs_dim} inputs; the observation has {OBS_DIM}")
    if is_sim:
        try:
            noise = _perception_noise(miss_rate, distance_sigma, activity_confusion, orientation_sigma)
            src = SimulatorSource(source[len("sim:"):], 10.0 if seconds is None else seconds, seed, noise, persons)
        except ValueError as exc:
            _run_fail(_option_message(str(exc), _SIM_SOURCE_OPTIONS))
    else:
        if source != "-" and not Path(source).is_file():
            _run_fail(f"--source: {source!r} is neither sim:SCENARIO, - (stdin) nor an existing file")
        try:
            src = JsonlSource(source, follow=follow)
        except OSError as exc:
            _run_fail(f"--source: cannot read {source} ({exc.strerror or exc})")
    try:
        out = JsonlSink(sink)
    except OSError as exc:
        _run_fail(f"--sink: cannot write {sink} ({exc.strerror or exc})")
    try:
        run_log = RunLog(log) if log is not None else None
    except OSError as exc:
        _run_fail(f"--log: cannot write {log} ({exc.strerror or exc})")
    try:
        stats = run(gaze_policy, src, out, config, run_log)
    finally:
        src.close()
        out.close()
        if run_log is not None:
            run_log.close()
    if out.broken and sink == "-":
        try:  # the reader of stdout went away: keep Python's exit flush from complaining
            import os
            import sys

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
    _print_run_stats(stats, config, log)


@app.command("ros", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def ros_command(
    ctx: typer.Context,
    policy: Path = typer.Option(..., "--policy", metavar="POLICY.npz", help="The exported gaze policy (rlbam-mlp-policy/1)."),
    tracked_topic: str = typer.Option("/humans/bodies/tracked", "--tracked-topic", help="hri_msgs/IdsList of the tracked ids: /humans/bodies/tracked (TF body_<id>) or /humans/persons/tracked (TF person_<id>)."),
    base_frame: str = typer.Option("base_link", "--base-frame", help="The robot frame that positions are looked up in, and the frame of /look_at."),
    rate: float = typer.Option(30.0, "--rate", help="Decisions per second (paper: 30 Hz)."),
    disable_attention_manager: bool = typer.Option(False, "--disable-attention-manager", help="First set ARI's attention manager to DISABLED (/attention_manager/set_policy), so that it does not compete for the head."),
) -> None:
    """Run the gaze policy on ARI through ROS 1: ROS4HRI (REP-155) perception in, /look_at out.

    Subscribes to the tracked ids, /humans/voices/<id>/is_speaking, /humans/bodies/<id>/gesture, /humans/faces/<id>/expression and the ids' TF frames; publishes geometry_msgs/PointStamped on /look_at (ARI's gaze manager follows it), the decision as JSON on /rlbam/decision and the scene on /rlbam/scene. Every further option of python -m rlbam.runtime.ros_bridge (--entering-s, --leaving-s, --object-frame, --exit-after, ...; see its --help) is passed through. It must run under the Python that ROS 1 is built for; from another Python this prints the exact command to use.
    """
    import importlib.util
    import sys

    from rlbam.runtime import ros_bridge

    if not policy.is_file():
        _fail(f"--policy: no such file: {policy}")
    argv = ["--policy", str(policy.resolve())]
    for option, value, default in (("--tracked-topic", tracked_topic, "/humans/bodies/tracked"),
                                   ("--base-frame", base_frame, "base_link"), ("--rate", rate, 30.0)):
        if value != default:  # left out, a ROS parameter (_base_frame:=...) can still set it
            argv += [option, f"{value:g}" if isinstance(value, float) else value]
    if disable_attention_manager:
        argv.append("--disable-attention-manager")
    argv += list(ctx.args)
    if importlib.util.find_spec("rospy") is None:
        print(ros_bridge.not_ros_python_message(argv), file=sys.stderr)
        raise typer.Exit(code=2)
    raise typer.Exit(code=ros_bridge.main(argv))


_TRAIN_OPTIONS = {"method": "--method", "mode": "--mode", "seed": "--seed", "episodes": "--episodes",
                  "scenes": "--scenes", "backend": "--backend"}


@app.command("train")
def train_command(
    method: str = typer.Option("dql", "--method", help="Learner: dql (deep Q-learning, MLP 128-64 with replay and a target network), vql (tabular Q-learning) or mol (multi-objective Q-table over six objectives)."),
    mode: str = typer.Option("eps", "--mode", help="Exploration: eps (epsilon 1.0 -> 0.01, x0.995 per episode) or hab (habituation, Algorithm 1 with SPEC 6's corrections)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the run: the scene and initial-gaze draws, the initial weights, replay sampling, exploration and ties. The same seed gives the same run."),
    episodes: int = typer.Option(10_000, "--episodes", help="Training episodes (paper: 10,000)."),
    out: Path | None = typer.Option(None, "--out", help="Run folder to write agent.npz, run.json and, last, DONE (default: runs/METHOD-MODE-SEED)."),
    scenes: str = typer.Option("mix", "--scenes", help="Training scenes: mix (half the 51 test states, half simulator frames), test, sim."),
    backend: str = typer.Option("numpy", "--backend", help="DQL only: numpy (the fast path) or torch (the PyTorch reference); both compute the same updates."),
    evaluate: bool = typer.Option(True, "--evaluate/--no-evaluate", help="Score the trained agent greedily on the 51 test states x 20 iterations and store the scores in run.json."),
    force: bool = typer.Option(False, "--force", help="Replace a complete run already in --out."),
) -> None:
    """Train one run (method x mode x seed) and write its checkpoint and run record."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rlbam import training
    from rlbam.agents.dql import DQLConfig

    if method == "dql":
        try:
            agent_config = DQLConfig(backend=backend)  # its seed is set from --seed
        except ValueError as exc:
            _fail(_option_message(str(exc), _TRAIN_OPTIONS))
    else:
        agent_config = None
        if backend != "numpy":
            _fail(f"--backend: applies to --method dql only (got --backend {backend} with --method {method})")
    try:
        config = training.TrainConfig(method=method, mode=mode, seed=seed, episodes=episodes, scenes=scenes,
                                      agent=agent_config)
    except ValueError as exc:
        _fail(_option_message(str(exc), _TRAIN_OPTIONS))
    out = out if out is not None else Path("runs") / config.name
    if training.is_complete(out) and not force:
        _fail(f"--out: {out} already holds a complete run; pass --force to replace it")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _fail(f"--out: cannot create the folder {out} ({exc.strerror or exc})")

    columns = (
        TextColumn("[bold]{task.description}"), BarColumn(bar_width=8), MofNCompleteColumn(),
        TextColumn("{task.fields[rate]:.0f} ep/s"), TextColumn("eps {task.fields[epsilon]:.3f}"),
        TextColumn("resets {task.fields[resets]}"), TextColumn("success {task.fields[success]:.0%}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task(config.name, total=config.episodes, rate=0.0, epsilon=1.0, resets=0, success=0.0)

        def progress(p: training.Progress) -> None:
            if p.episode % 50 == 0 or p.episode == p.episodes:
                bar.update(task, completed=p.episode, rate=p.episode / max(p.elapsed, 1e-9),
                           epsilon=p.epsilon, resets=p.reset_episodes, success=p.recent_success)

        try:
            result = training.train_and_save(config, out, progress, evaluate=evaluate)
        except OSError as exc:
            _fail(f"--out: cannot write {out} ({exc.strerror or exc})")
    t, timing = result.totals, result.timing
    table = Table(title=f"{config.name}: {t['episodes']} episodes, {t['steps']} env steps")
    table.add_column("what")
    table.add_column("value", justify="right")
    table.add_row("wall time", f"{timing['wall_time_s']:.1f} s ({timing['steps_per_s']:.0f} steps/s, {timing['episodes_per_s']:.0f} episodes/s)")
    table.add_row("peak memory", f"{timing['peak_memory_mb']:.0f} MB")
    table.add_row("training success (last 100)", f"{t['recent_success_rate']:.1%}")
    table.add_row("mean steps per episode", f"{t['mean_steps']:.2f}")
    table.add_row("habituation resets (episodes)", f"{t['reset_episodes']} (test states {t['reset_episodes_test']}, fresh scenes {t['reset_episodes_sim']})")
    table.add_row("final epsilon", f"{t['final_epsilon']:.4f}")
    if result.evaluation is not None:
        o = result.evaluation["overall"]
        table.add_row("first-gaze accuracy (51 test states x 20)", f"{o['first_gaze_accuracy']:.1%}")
        table.add_row("success rate / stuck", f"{o['success_rate']:.1%} / {o['stuck']}")
    console.print(table)
    console.print(f"wrote {out / training.CHECKPOINT_FILE}, {out / training.RECORD_FILE}, {out / training.DONE_FILE}")


def _with_default(option, default, note: str):
    """A shared option declaration with another default and a note added to its help."""
    import copy

    changed = copy.copy(option)
    changed.default = default
    changed.help = f"{option.help} {note}"
    return changed


_VALIDATE_NOISE_NOTE = "validate's default: {value:g} (our Kinect-like level); 0 turns the source off. --policy only."
_VALIDATE_OPTIONS = {"min_confidence": "--min-confidence", "min_margin": "--min-margin", "initial_gaze": "--initial-gaze",
                     "seed": "--seed"}


def _print_validation(analysis: dict, gap: dict | None) -> None:
    from rlbam import validation as v

    def table(title: str, headers: list[str], rows: list[list[str]], paper_from: int | None = None) -> None:
        t = Table(title=title)
        for i, h in enumerate(headers):
            t.add_column(h, justify="left" if i == 0 or h.startswith(("What", "our counterpart")) else "right",
                         style="dim" if paper_from is not None and i >= paper_from else None,
                         overflow="fold")
        for row in rows:
            t.add_row(*row)
        console.print(t)

    table("Table VI: accuracy by state category (Wilson 95 % CI), beside the paper's", v.TABLE_VI_HEADERS,
          v.table_vi_rows(analysis), paper_from=5)
    table("Table VII: per-class metrics, beside the paper's (its experimenter k = our person k)", v.TABLE_VII_HEADERS,
          v.table_vii_rows(analysis), paper_from=6)
    table("Confidence: correct vs incorrect decisions, beside the paper's (Sec. VI.C)", ["metric", "ours", "paper"],
          v.confidence_rows(analysis), paper_from=2)
    table("The oversight flag as an error detector (the paper gives no figures for it)", ["metric", "ours"],
          v.oversight_rows(analysis))
    notes = analysis["notes"] + analysis["table_vii"]["notes"] + analysis["confidence"]["notes"] + analysis["oversight"]["notes"]
    for note in notes:
        console.print(f"[yellow]note:[/yellow] {note}")
    if gap is not None:
        table(f"Sim-to-real gap: the same {gap['n']} true trials through each perception setting", v.GAP_HEADERS[:-1],
              v.gap_rows(gap, details=False))
        table("The gap decomposed, beside the paper's 2.5 / 1.5 / 0.9 points", v.ATTRIBUTION_HEADERS[:-1],
              v.attribution_rows(gap, details=False))
        m = gap["mapping"]
        console.print(f"[bold]sensor noise[/bold] = {m['sensor_noise']}\n[bold]distribution shift[/bold] = "
                      f"{m['distribution_shift']}\n[bold]policy limitations[/bold] = {m['policy_limitations']}")


@app.command("validate")
def validate_command(
    policy: Path | None = typer.Option(None, "--policy", metavar="POLICY.npz", help="Validate this exported gaze policy (rlbam-mlp-policy/1) on the paper's 448 simulated trials."),
    trials: Path | None = typer.Option(None, "--trials", metavar="TRIALS.jsonl", help="Score a lab's own logged robot trials instead: one JSON object per line with target, confidence, margin and the annotated truth (see the README, \"Validating on a robot\")."),
    seed: int = typer.Option(0, "--seed", help="--policy: seed of the trial draws, the perception noise and the initial gazes; the same seed gives the same trials."),
    out: Path = typer.Option(Path("validation"), "--out", help="Folder for report.md, report.html, validation.json, fig8.png (and, with --policy, trials.jsonl: the scored trials in the --trials format)."),
    miss_rate: float | None = _with_default(_MISS_RATE_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=0.03)),
    distance_sigma: float | None = _with_default(_DISTANCE_SIGMA_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=0.15)),
    activity_confusion: float | None = _with_default(_ACTIVITY_CONFUSION_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=0.05)),
    orientation_sigma: float | None = _with_default(_ORIENTATION_SIGMA_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=15)),
    no_gap: bool = typer.Option(False, "--no-gap", help="--policy: skip the sim-to-real gap decomposition (the trials again noise-free, per noise source, all sources)."),
    initial_gaze: str = typer.Option("random", "--initial-gaze", help="--policy: the robot's gaze before each decision: random (uniform over the 8 targets, seeded, as in training) or environment (the runtime's start-up gaze)."),
    min_confidence: float = typer.Option(0.60, "--min-confidence", help="Oversight flag when the softmax confidence is below this (paper Sec. VI.C: 0.60); --trials: for lines without an oversight field."),
    min_margin: float = typer.Option(1.5, "--min-margin", help="Oversight flag when the Q-margin is below this (paper: 1.5); --trials: for lines without an oversight field."),
    skip_malformed: bool = typer.Option(False, "--skip-malformed", help="--trials: skip malformed lines with a warning each, instead of rejecting the file (the default: a thinned set would bias the score)."),
) -> None:
    """Run the paper's real-world validation protocol (Sec. VI.C): Table VI, Table VII, Fig. 8, the confidence analysis and the sim-to-real gap, beside the paper's numbers.

    With --policy: 448 trials drawn from the simulator (1 person 112, 2 persons 157, 3 persons 112, nobody 67), the ground truth the EA argmax of the true scene, the decision the policy's on the scene as perceived through the perception-noise options (default: our Kinect-like levels), one decision per trial through the robot's GazeDecider; then, unless --no-gap, the same trials noise-free, with each noise source alone and with all, to decompose the accuracy lost beside the paper's 2.5 / 1.5 / 0.9 points.

    With --trials: the same analysis of a lab's own logged robot decisions and annotated ground truth; a malformed line is reported with its line number and field.

    Writes report.md, a self-contained report.html, validation.json and fig8.png to --out.
    """
    from dataclasses import replace

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rlbam import validation as v
    from rlbam.runtime.decision import OversightConfig

    if (policy is None) == (trials is None):
        _fail("give exactly one of --policy POLICY.npz (simulated trials) and --trials TRIALS.jsonl (a lab's logged trials)")
    try:
        oversight = OversightConfig(min_confidence, min_margin)
    except ValueError as exc:
        _fail(_option_message(str(exc), _VALIDATE_OPTIONS))
    if trials is not None:
        given = [opt for opt, value, default in (
            ("--seed", seed, 0), ("--miss-rate", miss_rate, None), ("--distance-sigma", distance_sigma, None),
            ("--activity-confusion", activity_confusion, None), ("--orientation-sigma", orientation_sigma, None),
            ("--no-gap", no_gap, False), ("--initial-gaze", initial_gaze, "random")) if value != default]
        if given:
            _fail(f"{given[0]}: applies to --policy only (the trials of --trials are already decided)")
        if not trials.is_file():
            _fail(f"--trials: no such file: {trials}")
        import warnings

        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                results = v.load_trials_jsonl(trials, skip_malformed=skip_malformed, oversight=oversight)
            with_warnings = [str(w.message) for w in caught]
        except v.TrialsFileError as exc:
            _fail(f"--trials: {exc}\n(fix the lines, or pass --skip-malformed to score the rest)")
        except OSError as exc:
            _fail(f"--trials: cannot read {trials} ({exc.strerror or exc})")
        for message in with_warnings:
            console.print(f"[yellow]warning:[/yellow] {message}")
        if not results:
            _fail(f"--trials: {trials} holds no trials")
        analysis = v.analyse(results)
        _print_validation(analysis, None)
        try:
            md, html = v.write_validation_report(out, analysis, None, None, source=str(trials))
        except OSError as exc:
            _fail(f"--out: cannot write {out} ({exc.strerror or exc})")
        console.print(f"{len(results)} trials from {trials}; wrote {md}, {html}, {out / 'validation.json'}, {out / 'fig8.png'}")
        return
    if skip_malformed:
        _fail("--skip-malformed: applies to --trials only")
    from rlbam.observation import OBS_DIM
    from rlbam.policy_file import MLPPolicy

    defaults = v.DEFAULT_NOISE
    try:
        noise = _perception_noise(
            defaults.miss_rate if miss_rate is None else miss_rate,
            defaults.distance_sigma_m if distance_sigma is None else distance_sigma,
            defaults.activity_confusion if activity_confusion is None else activity_confusion,
            defaults.orientation_sigma_deg if orientation_sigma is None else orientation_sigma,
        )
        config = v.ValidationConfig(noise=noise, seed=seed, min_confidence=min_confidence, min_margin=min_margin,
                                    initial_gaze=initial_gaze)
    except ValueError as exc:
        _fail(_option_message(str(exc), _VALIDATE_OPTIONS))
    try:
        gaze_policy = MLPPolicy.load(policy)
    except Exception as exc:  # noqa: BLE001 - a bad file in any way is an option error
        _fail(f"--policy: cannot load {policy} ({getattr(exc, 'strerror', None) or exc})")
    if gaze_policy.obs_dim != OBS_DIM:
        _fail(f"--policy: {policy} takes {gaze_policy.obs_dim} inputs; the observation has {OBS_DIM}")
    settings = 0 if no_gap else len(v.gap_settings(config.noise))
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task("validation trials", total=config.n_trials * (2 + settings))
        done = v.validate(gaze_policy, config, gap=not no_gap, progress=lambda n: bar.advance(task, n))
    analysis, gap = done["analysis"], done["gap"]
    console.print(f"{config.n_trials} trials, perception noise: {config.noise.describe()}, seed {seed}, initial gaze {initial_gaze}")
    _print_validation(analysis, gap)
    try:
        md, html = v.write_validation_report(out, analysis, gap, config, source=str(policy))
        v.write_trials_jsonl(done["results"], out / "trials.jsonl")
    except OSError as exc:
        _fail(f"--out: cannot write {out} ({exc.strerror or exc})")
    console.print(f"wrote {md}, {html}, {out / 'validation.json'}, {out / 'fig8.png'}, {out / 'trials.jsonl'}")


def _parse_list(text: str | None, what: str) -> tuple[str, ...] | None:
    if text is None:
        return None
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _parse_seeds(text: str | None) -> tuple[int, ...] | None:
    """``0-8``, ``0,1,5`` or ``3`` (a count: seeds 0..2 for ``3``? no: a single list item)."""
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


def _write_study_report(study_dir: Path) -> tuple[Path, Path]:
    from rlbam.study.report import write_report
    from rlbam.study.runner import BASELINES_FILE, load_study

    config, _, runs = load_study(study_dir)
    baselines_path = study_dir / BASELINES_FILE
    base = json.loads(baselines_path.read_text())["policies"] if baselines_path.exists() else None
    return write_report(study_dir, runs, base, config.to_dict())


@app.command("study")
def study_command(
    scale: str = typer.Option("paper", "--scale", help="paper: 3 methods x 2 modes x 9 seeds, 10,000 episodes, 51 x 20 test episodes (the paper's study); quick: every cell, 3 seeds, fewer episodes (about a minute)."),
    config_file: Path | None = typer.Option(None, "--config", metavar="STUDY.toml", help="A TOML file with any study, env, exploration or learner setting (see rlbam.study.grid); flags win over it."),
    methods: str | None = typer.Option(None, "--methods", help="Comma-separated subset of dql,vql,mol."),
    modes: str | None = typer.Option(None, "--modes", help="Comma-separated subset of eps,hab."),
    seeds: str | None = typer.Option(None, "--seeds", help="Seeds as a range or list: 0-8, 0,1,2."),
    episodes: int | None = typer.Option(None, "--episodes", help="Training episodes per run (paper: 10,000)."),
    out: Path | None = typer.Option(None, "--out", help="Study directory (default: studies/SCALE). Re-running the same command there resumes: finished runs are kept, only the others run."),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default: every core), one thread each."),
    backend: str = typer.Option("local", "--backend", help="local (worker processes on this machine) or ray (a Ray cluster; pip install -e '.[ray]')."),
    address: str | None = typer.Option(None, "--address", help="--backend ray: the address of an existing cluster (default: start a local one)."),
    report: bool = typer.Option(True, "--report/--no-report", help="Write report.md and report.html when the runs are done."),
) -> None:
    """Run the 54-run ablation (methods x modes x seeds), its baselines, statistics, figures and report; resumable."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from rlbam.atomic_io import write_json
    from rlbam.evaluation import baselines as run_baselines
    from rlbam.study.grid import build_config
    from rlbam.study.runner import BASELINES_FILE, run_study

    try:
        config = build_config(scale, config_file, methods=_parse_list(methods, "methods"),
                              modes=_parse_list(modes, "modes"), seeds=_parse_seeds(seeds), episodes=episodes)
    except (ValueError, OSError) as exc:
        _fail(str(exc))
    study_dir = out or Path("studies") / scale
    n = len(config.methods) * len(config.modes) * len(config.seeds)
    console.print(f"study: {n} runs ({', '.join(config.methods)} x {', '.join(config.modes)} x {len(config.seeds)} seeds), "
                  f"{config.episodes:,} episodes each, into {study_dir}")
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("ETA"), TimeRemainingColumn())
    with Progress(*columns, console=console) as bar:
        task = bar.add_task("runs", total=n)

        def show(p) -> None:
            bar.update(task, completed=p.done,
                       description=f"runs: {p.done} done ({p.skipped} from before), {p.running} running, {p.left} left")

        try:
            run_study(config, study_dir, workers=workers, backend=backend, address=address, progress=show)
        except (ValueError, RuntimeError) as exc:
            _fail(str(exc))
    with console.status("baselines"):
        base = run_baselines(iterations=config.iterations, seed=0, heldout=config.heldout)
        write_json(study_dir / BASELINES_FILE, base)
    if report:
        with console.status("statistics, figures, report"):
            md, html = _write_study_report(study_dir)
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
    console.print(f"report: {html} (and {md.name})")


_EVAL_ROWS = (
    ("first_gaze_accuracy", "first-gaze accuracy", "{:.1%}"), ("success_rate", "success rate", "{:.1%}"),
    ("stuck", "stuck episodes", "{}"), ("avg_steps", "avg steps to goal", "{:.2f}"),
    ("efficiency", "efficiency", "{:.3f}"), ("confidence", "softmax confidence", "{:.3f}"),
    ("q_margin", "Q-margin", "{:.2f}"), ("certainty", "action certainty", "{:.3f}"),
    ("normalised_reward", "normalised reward", "{:.3f}"), ("transfer_score", "transfer score", "{:.3f}"),
)


def _fmt(value, pattern: str) -> str:
    return "-" if value is None else pattern.format(value)


@app.command("evaluate")
def evaluate_command(
    run: Path = typer.Argument(..., metavar="RUN", help="A run directory (rlbam train --out) or an agent checkpoint (.npz, e.g. a study's agents/*.npz)."),
    iterations: int = typer.Option(20, min=1, help="Passes over the 51 test states (paper: 20 = 1,020 episodes)."),
    seed: int = typer.Option(0, help="Seed of the initial gazes (and of the held-out scenes)."),
    heldout: int = typer.Option(1020, min=0, help="Fresh simulator frames never trained on, for generalisation (those with somebody present); 0 skips."),
    out: Path | None = typer.Option(None, "--out", help="Where to write the evaluation as JSON (default: RUN/evaluation.json, or beside the checkpoint)."),
) -> None:
    """Score a trained agent greedily (SPEC 5): success, first gaze, steps, confidence, margin, certainty, transfer; per category; generalisation."""
    from rlbam.atomic_io import write_json
    from rlbam.evaluation import evaluate
    from rlbam.export import load_checkpoint, resolve_checkpoint

    try:
        checkpoint = resolve_checkpoint(run)
        agent = load_checkpoint(checkpoint)
    except (FileNotFoundError, ValueError) as exc:
        _fail(str(exc))
    with console.status(f"evaluating {agent.name} on {51 * iterations} test episodes and {heldout} fresh scenes"):
        result = evaluate(agent, iterations=iterations, seed=seed, heldout=heldout)
    table = Table(title=f"{agent.name.upper()} from {checkpoint} (51 test states x {iterations}, greedy)")
    table.add_column("metric")
    table.add_column("test states", justify="right")
    if heldout:
        table.add_column("fresh scenes", justify="right")
    gen = result.get("generalisation") or {}
    for key, label, pattern in _EVAL_ROWS:
        row = [label, _fmt(result["overall"].get(key), pattern)]
        if heldout:
            row.append(_fmt(gen.get(key), pattern))
        table.add_row(*row)
    console.print(table)
    by = Table(title="First-gaze accuracy per category (test states)")
    by.add_column("category")
    by.add_column("first gaze", justify="right")
    by.add_column("stuck", justify="right")
    for group, label in (("by_persons", "persons: "), ("by_decided_by", "decided by: ")):
        for cat, rates in result[group].items():
            by.add_row(label + cat, f"{rates['first_gaze_accuracy']:.1%}", str(rates["stuck"]))
    console.print(by)
    result.pop("per_state", None)
    target = out or (run / "evaluation.json" if run.is_dir() else checkpoint.with_suffix(".evaluation.json"))
    write_json(target, result)
    console.print(f"wrote {target}")


@app.command("export")
def export_command(
    run: Path = typer.Argument(..., metavar="RUN", help="A DQL run directory (rlbam train --out) or a DQL agent checkpoint (.npz)."),
    out: Path = typer.Option(Path("policy.npz"), "--out", help="The robot's policy file: the network's weights, run by numpy alone (rlbam run, rlbam ros)."),
    onnx: Path | None = typer.Option(None, "--onnx", help="Also write the network as ONNX (input obs (batch, 131), output q (batch, 8)); needs the onnx extra."),
) -> None:
    """Export a trained DQL for the robot: a numpy weights file (no torch there), ONNX as an option."""
    from rlbam.export import export_numpy, export_onnx, load_checkpoint, resolve_checkpoint

    try:
        agent = load_checkpoint(resolve_checkpoint(run))
        console.print(f"wrote {export_numpy(agent, out)}")
        if onnx is not None:
            console.print(f"wrote {export_onnx(agent, onnx)}")
    except (FileNotFoundError, ValueError) as exc:
        _fail(str(exc))
    except ImportError as exc:
        _fail(f"--onnx: {exc.name or 'onnx'} is not installed (pip install -e '.[onnx]')")


if __name__ == "__main__":
    app()
