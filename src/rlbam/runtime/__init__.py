"""The 30 Hz gaze runtime: perceived scenes in, gaze decisions out (numpy only, no torch).

Layer 6 (with :mod:`rlbam.runtime.ros`): may import :mod:`rlbam.agents` (policy files,
confidence), :mod:`rlbam.world` and :mod:`rlbam.files`.
"""
