"""Validation trials whose (perceived) scene is a scene of the policy's training pool (docs/design.md#report-completeness).

The empty room without an object is one single scene, the same in every simulator pool, and
the validation's low-saliency trials draw it again and again: on those trials the policy is
scored on a scene it trained on. They are marked, and the accuracy is given with and without
them. The pool is rebuilt from what the policy file records (its run's seed and training
source; the pool seed is the run seed, the default); a policy without that record (an SB3
export) is checked against the simulator pool of seed 0, and the report says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rlbam.world.saliency import PAPER, SaliencyProfile


def training_pool(meta: Mapping[str, Any] | None, profile: SaliencyProfile = PAPER) -> tuple[set[tuple] | None, str]:
    """The scene contents of the policy's training pool, and how it was found (None: not rebuilt)."""
    from rlbam.envs.gaze import GazeEnv

    meta = meta or {}
    scenes = meta.get("scenes") or {}
    source = scenes.get("source") or "sim"
    run = str(meta.get("run") or "")
    seed_text = run.rsplit("-", 1)[-1] if run else ""
    if source not in ("sim", "mix"):
        return None, f"its training source ({source}) is not a simulator pool: not rebuilt"
    seed, how = (int(seed_text), f"the {source} pool of its run {run}") if seed_text.isdigit() else (
        0, "no run recorded in the policy file: the simulator pool of seed 0, assumed")
    trials = GazeEnv(source, sim_seed=seed, profile=profile).trials
    return {t.scene.content for t in trials}, how


def overlap(results: Sequence[Any], pool: set[tuple] | None, how: str) -> dict[str, Any]:
    """Trials whose perceived scene is in ``pool``: their ids, and accuracy with and without them."""
    out: dict[str, Any] = {"pool": how, "n": len(results), "equal": None, "ids": [], "accuracy": None,
                           "accuracy_without": None, "accuracy_of_equal": None}
    if results:
        out["accuracy"] = sum(r.correct for r in results) / len(results)
    if pool is None or not results:
        return out
    equal = [r for r in results if r.scene is not None and r.scene.content in pool]
    rest = [r for r in results if not (r.scene is not None and r.scene.content in pool)]
    out.update(equal=len(equal), ids=[r.index for r in equal],
               accuracy_without=sum(r.correct for r in rest) / len(rest) if rest else None,
               accuracy_of_equal=sum(r.correct for r in equal) / len(equal) if equal else None)
    return out
