"""The registry of learners: method name -> everything the rest of the code asks about a learner.

The one place that names every learner (docs/design.md#learners): its class and config, its
display name and colour, its study TOML section, the env it trains on, the ``rlbam train``
options that build its config, and whether its runs batch. Training, the study (grid, runner,
statistics, figures, report), export and the CLI ask it by method name, so a new learner is one
module and one :func:`register` call (docs/design.md#how-to-add-a-learner). :func:`load_learner`
loads any checkpoint by the learner its record names (docs/design.md#checkpoints).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlbam.files import npz_file
from rlbam.agents import checkpoint
from rlbam.agents.base import Learner, OneByOne
from rlbam.agents.dql import DQLAgent, DQLBatch, DQLConfig
from rlbam.agents.mol import MOLAgent, MOLConfig
from rlbam.agents.set_q import SetQAgent, SetQConfig
from rlbam.agents.vql import VQLAgent, VQLConfig


def _dql_batches(a: DQLConfig, b: DQLConfig) -> bool:
    return a.backend == "numpy" and a.same_learner(b)


# the envs a learner trains on: (scenes, its agent config, GazeEnv keyword arguments) -> env.
# Imported when called: the registry is read by code that builds no env.
def gaze_env(scenes: Any, agent_config: Any, **settings: Any) -> Any:
    """The paper's env: the six-slot observation, the scalar reward (``GazeEnv``)."""
    from rlbam.envs.gaze import GazeEnv

    return GazeEnv(scenes, **settings)


def vector_reward_env(scenes: Any, agent_config: Any, **settings: Any) -> Any:
    """The six-objective vector reward beside the scalar one (``GazeMOEnv``, MOL's)."""
    from rlbam.envs.gaze import GazeMOEnv

    return GazeMOEnv(scenes, **settings)


def crowd_env(scenes: Any, agent_config: Any, **settings: Any) -> Any:
    """Token observations of N-slot scenes, N from the agent's config (``CrowdGazeEnv``)."""
    from rlbam.envs.crowd import CrowdGazeEnv

    return CrowdGazeEnv(scenes, max_persons=agent_config.max_persons, **settings)


@dataclass(frozen=True)
class LearnerSpec:
    """One learner as the rest of the system sees it.

    Attributes:
        method: its name in configs, run names and reports (``"dql"``, ...).
        agent: the :class:`~rlbam.agents.base.Learner` class (its ``load`` reads any of its checkpoints).
        config: its config dataclass.
        name: its short display name in tables and labels (``"DQL"``; default the method upper-cased).
        long_name: its name in figure axes and the report's setup (default ``name``).
        color: its colour in every figure (EPS the colour, HAB a lighter shade).
        section: its table in a study TOML file and in ``study.json`` (default the method).
        env: builds the env it trains on, (scenes, agent config, GazeEnv keyword arguments) -> env.
        cli_options: the ``rlbam train`` options that build its config (their names are the
            config's fields, e.g. ``("backend",)``); any other learner refuses them.
        vector_reward: trains on the six-objective vector reward (its ``observe`` takes the
            vector; the run's curves still record the scalar reward).
        crowd: trains and is scored on N-slot token scenes (the crowd evaluation), so it takes
            no scene file and no own profile.
        in_study: one of the paper's methods: a default row of the study grid, listed in every
            table even without runs.
        grid_row: may be a row of a study grid (``methods = [...]``) beside the paper's.
        batches_with: whether two configs of this learner can share one stacked batch
            (``None``: never; the lockstep loop runs such rows :class:`OneByOne`).
        batch: builds the stacked batch of learners that ``batches_with`` groups.
    """

    method: str
    agent: type[Any]  # a Learner class (Protocols do not type classmethods like load)
    config: type
    name: str = ""
    long_name: str = ""
    color: str = "#7f7f7f"
    section: str = ""
    env: Callable[..., Any] = gaze_env
    cli_options: tuple[str, ...] = ()
    vector_reward: bool = False
    crowd: bool = False
    in_study: bool = True
    grid_row: bool = True
    batches_with: Callable[[Any, Any], bool] | None = None
    batch: Callable[[Sequence[Any]], Any] = OneByOne  # -> a LearnerBatch

    def __post_init__(self) -> None:
        # the defaults that follow from the method (a frozen dataclass sets them this way)
        object.__setattr__(self, "name", self.name or self.method.upper())
        object.__setattr__(self, "long_name", self.long_name or self.name)
        object.__setattr__(self, "section", self.section or self.method)

    @property
    def batches(self) -> bool:
        """Whether two runs of this learner may ever share one stacked batch."""
        return self.batches_with is not None


