"""The real-world validation protocol (paper Sec. VI.C, Tables VI-VII, Fig. 8) and the
sim-to-real gap decomposition, on simulated trials or on a lab's own robot logs.

The paper scores its DQL policy on ARI in 448 trials: one experimenter (112), two (157), three
(112) and low-saliency states with nobody present (67), the ground truth being the EA formula
applied to the observed cues. Here:

* :func:`draw_trials` draws those 448 trials from the simulator (:mod:`rlbam.simulator`): frames
  of the protocol's scenarios with exactly 1, 2 or 3 persons present, and empty rooms. Each
  trial holds the TRUE scene (its ground truth is the noise-free EA argmax,
  :func:`rlbam.saliency.ground_truth`) and the PERCEIVED scene (the true one through the
  Kinect-like perception-noise model, :class:`rlbam.perception.PerceptionNoise`, with a
  generator seeded per trial).
* :func:`run_trials` asks the policy once per trial, on the perceived scene, through the
  robot's own :class:`rlbam.runtime.decision.GazeDecider` (softmax confidence, Q-margin,
  oversight flag). The robot's current gaze before the decision is a random target (seeded;
  as in training and in the 1,020 test episodes, SPEC 4-5), or the environment with
  ``initial_gaze="environment"`` (the runtime's start-up gaze). The policy is asked even when
  nobody is perceived: the paper scores the policy in low-saliency states, whereas the 30 Hz
  runtime would fall back to its scanning gaze there.
* :func:`analyse` computes Table VI (accuracy per category, Wilson 95 % CIs), Table VII
  (per-class precision / recall / F1 / support, macro average), the confusion matrix, the
  confidence analysis (correct vs incorrect: Welch's t, Q-margins, Spearman rho) and how well
  the oversight flag (confidence < 0.60 or margin < 1.5) catches the errors.
* :func:`gap_decomposition` repeats the validation noise-free, with each noise source alone and
  with all together, and sets the accuracy lost to each beside the paper's 2.5 / 1.5 / 0.9
  points (sensor noise / distribution shift / policy limitations).
* :func:`load_trials_jsonl` reads a lab's logged robot decisions with their annotated ground
  truth, so that the same :func:`analyse` scores a real robot.
* :func:`write_validation_report` writes ``report.md``, a self-contained ``report.html``,
  ``validation.json`` and ``fig8.png``, every table with the paper's figures beside ours.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rlbam import paper
from rlbam.atomic_io import atomic_write_text, write_json
from rlbam.observation import D_MAX, OBJECT_OFFSET, OBS_DIM, SLOT_DIM
from rlbam.perception import NOISE_FREE, NOISE_SOURCES, PerceptionNoise
from rlbam.runtime.decision import GazeDecider, OversightConfig, QPolicy
from rlbam.saliency import ORIENTATION_LEVELS, PAPER, ZONES, SaliencyProfile, ground_truth
from rlbam.scene import (
    ACTIVITIES,
    ENVIRONMENT,
    MAX_PERSONS,
    N_ACTIONS,
    TARGETS,
    Person,
    Scene,
    SceneError,
    SceneObject,
    parse_scene,
)
from rlbam.simulator import simulate

#: The paper's state categories (Table VI) and how many persons each has present.
SINGLE, TWO, THREE, LOW_SALIENCY = "Single experimenter", "Two experimenters", "Three experimenters", "Low Saliency"
CATEGORIES: tuple[str, ...] = (SINGLE, TWO, THREE, LOW_SALIENCY)
CATEGORY_PERSONS: dict[str, int] = {SINGLE: 1, TWO: 2, THREE: 3, LOW_SALIENCY: 0}
#: Category of a logged trial without one and without a scene to count persons in.
UNSPECIFIED = "Unspecified"
OVERALL = "Overall"

#: The simulator scenarios each category's trials come from, in rotation (SPEC 3's protocol:
#: entry, passive behaviour, engagement, departure and re-entry, multi-party; empty rooms).
CATEGORY_SCENARIOS: dict[str, tuple[str, ...]] = {
    SINGLE: ("single_entry", "active_engagement", "passive_object", "departure_reentry", "multiparty"),
    TWO: ("active_engagement", "passive_object", "departure_reentry", "multiparty"),
    THREE: ("passive_object", "departure_reentry", "multiparty"),
    LOW_SALIENCY: ("empty_room",),
}

#: Our default perception noise for validation: Kinect-like, of the order of what skeleton
#: tracking of up to three people at 0.5-5 m in a lab gives. These are choices, not
#: measurements on ARI (see the README's design notes):
#:
#: * ``miss_rate`` 0.03: a present person is lost in 3 % of frames (occlusion by another
#:   experimenter, fast movement, the edge of the field of view: the paper's "tracking failures");
#: * ``distance_sigma_m`` 0.15: the body position from a skeleton is off by ~15 cm (depth noise
#:   growing with range plus joint jitter); it matters only near Hall's zone limits 1.2 / 3.6 m;
#: * ``activity_confusion`` 0.05: the cue recognisers (voice activity, gesture, expression) read
#:   one frame in twenty as another cue;
#: * ``orientation_sigma_deg`` 15: body orientation from the shoulder line is noisy by ~15 deg;
#:   it matters only near the 30 / 90 deg orientation levels.
DEFAULT_NOISE = PerceptionNoise(miss_rate=0.03, distance_sigma_m=0.15, activity_confusion=0.05, orientation_sigma_deg=15.0)

INITIAL_GAZES = ("random", "environment")
#: The paper's high-confidence and ambiguous-confidence bands (Sec. VI.C).
HIGH_CONFIDENCE = 0.70
AMBIGUOUS_BAND = (0.40, 0.60)

#: Fields a logged trial may have (JSON lines); the runtime's Decision fields are accepted as
#: they are, so that a decision log line plus ``truth`` is a trial.
TRIAL_REQUIRED = ("target", "confidence", "margin", "truth")
TRIAL_OPTIONAL = ("oversight", "category", "scene", "t", "action", "look_at", "source", "id", "note")


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class ValidationConfig:
    """The validation protocol. Defaults: the paper's 448 trials, our Kinect-like noise,
    the paper's oversight thresholds (softmax confidence 0.60, Q-margin 1.5)."""

    one: int = 112
    two: int = 157
    three: int = 112
    low_saliency: int = 67
    noise: PerceptionNoise = DEFAULT_NOISE
    seed: int = 0
    min_confidence: float = 0.60
    min_margin: float = 1.5
    #: The robot's gaze before each decision: "random" (uniform over the 8 targets, seeded;
    #: SPEC 4's trials) or "environment" (the runtime's start-up gaze).
    initial_gaze: str = "random"
    #: Each simulated stream is this long, and gives up to ``trials_per_stream`` trials (frames
    #: at least ``min_frame_gap_s`` apart), so that trials differ in positions, cues and memory.
    stream_seconds: float = 10.0
    trials_per_stream: int = 4
    min_frame_gap_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("one", "two", "three", "low_saliency", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"{name}: must be an integer >= 0 (got {value!r})")
        if not isinstance(self.noise, PerceptionNoise):
            raise ValueError(f"noise: must be a PerceptionNoise (got {self.noise!r})")
        OversightConfig(self.min_confidence, self.min_margin)  # validates both
        if self.initial_gaze not in INITIAL_GAZES:
            raise ValueError(f"initial_gaze: must be one of {', '.join(INITIAL_GAZES)} (got {self.initial_gaze!r})")
        if not (isinstance(self.stream_seconds, (int, float)) and math.isfinite(self.stream_seconds) and self.stream_seconds >= 2):
            raise ValueError(f"stream_seconds: must be a number >= 2 (got {self.stream_seconds!r})")
        if isinstance(self.trials_per_stream, bool) or not isinstance(self.trials_per_stream, int) or self.trials_per_stream < 1:
            raise ValueError(f"trials_per_stream: must be an integer >= 1 (got {self.trials_per_stream!r})")
        if not (math.isfinite(self.min_frame_gap_s) and self.min_frame_gap_s >= 0):
            raise ValueError(f"min_frame_gap_s: must be a number >= 0 (got {self.min_frame_gap_s!r})")

    @property
    def counts(self) -> dict[str, int]:
        """Trials per category, in the paper's category names."""
        return {SINGLE: self.one, TWO: self.two, THREE: self.three, LOW_SALIENCY: self.low_saliency}

    @property
    def n_trials(self) -> int:
        return sum(self.counts.values())

    @property
    def oversight(self) -> OversightConfig:
        return OversightConfig(self.min_confidence, self.min_margin)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["noise"] = self.noise.to_dict()
        return out


