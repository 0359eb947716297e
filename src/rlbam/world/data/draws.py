"""K further independent draws of 51 states, stratified by deciding factor (docs/design.md#further-draws).

The shipped 51 test states are one draw; it holds no state where memory or cue priority
decides. Beside it every run is scored on :data:`K` further draws of 51, each drawn as the test
set is (:mod:`rlbam.world.data.draw`: the same person counts, scenarios and object targets, no
near-ties), from its own seed (:data:`DRAW_SEEDS`, apart from every pool's seed: checked by
:func:`check_draw_seeds`), and with :data:`FACTOR_STATES` states of each hard deciding factor
among its multi-person states, so that every factor has states in every draw.

``python -m rlbam.world.data.draws`` regenerates ``draws_states.json`` exactly (``--check`` compares).
"""

from __future__ import annotations

import functools
import json
import sys
from importlib import resources
from pathlib import Path

import numpy as np

from rlbam.world.data import TestState, object_state, parse_test_states, person_bucket
from rlbam.world.data.draw import MIN_T_S, OBJECT_TARGETS, RUN_SEED_LIMIT, STREAM_SECONDS, TEST_SET_SEED, cells, near_tie, render, write_or_check
from rlbam.world.saliency import PAPER, SaliencyProfile, deciding_factor, ranking
from rlbam.world.scene import OBJECT, TARGETS, Scene
from rlbam.world.simulator import simulate

#: Further draws scored beside the test set (issue 19's default).
K = 10
#: Seed of draw k (0-based): above every training pool (< RUN_SEED_LIMIT), every held-out pool
#: (1,000,003 + a seed below RUN_SEED_LIMIT), the test set's draw (3,000,017) and the crowd's
#: held-out scenes (4,000,037 + a seed below RUN_SEED_LIMIT).
DRAWS_SEED = 6_000_011
#: The seeds of the held-out pools and of the crowd's held-out scenes start here
#: (rlbam.envs.gaze.HELDOUT_SIM_SEED, rlbam.envs.crowd.CROWD_HELDOUT_SEED; tested equal: the
#: data package sits below the envs, so it does not import them).
HELDOUT_SEED = 1_000_003
CROWD_HELDOUT_SEED = 4_000_037
DRAW_SEEDS: tuple[int, ...] = tuple(DRAWS_SEED + k for k in range(K))
#: States per draw whose target each hard factor decides (the rest as the test set draws them).
FACTOR_STATES: dict[str, int] = {"priority": 3, "eam": 3, "orientation": 3, "distance": 3}
#: Streams to search in a cell's own scenario before falling back to multiparty.
OWN_SCENARIO_TRIES = 12
FILE = "draws_states.json"

DESCRIPTION = (
    "K = {k} further draws of 51 states (docs/design.md#further-draws), drawn as the default test set is "
    "(rlbam.world.data.draw: person counts 7/11/16/11/2/2/2, scenarios dealt in turn, at least {objects} object targets, "
    "no near-ties) from seeds {first}..{last}, with {quota} states of each hard deciding factor (priority, memory, "
    "orientation, distance) among the multi-person states of every draw. Regenerate with `python -m rlbam.world.data.draws`."
)


def check_draw_seeds(seeds: tuple[int, ...] = DRAW_SEEDS) -> None:
    """Raise when a draw's seed could be the seed of a training pool, a held-out pool, the test
    set's draw or the crowd's held-out scenes."""
    taken = [(0, RUN_SEED_LIMIT, "training pools"), (HELDOUT_SEED, HELDOUT_SEED + RUN_SEED_LIMIT, "held-out pools"),
             (TEST_SET_SEED, TEST_SET_SEED + 1, "the test set"),
             (CROWD_HELDOUT_SEED, CROWD_HELDOUT_SEED + RUN_SEED_LIMIT, "crowd held-out")]
    for seed in seeds:
        for lo, hi, what in taken:
            if lo <= seed < hi:
                raise ValueError(f"draw seed {seed}: in the seed range of {what} ({lo:,}..{hi - 1:,})")


def factor_cells() -> list[tuple[int, str, bool, str | None]]:
    """The 51 cells of :func:`rlbam.world.data.draw.cells`, each with the factor that must decide it
    (None: any): the multi-person cells not bound to an object target, spread evenly over them."""
    base = cells()
    multi = [i for i, (count, _, obj) in enumerate(base) if count >= 2 and not obj]
    # interleave the factors and spread them over the cells of every person count
    order = [f for i in range(max(FACTOR_STATES.values())) for f in FACTOR_STATES if FACTOR_STATES[f] > i]
    chosen = {multi[int(round(j * (len(multi) - 1) / max(1, len(order) - 1)))]: f for j, f in enumerate(order)}
    return [(count, scenario, obj, chosen.get(i)) for i, (count, scenario, obj) in enumerate(base)]


