"""rlbam.study.summary: what ``statistics.json`` holds for one protocol's runs."""

from __future__ import annotations

import json

from rlbam.study.summary import summary


def test_the_summary_of_no_runs_is_strict_json_with_every_section():
    s = summary([])
    assert list(s) == ["issues", "table_ii", "table_iii", "table_iv", "table_v", "baselines", "stress", "claims",
                       "differences", "completeness"]
    assert [c["id"] for c in s["claims"]] == list(range(1, 13))
    assert {c["verdict"] for c in s["claims"]} == {"not testable"} and s["differences"] == []
    json.dumps(s, allow_nan=False)
