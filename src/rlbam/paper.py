"""The paper's reported numbers, for putting beside ours. Never used to compute anything.

Each value is quoted from the paper (Tables II-V; Sections V-VI) or SPEC 8.
"""

from typing import Any

#: Baselines (paper Sec. V): first-gaze sense, see SPEC 5.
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
