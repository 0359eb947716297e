"""How steady is the robot's gaze, and does steadiness cost it the right target?

Every simulator scenario (several seeds, 20 s each at 30 Hz) goes through the validation's
default perception noise (``rlbam.validation.DEFAULT_NOISE``) and the decision core of
``rlbam run`` and the ROS node (:class:`rlbam.runtime.core.DecisionCore`, lockstep: one
decision per frame). Printed per scenario and overall:

* target switches per minute,
* the share of time on the true target (the EA argmax of the true scene),
* the reaction time to a new top-priority cue (a person entering or starting to speak who
  becomes the true target): median and 90th percentile, and how many were reached within 3 s,

for the noise-free *ideal follower* (the true target itself, every tick), the policy without
the stability rule and cue filter, and the policy with the defaults
(docs/design.md#gaze-stability). ``--grid`` adds a sweep of settings around the defaults, the
table the defaults were chosen from.

    python benchmarks/gaze_stability.py [--policy POLICY.npz] [--seeds 5] [--seconds 20] [--grid]

Without ``--policy`` it trains the DQL-HAB policy of seed 0 (``rlbam train --method dql
--mode hab --seed 0``, about 10 s) and exports it. Deterministic: the same arguments give the
same table. No timing is measured.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rlbam.agents.policy_file import MLPPolicy
from rlbam.runtime.core import CoreConfig, DecisionCore
from rlbam.runtime.gaze_metrics import reaction_times, switches_per_minute, time_on_target, top_cue_events, true_targets
from rlbam.runtime.sources import perceive_stream
from rlbam.runtime.stability import NO_FILTER, OFF
from rlbam.world.simulator import RATE_HZ, SCENARIOS, simulate
from rlbam.validation import DEFAULT_NOISE


@dataclass
class Tally:
    ticks: int = 0
    switches_per_min_x_ticks: float = 0.0
    on_target: int = 0
    reactions: list = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.reactions = []

    def add(self, actions: list[int], truth: list[int], events) -> None:
        n = len(actions)
        self.ticks += n
        self.switches_per_min_x_ticks += switches_per_minute(actions, RATE_HZ) * n
        self.on_target += round(time_on_target(actions, truth) * n)
        self.reactions += reaction_times(actions, events, RATE_HZ)

    def row(self) -> tuple[str, str, str, str]:
        spm = self.switches_per_min_x_ticks / self.ticks if self.ticks else 0.0
        share = self.on_target / self.ticks if self.ticks else 0.0
        hits = [r for r in self.reactions if r is not None]
        if hits:
            p50, p90 = np.percentile(np.array(hits) * 1000.0, [50, 90])
            react = f"{p50:5.0f} / {p90:5.0f}"
        else:
            react = "    - /     -"
        return f"{spm:6.1f}", f"{share:6.3f}", react, f"{len(hits)}/{len(self.reactions)}"

    @property
    def spm(self) -> float:
        return self.switches_per_min_x_ticks / self.ticks if self.ticks else 0.0

    @property
    def share(self) -> float:
        return self.on_target / self.ticks if self.ticks else 0.0


def follow(policy, config: CoreConfig, perceived) -> list[int]:
    core = DecisionCore(policy, config)
    return [core.step(scene, clock_s=scene.t)[0].action for scene in perceived]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, help="exported policy (.npz); default: train DQL-HAB seed 0 and export it")
    p.add_argument("--seeds", type=int, default=5, help="simulator seeds per scenario (default 5)")
    p.add_argument("--seconds", type=float, default=20.0, help="seconds per stream (default 20)")
    p.add_argument("--grid", action="store_true", help="also sweep settings around the defaults")
    args = p.parse_args(argv)

    if args.policy is None:
        from typer.testing import CliRunner

        from rlbam.cli import app

        tmp = Path(tempfile.mkdtemp(prefix="rlbam-gaze-stability-"))
        runner = CliRunner()
        print("training DQL-HAB seed 0 (rlbam train --method dql --mode hab --seed 0) ...", file=sys.stderr, flush=True)
        for cmd in (["train", "--method", "dql", "--mode", "hab", "--seed", "0", "--out", str(tmp / "run")],
                    ["export", str(tmp / "run"), "--out", str(tmp / "policy.npz")]):
            result = runner.invoke(app, cmd)
            if result.exit_code != 0:
                print(result.output, file=sys.stderr)
                return 1
        args.policy = tmp / "policy.npz"
    policy = MLPPolicy.load(args.policy)

    defaults = CoreConfig(stale_after_s=None)
    variants: dict[str, CoreConfig | None] = {
        "ideal follower (noise-free)": None,
        "policy, no rule, no filter": replace(defaults, stability=OFF, cue_filter=NO_FILTER),
        "policy, defaults": defaults,
    }
    if args.grid:
        s, f = defaults.stability, defaults.cue_filter
        variants.update({
            "policy, filter only": replace(defaults, stability=OFF),
            "policy, rule only": replace(defaults, cue_filter=NO_FILTER),
            "  dwell 0.5 s": replace(defaults, stability=replace(s, min_dwell_s=0.5)),
            "  dwell 1.0 s": replace(defaults, stability=replace(s, min_dwell_s=1.0)),
            "  dwell 2.0 s": replace(defaults, stability=replace(s, min_dwell_s=2.0)),
            "  dwell 3.0 s": replace(defaults, stability=replace(s, min_dwell_s=3.0)),
            "  confirm 1 tick": replace(defaults, stability=replace(s, confirm_ticks=1)),
            "  confirm 3 ticks": replace(defaults, stability=replace(s, confirm_ticks=3)),
            "  confirm 8 ticks": replace(defaults, stability=replace(s, confirm_ticks=8)),
            "  confirm 16 ticks": replace(defaults, stability=replace(s, confirm_ticks=16)),
            "  cut window 0.3 s": replace(defaults, stability=replace(s, cut_window_s=0.3)),
            "  no cut cues": replace(defaults, stability=replace(s, cut_cues=())),
            "  no switch margin": replace(defaults, stability=replace(s, switch_margin=math.inf)),
            "  switch margin 8": replace(defaults, stability=replace(s, switch_margin=8.0)),
            "  confirm 1 frame": replace(defaults, cue_filter=replace(f, confirm_frames=1)),
            "  confirm 3 frames": replace(defaults, cue_filter=replace(f, confirm_frames=3)),
            "  alpha 1 (no smoothing)": replace(defaults, cue_filter=replace(f, position_alpha=1.0)),
            "  alpha 0.2": replace(defaults, cue_filter=replace(f, position_alpha=0.2)),
            "  coast 0": replace(defaults, cue_filter=replace(f, coast_frames=0)),
            "  coast 8": replace(defaults, cue_filter=replace(f, coast_frames=8)),
        })
    tallies = {scenario: {name: Tally() for name in variants} for scenario in [*SCENARIOS, "overall"]}
    n_streams = len(SCENARIOS) * args.seeds
    done = 0
    for scenario in SCENARIOS:
        for seed in range(args.seeds):
            true = simulate(scenario, args.seconds, seed)
            perceived = perceive_stream(true, DEFAULT_NOISE, seed)
            truth = true_targets(true)
            events = top_cue_events(true, truth)
            for name, config in variants.items():
                actions = truth if config is None else follow(policy, config, perceived)
                for key in (scenario, "overall"):
                    tallies[key][name].add(actions, truth, events)
            done += 1
            print(f"\r{done}/{n_streams} streams", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)

    print(f"policy {args.policy} ({policy.meta.get('source', policy.name)}); {args.seeds} seeds x {args.seconds:g} s "
          f"per scenario at {RATE_HZ:g} Hz; perception noise: {DEFAULT_NOISE.describe()}")
    print(f"defaults: {defaults.stability}\n          {defaults.cue_filter}")
    header = f"{'scenario':<18} {'decisions':<28} {'sw/min':>6} {'on tgt':>6} {'react p50/p90 ms':>16} {'reached':>8}"
    for scenario, by_name in tallies.items():
        print()
        print(header)
        for name, tally in by_name.items():
            spm, share, react, reached = tally.row()
            print(f"{scenario:<18} {name:<28} {spm:>6} {share:>6} {react:>16} {reached:>8}")
    overall = tallies["overall"]
    ideal, raw, steady = (overall[k] for k in ("ideal follower (noise-free)", "policy, no rule, no filter", "policy, defaults"))
    print()
    print(f"overall: defaults switch {steady.spm / ideal.spm:.2f}x as often as the ideal follower "
          f"(criterion <= 1.5x: {'met' if steady.spm <= 1.5 * ideal.spm else 'NOT met'}); time on target "
          f"{steady.share:.3f} vs {raw.share:.3f} without the rule "
          f"({'not below' if steady.share >= raw.share else 'BELOW'}); unsmoothed policy "
          f"{raw.spm / ideal.spm:.2f}x the ideal's switches")
    return 0


if __name__ == "__main__":
    sys.exit(main())
