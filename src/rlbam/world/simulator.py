"""Scenario simulator: seeded 30 Hz streams of social scenes (stands in for IsaacSim, docs/design.md#the-simulator).

The scenarios themselves (the casts and their choreography) are :mod:`rlbam.world.scenarios`;
this module holds the stream mechanics. A cast's scripts are compiled to 30 Hz frames:
positions and orientations interpolated between keyframes, a person present while within the
Kinect's range, slots assigned like a Kinect tracker (a new person takes the lowest free slot
1..6), the elicited-attention memory EAM run through time with
:func:`rlbam.world.saliency.update_eam`, and the gaze of every frame that of an ideal follower
(the previous frame's ground-truth target). :func:`simulate` gives one scenario's stream; the
``sample_*`` functions draw training and test frames from many short streams. The same seed
gives the same frames.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from rlbam.files.checks import check_int, check_number
from rlbam.world.saliency import PAPER, RATE_HZ, SaliencyProfile, ground_truth, update_eam
from rlbam.world.scenarios import CROWD_MIN_PERSONS, CROWD_SCENARIOS, SCENARIOS, SENSOR_RANGE_M, Cast, build_cast
from rlbam.world.scene import ACTIVITIES, CROWD_MAX_PERSONS, MAX_PERSONS, Person, Scene, check_max_persons
from rlbam.world.scene import wrap_deg_mod as _wrap

# What the callers import from here, the scenarios' names with the stream's.
__all__ = [
    "CROWD_MIN_PERSONS", "CROWD_SCENARIOS", "RATE_HZ", "SCENARIOS", "SCENARIOS_FOR_COUNT", "SENSOR_RANGE_M",
    "sample_crowd_frames", "sample_frames", "sample_frames_by_persons", "simulate",
]

_ACTIVITY_CODE = {a: i for i, a in enumerate(ACTIVITIES)}
_IDLE = _ACTIVITY_CODE["idle"]


# -------------------------------------------------------------------------------- frames


class _Stream:
    """A cast compiled to per-frame arrays (pose, activity, presence, slot, EAM)."""

    def __init__(self, cast: Cast, n_frames: int, rate_hz: float, profile: SaliencyProfile,
                 max_persons: int = MAX_PERSONS):
        self.obj, self.n_frames, self.rate_hz, self.profile = cast.obj, n_frames, rate_hz, profile
        self.max_persons = max_persons
        n = len(cast.scripts)
        times = np.arange(n_frames) / rate_hz
        self.x = np.zeros((n, n_frames))
        self.y = np.zeros((n, n_frames))
        self.theta = np.zeros((n, n_frames))
        self.code = np.full((n, n_frames), _IDLE, dtype=np.int64)
        self.present = np.zeros((n, n_frames), dtype=bool)
        for i, s in enumerate(cast.scripts):
            kt = np.array([k.t for k in s.keyframes])
            self.x[i] = np.round(np.interp(times, kt, [k.x for k in s.keyframes]), 4)
            self.y[i] = np.round(np.interp(times, kt, [k.y for k in s.keyframes]), 4)
            th = np.interp(times, kt, [k.theta_deg for k in s.keyframes])
            # Binary 1/64 deg steps wrap exactly, so the JSON round trip gives the same theta.
            self.theta[i] = _wrap(np.round(th * 64.0) / 64.0)
            for seg in s.segments:
                i0 = max(0, math.ceil(seg.start * rate_hz - 1e-9))
                i1 = min(n_frames, math.ceil(seg.end * rate_hz - 1e-9))
                self.code[i, i0:i1] = _ACTIVITY_CODE[seg.activity]
            self.present[i] = (times >= s.appear_s - 1e-9) & (np.hypot(self.x[i], self.y[i]) <= SENSOR_RANGE_M)
        self.slot = self._assign_slots()
        self.eam = self._run_eam()

    def _assign_slots(self) -> np.ndarray:
        """Kinect-like tracking: whoever appears takes the lowest free slot, and keeps it while
        present; a person who comes back is a new track (maybe in another slot)."""
        n, frames = self.present.shape
        slot = np.zeros((n, frames), dtype=np.int64)
        if n == 0 or frames == 0:
            return slot
        changed = np.ones(frames, dtype=bool)
        changed[1:] = np.any(self.present[:, 1:] != self.present[:, :-1], axis=0)
        events = np.flatnonzero(changed).tolist() + [frames]
        current = [0] * n
        for f, f_next in zip(events[:-1], events[1:]):
            for i in range(n):  # departures first: their slots are free for this frame's arrivals
                if not self.present[i, f]:
                    current[i] = 0
            for i in range(n):
                if self.present[i, f] and current[i] == 0:
                    used = set(current)
                    current[i] = min(s for s in range(1, self.max_persons + 1) if s not in used)
            slot[:, f:f_next] = np.array(current)[:, None]
        return slot

    def _run_eam(self) -> np.ndarray:
        """The elicited-attention memory through time: 0 when a track starts, then
        update_eam(EAM(t-1), F(t-1), F(t)) every frame while present."""
        gcs = [self.profile.gcs[a] for a in ACTIVITIES]
        eam = np.zeros(self.present.shape)
        for i in range(self.present.shape[0]):
            present, codes = self.present[i].tolist(), self.code[i].tolist()
            prev_eam, prev_f = 0.0, None
            row = [0.0] * self.n_frames
            for f in range(self.n_frames):
                if not present[f]:
                    prev_f = None
                    continue
                value = gcs[codes[f]]
                prev_eam = 0.0 if prev_f is None else update_eam(prev_eam, prev_f, value, self.profile.eam_decay)
                row[f] = prev_eam
                prev_f = value
            eam[i] = row
        return eam

    def _scene(self, f: int, gaze: str) -> Scene:
        persons = tuple(
            Person(
                slot=int(self.slot[i, f]),
                x=float(self.x[i, f]),
                y=float(self.y[i, f]),
                activity=ACTIVITIES[int(self.code[i, f])],
                theta_deg=float(self.theta[i, f]),
                eam=float(self.eam[i, f]),
            )
            for i in range(self.present.shape[0])
            if self.present[i, f]
        )
        return Scene(persons=persons, object=self.obj, gaze=gaze, t=f / self.rate_hz, max_persons=self.max_persons)

    def scenes(self, frames: Iterable[int]) -> list[Scene]:
        """The scenes of the given frames, each gazing where an ideal follower would: at the
        previous frame's ground-truth target (the environment on frame 0)."""
        out = []
        for f in frames:
            gaze = "environment"
            if f > 0:
                previous = self._scene(f - 1, "environment")
                gaze = previous.targets[ground_truth(previous, self.profile)]
            out.append(self._scene(f, gaze))
        return out

    def all_scenes(self) -> list[Scene]:
        out: list[Scene] = []
        gaze = "environment"
        for f in range(self.n_frames):
            scene = self._scene(f, gaze)
            out.append(scene)
            gaze = scene.targets[ground_truth(scene, self.profile)]
        return out


