"""Gymnasium environments of the gaze trial (registered as ``rlbam/Gaze-v0`` and ``rlbam/GazeMO-v0``).

Layer 3: may import :mod:`rlbam.world` and :mod:`rlbam.files`.
"""

from rlbam.world.observation import OBS_DIM, encode_scene, scene_key, tabular_key, with_gaze
from rlbam.envs.gaze import OBJECTIVES, SOURCES, GazeEnv, GazeMOEnv, Trial, objective_rewards, scalar_reward

__all__ = [
    "OBJECTIVES",
    "OBS_DIM",
    "SOURCES",
    "GazeEnv",
    "GazeMOEnv",
    "Trial",
    "encode_scene",
    "objective_rewards",
    "scalar_reward",
    "scene_key",
    "tabular_key",
    "with_gaze",
]
