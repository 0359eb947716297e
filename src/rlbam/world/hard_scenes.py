"""Scenes where the hard rules decide the gaze target (docs/design.md#training-scenes).

In the simulator's streams the target is seldom decided by anything but the largest EA: over
18,000 pool frames, cue priority decides 0.39 %, memory 1.8 %, orientation 2.2 % (issue 19).
A learner that never meets those rules cannot learn them. This module builds single frames
where one chosen rule decides, by planting the deciding pair of persons and adding distractors
that cannot win, then checking with :func:`rlbam.world.saliency.deciding_factor` that the rule did decide:

* ``priority``: an exact EA tie between two different cues, broken by Table I's cue priority;
* ``memory``: a person who just stopped a cue still holds elicited-attention memory (EAM) and
  wins over a person whose ``F + P`` is higher;
* ``orientation``: the person facing the robot wins over one whose ``F + P`` is higher;
* ``distance``: an exact EA tie of the same cue, broken by distance (the two at least
  ``MIN_TIE_GAP_M`` apart, so the rule is visible in the observation);
* ``object``: persons looking at the object (joint attention) make it the target.

Every scene is drawn from one ``numpy`` generator, so a seed gives the same scenes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from rlbam.world.saliency import PAPER, ORIENTATION_LEVELS, SaliencyProfile, deciding_factor, ranking
from rlbam.world.observation import EAM_NONE
from rlbam.world.scene import ACTIVITIES, MAX_PERSONS, OBJECT, Person, Scene, SceneObject

#: The rules this module can make decide, in the order of the issue.
HARD_RULES: tuple[str, ...] = ("priority", "memory", "orientation", "distance", "object")
#: What :func:`rlbam.world.saliency.deciding_factor` says for each rule's scenes.
FACTOR_OF: dict[str, str] = {"priority": "priority", "memory": "eam", "orientation": "orientation",
                             "distance": "distance"}
#: Standing distances per zone (the simulator's spots: clear of the zone limits 1.2 m and 3.6 m).
ZONE_DISTANCE_M: dict[str, tuple[float, float]] = {"personal": (0.6, 1.1), "social": (1.35, 3.4), "public": (3.8, 4.6)}
#: |theta| per orientation level (clear of the 30 and 90 degree limits).
THETA_DEG: dict[str, tuple[float, float]] = {"facing": (0.0, 25.0), "turned": (35.0, 85.0), "away": (100.0, 180.0)}
AZIMUTH_DEG = 55.0  # the Kinect's field of view, as the simulator's spots
MIN_SPACING_M = 0.6
MIN_TIE_GAP_M = 0.25  # a distance tie closer than this is a near-tie (rlbam.world.data.draw.CLOSE_TIE_M)
MIN_EA_GAP = 1.0  # every non-deciding target is at least this far below the winner (no near-ties)
EAM_FRAMES = 20  # memory scenes: the cue ended 0..EAM_FRAMES frames ago (0.9^20 = 0.12 of it left)
CUES: tuple[str, ...] = tuple(a for a in ACTIVITIES if a != "passive")
_ATTEMPTS = 400


class _Builder:
    """Random persons placed apart in the sensor's view."""

    def __init__(self, rng: np.random.Generator, profile: SaliencyProfile) -> None:
        self.rng = rng
        self.profile = profile
        self.spots: list[tuple[float, float]] = []

    def spot(self, zone: str, distance: float | None = None) -> tuple[float, float]:
        lo, hi = ZONE_DISTANCE_M[zone]
        best, best_gap = (lo, 0.0), -1.0
        for _ in range(40):
            d = float(self.rng.uniform(lo, hi)) if distance is None else distance
            a = math.radians(float(self.rng.uniform(-AZIMUTH_DEG, AZIMUTH_DEG)))
            x, y = d * math.cos(a), d * math.sin(a)
            gap = min((math.hypot(x - ox, y - oy) for ox, oy in self.spots), default=math.inf)
            if gap > best_gap:
                best, best_gap = (x, y), gap
            if gap >= MIN_SPACING_M:
                break
        self.spots.append(best)
        return best

    def theta(self, level: str) -> float:
        lo, hi = THETA_DEG[level]
        sign = 1.0 if self.rng.random() < 0.5 else -1.0
        return sign * float(self.rng.uniform(lo, hi))

    def person(self, slot: int, activity: str, zone: str, level: str, eam: float = 0.0,
               distance: float | None = None) -> Person:
        x, y = self.spot(zone, distance)
        return Person(slot=slot, x=round(x, 4), y=round(y, 4), activity=activity,
                      theta_deg=round(self.theta(level), 3), eam=eam)

    def combo(self, cues: tuple[str, ...] = CUES) -> tuple[str, str, str]:
        zones = tuple(ZONE_DISTANCE_M)
        return (cues[int(self.rng.integers(len(cues)))], zones[int(self.rng.integers(3))],
                ORIENTATION_LEVELS[int(self.rng.integers(3))])

    def value(self, combo: tuple[str, str, str]) -> float:
        """F + P + O of a combination (EA without memory)."""
        activity, zone, level = combo
        p = self.profile
        return p.gcs[activity] + p.proxemics[zone] + p.orientation[level]