# ----------------------------------------------------------------------------------- API


def _check_args(scenario: str, seconds: float, seed: int, n_persons: int | None, rate_hz: float,
                max_persons: int | None = None) -> None:
    if scenario not in SCENARIOS and scenario not in CROWD_SCENARIOS:
        raise ValueError(f"scenario: unknown scenario {scenario!r}; valid: {', '.join([*SCENARIOS, *CROWD_SCENARIOS])}")
    for name, value in (("seconds", seconds), ("rate_hz", rate_hz)):
        check_number(name, value, 0.0, lo_open=True, finite=True)
    check_int("seed", seed, 0, numpy=True)
    if max_persons is not None:
        check_max_persons(max_persons)
        if scenario != "crowd":
            raise ValueError(f"max_persons: only the crowd scenario takes a capacity (got {max_persons!r} for {scenario!r})")
        if max_persons < CROWD_MIN_PERSONS:
            raise ValueError(f"max_persons: the crowd scenario needs at least {CROWD_MIN_PERSONS} slots (got {max_persons!r})")
    if n_persons is not None:
        if scenario not in ("multiparty", "crowd"):
            raise ValueError(f"n_persons: only the multiparty and crowd scenarios take a person count (got {n_persons!r} for {scenario!r})")
        lo, hi = (1, MAX_PERSONS) if scenario == "multiparty" else (CROWD_MIN_PERSONS, max_persons or CROWD_MAX_PERSONS)
        check_int("n_persons", n_persons, lo, hi, numpy=True, expected=f"an integer {lo}..{hi} for {scenario}")