# --------------------------------------------------------------------------------- trials


@dataclass(frozen=True)
class Trial:
    """One validation trial: the true scene, what the robot perceived, the robot's gaze before."""

    index: int
    category: str
    scenario: str
    stream_seed: int
    frame: int
    true_scene: Scene
    perceived_scene: Scene
    truth: int  # ground-truth action: the EA argmax of the TRUE scene
    initial_gaze: int

    @property
    def truth_target(self) -> str:
        return TARGETS[self.truth]


@dataclass(frozen=True)
class TrialResult:
    """One scored decision (simulated or read from a lab's log)."""

    index: int
    category: str
    truth: str  # target name
    target: str  # the decision's target name
    confidence: float | None  # softmax at the target; None for a logged fallback without Q-values
    margin: float | None
    oversight: bool
    initial_gaze: str | None = None
    line: int | None = None  # line of the trials file it came from
    scene: Scene | None = None  # the scene the decision was made on (the perceived one)

    @property
    def correct(self) -> bool:
        return self.target == self.truth

    def to_dict(self) -> dict[str, Any]:
        """One line of the trials format :func:`load_trials_jsonl` reads back."""
        out: dict[str, Any] = {
            "id": self.index,
            "category": self.category,
            "target": self.target,
            "confidence": self.confidence,
            "margin": self.margin,
            "oversight": self.oversight,
            "truth": self.truth,
        }
        if self.scene is not None:
            out["scene"] = self.scene.to_dict()
        return out


def _stream_rng(config: ValidationConfig, category: str, stream: int) -> np.random.Generator:
    return np.random.default_rng([config.seed, 11, CATEGORIES.index(category), stream])


def _pick_frames(scenes: Sequence[Scene], persons: int, k: int, gap: int, rng: np.random.Generator) -> list[int]:
    """Up to ``k`` frames with exactly ``persons`` present, at least ``gap`` frames apart."""
    eligible = [f for f, s in enumerate(scenes) if len(s.persons) == persons]
    chosen: list[int] = []
    for f in rng.permutation(len(eligible)).tolist():
        frame = eligible[f]
        if all(abs(frame - c) >= gap for c in chosen):
            chosen.append(frame)
            if len(chosen) == k:
                break
    return sorted(chosen)


def _true_trials(config: ValidationConfig, profile: SaliencyProfile,
                 progress: Callable[[int], None] | None) -> list[tuple[str, str, int, int, Scene]]:
    """(category, scenario, stream seed, frame, true scene) of every trial, in category order."""
    out: list[tuple[str, str, int, int, Scene]] = []
    gap = max(1, round(config.min_frame_gap_s * 30.0))
    for category in CATEGORIES:
        wanted = config.counts[category]
        persons = CATEGORY_PERSONS[category]
        scenarios = CATEGORY_SCENARIOS[category]
        got, stream, misses = 0, 0, 0
        while got < wanted:
            scenario = scenarios[stream % len(scenarios)]
            rng = _stream_rng(config, category, stream)
            seed = int(rng.integers(2**62))
            stream += 1
            scenes = simulate(scenario, config.stream_seconds, seed,
                              n_persons=persons if scenario == "multiparty" else None, profile=profile)
            frames = _pick_frames(scenes, persons, min(config.trials_per_stream, wanted - got), gap, rng)
            if not frames:
                misses += 1
                if misses > 50 * max(1, wanted):  # cannot happen with the shipped scenarios
                    raise RuntimeError(f"{category}: the simulator gave no frame with {persons} persons present")
                continue
            for frame in frames:
                out.append((category, scenario, seed, frame, scenes[frame]))
            got += len(frames)
            if progress is not None:
                progress(len(frames))
    return out


def perceive_trials(trials: Sequence[Trial], noise: PerceptionNoise, seed: int) -> list[Trial]:
    """The same trials perceived through ``noise``. Each trial's noise has its own generator
    (seeded from ``seed`` and the trial's index), so settings compare trial by trial."""
    out = []
    for trial in trials:
        rng = np.random.default_rng([seed, 13, trial.index])
        out.append(replace(trial, perceived_scene=noise.perceive(trial.true_scene, rng)))
    return out


def draw_trials(config: ValidationConfig = ValidationConfig(), *, profile: SaliencyProfile = PAPER,
                progress: Callable[[int], None] | None = None) -> list[Trial]:
    """The validation trials: ``config.counts`` per category, deterministic for ``config.seed``.

    A person category's trials are frames of the protocol's scenarios (``CATEGORY_SCENARIOS``,
    in rotation, multiparty with that many persons) with exactly 1, 2 or 3 persons present;
    low saliency's are empty rooms (sometimes with an unattended object). Up to
    ``trials_per_stream`` frames come from one stream, at least ``min_frame_gap_s`` apart, each
    stream with its own seed. Ground truth: the EA argmax of the true scene; the perceived
    scene: the true one through ``config.noise``. Both scenes carry the initial gaze.
    """
    trials = []
    for index, (category, scenario, seed, frame, scene) in enumerate(_true_trials(config, profile, progress)):
        if config.initial_gaze == "random":
            gaze = int(np.random.default_rng([config.seed, 17, index]).integers(N_ACTIONS))
        else:
            gaze = ENVIRONMENT
        scene = replace(scene, gaze=TARGETS[gaze])
        trials.append(Trial(index, category, scenario, seed, frame, scene, scene, ground_truth(scene, profile), gaze))
    return perceive_trials(trials, config.noise, config.seed)


