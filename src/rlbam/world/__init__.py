"""The social scene and where it comes from: persons, cues, proxemics, the object; Elicited
Attention (the saliency and its profiles); the scenarios (:mod:`~rlbam.world.scenarios`), the
simulator that streams them (:mod:`~rlbam.world.simulator`) and perception noise; what the agent
observes (the observation vector, tabular key, crowd tokens); a lab's own scenes and profile; the
shipped test, stress and draw sets (:mod:`~rlbam.world.data`); the training scene pools; the
top-down drawing.

Layer 2: may import :mod:`rlbam.files` only.
"""