def _candidates(frames: list[Scene], count: int, object_target: bool, factor: str | None,
                profile: SaliencyProfile) -> list[int]:
    out = []
    for i, scene in enumerate(frames):
        if scene.t < MIN_T_S or len(scene.persons) != count or (count == 0 and scene.object is None):
            continue
        if object_target and ranking(scene, profile)[0].action != OBJECT:
            continue
        if near_tie(scene, profile):
            continue
        if factor is not None and deciding_factor(scene, profile) != factor:
            continue
        out.append(i)
    return out


def draw_one(k: int, seed: int, seen: set[tuple], profile: SaliencyProfile = PAPER) -> list[dict]:
    """Draw ``k`` (its states' ids start ``k01-``, ...) from ``seed``; ``seen`` holds the contents
    drawn so far (and those of the test and stress sets), so no state is drawn twice."""
    rng = np.random.default_rng(seed)
    states = []
    for j, (count, scenario, object_target, factor) in enumerate(factor_cells(), start=1):
        tries = 0
        while True:
            name = scenario if factor is None or tries < OWN_SCENARIO_TRIES else "multiparty"
            tries += 1
            stream_seed = int(rng.integers(2**63))
            seconds = float(rng.uniform(*STREAM_SECONDS))
            frames = simulate(name, seconds, stream_seed, n_persons=count if name == "multiparty" else None, profile=profile)
            found = [i for i in _candidates(frames, count, object_target, factor, profile) if frames[i].content not in seen]
            if found:
                break
        f = found[int(rng.integers(len(found)))]
        scene = frames[f]
        seen.add(scene.content)
        who = "nobody" if count == 0 else f"{count} person{'s' if count > 1 else ''}"
        states.append({
            "id": f"k{k + 1:02d}-t{j:02d}-{name}-{count}p",
            "category": f"{who} / {name}" + (f" / {factor} decides" if factor else ""),
            "persons": person_bucket(count),
            "object": object_state(scene),
            "decided_by": deciding_factor(scene, profile),
            "expected": TARGETS[ranking(scene, profile)[0].action],
            "note": f"draw {k + 1} (seed {seed}): {name} stream seed {stream_seed}, {seconds:.2f} s, frame {f} "
                    f"(t = {scene.t:.3f} s)",
            "scene": scene.to_dict(),
        })
    return states


def draw_all(k: int = K, profile: SaliencyProfile = PAPER) -> dict:
    """The document of ``k`` draws (the test-state format, ids prefixed by the draw)."""
    from rlbam.world.data import load_test_states

    seeds = tuple(DRAWS_SEED + i for i in range(k))
    check_draw_seeds(seeds)
    seen = {s.scene.content for name in ("test", "stress") for s in load_test_states(name=name)}
    states: list[dict] = []
    for i, seed in enumerate(seeds):
        states.extend(draw_one(i, seed, seen, profile))
    text = DESCRIPTION.format(k=k, objects=OBJECT_TARGETS, first=seeds[0], last=seeds[-1],
                              quota=", ".join(str(n) for n in FACTOR_STATES.values()))
    return {"version": 1, "description": text, "states": states}


@functools.lru_cache(maxsize=1)
def load_draws() -> tuple[tuple[TestState, ...], ...]:
    """The shipped draws, one tuple of 51 states per draw (read once)."""
    text = resources.files("rlbam.world.data").joinpath(FILE).read_text(encoding="utf-8")
    states = parse_test_states(json.loads(text))
    groups: dict[str, list[TestState]] = {}
    for s in states:
        groups.setdefault(s.id.split("-", 1)[0], []).append(s)
    return tuple(tuple(g) for g in groups.values())


def main(argv: list[str] | None = None) -> int:
    return write_or_check("python -m rlbam.world.data.draws", __doc__ or "", Path(__file__).with_name(FILE),
                          lambda: render(draw_all()), f"{K} draws of 51 states", argv)


__all__ = ["DRAW_SEEDS", "FACTOR_STATES", "K", "check_draw_seeds", "draw_all", "draw_one", "factor_cells", "load_draws"]


if __name__ == "__main__":
    sys.exit(main())
