"""The report's summary, computed from the stored runs (docs/design.md#the-reports-summary).

What was run (scale, protocol, scenes, profile), the headline numbers beside the paper's, how
many of the paper's claims hold, are equivalent, are not significant or do not hold, and the three
largest differences from the paper with their likely reasons. Nothing here is typed in: the
scale and the sources are read from the runs' own configs, the numbers from the summary of
:mod:`rlbam.study.summary`, the paper's from :mod:`rlbam.reporting.paper`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rlbam.files.run_record import RunRecord
from rlbam.reporting import paper
from rlbam.study import claims, stats

#: The headline metrics of the summary's table (Table II's keys, in the paper's order).
HEADLINE_KEYS: tuple[str, ...] = ("success_rate", "avg_steps", "confidence", "transfer_score")
LARGEST = 3  # differences shown in the summary

# the verdict counts the summary gives, in this order; "equivalent" is the null claim holding
# by its equivalence tests (claim 6), counted apart from the directional claims that hold
EQUIVALENT = "equivalent"
COUNTED = (claims.HOLDS, EQUIVALENT, claims.NOT_SIGNIFICANT, claims.FAILS, claims.INCONCLUSIVE, claims.NOT_TESTABLE)


def _train_config(run: RunRecord) -> Mapping[str, Any]:
    return run.config.get("train") or {}


def scale(runs: Sequence[RunRecord]) -> dict[str, Any]:
    """Seeds per configuration, training and test episodes per run, and whether that is the
    paper's scale (at least its seeds, training episodes and test episodes)."""
    groups = stats.group_runs(runs)
    seeds = min((len(by_seed) for by_seed in groups.values()), default=0)
    train = sorted({int(v) for r in runs if (v := stats.training_value(r, "episodes")) is not None})
    test = sorted({int(v) for r in runs if (v := stats.num(stats.scores(r).get("episodes"))) is not None})
    at_paper = (bool(runs) and seeds >= paper.SEEDS and min(train, default=0) >= paper.TRAINING_EPISODES
                and min(test, default=0) >= paper.TEST_EPISODES)
    return {"seeds": seeds, "training_episodes": train, "test_episodes": test, "paper_scale": at_paper,
            "paper": {"seeds": paper.SEEDS, "training_episodes": paper.TRAINING_EPISODES,
                      "test_episodes": paper.TEST_EPISODES}}


def sources(runs: Sequence[RunRecord], config: Any = None) -> dict[str, Any]:
    """Where the runs' scenes and saliency tables came from: the simulator or a scene file (its
    name, path and split), the paper's profile or a lab's (its name)."""
    cfg = config if isinstance(config, Mapping) else {}
    trains = [_train_config(r) for r in runs]
    envs = [t.get("env") or {} for t in trains] or [cfg.get("env") or {}]
    files = {(e.get("scene_file") or {}).get("path") for e in envs if isinstance(e.get("scene_file"), Mapping)}
    spec = next((e["scene_file"] for e in envs if isinstance(e.get("scene_file"), Mapping)), None)
    names = {(e.get("profile") or {}).get("name", "own") if isinstance(e.get("profile"), Mapping)
             else e.get("profile") for e in envs if e.get("profile") is not None}
    scenes: dict[str, Any]
    if spec is not None:
        scenes = {"source": "file", "name": Path(str(spec.get("path"))).name, "path": spec.get("path"),
                  "files": len(files), "test_fraction": spec.get("test_fraction"), "split_seed": spec.get("split_seed")}
    else:
        named = sorted({str(t.get("scenes")) for t in trains if t.get("scenes")}) or [str(cfg.get("scenes") or "sim")]
        scenes = {"source": "simulator", "name": ", ".join(named)}
    profile = ({"source": "own", "name": ", ".join(sorted(str(n) for n in names))} if names
               else {"source": "paper", "name": "paper"})
    return {"scenes": scenes, "profile": profile}


def is_own(src: Mapping[str, Any]) -> bool:
    """True when the study ran on a lab's own scenes or profile (its differences from the paper
    are then differences of sources, not findings of a reproduction)."""
    return src["scenes"]["source"] == "file" or src["profile"]["source"] == "own"


