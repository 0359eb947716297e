"""The study report's opening: its summary (what was run, the headline numbers beside the paper's,
the claim counts, the largest differences) and the words that follow the study's real sources
(scale banner, protocol, own scenes and profile). Split from :mod:`rlbam.study.report`, which
builds the rest of the document."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rlbam.reporting.document import Banner, Bullets, Doc, Heading, Para, Table
from rlbam.reporting.numbers import fmt_mean_sd, fmt_quoted
from rlbam.study import claims, overview, protocols, stats

def count_text(n: int, one: str, many: str | None = None) -> str:
    return f"{n:,} {one if n == 1 else (many or one + 's')}"


def scale_text(sc: Mapping[str, Any]) -> str:
    """``3 seeds x 1,500 training episodes per run, 300 test episodes per run``."""
    train = " or ".join(f"{t:,}" for t in sc["training_episodes"]) or "?"
    test = " or ".join(f"{t:,}" for t in sc["test_episodes"]) or "?"
    return f"{count_text(sc['seeds'], 'seed')} x {train} training episodes per run, {test} test episodes per run"


def scale_banner(sc: Mapping[str, Any]) -> str:
    """The banner of a study below the paper's scale, naming the scale that would settle it."""
    pp = sc["paper"]
    return (f"**Indicative only: this study is below the paper's scale.** It ran {scale_text(sc)}; the paper's "
            f"study is {pp['seeds']} seeds x {pp['training_episodes']:,} training episodes per run, "
            f"{pp['test_episodes']:,} test episodes per run (`rlbam study --scale paper`). With fewer seeds and "
            "shorter training a verdict or a difference from the paper can come from seed-to-seed noise: "
            "read the verdicts and differences as indicative only.")


def protocol_text(protocol: str, src: Mapping[str, Any] | None) -> str:
    """The protocol in words, naming a lab's scene file where the runs trained on one."""
    if src and src["scenes"]["source"] == "file":
        name = src["scenes"]["name"]
        if protocol == "held-out":
            return (f"held-out (training on the train part of {name}, scoring its held-out test part, split by "
                    "group; no test state is trained on)")
        if protocol == "seen":
            return f"seen (training on {name} and, in half the episodes, on the test states themselves)"
    return protocols.PROTOCOL_NAMES.get(protocol, protocol)


def scenes_text(src: Mapping[str, Any]) -> str:
    sc = src["scenes"]
    if sc["source"] == "file":
        split = (f"; test fraction {sc['test_fraction']:g}, split seed {sc['split_seed']}"
                 if sc.get("test_fraction") is not None else "")
        return f"the lab's scene file {sc['name']} (`--scenes`, {sc['path']}{split})"
    return f"simulator scenes ({sc['name']}): each run's own seeded pool, scored on the 51 test states"


def profile_text(src: Mapping[str, Any]) -> str:
    pr = src["profile"]
    return "the paper's tables (Table I)" if pr["source"] == "paper" else f"the lab's profile {pr['name']!r} (`--profile`)"


def sources_phrase(src: Mapping[str, Any]) -> str:
    """``the lab's scenes lab.jsonl and profile 'lab'`` (the parts that are the lab's own)."""
    own_scenes, own_profile = src["scenes"]["source"] == "file", src["profile"]["source"] == "own"
    scenes, profile = f"scenes {src['scenes']['name']}", f"saliency profile {src['profile']['name']!r}"
    if own_scenes and own_profile:
        return f"the lab's {scenes} and {profile}"
    if own_scenes:
        return f"the lab's {scenes} (the paper's saliency tables)"
    if own_profile:
        return f"the lab's {profile} (simulator scenes)"
    return "the paper's sources"


def differences_kind(ov: Mapping[str, Any] | None) -> str:
    """What the differences from the paper are: a reproduction's findings on the paper's sources,
    differences of sources on a lab's own."""
    if ov is not None and ov["own_sources"]:
        return (f"These are differences between this study on {sources_phrase(ov)} and the paper's study on its "
                "simulator scenes and tables; they say how the lab's setting differs, not whether the paper reproduces")
    return "These are findings of this reproduction, not errors of the report"


def summary_section(doc: Doc, ov: Mapping[str, Any], protocol: str) -> None:
    """The report's opening: what was run, the headline numbers, the claims, the largest differences."""
    sc = ov["scale"]
    doc.add(Heading(2, "Summary"))
    if not sc["paper_scale"]:
        doc.add(Banner(scale_banner(sc)))
    src = {"scenes": ov["scenes"], "profile": ov["profile"]}
    doc.add(Bullets([
        f"**Scale**: {scale_text(sc)}" + (" (the paper's)." if sc["paper_scale"] else "."),
        f"**Protocol**: {protocol_text(protocol, src)}.",
        f"**Scenes**: {scenes_text(src)}.",
        f"**Saliency profile**: {profile_text(src)}.",
    ]))
    headers = ["Configuration", "n"]
    for key in overview.HEADLINE_KEYS:
        name = "Avg steps, the paper's count (ours + 1)" if key == "avg_steps" else stats.METRICS[key]
        headers += [name, "paper"]
    rows = []
    for row in ov["headline"]:
        cells = [row["label"], str(row["values"][overview.HEADLINE_KEYS[0]]["n"])]
        for key in overview.HEADLINE_KEYS:
            v = row["values"][key]
            d = stats.DECIMALS[key]
            shown = {"mean": v["paper_count"], "sd": v["sd"]} if key == "avg_steps" else v
            column = [r["values"][key]["paper"] for r in ov["headline"]]
            cells += [fmt_mean_sd(shown, d), fmt_quoted(v["paper"], d, column)]
        rows.append(cells)
    doc.add(Table(headers, rows, f"Headline numbers, mean ± SD over seeds, beside the paper's Table II (protocol "
                                 f"{protocol}; every metric in section 2)"))
    counts = ov["claims"]
    shown = [claims.verdict_count(v, n) for v, n in counts.items() if n or v in overview.COUNTED[:4]]
    doc.add(Para(f"**The paper's {ov['claims_total']} claims** (section 7): " + ", ".join(shown) + "."
                 + (" Indicative only at this scale." if not sc["paper_scale"] else "")))
    largest = ov["largest_differences"]
    if not largest:
        doc.add(Para("**Differences from the paper** (section 9): none beyond 2 SD of our runs or 10 % of the "
                     "paper's value."))
        return
    doc.add(Para(f"**Differences from the paper**: {ov['differences_total']} in all (section 9"
                 + ("; differences of sources, not of a reproduction" if ov["own_sources"] else "")
                 + f"). The {len(largest)} largest, with their likely reasons:"),
            Bullets([f"{d['text']} *Likely:* {'; '.join(d['reasons'])}." if d["reasons"] else d["text"]
                     for d in largest]))


# ----------------------------------------------------------------------------- entry point