def _core(profile: SaliencyProfile, combo: tuple[str, str, str]) -> float:
    return profile.gcs[combo[0]] + profile.proxemics[combo[1]]


_PAIRS: dict[tuple[int, str], tuple[SaliencyProfile, list]] = {}


def _pairs(profile: SaliencyProfile, rule: str) -> list[tuple[tuple[str, str, str], tuple[str, str, str], float]]:
    """Every (winner, loser, winner's EAM) whose pair ``rule`` decides, for one profile.

    ``orientation``: the winner faces the robot and has the lower ``F + P`` but the higher
    ``F + P + O``. ``memory``: the winner's cue ended 0..EAM_FRAMES frames ago (EAM = the drop
    in F, faded by the decay per frame), both stand at one orientation level (so memory, not
    orientation, flips the winner), the loser has the higher ``F + P``, the winner the higher EA.
    """
    key = (id(profile), rule)
    if key not in _PAIRS:
        combos = [(a, z, o) for a in CUES for z in ZONE_DISTANCE_M for o in ORIENTATION_LEVELS]
        value = {c: profile.gcs[c[0]] + profile.proxemics[c[1]] + profile.orientation[c[2]] for c in combos}
        out = []
        if rule == "orientation":
            for win in combos:
                if win[2] != "facing":
                    continue
                for lose in combos:
                    if _core(profile, lose) > _core(profile, win) and value[win] >= value[lose] + MIN_EA_GAP:
                        out.append((win, lose, 0.0))
        else:
            drops = sorted({round((profile.gcs[a] - profile.gcs[b]) * profile.eam_decay ** k, 6)
                            for a in CUES for b in CUES if profile.gcs[a] > profile.gcs[b] for k in range(EAM_FRAMES + 1)})
            for win in combos:
                for lose in combos:
                    if lose[2] != win[2] or not _core(profile, lose) > _core(profile, win):
                        continue
                    for eam in drops:
                        if eam >= EAM_NONE and value[win] + eam >= value[lose] + MIN_EA_GAP:
                            out.append((win, lose, eam))
        _PAIRS[key] = (profile, out)  # the profile kept alive, so its id stays its own
    return _PAIRS[key][1]


def _plant(rule: str, b: _Builder, slots: list[int]) -> tuple[list[Person], float, float] | None:
    """The persons that make ``rule`` decide, the EA the winner has and the largest ``F + P``
    a distractor may have (None: try again)."""
    prof, rng = b.profile, b.rng
    if rule in ("priority", "distance"):
        first = b.combo()
        if rule == "priority":
            # another cue with exactly the same F + P + O, of another priority rank
            others = [(a, z, o) for a in CUES for z in ZONE_DISTANCE_M for o in ORIENTATION_LEVELS
                      if b.value((a, z, o)) == b.value(first) and prof.cue_priority(a) != prof.cue_priority(first[0])]
            if not others:
                return None
            second = others[int(rng.integers(len(others)))]
            return [b.person(slots[0], *first), b.person(slots[1], *second)], b.value(first), math.inf
        lo, hi = ZONE_DISTANCE_M[first[1]]
        if hi - lo < 2 * MIN_TIE_GAP_M:
            return None
        d1 = float(rng.uniform(lo, hi - MIN_TIE_GAP_M))
        d2 = float(rng.uniform(d1 + MIN_TIE_GAP_M, hi))
        return ([b.person(slots[0], *first, distance=d1), b.person(slots[1], *first, distance=d2)], b.value(first),
                math.inf)
    if rule in ("orientation", "memory"):
        pairs = _pairs(prof, rule)
        if not pairs:
            return None
        win, lose, eam = pairs[int(rng.integers(len(pairs)))]
        ea_win = b.value(win) + eam
        # memory: a distractor may not beat the winner on F + P + EAM either (else orientation flips it)
        cap = _core(prof, win) + eam - MIN_EA_GAP if rule == "memory" else math.inf
        return [b.person(slots[0], *win, eam=eam), b.person(slots[1], *lose)], ea_win, cap
    if rule == "object":
        watchers = int(rng.integers(1, min(3, len(slots)) + 1))
        persons = []
        for slot in slots[:watchers]:
            zone = ("personal", "social", "social")[int(rng.integers(3))]
            persons.append(b.person(slot, "passive", zone, ORIENTATION_LEVELS[int(rng.integers(3))]))
        value = sum(prof.proxemics_value(math.hypot(p.x, p.y)) + prof.joint_attention_bonus for p in persons)
        return persons, value, math.inf
    raise ValueError(f"rule: must be one of {', '.join(HARD_RULES)} (got {rule!r})")


