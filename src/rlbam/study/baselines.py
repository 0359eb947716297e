"""The study's baselines (paper Sec. V; docs/design.md#rule-based-controllers) beside the paper's
figures, and the stress set's first-gaze accuracy per deciding factor (docs/design.md#test-sets)
for every configuration and baseline.

``baselines`` is what the study stores in ``baselines.json``: ``{"random": {"overall": {...},
"stress": {...}}, ...}``, or the output of :func:`rlbam.learning.evaluation.baselines`, whose
``policies`` entry has that shape.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rlbam.files.run_record import RunRecord, value_at
from rlbam.reporting import paper
from rlbam.study.stats import configs_in, describe, group_runs, label, num, steps_of


def baseline_overall(baselines: Mapping[str, Any] | None, name: str) -> dict[str, Any] | None:
    """A baseline's summary on the test set (its ``overall`` block), None when absent."""
    if not baselines:
        return None
    policies = baselines.get("policies", baselines)
    entry = policies.get(name) if isinstance(policies, Mapping) else None
    if not isinstance(entry, Mapping):
        return None
    overall = entry.get("overall", entry)
    return dict(overall) if isinstance(overall, Mapping) else None


#: The baselines' names, and the paper's first-gaze figure each is compared with.
BASELINES: dict[str, float | None] = {"random": paper.RANDOM_ACCURACY, "rule-based": paper.RULE_BASED_ACCURACY,
                                      "rule-based-s": None}


def _baseline_block(baselines: Mapping[str, Any] | None, name: str, block: str) -> dict[str, Any] | None:
    """A baseline's ``stress`` (or other) summary block, None when absent."""
    policies = (baselines or {}).get("policies", baselines or {})
    entry = policies.get(name) if isinstance(policies, Mapping) else None
    found = entry.get(block) if isinstance(entry, Mapping) else None
    return dict(found) if isinstance(found, Mapping) else None


def baselines_table(baselines: Mapping[str, Any] | None) -> dict[str, Any]:
    """Random and both rule-based controllers beside the paper's 12.5 % and 94.2 % (first-gaze
    sense), on the test set and on the stress set."""
    rows = []
    for name, quoted in BASELINES.items():
        overall = baseline_overall(baselines, name)
        if overall is None and name == "rule-based-s":
            continue  # results made before the second controller existed
        row = {"policy": name, "paper": quoted, "note": None}
        for key in ("first_gaze_accuracy", "success_rate", "transfer_score"):
            row[key] = num(overall.get(key)) if overall else None
        for key in ("avg_steps", "avg_steps_success"):  # baselines of an earlier rlbam read in today's sense
            row[key] = steps_of(overall, key) if overall else None
        row["stuck"] = overall.get("stuck") if overall else None
        row["episodes"] = overall.get("episodes") if overall else None
        stress = (_baseline_block(baselines, name, "stress") or {}).get("overall") or {}
        row["stress_first_gaze_accuracy"] = num(stress.get("first_gaze_accuracy"))
        if overall is None:
            row["note"] = "no baseline results"
        rows.append(row)
    return {"rows": rows}


def stress_table(runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """First-gaze accuracy on the stress set per deciding factor: every configuration (mean +- SD
    over seeds) and the baselines (one evaluation each)."""
    from rlbam.world.data import DECIDERS, load_test_states

    groups = group_runs(runs)
    factors = ["overall", *DECIDERS]

    def value(block: Mapping[str, Any] | None, factor: str) -> float | None:
        if not isinstance(block, Mapping):
            return None
        rates = block.get("overall") if factor == "overall" else (block.get("by_decided_by") or {}).get(factor)
        return num(rates.get("first_gaze_accuracy")) if isinstance(rates, Mapping) else None

    rows = []
    for method, mode in configs_in(groups):
        by_seed = groups.get((method, mode), {})
        if not by_seed:
            continue
        rows.append({"label": label(method, mode), "n": len(by_seed),
                     "values": {f: describe(value(value_at(r, "evaluation.stress"), f) for r in by_seed.values()) for f in factors}})
    for name in BASELINES:
        block = _baseline_block(baselines, name, "stress")
        if block is not None:
            rows.append({"label": name, "n": 1, "values": {f: describe([value(block, f)]) for f in factors}})
    states = load_test_states(name="stress")
    counts = {f: sum(s.decided_by == f for s in states) for f in DECIDERS}
    return {"factors": factors, "states": counts, "rows": rows}
