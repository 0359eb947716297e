"""The real-world validation protocol (paper Sec. VI.C, Tables VI-VII, Fig. 8) and the
sim-to-real gap decomposition, on simulated trials or on a lab's own robot logs.

The paper scores its DQL policy on ARI in 448 trials: one experimenter (112), two (157), three
(112) and low-saliency states with nobody present (67), the ground truth being the EA formula
applied to the observed cues. Here:

* :func:`draw_trials` draws those 448 trials from the simulator (:mod:`rlbam.world.simulator`): frames
  of the protocol's scenarios with exactly 1, 2 or 3 persons present, and empty rooms. Each
  trial holds the TRUE scene (its ground truth is the noise-free EA argmax,
  :func:`rlbam.world.saliency.ground_truth`) and the PERCEIVED scene (the true one through the
  Kinect-like perception-noise model, :class:`rlbam.world.perception.PerceptionNoise`, with a
  generator seeded per trial).
* :func:`run_trials` asks the policy once per trial, on the perceived scene, through the
  robot's own :class:`rlbam.runtime.decision.GazeDecider` (softmax confidence, Q-margin,
  oversight flag). The robot's current gaze before the decision is a random target (seeded;
  as in training and in the 1,020 test episodes, docs/design.md#the-trial-and-its-reward), or the environment with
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

Layer 8: may import every layer below it (the runtime's decision core, the study's statistics).
"""

from rlbam.validation.protocol import (
    SINGLE,
    TWO,
    THREE,
    LOW_SALIENCY,
    CATEGORIES,
    CATEGORY_PERSONS,
    UNSPECIFIED,
    OVERALL,
    CATEGORY_SCENARIOS,
    DEFAULT_NOISE,
    INITIAL_GAZES,
    HIGH_CONFIDENCE,
    AMBIGUOUS_BAND,
    TRIAL_REQUIRED,
    TRIAL_OPTIONAL,
    ValidationConfig,
    Trial,
    TrialResult,
    perceive_trials,
    draw_trials,
    run_trials,
    OraclePolicy,
)
from rlbam.validation.analysis import (
    wilson,
    table_vi,
    table_vii,
    confusion,
    confidence_analysis,
    oversight_analysis,
    analyse,
    paper_consistency,
    gap_settings,
    SOURCE_LABEL,
    SOURCE_MEANING,
    gap_decomposition,
)
from rlbam.validation.lab_trials import (
    TrialProblem,
    TrialsFileError,
    parse_trial,
    read_trials,
    TrialsRead,
    load_trials_jsonl,
    write_trials_jsonl,
)
from rlbam.validation.robot_ticks import (
    TICK_HEADERS,
    TickGrouper,
    TickReport,
    tick_rows,
)
from rlbam.validation.report import (
    draw_confusion,
    fig8_confusion,
    table_vi_rows,
    TABLE_VI_HEADERS,
    TABLE_VII_HEADERS,
    table_vii_rows,
    confidence_rows,
    oversight_rows,
    GAP_HEADERS,
    gap_rows,
    ATTRIBUTION_HEADERS,
    attribution_rows,
    consistency_notes,
    build_report,
    write_validation_report,
    validate,
)

__all__ = [
    "AMBIGUOUS_BAND",
    "ATTRIBUTION_HEADERS",
    "CATEGORIES",
    "CATEGORY_PERSONS",
    "CATEGORY_SCENARIOS",
    "DEFAULT_NOISE",
    "GAP_HEADERS",
    "HIGH_CONFIDENCE",
    "INITIAL_GAZES",
    "LOW_SALIENCY",
    "OVERALL",
    "OraclePolicy",
    "SINGLE",
    "SOURCE_LABEL",
    "SOURCE_MEANING",
    "TABLE_VII_HEADERS",
    "TABLE_VI_HEADERS",
    "THREE",
    "TICK_HEADERS",
    "TickGrouper",
    "TickReport",
    "TrialsRead",
    "TRIAL_OPTIONAL",
    "TRIAL_REQUIRED",
    "TWO",
    "Trial",
    "TrialProblem",
    "TrialResult",
    "TrialsFileError",
    "UNSPECIFIED",
    "ValidationConfig",
    "analyse",
    "attribution_rows",
    "build_report",
    "confidence_analysis",
    "confidence_rows",
    "confusion",
    "consistency_notes",
    "draw_confusion",
    "draw_trials",
    "fig8_confusion",
    "gap_decomposition",
    "gap_rows",
    "gap_settings",
    "load_trials_jsonl",
    "oversight_analysis",
    "oversight_rows",
    "paper_consistency",
    "parse_trial",
    "perceive_trials",
    "run_trials",
    "read_trials",
    "table_vi",
    "tick_rows",
    "table_vi_rows",
    "table_vii",
    "table_vii_rows",
    "validate",
    "wilson",
    "write_trials_jsonl",
    "write_validation_report",
]
