"""A study under several protocols (docs/design.md#study-protocols): runs split by protocol, and
what changes between them (every Table II mean and every claim verdict, side by side)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rlbam.files.run_record import RunRecord
from rlbam.study import stats

DEFAULT_PROTOCOL = "held-out"
PROTOCOL_NAMES = {
    "held-out": "held-out (training on simulator scenes only, the stratified pool; no held-out state is trained on)",
    "seen": "seen (half the training episodes are the test states themselves)",
    "held-out-2000": "held-out-2000 (held-out on the earlier 2,000-frame simulator pool, for comparison)",
}


def protocol_of(run: RunRecord) -> str:
    """The protocol a run was trained under (its record's ``protocol``)."""
    return run.protocol or DEFAULT_PROTOCOL


def split(runs: Iterable[RunRecord], order: Sequence[str] = ()) -> dict[str, list[RunRecord]]:
    """{protocol: runs}, protocols in ``order`` first (those with runs), then any other."""
    out: dict[str, list[RunRecord]] = {p: [] for p in order}
    for run in runs:
        out.setdefault(protocol_of(run), []).append(run)
    return {p: rs for p, rs in out.items() if rs}


def sensitivity(summaries: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Every Table II mean and every claim verdict under each protocol, and what flips.

    ``summaries`` maps protocol -> :func:`rlbam.study.summary.summary` of that protocol's runs.
    A Table II row ``changes`` when the means differ by more than both protocols' SDs added
    (a difference the seed-to-seed spread does not explain); a claim ``flips`` when its verdict
    differs between protocols.
    """
    protocols = list(summaries)
    rows: dict[tuple[str, str], dict[str, Any]] = {}
    for p in protocols:
        for row in summaries[p]["table_ii"]["rows"]:
            for key, v in row["values"].items():
                entry = rows.setdefault((row["label"], key), {
                    "label": row["label"], "metric": key,
                    "name": stats.METRICS.get(key) or stats.TRAINING_METRICS.get(key, key), "values": {}})
                entry["values"][p] = {"mean": v["mean"], "sd": v["sd"], "n": v["n"]}
    table = []
    for entry in rows.values():
        vals = [entry["values"].get(p) for p in protocols]
        means = [v["mean"] for v in vals if v and v["mean"] is not None]
        changes = None
        if len(means) == len(protocols) and len(means) >= 2:
            spread = sum((v["sd"] or 0.0) for v in vals)
            changes = bool(max(means) - min(means) > spread)
        table.append({**entry, "changes": changes})
    claims: dict[int, dict[str, Any]] = {}
    for p in protocols:
        for c in summaries[p]["claims"]:
            entry = claims.setdefault(c["id"], {"id": c["id"], "claim": c["claim"], "verdicts": {}})
            entry["verdicts"][p] = c["verdict"]
    for entry in claims.values():
        entry["flips"] = len(set(entry["verdicts"].values())) > 1 if len(entry["verdicts"]) > 1 else None
    return {"protocols": protocols, "table_ii": table, "claims": list(claims.values()),
            "flipped": [c["id"] for c in claims.values() if c["flips"]]}