def run_trials(policy: QPolicy, trials: Sequence[Trial], config: ValidationConfig = ValidationConfig(), *,
               profile: SaliencyProfile = PAPER, progress: Callable[[int], None] | None = None) -> list[TrialResult]:
    """One decision per trial on its perceived scene, by a fresh :class:`GazeDecider` whose
    current gaze is the trial's initial gaze; scored against the true scene's ground truth."""
    dim = getattr(policy, "obs_dim", OBS_DIM)
    if dim != OBS_DIM:
        raise ValueError(f"policy: takes {dim} inputs; the observation has {OBS_DIM}")
    oversight = config.oversight
    results = []
    for trial in trials:
        decider = GazeDecider(policy, profile=profile, oversight=oversight)
        decider.gaze = trial.initial_gaze
        d = decider.decide(trial.perceived_scene)
        results.append(TrialResult(trial.index, trial.category, trial.truth_target, d.target, d.confidence, d.margin,
                                   d.oversight, TARGETS[trial.initial_gaze], None, trial.perceived_scene))
        if progress is not None:
            progress(1)
    return results


# ------------------------------------------------------------------------------- policies


class OraclePolicy:
    """The best a policy can do on what it perceives: Q = -3 [a != EA argmax of the perceived
    scene] (SPEC 4's mis-gaze penalty; softmax confidence 0.74, margin 3).

    It reads the scene back from the observation vector, so it sees exactly what a trained
    policy sees. Noise-free it is 100 % accurate; under noise its errors are perception errors
    alone: the ceiling of the gap decomposition.
    """

    obs_dim = OBS_DIM

    def __init__(self, profile: SaliencyProfile = PAPER, penalty: float = 3.0):
        self.profile = profile
        self.penalty = penalty

    def scene_of(self, obs: np.ndarray) -> Scene:
        obs = np.asarray(obs, dtype=np.float64)
        eam_max = max(self.profile.gcs.values()) or 1.0
        persons = []
        for i in range(MAX_PERSONS):
            row = obs[i * SLOT_DIM:(i + 1) * SLOT_DIM]
            if row[0] < 0.5:
                continue
            d = float(row[8] * D_MAX)
            zone = ZONES[int(np.argmax(row[9:12]))]
            if self.profile.zone(d) != zone:  # float32 rounding at a zone limit: the one-hot decides
                d = {"personal": float(np.nextafter(self.profile.personal_limit_m, 0.0)), "social": self.profile.personal_limit_m,
                     "public": self.profile.social_limit_m}[zone]
            theta = float(row[12] * 180.0)
            level = ORIENTATION_LEVELS[int(np.argmax(row[13:16]))]
            if self.profile.orientation_level(theta) != level:  # the same at the 30 / 90 deg limits
                theta = {"facing": float(np.nextafter(self.profile.facing_deg, 0.0)), "turned": self.profile.facing_deg,
                         "away": self.profile.turned_deg}[level]
            persons.append(Person(slot=i + 1, x=float(d), y=0.0, activity=ACTIVITIES[int(np.argmax(row[1:8]))],
                                  theta_deg=theta, eam=float(row[16] * eam_max)))
        obj = SceneObject(float(obs[OBJECT_OFFSET + 2] * D_MAX), 0.0) if obs[OBJECT_OFFSET] > 0.5 else None
        return Scene(persons=tuple(persons), object=obj)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        best = ground_truth(self.scene_of(obs), self.profile)
        q = np.full(N_ACTIONS, -self.penalty)
        q[best] = 0.0
        return q


# ------------------------------------------------------------------------------- analysis


def _num(x: Any) -> float | None:
    """A JSON-ready float: None for None, NaN or infinity."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def wilson(k: int, n: int) -> tuple[float | None, float | None]:
    """Wilson score 95 % CI of k successes in n (statsmodels); (None, None) for n = 0."""
    from statsmodels.stats.proportion import proportion_confint

    if n == 0:
        return None, None
    lo, hi = proportion_confint(k, n, alpha=0.05, method="wilson")
    return float(lo), float(hi)


def _describe(values: Sequence[float]) -> dict[str, Any]:
    n = len(values)
    if n == 0:
        return {"n": 0, "mean": None, "sd": None}
    arr = np.asarray(values, dtype=np.float64)
    return {"n": n, "mean": float(arr.mean()), "sd": float(arr.std(ddof=1)) if n > 1 else None}


def _categories_in(results: Sequence[TrialResult]) -> list[str]:
    seen = list(dict.fromkeys(r.category for r in results))
    return [c for c in CATEGORIES if c in seen] + [c for c in seen if c not in CATEGORIES]


def _accuracy_row(category: str, rs: Sequence[TrialResult]) -> dict[str, Any]:
    n, k = len(rs), sum(r.correct for r in rs)
    lo, hi = wilson(k, n)
    confs = [r.confidence for r in rs if r.confidence is not None]
    pp = paper.TABLE_VI.get(category)
    return {"category": category, "n": n, "correct": k, "accuracy": k / n if n else None, "ci": [lo, hi],
            "mean_confidence": float(np.mean(confs)) if confs else None,
            "paper": {"n": pp["n"], "accuracy": pp["accuracy"], "ci": list(pp["ci"])} if pp else None}


def table_vi(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Accuracy per category and overall, with Wilson 95 % CIs, beside the paper's Table VI."""
    rows = [_accuracy_row(c, [r for r in results if r.category == c]) for c in _categories_in(results)]
    return {"rows": rows, "overall": _accuracy_row(OVERALL, results)}


