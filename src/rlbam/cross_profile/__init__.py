"""The cross-profile experiment (``rlbam profiles``): DQL trained and scored under each saliency
profile (the paper's culture-specific reward parameterisation, Sec. VII), with where their ground
truths and learned policies differ.

Above :mod:`rlbam.study`, whose statistics and report pieces it uses.
"""
