"""Gaze policies: the learners (DQL, VQL, MOL; the set network for crowds) and the baselines (random, rule-based)."""

from rlbam.agents.baselines import RandomPolicy, RuleBasedController, SOnlyController
from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig
from rlbam.agents.mol import MOLAgent, MOLConfig
from rlbam.agents.policy import Policy
from rlbam.agents.set_q import SetQAgent, SetQConfig
from rlbam.agents.vql import VQLAgent, VQLConfig

__all__ = [
    "DQLAgent",
    "DQLBatch",
    "DQLConfig",
    "MOLAgent", "MOLConfig", "Policy", "RandomPolicy", "RuleBasedController", "SOnlyController", "SetQAgent", "SetQConfig",
    "VQLAgent", "VQLConfig"]
