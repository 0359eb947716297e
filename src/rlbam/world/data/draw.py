"""Draw the default 51 test states from the simulator's scenarios (docs/design.md#test-sets).

``python -m rlbam.world.data.draw`` regenerates ``test_states.json`` exactly (``--check`` compares
instead of writing). The composition below was fixed from what the paper publishes before any
result was seen: person counts from Table VI's categories plus the 4-6 persons its simulation
spans, scenarios dealt in turn over those that produce each count, at least four states whose
target is the object, and no near-ties.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from rlbam.world.saliency import PAPER, SaliencyProfile, deciding_factor, ranking
from rlbam.world.scene import OBJECT, TARGETS, Scene
from rlbam.world.simulator import SCENARIOS_FOR_COUNT, simulate

#: Seeds the generator of stream seeds. Training pools use the run seed (< RUN_SEED_LIMIT) and
#: generalisation scenes 1,000,003 + the evaluation seed, so no pool is seeded with this.
TEST_SET_SEED = 3_000_017
#: Run seeds stay below this, so that pool seeds never reach the evaluation seeds' range.
RUN_SEED_LIMIT = 1_000_000

#: States per person count: Table VI's 15 / 25 / 35 / 25 % over 45 states, 2 each for 4-6.
PERSON_COUNTS: dict[int, int] = {0: 7, 1: 11, 2: 16, 3: 11, 4: 2, 5: 2, 6: 2}
#: The scenarios that produce each person count, in the paper's protocol order (Sec. VI.C); the
#: simulator's table, which the stratified training pool draws from too.
SCENARIOS_FOR = SCENARIOS_FOR_COUNT
#: The first this many passive_object states must have the object as their target.
OBJECT_TARGETS = 4
STREAM_SECONDS = (6.0, 14.0)
MIN_T_S = 1.0  # frames at least this far into a stream (cues and memory under way)
NEAR_TIE_EA = 1.0  # skip a runner-up within this much EA that is not an exact tie
CLOSE_TIE_M = 0.25  # skip exact ties decided by distances closer than this

DESCRIPTION = (
    "The default 51 test states of rlbam (docs/design.md#test-sets): frames drawn from the simulator's "
    "scenarios by `python -m rlbam.world.data.draw` (seed {seed}), which regenerates this file exactly. Person "
    "counts: 7 nobody, 11 one, 16 two, 11 three (Table VI's categories), 2 each of four, five and six (the "
    "paper's simulation spans 1 to 6); scenarios dealt in turn over those that produce each count; at least "
    "{objects} states whose target is the object; no near-ties. 'expected' is the EA argmax of the paper's "
    "saliency profile with the tie rules; 'decided_by' is rlbam.world.saliency.deciding_factor of the scene."
)


def cells() -> list[tuple[int, str, bool]]:
    """(person count, scenario, must the object be the target) for each of the 51 states."""
    out = []
    objects_left = OBJECT_TARGETS
    for count, n in PERSON_COUNTS.items():
        scenarios = SCENARIOS_FOR[count]
        for k in range(n):
            scenario = scenarios[k % len(scenarios)]
            object_target = scenario == "passive_object" and objects_left > 0
            objects_left -= object_target
            out.append((count, scenario, object_target))
    return out


def near_tie(scene: Scene, profile: SaliencyProfile = PAPER) -> bool:
    """A ground truth that hinges on a hair: see docs/design.md#test-sets."""
    ranked = ranking(scene, profile)
    if len(ranked) < 2:
        return False
    a, b = ranked[0], ranked[1]
    gap = round(a.ea, 9) - round(b.ea, 9)
    if gap > 0:
        return gap < NEAR_TIE_EA
    factor = deciding_factor(scene, profile)
    return factor == "slot" or (factor == "distance" and abs(a.distance - b.distance) < CLOSE_TIE_M)


def _candidates(frames: list[Scene], count: int, object_target: bool, profile: SaliencyProfile) -> Iterator[int]:
    for i, scene in enumerate(frames):
        if scene.t < MIN_T_S or len(scene.persons) != count:
            continue
        if count == 0 and scene.object is None:  # one single scene in every pool: cannot be held out
            continue
        truth = ranking(scene, profile)[0].action
        if object_target and truth != OBJECT:
            continue
        if near_tie(scene, profile):
            continue
        yield i


def draw(seed: int = TEST_SET_SEED, profile: SaliencyProfile = PAPER) -> dict:
    """The test-state document (the format of :func:`rlbam.world.data.parse_test_states`)."""
    from rlbam.world.data import object_state, person_bucket

    rng = np.random.default_rng(seed)
    states = []
    seen: set[tuple] = set()
    for k, (count, scenario, object_target) in enumerate(cells(), start=1):
        while True:
            stream_seed = int(rng.integers(2**63))
            seconds = float(rng.uniform(*STREAM_SECONDS))
            n_persons = count if scenario == "multiparty" else None
            frames = simulate(scenario, seconds, stream_seed, n_persons=n_persons, profile=profile)
            found = [i for i in _candidates(frames, count, object_target, profile) if frames[i].content not in seen]
            if found:
                break
        f = found[int(rng.integers(len(found)))]
        scene = frames[f]
        seen.add(scene.content)
        truth = TARGETS[ranking(scene, profile)[0].action]
        who = "nobody" if count == 0 else f"{count} person{'s' if count > 1 else ''}"
        states.append({
            "id": f"t{k:02d}-{scenario}-{count}p",
            "category": f"{who} / {scenario}",
            "persons": person_bucket(count),
            "object": object_state(scene),
            "decided_by": deciding_factor(scene, profile),
            "expected": truth,
            "note": f"{scenario} stream seed {stream_seed}, {seconds:.2f} s, frame {f} (t = {scene.t:.3f} s)",
            "scene": scene.to_dict(),
        })
    return {"version": 1, "description": DESCRIPTION.format(seed=seed, objects=OBJECT_TARGETS), "states": states}


def render(document: dict) -> str:
    """The file's text: one state per line, so a diff shows which states changed."""
    head = {k: v for k, v in document.items() if k != "states"}
    lines = [json.dumps(s, separators=(", ", ": ")) for s in document["states"]]
    body = json.dumps(head, indent=1)[:-2]  # open the object to append the states
    return body + ',\n "states": [\n  ' + ",\n  ".join(lines) + "\n ]\n}\n"


def write_or_check(prog: str, doc: str, default: Path, make_text: Callable[[], str], what: str,
                   argv: list[str] | None = None) -> int:
    """The command line of a shipped data file's script: write it (default: over the shipped
    file) or, with ``--check``, exit 1 if it differs from what the script draws."""
    parser = argparse.ArgumentParser(prog=prog, description=doc.splitlines()[0])
    parser.add_argument("--out", type=Path, default=default, help=f"where to write (default: {default})")
    parser.add_argument("--check", action="store_true", help="compare with --out instead of writing; exit 1 if it differs")
    args = parser.parse_args(argv)
    text = make_text()
    if args.check:
        same = args.out.is_file() and args.out.read_text(encoding="utf-8") == text
        print(f"{args.out}: {'identical to' if same else 'differs from'} the drawn {what}")
        return 0 if same else 1
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out} ({what})")
    return 0


def main(argv: list[str] | None = None) -> int:
    return write_or_check("python -m rlbam.world.data.draw", __doc__ or "", Path(__file__).with_name("test_states.json"),
                          lambda: render(draw()), "set of 51 states", argv)


if __name__ == "__main__":
    sys.exit(main())
