"""A lab's own logged robot trials (JSON lines): decisions with their annotated ground truth."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from rlbam.files import jsonio
from rlbam.files.atomic_io import atomic_write_text
from rlbam.files.checks import is_int, is_number
from rlbam.runtime.core import CoreConfig
from rlbam.runtime.decision import DECISION_SOURCES, OversightConfig
from rlbam.runtime.sinks import DECISION_EVENT_FIELDS, RUN_LOG_EVENTS
from rlbam.world.saliency import RATE_HZ
from rlbam.world.scene import (
    TARGETS,
    Scene,
    SceneError,
    parse_scene,
)
from rlbam.validation.protocol import (
    CATEGORIES,
    CATEGORY_PERSONS,
    TRIAL_OPTIONAL,
    TRIAL_REQUIRED,
    UNSPECIFIED,
    TrialResult,
)
from rlbam.validation.robot_ticks import TickGrouper, TickReport

#: A tick's sources: the decision core's, and the fallback for unusable Q-values.
TICK_SOURCES = (*DECISION_SOURCES, "invalid_q")
#: ``rlbam run --log``'s events (runtime.sinks.RunLog): its ``decision`` events are ticks (their
#: truth the EA target of the scene decided on), the others the run's own record, not decisions.
#: Of a decision event's own fields, ``tick`` is also a decision record's; the rest are dropped.
RUN_LOG_ONLY = tuple(f for f in DECISION_EVENT_FIELDS if f != "tick")


# --------------------------------------------------------------------------- a lab's trials


@dataclass(frozen=True)
class TrialProblem:
    line: int
    field: str
    value: Any
    reason: str

    def __str__(self) -> str:
        text = repr(self.value)
        text = text if len(text) <= 60 else text[:57] + "..."
        return f"line {self.line}: {self.field}: {self.reason} (got {text})"


#: Malformed lines listed one by one (in the error, or as warnings); the rest are counted.
SHOW_PROBLEMS = 20


class TrialsFileError(ValueError):
    """A trials file with malformed lines; ``problems`` lists the first :data:`SHOW_PROBLEMS`
    (line, field, reason), ``count`` how many there are in all, ``overlong`` how many of them
    were longer than the line limit (read past, not parsed), ``read`` how many trials the other lines gave."""

    def __init__(self, path: str | Path, problems: Sequence[TrialProblem], count: int | None = None,
                 overlong: int = 0, read: int = 0):
        self.path = str(path)
        self.problems = list(problems)
        self.count = len(self.problems) if count is None else count
        self.overlong = overlong
        self.read = read  # the trials read from the good lines
        shown = "\n  ".join(str(p) for p in self.problems[:SHOW_PROBLEMS])
        more = f"\n  ... and {self.count - len(self.problems[:SHOW_PROBLEMS])} more" \
            if self.count > len(self.problems[:SHOW_PROBLEMS]) else ""
        super().__init__(f"{path}: {self.count} malformed line(s):\n  {shown}{more}")


_MISSING = object()


def _category_of_scene(scene: Scene) -> str:
    n = len(scene.persons)
    for cat, k in CATEGORY_PERSONS.items():
        if k == n:
            return cat
    return f"{n} persons"


def parse_trial(data: Any, line: int, index: int, oversight: OversightConfig = OversightConfig()) -> TrialResult:
    """One logged trial (a decoded JSON object); raises :class:`TrialProblem` as ValueError."""
    def bad(fld: str, value: Any, reason: str) -> ValueError:
        err = ValueError(reason)
        err.problem = TrialProblem(line, fld, value, reason)  # type: ignore[attr-defined]
        return err

    if not isinstance(data, dict):
        raise bad("trial", data, "must be a JSON object")
    for key in data:
        if key not in TRIAL_REQUIRED + TRIAL_OPTIONAL:
            raise bad(key, data[key], f"unknown field; expected {', '.join(TRIAL_REQUIRED + TRIAL_OPTIONAL)}")
    for key in TRIAL_REQUIRED:
        if key not in data:
            raise bad(key, "<missing>", "required field is missing")
    tick = "source" in data  # a decision record: one tick of the 30 Hz loop (robot_ticks)
    if tick and data["source"] not in TICK_SOURCES:
        raise bad("source", data["source"], f"must be one of {', '.join(TICK_SOURCES)}")
    names: dict[str, Any] = {}
    for key in ("target", "truth"):
        value = data[key]
        if key == "truth" and value is None and tick:
            names[key] = None  # a tick without perception received: counted apart, never scored
            continue
        if not isinstance(value, str) or value not in TARGETS:
            raise bad(key, value, f"must be one of {', '.join(TARGETS)}")
        names[key] = value
    numbers: dict[str, float | None] = {}
    for key, lo, hi in (("confidence", 0.0, 1.0), ("margin", 0.0, math.inf)):
        value = data[key]
        if value is None:
            numbers[key] = None
            continue
        if not is_number(value) or not math.isfinite(value) or not lo <= value <= hi:
            rng = "in [0, 1]" if hi == 1.0 else ">= 0"
            raise bad(key, value, f"must be a number {rng} (or null for a decision without Q-values)")
        numbers[key] = float(value)
    if "action" in data:
        action = data["action"]
        if not is_int(action) or action != TARGETS.index(names["target"]):
            raise bad("action", action, f"must be the index of target {names['target']} ({TARGETS.index(names['target'])})")
    scene = None
    if data.get("scene") is not None:
        try:
            scene = parse_scene(data["scene"])
        except SceneError as exc:
            raise bad(f"scene.{exc.field}", exc.value, exc.reason) from None
    flag = data.get("oversight", _MISSING)
    if flag is _MISSING:
        flag = oversight.flags(numbers["confidence"], numbers["margin"])
    elif not isinstance(flag, bool):
        raise bad("oversight", flag, "must be true or false")
    category = data.get("category", _MISSING)
    if category is _MISSING or category is None:
        category = _category_of_scene(scene) if scene is not None else UNSPECIFIED
    elif not isinstance(category, str) or not category.strip():
        raise bad("category", category, "must be a non-empty string (the paper's: " + ", ".join(CATEGORIES) + ")")
    return TrialResult(index, category, names["truth"], names["target"], numbers["confidence"], numbers["margin"],
                       bool(flag), None, line, scene)


def _unwrap_echo(text: str) -> str:
    """``data: "{...}"`` (``rostopic echo /rlbam/decision``) -> the JSON record it quotes."""
    stripped = text.strip()
    if stripped.startswith('data: "') and stripped.endswith('"'):
        try:
            inner = jsonio.loads(stripped[len("data: "):])
        except jsonio.JsonError:
            return text
        return inner if isinstance(inner, str) else text
    return text


@dataclass
class TrialsRead:
    """What a trials file holds: the trials to score (a robot log's ticks grouped into trials),
    and for a robot log the tick report (:class:`~rlbam.validation.robot_ticks.TickReport`)."""

    results: list[TrialResult]
    ticks: TickReport | None
    malformed: int = 0  # lines skipped (with skip_malformed)


def read_trials(path: str | Path, *, skip_malformed: bool = False, oversight: OversightConfig = OversightConfig(),
                stale_after_s: float = CoreConfig.stale_after_s, rate_hz: float = RATE_HZ,  # type: ignore[assignment]  # 0.5 s (CoreConfig's field also takes None)
                min_trial_s: float = 0.5, max_line_bytes: int = jsonio.MAX_LINE_BYTES) -> TrialsRead:
    """A trials file, read line by line (memory grows with the trials, not the ticks or the file).

    Lines without ``source`` are trials, one each. Lines with it are ticks of the robot's
    decision log, grouped into trials by :class:`~rlbam.validation.robot_ticks.TickGrouper`
    (stretches of one true target, a new one after ``min_trial_s``; stale, empty and fallback
    ticks counted apart, checked against ``stale_after_s`` and ``rate_hz``). See :func:`load_trials_jsonl` for the format and
    the handling of malformed lines; with ``skip_malformed`` the first :data:`SHOW_PROBLEMS`
    skipped lines are warned about one by one, the rest in one count.
    """
    problems: list[TrialProblem] = []
    n_problems = n_overlong = 0
    results: list[TrialResult] = []
    grouper: TickGrouper | None = None

    def problem(p: TrialProblem) -> None:
        nonlocal n_problems
        n_problems += 1
        if len(problems) < SHOW_PROBLEMS:
            problems.append(p)

    def keep(trials: list[TrialResult]) -> None:
        results.extend(trials)

    with open(path, "rb") as handle:
        # \n is the only line separator (a U+2028 in a note is text, not a line break), and each
        # line is decoded alone: one bad byte spoils its own line only (docs/design.md#strict-json)
        for number, raw in enumerate(jsonio.read_lines(handle, max_line_bytes), start=1):
            if isinstance(raw, jsonio.OverlongLine):
                problem(TrialProblem(number, "line", f"<{raw.length} bytes>", raw.reason))
                n_overlong += 1
                continue
            raw = raw[:-1] if raw.endswith(b"\n") else raw
            if not raw.strip() or raw.strip() == b"---":  # "---": rostopic echo's message separator
                continue
            try:
                data = jsonio.loads(_unwrap_echo(jsonio.decode_utf8(raw, line=number)))
            except jsonio.JsonError as exc:
                field = "line" if exc.field == "document" else exc.field
                problem(TrialProblem(number, field, exc.value, exc.reason))
                continue
            if isinstance(data, dict) and "event" in data:  # a line of an rlbam run --log
                if data["event"] not in RUN_LOG_EVENTS:
                    problem(TrialProblem(number, "event", data["event"], f"must be one of {', '.join(RUN_LOG_EVENTS)}"))
                    continue
                if data["event"] != "decision":
                    continue
                data = {k: v for k, v in data.items() if k not in RUN_LOG_ONLY}
            try:
                trial = parse_trial(data, number, len(results), oversight)
            except ValueError as exc:
                problem(getattr(exc, "problem", TrialProblem(number, "trial", data, str(exc))))
                continue
            if isinstance(data, dict) and "source" in data:
                if grouper is None:
                    grouper = TickGrouper(stale_after_s, rate_hz, min_trial_s)
                keep(grouper.add(data, trial, len(results)))
            else:
                if grouper is not None:
                    keep(grouper.finish(len(results)))
                    trial = parse_trial(data, number, len(results), oversight)  # its index after the closed trial
                results.append(trial)
    if grouper is not None:
        keep(grouper.finish(len(results)))
    if n_problems and not skip_malformed:
        raise TrialsFileError(path, problems, n_problems, n_overlong, len(results))
    for p in problems:
        warnings.warn(f"{path}: skipped {p}", stacklevel=3)
    if n_problems > len(problems):
        warnings.warn(f"{path}: skipped {n_problems - len(problems)} more malformed line(s)", stacklevel=3)
    return TrialsRead(results, grouper.report if grouper is not None else None, n_problems)


def load_trials_jsonl(path: str | Path, *, skip_malformed: bool = False,
                      oversight: OversightConfig = OversightConfig(), stale_after_s: float = CoreConfig.stale_after_s,  # type: ignore[assignment]  # 0.5 s, as above
                      rate_hz: float = RATE_HZ) -> list[TrialResult]:
    """A lab's logged trials: one JSON object per line, blank lines ignored.

    Each line: ``target``, ``confidence``, ``margin`` (the decision; confidence and margin may
    be null for a fallback without Q-values) and ``truth`` (the annotated ground-truth target),
    optionally ``oversight`` (computed from the thresholds when absent), ``category`` (else
    from the scene's person count, else "Unspecified") and ``scene`` (rlbam's scene JSON). The
    decision record's fields (``rlbam run``'s and the ROS node's: ``t``, ``action``,
    ``look_at``, ``source``, ``proposal``, ``tick``, ``stamp``, ``frame_id``, ``target_id``,
    ``ids``, ``age_s``) and ``id``/``note`` are accepted; any other field is an error (a typo
    must not pass silently). Lines as ``rostopic echo /rlbam/decision`` prints them
    (``data: "<json>"``, ``---`` between messages) are read as the JSON they quote.

    A line with ``source`` is a tick of the robot's 30 Hz decision log: ticks are grouped into
    trials (:mod:`rlbam.validation.robot_ticks`; its ``truth`` may be null when no perception
    was received); :func:`read_trials` also returns their tick report.

    Malformed lines: by default the whole file is rejected with a :class:`TrialsFileError`
    listing the first ones (line number, field, reason) and their count, because scoring a
    robot on a silently thinned set would bias its accuracy; with ``skip_malformed`` they are
    skipped, with a warning each (the first 20, then a count), and the rest is returned.
    """
    return read_trials(path, skip_malformed=skip_malformed, oversight=oversight, stale_after_s=stale_after_s,
                       rate_hz=rate_hz).results


def write_trials_jsonl(results: Iterable[TrialResult], path: str | Path) -> Path:
    """Scored trials in the format :func:`load_trials_jsonl` reads (with the perceived scene)."""
    return atomic_write_text(path, "".join(jsonio.dumps(r.to_dict(), separators=(",", ":")) + "\n" for r in results))
