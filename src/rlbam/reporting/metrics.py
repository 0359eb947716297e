"""The metric table: every number a study reports about a run, in one place (docs/design.md#how-to-add-a-metric).

One :class:`Metric` row per metric says what the statistics, the adaptive-habituation
comparison, the report, the figures, the paper comparison and the differences need to know:
its key, its label, how many decimals it is shown with, whether higher or lower is better,
the paper's Table II key (if the paper reports it), the Holm family of Table IV's HAB-vs-EPS
tests it belongs to (``None``: not tested there), and where a run record holds it (its
field path). The modules that show metrics read the views below; none keeps its own list.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: Table IV's family of HAB-vs-EPS tests (the scores on the test set); Holm runs within it,
#: split into the paper's rows and the added ones (rlbam.study.families).
TABLE_IV = "table-iv"


@dataclass(frozen=True)
class Metric:
    """One metric of a run.

    Attributes:
        key: its name in run records, statistics and the report's tables.
        label: its display name.
        decimals: digits shown after the point.
        better: ``"higher"`` or ``"lower"`` (e.g. steps: fewer is better).
        paper_key: its key in the paper's Table II (``rlbam.reporting.paper.TABLE_II``), None
            when the paper does not report it.
        family: the Holm family of Table IV it is tested in (:data:`TABLE_IV`), None when Table
            IV leaves it out (the training figures).
        source: its field path in a run record (rlbam.files.run_record.RunRecord, read with
            ``value_at``): ``evaluation.metrics.KEY`` (the test set's scores, the default),
            ``evaluation.generalisation.KEY`` (fresh held-out scenes) or ``training.FIELD``
            (the training totals).
        table_ii: shown in Table II (mean +- SD per configuration).
    """

    key: str
    label: str
    decimals: int
    better: Literal["higher", "lower"]
    paper_key: str | None = None
    family: str | None = TABLE_IV
    source: str = ""
    table_ii: bool = True

    def __post_init__(self) -> None:
        if self.better not in ("higher", "lower"):
            raise ValueError(f"better: must be 'higher' or 'lower' (got {self.better!r}) for metric {self.key!r}")
        if not self.source:
            object.__setattr__(self, "source", f"evaluation.metrics.{self.key}")

    @property
    def lower_is_better(self) -> bool:
        return self.better == "lower"


#: Every metric, in display order.
TABLE: tuple[Metric, ...] = (
    Metric("success_rate", "Success rate", 3, "higher", paper_key="success"),
    Metric("first_gaze_accuracy", "First-gaze accuracy", 3, "higher"),
    Metric("avg_steps", "Avg steps (all episodes, a failure as 50)", 2, "lower", paper_key="steps"),
    Metric("avg_steps_success", "Avg steps (successful episodes only)", 2, "lower"),
    Metric("confidence", "Softmax confidence", 3, "higher", paper_key="confidence"),
    Metric("q_margin", "Q-margin", 2, "higher", paper_key="margin"),
    Metric("certainty", "Action certainty", 3, "higher"),
    Metric("transfer_score", "Transfer score", 3, "higher", paper_key="transfer"),
    Metric("normalised_reward", "Normalised reward", 3, "higher"),
    Metric("gen_first_gaze_accuracy", "Generalisation first-gaze accuracy", 3, "higher",
           source="evaluation.generalisation.first_gaze_accuracy"),
    # from training: the paper does not say whether its step figures are test or training
    # episode lengths, so Table II shows both; not in Table IV's family
    Metric("train_mean_steps", "Training episode length", 2, "lower", family=None, source="training.mean_steps"),
    # the adaptive-habituation comparison's (docs/design.md#adaptive-habituation)
    Metric("train_success_rate", "Training success rate", 3, "higher", family=None,
           source="training.success_rate", table_ii=False),
    Metric("reset_episodes", "Reset episodes / run", 1, "lower", family=None, source="training.reset_episodes",
           table_ii=False),
)
BY_KEY: dict[str, Metric] = {m.key: m for m in TABLE}


def metric(key: str) -> Metric:
    """The row of ``key`` (KeyError naming the key and the choices)."""
    try:
        return BY_KEY[key]
    except KeyError:
        raise KeyError(f"metric: no metric {key!r}; expected one of {', '.join(BY_KEY)}") from None


def labels(family: str | None = TABLE_IV) -> dict[str, str]:
    """{key: label} of the metrics of a Table IV family (default: the tested ones), in order."""
    return {m.key: m.label for m in TABLE if m.family == family}


#: The tested metrics (Table IV's family, the test set's scores): {key: label}.
TESTED: dict[str, str] = labels(TABLE_IV)
#: Table II's metrics from training: {key: label}.
TABLE_II_TRAINING: dict[str, str] = {m.key: m.label for m in TABLE if m.table_ii and m.family is None}
#: {key: decimals} of every metric.
DECIMALS: dict[str, int] = {m.key: m.decimals for m in TABLE}
#: The metrics where lower is better.
LOWER_IS_BETTER: frozenset[str] = frozenset(m.key for m in TABLE if m.lower_is_better)
#: {key: the paper's Table II key} of the metrics the paper reports, in order.
PAPER_KEYS: dict[str, str] = {m.key: m.paper_key for m in TABLE if m.paper_key is not None}
#: {key: field path}: where a run record holds each metric.
SOURCES: dict[str, str] = {m.key: m.source for m in TABLE}


__all__ = ["BY_KEY", "DECIMALS", "LOWER_IS_BETTER", "Metric", "PAPER_KEYS", "SOURCES", "TABLE", "TABLE_II_TRAINING",
           "TABLE_IV", "TESTED", "labels", "metric"]