def _stream(scenario: str, seconds: float, seed: int, n_persons: int | None, profile: SaliencyProfile, rate_hz: float,
            max_persons: int | None = None) -> _Stream:
    rng = np.random.default_rng(seed)
    if scenario == "crowd":
        capacity = max_persons or CROWD_MAX_PERSONS
        if n_persons is None:  # 7..N persons (the builder's default range is 7..12)
            n_persons = int(rng.integers(CROWD_MIN_PERSONS, capacity + 1))
    else:
        capacity = MAX_PERSONS
    cast = build_cast(scenario, rng, float(seconds), None if n_persons is None else int(n_persons))
    n_frames = int(math.floor(seconds * rate_hz + 1e-9))
    return _Stream(cast, n_frames, rate_hz, profile, capacity)


def simulate(
    scenario: str,
    seconds: float,
    seed: int,
    *,
    n_persons: int | None = None,
    profile: SaliencyProfile = PAPER,
    rate_hz: float = RATE_HZ,
    max_persons: int | None = None,
) -> list[Scene]:
    """A seeded stream of ``seconds * rate_hz`` frames of one scenario (``t`` = frame / rate).

    Every frame carries each present person's elicited-attention memory and, as its gaze, the
    ground-truth target of the frame before (an ideal follower). ``n_persons`` (1..6) is the
    multiparty cast size (default: random 2..6); for ``crowd`` it is 7..N (default random),
    N = ``max_persons`` (default 12), the slots of its scenes; other scenarios take none.
    """
    _check_args(scenario, seconds, seed, n_persons, rate_hz, max_persons)
    return _stream(scenario, seconds, seed, n_persons, profile, rate_hz, max_persons).all_scenes()


def sample_frames(n: int, seed: int, *, profile: SaliencyProfile = PAPER, per_stream: int = 10) -> list[Scene]:
    """``n`` scenes for training or held-out evaluation, drawn from short random streams.

    Each stream is a scenario chosen uniformly (multiparty with 1..6 persons), 4-14 s long;
    ``per_stream`` frames are taken from it at random, with the EAM and gaze they have in the
    stream. The result is shuffled and deterministic for a seed.
    """
    check_int("n", n, 0, numpy=True)
    check_int("per_stream", per_stream, 1, numpy=True)
    check_int("seed", seed, 0, numpy=True)
    rng = np.random.default_rng(seed)
    names = list(SCENARIOS)
    out: list[Scene] = []
    while len(out) < n:
        name = names[int(rng.integers(len(names)))]
        seconds = float(rng.uniform(4.0, 14.0))
        n_persons = int(rng.integers(1, MAX_PERSONS + 1)) if name == "multiparty" else None
        stream = _stream(name, seconds, int(rng.integers(2**63)), n_persons, profile, RATE_HZ)
        k = min(per_stream, n - len(out), stream.n_frames)
        frames = np.sort(rng.choice(stream.n_frames, size=k, replace=False))
        out.extend(stream.scenes(int(f) for f in frames))
    order = rng.permutation(len(out))
    return [out[int(i)] for i in order]


