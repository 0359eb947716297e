"""A new learner is one registry entry (docs/design.md#how-to-add-a-learner): a small learner
defined in this file alone, registered, trains, is scored, saves and loads, and runs a two-seed
study to its report, with no other file of the package naming it."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from rlbam.agents.checkpoint import Checkpointed
from rlbam.agents.policy import greedy_random_ties
from rlbam.agents.registry import LEARNERS, LearnerSpec, learner_spec, load_learner, register, unregister
from rlbam.files.run_store import RunStore
from rlbam.learning.training import TrainConfig, evaluate_run, train
from rlbam.study.grid import StudyConfig
from rlbam.study.report import write_report
from rlbam.study.runner import run_study
from rlbam.world.scene import N_ACTIONS


@dataclass
class ToyConfig:
    """A bandit's settings: the step size of its running means."""

    step: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < self.step <= 1.0:
            raise ValueError(f"step: must be in (0, 1] (got {self.step!r})")


class ToyLearner(Checkpointed):
    """A bandit over the eight gaze targets: Q(a) is a running mean of the rewards after a,
    whatever the scene (so it learns which target pays best on average)."""

    name: ClassVar[str] = "toy"
    config_class: ClassVar[type] = ToyConfig

    def __init__(self, config: ToyConfig | None = None) -> None:
        self.config = config if config is not None else ToyConfig()
        self.q = np.zeros(N_ACTIONS)
        self.rng = np.random.default_rng([self.config.seed, 0x70])

    def select(self, obs: np.ndarray, epsilon: float) -> int:
        if self.rng.random() < epsilon:
            return int(self.rng.integers(N_ACTIONS))
        return self.act(obs)

    def observe(self, obs: np.ndarray, action: int, reward: Any, next_obs: np.ndarray, terminated: bool) -> None:
        self.q[action] += self.config.step * (float(reward) - self.q[action])

    def end_episode(self) -> None:
        pass

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.q.copy()

    def greedy(self, q: np.ndarray) -> int:
        return greedy_random_ties(np.asarray(q), self.rng)

    def act(self, obs: np.ndarray) -> int:
        return self.greedy(self.q)

    def training_totals(self) -> dict[str, Any]:
        return {}

    def state_dict(self, include_replay: bool = False) -> dict[str, Any]:
        return {"agent": self.name, "config": asdict(self.config), "q": self.q.copy(),
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q = np.asarray(state["q"], dtype=np.float64).copy()
        self.rng.bit_generator.state = state["rng"]


TOY = LearnerSpec("toy", ToyLearner, ToyConfig, name="TOY", long_name="Toy bandit", color="#9467bd",
                  cli_options=(), in_study=False)


@pytest.fixture()
def toy() -> Iterator[LearnerSpec]:
    spec = register(TOY)
    try:
        yield spec
    finally:
        unregister("toy")  # the registry as it was: later tests see the built-in learners only
    assert "toy" not in LEARNERS


def test_a_registered_toy_learner_trains_evaluates_and_reloads(toy, tmp_path):
    config = TrainConfig(method="toy", mode="eps", seed=3, episodes=40, agent={"step": 0.5})
    assert learner_spec("toy") is toy and config.agent == ToyConfig(step=0.5, seed=3)
    result = train(config)
    assert result.training.episodes == 40 and result.training.learner == {}
    assert np.any(result.agent.q != 0.0)  # it learned from the rewards the loop gave it
    evaluate_run(result, iterations=1, heldout=0)
    assert 0.0 <= result.evaluation.metrics["success_rate"] <= 1.0
    again = load_learner(result.agent.save(tmp_path / "toy.npz"))
    assert isinstance(again, ToyLearner) and np.array_equal(again.q, result.agent.q)
    same = train(config)  # same config and seed: the same run
    assert np.array_equal(same.agent.q, result.agent.q)


def test_a_toy_learner_runs_a_two_seed_study_to_its_report(toy, tmp_path):
    study = StudyConfig(methods=("toy",), modes=("eps", "hab"), seeds=(0, 1), episodes=30, iterations=1,
                        heldout=0, draws=0, learners={"toy": {"step": 0.3}})
    assert study.to_dict()["toy"] == {"step": 0.3}
    assert StudyConfig.from_dict(study.to_dict()) == study
    results = run_study(study, tmp_path, workers=2)  # spawned workers: the registration travels with the jobs
    assert sorted((r.method, r.mode, r.seed) for r in results) == [
        ("toy", "eps", 0), ("toy", "eps", 1), ("toy", "hab", 0), ("toy", "hab", 1)]
    assert all(r.config["train"]["agent"]["step"] == 0.3 for r in results)
    assert len(RunStore(tmp_path).finished()) == 4
    md, _ = write_report(tmp_path, results, None, study.to_dict())
    text = Path(md).read_text()
    assert "TOY-EPS" in text and "TOY-HAB" in text and "Toy bandit" in text
