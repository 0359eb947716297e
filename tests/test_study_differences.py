"""rlbam.study.differences: where ours differ from the paper, from computed tables (the 2 SD and
10 % rules, and significance verdicts that disagree)."""

from __future__ import annotations

import pytest

from rlbam.reporting import paper
from rlbam.study import stats
from rlbam.study.differences import differences


def table_ii(means: dict[str, tuple[float, float | None]]) -> dict:
    """Table II with one configuration, DQL-EPS: ``{metric: (mean, sd)}`` over 9 runs."""
    values = {}
    for key in stats.PAPER_TABLE_II_KEYS:
        mean, sd = means.get(key, (None, None))
        values[key] = {"n": 9, "mean": mean, "sd": sd, "paper": stats.paper_ii("dql", "eps", key)}
    return {"rows": [{"label": "DQL-EPS", "values": values}]}


NO_ROWS = {"table_iii": {"rows": []}, "table_iv": {"rows": []}, "table_v": {"rows": []}}


def found(means: dict[str, tuple[float, float | None]]) -> list[dict]:
    return differences([], None, tables={"table_ii": table_ii(means), **NO_ROWS})


def test_a_mean_differs_by_more_than_2_sd_or_10_percent():
    quoted = stats.paper_ii("dql", "eps", "transfer_score")
    assert quoted is not None
    near = found({"transfer_score": (quoted * 1.05, 1.0)})  # 5 %, within 2 SD
    assert near == []
    by_rel = found({"transfer_score": (quoted * 1.2, 10.0)})  # 20 % off, but within 2 SD
    assert [d["rules"] for d in by_rel] == [["10 %"]]
    by_sd = found({"transfer_score": (quoted * 1.05, 0.01)})  # 5 %, many SDs
    assert [d["rules"] for d in by_sd] == [["2 SD"]]
    text = by_rel[0]["text"]
    assert text.startswith("DQL-EPS transfer score: ") and "+20 %" in text and "higher than the paper reports" in text


def test_steps_are_compared_with_the_paper_on_its_count():
    quoted = stats.paper_ii("dql", "eps", "avg_steps")
    # ours over every episode is the paper's minus its apparent offset of one: the same, no finding
    assert found({"avg_steps": (quoted - stats.PAPER_STEP_OFFSET, 0.01)}) == []
    # a raw comparison would call 1.31 steps "lower than the paper" (2.31); on like terms it is equal
    lower = found({"avg_steps": (quoted * 0.7 - stats.PAPER_STEP_OFFSET, 0.01)})
    assert len(lower) == 1 and lower[0]["what"].startswith("DQL-EPS avg steps on the paper's count")
    assert lower[0]["ours"] == pytest.approx(quoted * 0.7) and "lower than the paper reports" in lower[0]["text"]


def test_a_significance_verdict_that_disagrees_with_the_papers_is_a_finding():
    (method, metric), pp = next(((k, v) for k, v in paper.TABLE_IV.items() if v["p"] < stats.ALPHA))
    row = {"method": method, "metric": metric, "name": stats.METRICS[metric], "n_pairs": 9, "significant": False,
           "p_holm": 0.4, "d": 0.1, "paper": pp}
    out = differences([], None, tables={"table_ii": {"rows": []}, **NO_ROWS, "table_iv": {"rows": [row]}})
    assert [d["rules"] for d in out] == [["significance"]]
    assert "not significant here (Holm p = 0.400, d = 0.10)" in out[0]["text"]
    assert differences([], None, tables={"table_ii": {"rows": []}, **NO_ROWS,
                                         "table_iv": {"rows": [{**row, "significant": True}]}}) == []
