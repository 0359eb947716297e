"""The paper's reported numbers, for putting beside ours. Never used to compute anything.

Each value is quoted from the paper (Tables II, III, VI; Sections V-VI) or SPEC 8.
"""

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