def table_vii(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Per-class precision, recall, F1 and support (sklearn) for the eight targets.

    Every class gets a row; one with no trials and no predictions shows 0.000 and support 0, as
    the paper's Table VII shows object gaze. The macro average is over the classes that occur
    as a truth or a prediction (sklearn's default label set; the paper's macro average of
    0.600 / 0.591 / 0.549 is the mean over its four classes other than the unseen object).
    """
    from sklearn.metrics import precision_recall_fscore_support

    y_true = [TARGETS.index(r.truth) for r in results]
    y_pred = [TARGETS.index(r.target) for r in results]
    labels = list(range(N_ACTIONS))
    notes = []
    if not results:
        rows = [{"class": t, "precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 0, "predicted": 0, "in_macro": False,
                 "paper": paper.TABLE_VII.get(t)} for t in TARGETS]
        return {"rows": rows, "macro": {"precision": None, "recall": None, "f1": None, "support": 0, "classes": []},
                "notes": ["no trials: nothing to score"], "paper_macro": paper.TABLE_VII_MACRO}
    p, r, f, s = precision_recall_fscore_support(y_true, y_pred, labels=labels, zero_division=0)
    predicted = np.bincount(y_pred, minlength=N_ACTIONS)
    present = sorted(set(y_true) | set(y_pred))
    mp, mr, mf, _ = precision_recall_fscore_support(y_true, y_pred, labels=present, average="macro", zero_division=0)
    rows = []
    for i, t in enumerate(TARGETS):
        rows.append({"class": t, "precision": float(p[i]), "recall": float(r[i]), "f1": float(f[i]), "support": int(s[i]),
                     "predicted": int(predicted[i]), "in_macro": i in present, "paper": paper.TABLE_VII.get(t)})
    if len(set(y_true)) == 1:
        notes.append(f"every trial's ground truth is {TARGETS[y_true[0]]}: one class only, so the other classes' recall "
                     "is undefined (shown as 0) and the macro average says little")
    absent = [t for i, t in enumerate(TARGETS) if i not in present]
    if absent:
        notes.append(f"no trials and no predictions for {', '.join(absent)}: shown as 0.000 with support 0, "
                     "left out of the macro average")
    wrong_only = [TARGETS[i] for i in present if s[i] == 0]
    if wrong_only:
        notes.append(f"predicted but never the truth: {', '.join(wrong_only)} (precision 0, recall undefined: 0)")
    return {"rows": rows, "macro": {"precision": float(mp), "recall": float(mr), "f1": float(mf), "support": len(results),
                                    "classes": [TARGETS[i] for i in present]},
            "notes": notes, "paper_macro": paper.TABLE_VII_MACRO}


def confusion(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Confusion matrix: rows the ground truth, columns the decision, in TARGETS order."""
    m = np.zeros((N_ACTIONS, N_ACTIONS), dtype=int)
    for r in results:
        m[TARGETS.index(r.truth), TARGETS.index(r.target)] += 1
    return {"labels": list(TARGETS), "matrix": m.tolist()}


def confidence_analysis(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Softmax confidence and Q-margin of correct vs incorrect decisions (Sec. VI.C).

    Welch's t-test (scipy ``ttest_ind(equal_var=False)``) on confidence; mean Q-margins and
    their ratio; Spearman rho of confidence against correctness (0/1); the share of decisions
    with confidence > 0.70 and in 0.40-0.60. Decisions without Q-values (logged fallbacks)
    are left out and counted. Undefined statistics are None with a note saying why.
    """
    from scipy import stats

    scored = [r for r in results if r.confidence is not None]
    notes: list[str] = []
    skipped = len(results) - len(scored)
    if skipped:
        notes.append(f"{skipped} decision(s) without confidence (fallbacks without Q-values) are left out")
    # Rounded to 12 decimals: a softmax computed with the best action at another index differs
    # in the last bits, which would otherwise make a constant confidence look variable.
    good = [round(r.confidence, 12) for r in scored if r.correct]
    bad = [round(r.confidence, 12) for r in scored if not r.correct]
    gm = [r.margin for r in scored if r.correct and r.margin is not None]
    bm = [r.margin for r in scored if not r.correct and r.margin is not None]
    out: dict[str, Any] = {"n": len(scored), "without_confidence": skipped,
                           "correct": _describe(good), "incorrect": _describe(bad),
                           "margin_correct": _describe(gm), "margin_incorrect": _describe(bm),
                           "t": None, "p": None, "df": None, "margin_ratio": None, "spearman_rho": None, "spearman_p": None,
                           "share_above_070": None, "share_040_060": None}
    if not scored:
        notes.append("no decision with a confidence: nothing to analyse")
        out["notes"] = notes
        out["paper"] = paper.VALIDATION_CONFIDENCE
        return out
    confs = np.array([round(r.confidence, 12) for r in scored], dtype=np.float64)
    out["share_above_070"] = float(np.mean(confs > HIGH_CONFIDENCE))
    lo, hi = AMBIGUOUS_BAND
    out["share_040_060"] = float(np.mean((confs >= lo) & (confs <= hi)))
    if len(good) < 2 or len(bad) < 2:
        why = "no incorrect decisions" if not bad else "no correct decisions" if not good else \
            f"only {min(len(good), len(bad))} {'incorrect' if len(bad) < 2 else 'correct'} decision"
        notes.append(f"Welch's t-test needs at least two decisions in each group: {why}")
    elif max(good) == min(good) and max(bad) == min(bad):
        notes.append("Welch's t-test undefined: confidence does not vary within either group "
                     f"(correct all {good[0]:.3f}, incorrect all {bad[0]:.3f})")
    else:
        res = stats.ttest_ind(good, bad, equal_var=False)
        out["t"], out["p"] = _num(res.statistic), _num(res.pvalue)
        out["df"] = _num(getattr(res, "df", None))
    if gm and bm:
        mean_bad = float(np.mean(bm))
        if mean_bad > 0:
            out["margin_ratio"] = float(np.mean(gm)) / mean_bad
        else:
            notes.append("Q-margin ratio undefined: the incorrect decisions' mean margin is 0")
    elif not bm:
        notes.append("Q-margin ratio undefined: no incorrect decisions")
    correct = np.array([r.correct for r in scored], dtype=np.float64)
    if correct.min() == correct.max():
        notes.append(f"Spearman rho undefined: every decision is {'correct' if correct[0] else 'incorrect'}")
    elif confs.min() == confs.max():
        notes.append(f"Spearman rho undefined: confidence is constant ({confs[0]:.3f}) across decisions")
    else:
        rho, p = stats.spearmanr(confs, correct)
        out["spearman_rho"], out["spearman_p"] = _num(rho), _num(p)
    out["notes"] = notes
    out["paper"] = paper.VALIDATION_CONFIDENCE
    return out


def oversight_analysis(results: Sequence[TrialResult]) -> dict[str, Any]:
    """How the oversight flag does as an error detector.

    ``caught``: errors it flags (``recall_on_errors`` = caught / errors); ``cost``: correct
    decisions it flags (``cost_share`` = cost / correct decisions); ``precision``: the share of
    flags that are errors; ``unflagged_accuracy``: accuracy of the decisions left unflagged.
    """
    n = len(results)
    flagged = sum(r.oversight for r in results)
    errors = sum(not r.correct for r in results)
    caught = sum(r.oversight and not r.correct for r in results)
    cost = sum(r.oversight and r.correct for r in results)
    correct = n - errors
    unflagged = n - flagged
    notes = []
    if errors == 0:
        notes.append("no errors: the flag has nothing to catch (recall on errors undefined)")
    if flagged == 0:
        notes.append("no decision flagged: precision undefined")
    return {
        "n": n, "flagged": flagged, "flag_rate": flagged / n if n else None, "errors": errors, "caught": caught,
        "missed": errors - caught, "recall_on_errors": caught / errors if errors else None, "cost": cost,
        "cost_share": cost / correct if correct else None, "precision": caught / flagged if flagged else None,
        "unflagged_accuracy": (unflagged - (errors - caught)) / unflagged if unflagged else None, "notes": notes,
    }


def analyse(results: Sequence[TrialResult]) -> dict[str, Any]:
    """Table VI, Table VII, the confusion matrix, the confidence analysis and the oversight
    flag's catch and cost, as one JSON-ready dict (``notes`` say why anything is undefined)."""
    results = list(results)
    notes = [] if results else ["no trials: nothing to analyse"]
    out = {
        "n": len(results),
        "table_vi": table_vi(results),
        "table_vii": table_vii(results),
        "confusion": confusion(results),
        "confidence": confidence_analysis(results),
        "oversight": oversight_analysis(results),
        "notes": notes,
    }
    return out


def paper_consistency() -> dict[str, Any]:
    """What the paper's own quoted numbers imply, recomputed (for the report's notes).

    Table VI's Wilson CIs from its counts; the accuracy Table VII's recalls and supports imply;
    the t of its confidence means and SDs (426 correct, 22 incorrect) by Welch and by Student.
    """
    from scipy import stats

    rows = []
    for cat, v in paper.TABLE_VI.items():
        k = round(v["accuracy"] * v["n"])
        lo, hi = wilson(k, v["n"])
        rows.append({"category": cat, "k": k, "n": v["n"], "ci": [lo, hi], "paper_ci": list(v["ci"]),
                     "matches": abs(lo - v["ci"][0]) < 0.0015 and abs(hi - v["ci"][1]) < 0.0015})
    implied_correct = sum(c["recall"] * c["support"] for c in paper.TABLE_VII.values())
    n = paper.TABLE_VI[OVERALL]["n"]
    k = round(paper.TABLE_VI[OVERALL]["accuracy"] * n)
    c, i = paper.VALIDATION_CONFIDENCE["correct"], paper.VALIDATION_CONFIDENCE["incorrect"]
    welch = stats.ttest_ind_from_stats(c["mean"], c["sd"], k, i["mean"], i["sd"], n - k, equal_var=False)
    student = stats.ttest_ind_from_stats(c["mean"], c["sd"], k, i["mean"], i["sd"], n - k, equal_var=True)
    overall_conf = (c["mean"] * k + i["mean"] * (n - k)) / n
    per_class = [paper.TABLE_VII[t] for t in ("person1", "person2", "person3", "environment")]
    return {
        "table_vi_wilson": rows,
        "table_vii_implied_correct": implied_correct,
        "table_vii_implied_accuracy": implied_correct / n,
        "environment_recall_vs_low_saliency": [paper.TABLE_VII["environment"]["recall"], paper.TABLE_VI[LOW_SALIENCY]["accuracy"]],
        "macro_over_four_classes": {m: float(np.mean([r[m] for r in per_class])) for m in ("precision", "recall", "f1")},
        "welch_t": float(welch.statistic), "welch_p": float(welch.pvalue),
        "student_t": float(student.statistic), "student_p": float(student.pvalue),
        "n_correct": k, "n_incorrect": n - k, "overall_confidence_implied": overall_conf,
    }


# ------------------------------------------------------------------------ gap decomposition


def gap_settings(noise: PerceptionNoise) -> list[tuple[str, PerceptionNoise]]:
    """Noise-free, each source of ``noise`` alone (those that are on), and all together."""
    out = [("noise-free", NOISE_FREE)]
    out += [(name, noise.with_only(name)) for name in NOISE_SOURCES if getattr(noise, name) != 0.0]
    out.append(("all sources", noise))
    return out


SOURCE_LABEL = {"noise-free": "noise-free", "miss_rate": "missed detections only", "distance_sigma_m": "distance noise only",
                "activity_confusion": "activity confusion only", "orientation_sigma_deg": "orientation noise only",
                "all sources": "all sources"}
SOURCE_MEANING = {
    "miss_rate": "missed detections (Kinect tracking failures, occlusion)",
    "distance_sigma_m": "distance noise (proxemic zone errors)",
    "activity_confusion": "activity confusions (misread social cues)",
    "orientation_sigma_deg": "orientation noise (facing / turned / away errors)",
}


def gap_decomposition(policy: QPolicy, config: ValidationConfig = ValidationConfig(), *, trials: Sequence[Trial] | None = None,
                      profile: SaliencyProfile = PAPER, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """The validation repeated on the same true trials noise-free, with each noise source of
    ``config.noise`` alone, and with all together; the accuracy drop from noise-free of each.

    Against the paper's decomposition of its 4.9-point gap (100 % simulation -> 95.1 % on ARI):

    * "sensor noise and perception errors" (2.5 points) <- our perception-noise drop,
      noise-free minus all sources (with each source's own drop and their interaction);
    * "environmental distribution shift (lighting, spatial layout)" (1.5 points) <- not
      modelled: our simulator has no lighting and the same rooms in training and validation;
    * "genuine policy limitations" (0.9 points) <- 100 % minus the noise-free accuracy.
    """
    if trials is None:
        trials = draw_trials(replace(config, noise=NOISE_FREE), profile=profile)
    settings = []
    for name, noise in gap_settings(config.noise):
        results = run_trials(policy, perceive_trials(trials, noise, config.seed), config, profile=profile, progress=progress)
        t6 = table_vi(results)
        settings.append({"setting": name, "label": SOURCE_LABEL[name], "noise": noise.to_dict(),
                         "meaning": SOURCE_MEANING.get(name, ""),
                         "accuracy": t6["overall"]["accuracy"], "ci": t6["overall"]["ci"], "correct": t6["overall"]["correct"],
                         "n": t6["overall"]["n"], "by_category": {r["category"]: r["accuracy"] for r in t6["rows"]}})
    free = settings[0]["accuracy"]
    for s in settings:
        s["drop_points"] = None if free is None or s["accuracy"] is None else 100.0 * (free - s["accuracy"])
    combined = settings[-1]
    singles = [s for s in settings[1:-1]]
    sum_single = sum(s["drop_points"] for s in singles if s["drop_points"] is not None)
    policy_pts = None if free is None else 100.0 * (1.0 - free)
    total = None if combined["accuracy"] is None else 100.0 * (1.0 - combined["accuracy"])
    return {
        "n": len(trials),
        "settings": settings,
        "attribution": {
            "sensor_noise": combined["drop_points"],
            "distribution_shift": None,
            "policy_limitations": policy_pts,
            "total": total,
            "per_source": {s["setting"]: s["drop_points"] for s in singles},
            "sum_of_single_sources": sum_single,
            "interaction": None if combined["drop_points"] is None else combined["drop_points"] - sum_single,
        },
        "mapping": {
            "sensor_noise": "all four perception-noise sources together (noise-free minus all sources): "
                            + "; ".join(SOURCE_MEANING[n] for n in NOISE_SOURCES),
            "distribution_shift": "not modelled: the simulator has no lighting, and validation scenes come from the "
                                  "same scenario generator as training scenes (no layout shift); 0 by construction",
            "policy_limitations": "100 % minus the noise-free accuracy: the policy's own errors on true scenes "
                                  "(fresh simulator frames, so this includes generalisation beyond training scenes)",
        },
        "paper": dict(paper.SIM_TO_REAL_GAP),
    }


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


class TrialsFileError(ValueError):
    """A trials file with malformed lines; ``problems`` lists every one (line, field, reason)."""

    def __init__(self, path: str | Path, problems: Sequence[TrialProblem]):
        self.path = str(path)
        self.problems = list(problems)
        shown = "\n  ".join(str(p) for p in self.problems[:20])
        more = f"\n  ... and {len(self.problems) - 20} more" if len(self.problems) > 20 else ""
        super().__init__(f"{path}: {len(self.problems)} malformed line(s):\n  {shown}{more}")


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
    names = {}
    for key in ("target", "truth"):
        value = data[key]
        if not isinstance(value, str) or value not in TARGETS:
            raise bad(key, value, f"must be one of {', '.join(TARGETS)}")
        names[key] = value
    numbers: dict[str, float | None] = {}
    for key, lo, hi in (("confidence", 0.0, 1.0), ("margin", 0.0, math.inf)):
        value = data[key]
        if value is None:
            numbers[key] = None
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
            rng = "in [0, 1]" if hi == 1.0 else ">= 0"
            raise bad(key, value, f"must be a number {rng} (or null for a decision without Q-values)")
        numbers[key] = float(value)
    if "action" in data:
        action = data["action"]
        if isinstance(action, bool) or not isinstance(action, int) or action != TARGETS.index(names["target"]):
            raise bad("action", action, f"must be the index of target {names['target']} ({TARGETS.index(names['target'])})")
    scene = None
    if data.get("scene") is not None:
        try:
            scene = parse_scene(data["scene"])
        except SceneError as exc:
            raise bad(f"scene.{exc.field}", exc.value, exc.reason) from None
    flag = data.get("oversight", _MISSING)
    if flag is _MISSING:
        c, m = numbers["confidence"], numbers["margin"]
        flag = c is not None and (c < oversight.min_confidence or (m is not None and m < oversight.min_margin))
    elif not isinstance(flag, bool):
        raise bad("oversight", flag, "must be true or false")
    category = data.get("category", _MISSING)
    if category is _MISSING or category is None:
        category = _category_of_scene(scene) if scene is not None else UNSPECIFIED
    elif not isinstance(category, str) or not category.strip():
        raise bad("category", category, "must be a non-empty string (the paper's: " + ", ".join(CATEGORIES) + ")")
    return TrialResult(index, category, names["truth"], names["target"], numbers["confidence"], numbers["margin"],
                       bool(flag), None, line, scene)


def load_trials_jsonl(path: str | Path, *, skip_malformed: bool = False,
                      oversight: OversightConfig = OversightConfig()) -> list[TrialResult]:
    """A lab's logged trials: one JSON object per line, blank lines ignored.

    Each line: ``target``, ``confidence``, ``margin`` (the decision; confidence and margin may
    be null for a fallback without Q-values) and ``truth`` (the annotated ground-truth target),
    optionally ``oversight`` (computed from the thresholds when absent), ``category`` (else
    from the scene's person count, else "Unspecified") and ``scene`` (rlbam's scene JSON). The
    runtime's decision fields (``t``, ``action``, ``look_at``, ``source``) and ``id``/``note``
    are accepted; any other field is an error (a typo must not pass silently).

    Malformed lines: by default the whole file is rejected with a :class:`TrialsFileError`
    listing every one (line number, field, reason), because scoring a robot on a silently
    thinned set would bias its accuracy; with ``skip_malformed`` they are skipped, each with
    a warning, and the rest is returned.
    """
    problems: list[TrialProblem] = []
    results: list[TrialResult] = []
    with open(path, encoding="utf-8", errors="strict") as handle:
        try:
            lines = handle.read().splitlines()
        except UnicodeDecodeError as exc:
            raise TrialsFileError(path, [TrialProblem(0, "file", str(exc)[:60], "not UTF-8 text")]) from None
    for number, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            problems.append(TrialProblem(number, "line", text.strip()[:60], f"not valid JSON ({exc.msg} at column {exc.colno})"))
            continue
        try:
            results.append(parse_trial(data, number, len(results), oversight))
        except ValueError as exc:
            problems.append(getattr(exc, "problem", TrialProblem(number, "trial", data, str(exc))))
    if problems and not skip_malformed:
        raise TrialsFileError(path, problems)
    for p in problems:
        warnings.warn(f"{path}: skipped {p}", stacklevel=2)
    return results


def write_trials_jsonl(results: Iterable[TrialResult], path: str | Path) -> Path:
    """Scored trials in the format :func:`load_trials_jsonl` reads (with the perceived scene)."""
    return atomic_write_text(path, "".join(json.dumps(r.to_dict(), separators=(",", ":")) + "\n" for r in results))


# --------------------------------------------------------------------------------- figure


def _label(target: str) -> str:
    return f"person {target[6:]}" if target.startswith("person") else target


def draw_confusion(conf: Mapping[str, Any], path: str | Path, title: str | None = None) -> Path:
    """Fig. 8 from a :func:`confusion` dict: counts in the cells, colour = share of the row
    (recall), rows the ground truth. Classes that are neither a truth nor a decision are left
    out, except the object and the environment (the paper's classes)."""
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from rlbam.study.figures import DPI, STYLE

    labels = list(conf["labels"])
    m = np.asarray(conf["matrix"], dtype=int)
    keep = [i for i, t in enumerate(labels) if m[i].sum() or m[:, i].sum() or t in ("object", "environment")]
    m = m[np.ix_(keep, keep)]
    names = [_label(labels[i]) for i in keep]
    rows = m.sum(axis=1, keepdims=True)
    share = np.divide(m, rows, out=np.zeros(m.shape, dtype=float), where=rows > 0)
    k = len(keep)
    with rc_context({**STYLE, "axes.spines.top": True, "axes.spines.right": True}):
        fig = Figure(figsize=(1.0 * k + 2.6, 0.85 * k + 1.9), dpi=DPI)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        im = ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0, aspect="equal")
        for i in range(k):
            for j in range(k):
                if m[i, j] == 0 and (i != j or rows[i, 0] == 0):
                    continue
                dark = share[i, j] > 0.55
                ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=11 if k <= 6 else 9.5,
                        fontweight="bold" if i == j else "normal", color="white" if dark else "#1d1d1f")
        ax.set_xticks(range(k), names, rotation=35, ha="right", rotation_mode="anchor")
        ax.set_yticks(range(k), [f"{n}  (n={int(rows[i, 0])})" for i, n in enumerate(names)])
        ax.set_xlabel("predicted gaze target (the policy's decision)")
        ax.set_ylabel("ground truth (EA formula)")
        ax.set_xticks(np.arange(-0.5, k, 1), minor=True)
        ax.set_yticks(np.arange(-0.5, k, 1), minor=True)
        ax.grid(which="minor", color="white", linewidth=1.5)
        ax.tick_params(which="minor", length=0)
        total, correct = int(m.sum()), int(np.trace(m))
        acc = f"{correct / total:.1%}" if total else "n/a"
        ax.set_title(title or f"Fig. 8: confusion matrix, {total} trials, accuracy {acc}")
        bar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
        bar.set_label("share of the row (recall)")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, format="png", dpi=DPI, bbox_inches="tight")
    return path