def headline(table_ii: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each configuration's headline metrics, ours (mean, SD, n) beside the paper's; steps both on
    our count and on the paper's apparent count (ours + 1, docs/design.md#step-counts)."""
    rows = []
    for row in table_ii["rows"]:
        values = {}
        for key in HEADLINE_KEYS:
            v = row["values"][key]
            values[key] = {"mean": v["mean"], "sd": v["sd"], "n": v["n"], "paper": v["paper"],
                           "paper_count": stats.paper_count(key, v["mean"])}
        rows.append({"label": row["label"], "method": row["method"], "mode": row["mode"], "values": values})
    return rows


def claim_counts(cl: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """How many claims hold, are equivalent (the null claim, by TOST), are not significant, do
    not hold, are inconclusive or not testable."""
    counts = dict.fromkeys(COUNTED, 0)
    for c in cl:
        by_equivalence = (c.get("family") or {}).get("correction") == "intersection-union"
        key = EQUIVALENT if by_equivalence and c["verdict"] == claims.HOLDS else c["verdict"]
        counts[key] = counts.get(key, 0) + 1
    return counts


def _size(d: Mapping[str, Any]) -> float:
    """How large a difference is, to rank them: its relative distance from the paper's value. One
    from a paper's 0 has no relative size (any value is infinitely far) and ranks after those
    that have; a significance verdict that differs ranks after every value."""
    ours, quoted = d.get("ours"), d.get("paper")
    if ours is None or quoted is None:
        return -1.0
    return abs(ours - quoted) / abs(quoted) if quoted else 0.0


def likely_reasons(d: Mapping[str, Any], sc: Mapping[str, Any], src: Mapping[str, Any]) -> list[str]:
    """Why a difference from the paper is there, most likely: what this study did unlike the
    paper (its scale, its scenes, its profile) first, then what is known of the quantity."""
    reasons = []
    if not sc["paper_scale"]:
        reasons.append(f"{sc['seeds']} seeds x {', '.join(f'{t:,}' for t in sc['training_episodes']) or '?'} training "
                       f"episodes instead of the paper's {paper.SEEDS} x {paper.TRAINING_EPISODES:,}: less training, "
                       "and means that move with seed-to-seed noise")
    if src["scenes"]["source"] == "file":
        reasons.append(f"trained and scored on the lab's scenes ({src['scenes']['name']}), not on simulator scenes")
    if src["profile"]["source"] == "own":
        reasons.append(f"scored with the saliency profile {src['profile']['name']!r}, not the paper's tables")
    key, method = d.get("metric"), d.get("method")
    if "significance" in d.get("rules", ()):
        reasons.append(f"a test's verdict turns on its seeds ({sc['seeds']} here) and the effect's size; Table IV's "
                       "power column says how many seeds would settle it")
    elif key == "avg_steps":
        reasons.append("the paper does not define its step count: compared as ours + 1 (docs/design.md#step-counts), "
                       "an inference, and a failure counts as 50 steps here")
    elif key == "resets":
        reasons.append("resets count the training episodes that reach the threshold tau = 10 steps, so they follow "
                       "how fast the learner converges under this project's settings (docs/design.md#habituation)")
    elif key in ("confidence", "q_margin", "transfer_score"):
        reasons.append("softmax confidence (temperature 1) scales with the Q-values, which follow the reward scale "
                       "and the learner's settings the paper leaves open (docs/design.md#confidence-metrics)"
                       + ("; the transfer score is 20 % confidence" if key == "transfer_score" else ""))
    elif key == "first_gaze_accuracy":
        reasons.append("the baselines are scored on this study's test states, drawn from the simulator; the paper's "
                       "are not published (docs/design.md#test-sets)")
    if method == "mol":
        reasons.append("MOL's objectives and weights are this project's: the paper gives none "
                       "(docs/design.md#mols-objectives)")
    return reasons


def largest_differences(diffs: Sequence[Mapping[str, Any]], sc: Mapping[str, Any], src: Mapping[str, Any],
                        n: int = LARGEST) -> list[dict[str, Any]]:
    """The ``n`` largest differences from the paper (by relative size), each with its likely reasons."""
    ranked = sorted(enumerate(diffs), key=lambda item: (-_size(item[1]), item[0]))[:n]
    return [{"text": d["text"], "what": d["what"],
             "relative": abs(d["ours"] - d["paper"]) / abs(d["paper"]) if d.get("ours") is not None and d.get("paper") else None,
             "reasons": likely_reasons(d, sc, src)} for _, d in ranked]


def overview(runs: Sequence[RunRecord], results: Mapping[str, Any], config: Any = None) -> dict[str, Any]:
    """The summary of one protocol's runs and their :func:`rlbam.study.summary.summary`."""
    sc = scale(runs)
    src = sources(runs, config)
    return {"scale": sc, **src, "own_sources": is_own(src), "headline": headline(results["table_ii"]),
            "claims": claim_counts(results["claims"]), "claims_total": len(results["claims"]),
            "differences_total": len(results["differences"]),
            "largest_differences": largest_differences(results["differences"], sc, src)}


__all__ = ["COUNTED", "EQUIVALENT", "HEADLINE_KEYS", "claim_counts", "headline", "is_own", "largest_differences",
           "likely_reasons", "overview", "scale", "sources"]
