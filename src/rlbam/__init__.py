"""rlbam: teach a social robot where to look (RLBAM, reinforcement learning with habituation).

The data flows one way, and the packages are its layers (each may import only those before it;
tests/test_imports.py holds the order): files -> reporting -> world (scene, saliency, simulator,
perception, observation) -> envs -> agents -> learning (exploration, training, evaluation,
export) -> runtime (and runtime.ros) -> study -> validation -> cross_profile -> cli. Importing ``rlbam`` registers the Gymnasium
environments ``rlbam/Gaze-v0`` and ``rlbam/GazeMO-v0`` (entry points are strings, so nothing
below is imported until an environment is made).
"""

__version__ = "0.1.0"

try:  # the robot runtime needs numpy only; without gymnasium there is nothing to register
    from gymnasium.envs.registration import register, registry
except ImportError:  # pragma: no cover - exercised on the robot, not in the dev install
    pass
else:
    # With no arguments both follow the default protocol: simulator scenes only, every state of
    # the test and stress sets dropped, the pool seeded by reset(seed=...); kept in step with
    # rlbam.envs.gaze.REGISTERED_DEFAULTS (a test) so importing rlbam stays free of numpy work.
    _DEFAULTS = {"scenes": "sim", "sim_seed": None, "held_out_from": ("test", "stress")}
    for _id, _entry in (("rlbam/Gaze-v0", "rlbam.envs.gaze:GazeEnv"), ("rlbam/GazeMO-v0", "rlbam.envs.gaze:GazeMOEnv")):
        if _id not in registry:
            register(id=_id, entry_point=_entry, max_episode_steps=None, kwargs=dict(_DEFAULTS))
