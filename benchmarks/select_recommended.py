"""Choose the recommended policy on the validation set (docs/design.md#validation-set).

    python benchmarks/select_recommended.py --candidate NAME=STORE [--candidate ...]
        [--study-store DIR] [--out selection.json]
    python benchmarks/select_recommended.py --merge A.json B.json ... [--out selection.json]

Each candidate is a training store (``rlbam train --out``) holding one run, or a study store
(``--study-store``: every DQL run of its main grid under the held-out protocol is a candidate). Each is exported with ``rlbam export``
(the numpy policy a robot runs) and scored on the validation set
(:mod:`rlbam.world.validation_scenes`, never the test set, the stress set or the K draws),
beside the paper's rule-based controller on the same states. The rule (written before any
candidate was scored): a candidate is *eligible* when its test-like and its stress-like
validation scores both exceed the controller's; the eligible candidate with the largest smaller
margin of the two is chosen; ties go to fewer training episodes, then to DQL, then to the
lower seed. With no eligible candidate, the one with the largest smaller margin is named, and
the script says that none beats the controller on validation.

The test, stress and K-draw numbers are read from each run's record only *after* the choice,
and printed for the chosen one (not used by the rule). ``--merge`` applies the rule to the
candidates of earlier runs' JSON (scored on the same validation set: the controller's numbers
must agree), so a candidate trained later is scored alone and then compared.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from rlbam.agents.baselines import RuleBasedController
from rlbam.agents.policy_file import load_policy
from rlbam.files.run_record import RunRecord
from rlbam.files.run_store import RunStore
from rlbam.learning.validation_scores import validation_scores
from rlbam.world.training_distribution import FACTORS


def _cli(args: list[str]) -> None:
    from typer.testing import CliRunner

    import rlbam.cli  # noqa: F401  (registers every command on the app)
    from rlbam.cli.common import app

    result = CliRunner().invoke(app, args)
    if result.exit_code != 0:
        print(result.output, file=sys.stderr)
        raise SystemExit(f"rlbam {' '.join(args)} failed")


def _runs(store: Path, dql_only: bool) -> list[tuple[str, Path, RunRecord]]:
    """(run name, checkpoint, record) of every finished run in ``store``."""
    rs = RunStore(store)
    out = []
    for spec, data in rs.finished():
        if dql_only and (spec.method != "dql" or spec.protocol != "held-out" or spec.variant):
            continue  # a study's DQL runs of the main grid on the default (stratified) pool
        out.append((spec.name, rs.checkpoint_path(spec), data))
    if not out:
        raise SystemExit(f"{store}: holds no finished run")
    return out


def _train(record: RunRecord) -> dict[str, Any]:
    return record.config["train"]


def _row(name: str, train: dict[str, Any], scores: dict[str, Any], rule: dict[str, Any]) -> dict[str, Any]:
    margins = (scores["test_like"] - rule["test_like"], scores["stress_like"] - rule["stress_like"])
    return {"name": name, "method": train["method"], "mode": train["mode"], "seed": train["seed"],
            "episodes": train["episodes"], "hard_scenes": train.get("hard_scenes"),
            "sim_frames": (train.get("env") or {}).get("sim_frames", 2000), "scores": scores,
            "margin_test_like": margins[0], "margin_stress_like": margins[1], "min_margin": min(margins),
            "eligible": margins[0] > 0 and margins[1] > 0}


def choose(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The rule of the module docstring."""
    pool = [r for r in rows if r["eligible"]] or rows

    def key(r: dict[str, Any]) -> tuple:
        return (-round(r["min_margin"], 9), r["episodes"], r["method"] != "dql", r["seed"], r["name"])

    return min(pool, key=key)


def _print(rule: dict[str, Any], rows: list[dict[str, Any]], chosen: dict[str, Any]) -> None:
    print(f"validation set: {rule['episodes']:,} episodes per policy; rule-based controller: test-like "
          f"{rule['test_like']:.4f}, stress-like {rule['stress_like']:.4f}")
    head = ["candidate", "test-like", "stress-like", "margin (min)", "eligible"]
    shown = [f for f in FACTORS if f in rule["by_factor"]]
    print(" | ".join(head + shown))
    print(" | ".join(["rule-based", f"{rule['test_like']:.4f}", f"{rule['stress_like']:.4f}", "", ""]
                     + [f"{rule['by_factor'][f]['first_gaze_accuracy']:.3f}" for f in shown]))
    for r in sorted(rows, key=lambda r: -r["min_margin"]):
        s = r["scores"]
        print(" | ".join([r["name"] + (" (added later)" if r.get("added_later") else ""), f"{s['test_like']:.4f}",
                          f"{s['stress_like']:.4f}", f"{r['min_margin']:+.4f}", "yes" if r["eligible"] else "no"]
                         + [f"{s['by_factor'][f]['first_gaze_accuracy']:.3f}" if f in s["by_factor"] else "—"
                            for f in shown]))
    verdict = "beats the controller on both validation scores" if chosen["eligible"] else \
        "NO candidate beats the controller on both validation scores; the best is"
    print(f"chosen: {chosen['name']} ({verdict})")