def hard_scene(rule: str, n_persons: int, rng: np.random.Generator, profile: SaliencyProfile = PAPER) -> Scene:
    """One scene of ``n_persons`` persons (2..6; 1..6 for ``object``) where ``rule`` decides the target."""
    if rule not in HARD_RULES:
        raise ValueError(f"rule: must be one of {', '.join(HARD_RULES)} (got {rule!r})")
    lo = 1 if rule == "object" else 2
    if not lo <= n_persons <= MAX_PERSONS:
        raise ValueError(f"n_persons: {rule} scenes need {lo}..{MAX_PERSONS} persons (got {n_persons!r})")
    for _ in range(_ATTEMPTS):
        b = _Builder(rng, profile)
        obj = None
        if rule == "object" or rng.random() < 0.3:  # an object nobody attends, now and then
            d, a = float(rng.uniform(0.9, 2.8)), math.radians(float(rng.uniform(-45.0, 45.0)))
            obj = SceneObject(round(d * math.cos(a), 4), round(d * math.sin(a), 4))
            b.spots.append((obj.x, obj.y))
        slots = [int(s) + 1 for s in rng.permutation(MAX_PERSONS)[:n_persons]]
        planted = _plant(rule, b, slots)
        if planted is None:
            continue
        persons, top, core_cap = planted
        for slot in slots[len(persons):]:  # distractors that cannot win or tie
            for _ in range(50):
                combo = b.combo()
                if b.value(combo) <= top - MIN_EA_GAP and _core(profile, combo) <= core_cap:
                    persons.append(b.person(slot, *combo))
                    break
            else:
                break
        if len(persons) != n_persons:
            continue
        scene = Scene(persons=tuple(persons), object=obj)
        if rule_decides(scene, rule, profile):
            return scene
    raise RuntimeError(f"hard_scene: no {rule} scene of {n_persons} persons after {_ATTEMPTS} attempts")


def rule_decides(scene: Scene, rule: str, profile: SaliencyProfile = PAPER) -> bool:
    """Whether ``rule`` decides ``scene``'s target, with no near-tie beside the deciding one."""
    ranked = ranking(scene, profile)
    if rule == "object":
        return ranked[0].action == OBJECT and (len(ranked) < 2 or ranked[0].ea - ranked[1].ea >= MIN_EA_GAP)
    if deciding_factor(scene, profile) != FACTOR_OF[rule]:
        return False
    if rule in ("priority", "distance"):  # the tie is the top two; the third is clear of them
        ok = len(ranked) < 3 or ranked[1].ea - ranked[2].ea >= MIN_EA_GAP
        return ok and (rule == "priority" or abs(ranked[0].distance - ranked[1].distance) >= MIN_TIE_GAP_M - 1e-9)
    return ranked[0].ea - ranked[1].ea >= MIN_EA_GAP


def hard_scenes(counts: Mapping[str, int], seed: int, person_shares: Mapping[int, float],
                profile: SaliencyProfile = PAPER) -> list[tuple[str, Scene]]:
    """``counts[rule]`` scenes per rule, each with a person count drawn from ``person_shares``
    (restricted to the counts the rule can take), as ``(rule, scene)`` pairs in rule order."""
    rng = np.random.default_rng([seed, 0x4A2D])
    out: list[tuple[str, Scene]] = []
    for rule in HARD_RULES:
        n = int(counts.get(rule, 0))
        lo = 1 if rule == "object" else 2
        sizes = [c for c in sorted(person_shares) if lo <= c <= MAX_PERSONS and person_shares[c] > 0]
        weights = np.array([person_shares[c] for c in sizes], dtype=float)
        weights /= weights.sum()
        for _ in range(n):
            size = sizes[int(rng.choice(len(sizes), p=weights))]
            out.append((rule, hard_scene(rule, size, rng, profile)))
    return out


__all__ = ["FACTOR_OF", "HARD_RULES", "hard_scene", "hard_scenes", "rule_decides"]
