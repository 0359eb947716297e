"""Gaze policies: the learners (DQL, VQL, MOL; the set network for crowds) and the baselines (random, rule-based).

Layer 4: may import :mod:`rlbam.envs`, :mod:`rlbam.world` and :mod:`rlbam.files`.
"""

from importlib import import_module
from typing import TYPE_CHECKING, Any

# Lazy (PEP 562): the robot's runtime imports rlbam.agents.policy_file and .confidence with numpy
# alone, so importing the package must not import the learners (torch, gymnasium).
_WHERE = {
    "RandomPolicy": "baselines", "RuleBasedController": "baselines", "SOnlyController": "baselines",
    "DQLAgent": "dql", "DQLBatch": "dql", "DQLConfig": "dql",
    "MOLAgent": "mol", "MOLConfig": "mol",
    "Policy": "policy",
    "SetQAgent": "set_q", "SetQConfig": "set_q",
    "VQLAgent": "vql", "VQLConfig": "vql",
}
__all__ = [
    "DQLAgent", "DQLBatch", "DQLConfig", "MOLAgent", "MOLConfig", "Policy", "RandomPolicy",
    "RuleBasedController", "SOnlyController", "SetQAgent", "SetQConfig", "VQLAgent", "VQLConfig",
]

if TYPE_CHECKING:
    from rlbam.agents.baselines import RandomPolicy, RuleBasedController, SOnlyController
    from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig
    from rlbam.agents.mol import MOLAgent, MOLConfig
    from rlbam.agents.policy import Policy
    from rlbam.agents.set_q import SetQAgent, SetQConfig
    from rlbam.agents.vql import VQLAgent, VQLConfig


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'rlbam.agents' has no attribute {name!r}")
    return getattr(import_module(f"rlbam.agents.{_WHERE[name]}"), name)
