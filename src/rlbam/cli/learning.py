"""Commands that train and score gaze policies: baselines, train, evaluate, export."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rlbam.cli.common import (
    bar_column,
    new_table,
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


@app.command()
def baselines(
    iterations: int = typer.Option(20, min=1, help="Passes over the 51 test states (paper: 20, i.e. 1,020 episodes)."),
    seed: int = typer.Option(0, help="Seed of the initial gazes and of the random policy."),
    heldout: int = typer.Option(1020, min=0, help="Fresh simulator frames to score as well (those with somebody in them); 0 skips."),
    out: Path = typer.Option(Path("out/baselines.json"), help="Where to write the results as JSON."),
    profile: str = typer.Option("paper", "--profile", metavar="paper|FILE.toml", help=PROFILE_HELP),
    scenes: str = typer.Option("test", "--scenes", metavar="test|FILE.jsonl", help="Scored scenes: the 51 test states, or the held-out test part of your own scene file (see rlbam train --scenes)."),
    test_fraction: float = TEST_FRACTION_OPTION,
    split_seed: int = SPLIT_SEED_OPTION,
) -> None:
    """Score the random policy and both rule-based controllers on the test and stress sets, beside the paper's figures.

    rule-based is the paper's controller (elicited attention without its memory term, the ground
    truth's tie rules); rule-based-s is Eq. 4's S alone, ties to the lower slot
    (docs/design.md#rule-based-controllers).
    """
    from rich.progress import Progress

    from rlbam.learning.evaluation import baselines as run_baselines
    from rlbam.files.atomic_io import write_json

    prof = profile_option(profile)
    scene_file = None
    if scenes != "test":
        source, env = scenes_option(scenes, test_fraction, split_seed)
        if source != "file":
            exit_error(f"--scenes: test or a FILE.jsonl (got {scenes!r})")
        scene_file = env["scene_file"]
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("episodes", total=None)
        result = run_baselines(iterations=iterations, seed=seed, heldout=heldout, progress=lambda n: bar.advance(task, n),
                               profile=prof, scene_file=scene_file)
    scored = result["policies"]["random"].get("scenes", "test states")
    where = "51 states" if scored == "test states" else scored
    table = new_table(title=f"Baselines, {where} x {iterations} iterations (seed {seed}, profile {prof.name}): first-gaze accuracy")
    cols = ["policy", "test set", "paper", "test success", "test stuck", "stress set"]
    if heldout:
        cols.append("fresh scenes")
    for col in cols:
        table.add_column(col, justify="left" if col == "policy" else "right")
    for name, res in result["policies"].items():
        o, s = res["overall"], res["stress"]["overall"]
        quoted = result["paper"].get(name.removesuffix("-s"))
        row = [name, f"{o['first_gaze_accuracy']:.1%}", "-" if quoted is None else f"{quoted:.1%}",
               f"{o['success_rate']:.1%}", str(o["stuck"]), f"{s['first_gaze_accuracy']:.1%}"]
        if heldout:
            g = res["generalisation"]
            row.append(f"{g['first_gaze_accuracy']:.1%} of {g['episodes']}")
        table.add_row(*row)
    console.print(table)
    console.print("first gaze = the first decision is the goal (the paper's sense); success = goal within "
                  "50 steps; test set = drawn from the simulator; stress set = the hand-built hard cases; "
                  "fresh scenes = held-out simulator frames with somebody present.")
    by = new_table(title="Stress set: first-gaze accuracy per deciding factor")
    by.add_column("decided by")
    for name in result["policies"]:
        by.add_column(name, justify="right")
    policies = list(result["policies"].values())
    for cat in policies[0]["stress"]["by_decided_by"]:
        by.add_row(cat, *(f"{p['stress']['by_decided_by'][cat]['first_gaze_accuracy']:.1%}" for p in policies))
    console.print(by)
    for name, sets in result["controller_misses"].items():
        for test_set, misses in sets.items():
            miss = new_table(title=f"{name}: the {len(misses)} {test_set}-set states it misses")
            for col in ("state", "decided by", "goal", "chose"):
                miss.add_column(col)
            for m in misses:
                miss.add_row(m["state"], m["decided_by"], m["goal"], m["chose"])
            console.print(miss)
    console.print("Paper: random 12.5 %, rule-based 94.2 %. The numbers above are computed here; "
                  "where they differ from the paper's, that is a finding.")
    try:
        write_json(out, result, nonfinite="null")
    except OSError as exc:
        exit_error(out_error("--out", out, exc))
    console.print(f"wrote {out}")



_TRAIN_OPTIONS = {"method": "--method", "mode": "--mode", "seed": "--seed", "episodes": "--episodes",
                  "protocol": "--protocol", "scenes": "--scenes", "pool_seed": "--pool-seed", "backend": "--backend",
                  "max_persons": "--max-persons", "scene_pool": "--scene-pool", "hard_scenes": "--hard-scenes",
                  "env.sim_frames": "--sim-frames"}


@app.command("train")
def train_command(
    method: str = typer.Option("dql", "--method", help="Learner: dql (deep Q-learning, MLP 128-64 with replay and a target network), vql (tabular Q-learning), mol (multi-objective Q-table over six objectives) or set (the permutation-invariant set Q-network for scenes of up to --max-persons persons, trained on the paper's simulator scenes and 7..N-person crowds; docs/design.md#crowds-beyond-six)."),
    mode: str = typer.Option("eps", "--mode", help="Exploration: eps (epsilon 1.0 -> 0.01, x0.995 per episode), hab (habituation, Algorithm 1 with the corrections of docs/design.md#habituation) or ahab (adaptive habituation: tau follows the run's successful episode lengths, docs/design.md#adaptive-habituation)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the run: the scene and initial-gaze draws, the initial weights, replay sampling, exploration and ties. The same seed gives the same run."),
    episodes: int = typer.Option(10_000, "--episodes", help="Training episodes (paper: 10,000)."),
    out: Path | None = typer.Option(None, "--out", help="Run store to write into: agents/NAME-HASH.npz, runs/NAME-HASH.csv and, last, the run record runs/NAME-HASH.json (default: runs/NAME, NAME as dql-hab-s0-held-out; docs/design.md#run-records)."),
    protocol: str = typer.Option("held-out", "--protocol", help="held-out (the paper's: train on simulator scenes only, never on a held-out state, checked), seen (the earlier mix of test states and simulator frames, for comparison) or held-out-2000 (held-out on the earlier 2,000-frame pool); docs/design.md#study-protocols."),
    scene_pool: str | None = typer.Option(None, "--scene-pool", metavar="stratified|pool-2000", help="Simulator frames trained on (default: the protocol's): stratified (person counts at the test set's shares, distinct frames, 4 % each of scenes where priority, memory, orientation, distance or the object decides) or pool-2000 (the earlier pool); docs/design.md#training-scenes."),
    scenes: str | None = typer.Option(None, "--scenes", metavar="SOURCE|FILE.jsonl", help="Training scenes (default: the protocol's): sim under held-out; mix (half the 51 test states, half simulator frames), test, stress or sim under seen; or a FILE.jsonl of your own scenes under either (scene JSON per line; its train part is trained on, its held-out test part scored; see --test-fraction, --split-seed)."),
    sim_frames: int | None = typer.Option(None, "--sim-frames", metavar="N", help="Simulator frames in the training pool (default 2,000; recorded as the run's env.sim_frames, in its config hash). A larger pool shows the learner more distinct scenes at the same episode budget; docs/design.md#what-limits-dql."),
    hard_scenes: str | None = typer.Option(None, "--hard-scenes", metavar="RULE=SHARE,...", help="With the stratified pool: the share of scenes where each hard rule decides, e.g. priority=0.04,memory=0.08 (rules: priority, memory, orientation, distance, object; a rule left out gets none; default 0.04 each)."),
    test_fraction: float = TEST_FRACTION_OPTION,
    split_seed: int = SPLIT_SEED_OPTION,
    profile: str = typer.Option("paper", "--profile", metavar="paper|FILE.toml", help=PROFILE_HELP + " Stored in the run record and in the exported policy."),
    pool_seed: int | None = typer.Option(None, "--pool-seed", help="Seed of the simulator scene pool (default: --seed, so every seed draws its own scenes)."),
    backend: str = typer.Option("numpy", "--backend", help="DQL only: numpy (the fast path) or torch (the PyTorch reference); both compute the same updates."),
    max_persons: int | None = typer.Option(None, "--max-persons", help="set only: N, the most persons a scene may hold (6..64; default 12)."),
    evaluate: bool = typer.Option(True, "--evaluate/--no-evaluate", help="Score the trained agent greedily on the 51 test states (with --scenes FILE: its held-out test part) and the stress set x 20 iterations and store the scores in the run record."),
    force: bool = typer.Option(False, "--force", help="Replace a complete run already in --out."),
) -> None:
    """Train one run (method x mode x seed) and write its checkpoint and run record."""
    from rich.progress import MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rlbam.agents.registry import LEARNERS, learner_spec
    from rlbam.learning import training
    from rlbam.world.profile_file import env_settings

    try:
        learner = learner_spec(method)
    except ValueError as exc:
        exit_error(option_message(str(exc), _TRAIN_OPTIONS))
    prof = profile_option(profile)
    env: dict = {}
    source = scenes
    if scenes is not None:
        source, env = scenes_option(scenes, test_fraction, split_seed)
    if source != "file" and (test_fraction != 0.2 or split_seed != 0):
        exit_error(f"--test-fraction/--split-seed: apply to --scenes FILE.jsonl only (got --scenes {scenes})")
    own = " or ".join(", ".join(m for m, s in LEARNERS.items() if not s.crowd).rsplit(", ", 1))
    if source == "file" and learner.crowd:
        exit_error(f"--scenes: a scene file trains {own} (got --method {method}, which trains on the crowd "
              f"sources; docs/design.md#crowds-beyond-six)")
    env.update(env_settings(prof))
    if sim_frames is not None:
        if source == "file":
            exit_error(f"--sim-frames: applies to simulator scenes, not to --scenes {scenes} (got --sim-frames {sim_frames})")
        env["sim_frames"] = sim_frames
    if learner.crowd and "profile" in env:  # the crowd evaluation scores with the paper's tables only
        exit_error(f"--profile: an own profile trains {own} (got --method {method} with --profile {profile})")

    # the learner options (the registry's cli_options say which learner takes which), at their defaults
    # when not given; a learner that takes none trains with its config's defaults
    given = {"max_persons": (max_persons, None), "backend": (backend, "numpy")}
    for name, (value, default) in given.items():
        if value != default and name not in learner.cli_options:
            takers = " or ".join(m for m, s in LEARNERS.items() if name in s.cli_options)
            flag = _TRAIN_OPTIONS[name]
            exit_error(f"{flag}: applies to --method {takers} only (got {flag} {value} with --method {method})")
    agent_config: Any = None
    if learner.cli_options:
        try:
            agent_config = learner.config(**{k: given[k][0] for k in learner.cli_options if given[k][0] is not None})
        except ValueError as exc:
            exit_error(option_message(str(exc), _TRAIN_OPTIONS))
    shares = None
    if hard_scenes is not None:
        shares = {}
        for part in filter(None, (p.strip() for p in hard_scenes.split(","))):
            rule, eq, value = part.partition("=")
            try:
                shares[rule.strip()] = float(value)
            except ValueError:
                eq = ""
            if not eq:
                exit_error(f"--hard-scenes: expected RULE=SHARE,... such as priority=0.04,memory=0.08 (got {part!r})")
    try:
        config = training.TrainConfig(method=method, mode=mode, seed=seed, episodes=episodes, protocol=protocol,
                                      scenes=source, pool_seed=pool_seed, agent=agent_config, env=env,
                                      scene_pool=scene_pool, hard_scenes=shares)
    except ValueError as exc:
        exit_error(option_message(str(exc), _TRAIN_OPTIONS))
    out = out if out is not None else Path("runs") / config.name
    from rlbam.files.run_store import RunStore

    if (out / "study.json").is_file():
        exit_error(f"--out: {out} is a study directory; give rlbam train a folder of its own")
    store = RunStore(out)
    held = store.finished()
    if held and not force:
        exit_error(f"--out: {out} already holds a complete run ({held[0][0].name}); pass --force to replace it")
    try:
        out.mkdir(parents=True, exist_ok=True)
        for spec, _ in held:  # --force: the folder holds this run only (docs/design.md#run-records)
            store.remove(spec)
    except OSError as exc:
        exit_error(f"--out: cannot create the folder {out} ({exc.strerror or exc})")

    columns = (
        TextColumn("[bold]{task.description}"), bar_column(bar_width=8), MofNCompleteColumn(),
        TextColumn("{task.fields[rate]:.0f} ep/s"), TextColumn("eps {task.fields[epsilon]:.3f}"),
        TextColumn("resets {task.fields[resets]}"), TextColumn("first {task.fields[first]:.0%}"),
        TextColumn("steps {task.fields[steps]:.1f}"), TimeElapsedColumn(),
    )
    if source == "file":
        from rlbam.world.user_scenes import load_part

        spec = env["scene_file"]
        n_train, n_test = (len(load_part(spec, part)) for part in ("train", "test"))
        console.print(f"scenes: {scenes} ({n_train} train, {n_test} held-out test; split seed {split_seed}, "
                      f"test fraction {test_fraction:g}; sha256 {spec['sha256'][:12]})")
    if prof is not None and "profile" in env:
        from rlbam.world.profile_file import profile_digest

        console.print(f"profile: {prof.name} (digest {profile_digest(prof)})")
    with Progress(*columns, console=console, transient=False) as bar:
        # first = the first decision of the episode was the goal, steps = mean steps per episode,
        # both over the last 100 episodes (success alone says little: random play reaches the goal)
        task = bar.add_task(config.name, total=config.episodes, rate=0.0, epsilon=1.0, resets=0, first=0.0, steps=0.0)

        def progress(p: training.Progress) -> None:
            if p.episode % 50 == 0 or p.episode == p.episodes:
                bar.update(task, completed=p.episode, rate=p.episode / max(p.elapsed, 1e-9),
                           epsilon=p.epsilon, resets=p.reset_episodes, first=p.recent_first_correct,
                           steps=p.recent_steps)

        from rlbam.study.lock import StudyLockedError, remove_stale_parts, study_lock

        try:
            # one writer per run folder, and the temp files of a killed earlier write removed
            with study_lock(out, what="train"):
                remove_stale_parts(out)
                result = training.train_and_save(config, out, progress, evaluate=evaluate)
        except StudyLockedError as exc:
            exit_error(str(exc))
        except OSError as exc:
            exit_error(f"--out: cannot write {out} ({exc.strerror or exc})")
    t, timing = result.training, result.timing
    table = new_table(title=f"{config.name}: {t.episodes} episodes, {t.steps_total} env steps")
    table.add_column("what")
    table.add_column("value", justify="right")
    table.add_row("wall time", f"{timing.wall_time_s:.1f} s ({timing.steps_per_s or 0:.0f} steps/s, {timing.episodes_per_s or 0:.0f} episodes/s)")
    table.add_row("peak memory", f"{timing.peak_memory_mb:.0f} MB")
    table.add_row("training success (last 100)", f"{t.recent_success_rate:.1%}")
    table.add_row("mean steps per episode", f"{t.mean_steps:.2f}")
    table.add_row("habituation resets (episodes)", f"{t.reset_episodes} (on the scene file's train part)" if source == "file"
                  else f"{t.reset_episodes} (test states {t.reset_episodes_test}, fresh scenes {t.reset_episodes_fresh})")
    table.add_row("first decision correct (last 100)",
                  f"{sum(ok and n == 1 for ok, n in zip(t.success[-100:], t.steps[-100:])) / max(1, min(100, t.episodes)):.1%}")
    table.add_row("final epsilon", f"{t.final_epsilon:.4f}")
    if result.evaluation is not None:
        o = result.evaluation.metrics
        scored = (result.evaluation.scoring or {}).get("scenes") or "test states"
        table.add_row(f"first-gaze accuracy ({'51 test states' if scored == 'test states' else scored} x 20)",
                      f"{o['first_gaze_accuracy']:.1%}")
        table.add_row("success rate / stuck", f"{o['success_rate']:.1%} / {o['stuck']}")
        if result.evaluation.stress is not None:
            s = result.evaluation.stress["overall"]
            table.add_row("first-gaze accuracy (51 stress states x 20)", f"{s['first_gaze_accuracy']:.1%}")
        draws = result.evaluation.draws
        if draws is not None:
            fg = draws["first_gaze_accuracy"]
            table.add_row(f"first-gaze accuracy ({draws['draws']} further draws of 51, mean ± SE)",
                          f"{fg['mean']:.1%} ± {fg['se'] or 0:.1%}")
        crowd = result.evaluation.crowd
        if crowd is not None:
            table.add_row(f"first-gaze accuracy ({crowd['scenes']} held-out crowd scenes, 7+ persons)",
                          f"{crowd['overall']['first_gaze_accuracy']:.1%}")
    console.print(table)
    spec = training.train_spec(config, evaluate)
    console.print(f"wrote {store.checkpoint_path(spec)}, {store.csv_path(spec)} and, last, {store.path(spec)}")



_EVAL_ROWS = (
    ("first_gaze_accuracy", "first-gaze accuracy", "{:.1%}"), ("success_rate", "success rate", "{:.1%}"),
    ("stuck", "stuck episodes", "{}"), ("avg_steps", "avg steps (all episodes, a failure as 50)", "{:.2f}"),
    ("avg_steps_success", "avg steps (successful episodes only)", "{:.2f}"),
    ("efficiency", "efficiency", "{:.3f}"), ("confidence", "softmax confidence", "{:.3f}"),
    ("q_margin", "Q-margin", "{:.2f}"), ("certainty", "action certainty", "{:.3f}"),
    ("normalised_reward", "normalised reward", "{:.3f}"), ("transfer_score", "transfer score", "{:.3f}"),
)


def _fmt(value, pattern: str) -> str:
    return "-" if value is None else pattern.format(value)


@app.command("evaluate")
def evaluate_command(
    run: Path = typer.Argument(..., metavar="RUN", help="A run directory (rlbam train --out), an agent checkpoint (.npz, e.g. a study's agents/*.npz) or an exported policy file."),
    iterations: int = typer.Option(20, min=1, help="Passes over the 51 test states, or over the scenes of --scenes (paper: 20 = 1,020 episodes)."),
    seed: int = typer.Option(0, help="Seed of the initial gazes (and of the held-out scenes)."),
    heldout: int = typer.Option(1020, min=0, help="Fresh simulator frames never trained on, for generalisation (those with somebody present); 0 skips."),
    scenes: str | None = typer.Option(None, "--scenes", metavar="test|FILE.jsonl", help="Scored scenes (default: the run's own: its scene file's held-out test part, else the 51 test states). A FILE.jsonl the run was trained on is scored on its test part; any other file on all its scenes."),
    profile: str | None = typer.Option(None, "--profile", metavar="paper|FILE.toml", help="Saliency profile (default: the one the run or policy was trained with; another one is refused unless --allow-profile-mismatch)."),
    allow_profile_mismatch: bool = typer.Option(False, "--allow-profile-mismatch", help="Score with --profile even though the run was trained with another."),
    stress: bool = typer.Option(True, "--stress/--no-stress", help="Also score the hand-built stress set (exact ties, memory, orientation; docs/design.md#test-sets)."),
    out: Path | None = typer.Option(None, "--out", help="Where to write the evaluation as JSON (default: RUN/evaluation.json, or beside the checkpoint)."),
) -> None:
    """Score a trained agent greedily (docs/design.md#metrics): success, first gaze, steps, confidence, margin, certainty, transfer; per category; generalisation."""
    from rlbam.files.atomic_io import write_json
    from rlbam.learning.evaluation import evaluate_for
    from rlbam.learning.export import load_checkpoint, resolve_checkpoint, train_config_of
    from rlbam.world.profile_file import check_profile, profile_of, profile_of_env

    kind = require_kind(run, "agent", ("run", "checkpoint", "policy"), "RUN")
    train_config = None
    try:
        if kind.kind == "policy":
            from rlbam.agents.policy_file import MLPPolicy

            checkpoint = run
            agent = MLPPolicy.load(run)
            own_profile = profile_of(agent)
            trained_on = agent.meta.get("scenes") or {}
        else:
            checkpoint = resolve_checkpoint(run)
            agent = load_checkpoint(checkpoint)
            train_config = train_config_of(checkpoint)
            own_profile = profile_of_env((train_config or {}).get("env"))
            trained_on = {}
    except (FileNotFoundError, ValueError) as exc:
        exit_error(str(exc))
    if getattr(agent, "name", "") == "set":
        exit_error(f"RUN: {checkpoint} is a set-network run; score it with rlbam crowd {run} (crowds and the paper's scenes)")
    try:
        prof = check_profile(own_profile, profile_option(profile), allow_profile_mismatch)
    except ValueError as exc:
        exit_error(str(exc))
    scene_file, part = None, "test"
    train_env = (train_config or {}).get("env") or {}
    if scenes is None:
        if (train_config or {}).get("scenes") == "file":
            scene_file = train_env["scene_file"]
        elif trained_on.get("source") == "file":
            console.print(f"note: this policy was trained on {trained_on.get('file')}; pass --scenes FILE to score its "
                          "held-out test part (scoring the 51 test states)")
    elif scenes != "test":
        source, env = scenes_option(scenes)
        if source != "file":
            exit_error(f"--scenes: test or a FILE.jsonl (got {scenes!r})")
        scene_file = env["scene_file"]
        trained_sha = (train_env.get("scene_file") or {}).get("sha256") or trained_on.get("sha256")
        if trained_sha == scene_file["sha256"]:  # the training file: its held-out part, split as in training
            recorded = train_env.get("scene_file") or trained_on
            scene_file.update({k: recorded[k] for k in ("test_fraction", "split_seed") if recorded.get(k) is not None})
            for k in ("split", "group_gap_s"):  # the split rule it was trained with (none: the earlier frame split)
                if recorded.get(k) is None:
                    scene_file.pop(k, None)
                else:
                    scene_file[k] = recorded[k]
        else:
            part = "all"
    name = getattr(agent, "name", "policy")
    with console.status(f"evaluating {name} ({iterations} passes, {heldout} fresh scenes)"):
        try:
            result = evaluate_for(agent, profile=prof, scene_file=scene_file, scene_part=part, iterations=iterations,
                                  seed=seed, heldout=heldout, stress=stress)
        except ValueError as exc:
            exit_error(str(exc))
    label = result["scenes"]
    table = new_table(title=f"{name.upper()} from {checkpoint} ({label} x {iterations}, greedy; profile {prof.name})")
    table.add_column("metric")
    table.add_column("scored scenes", justify="right")
    if heldout:
        table.add_column("fresh scenes", justify="right")
    gen = result.get("generalisation") or {}
    if stress:
        table.add_column("stress states", justify="right")
    hard = (result.get("stress") or {}).get("overall", {})
    for key, label_, pattern in _EVAL_ROWS:
        row = [label_, _fmt(result["overall"].get(key), pattern)]
        if heldout:
            row.append(_fmt(gen.get(key), pattern))
        if stress:
            row.append(_fmt(hard.get(key), pattern))
        table.add_row(*row)
    console.print(table)
    if scene_file is not None and heldout and gen.get("first_gaze_accuracy") is not None:
        # a lab's own test part against fresh scenes: a large gap says the file's test part is too easy
        own, fresh = result["overall"]["first_gaze_accuracy"], gen["first_gaze_accuracy"]
        console.print(f"gap: first-gaze accuracy {own:.1%} on {label} vs {fresh:.1%} on {heldout} fresh scenes "
                      f"({100 * (own - fresh):+.1f} points)")
    blocks = [(label, result)] + ([("stress states", result["stress"])] if stress else [])
    for name_, block in blocks:
        by = new_table(title=f"First-gaze accuracy per category ({name_})")
        by.add_column("category")
        by.add_column("first gaze", justify="right")
        by.add_column("stuck", justify="right")
        for group, glabel in (("by_persons", "persons: "), ("by_decided_by", "decided by: ")):
            for cat, rates in block[group].items():
                by.add_row(glabel + cat, f"{rates['first_gaze_accuracy']:.1%}", str(rates["stuck"]))
        console.print(by)
        block.pop("per_state", None)
    target = out or (run / "evaluation.json" if run.is_dir() else checkpoint.with_suffix(".evaluation.json"))
    try:
        write_json(target, result, nonfinite="null")
    except OSError as exc:
        exit_error(out_error("--out", target, exc))
    console.print(f"wrote {target}")


@app.command("export")
def export_command(
    run: Path | None = typer.Argument(None, metavar="RUN", help="A DQL run directory (rlbam train --out) or a DQL agent checkpoint (.npz); not with --from-sb3."),
    out: Path = typer.Option(Path("policy.npz"), "--out", help="The robot's policy file: the network's weights and the saliency profile it was trained with, run by numpy alone (rlbam run, rlbam ros)."),
    onnx: Path | None = typer.Option(None, "--onnx", help="Also write the network as ONNX (input obs (batch, 131), output q (batch, 8)); needs the onnx extra."),
    from_sb3: Path | None = typer.Option(None, "--from-sb3", metavar="MODEL.zip", help="Export a Stable-Baselines3 DQN trained on rlbam/Gaze-v0 (model.save's .zip) instead of an rlbam run; read as data (its pickled fields are never loaded)."),
    profile: str | None = typer.Option(None, "--profile", metavar="paper|FILE.toml", help="The saliency profile the model was trained with, stored in the policy file (default: the run's; for --from-sb3 or a checkpoint without its run record: paper)."),
) -> None:
    """Export a trained DQL for the robot: a numpy weights file (no torch there) that carries its saliency profile; ONNX as an option."""
    from rlbam.learning.export import export_numpy, export_onnx, load_checkpoint, policy_from_sb3, resolve_checkpoint, run_meta, train_config_of
    from rlbam.world.profile_file import profile_of_env

    given = profile_option(profile)
    try:
        if from_sb3 is not None:
            if run is not None:
                exit_error(f"--from-sb3: give either RUN or --from-sb3, not both (got RUN {run})")
            require_kind(from_sb3, "agent", ("sb3",), "--from-sb3")
            try:
                policy = policy_from_sb3(from_sb3)
            except ImportError as exc:
                exit_error(f"--from-sb3: {exc.name or 'stable_baselines3'} is not installed (pip install stable-baselines3)")
            policy.meta.update(run_meta(None, given))
            agent, meta, what = policy, None, f"from {from_sb3}, profile {(given or profile_of_env(None)).name}"
        else:
            if run is None:
                exit_error("RUN: give a DQL run directory or checkpoint (or --from-sb3 MODEL.zip)")
            require_kind(run, "agent", ("run", "checkpoint"), "RUN")
            checkpoint = resolve_checkpoint(run)
            agent = load_checkpoint(checkpoint)
            train_config = train_config_of(checkpoint)
            if train_config is not None and given is not None:
                from rlbam.world.profile_file import check_profile

                check_profile(profile_of_env(train_config.get("env")), given, False, "--profile",
                              hint="leave --profile out: the run's own profile is exported")
            meta = run_meta(train_config, given)
            what = f"profile {meta['profile']['name']}"
    except (FileNotFoundError, ValueError) as exc:
        exit_error(str(exc))
    try:
        try:
            written = agent.save(out) if meta is None else export_numpy(agent, out, meta)
            console.print(f"wrote {written} ({what})")
        except OSError as exc:
            exit_error(out_error("--out", out, exc))
        if onnx is not None:
            try:
                console.print(f"wrote {export_onnx(agent, onnx)}")
            except OSError as exc:
                exit_error(out_error("--onnx", onnx, exc))
    except ValueError as exc:
        exit_error(str(exc))
    except ImportError as exc:
        exit_error(f"--onnx: {exc.name or 'onnx'} is not installed (pip install -e '.[onnx]')")



@app.command("crowd")
def crowd_command(
    run: Path = typer.Argument(..., metavar="RUN", help="A set-network run directory (rlbam train --method set --out) or its agent checkpoint."),
    mlp: Path | None = typer.Option(None, "--mlp", metavar="RUN", help="A DQL run (the paper's MLP) to score beside it on the paper's 1-6 person scenes."),
    iterations: int = typer.Option(20, min=1, help="Passes over the 51 test states and the 51 stress states (paper: 20)."),
    scenes: int = typer.Option(1000, min=1, help="Held-out scenes of each kind: crowd scenes (7..N persons) and the paper's simulator frames (1-6 persons)."),
    seed: int = typer.Option(0, help="Seed of the initial gazes and of the held-out scenes (their seed spaces are disjoint from every training pool's)."),
    out: Path | None = typer.Option(None, "--out", help="Where to write the scores as JSON (default: RUN/crowd.json, or beside the checkpoint)."),
) -> None:
    """Score the set network: first-gaze accuracy on held-out 7..N-person crowds beside the paper's rule-based controller, and on the paper's 1-6 person scenes beside the MLP (docs/design.md#crowds-beyond-six)."""
    from rich.progress import MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rlbam.files.atomic_io import write_json
    from rlbam.learning.crowd_evaluation import compare
    from rlbam.learning.export import load_checkpoint, resolve_checkpoint

    try:
        checkpoint = resolve_checkpoint(run)
        agent = load_checkpoint(checkpoint)
        mlp_agent = load_checkpoint(resolve_checkpoint(mlp)) if mlp is not None else None
    except (FileNotFoundError, ValueError) as exc:
        exit_error(str(exc))
    if agent.name != "set":
        exit_error(f"RUN: {checkpoint} is a {agent.name} run, not a set-network run (rlbam train --method set)")
    if mlp_agent is not None and mlp_agent.name != "dql":
        exit_error(f"--mlp: {mlp} is a {mlp_agent.name} run, not a DQL run")
    total = 2 * scenes + (3 if mlp_agent is not None else 2) * (2 * 51 * iterations + scenes)
    with Progress(TextColumn("episodes"), MofNCompleteColumn(), TimeElapsedColumn(), console=console, transient=True) as bar:
        task = bar.add_task("episodes", total=total)
        result = compare(agent, mlp_agent, iterations=iterations, scenes=scenes, seed=seed,
                         progress=lambda k: bar.advance(task, k))
    n = result["max_persons"]
    crowds = result["crowds"]
    table = new_table(title=f"Held-out crowds (7..{n} persons present, {scenes} scenes, seed {seed}): first-gaze accuracy")
    for col in ("persons", "scenes", "set network", "rule-based"):
        table.add_column(col, justify="right")
    for count, rates in crowds["set"]["by_persons"].items():
        table.add_row(count, str(rates["episodes"]), f"{rates['first_gaze_accuracy']:.1%}",
                      f"{crowds['rule-based']['by_persons'][count]['first_gaze_accuracy']:.1%}")
    table.add_row("all", str(crowds["set"]["overall"]["episodes"]), f"{crowds['set']['overall']['first_gaze_accuracy']:.1%}",
                  f"{crowds['rule-based']['overall']['first_gaze_accuracy']:.1%}", style="bold")
    console.print(table)
    paper = result["paper_scenes"]
    names = [k for k in ("set", "mlp", "rule-based") if k in paper]
    labels = {"set": "set network", "mlp": "MLP (DQL)", "rule-based": "rule-based"}
    table = new_table(title="The paper's scenes (1-6 persons): first-gaze accuracy")
    table.add_column("scenes")
    for name in names:
        table.add_column(labels[name], justify="right")
    table.add_row(f"51 test states x {iterations}", *(f"{paper[k]['test']['overall']['first_gaze_accuracy']:.1%}" for k in names))
    table.add_row(f"51 stress states x {iterations}", *(f"{paper[k]['stress']['overall']['first_gaze_accuracy']:.1%}" for k in names))
    held = {k: paper[k]["heldout"] for k in names}
    for count in held["set"]["by_persons"]:
        table.add_row(f"held-out frames, {count} person{'s' if count != '1' else ''}",
                      *(f"{held[k]['by_persons'][count]['first_gaze_accuracy']:.1%}" for k in names))
    table.add_row(f"held-out frames, all ({held['set']['overall']['episodes']})",
                  *(f"{held[k]['overall']['first_gaze_accuracy']:.1%}" for k in names), style="bold")
    console.print(table)
    console.print("first gaze = the first decision is the goal; every policy sees the same scenes with the same "
                  "initial gazes; the MLP cannot take a scene of more than six persons.")
    target = out or (run / "crowd.json" if run.is_dir() else checkpoint.with_suffix(".crowd.json"))
    write_json(target, result)
    console.print(f"wrote {target}")
