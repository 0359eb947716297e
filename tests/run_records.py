"""Run records for tests, built from the dataclasses of :mod:`rlbam.files.run_record` (never written
by hand as dicts), so that a renamed or dropped field of the record breaks the tests that read it.

    from run_records import make_record
    run = make_record("dql", "hab", 0, metrics={...}, training={"reset_episodes": 45, "epsilons": [...]})

The statistics, the report and the figures read these records by their fields, as the run store
hands them over (rlbam.files.run_store.RunStore.records).
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from rlbam.files.run_record import Evaluation, RunRecord, Timing, TrainingRecord
from rlbam.files.run_store import RunSpec


def training_record(n: int = 20, **values: Any) -> TrainingRecord:
    """A training record of ``n`` two-step successes, its totals counted from its series;
    ``values`` set any field (an unknown name is a TypeError)."""
    series = {"epsilons": [max(0.01, 0.995 ** i) for i in range(n)], "steps": [2] * n,
              "success": [True] * n}
    series.update({k: values[k] for k in ("epsilons", "steps", "success") if k in values})
    n, steps, success = len(series["steps"]), series["steps"], series["success"]
    record = TrainingRecord(
        episodes=n, steps_total=sum(steps), successes=sum(map(bool, success)),
        success_rate=sum(map(bool, success)) / n if n else 0.0,
        recent_success_rate=sum(map(bool, success[-100:])) / len(success[-100:]) if n else 0.0,
        mean_steps=sum(steps) / n if n else 0.0, test_scene_episodes=0, stress_in_pool=[], reset_episodes=0,
        reset_episodes_test=0, reset_episodes_fresh=0, total_resets=0,
        final_epsilon=series["epsilons"][-1] if series["epsilons"] else 1.0, final_tau=10, learner={},
        epsilons=series["epsilons"], thresholds=None, steps=steps, success=success, resets=[0] * n,
        test_scene=[False] * n, returns=[0.0] * n)
    return replace(record, **values)


def spec_for(method: str, mode: str, seed: int, protocol: str = "held-out", variant: str = "",
             config: dict[str, Any] | None = None) -> RunSpec:
    """A run spec whose config holds just what names the run (the statistics never read more)."""
    config = config if config is not None else {
        "train": {"method": method, "mode": mode, "seed": seed, "protocol": protocol}, "iterations": 1, "heldout": 0,
        "stress": False}
    return RunSpec(method, mode, seed, config, protocol, variant)


def make_record(method: str, mode: str, seed: int, *, metrics: dict[str, Any] | None = None,
                generalisation: dict[str, Any] | None = None, stress: dict[str, Any] | None = None,
                by_persons: dict[str, Any] | None = None, by_decided_by: dict[str, Any] | None = None,
                training: dict[str, Any] | None = None, timing: dict[str, Any] | None = None,
                protocol: str = "held-out", variant: str = "", spec: RunSpec | None = None) -> RunRecord:
    """A :class:`RunRecord` of ``spec`` (default :func:`spec_for`); ``metrics=None`` leaves it unscored."""
    spec = spec or spec_for(method, mode, seed, protocol, variant)
    evaluation = None
    if metrics is not None:
        evaluation = Evaluation(metrics=metrics, by_persons=by_persons or {}, by_decided_by=by_decided_by or {},
                                generalisation=generalisation, stress=stress)
    t = dict(training or {})
    known = {f.name for f in fields(TrainingRecord)}
    unknown = sorted(set(t) - known)
    if unknown:
        raise TypeError(f"training: TrainingRecord has no field {unknown[0]!r}")
    n = len(t["steps"]) if "steps" in t else 20
    timing_values = {"wall_time_s": 1.0, "steps_per_s": None, "episodes_per_s": None, "peak_memory_mb": 100.0,
                     "batched_with": 1, **(timing or {})}
    return RunRecord(name=spec.name, hash=spec.hash, method=spec.method, mode=spec.mode, seed=spec.seed,
                     protocol=spec.protocol, variant=spec.variant, config=spec.config,
                     training=training_record(n, **t), timing=Timing(**timing_values), evaluation=evaluation)