def fig8_confusion(results: Sequence[TrialResult], path: str | Path, title: str | None = None) -> Path:
    """Fig. 8: the confusion matrix of ``results`` as a PNG (matplotlib Agg)."""
    return draw_confusion(confusion(results), path, title)


# --------------------------------------------------------------------------------- report


def _pct(x: float | None, digits: int = 1) -> str:
    return "—" if x is None else f"{100 * x:.{digits}f} %"


def _ci(ci: Sequence[float | None] | None) -> str:
    if not ci or ci[0] is None:
        return "—"
    return f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] %"


def _n3(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _pv(p: float | None) -> str:
    return "—" if p is None else ("< 0.001" if p < 0.001 else f"{p:.3f}")


def _peq(p: float | None) -> str:
    """``p = 0.012`` or ``p < 0.001`` (``p = —`` when undefined)."""
    text = _pv(p)
    return f"p {text}" if text.startswith("<") else f"p = {text}"


def _ms(d: Mapping[str, Any], digits: int = 3) -> str:
    if d.get("mean") is None:
        return "—"
    return f"{d['mean']:.{digits}f}" + (f" ± {d['sd']:.{digits}f}" if d.get("sd") is not None else "") + f" (n={d['n']})"


def _pts(x: float | None) -> str:
    return "—" if x is None else f"{x:+.1f}" if x < 0 else f"{x:.1f}"


def table_vi_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    """Table VI as text rows: category, trials, accuracy, CI, then the paper's three."""
    t6 = analysis["table_vi"]
    out = []
    for row in [*t6["rows"], t6["overall"]]:
        pp = row["paper"]
        out.append([row["category"], str(row["n"]), _pct(row["accuracy"]), _ci(row["ci"]), _n3(row["mean_confidence"]),
                    str(pp["n"]) if pp else "—", _pct(pp["accuracy"]) if pp else "—", _ci(pp["ci"]) if pp else "—"])
    return out


TABLE_VI_HEADERS = ["Category", "Trials", "Accuracy", "95 % CI", "Mean conf.", "paper n", "paper acc.", "paper 95 % CI"]
TABLE_VII_HEADERS = ["Action class", "Precision", "Recall", "F1", "Support", "Predicted", "paper P", "paper R", "paper F1",
                     "paper support"]


def table_vii_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    t7 = analysis["table_vii"]
    out = []
    for row in t7["rows"]:
        pp = row["paper"]
        name = _label(row["class"]) + ("" if row["in_macro"] else " (no trials)")
        out.append([name, _n3(row["precision"]), _n3(row["recall"]), _n3(row["f1"]), str(row["support"]), str(row["predicted"]),
                    *([_n3(pp["precision"]), _n3(pp["recall"]), _n3(pp["f1"]), str(pp["support"])] if pp else ["—"] * 4)])
    m, pm = t7["macro"], t7["paper_macro"]
    out.append([f"Macro average ({len(m['classes'])} classes)", _n3(m["precision"]), _n3(m["recall"]), _n3(m["f1"]),
                str(m["support"]), "", _n3(pm["precision"]), _n3(pm["recall"]), _n3(pm["f1"]), str(pm["support"])])
    return out


def confidence_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    c = analysis["confidence"]
    pp = c["paper"]
    df = f", df {c['df']:.1f}" if c.get("df") is not None else ""
    return [
        ["Softmax confidence, correct", _ms(c["correct"]), f"{pp['correct']['mean']:.3f} ± {pp['correct']['sd']:.3f}"],
        ["Softmax confidence, incorrect", _ms(c["incorrect"]), f"{pp['incorrect']['mean']:.3f} ± {pp['incorrect']['sd']:.3f}"],
        ["Welch's t (correct vs incorrect)", f"t = {_n3(c['t'], 2)}{df}, {_peq(c['p'])}", f"t = {pp['t']:.2f}, p = {pp['p_text']}"],
        ["Q-margin, correct (mean)", _ms(c["margin_correct"]), f"{pp['margin_correct']:.3f}"],
        ["Q-margin, incorrect (mean)", _ms(c["margin_incorrect"]), f"{pp['margin_incorrect']:.3f}"],
        ["Q-margin ratio correct / incorrect", "—" if c["margin_ratio"] is None else f"{c['margin_ratio']:.2f}x",
         f"{pp['margin_ratio']:.2f}x"],
        ["Spearman rho (confidence vs correctness)", f"{_n3(c['spearman_rho'], 2)}, {_peq(c['spearman_p'])}",
         f"{pp['spearman_rho']:.2f}, p {pp['spearman_p_text'].replace('<', '< ')}"],
        ["Decisions with confidence > 0.70", _pct(c["share_above_070"], 0), _pct(pp["share_above_070"], 0)],
        ["Decisions with confidence 0.40-0.60", _pct(c["share_040_060"], 0), _pct(pp["share_040_060"], 0)],
    ]


def oversight_rows(analysis: Mapping[str, Any]) -> list[list[str]]:
    o = analysis["oversight"]
    return [
        ["Decisions flagged", f"{o['flagged']} of {o['n']} ({_pct(o['flag_rate'])})"],
        ["Errors caught (recall on errors)", f"{o['caught']} of {o['errors']} ({_pct(o['recall_on_errors'])})"],
        ["Errors missed", str(o["missed"])],
        ["Correct decisions flagged (the cost)", f"{o['cost']} of {o['n'] - o['errors']} ({_pct(o['cost_share'])})"],
        ["Precision of the flag (flags that are errors)", _pct(o["precision"])],
        ["Accuracy of unflagged decisions", _pct(o["unflagged_accuracy"])],
    ]


GAP_HEADERS = ["Setting", "Accuracy", "95 % CI", "Drop from noise-free (points)", "What it models"]


def gap_rows(gap: Mapping[str, Any], details: bool = True) -> list[list[str]]:
    """The gap table as text rows; ``details`` adds the last column (what each setting models)."""
    out = []
    for s in gap["settings"]:
        noise = ", ".join(f"{k}={v:g}" for k, v in s["noise"].items() if v) or "no perception noise: the true scenes"
        out.append([s["label"], _pct(s["accuracy"]), _ci(s["ci"]), _pts(s["drop_points"]),
                    (s["meaning"] + f" [{noise}]") if s["meaning"] else noise])
    a = gap["attribution"]
    out.append(["sum of single sources", "", "", _pts(a["sum_of_single_sources"]), ""])
    out.append(["interaction (all minus sum)", "", "", _pts(a["interaction"]),
                "negative: several sources break the same trials (and the draws differ); positive: they compound"])
    return out if details else [row[:-1] for row in out]


ATTRIBUTION_HEADERS = ["Part of the gap (paper's term)", "paper (points)", "ours (points)", "our counterpart"]


def attribution_rows(gap: Mapping[str, Any], details: bool = True) -> list[list[str]]:
    """The paper's three parts beside ours; ``details`` adds which of our parts is which."""
    a, pp, mp = gap["attribution"], gap["paper"], gap["mapping"]
    out = [
        ["Sensor noise and perception errors", f"{pp['sensor_noise']:.1f}", _pts(a["sensor_noise"]), mp["sensor_noise"]],
        ["Environmental distribution shift (lighting, layout)", f"{pp['distribution_shift']:.1f}", "not modelled",
         mp["distribution_shift"]],
        ["Genuine policy limitations", f"{pp['policy_limitations']:.1f}", _pts(a["policy_limitations"]), mp["policy_limitations"]],
        ["Total gap from 100 %", f"{pp['total']:.1f}", _pts(a["total"]), "100 % minus the accuracy with all noise sources"],
    ]
    return out if details else [row[:-1] for row in out]


def consistency_notes() -> list[str]:
    c = paper_consistency()
    ok = all(r["matches"] for r in c["table_vi_wilson"])
    mac = c["macro_over_four_classes"]
    return [
        ("Table VI's 95 % CIs are the Wilson intervals of its counts (e.g. 426 of 448 correct overall)" if ok else
         "Some of Table VI's CIs differ from the Wilson intervals of its counts: "
         + "; ".join(f"{r['category']} {r['k']}/{r['n']}: {_ci(r['ci'])} vs {_ci(r['paper_ci'])}" for r in c["table_vi_wilson"]
                     if not r["matches"])) + ".",
        f"Table VII's recalls and supports imply {c['table_vii_implied_correct']:.0f} correct of 448 "
        f"({_pct(c['table_vii_implied_accuracy'])}), not the 95.1 % of Table VI; its environment recall "
        f"{c['environment_recall_vs_low_saliency'][0]:.3f} (support 67) cannot be the Low Saliency accuracy "
        f"{_pct(c['environment_recall_vs_low_saliency'][1])} if those 67 states' ground truth is the environment. "
        "We put our numbers beside both tables as printed.",
        f"Table VII's macro average is the mean over its four classes without the unseen object class "
        f"({mac['precision']:.3f} / {mac['recall']:.3f} / {mac['f1']:.3f}); ours is over the classes that occur.",
        f"From the quoted confidences (0.752 ± 0.221, n = {c['n_correct']}; 0.562 ± 0.318, n = {c['n_incorrect']}) Welch's "
        f"t is {c['welch_t']:.2f} ({_peq(c['welch_p'])}) and Student's t {c['student_t']:.2f} ({_peq(c['student_p'])}); "
        "neither is the printed t = 3.21, p = 0.002.",
        f"The two confidence means imply an overall mean of {c['overall_confidence_implied']:.4f}; Sec. VII prints 0.742.",
    ]


def build_report(analysis: Mapping[str, Any], gap: Mapping[str, Any] | None, config: ValidationConfig | None,
                 fig_path: Path, source: str | None = None):
    from rlbam.study.report import Bullets, Doc, Heading, Image, Para, Table, code_version

    doc = Doc()
    n = analysis["n"]
    doc.add(Para(f"Real-world validation protocol of the paper (Sec. VI.C): {n} trials"
                 + (f" from {source}" if source else "") + ". Every number is computed here, except those marked *paper*, "
                 "quoted from the paper (Tables VI-VII, Sec. VI.C and VII)."))
    version = code_version()
    rows = [["Source", source or "—"], ["Trials", str(n)],
            ["Code", f"rlbam {version['version']}" + (f", commit {version['commit'][:12]}" if version["commit"] else "")]]
    if config is not None:
        rows += [["Trials per category", ", ".join(f"{k} {v}" for k, v in config.counts.items())],
                 ["Perception noise", config.noise.describe()], ["Seed", str(config.seed)],
                 ["Initial gaze", config.initial_gaze],
                 ["Oversight thresholds", f"confidence < {config.min_confidence:g} or margin < {config.min_margin:g}"],
                 ["Trials per simulated stream", f"up to {config.trials_per_stream}, frames >= {config.min_frame_gap_s:g} s apart, "
                                                 f"{config.stream_seconds:g} s streams"]]
    doc.add(Heading(2, "1. Protocol"), Table(["", "value"], rows))
    if config is not None:
        doc.add(Para("Trials are frames of the simulator's protocol scenarios with exactly 1, 2 or 3 persons present, and "
                     "empty rooms for low saliency. Ground truth: the EA argmax of the true scene (Eq. 3); the decision: the "
                     "policy on the perceived scene (the true one through the perception-noise model), through the robot's "
                     "GazeDecider, once per trial."))
    if analysis["notes"]:
        doc.add(Bullets(list(analysis["notes"])))
    doc.add(Heading(2, "2. Table VI: accuracy by state category"),
            Table(TABLE_VI_HEADERS, table_vi_rows(analysis), "Table VI (ours beside the paper's)"))
    doc.add(Heading(2, "3. Fig. 8: confusion matrix"), Image(fig_path, fig_path.name,
            "Fig. 8: rows the ground truth, columns the decision; counts in the cells, colour the share of the row."))
    t7 = analysis["table_vii"]
    doc.add(Heading(2, "4. Table VII: per-class metrics"),
            Para("Precision, recall, F1 and support per gaze target (scikit-learn). The paper's experimenter k is our "
                 "person k."), Table(TABLE_VII_HEADERS, table_vii_rows(analysis), "Table VII (ours beside the paper's)"))
    if t7["notes"]:
        doc.add(Bullets(list(t7["notes"])))
    c = analysis["confidence"]
    doc.add(Heading(2, "5. Confidence analysis"),
            Para("Softmax confidence (temperature 1) at the chosen target and Q-margin (best minus second-best Q), correct "
                 "vs incorrect decisions; Welch's t-test (scipy), Spearman rho of confidence against correctness (0/1)."),
            Table(["Metric", "ours", "paper"], confidence_rows(analysis), "Confidence (ours beside the paper's)"))
    if c["notes"]:
        doc.add(Bullets(list(c["notes"])))
    o = analysis["oversight"]
    doc.add(Heading(2, "6. The oversight flag as an error detector"),
            Para("The paper proposes asking a human when confidence < 0.60 or the Q-margin < 1.5 (Sec. VI.C) but reports "
                 "no figures for it; here is what the flag catches and what it costs."),
            Table(["Metric", "ours"], oversight_rows(analysis), "Oversight flag"))
    if o["notes"]:
        doc.add(Bullets(list(o["notes"])))
    if gap is not None:
        doc.add(Heading(2, "7. Sim-to-real gap decomposition"),
                Para(f"The same {gap['n']} true trials, perceived noise-free, through each noise source alone and through "
                     "all together (each trial's noise generator is the same in every setting). The paper decomposes its "
                     "4.9-point gap (100 % in simulation, 95.1 % on ARI) into sensor noise 2.5, distribution shift 1.5 "
                     "and policy limitations 0.9 points."),
                Table(GAP_HEADERS, gap_rows(gap), "Accuracy per perception setting"),
                Table(ATTRIBUTION_HEADERS, attribution_rows(gap), "The gap, ours beside the paper's"))
    doc.add(Heading(2, "8. Notes on the paper's numbers"),
            Para("Recomputed from the quoted values (rlbam.paper), not from our trials:"), Bullets(consistency_notes()))
    return doc


def write_validation_report(out_dir: str | Path, analysis: Mapping[str, Any], gap: Mapping[str, Any] | None = None,
                            config: ValidationConfig | None = None, *, source: str | None = None) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.html`` (self-contained: the figure embedded),
    ``validation.json`` and ``fig8.png`` into ``out_dir``; return the two report paths."""
    from rlbam.study.report import code_version, render_html, render_markdown

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = draw_confusion(analysis["confusion"], out_dir / "fig8.png")
    doc = build_report(analysis, gap, config, fig, source)
    title = "RLBAM real-world validation protocol: report"
    md = atomic_write_text(out_dir / "report.md", render_markdown(doc, title))
    html = atomic_write_text(out_dir / "report.html", render_html(doc, title))
    write_json(out_dir / "validation.json", {
        "source": source, "code": code_version(), "config": config.to_dict() if config is not None else None,
        "analysis": analysis, "gap": gap,
        "paper": {"table_vi": paper.TABLE_VI, "table_vii": paper.TABLE_VII, "table_vii_macro": paper.TABLE_VII_MACRO,
                  "confidence": paper.VALIDATION_CONFIDENCE, "sim_to_real_gap": paper.SIM_TO_REAL_GAP,
                  "consistency": paper_consistency()},
    })
    return md, html


def validate(policy: QPolicy, config: ValidationConfig = ValidationConfig(), *, gap: bool = True, profile: SaliencyProfile = PAPER,
             progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Draw the trials, run them, analyse them and (``gap``) decompose the gap: ``{"trials",
    "results", "analysis", "gap"}``. ``progress(n)`` is called as trials are drawn and decided
    (total ``config.n_trials * (2 + settings)`` with the gap, else ``2 * n_trials``)."""
    trials = draw_trials(config, profile=profile, progress=progress)
    results = run_trials(policy, trials, config, profile=profile, progress=progress)
    out: dict[str, Any] = {"trials": trials, "results": results, "analysis": analyse(results), "gap": None}
    if gap:
        out["gap"] = gap_decomposition(policy, config, trials=trials, profile=profile, progress=progress)
    return out
