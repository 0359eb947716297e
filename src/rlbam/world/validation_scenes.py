"""The validation set: states a policy is *chosen* on, apart from every set it is *scored* on.

The recommended policy (docs/design.md#validation-set) is picked among candidate trainings by
its first-gaze accuracy on these states, never on the test set, the stress set or the K further
draws, which stay for scoring the chosen policy once. Two parts, both drawn afresh from seeds no
other set or pool uses (:func:`check_validation_seeds`):

* ``draws``: :data:`DRAWS` draws of 51 made exactly as the K further draws are
  (:func:`rlbam.world.data.draws.draw_one`: the test set's person counts, scenarios and object
  targets, no near-ties, 3 states each of priority, memory, orientation and distance), from the
  seeds ``VALIDATION_SEED + k``;
* ``hard``: :data:`HARD_PER_RULE` scenes per hard rule (priority, memory, orientation, distance,
  object) from :func:`rlbam.world.hard_scenes.hard_scenes`, seeded with :data:`HARD_SEED`, with
  person counts at the stress set's shares (:func:`stress_person_shares`): what the hand-built
  stress set tests, generated instead of built.

No state of either part is a state of the test set, the stress set or the K draws: each is
checked with :class:`rlbam.world.training_scenes.HeldOutIndex` (content or observation within
1e-6) and dropped if it matches; the draws also skip contents already drawn.
"""

from __future__ import annotations

import functools
from collections import Counter
from dataclasses import dataclass

from rlbam.world.data import load_test_states, parse_test_states
from rlbam.world.data.draws import DRAW_SEEDS, check_draw_seeds, draw_one, load_draws
from rlbam.world.hard_scenes import HARD_RULES, hard_scenes
from rlbam.world.saliency import PAPER, ranking
from rlbam.world.scene import MAX_PERSONS, TARGETS, Scene
from rlbam.world.training_distribution import factor_label, factor_of_state

#: Draws of 51 in the ``draws`` part (204 states).
DRAWS = 4
#: Seed of validation draw k: VALIDATION_SEED + k (above the K draws' 6,000,011..).
VALIDATION_SEED = 7_000_003
#: Scenes per hard rule in the ``hard`` part (300 states).
HARD_PER_RULE = 60
#: Seed of the ``hard`` part (training pools seed their hard scenes with the run's pool seed,
#: below 1,000,000).
HARD_SEED = 7_100_003
PARTS: tuple[str, ...] = ("draws", "hard")


@dataclass(frozen=True)
class ValidationState:
    """One validation state: its scene, the target it must elicit and its deciding factor
    (:data:`rlbam.world.training_distribution.FACTORS`)."""

    id: str
    part: str
    factor: str
    persons: int
    expected: str
    scene: Scene


def validation_seeds() -> tuple[int, ...]:
    """Every seed the validation set draws from (the draws', then the hard part's)."""
    return (*(VALIDATION_SEED + k for k in range(DRAWS)), HARD_SEED)


def check_validation_seeds(seeds: tuple[int, ...] | None = None) -> None:
    """Raise when a validation seed could seed a training pool, a held-out pool, the test set,
    the crowd's held-out scenes or one of the K further draws."""
    seeds = validation_seeds() if seeds is None else seeds
    check_draw_seeds(seeds)
    clash = sorted(set(seeds) & set(DRAW_SEEDS))
    if clash:
        raise ValueError(f"validation seed {clash[0]}: is a seed of the K further draws ({DRAW_SEEDS[0]:,}..)")


def stress_person_shares() -> dict[int, float]:
    """The stress set's person counts (1..6) as shares: the ``hard`` part's composition."""
    counts = Counter(len(s.scene.persons) for s in load_test_states(name="stress") if s.scene.persons)
    total = sum(counts.values())
    return {c: counts.get(c, 0) / total for c in range(1, MAX_PERSONS + 1)}


def set_composition(name: str) -> dict[str, float]:
    """The share of each deciding factor among a shipped set's states (``test`` or ``stress``):
    the weights that make a validation score test-like or stress-like (labels, not results)."""
    counts = Counter(factor_of_state(s.decided_by, s.expected) for s in load_test_states(name=name))
    total = sum(counts.values())
    return {f: n / total for f, n in counts.items()}


def _draws_part(draws: int) -> list[ValidationState]:
    seen = {s.scene.content for name in ("test", "stress") for s in load_test_states(name=name)}
    seen |= {s.scene.content for draw in load_draws() for s in draw}
    out = []
    for k in range(draws):
        doc = {"version": 1, "description": "validation draw", "states": draw_one(k, VALIDATION_SEED + k, seen)}
        for s in parse_test_states(doc):
            out.append(ValidationState(f"v{s.id}", "draws", factor_of_state(s.decided_by, s.expected),
                                       len(s.scene.persons), s.expected, s.scene))
    return out


def _hard_part(per_rule: int) -> list[ValidationState]:
    pairs = hard_scenes(dict.fromkeys(HARD_RULES, per_rule), HARD_SEED, stress_person_shares())
    out = []
    for j, (rule, scene) in enumerate(pairs, start=1):
        goal = ranking(scene, PAPER)[0].action
        out.append(ValidationState(f"vh{j:03d}-{rule}-{len(scene.persons)}p", "hard", factor_label(scene, goal),
                                   len(scene.persons), TARGETS[goal], scene))
    return out


@functools.lru_cache(maxsize=2)
def validation_states(draws: int = DRAWS, hard_per_rule: int = HARD_PER_RULE) -> tuple[ValidationState, ...]:
    """The validation set (paper profile), built once per process: the ``draws`` part (its first
    ``draws`` draws), then the ``hard`` part (``hard_per_rule`` scenes per rule), with every state
    that matches a test, stress or K-draw state dropped. Smaller sets (for tests) come from the
    same seeds; the default takes about 20 s of CPU."""
    from rlbam.world.training_scenes import held_out_index

    if not 1 <= draws <= DRAWS or not 1 <= hard_per_rule <= HARD_PER_RULE:
        raise ValueError(f"validation_states: draws must be 1..{DRAWS} and hard_per_rule 1..{HARD_PER_RULE} "
                         f"(got {draws!r}, {hard_per_rule!r})")
    check_validation_seeds()
    states = _draws_part(draws) + _hard_part(hard_per_rule)
    bad = held_out_index(PAPER).matches([s.scene for s in states])
    return tuple(s for s, b in zip(states, bad) if not b)


__all__ = [
    "DRAWS",
    "HARD_PER_RULE",
    "HARD_SEED",
    "PARTS",
    "VALIDATION_SEED",
    "ValidationState",
    "check_validation_seeds",
    "set_composition",
    "stress_person_shares",
    "validation_seeds",
    "validation_states",
]
