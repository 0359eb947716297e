"""What the agent sees: the observation vector of a scene, and the tabular key (docs/design.md#tabular-key).

Numpy only: the environments, the learners and the robot runtime all encode scenes here.

Layout (all in [0, 1], float32), per slot 1..6 (``SLOT_DIM`` = 20 values each):

====  ===================================================================
0     present
1-7   activity one-hot (``ACTIVITIES`` order)
8     distance / ``D_MAX`` (clipped)
9-11  proxemic zone one-hot (personal, social, public)
12    |theta| / 180
13-15 orientation level one-hot (facing, turned, away)
16    EAM / ``eam_max`` (clipped)
17-19 EAM level one-hot (none, < 50, >= 50)
====  ===================================================================

then the object (present, attending persons / 6, distance / ``D_MAX``) and the current gaze
target one-hot (8). The levels are in the vector as one-hots, not only as raw values, so that
the tabular key read back from an observation is exact at every zone and angle boundary.
"""

from __future__ import annotations

import numpy as np

from rlbam.world.saliency import ORIENTATION_LEVELS, PAPER, ZONES, SaliencyProfile
from rlbam.world.scene import ACTIVITIES, MAX_PERSONS, N_ACTIONS, Person, Scene

D_MAX = 8.0  # metres; Kinect-range scenes lie inside, farther persons clip to 1.0
EAM_HIGH = 50.0  # docs/design.md#tabular-key: EAM levels 0, < 50, >= 50
EAM_NONE = 1.0  # below one point of EA a faded memory counts as none

SLOT_DIM = 20
ACT = slice(1, 1 + len(ACTIVITIES))
DIST = 8
ZONE = slice(9, 12)
THETA = 12
ORIENT = slice(13, 16)
EAM = 16
EAMLVL = slice(17, 20)
OBJECT_OFFSET = MAX_PERSONS * SLOT_DIM
GAZE_OFFSET = OBJECT_OFFSET + 3
OBS_DIM = GAZE_OFFSET + N_ACTIONS  # 131


def eam_level(eam: float) -> int:
    if eam < EAM_NONE:
        return 0
    return 1 if eam < EAM_HIGH else 2


_ACTIVITY_INDEX = {a: i for i, a in enumerate(ACTIVITIES)}
_ZONE_INDEX = {z: i for i, z in enumerate(ZONES)}
_ORIENT_INDEX = {o: i for i, o in enumerate(ORIENTATION_LEVELS)}


def _write_person(person: Person, obs: np.ndarray, base: int, profile: SaliencyProfile) -> None:
    """One person's ``SLOT_DIM`` values at ``obs[base:]`` (zeros on entry), element by element at
    flat indices: the runtime encodes a scene on every decision, and numpy's views of a row's
    parts would cost more than the writes."""
    d = person.distance
    theta = person.theta_deg
    eam = person.eam
    obs[base] = 1.0
    obs[base + ACT.start + _ACTIVITY_INDEX[person.activity]] = 1.0
    obs[base + DIST] = min(d / D_MAX, 1.0)
    obs[base + ZONE.start + _ZONE_INDEX[profile.zone(d)]] = 1.0
    obs[base + THETA] = abs(theta) / 180.0
    obs[base + ORIENT.start + _ORIENT_INDEX[profile.orientation_level(theta)]] = 1.0
    obs[base + EAM] = min(eam / profile.gcs_max, 1.0)
    obs[base + EAMLVL.start + eam_level(eam)] = 1.0


def encode_person(person: Person, row: np.ndarray, profile: SaliencyProfile = PAPER) -> None:
    """Write one person's ``SLOT_DIM`` values into ``row`` (zeros on entry); shared by the
    observation vector and the crowd tokens (rlbam.world.tokens)."""
    _write_person(person, row, 0, profile)


def encode_scene(scene: Scene, profile: SaliencyProfile = PAPER) -> np.ndarray:
    """The observation of a scene without its gaze part (the gaze one-hot is left at 0)."""
    obs = np.zeros(OBS_DIM, dtype=np.float32)
    for person in scene.persons:
        if person.slot > MAX_PERSONS:  # a crowd scene: the set network's tokens take it (rlbam.world.tokens)
            raise ValueError(f"persons: slot {person.slot} does not fit the {MAX_PERSONS}-slot observation "
                             "(docs/design.md#crowds-beyond-six)")
        _write_person(person, obs, (person.slot - 1) * SLOT_DIM, profile)
    if scene.object is not None:
        attending = sum(1 for p in scene.persons if p.activity == "passive")
        obs[OBJECT_OFFSET] = 1.0
        obs[OBJECT_OFFSET + 1] = attending / MAX_PERSONS
        obs[OBJECT_OFFSET + 2] = min(scene.object.distance / D_MAX, 1.0)
    return obs


def with_gaze(base: np.ndarray, gaze: int) -> np.ndarray:
    obs = base.copy()
    obs[GAZE_OFFSET + gaze] = 1.0
    return obs


def scene_key(obs: np.ndarray) -> int:
    """The discretised scene of docs/design.md#tabular-key (everything but the gaze), as one integer.

    Per slot: activity, zone, orientation level, EAM level and the rank of its distance
    among the present persons (ties share a rank); then the object flag (none / unattended /
    attended). Mixed radix, so distinct discretised states get distinct keys.
    """
    slots = obs[:OBJECT_OFFSET].reshape(MAX_PERSONS, SLOT_DIM)
    present = slots[:, 0] > 0.5
    dists = slots[present, DIST]
    ranks = np.searchsorted(np.unique(dists), dists)
    key = 0
    r = 0
    for i in range(MAX_PERSONS):
        code = 0
        if present[i]:
            row = slots[i]
            act = int(np.argmax(row[ACT]))
            zone = int(np.argmax(row[ZONE]))
            orient = int(np.argmax(row[ORIENT]))
            lvl = int(np.argmax(row[EAMLVL]))
            code = 1 + (((act * 3 + zone) * 3 + orient) * 3 + lvl) * MAX_PERSONS + int(ranks[r])
            r += 1
        key = key * (1 + len(ACTIVITIES) * 27 * MAX_PERSONS) + code
    obj = 0 if obs[OBJECT_OFFSET] < 0.5 else (2 if obs[OBJECT_OFFSET + 1] > 0 else 1)
    return key * 3 + obj


def tabular_key(obs: np.ndarray) -> int:
    """The discretised state of docs/design.md#tabular-key: the scene key and the current gaze target."""
    gaze = int(obs[GAZE_OFFSET:].argmax())
    return scene_key(obs) * N_ACTIONS + gaze
