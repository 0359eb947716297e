"""Everything computed from one protocol's runs, as ``statistics.json`` stores it: the data
issues, Tables II-V (:mod:`rlbam.study.stats`), the baselines and the stress set
(:mod:`rlbam.study.baselines`), the paper's claims (:mod:`rlbam.study.claims`) and the
differences from the paper (:mod:`rlbam.study.differences`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rlbam.files.run_record import RunRecord
from rlbam.study import stats
from rlbam.study.baselines import baselines_table, stress_table
from rlbam.study.claims import claims
from rlbam.study.completeness import completeness
from rlbam.study.differences import differences


def summary(runs: Sequence[RunRecord], baselines: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Every table, claim and difference of the runs in one JSON-ready dict."""
    runs = list(runs)
    tables = {"table_ii": stats.table_ii(runs), "table_iii": stats.table_iii(runs), "table_iv": stats.table_iv(runs),
              "table_v": stats.table_v(runs)}
    return {
        "issues": stats.check_runs(runs),
        **tables,
        "baselines": baselines_table(baselines),
        "stress": stress_table(runs, baselines),
        "claims": claims(runs, baselines, tables=tables),
        "differences": differences(runs, baselines, tables=tables),
        "completeness": completeness(runs),
    }
