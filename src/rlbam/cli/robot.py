"""Commands for the robot: the 30 Hz runtime, the ROS 1 bridge, the validation protocol."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import typer
from rich.markup import escape

from rlbam.cli.common import (
    bar_column,
    new_table,
    make_console,
    ACTIVITY_CONFUSION_OPTION,
    DISTANCE_SIGMA_OPTION,
    MISS_RATE_OPTION,
    ORIENTATION_SIGMA_OPTION,
    PERSONS_OPTION,
    SEED_OPTION,
    exit_error,
    option_message,
    out_error,
    perception_noise,
    require_kind,
    with_default,
    app,
    console,
)
from rlbam.files.jsonio import MAX_LINE_BYTES
from rlbam.runtime.core import CoreConfig
from rlbam.runtime.decision import MIN_CONFIDENCE, MIN_MARGIN
from rlbam.runtime.ros.options import PARAM_DEFAULTS as _ROS_DEFAULTS
from rlbam.runtime.sources import MAX_GAP_S as _MAX_GAP_S
from rlbam.runtime.stability import CueFilterConfig, StabilityConfig

# The runtime's own defaults (one home each): rlbam run starts where the ROS node does.
_STABILITY, _CUE_FILTER = StabilityConfig(), CueFilterConfig()

def _shared_option(name: str) -> Any:
    """A setting of rlbam.runtime.option_table: run, ros and gaze.launch share its name and default."""
    from rlbam.runtime.option_table import shared

    opt = shared(name)
    if opt.default is True:
        return typer.Option(True, f"{opt.flag}/--no-{opt.flag[2:]}", help=opt.help)
    alias = f" (also {opt.old_run_name}, its former name)" if opt.old_run_name else ""
    return typer.Option(opt.default, *opt.run_flags(), help=opt.help + alias)


_RUN_OPTIONS = {
    "rate_hz": "--rate",
    "stale_after_s": "--stale-s",
    "min_confidence": "--min-confidence",
    "min_margin": "--min-margin",
    "scan_period_s": "--scan-period-s",
    "scan_amplitude_deg": "--scan-amplitude-deg",
    "duration_s": "--seconds",
    "min_dwell_s": "--dwell-s",
    "confirm_ticks": "--confirm-ticks",
    "switch_margin": "--switch-margin",
    "cut_window_s": "--cut-window-s",
    "confirm_frames": "--confirm-frames",
    "position_alpha": "--smoothing",
    "coast_frames": "--coast-frames",
}
_SIM_SOURCE_OPTIONS = {"scenario": "--source", "seconds": "--seconds", "seed": "--seed", "n_persons": "--persons",
                       "max_persons": "--policy"}
_stderr = make_console(stderr=True)


def _run_fail(message: str) -> NoReturn:
    # `run` writes decisions to stdout, so its errors go to stderr.
    _stderr.print(f"[red]error:[/red] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


_PROFILE_CHECK_HELP = ("Check the policy's saliency profile: paper or a TOML file. The runtime scores and encodes "
                       "scenes with the profile stored in the policy file; another one is refused unless "
                       "--allow-profile-mismatch.")
_ALLOW_MISMATCH_HELP = "Run with --profile although the policy was trained with another profile (its scenes are then encoded with tables it never learnt)."


def _load_policy(path: Path, fail: Callable[[str], NoReturn], profile: str | None = None,
                 allow_mismatch: bool = False) -> Any:
    """The exported policy file (the paper's MLP or the set network, docs/design.md#crowds-beyond-six),
    or an error naming --policy (a bad file in any way is an option error).

    The policy's own profile (its meta record) is what it runs with; ``profile`` (--profile)
    must have the same tables unless ``allow_mismatch``, and then replaces it.
    """
    from rlbam.world.observation import OBS_DIM
    from rlbam.agents.policy_file import MLPPolicy, load_policy
    from rlbam.world.profile_file import META_KEY, check_profile, profile_of

    require_kind(path, "policy", ("policy",), "--policy", fail)
    try:
        policy = load_policy(path)
    except Exception as exc:  # noqa: BLE001
        fail(f"--policy: cannot load {path} ({getattr(exc, 'strerror', None) or exc})")
    if isinstance(policy, MLPPolicy) and policy.obs_dim != OBS_DIM:
        fail(f"--policy: {path} takes {policy.obs_dim} inputs; the observation has {OBS_DIM}")
    try:
        own = profile_of(policy)
        given = None
        if profile is not None:
            from rlbam.world.profile_file import resolve_profile

            given = resolve_profile(profile)
        chosen = check_profile(own, given, allow_mismatch)
    except ValueError as exc:
        message = str(exc)
        fail(message if message.startswith("--profile") else f"--profile: {message}")
    policy.meta[META_KEY] = chosen.to_dict()  # what the runtime encodes and scores with
    return policy


def _same_file(a: object, b: object) -> bool:
    import os

    try:
        return b is not None and os.path.samefile(str(a), str(b))
    except OSError:  # one of them does not exist (yet): not the same file
        return False


def _print_run_stats(stats, config, log: Path | None) -> None:
    def ms(summary: dict) -> str:
        return " / ".join("-" if summary[k] is None else f"{summary[k]:.3f}" for k in ("p50", "p99", "max"))

    table = new_table(title="rlbam run" + (" (lockstep)" if config.lockstep else f" at {config.rate_hz:g} Hz"))
    table.add_column("what")
    table.add_column("value", justify="right")
    d = stats.decisions
    table.add_row("ticks (decisions)", str(stats.ticks))
    table.add_row("  from the policy", str(d.get("policy", 0)))
    table.add_row("  held by the stability rule", str(d.get("hold", 0)))
    table.add_row("  empty scene -> scanning", str(d.get("empty", 0)))
    table.add_row("  stale perception -> scanning", str(d.get("stale", 0)))
    if d.get("invalid_q", 0):
        table.add_row("  non-finite Q-values -> scanning, flagged", str(d["invalid_q"]))
    minutes = (stats.ticks / config.rate_hz if config.lockstep else stats.elapsed_s) / 60.0
    table.add_row("target switches", f"{stats.switches} ({stats.switches / minutes:.1f}/min)" if minutes > 0 else str(stats.switches))
    table.add_row("oversight flags", f"{stats.oversight_flags} (confidence < {config.min_confidence:g} or margin < {config.min_margin:g})")
    table.add_row("frames received", str(stats.frames))
    table.add_row("frames skipped (bad)", str(stats.skipped_frames))
    table.add_row("frames dropped (superseded)", str(stats.dropped_frames))
    if stats.gaps_shortened:
        table.add_row("replay pauses shortened", f"{stats.gaps_shortened} (longer than --max-gap)")
    for what, lost, error in (("decision lines lost (--sink)", stats.sink_lost, stats.sink_error),
                              ("log lines lost (--log)", stats.log_lost, stats.log_error)):
        if lost:
            table.add_row(what, f"{lost} ({error})")
    table.add_row("decision latency p50 / p99 / max", ms(stats.latency_ms) + " ms")
    if not config.lockstep:
        table.add_row("loop jitter p50 / p99 / max", ms(stats.jitter_ms) + " ms")
        table.add_row("deadline misses", f"{stats.deadline_misses} ({stats.slots_skipped} slots skipped)")
    table.add_row("elapsed", f"{stats.elapsed_s:.3f} s" + (f" (stopped by {stats.stopped_by})" if stats.interrupted else "")
                  + (" (decision reader went away)" if stats.sink_closed else ""))
    _stderr.print(table)
    for frame in stats.first_skipped:
        _stderr.print(f"skipped line {frame.line}: {frame.field}: {frame.reason} (got {frame.value})", markup=False, highlight=False)
    if stats.skipped_frames > len(stats.first_skipped):
        _stderr.print(f"... {stats.skipped_frames - len(stats.first_skipped)} more skipped frames"
                      + (f"; all are in {log}" if log else "; --log records them all"))


@app.command("run")
def run_command(
    policy: Path = typer.Option(..., "--policy", metavar="POLICY.npz", help="The exported gaze policy, run with numpy alone: the paper's MLP (rlbam-mlp-policy/1) or the set network (rlbam-set-policy/1, up to its N persons per scene; docs/design.md#crowds-beyond-six)."),
    source: str = typer.Option(..., "--source", metavar="SOURCE", help="Perception: sim:SCENARIO (the simulator through the noise options), a .jsonl file (replayed at its frames' timestamps; --lockstep: every frame at once) or - for stdin (live: the newest frame counts)."),
    sink: str = typer.Option("-", "--sink", metavar="SINK", help="Where the decisions go, one JSON line each, flushed: - for stdout, or a file path."),
    rate: float = _shared_option("rate"),
    lockstep: bool = typer.Option(False, "--lockstep", help="One decision per good frame, in order, as fast as possible (replaying logged streams, tests); no clock and no staleness."),
    stale_after: float = _shared_option("stale_s"),
    min_confidence: float = _shared_option("min_confidence"),
    min_margin: float = _shared_option("min_margin"),
    scan_period: float = _shared_option("scan_period_s"),
    scan_amplitude: float = _shared_option("scan_amplitude_deg"),
    log: Path | None = typer.Option(None, "--log", help="Run log (JSON lines): every decision with its latency, every skipped frame (line, field, value, reason), the stats."),
    seconds: float | None = typer.Option(None, "--seconds", help="Fixed rate: stop after S seconds. sim: sources: also the length of the simulated stream (default 10)."),
    follow: bool = typer.Option(False, "--follow", help="A .jsonl file that is still being written: read it live, like tail -f (stop with Ctrl-C or --seconds)."),
    profile: str | None = typer.Option(None, "--profile", metavar="paper|FILE.toml", help=_PROFILE_CHECK_HELP),
    allow_profile_mismatch: bool = typer.Option(False, "--allow-profile-mismatch", help=_ALLOW_MISMATCH_HELP),
    steady: bool = _shared_option("steady"),
    dwell: float = _shared_option("dwell_s"),
    confirm_ticks: int = _shared_option("confirm_ticks"),
    switch_margin: float = _shared_option("switch_margin"),
    cut_window: float = _shared_option("cut_window_s"),
    confirm_frames: int = _shared_option("confirm_frames"),
    smoothing: float = _shared_option("smoothing"),
    coast_frames: int = _shared_option("coast_frames"),
    max_gap: float = typer.Option(_MAX_GAP_S, "--max-gap", help="Replaying a file: a pause between two frames longer than this many seconds is shortened to it and logged (a frame stamped far ahead cannot stall the replay)."),
    max_line_bytes: int = typer.Option(MAX_LINE_BYTES, "--max-line-bytes", help="A JSON-lines source line longer than this is skipped (counted, logged) without being held in memory; the stream goes on."),
    view: bool = typer.Option(False, "--view", help="Serve the live view on http://127.0.0.1:PORT/: the room from above, live (persons with slot, cue and EA, the proxemic zones, the object, the chosen target, the proposal while held, stale and oversight states; with a sim: source the true target and a running accuracy). It never slows the loop: a slow browser misses frames (docs/robot.md)."),
    view_port: int = typer.Option(8765, "--view-port", help="--view: the port on 127.0.0.1 (0: any free port; the URL is printed)."),
    seed: int = SEED_OPTION,
    persons: int | None = PERSONS_OPTION,
    miss_rate: float = MISS_RATE_OPTION,
    distance_sigma: float = DISTANCE_SIGMA_OPTION,
    activity_confusion: float = ACTIVITY_CONFUSION_OPTION,
    orientation_sigma: float = ORIENTATION_SIGMA_OPTION,
) -> None:
    """Run the 30 Hz gaze runtime on the robot: perceived scenes in, one gaze decision (JSON line) per tick out.

    Every tick takes the newest perceived scene, filters each person's cues (--confirm-frames, --smoothing, --coast-frames) and asks the policy for a target; the gaze stability rule keeps the current target until a challenger wins (--dwell-s, --confirm-ticks, --switch-margin), unless a person enters or starts to speak (--cut-window-s). These settings have the same names and defaults in rlbam ros and gaze.launch. The same decision core runs in the ROS node (docs/design.md#gaze-stability). A decision carries t, target, action, look_at (x, y, z in the robot frame, metres), confidence (softmax at the target), margin (best minus second-best Q), oversight (true when confidence < --min-confidence or margin < --min-margin), proposal (the policy's own choice) and source: "policy", "hold" (the rule kept the current target), or "empty" (nobody present) or "stale" (no frame for --stale-s seconds), when the robot scans the room instead.

    Bad input lines are skipped, counted and logged (line number, field, value, reason); the run never stops on them. The seed, person and noise options apply to sim: sources only. At the end the run's statistics go to stderr: decisions per source, oversight flags, skipped frames, decision latency, loop jitter and deadline misses.
    """
    import math

    from rlbam.runtime.loop import RuntimeConfig, run
    from rlbam.runtime.sinks import JsonlSink, RunLog
    from rlbam.runtime.sources import JsonlSource, SimulatorSource
    from rlbam.runtime.stability import NO_FILTER, OFF, CueFilterConfig, StabilityConfig

    try:
        stability = StabilityConfig(min_dwell_s=dwell, confirm_ticks=confirm_ticks, cut_window_s=cut_window,
                                    switch_margin=switch_margin if switch_margin > 0 else math.inf)
        cue_filter = CueFilterConfig(confirm_frames=confirm_frames, position_alpha=smoothing, coast_frames=coast_frames)
        config = RuntimeConfig(rate_hz=rate, stale_after_s=stale_after, min_confidence=min_confidence,
                               min_margin=min_margin, scan_period_s=scan_period,
                               scan_amplitude_deg=scan_amplitude, lockstep=lockstep,
                               duration_s=None if lockstep else seconds,
                               stability=stability if steady else OFF, cue_filter=cue_filter if steady else NO_FILTER)
    except ValueError as exc:
        _run_fail(option_message(str(exc), _RUN_OPTIONS))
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
    for option, target in (("--sink", sink), ("--log", log)):
        if target is not None and str(target) != "-" and _same_file(target, source if not is_sim else None):
            _run_fail(f"{option}: {target} is the --source file; writing it would destroy the input")
    if log is not None and sink != "-" and (Path(sink).resolve() == log.resolve() or _same_file(sink, log)):
        _run_fail(f"--log: {log} is the --sink file; the decisions and the log would overwrite each other (give two files)")
    gaze_policy = _load_policy(policy, _run_fail, profile, allow_profile_mismatch)
    from rlbam.world.scene import MAX_PERSONS

    max_persons = int(getattr(gaze_policy, "max_persons", MAX_PERSONS))  # a set network's N
    if source == "sim:crowd" and max_persons <= MAX_PERSONS:
        _run_fail(f"--source: sim:crowd has more than {MAX_PERSONS} persons; {policy} takes at most {max_persons} "
                  "(export a set-network run: docs/design.md#crowds-beyond-six)")
    src: Any  # a Source (rlbam.runtime.sources), wrapped below for the live view
    out: Any  # a sink, likewise
    if is_sim:
        try:
            noise = perception_noise(miss_rate, distance_sigma, activity_confusion, orientation_sigma)
            src = SimulatorSource(source[len("sim:"):], 10.0 if seconds is None else seconds, seed, noise, persons,
                                  max_persons=max_persons if source == "sim:crowd" else None)
        except ValueError as exc:
            _run_fail(option_message(str(exc), _SIM_SOURCE_OPTIONS))
    else:
        if source != "-" and not Path(source).is_file():
            _run_fail(f"--source: {source!r} is neither sim:SCENARIO, - (stdin) nor an existing file")
        try:
            src = JsonlSource(source, follow=follow, max_line_bytes=max_line_bytes, max_gap_s=max_gap,
                              max_persons=max_persons)
        except OSError as exc:
            _run_fail(f"--source: cannot read {source} ({exc.strerror or exc})")
        except ValueError as exc:
            _run_fail(option_message(str(exc), {"max_line_bytes": "--max-line-bytes", "max_gap_s": "--max-gap"}))
    try:
        out = JsonlSink(sink)
    except OSError as exc:
        _run_fail(out_error("--sink", sink, exc))
    try:
        run_log = RunLog(log) if log is not None else None
    except OSError as exc:
        out.close()
        _run_fail(out_error("--log", log, exc))
    live = None
    if view:
        if not 0 <= view_port <= 65535:
            _run_fail(f"--view-port: must be 0..65535 (got {view_port})")
        from rlbam.world.profile_file import profile_of
        from rlbam.runtime.live_view import LiveView, ViewSink, ViewSource

        try:
            live = LiveView(view_port).start()
        except OSError as exc:
            out.close()
            _run_fail(f"--view-port: {exc} (pick another with --view-port, or 0 for any free port)")
        truth_of = None
        if is_sim:  # the simulator's true scenes, frame for frame with the perceived ones
            from rlbam.world.saliency import ground_truth
            from rlbam.world.scene import targets as _targets
            from rlbam.world.simulator import simulate

            view_profile = profile_of(gaze_policy)
            true = {s.t: s for s in simulate(source[len("sim:"):], 10.0 if seconds is None else seconds, seed,
                                              n_persons=persons, max_persons=max_persons if source == "sim:crowd" else None)}
            names = _targets(max_persons)

            def truth_of(t: float) -> str | None:
                scene = true.get(t)
                return None if scene is None else names[ground_truth(scene, view_profile)]
        src = ViewSource(src)
        out = ViewSink(out, live, src, truth_of, profile_of(gaze_policy))
        _stderr.print(f"live view: {live.url}", highlight=False)
    try:
        stats = run(gaze_policy, src, out, config, run_log, handle_signals=True)  # SIGTERM/SIGHUP stop it cleanly
    finally:
        src.close()
        out.close()
        if run_log is not None:
            run_log.close()
        if live is not None:
            live.close()
    if (out.broken or out.lost) and sink == "-":
        try:  # the reader of stdout went away: keep Python's exit flush from complaining
            import os
            import sys

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
    try:
        _print_run_stats(stats, config, log)
    except OSError:  # the terminal went away (SIGHUP): the stats are in the log
        pass


@app.command("ros", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def ros_command(
    ctx: typer.Context,
    policy: Path = typer.Option(..., "--policy", metavar="POLICY.npz", help="The exported gaze policy: rlbam-mlp-policy/1, or rlbam-set-policy/1 (the set network; the tracker then gives up to its N ids a slot: docs/design.md#crowds-beyond-six)."),
    tracked_topic: str = typer.Option(_ROS_DEFAULTS["tracked_topic"], "--tracked-topic", help="hri_msgs/IdsList of the tracked ids: /humans/bodies/tracked (TF body_<id>) or /humans/persons/tracked (TF person_<id>)."),
    base_frame: str = typer.Option(_ROS_DEFAULTS["base_frame"], "--base-frame", help="The robot frame that positions are looked up in, and the frame of /look_at."),
    rate: float = typer.Option(_ROS_DEFAULTS["rate"], "--rate", help="Decisions per second (paper: 30 Hz)."),
    disable_attention_manager: bool = typer.Option(False, "--disable-attention-manager", help="First set ARI's attention manager to DISABLED (/attention_manager/set_policy), so that it does not compete for the head."),
    profile: str | None = typer.Option(None, "--profile", metavar="paper|FILE.toml", help=_PROFILE_CHECK_HELP + " The node runs with the profile stored in the policy file it is given."),
    allow_profile_mismatch: bool = typer.Option(False, "--allow-profile-mismatch", help=_ALLOW_MISMATCH_HELP + " The node is given a copy of the policy file that carries --profile (written to the temp folder)."),
) -> None:
    """Run the gaze policy on ARI through ROS 1: ROS4HRI (REP-155) perception in, /look_at out.

    Subscribes to the tracked ids, /humans/voices/<id>/is_speaking, /humans/bodies/<id>/gesture, /humans/faces/<id>/expression and the ids' TF frames; publishes geometry_msgs/PointStamped on /look_at (ARI's gaze manager follows it), the decision record as JSON on /rlbam/decision, the scene on /rlbam/world/scene and RViz markers on /rlbam/markers. Each tick goes through the decision core of rlbam run (stale after 0.5 s without perception, the cue filter, gaze stability, oversight; docs/design.md#gaze-stability); statistics go to rosout every 10 s and at shutdown. Also: roslaunch rlbam gaze.launch policy:=... with ROS_PACKAGE_PATH at the checkout. Every further option of python -m rlbam.runtime.ros.bridge (--entering-s, --leaving-s, --object-frame, --exit-after, ...; see its --help) is passed through. It must run under the Python that ROS 1 is built for; from another Python this prints the exact command to use.
    """
    import importlib.util
    import sys

    from rlbam.runtime.ros import bridge as ros_bridge

    if not policy.is_file():
        exit_error(f"--policy: no such file: {policy}")
    checked = _load_policy(policy, exit_error, profile, allow_profile_mismatch)  # the right kind, and its profile
    node_policy = policy.resolve()
    if allow_profile_mismatch and profile is not None:
        import tempfile

        from rlbam.world.profile_file import profile_digest, profile_of

        # the node reads its profile from the policy file: give it one that carries --profile
        chosen = profile_of(checked)
        node_policy = Path(tempfile.gettempdir()) / f"{policy.stem}.profile-{profile_digest(chosen)}.npz"
        checked.save(node_policy)
        print(f"running with {node_policy}: {policy.name}'s weights with profile {chosen.name!r}", file=sys.stderr)
    argv = ["--policy", str(node_policy)]
    for option, value, default in (("--tracked-topic", tracked_topic, _ROS_DEFAULTS["tracked_topic"]),
                                   ("--base-frame", base_frame, _ROS_DEFAULTS["base_frame"]), ("--rate", rate, _ROS_DEFAULTS["rate"])):
        if value != default:  # left out, a ROS parameter (_base_frame:=...) can still set it
            argv += [option, f"{value:g}" if isinstance(value, float) else value]
    if disable_attention_manager:
        argv.append("--disable-attention-manager")
    argv += list(ctx.args)
    if importlib.util.find_spec("rospy") is None:
        print(ros_bridge.not_ros_python_message(argv), file=sys.stderr)
        raise typer.Exit(code=2)
    raise typer.Exit(code=ros_bridge.main(argv))



@app.command("ros-sim", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def ros_sim_command(ctx: typer.Context) -> None:
    """Publish a simulator scenario as ROS4HRI perception and TF in real time, to drive the gaze node without a robot.

    [--scenario multiparty] [--seconds 60] [--seed 0] [--persons N] [--miss-rate ... --distance-sigma ... --activity-confusion ... --orientation-sigma ...] [--loop] [--tracked-topic ...] [--base-frame base_link] [--object-frame ...]: the tracked ids, is_speaking, gesture, expression and each person's TF frame, the topics rlbam ros reads, plus the simulator's true target as JSON on /rlbam/sim/truth. Runs under the ROS Python (like rlbam ros); from another Python this prints the exact command. python -m rlbam.runtime.ros.sim --help lists every option.
    """
    import importlib.util
    import sys

    from rlbam.runtime.ros import sim as ros_sim

    if importlib.util.find_spec("rospy") is None:
        from rlbam.runtime.ros.options import not_ros_python_message

        print(not_ros_python_message(list(ctx.args)).replace("rlbam.runtime.ros.bridge", "rlbam.runtime.ros.sim")
              .replace("rlbam ros:", "rlbam ros-sim:"), file=sys.stderr)
        raise typer.Exit(code=2)
    raise typer.Exit(code=ros_sim.main(list(ctx.args)))


@app.command("bag2jsonl", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def bag2jsonl_command(ctx: typer.Context) -> None:
    """A recorded bag (ROS 1 .bag, or a ROS 2 bag folder / .db3 / .mcap) -> scene JSON lines (the format rlbam simulate writes and rlbam run replays) and the node's decisions -> trials (validate --trials).

    BAG [--scenes OUT.jsonl] [--trials OUT.jsonl] [--tracked-topic ...] [--base-frame ...] [--rate 30] [--stale-s 0.5] ...: the ROS4HRI topics and TF are played into the ROS node's scene tracker at --rate Hz of bag time; each /rlbam/decision record becomes a trial whose truth is the EA argmax of the scene it was decided on, or null when no tracked-ids message came for --stale-s (perception had stopped). Reads bags with rosbags (no ROS needed) and rlbam's hri_msgs definitions. python -m rlbam.runtime.ros.bag --help lists every option.
    """
    from rlbam.runtime.ros import bag as ros_bag

    raise typer.Exit(code=ros_bag.main(list(ctx.args)))


_VALIDATE_NOISE_NOTE = "validate's default: {value:g} (our Kinect-like level); 0 turns the source off. --policy only."
_VALIDATE_OPTIONS = {"min_confidence": "--min-confidence", "min_margin": "--min-margin", "initial_gaze": "--initial-gaze",
                     "seed": "--seed"}


def _print_validation(analysis: dict, gap: dict | None) -> None:
    from rlbam import validation as v

    def table(title: str, headers: list[str], rows: list[list[str]], paper_from: int | None = None) -> None:
        t = new_table(title=title)
        for i, h in enumerate(headers):
            t.add_column(h, justify="left" if i == 0 or h.startswith(("What", "our counterpart")) else "right",
                         style="dim" if paper_from is not None and i >= paper_from else None,
                         overflow="fold")
        for row in rows:
            t.add_row(*(escape(str(cell)) for cell in row))  # cells may quote a lab's file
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
        console.print(f"[yellow]note:[/yellow] {escape(note)}")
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
    trials: Path | None = typer.Option(None, "--trials", metavar="TRIALS.jsonl", help="Score a lab's own logged robot trials instead: one JSON object per line with target, confidence, margin and the annotated truth (docs/robot.md#validating-on-a-robot)."),
    seed: int = typer.Option(0, "--seed", help="--policy: seed of the trial draws, the perception noise and the initial gazes; the same seed gives the same trials."),
    out: Path = typer.Option(Path("validation"), "--out", help="Folder for report.md, report.html, validation.json, fig8.png (and, with --policy, trials.jsonl: the scored trials in the --trials format)."),
    miss_rate: float | None = with_default(MISS_RATE_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=0.03)),
    distance_sigma: float | None = with_default(DISTANCE_SIGMA_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=0.15)),
    activity_confusion: float | None = with_default(ACTIVITY_CONFUSION_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=0.05)),
    orientation_sigma: float | None = with_default(ORIENTATION_SIGMA_OPTION, None, _VALIDATE_NOISE_NOTE.format(value=15)),
    no_gap: bool = typer.Option(False, "--no-gap", help="--policy: skip the sim-to-real gap decomposition (the trials again noise-free, per noise source, all sources)."),
    initial_gaze: str = typer.Option("random", "--initial-gaze", help="--policy: the robot's gaze before each decision: random (uniform over the 8 targets, seeded, as in training) or environment (the runtime's start-up gaze)."),
    min_confidence: float = typer.Option(MIN_CONFIDENCE, "--min-confidence", help="Oversight flag when the softmax confidence is below this (default: the paper's, Sec. VI.C); --trials: for lines without an oversight field."),
    min_margin: float = typer.Option(MIN_MARGIN, "--min-margin", help="Oversight flag when the Q-margin is below this (default: the paper's); --trials: for lines without an oversight field."),
    skip_malformed: bool = typer.Option(False, "--skip-malformed", help="--trials: skip malformed lines with a warning each, instead of rejecting the file (the default: a thinned set would bias the score)."),
    profile: str | None = typer.Option(None, "--profile", metavar="paper|FILE.toml", help="--policy: " + _PROFILE_CHECK_HELP + " The trials' ground truth is the EA argmax under the same profile."),
    allow_profile_mismatch: bool = typer.Option(False, "--allow-profile-mismatch", help="--policy: " + _ALLOW_MISMATCH_HELP),
    stale_s: float = typer.Option(CoreConfig.stale_after_s, "--stale-s", help="--trials, a robot log: the staleness limit it ran with (rlbam run / ros --stale-s); a decision on older perception is reported, and so is a stale onset later than this plus one tick."),
    rate: float = typer.Option(_ROS_DEFAULTS["rate"], "--rate", help="--trials, a robot log: its decisions per second (one tick is the onset check's tolerance)."),
    min_trial_s: float = typer.Option(0.5, "--min-trial-s", help="--trials, a robot log: a new true target starts a trial once it has held this long; a briefer change (perception flicker) stays in the trial around it (0: every change starts one; docs/design.md#robot-logs-scored-as-trials)."),
    max_line_bytes: int = typer.Option(MAX_LINE_BYTES, "--max-line-bytes", help="--trials: a line longer than this is a malformed line, read past without being held in memory (as rlbam run's --max-line-bytes); raise it for a log whose lines carry long notes."),
) -> None:
    """Run the paper's real-world validation protocol (Sec. VI.C): Table VI, Table VII, Fig. 8, the confidence analysis and the sim-to-real gap, beside the paper's numbers.

    With --policy: 448 trials drawn from the simulator (1 person 112, 2 persons 157, 3 persons 112, nobody 67), the ground truth the EA argmax of the true scene, the decision the policy's on the scene as perceived through the perception-noise options (default: our Kinect-like levels), one decision per trial through the robot's GazeDecider; then, unless --no-gap, the same trials noise-free, with each noise source alone and with all, to decompose the accuracy lost beside the paper's 2.5 / 1.5 / 0.9 points.

    With --trials: the same analysis of a lab's own logged robot decisions and annotated ground truth; a malformed line is reported with its line number and field. A robot's decision log (lines with a source field: rlbam run's output, /rlbam/decision, bag2jsonl's trials) is scored as trials: consecutive policy/hold ticks with the same truth form one trial, and the tables' intervals are over trials; tick-level and trial-level accuracy are shown side by side, and stale, empty and fallback ticks are counted apart with their own checks (docs/robot.md).

    Writes report.md, a self-contained report.html, validation.json and fig8.png to --out.
    """

    from rich.progress import MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rlbam import validation as v
    from rlbam.runtime.decision import OversightConfig

    if (policy is None) == (trials is None):
        exit_error("give exactly one of --policy POLICY.npz (simulated trials) and --trials TRIALS.jsonl (a lab's logged trials)")
    try:
        oversight = OversightConfig(min_confidence, min_margin)
    except ValueError as exc:
        exit_error(option_message(str(exc), _VALIDATE_OPTIONS))
    if trials is not None:
        given = [opt for opt, value, default in (
            ("--seed", seed, 0), ("--miss-rate", miss_rate, None), ("--distance-sigma", distance_sigma, None),
            ("--activity-confusion", activity_confusion, None), ("--orientation-sigma", orientation_sigma, None),
            ("--no-gap", no_gap, False), ("--initial-gaze", initial_gaze, "random"), ("--profile", profile, None),
            ("--allow-profile-mismatch", allow_profile_mismatch, False)) if value != default]
        if given:
            exit_error(f"{given[0]}: applies to --policy only (the trials of --trials are already decided)")
        for option, value in (("--stale-s", stale_s), ("--rate", rate)):
            if not value > 0 or value == float("inf"):
                exit_error(f"--{option.lstrip('-')}: must be a number > 0 (got {value:g})")
        if not 0 <= min_trial_s < float("inf"):
            exit_error(f"--min-trial-s: must be a number >= 0 (got {min_trial_s:g})")
        if max_line_bytes < 1:
            exit_error(f"--max-line-bytes: must be an integer >= 1 (got {max_line_bytes})")
        if not trials.is_file():
            exit_error(f"--trials: no such file: {trials}")
        import warnings

        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                read = v.read_trials(trials, skip_malformed=skip_malformed, oversight=oversight,
                                     stale_after_s=stale_s, rate_hz=rate, min_trial_s=min_trial_s,
                                     max_line_bytes=max_line_bytes)
            results = read.results
            with_warnings = [str(w.message) for w in caught]
        except v.TrialsFileError as exc:
            raise_it = f", or raise --max-line-bytes (now {max_line_bytes:,})" if exc.overlong else ""
            if not exc.read and exc.problems and all(p.field == "persons" for p in exc.problems):  # scenes, not decisions
                exit_error(f"--trials: {trials} holds scenes (persons), not decisions: replay them through the policy "
                           f"first (rlbam run --policy POLICY.npz --source {trials} --lockstep --log run.log.jsonl), "
                           "then score that log (rlbam validate --trials run.log.jsonl)")
            exit_error(f"--trials: {exc}\n(fix the lines{raise_it}, or pass --skip-malformed to score the rest)")
        except OSError as exc:
            exit_error(f"--trials: cannot read {trials} ({exc.strerror or exc})")
        for message in with_warnings:
            console.print(f"[yellow]warning:[/yellow] {escape(message)}")
        ticks = read.ticks.to_dict() if read.ticks is not None else None
        if not results and ticks is None:
            exit_error(f"--trials: {trials} holds no trials")
        analysis = v.analyse(results)
        if ticks is not None:
            t = new_table(title="Robot log: tick-level and trial-level accuracy; stale, empty and fallback ticks apart")
            for i, h in enumerate(v.TICK_HEADERS):
                t.add_column(h, justify="right" if i == 1 else "left", overflow="fold")
            for row in v.tick_rows(ticks):
                t.add_row(*(escape(cell) for cell in row))
            console.print(t)
        _print_validation(analysis, None)
        try:
            md, html = v.write_validation_report(out, analysis, None, None, source=str(trials), ticks=ticks)
        except OSError as exc:
            exit_error(f"--out: cannot write {out} ({exc.strerror or exc})")
        what = f"{ticks['ticks']} ticks grouped into {len(results)} trials" if ticks is not None else f"{len(results)} trials"
        console.print(f"{what} from {trials}; wrote {md}, {html}, {out / 'validation.json'}, {out / 'fig8.png'}")
        return
    for option, given_value, default in (("--skip-malformed", skip_malformed, False),
                                         ("--max-line-bytes", max_line_bytes, MAX_LINE_BYTES)):
        if given_value != default:
            exit_error(f"{option}: applies to --trials only")

    defaults = v.DEFAULT_NOISE
    try:
        noise = perception_noise(
            defaults.miss_rate if miss_rate is None else miss_rate,
            defaults.distance_sigma_m if distance_sigma is None else distance_sigma,
            defaults.activity_confusion if activity_confusion is None else activity_confusion,
            defaults.orientation_sigma_deg if orientation_sigma is None else orientation_sigma,
        )
        config = v.ValidationConfig(noise=noise, seed=seed, min_confidence=min_confidence, min_margin=min_margin,
                                    initial_gaze=initial_gaze)
    except ValueError as exc:
        exit_error(option_message(str(exc), _VALIDATE_OPTIONS))
    assert policy is not None  # exactly one of --policy and --trials (checked above), and --trials returned
    gaze_policy = _load_policy(policy, exit_error, profile, allow_profile_mismatch)
    from rlbam.world.profile_file import profile_of

    run_profile = profile_of(gaze_policy)
    # drawing and running the trials, then each gap setting but "all sources" (the run itself)
    reruns = 0 if no_gap else len(v.gap_settings(config.noise)) - 1
    columns = (TextColumn("[bold]{task.description}"), bar_column(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task("validation trials", total=config.n_trials * (2 + reruns))
        done = v.validate(gaze_policy, config, gap=not no_gap, profile=run_profile,
                          progress=lambda n: bar.advance(task, n))
    analysis, gap = done["analysis"], done["gap"]
    from rlbam.validation.training_overlap import overlap, training_pool

    analysis["training_overlap"] = overlap(done["results"], *training_pool(getattr(gaze_policy, "meta", None), run_profile))
    console.print(f"{config.n_trials} trials, perception noise: {config.noise.describe()}, seed {seed}, initial gaze {initial_gaze}, "
                  f"profile {run_profile.name}")
    _print_validation(analysis, gap)
    try:
        md, html = v.write_validation_report(out, analysis, gap, config, source=str(policy))
        v.write_trials_jsonl(done["results"], out / "trials.jsonl")
    except OSError as exc:
        exit_error(f"--out: cannot write {out} ({exc.strerror or exc})")
    console.print(f"wrote {md}, {html}, {out / 'validation.json'}, {out / 'fig8.png'}, {out / 'trials.jsonl'}")

