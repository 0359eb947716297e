"""Gaze policies: the learners (DQL, VQL, MOL) and the baselines (random, rule-based)."""

from rlbam.agents.baselines import RandomPolicy, RuleBasedController
from rlbam.agents.policy import Policy

__all__ = ["Policy", "RandomPolicy", "RuleBasedController"]
