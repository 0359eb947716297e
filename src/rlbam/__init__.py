"""rlbam: teach a social robot where to look (RLBAM, reinforcement learning with habituation).

The data flows one way: scene -> saliency -> simulator/perception -> envs -> agents ->
training/evaluation -> study -> runtime. Importing ``rlbam`` registers the Gymnasium
environments ``rlbam/Gaze-v0`` and ``rlbam/GazeMO-v0`` (entry points are strings, so nothing
below is imported until an environment is made).
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

T_MAX = 50

for _id, _entry in (("rlbam/Gaze-v0", "rlbam.envs.gaze:GazeEnv"), ("rlbam/GazeMO-v0", "rlbam.envs.gaze:GazeMOEnv")):
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=None)
