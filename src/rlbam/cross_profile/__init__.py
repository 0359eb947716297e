"""The cross-profile experiment (``rlbam profiles``): DQL trained and scored under each saliency
profile (the paper's culture-specific reward parameterisation, Sec. VII), with where their ground
truths and learned policies differ.

Layer 9: may import every layer below it (above :mod:`rlbam.study`, whose statistics and report
pieces it uses), but not the runtime, which it never needs.
"""
