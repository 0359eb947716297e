"""The paper's reported numbers, for putting beside ours. Never used to compute anything.

Each value is quoted from the paper (Tables II-V; Sections V-VI) as the paper prints them.
"""

from typing import Any

#: Baselines (paper Sec. V): first-gaze sense, see docs/design.md#metrics.
RANDOM_ACCURACY = 0.125
RULE_BASED_ACCURACY = 0.942

#: Table II, mean over 9 runs: success, steps, confidence, margin, transfer.
TABLE_II = {
    ("dql", "eps"): {"success": 1.000, "steps": 2.31, "confidence": 0.848, "margin": 4.89, "transfer": 0.956},
    ("dql", "hab"): {"success": 1.000, "steps": 2.08, "confidence": 0.878, "margin": 5.00, "transfer": 0.963},
    ("vql", "eps"): {"success": 1.000, "steps": 3.70, "confidence": 0.227, "margin": 0.29, "transfer": 0.748},
    ("vql", "hab"): {"success": 1.000, "steps": 3.72, "confidence": 0.224, "margin": 0.25, "transfer": 0.747},
    ("mol", "eps"): {"success": 0.999, "steps": 7.84, "confidence": 0.200, "margin": 0.001, "transfer": 0.717},
    ("mol", "hab"): {"success": 0.978, "steps": 16.14, "confidence": 0.200, "margin": 0.000, "transfer": 0.684},
}

#: Table III: habituation resets per run (mean, SD).
TABLE_III_RESETS = {"dql": (44.9, 9.8), "vql": (93.3, 7.3), "mol": (7368.2, 28.6)}

# Table IV (HAB vs EPS within each method): t has the sign of EPS - HAB, d is unsigned as
# printed; "p" is the printed value, or its bound where the paper prints "<0.001".
TABLE_IV: dict[tuple[str, str], dict[str, Any]] = {
    ("dql", "avg_steps"): {"t": 0.59, "p": 0.573, "p_text": "0.573", "d": 0.35, "label": "S"},
    ("dql", "confidence"): {"t": -0.74, "p": 0.482, "p_text": "0.482", "d": 0.40, "label": "S"},
    ("dql", "transfer_score"): {"t": -0.62, "p": 0.551, "p_text": "0.551", "d": 0.37, "label": "S"},
    ("vql", "avg_steps"): {"t": -0.21, "p": 0.836, "p_text": "0.836", "d": 0.10, "label": "N"},
    ("vql", "confidence"): {"t": 0.15, "p": 0.882, "p_text": "0.882", "d": 0.07, "label": "N"},
    ("vql", "transfer_score"): {"t": 0.21, "p": 0.840, "p_text": "0.840", "d": 0.09, "label": "N"},
    ("mol", "success_rate"): {"t": 4.89, "p": 0.001, "p_text": "0.001", "d": 2.28, "label": "L"},
    ("mol", "avg_steps"): {"t": -5.40, "p": 0.001, "p_text": "<0.001", "d": 2.24, "label": "L"},
    ("mol", "transfer_score"): {"t": 3.56, "p": 0.007, "p_text": "0.007", "d": 1.67, "label": "L"},
}
# Table V (one-way ANOVA across methods within a mode): F and p as printed.
TABLE_V: dict[str, dict[str, dict[str, Any]]] = {
    "success_rate": {"eps": {"F": 4.00, "p": 0.032, "p_text": "0.032"}, "hab": {"F": 25.07, "p": 0.001, "p_text": "<0.001"}},
    "avg_steps": {"eps": {"F": 77.23, "p": 0.001, "p_text": "<0.001"}, "hab": {"F": 62.61, "p": 0.001, "p_text": "<0.001"}},
    "confidence": {"eps": {"F": 292.33, "p": 0.001, "p_text": "<0.001"}, "hab": {"F": 1580.88, "p": 0.001, "p_text": "<0.001"}},
    "q_margin": {"eps": {"F": 34.12, "p": 0.001, "p_text": "<0.001"}, "hab": {"F": 98.47, "p": 0.001, "p_text": "<0.001"}},
    "transfer_score": {"eps": {"F": 189.56, "p": 0.001, "p_text": "<0.001"}, "hab": {"F": 277.34, "p": 0.001, "p_text": "<0.001"}},
}
# Sec. V: training episodes per run (for the paper's share of episodes with a reset).
TRAINING_EPISODES = 10_000
# Sec. V / Table II: runs per configuration ("mean over 9 runs") and greedy test episodes per run
# (51 test states x 20 passes); with TRAINING_EPISODES, what "paper scale" means in the report.
SEEDS = 9
TEST_EPISODES = 1_020


