"""What the set network sees: a scene as tokens, one per target (docs/design.md#crowds-beyond-six).

Numpy only: the crowd env, the set learner and the robot runtime all encode scenes here.

A scene of N slots becomes N + 2 tokens in action order (persons by slot 1..N, the object, the
environment), each ``TOKEN_DIM`` values in [0, 1] (float32). Nothing in a token names its slot,
so a network that treats tokens alike is permutation invariant: which slot a person holds does
not change what it is worth. An empty slot, or an absent object, is a token of zeros
(:func:`present_mask` reads presence back from the kind one-hot).

====  ===================================================================
0-2   kind one-hot (person, object, environment); all 0: absent
3     the robot gazes at this target now
4-22  a person's cues: the 19 values after ``present`` in an observation slot
      (activity, distance, zone, |theta|, orientation level, EAM, EAM level;
      :func:`rlbam.world.observation.encode_person`)
23    object: attending persons / 6 (the observation's scale; may exceed 1 in a crowd)
24    object: distance / ``D_MAX``
====  ===================================================================
"""

from __future__ import annotations

import numpy as np

from rlbam.world.observation import D_MAX, SLOT_DIM, encode_person
from rlbam.world.saliency import PAPER, SaliencyProfile
from rlbam.world.scene import MAX_PERSONS, Scene

KIND_PERSON, KIND_OBJECT, KIND_ENVIRONMENT = 0, 1, 2
GAZED = 3
PERSON = slice(4, 4 + SLOT_DIM - 1)
ATTENDING = PERSON.stop
OBJECT_DIST = ATTENDING + 1
TOKEN_DIM = OBJECT_DIST + 1  # 25


def n_tokens(max_persons: int) -> int:
    """Tokens of a scene of ``max_persons`` slots: one per target."""
    return max_persons + 2


def encode_tokens(scene: Scene, max_persons: int, profile: SaliencyProfile = PAPER) -> np.ndarray:
    """The tokens of ``scene`` padded to ``max_persons`` slots, (N + 2, TOKEN_DIM), gaze flag 0.

    Raises ValueError (naming ``max_persons``) when a person's slot does not fit.
    """
    tokens = np.zeros((n_tokens(max_persons), TOKEN_DIM), dtype=np.float32)
    row = np.zeros(SLOT_DIM, dtype=np.float32)
    for person in scene.persons:
        if person.slot > max_persons:
            raise ValueError(f"max_persons: a person holds slot {person.slot}, more than the {max_persons} slots "
                             "of this network (docs/design.md#crowds-beyond-six)")
        row[:] = 0.0
        encode_person(person, row, profile)
        token = tokens[person.slot - 1]
        token[KIND_PERSON] = 1.0
        token[PERSON] = row[1:]
    if scene.object is not None:
        token = tokens[max_persons]
        token[KIND_OBJECT] = 1.0
        token[ATTENDING] = sum(1 for p in scene.persons if p.activity == "passive") / MAX_PERSONS
        token[OBJECT_DIST] = min(scene.object.distance / D_MAX, 1.0)
    tokens[max_persons + 1, KIND_ENVIRONMENT] = 1.0
    return tokens


def encode_flat(scene: Scene, max_persons: int, gaze: int, profile: SaliencyProfile = PAPER) -> np.ndarray:
    """The tokens flattened to one vector, with the gaze flag of action ``gaze`` set (what the
    crowd env returns and the replay stores)."""
    tokens = encode_tokens(scene, max_persons, profile)
    tokens[gaze, GAZED] = 1.0
    return tokens.reshape(-1)


def as_tokens(obs: np.ndarray) -> np.ndarray:
    """A flat token observation (or a batch of them) as (..., T, TOKEN_DIM)."""
    obs = np.asarray(obs)
    if obs.shape[-1] % TOKEN_DIM:
        raise ValueError(f"obs: {obs.shape[-1]} values are not whole tokens of {TOKEN_DIM}")
    return obs.reshape(*obs.shape[:-1], obs.shape[-1] // TOKEN_DIM, TOKEN_DIM)


def present_mask(tokens: np.ndarray) -> np.ndarray:
    """True for each token that is a present target (its kind one-hot is set)."""
    return np.asarray(tokens)[..., KIND_PERSON:KIND_ENVIRONMENT + 1].sum(axis=-1) > 0.5
