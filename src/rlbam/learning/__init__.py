"""Learning a gaze policy: exploration (EPS, HAB habituation, AHAB), a run's settings, the one
training loop for every method x mode x seed, evaluation (the paper's metrics, crowds), export of
a trained policy, and which kind of rlbam file a path is.

Layer 5: may import :mod:`rlbam.agents`, :mod:`rlbam.envs`, :mod:`rlbam.world`,
:mod:`rlbam.reporting` and :mod:`rlbam.files`.
"""
