"""The card of a policy to put on a robot: every number computed here, from one training run.

    python benchmarks/policy_card.py [--method dql] [--mode hab] [--seed 0] [--episodes 10000]
        [--scene-pool stratified] [--hard-scenes RULE=SHARE,...] [--store DIR]
        [--selection selection.json] [--out docs/recommended-policy.md] [--other-seeds 1,2]

Trains the run with ``rlbam train`` (unless ``--store`` already holds it), exports it with
``rlbam export`` and writes a Markdown card (docs/design.md#recommended-policy):

* first-gaze accuracy on the 51 test states (x 20), the K further draws (mean ± SE, overall and per
  deciding factor), the stress set (overall and per deciding factor), 1,020 fresh simulator frames
  (by person count) and, for the set network, held-out crowds of 7-12 persons;
* the same policy under the validation's default perception noise through the decision core of
  ``rlbam run --lockstep`` with its defaults (stability rule and cue filter): share of time on
  the true target and target switches per minute, over every scenario;
* decisions per second of that decision core (one core, numpy), measured here;
* the paper's rule-based controller beside it on the test and stress sets;
* with ``--selection`` (the JSON of ``benchmarks/select_recommended.py``): the validation scores
  of every candidate and of the controller, which chose this policy (docs/design.md#validation-set);
* with ``--other-seeds``: the same command's runs for other seeds (trained beside the store as
  ``STORE-sK`` unless there), their test, stress, further-draw and crowd numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rlbam.agents.baselines import RuleBasedController
from rlbam.learning.crowd_evaluation import crowd_scores, paper_scene_scores
from rlbam.world.data.draws import K
from rlbam.learning.evaluation import evaluate
from rlbam.agents.policy_file import load_policy
from rlbam.runtime.core import CoreConfig, DecisionCore
from rlbam.runtime.gaze_metrics import switches_per_minute, time_on_target, true_targets
from rlbam.runtime.sources import perceive_stream
from rlbam.world.scene import TARGETS
from rlbam.world.simulator import RATE_HZ, SCENARIOS, simulate
from rlbam.learning.training import load_record
from rlbam.world.training_distribution import FACTORS
from rlbam.validation import DEFAULT_NOISE

STREAM_SEEDS = 5
STREAM_SECONDS = 20.0
FRESH = 1020


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _cli(args: list[str]) -> None:
    from typer.testing import CliRunner

    import rlbam.cli  # noqa: F401  (registers every command on the app)
    from rlbam.cli.common import app

    result = CliRunner().invoke(app, args)
    if result.exit_code != 0:
        print(result.output, file=sys.stderr)
        raise SystemExit(f"rlbam {' '.join(args)} failed")


def runtime_scores(policy) -> dict[str, float]:
    """Every scenario x STREAM_SEEDS streams through DEFAULT_NOISE and the decision core's defaults
    (the oracle of rlbam.validation, the EA argmax of the perceived scene, is the ceiling)."""
    config = CoreConfig(stale_after_s=None)  # lockstep: a frame every tick
    ticks = on = 0
    spm_ticks = 0.0
    decide_s, decisions = 0.0, 0
    for scenario in SCENARIOS:
        for seed in range(STREAM_SEEDS):
            true = simulate(scenario, STREAM_SECONDS, seed)
            perceived = perceive_stream(true, DEFAULT_NOISE, seed)
            truth = true_targets(true)
            core = DecisionCore(policy, config)
            t0 = time.perf_counter()
            # by target name: a set policy's actions index its N + 2 targets, the truth the paper's 8
            actions = [TARGETS.index(core.step(scene, clock_s=scene.t)[0].target) for scene in perceived]
            decide_s += time.perf_counter() - t0
            decisions += len(actions)
            n = len(actions)
            ticks += n
            on += round(time_on_target(actions, truth) * n)
            spm_ticks += switches_per_minute(actions, RATE_HZ) * n
    return {"on_target": on / ticks, "switches_per_min": spm_ticks / ticks, "decisions_per_s": decisions / decide_s,
            "ticks": ticks}


def selection_lines(sel: dict[str, Any] | None) -> list[str]:
    """The card's account of the choice: every candidate's validation scores and the controller's."""
    if sel is None:
        return []
    rule = sel["rule_based"]
    head = ("Chosen on the validation set (docs/design.md#validation-set; never on the test set, the stress set or "
            f"the K draws) by `benchmarks/select_recommended.py`, {rule['episodes']:,} episodes per policy. "
            "Test-like and stress-like: per-factor first-gaze accuracy weighed by the test set's and the stress "
            "set's composition. ")
    head += ("The chosen candidate beats the controller on both." if sel["eligible"] else
             "**No candidate beats the controller on both**: the rule then names the one with the largest smaller "
             "margin, and it is not above the controller.")
    out = [head, "", "| candidate | test-like | stress-like | smaller margin over the controller |",
           "| --- | --- | --- | --- |",
           f"| rule-based controller | {rule['test_like']:.3f} | {rule['stress_like']:.3f} | — |"]
    for r in sorted(sel["candidates"], key=lambda r: -r["min_margin"]):
        name = f"**{r['name']}** (chosen)" if r["name"] == sel["chosen"] else r["name"]
        if r.get("added_later"):
            name += " (added after validation scores were seen)"
        out.append(f"| {name} | {r['scores']['test_like']:.3f} | {r['scores']['stress_like']:.3f} | "
                   f"{r['min_margin']:+.3f} |")
    return out + [""]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default="dql", help="dql or set (default dql)")
    p.add_argument("--mode", default="hab")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=10_000)
    p.add_argument("--scene-pool", default="stratified")
    p.add_argument("--hard-scenes", default=None, help="as rlbam train --hard-scenes (default: its default)")
    p.add_argument("--selection", type=Path, default=None,
                   help="the JSON of benchmarks/select_recommended.py that chose this policy (shown on the card)")
    p.add_argument("--store", type=Path, default=None, help="run store of the run (trained there if it holds none)")
    p.add_argument("--out", type=Path, default=Path("docs/recommended-policy.md"))
    p.add_argument("--other-seeds", default="", help="comma-separated seeds also trained (rlbam train, same settings) "
                   "and shown from their run records: how much the numbers move with the seed")
    args = p.parse_args(argv)
    # read before the long scoring: a missing or broken file fails at once
    selection = json.loads(args.selection.read_text(encoding="utf-8")) if args.selection else None

    store = args.store or Path(tempfile.mkdtemp(prefix="rlbam-card-")) / "run"
    def train_command(seed: int, out: Path) -> list[str]:
        cmd = ["train", "--method", args.method, "--mode", args.mode, "--seed", str(seed),
               "--episodes", str(args.episodes), "--out", str(out)]
        cmd += ["--hard-scenes", args.hard_scenes] if args.hard_scenes else []
        return cmd + (["--scene-pool", args.scene_pool] if args.method != "set" else [])

    train = train_command(args.seed, store)
    from rlbam.learning.training import is_complete

    if not is_complete(store):
        print(f"training: rlbam {' '.join(train)}", file=sys.stderr, flush=True)
        _cli(train)
    policy_path = store.parent / f"{store.name}-policy.npz"
    _cli(["export", str(store), "--out", str(policy_path)])
    record = load_record(store)
    ev: Any = record.evaluation  # scored: rlbam train evaluates by default
    if ev is None:
        raise SystemExit(f"{store}: the run was not scored (trained with --no-evaluate); train it again scored")
    policy: Any = load_policy(policy_path)
    crowd = args.method == "set"
    print("scoring fresh scenes, crowds, the runtime ...", file=sys.stderr, flush=True)
    fresh = paper_scene_scores(policy, crowd=crowd, iterations=1, scenes=FRESH, seed=args.seed)["heldout"]
    crowds = crowd_scores(policy, max_persons=policy.max_persons, scenes=1000, seed=args.seed) if crowd else None
    runtime = runtime_scores(policy)
    controller: Any = RuleBasedController()  # a Policy (its name is a class attribute)
    rule = evaluate(controller, stress=True, iterations=20, seed=args.seed, draws=K, heldout=FRESH)
    from rlbam.validation import OraclePolicy

    oracle = runtime_scores(OraclePolicy())

    test = ev.metrics["first_gaze_accuracy"]
    stress = ev.stress["overall"]["first_gaze_accuracy"]
    draws = ev.draws or {}
    extra = (f" --episodes {args.episodes}" if args.episodes != 10_000 else "") + \
        (f" --hard-scenes {args.hard_scenes}" if args.hard_scenes else "")
    lines = [
        "# Recommended policy: card",
        "",
        f"Generated by `python benchmarks/policy_card.py --method {args.method} --mode {args.mode} --seed {args.seed}"
        + extra + (f" --selection {args.selection.name}" if args.selection else "")
        + (f" --other-seeds {args.other_seeds}" if args.other_seeds else "") + "` "
        "(every number computed by that run; do not edit by hand). docs/design.md#recommended-policy says why this "
        "policy.",
        "",
        *selection_lines(selection),
        "Train and export:",
        "",
        "```bash",
        f"rlbam train --method {args.method} --mode {args.mode} --seed {args.seed}" + extra
        + (f" --scene-pool {args.scene_pool}" if not crowd else "") + " --out runs/recommended",
        "rlbam export runs/recommended --out recommended.npz",
        "```",
        "",
        f"Run `{record.name}`: {record.training.episodes:,} training episodes, "
        f"{record.timing.wall_time_s:.0f} s of training on a shared 2-core machine.",
        "",
        "| first-gaze accuracy | this policy | rule-based controller (paper's) |",
        "| --- | --- | --- |",
        f"| 51 test states x 20 | {_pct(test)} | {_pct(rule['overall']['first_gaze_accuracy'])} |",
        f"| stress set (51 x 20) | {_pct(stress)} | {_pct(rule['stress']['overall']['first_gaze_accuracy'])} |",
    ]
    for f, row in ev.stress["by_decided_by"].items():
        rb = rule["stress"]["by_decided_by"].get(f, {}).get("first_gaze_accuracy")
        lines.append(f"| stress set, decided by {f} | {_pct(row['first_gaze_accuracy'])} | {_pct(rb)} |")
    if draws:
        fg, rd = draws["first_gaze_accuracy"], rule["draws"]
        lines.append(f"| {draws['draws']} further draws of 51 (mean ± SE) | {fg['mean']:.3f} ± {fg['se']:.3f} | "
                     f"{rd['first_gaze_accuracy']['mean']:.3f} ± {rd['first_gaze_accuracy']['se']:.3f} |")
        for f in FACTORS:
            e, r = draws["by_factor"].get(f), rd["by_factor"].get(f)
            if e:
                rule_cell = f"{r['mean']:.3f} ± {r['se'] or 0:.3f}" if r else "—"
                lines.append(f"| further draws, {f} | {e['mean']:.3f} ± {e['se'] or 0:.3f} | {rule_cell} |")
    lines.append(f"| {FRESH:,} fresh simulator frames (1-6 persons) | {_pct(fresh['overall']['first_gaze_accuracy'])} | "
                 f"{_pct(rule['generalisation']['first_gaze_accuracy'])} |")
    for bucket, row in fresh["by_persons"].items():
        lines.append(f"| fresh frames, {bucket} person{'s' if bucket != '1' else ''} | {_pct(row['first_gaze_accuracy'])} | — |")
    if crowds is not None:
        lines.append(f"| 1,000 held-out crowds (7-12 persons) | {_pct(crowds['overall']['first_gaze_accuracy'])} | — |")
    else:
        lines.append("| crowds of 7+ persons | — (the MLP has six person slots; the set network takes crowds) | — |")
    lines += [
        "",
        f"Under the validation's default perception noise ({DEFAULT_NOISE.describe()}), through the decision core of "
        "`rlbam run --lockstep` with its defaults (the stability rule and the cue filter), over every simulator "
        f"scenario x {STREAM_SEEDS} seeds x {STREAM_SECONDS:g} s ({runtime['ticks']:,} decisions at 30 Hz):",
        "",
        "| runtime | this policy | oracle on the perceived scene (the ceiling under noise) |",
        "| --- | --- | --- |",
        f"| time on the true target (the EA argmax of the true scene) | {_pct(runtime['on_target'])} | "
        f"{_pct(oracle['on_target'])} |",
        f"| target switches per minute | {runtime['switches_per_min']:.1f} | {oracle['switches_per_min']:.1f} |",
        f"| decisions per second (one core, numpy, this machine, loaded) | {runtime['decisions_per_s']:,.0f} | — |",
        "",
        f"Beats the paper's rule-based controller on the test set: {'yes' if test > rule['overall']['first_gaze_accuracy'] else 'no'}; "
        f"on the stress set: {'yes' if stress > rule['stress']['overall']['first_gaze_accuracy'] else 'no'}.",
        "",
    ]
    others = [int(x) for x in args.other_seeds.split(",") if x.strip()]
    if others:
        lines += ["The same command with other seeds (scored as `rlbam train` scores every run; not the card's policy):", "",
                  "| seed | test set | stress set | further draws (mean ± SE) | crowds (200, 7-12 persons) |",
                  "| --- | --- | --- | --- | --- |"]
        for seed in [args.seed, *others]:
            other = store if seed == args.seed else store.parent / f"{store.name}-s{seed}"
            if not is_complete(other):
                print(f"training seed {seed} ...", file=sys.stderr, flush=True)
                _cli(train_command(seed, other))
            oe: Any = load_record(other).evaluation
            d = (oe.draws or {}).get("first_gaze_accuracy") or {}
            c = (oe.crowd or {}).get("overall", {}).get("first_gaze_accuracy")
            lines.append(f"| {seed} | {_pct(oe.metrics['first_gaze_accuracy'])} | "
                         f"{_pct(oe.stress['overall']['first_gaze_accuracy'])} | "
                         + (f"{d['mean']:.3f} ± {d['se']:.3f}" if d else "—") + f" | {_pct(c)} |")
        lines.append("")
    args.out.write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
