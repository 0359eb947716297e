"""What a reviewer needs beside the tables: test states that are (nearly) training states.

* ``stress_in_pool``: the stress states whose scene is a training scene of a run (its record's
  ``training.stress_in_pool``; the empty room without an object is in every simulator pool).
* The tabular-key overlap: for each run's training pool (rebuilt from the run's config, as
  :func:`rlbam.learning.training.make_env` builds it), how many of the 51 test states share their tabular
  key (docs/design.md#tabular-key: the discretised scene, every gaze) with a training frame, per
  person count. A tabular learner acts on the key alone, so on those states its score is
  memorisation of a training frame, not generalisation.

Both go into ``statistics.json`` (``completeness``) and the report (docs/design.md#report-completeness).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from rlbam.files.run_record import RunRecord
from rlbam.study import stats

TABULAR = ("vql", "mol")


def stress_in_pool(runs: Sequence[RunRecord]) -> dict[str, Any]:
    """Per stress state in any run's pool: how many runs have it there, of the runs with a record."""
    counted = [r for r in runs if isinstance(r.training.stress_in_pool, list)]
    states: dict[str, int] = {}
    for run in counted:
        for sid in run.training.stress_in_pool:
            states[sid] = states.get(sid, 0) + 1
    return {"runs": len(counted), "states": dict(sorted(states.items()))}


def _pool_of(train: Mapping[str, Any]) -> list[Any]:
    """The training pool's trials of a run config (what the run trained on)."""
    from rlbam.learning.train_config import TrainConfig
    from rlbam.learning.training import make_env

    return make_env(TrainConfig.from_dict(dict(train))).trials


#: Pools' keys already computed (by :func:`pool_keys`, or in a report's worker and handed over
#: with :func:`remember_pool_keys`): the report and the statistics ask for the same pools again
#: and again.
_KEYS: dict[str, frozenset[Any]] = {}
_KEYS_KEPT = 64


def pool_keys(train_json: str) -> frozenset[Any]:
    """The tabular keys of a run config's training pool (given as JSON, as :func:`pool_jsons`
    gives it), computed once per process."""
    keys = _KEYS.get(train_json)
    if keys is None:
        import numpy as np

        from rlbam.agents.tabular_batch import scene_keys
        from rlbam.world.observation import scene_key

        obs = [t.base_obs for t in _pool_of(json.loads(train_json))]
        rows = np.stack(obs) if obs else np.zeros((0, 0))
        # the pool's 2,000 keys at once (scene_keys: scene_key's, row by row, tested), a scene one by one
        # where a value is not finite (scene_key ranks a NaN distance by np.unique's rule)
        keys = frozenset(scene_keys(rows) if obs and np.isfinite(rows).all() else (scene_key(o) for o in obs))
        remember_pool_keys(train_json, keys)
    return keys


def remember_pool_keys(train_json: str, keys: frozenset[Any]) -> None:
    """Keep ``keys`` as :func:`pool_keys`' answer for ``train_json`` (computed elsewhere)."""
    if len(_KEYS) >= _KEYS_KEPT:
        del _KEYS[next(iter(_KEYS))]  # the oldest
    _KEYS[train_json] = keys


def forget_pool_keys() -> None:
    """Forget every pool's keys (the next :func:`pool_keys` rebuilds its pool)."""
    _KEYS.clear()


def _distinct_pools(runs: Sequence[RunRecord]) -> dict[str, Mapping[str, Any]]:
    """The distinct training pools of the paper's methods' runs (one per seed, shared by the
    methods): {identity: a run's train config}."""
    pools: dict[str, Mapping[str, Any]] = {}
    for run in runs:
        train = run.config.get("train") or {}
        if run.method.lower() not in stats.METHODS or not train:
            continue
        pool = {k: train.get(k) for k in ("scenes", "protocol", "pool_seed", "seed", "env")}
        pool["method"] = "dql"  # the pool is the same for every method of a seed; DQL's env is the scalar one
        pools.setdefault(json.dumps(pool, sort_keys=True, default=str), {**train, "method": run.method})
    return pools


def pool_jsons(runs: Sequence[RunRecord]) -> list[str]:
    """The arguments of :func:`pool_keys` that :func:`key_overlap` of ``runs`` asks for (a report
    computes them in its workers beforehand)."""
    return [json.dumps(train, sort_keys=True) for train in _distinct_pools(runs).values()]


