"""The registry of learners: method name -> the class that learns it, its config, how it batches.

The one place that names every learner (docs/design.md#learners). Training, the study, export
and the CLI ask it by method name, so a new learner is one module in ``rlbam.agents`` and one
entry here. :func:`load_learner` loads any checkpoint by the learner its record names
(docs/design.md#checkpoints).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlbam.files import npz_file
from rlbam.agents import checkpoint
from rlbam.agents.base import Learner, LearnerBatch, OneByOne
from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig
from rlbam.agents.mol import MOLAgent, MOLConfig
from rlbam.agents.set_q import SetQAgent, SetQConfig
from rlbam.agents.vql import VQLAgent, VQLConfig


def _dql_batches(a: DQLConfig, b: DQLConfig) -> bool:
    return a.backend == "numpy" and a.same_learner(b)


@dataclass(frozen=True)
class LearnerSpec:
    """One learner as the rest of the system sees it.

    Attributes:
        method: its name in configs, run names and reports (``"dql"``, ...).
        agent: the :class:`~rlbam.agents.base.Learner` class (its ``load`` reads any of its checkpoints).
        config: its config dataclass.
        vector_reward: trains on the six-objective vector reward (``GazeMOEnv``), not the scalar one.
        crowd: trains on N-slot token scenes (``CrowdGazeEnv``), not the six-slot observation.
        in_study: one of the paper's methods, a row of the study grid.
        batches_with: whether two configs of this learner can share one stacked batch
            (``None``: never; the lockstep loop runs such rows :class:`OneByOne`).
        batch: builds the stacked batch of learners that ``batches_with`` groups.
    """

    method: str
    agent: type[Any]  # a Learner class (Protocols do not type classmethods like load)
    config: type
    vector_reward: bool = False
    crowd: bool = False
    in_study: bool = True
    batches_with: Callable[[Any, Any], bool] | None = None
    batch: Callable[[Sequence[Learner]], LearnerBatch] = OneByOne


LEARNERS: dict[str, LearnerSpec] = {
    "dql": LearnerSpec("dql", DQLAgent, DQLConfig, batches_with=_dql_batches,
                       batch=DQLBatch),  # type: ignore[arg-type]  # DQLBatch takes DQLAgents, which batches_with ensures
    "vql": LearnerSpec("vql", VQLAgent, VQLConfig),
    "mol": LearnerSpec("mol", MOLAgent, MOLConfig, vector_reward=True),
    # the crowd extension's set network (docs/design.md#crowds-beyond-six), not in the study
    "set": LearnerSpec("set", SetQAgent, SetQConfig, crowd=True, in_study=False),
}
#: Every learner's method name, in the order reports list them.
METHODS: tuple[str, ...] = tuple(LEARNERS)
#: The paper's methods: the study grid's rows.
STUDY_METHODS: tuple[str, ...] = tuple(m for m, s in LEARNERS.items() if s.in_study)


def learner_spec(method: str) -> LearnerSpec:
    """The registry entry of ``method`` (ValueError naming the method and the choices)."""
    try:
        return LEARNERS[method]
    except (KeyError, TypeError):
        raise ValueError(f"method: must be one of {', '.join(METHODS)} (got {method!r})") from None


def checkpoint_learner(path: str | Path) -> LearnerSpec:
    """The registry entry of the learner that wrote the checkpoint ``path`` (docs/design.md#checkpoints)."""
    name = checkpoint.learner_of(path)
    if name not in LEARNERS:
        raise npz_file.NpzFileError(path, "meta.learner", f"unknown learner {name!r}; expected one of {', '.join(METHODS)}")
    return LEARNERS[name]


def load_learner(path: str | Path) -> Learner:
    """The learner saved in the checkpoint ``path``, whichever it is; it continues exactly as the
    saved one would (any layout :mod:`rlbam.agents.checkpoint` reads)."""
    return checkpoint_learner(path).agent.load(path)


__all__ = ["LEARNERS", "METHODS", "STUDY_METHODS", "LearnerSpec", "checkpoint_learner", "learner_spec", "load_learner"]