# ---------------------------------------------------------------------------------------------
# Real-world validation on ARI (Sec. VI.C and VII). QUOTED from the paper, for putting beside
# ours (rlbam.validation); never used to compute anything of ours.
# ---------------------------------------------------------------------------------------------

#: Table VI: accuracy by state category, Wilson 95 % CI (lo, hi), as printed.
TABLE_VI: dict[str, dict[str, Any]] = {
    "Single experimenter": {"n": 112, "accuracy": 0.938, "ci": (0.877, 0.969)},
    "Two experimenters": {"n": 157, "accuracy": 0.981, "ci": (0.945, 0.993)},
    "Three experimenters": {"n": 112, "accuracy": 0.964, "ci": (0.912, 0.986)},
    "Low Saliency": {"n": 67, "accuracy": 0.881, "ci": (0.782, 0.938)},
    "Overall": {"n": 448, "accuracy": 0.951, "ci": (0.927, 0.967)},
}

#: Table VII: per-class precision, recall, F1, support. The paper's "Gaze At experimenter k"
#: is our ``personk``; it has no rows for persons 4-6 (three experimenters took part).
TABLE_VII: dict[str, dict[str, float]] = {
    "person2": {"precision": 0.667, "recall": 0.952, "f1": 0.784, "support": 105},
    "person1": {"precision": 0.724, "recall": 0.728, "f1": 0.726, "support": 169},
    "person3": {"precision": 0.609, "recall": 0.654, "f1": 0.631, "support": 107},
    "environment": {"precision": 0.400, "recall": 0.030, "f1": 0.056, "support": 67},
    "object": {"precision": 0.000, "recall": 0.000, "f1": 0.000, "support": 0},
}
TABLE_VII_MACRO = {"precision": 0.600, "recall": 0.591, "f1": 0.549, "support": 448}

#: The confidence analysis of Sec. VI.C (softmax confidence mean, SD; Q-margin means; the
#: Welch/Student t is not named in the paper; "p_text" as printed).
VALIDATION_CONFIDENCE: dict[str, Any] = {
    "correct": {"mean": 0.752, "sd": 0.221},
    "incorrect": {"mean": 0.562, "sd": 0.318},
    "t": 3.21,
    "p": 0.002,
    "p_text": "0.002",
    "margin_correct": 2.906,
    "margin_incorrect": 0.867,
    "margin_ratio": 3.35,
    "spearman_rho": 0.42,
    "spearman_p_text": "<0.001",
    "share_above_070": 0.62,  # "high confidence (>0.70) across 62% of trials"
    "share_040_060": 0.15,  # "lower confidence (0.40-0.60) in the 15% of ambiguous scenarios"
    "two_experimenter_confidence": 0.782,  # "mean softmax: 0.782 for two-experimenter states"
    "overall_sec_vii": {"mean": 0.742, "sd": 0.239},  # Sec. VII: "softmax: 0.742±0.239"
}


#: The sim-to-real gap decomposition, in percentage points (Sec. VI.C and VII).
SIM_TO_REAL_GAP: dict[str, float] = {
    "total": 4.9,
    "sensor_noise": 2.5,  # "sensor noise and perception errors" (Kinect tracking failures, occlusion)
    "distribution_shift": 1.5,  # "environmental distribution shift (lighting, spatial layout)"
    "policy_limitations": 0.9,  # "genuine policy limitations" (ambiguous, similar engagement)
}