def key_overlap(runs: Sequence[RunRecord], test_set: str = "test") -> dict[str, Any]:
    """Test states whose tabular key is also a training frame's, per person bucket, over the
    distinct training pools of the paper's methods' runs (one per seed, shared by the methods)."""
    from rlbam.world.data import PERSON_BUCKETS, load_test_states
    from rlbam.envs.gaze import Trial
    from rlbam.world.observation import scene_key
    from rlbam.world.saliency import get_profile

    states = load_test_states(name=test_set)
    per_pool: list[dict[str, Any]] = []
    notes: list[str] = []
    for train in _distinct_pools(runs).values():
        try:
            keys = pool_keys(json.dumps(train, sort_keys=True))
        except (ValueError, TypeError, KeyError) as exc:  # a record this version cannot rebuild
            notes.append(f"pool of {train.get('method')} seed {train.get('seed')} not rebuilt: {exc}")
            continue
        profile = get_profile((train.get("env") or {}).get("profile", "paper"))
        shared = {s.id for s in states if scene_key(Trial.of(s.scene, profile).base_obs) in keys}
        per_pool.append({"seed": train.get("pool_seed", train.get("seed")), "shared": sorted(shared)})
    buckets = {}
    for bucket in PERSON_BUCKETS:
        ids = [s.id for s in states if s.persons == bucket]
        if not ids:
            continue
        counts = [sum(i in p["shared"] for i in ids) for p in per_pool]
        buckets[bucket] = {"states": len(ids), **stats.describe(counts)}
    totals = [len(p["shared"]) for p in per_pool]
    return {"test_set": test_set, "states": len(states), "pools": len(per_pool), "by_persons": buckets,
            "overall": stats.describe(totals), "per_pool": per_pool, "notes": notes}


def completeness(runs: Sequence[RunRecord]) -> dict[str, Any]:
    """Everything of this module for one protocol's runs (``statistics.json``'s ``completeness``)."""
    return {"stress_in_pool": stress_in_pool(runs), "key_overlap": key_overlap(runs)}


def report_section(doc: Any, comp: Mapping[str, Any], protocol: str) -> None:
    """The report's section on test states that are (nearly) training states."""
    from rlbam.reporting.document import Bullets, Heading, Para, Table
    from rlbam.reporting.numbers import DASH, fmt_mean_sd

    sp, ko = comp["stress_in_pool"], comp["key_overlap"]
    doc.add(Heading(2, "9b. Test states that are training states"),
            Para("Held out by content is not held out by what a learner sees. *Stress states in the pools*: stress "
                 "states whose scene is a training scene of a run (the run records' *stress_in_pool*; the empty room "
                 "without an object is the same scene in every simulator pool). *Tabular-key overlap*: test states "
                 "whose tabular key (the discretised scene, docs/design.md#tabular-key) is also a training frame's, "
                 "per person count, over the runs' training pools (rebuilt from their configs). VQL and MOL act on "
                 f"that key alone, so their scores on those states are memorisation, not generalisation. Protocol "
                 f"{protocol}."))
    if sp["states"]:
        doc.add(Bullets([f"{sid}: a training scene in {n} of {sp['runs']} runs" for sid, n in sp["states"].items()]))
    else:
        doc.add(Para(f"No stress state is a training scene of any of the {sp['runs']} runs with a record of it."))
    rows = [[bucket, str(b["states"]), fmt_mean_sd(b, 1),
             f"{b['min']:.0f}-{b['max']:.0f}" if b["n"] else DASH,
             f"{100 * b['mean'] / b['states']:.0f} %" if b["n"] else DASH] for bucket, b in ko["by_persons"].items()]
    o = ko["overall"]
    rows.append(["all", str(ko["states"]), fmt_mean_sd(o, 1), f"{o['min']:.0f}-{o['max']:.0f}" if o["n"] else DASH,
                 f"{100 * o['mean'] / ko['states']:.0f} %" if o["n"] else DASH])
    doc.add(Table(["Persons", "test states", "sharing a training frame's key (mean ± SD over pools)", "range",
                   "share"], rows, f"Tabular-key overlap of the {ko['test_set']} set with {ko['pools']} training "
                                   f"pools (protocol {protocol})"))
    if ko["notes"]:
        doc.add(Bullets(ko["notes"]))
