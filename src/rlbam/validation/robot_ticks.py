"""A robot's decision log scored as trials: 30 Hz ticks grouped into stretches of one true target.

A line of ``rlbam validate --trials`` that carries the decision record's ``source`` (every
line of ``rlbam run``'s output and every ``/rlbam/decision`` message) is one *tick* of the 30 Hz
loop, not one trial: consecutive ticks see nearly the same scene, so scoring each as an
independent trial would make the confidence intervals far too narrow
(docs/design.md#robot-logs-scored-as-trials). Here

* a tick whose ``source`` is ``policy`` or ``hold`` (the gaze the robot held, decided on live
  perception) and that has a ``truth`` is *scored*;
* consecutive scored ticks with the same truth and the same category form one *trial*; a new
  truth starts a new trial once it has held for ``min_trial_s`` (0.5 s), and a briefer change
  (perception flicker) stays in the trial around it; a trial's decision is the target the robot
  looked at for most of its ticks (the first such target on a tie), its confidence and margin
  the means over its ticks, its oversight flag set when most of its ticks were flagged; any
  other tick ends the trial;
* ``stale``, ``empty`` and ``invalid_q`` ticks, and scored-source ticks without a truth (no
  perception received: ``bag2jsonl`` writes ``"truth": null`` then), are never counted as a
  wrong gaze: they are counted apart, each with its own checks (:class:`TickReport`).

The grouping streams: a tick is folded into the current trial and dropped, so memory grows with
the number of trials, not of ticks.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from rlbam.validation.protocol import TrialResult

SCORED_SOURCES = ("policy", "hold")
SCANNING_SOURCES = ("empty", "stale", "invalid_q")
ENVIRONMENT = "environment"
#: Onset ages kept for the report's median (a log of hours goes stale a few hundred times at most).
KEEP_ONSETS = 10_000


@dataclass
class _Open:
    """The trial being grown: counts only, no tick kept."""

    truth: str
    category: str
    line: int
    ticks: int = 0
    targets: Counter = field(default_factory=Counter)
    conf_sum: float = 0.0
    margin_sum: float = 0.0
    with_q: int = 0
    flagged: int = 0


@dataclass
class TickReport:
    """What the ticks of a robot log did, tick by tick and by source, with the fallback checks."""

    stale_after_s: float
    rate_hz: float
    ticks: int = 0
    by_source: Counter = field(default_factory=Counter)
    scored: int = 0
    scored_correct: int = 0
    #: policy/hold ticks without a truth (no perception received at that tick): not scored
    no_truth: int = 0
    stale_not_scanning: int = 0  # stale ticks that did not look at the environment
    empty_not_scanning: int = 0
    empty_truth_not_environment: int = 0  # the robot saw nobody, the truth says someone was there
    fallback_not_flagged: int = 0  # invalid_q ticks without the oversight flag
    #: decisions made on perception older than the staleness limit (should have been stale)
    late_decisions: int = 0
    ages_checked: int = 0  # policy/hold ticks that carry age_s
    stale_onsets: int = 0
    onset_ages_s: list[float] = field(default_factory=list)
    onsets_late: int = 0  # onsets whose age is beyond the limit plus one tick
    trials: int = 0
    trials_correct: int = 0
    min_trial_s: float = 0.5

    @property
    def tolerance_s(self) -> float:
        """One tick: ages are sampled at tick times, so the first stale tick comes up to a period late."""
        return 1.0 / self.rate_hz

    def to_dict(self) -> dict[str, Any]:
        import statistics

        from rlbam.validation.analysis import wilson

        onsets = self.onset_ages_s
        lo, hi = wilson(self.scored_correct, self.scored)
        tlo, thi = wilson(self.trials_correct, self.trials)
        return {
            "ticks": self.ticks, "by_source": dict(self.by_source), "scored_ticks": self.scored,
            "scored_correct": self.scored_correct,
            "tick_accuracy": self.scored_correct / self.scored if self.scored else None,
            # a Wilson interval over ticks treats correlated ticks as independent: shown to say so
            "tick_ci_if_independent": [lo, hi], "trials": self.trials,
            "trials_correct": self.trials_correct, "min_trial_s": self.min_trial_s,
            "trial_accuracy": self.trials_correct / self.trials if self.trials else None, "trial_ci": [tlo, thi],
            "no_truth": self.no_truth, "stale_after_s": self.stale_after_s, "rate_hz": self.rate_hz,
            "checks": {
                "stale_not_scanning": self.stale_not_scanning, "empty_not_scanning": self.empty_not_scanning,
                "empty_truth_not_environment": self.empty_truth_not_environment,
                "fallback_not_flagged": self.fallback_not_flagged,
                "late_decisions": self.late_decisions, "ages_checked": self.ages_checked,
                "stale_onsets": self.stale_onsets, "onsets_late": self.onsets_late,
                "onset_age_s": {"min": min(onsets), "median": statistics.median(onsets), "max": max(onsets)}
                if onsets else None,
            },
        }


@dataclass(frozen=True)
class _Tick:
    key: tuple[str, str]  # (truth, category)
    target: str
    confidence: float | None
    margin: float | None
    oversight: bool
    line: int


class TickGrouper:
    """Folds ticks, in file order, into trials (:class:`TrialResult`) and a :class:`TickReport`.

    A new true target starts a trial once it has held for ``min_trial_s``; a shorter change of
    the truth (perception flicker) stays in the trial around it. Only the ticks of such a
    pending change are held (at most a few times ``min_trial_s`` of them)."""

    def __init__(self, stale_after_s: float, rate_hz: float, min_trial_s: float = 0.5) -> None:
        self.report = TickReport(stale_after_s, rate_hz, min_trial_s=min_trial_s)
        self.open: _Open | None = None
        self.prev_source: str | None = None
        self.need = max(1, round(min_trial_s * rate_hz))  # ticks a new truth must hold
        self.pending: list[_Tick] = []
        self.run_len = 0  # the trailing run of one key in pending

    def _absorb(self, ticks: list[_Tick]) -> None:
        """Ticks into the open trial; with none open, into a new one of their most common truth
        (a short stretch with no trial around it is a trial of its own, not flicker)."""
        if not ticks:
            return
        if self.open is None:
            keys = Counter(tk.key for tk in ticks)
            key = max(keys.items(), key=lambda kv: kv[1])[0]
            self.open = _Open(key[0], key[1], ticks[0].line)
        o = self.open
        for tk in ticks:
            o.ticks += 1
            o.targets[tk.target] += 1
            o.flagged += bool(tk.oversight)
            if tk.confidence is not None and tk.margin is not None:
                o.conf_sum += tk.confidence
                o.margin_sum += tk.margin
                o.with_q += 1

    def _close(self, index: int) -> TrialResult | None:
        trial, self.open = self.open, None
        if trial is None:
            return None
        # most ticks; on a tie the target reached first (Counter keeps insertion order)
        target = max(trial.targets.items(), key=lambda kv: kv[1])[0]
        self.report.trials += 1
        self.report.trials_correct += target == trial.truth
        return TrialResult(index, trial.category, trial.truth, target,
                           trial.conf_sum / trial.with_q if trial.with_q else None,
                           trial.margin_sum / trial.with_q if trial.with_q else None,
                           trial.flagged * 2 > trial.ticks, None, trial.line, None)

    def _end_stretch(self, index: int) -> list[TrialResult]:
        """A tick that is not scored: the pending change is flicker at the trial's end; close it."""
        self._absorb(self.pending)
        self.pending, self.run_len = [], 0
        closed = self._close(index)
        return [] if closed is None else [closed]

    def _scored(self, tk: _Tick, index: int) -> list[TrialResult]:
        o = self.open
        if o is not None and tk.key == (o.truth, o.category):
            self._absorb(self.pending)  # the change did not hold: flicker
            self.pending, self.run_len = [], 0
            self._absorb([tk])
            return []
        same = bool(self.pending) and self.pending[-1].key == tk.key
        self.pending.append(tk)
        self.run_len = self.run_len + 1 if same else 1
        if self.run_len < self.need:
            if len(self.pending) > 4 * self.need:  # a truth that never settles: keep it in the trial
                self._absorb(self.pending[:-self.run_len])
                self.pending = self.pending[-self.run_len:]
            return []
        head, run = self.pending[:-self.run_len], self.pending[-self.run_len:]
        closed = None
        if self.open is not None:
            self._absorb(head)
            closed = self._close(index)
            head = []
        self.open = _Open(tk.key[0], tk.key[1], (head or run)[0].line)
        self._absorb(head + run)
        self.pending, self.run_len = [], 0
        return [] if closed is None else [closed]

    def add(self, data: dict[str, Any], tick: TrialResult, index: int) -> list[TrialResult]:
        """One tick (its record, and its fields parsed as a trial); returns the trials it closed."""
        r = self.report
        source = data["source"]
        r.ticks += 1
        r.by_source[source] += 1
        age = data.get("age_s")
        closed: list[TrialResult] = []
        if source in SCORED_SOURCES:
            if isinstance(age, (int, float)):
                r.ages_checked += 1
                r.late_decisions += age > r.stale_after_s + 1e-9
            if tick.truth is None:
                r.no_truth += 1
                closed = self._end_stretch(index)
            else:
                r.scored += 1
                r.scored_correct += tick.target == tick.truth
                closed = self._scored(_Tick((tick.truth, tick.category), tick.target, tick.confidence, tick.margin,
                                            bool(tick.oversight), tick.line or 0), index)
        else:
            closed = self._end_stretch(index)
            scanning = tick.target == ENVIRONMENT
            if source == "stale":
                r.stale_not_scanning += not scanning
                if self.prev_source is not None and self.prev_source != "stale":
                    r.stale_onsets += 1
                    if isinstance(age, (int, float)):
                        if len(r.onset_ages_s) < KEEP_ONSETS:
                            r.onset_ages_s.append(float(age))
                        r.onsets_late += age > r.stale_after_s + r.tolerance_s + 1e-9
            elif source == "empty":
                r.empty_not_scanning += not scanning
                r.empty_truth_not_environment += tick.truth is not None and tick.truth != ENVIRONMENT
            else:  # invalid_q: the scanning fallback, always flagged
                r.fallback_not_flagged += not tick.oversight
        self.prev_source = source
        return closed

    def finish(self, index: int) -> list[TrialResult]:
        return self._end_stretch(index)


