"""The validation protocol's trials: the paper's 448, drawn from the simulator through perception noise, and run."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from rlbam.files.checks import check_int, check_number
from rlbam.world.observation import D_MAX, OBJECT_OFFSET, OBS_DIM, SLOT_DIM
from rlbam.world.perception import PerceptionNoise
from rlbam.runtime.core import CoreConfig, DecisionCore
from rlbam.runtime.decision import DECISION_FIELDS, MIN_CONFIDENCE, MIN_MARGIN, ROBOT_FIELDS, OversightConfig, QPolicy
from rlbam.world.saliency import ORIENTATION_LEVELS, PAPER, RATE_HZ, ZONES, SaliencyProfile, ground_truth
from rlbam.world.scene import (
    ACTIVITIES,
    ENVIRONMENT,
    MAX_PERSONS,
    N_ACTIONS,
    TARGETS,
    Person,
    Scene,
    SceneObject,
)
from rlbam.world.simulator import simulate

#: The paper's state categories (Table VI) and how many persons each has present.
SINGLE, TWO, THREE, LOW_SALIENCY = "Single experimenter", "Two experimenters", "Three experimenters", "Low Saliency"

CATEGORIES: tuple[str, ...] = (SINGLE, TWO, THREE, LOW_SALIENCY)
CATEGORY_PERSONS: dict[str, int] = {SINGLE: 1, TWO: 2, THREE: 3, LOW_SALIENCY: 0}
#: Category of a logged trial without one and without a scene to count persons in.
UNSPECIFIED = "Unspecified"
OVERALL = "Overall"

#: The simulator scenarios each category's trials come from, in rotation (the paper's protocol, docs/design.md#the-simulator:
#: entry, passive behaviour, engagement, departure and re-entry, multi-party; empty rooms).
CATEGORY_SCENARIOS: dict[str, tuple[str, ...]] = {
    SINGLE: ("single_entry", "active_engagement", "passive_object", "departure_reentry", "multiparty"),
    TWO: ("active_engagement", "passive_object", "departure_reentry", "multiparty"),
    THREE: ("passive_object", "departure_reentry", "multiparty"),
    LOW_SALIENCY: ("empty_room",),
}

#: Our default perception noise for validation: Kinect-like, of the order of what skeleton
#: tracking of up to three people at 0.5-5 m in a lab gives. These are choices, not
#: measurements on ARI (docs/robot.md#validating-on-a-robot, "Default perception noise"):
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

#: Fields a logged trial may have (JSON lines); the decision record's fields (``rlbam run``'s
#: and the ROS node's, one schema: rlbam.runtime.decision.DECISION_FIELDS and ROBOT_FIELDS) are
#: accepted as they are, so that a decision record plus ``truth`` is a trial.
TRIAL_REQUIRED = ("target", "confidence", "margin", "truth")
TRIAL_OPTIONAL = tuple(k for k in dict.fromkeys(("oversight", "category", "scene", *DECISION_FIELDS, *ROBOT_FIELDS,
                                                 "id", "note")) if k not in TRIAL_REQUIRED)



# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class ValidationConfig:
    """The validation protocol. Defaults: the paper's 448 trials, our Kinect-like noise,
    the paper's oversight thresholds (MIN_CONFIDENCE and MIN_MARGIN of rlbam.runtime.decision)."""

    one: int = 112
    two: int = 157
    three: int = 112
    low_saliency: int = 67
    noise: PerceptionNoise = DEFAULT_NOISE
    seed: int = 0
    min_confidence: float = MIN_CONFIDENCE
    min_margin: float = MIN_MARGIN
    #: The robot's gaze before each decision: "random" (uniform over the 8 targets, seeded;
    #: the trials of docs/design.md#the-trial-and-its-reward) or "environment" (the runtime's start-up gaze).
    initial_gaze: str = "random"
    #: Each simulated stream is this long, and gives up to ``trials_per_stream`` trials (frames
    #: at least ``min_frame_gap_s`` apart), so that trials differ in positions, cues and memory.
    stream_seconds: float = 10.0
    trials_per_stream: int = 4
    min_frame_gap_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("one", "two", "three", "low_saliency", "seed"):
            check_int(name, getattr(self, name), 0, numpy=True)
        if not isinstance(self.noise, PerceptionNoise):
            raise ValueError(f"noise: must be a PerceptionNoise (got {self.noise!r})")
        OversightConfig(self.min_confidence, self.min_margin)  # validates both
        if self.initial_gaze not in INITIAL_GAZES:
            raise ValueError(f"initial_gaze: must be one of {', '.join(INITIAL_GAZES)} (got {self.initial_gaze!r})")
        check_number("stream_seconds", self.stream_seconds, 2.0, finite=True)
        check_int("trials_per_stream", self.trials_per_stream, 1)
        check_number("min_frame_gap_s", self.min_frame_gap_s, 0.0, finite=True)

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
    gap = max(1, round(config.min_frame_gap_s * RATE_HZ))  # frames of the simulated stream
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
    """One decision per trial on its perceived scene, by a fresh decision core
    (:meth:`~rlbam.runtime.core.DecisionCore.decide_once`) whose current gaze is the trial's
    initial gaze; scored against the true scene's ground truth."""
    dim = getattr(policy, "obs_dim", OBS_DIM)
    if dim != OBS_DIM:
        raise ValueError(f"policy: takes {dim} inputs; the observation has {OBS_DIM}")
    oversight = config.oversight
    results = []
    # single decisions on independent trials: the core without a stream's rules, and the policy
    # asked even in an empty room, as the paper scores it (docs/design.md#gaze-stability)
    single = CoreConfig(min_confidence=oversight.min_confidence, min_margin=oversight.min_margin, scan_when_empty=False)
    for trial in trials:
        d = DecisionCore(policy, single, profile=profile).decide_once(trial.perceived_scene, trial.initial_gaze)
        results.append(TrialResult(trial.index, trial.category, trial.truth_target, d.target, d.confidence, d.margin,
                                   d.oversight, TARGETS[trial.initial_gaze], None, trial.perceived_scene))
        if progress is not None:
            progress(1)
    return results


# ------------------------------------------------------------------------------- policies


class OraclePolicy:
    """The best a policy can do on what it perceives: Q = -3 [a != EA argmax of the perceived
    scene] (the mis-gaze penalty of docs/design.md#the-trial-and-its-reward; softmax confidence 0.74, margin 3).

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