LEARNERS: dict[str, LearnerSpec] = {
    "dql": LearnerSpec("dql", DQLAgent, DQLConfig, name="DQL", long_name="Deep Q-Learning", color="#1f77b4",
                       cli_options=("backend",), batches_with=_dql_batches, batch=DQLBatch),  # type: ignore[arg-type]  # DQLBatch takes DQLAgents, which batches_with ensures
    "vql": LearnerSpec("vql", VQLAgent, VQLConfig, name="VQL", long_name="Vanilla Q-Learning", color="#ff7f0e"),
    "mol": LearnerSpec("mol", MOLAgent, MOLConfig, name="MOL", long_name="Multi-Objective QL", color="#2ca02c",
                       env=vector_reward_env, vector_reward=True),
    # the crowd extension's set network (docs/design.md#crowds-beyond-six), not in the study
    "set": LearnerSpec("set", SetQAgent, SetQConfig, name="SET", long_name="Set Q-network", env=crowd_env,
                       cli_options=("max_persons",), crowd=True, in_study=False, grid_row=False),
}
#: The built-in learners' method names, in the order reports list them (:func:`methods`: with
#: any registered since).
METHODS: tuple[str, ...] = tuple(LEARNERS)
#: The paper's methods: the study grid's default rows, listed in every table.
STUDY_METHODS: tuple[str, ...] = tuple(m for m, s in LEARNERS.items() if s.in_study)


def register(spec: LearnerSpec) -> LearnerSpec:
    """Add a learner (a new method name) to the registry; returns ``spec``. Training, the study,
    its statistics, figures and report and ``rlbam train`` know it from then on, in this process
    (a study's worker processes import the module that registers it: see docs/design.md)."""
    if not isinstance(spec, LearnerSpec):
        raise TypeError(f"spec: expected a LearnerSpec (got {type(spec).__name__})")
    if spec.method in LEARNERS:
        raise ValueError(f"method: {spec.method!r} is registered already")
    LEARNERS[spec.method] = spec
    return spec


def unregister(method: str) -> None:
    """Remove a learner :func:`register` added (the built-in ones stay)."""
    if method in METHODS:
        raise ValueError(f"method: {method!r} is a built-in learner; it cannot be removed")
    LEARNERS.pop(method, None)


def methods() -> tuple[str, ...]:
    """Every registered learner's method name, the built-in ones first."""
    return tuple(LEARNERS)


def extra_learners() -> tuple[LearnerSpec, ...]:
    """The learners :func:`register` added (what a worker process must register too)."""
    return tuple(s for m, s in LEARNERS.items() if m not in METHODS)


def grid_methods() -> tuple[str, ...]:
    """The methods a study grid may hold: the paper's and every registered learner that may be a row."""
    return tuple(m for m, s in LEARNERS.items() if s.in_study or s.grid_row)


class SpecField(Mapping[str, Any]):
    """A live view {method: one field of its spec} (e.g. the display names), so that a table
    lookup such as ``METHOD_NAMES.get(m, m.upper())`` sees learners registered later too."""

    def __init__(self, field: str) -> None:
        self.field = field

    def __getitem__(self, method: str) -> Any:
        return getattr(LEARNERS[method], self.field)

    def __iter__(self) -> Iterator[str]:
        return iter(list(LEARNERS))

    def __len__(self) -> int:
        return len(LEARNERS)


def learner_spec(method: str) -> LearnerSpec:
    """The registry entry of ``method`` (ValueError naming the method and the choices)."""
    try:
        return LEARNERS[method]
    except (KeyError, TypeError):
        raise ValueError(f"method: must be one of {', '.join(LEARNERS)} (got {method!r})") from None


def checkpoint_learner(path: str | Path) -> LearnerSpec:
    """The registry entry of the learner that wrote the checkpoint ``path`` (docs/design.md#checkpoints)."""
    name = checkpoint.learner_of(path)
    if name not in LEARNERS:
        raise npz_file.NpzFileError(path, "meta.learner", f"unknown learner {name!r}; expected one of {', '.join(LEARNERS)}")
    return LEARNERS[name]


def load_learner(path: str | Path) -> Learner:
    """The learner saved in the checkpoint ``path``, whichever it is; it continues exactly as the
    saved one would (any layout :mod:`rlbam.agents.checkpoint` reads)."""
    return checkpoint_learner(path).agent.load(path)


__all__ = ["LEARNERS", "METHODS", "STUDY_METHODS", "LearnerSpec", "SpecField", "checkpoint_learner", "crowd_env",
           "extra_learners", "gaze_env", "grid_methods", "learner_spec", "load_learner", "methods", "register", "unregister",
           "vector_reward_env"]