def tick_rows(report: Mapping[str, Any]) -> list[list[str]]:
    """The report's rows: tick- and trial-level accuracy side by side, then the fallback checks."""
    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.1f} %"

    c = report["checks"]
    lo, hi = report["tick_ci_if_independent"]
    trial = report.get("trial_accuracy")
    tci = report.get("trial_ci") or [None, None]
    rows = [
        ["ticks in the log", str(report["ticks"]), ", ".join(f"{k} {v}" for k, v in report["by_source"].items())],
        ["scored ticks (policy, hold, with a truth)", str(report["scored_ticks"]), "the robot's gaze on live perception"],
        ["tick-level accuracy", pct(report["tick_accuracy"]),
         f"95 % CI {pct(lo)}-{pct(hi)} only if ticks were independent (they are not)"],
        ["trials (stretches of one true target)", str(report["trials"]),
         f"a new truth starts one after {report['min_trial_s']:g} s; the unit of Table VI's intervals"],
        ["trial-level accuracy", pct(trial), f"Wilson 95 % CI over trials {pct(tci[0])}-{pct(tci[1])}"],
        ["policy/hold ticks without a truth", str(report["no_truth"]), "no perception received (in the bag): not scored"],
        ["stale ticks not scanning", str(c["stale_not_scanning"]), "must be 0: stale -> scanning gaze"],
        ["stale onsets", str(c["stale_onsets"]),
         "-" if c["onset_age_s"] is None else
         "perception age at onset {min:.3f} / {median:.3f} / {max:.3f} s (min / median / max)".format(**c["onset_age_s"])],
        ["stale onsets later than the limit + 1 tick", str(c["onsets_late"]),
         f"limit {report['stale_after_s']:g} s + {1 / report['rate_hz']:.3f} s"],
        ["decisions on perception older than the limit", str(c["late_decisions"]),
         f"must be 0 (of {c['ages_checked']} ticks with age_s)"],
        ["empty ticks not scanning", str(c["empty_not_scanning"]), "must be 0"],
        ["empty ticks whose truth has someone", str(c["empty_truth_not_environment"]), "perception missed a person"],
        ["invalid_q ticks not flagged", str(c["fallback_not_flagged"]), "must be 0"],
    ]
    return rows


TICK_HEADERS = ["robot log", "value", "meaning"]