def sample_crowd_frames(n: int, seed: int, *, max_persons: int = CROWD_MAX_PERSONS,
                        profile: SaliencyProfile = PAPER, per_stream: int = 10) -> list[Scene]:
    """``n`` scenes of the ``crowd`` scenario (7..``max_persons`` persons cast, N slots each),
    drawn as :func:`sample_frames` draws: short random streams (4-14 s), ``per_stream`` frames
    each, shuffled, deterministic for a seed. Only frames with more than six persons present
    are kept (the scenes the paper's network cannot take; docs/design.md#crowds-beyond-six).
    """
    for name, value, lo in (("n", n, 0), ("per_stream", per_stream, 1), ("seed", seed, 0)):
        check_int(name, value, lo, numpy=True)
    _check_args("crowd", 1.0, 0, None, RATE_HZ, max_persons)
    rng = np.random.default_rng([seed, 0xC20D])
    out: list[Scene] = []
    while len(out) < n:
        seconds = float(rng.uniform(4.0, 14.0))
        n_persons = int(rng.integers(CROWD_MIN_PERSONS, max_persons + 1))
        stream = _stream("crowd", seconds, int(rng.integers(2**63)), n_persons, profile, RATE_HZ, max_persons)
        frames = [f for f in range(stream.n_frames) if int(stream.present[:, f].sum()) > MAX_PERSONS]
        if not frames:
            continue
        k = min(per_stream, n - len(out), len(frames))
        picked = np.sort(rng.choice(frames, size=k, replace=False))
        out.extend(stream.scenes(int(f) for f in picked))
    order = rng.permutation(len(out))
    return [out[int(i)] for i in order]


#: The scenarios that produce each person count (docs/design.md#training-scenes): the test
#: set's table too (rlbam.world.data.draw.SCENARIOS_FOR), so that training and test frames of a count
#: come from the same situations.
SCENARIOS_FOR_COUNT: dict[int, tuple[str, ...]] = {
    0: ("empty_room",),
    1: ("single_entry", "passive_object", "active_engagement", "departure_reentry", "multiparty"),
    2: ("passive_object", "active_engagement", "departure_reentry", "multiparty"),
    3: ("passive_object", "departure_reentry", "multiparty"),
    4: ("multiparty",),
    5: ("multiparty",),
    6: ("multiparty",),
}


def sample_frames_by_persons(counts: Mapping[int, int], seed: int, *, profile: SaliencyProfile = PAPER,
                             per_stream: int = 10, part: int = 0) -> list[Scene]:
    """``counts[c]`` distinct frames with exactly ``c`` persons present, for each count 0..6.

    Frames of count ``c`` come from short random streams (4-14 s) of the scenarios that produce
    it (:data:`SCENARIOS_FOR_COUNT`; multiparty with ``c`` persons cast), at most ``per_stream``
    per stream, each frame's content (persons and object) distinct from every other's. Empty
    rooms are those with an object: the one room without persons and object is a single scene,
    which a caller adds at the share it chooses. Shuffled; deterministic for a seed and
    ``part`` (another part of the same seed draws other streams).
    """
    check_int("seed", seed, 0, numpy=True)
    check_int("per_stream", per_stream, 1, numpy=True)
    for count, n in counts.items():
        check_int("counts", count, 0, MAX_PERSONS, numpy=True, expected=f"person counts 0..{MAX_PERSONS}")
        check_int(f"counts[{count}]", n, 0, numpy=True)
    rng = np.random.default_rng([seed, 0x57A7, part])
    out: list[Scene] = []
    seen: set[tuple] = set()
    for count in sorted(counts):
        need = int(counts[count])
        scenarios = SCENARIOS_FOR_COUNT[count]
        misses = 0
        while need > 0:
            name = scenarios[int(rng.integers(len(scenarios)))]
            n_persons = count if name == "multiparty" else None
            if count == 0:  # one frame per room: an empty room does not change in time
                stream = _stream(name, 1.0 / RATE_HZ, int(rng.integers(2**63)), None, profile, RATE_HZ)
                frames = [0] if stream.obj is not None else []
            else:
                stream = _stream(name, float(rng.uniform(4.0, 14.0)), int(rng.integers(2**63)), n_persons, profile,
                                 RATE_HZ)
                frames = np.flatnonzero(stream.present.sum(axis=0) == count).tolist()
            picked = []
            if frames:
                k = min(per_stream, len(frames))
                picked = np.sort(rng.choice(frames, size=k, replace=False)).tolist()
            added = 0
            for scene in stream.scenes(int(f) for f in picked):
                if need > 0 and scene.content not in seen:
                    seen.add(scene.content)
                    out.append(scene)
                    need -= 1
                    added += 1
            misses = 0 if added else misses + 1
            if misses > 1000:
                raise RuntimeError(f"sample_frames_by_persons: no new frame of {count} persons in 1000 streams")
    order = rng.permutation(len(out))
    return [out[int(i)] for i in order]