def merge(paths: list[Path], out: Path | None) -> int:
    docs = [json.loads(p.read_text(encoding="utf-8")) for p in paths]
    rule = docs[0]["rule_based"]
    for p, d in zip(paths, docs):
        if d["rule_based"] != rule:
            raise SystemExit(f"{p}: scored on another validation set (the controller's numbers differ)")
    rows = [r for d in docs for r in d["candidates"]]
    names = [r["name"] for r in rows]
    if len(set(names)) != len(names):
        raise SystemExit(f"--merge: a candidate name occurs twice: {sorted(n for n in set(names) if names.count(n) > 1)}")
    chosen = choose(rows)
    _print(rule, rows, chosen)
    if out:
        out.write_text(json.dumps({"rule_based": rule, "candidates": rows, "chosen": chosen["name"],
                                   "eligible": chosen["eligible"]}, indent=1), encoding="utf-8")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--candidate", action="append", default=[], metavar="NAME=STORE",
                   help="a training store holding one run (repeatable)")
    p.add_argument("--study-store", type=Path, action="append", default=[],
                   help="a study store: each DQL run in it is a candidate (repeatable)")
    p.add_argument("--added-later", action="append", default=[], metavar="NAME",
                   help="a candidate added after validation scores were seen (marked so; repeatable)")
    p.add_argument("--seed", type=int, default=0, help="seed of the validation episodes' initial gazes")
    p.add_argument("--merge", type=Path, nargs="+", default=None, metavar="JSON",
                   help="choose among the candidates of these earlier --out files instead of scoring")
    p.add_argument("--out", type=Path, default=None, help="write every number and the choice as JSON here")
    args = p.parse_args(argv)
    if args.merge:
        return merge(args.merge, args.out)

    entries: list[tuple[str, Path, RunRecord]] = []
    for c in args.candidate:
        label, _, store = c.partition("=")
        if not store:
            raise SystemExit(f"--candidate: expected NAME=STORE (got {c!r})")
        (name, ckpt, data), *more = _runs(Path(store), dql_only=False)
        if more:
            raise SystemExit(f"--candidate {c}: the store holds {1 + len(more)} runs; give one run per store")
        entries.append((label, ckpt, data))
    for study in args.study_store:
        entries += _runs(study, dql_only=True)
    if not entries:
        raise SystemExit("no candidate: give --candidate NAME=STORE or --study-store DIR")

    print("scoring the rule-based controller on the validation set ...", file=sys.stderr, flush=True)
    controller: Any = RuleBasedController()  # a Policy (its name is a class attribute)
    rule = validation_scores(controller, seed=args.seed)
    rows, records = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, ckpt, data) in enumerate(entries, start=1):
            print(f"[{i}/{len(entries)}] {name}: export, validation ...", file=sys.stderr, flush=True)
            policy_path = Path(tmp) / f"{i}.npz"
            _cli(["export", str(ckpt), "--out", str(policy_path)])
            rows.append(_row(name, _train(data), validation_scores(load_policy(policy_path), seed=args.seed), rule))
            rows[-1]["added_later"] = name in args.added_later
            records[name] = data
    chosen = choose(rows)

    _print(rule, rows, chosen)
    # only now, for the chosen run: what its record says on the scoring sets (not used above)
    ev = records[chosen["name"]].evaluation
    assert ev is not None and ev.stress is not None, "a study run is scored on the test and stress sets"
    print(f"its record (scored at training, not used by the rule): test {ev.metrics['first_gaze_accuracy']:.4f}, "
          f"stress {ev.stress['overall']['first_gaze_accuracy']:.4f}")
    if args.out:
        args.out.write_text(json.dumps({"rule_based": rule, "candidates": rows, "chosen": chosen["name"],
                                        "eligible": chosen["eligible"]}, indent=1), encoding="utf-8")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
