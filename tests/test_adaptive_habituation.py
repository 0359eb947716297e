"""Adaptive habituation (AHAB): tau follows the learner's own successful episodes, walked step by step."""

from __future__ import annotations

import json
import random

import pytest

from rlbam.learning.exploration import (
    ADAPTIVE_FIELDS,
    AdaptiveHabituation,
    Exploration,
    ExplorationConfig,
    Habituation,
    adaptive_threshold,
    make_exploration,
)


def run_episode(expl: Exploration, steps: int, goal: bool) -> None:
    """Script one episode of ``steps`` env steps; the last one reaches the goal if ``goal``."""
    expl.begin_episode()
    for s in range(1, steps + 1):
        expl.after_step(s, goal_reached=goal and s == steps)
    expl.end_episode(goal_reached=goal)


def ahab(**kw) -> AdaptiveHabituation:
    expl = make_exploration(ExplorationConfig(mode="ahab", **kw))
    assert isinstance(expl, AdaptiveHabituation)
    return expl


def test_starts_at_the_papers_tau_until_the_window_is_full():
    expl = ahab(window=5)
    for _ in range(4):
        run_episode(expl, 10, goal=True)
    assert expl.thresholds == [10, 10, 10, 10] and expl.tau == 10
    run_episode(expl, 10, goal=True)  # the fifth success fills the window
    assert expl.tau == 15  # ceil(1.5 x 10)
    assert expl.resets_per_episode == [0] * 5


def test_tau_grows_for_long_successful_episodes_up_to_tau_max():
    expl = ahab(window=5)
    for _ in range(10):  # every success lands right at the threshold in force
        run_episode(expl, expl.tau, goal=True)
    # the window is full after 5; then, after each episode, the top of the window (the 95th
    # percentile of 5 lengths) x 1.5: 15 -> ceil(22.5) = 23 -> ceil(34.5) = 35 -> min(40, 52.5)
    assert expl.thresholds == [10] * 5 + [15, 23, 35, 40, 40]
    assert expl.tau == 40
    assert expl.reset_episodes == 0  # a learner whose episodes are legitimately long is not reset


def test_tau_stays_at_tau_min_for_short_episodes():
    expl = ahab(window=20)
    rng = random.Random(0)
    for _ in range(200):
        run_episode(expl, rng.choice([1, 2, 2, 3, 4]), goal=True)  # DQL-like: 2-3 steps
    assert set(expl.thresholds) == {10}


def test_tau_falls_back_when_episodes_shorten():
    expl = ahab(window=5)
    for _ in range(7):
        run_episode(expl, expl.tau, goal=True)
    assert list(expl.lengths) == [10, 10, 10, 15, 23] and expl.tau == 35
    for _ in range(4):
        run_episode(expl, 3, goal=True)
    assert expl.tau == 35  # the 95th percentile of [23, 3, 3, 3, 3] ("higher") is 23 -> 35
    run_episode(expl, 3, goal=True)
    assert expl.tau == 10  # all five lengths 3: 1.5 x 3 = 4.5, clamped up to tau_min


def test_only_reset_free_successes_enter_the_window():
    expl = ahab(window=2)
    run_episode(expl, 30, goal=True)  # success after a dishabituation: a random walk, not the task
    run_episode(expl, 50, goal=False)  # truncation
    run_episode(expl, 8, goal=False)  # failure without reset
    assert list(expl.lengths) == [] and expl.tau == 10
    assert expl.resets_per_episode == [1, 1, 0]
    run_episode(expl, 9, goal=True)
    run_episode(expl, 7, goal=True)
    assert list(expl.lengths) == [9, 7] and expl.tau == 14  # ceil(1.5 x 9)


def test_dishabituation_and_spontaneous_recovery_at_the_adapted_tau():
    expl = ahab(window=3, start=0.5)
    for _ in range(3):
        run_episode(expl, 10, goal=True)
    assert expl.tau == 15
    eps = expl.epsilon
    run_episode(expl, 15, goal=False)  # steps == tau: no reset (and a failure: tau unchanged)
    assert expl.resets_per_episode[-1] == 0 and expl.tau == 15
    assert expl.epsilon == pytest.approx(eps * 0.995)
    eps = expl.epsilon
    expl.begin_episode()
    for s in range(1, 16):
        expl.after_step(s, goal_reached=False)
    assert expl.epsilon == eps  # still habituated at step 15
    expl.after_step(16, goal_reached=False)
    assert expl.epsilon == 1.0 and expl.eps_prev == eps  # dishabituation past the adapted tau
    expl.after_step(17, goal_reached=True)
    expl.end_episode(goal_reached=True)
    assert expl.epsilon == eps  # spontaneous recovery, as in HAB
    assert expl.resets_per_episode[-1] == 1


def test_matches_hab_while_tau_has_not_moved():
    script = [(3, True), (12, True), (50, False), (2, True), (11, False)] * 4
    a, h = ahab(window=100), make_exploration(ExplorationConfig(mode="hab"))
    for steps, goal in script:
        run_episode(a, steps, goal)
        run_episode(h, steps, goal)
    assert a.epsilons == h.epsilons and a.resets_per_episode == h.resets_per_episode


def test_bounded_and_deterministic_on_random_scripts():
    def walk(seed: int) -> AdaptiveHabituation:
        rng = random.Random(seed)
        expl = ahab(window=10, tau_min=8, tau=12, tau_max=25, percentile=90.0, multiplier=2.0)
        for _ in range(400):
            run_episode(expl, rng.randint(1, 50), goal=rng.random() < 0.7)
        return expl

    for seed in range(5):
        a, b = walk(seed), walk(seed)
        assert a.thresholds == b.thresholds and a.epsilons == b.epsilons
        assert a.thresholds[0] == 12
        assert all(8 <= t <= 25 for t in a.thresholds)
        assert len(set(a.thresholds)) > 1


def test_rule_directly():
    config = ExplorationConfig(mode="ahab")
    assert adaptive_threshold([], config) == 10
    assert adaptive_threshold([20] * 100, config) == 30
    assert adaptive_threshold(list(range(1, 101)), config) == 40  # ceil(1.5 x 95) capped at 40
    assert adaptive_threshold(list(range(1, 21)), config) == 30  # rank 0.95 x 19 = 18.05, "higher": 20
    assert adaptive_threshold([8] * 96 + [30] * 4, config) == 12  # the top 4 % do not move the 95th: 8
    assert adaptive_threshold([8] * 95 + [30] * 5, config) == 40  # rank 94.05, "higher": 30 -> 45, capped
    assert adaptive_threshold([1] * 100, config) == 10


def test_state_dict_round_trip_mid_episode():
    a = ahab(window=4)
    for steps, goal in [(9, True), (10, True), (8, True), (10, True), (14, True), (40, False)]:
        run_episode(a, steps, goal)
    a.begin_episode()
    for s in range(1, 6):
        a.after_step(s, False)
    state = json.loads(json.dumps(a.state_dict()))
    b = Exploration.from_state_dict(state)
    assert isinstance(b, AdaptiveHabituation) and b.tau == a.tau == 21  # ceil(1.5 x 14)
    assert b.state_dict() == a.state_dict()
    for expl in (a, b):
        expl.after_step(6, True)
        expl.end_episode(True)
        for steps in (13, 14, 15, 16, 2):
            run_episode(expl, steps, goal=True)
    assert a.state_dict() == b.state_dict()


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"tau_min": -1}, "tau_min"),
        ({"tau_max": 5}, "tau_max"),  # below tau_min 10
        ({"window": 0}, "window"),
        ({"window": 2.5}, "window"),
        ({"percentile": 0.0}, "percentile"),
        ({"percentile": 101.0}, "percentile"),
        ({"multiplier": 0.5}, "multiplier"),
        ({"multiplier": float("inf")}, "multiplier"),
        ({"mode": "ahab", "tau": 45}, "tau"),  # outside [tau_min, tau_max]
    ],
)
def test_config_validation_names_the_field_and_value(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}:") as info:
        ExplorationConfig(**kwargs)
    assert repr(kwargs[field]) in str(info.value)


def test_other_modes_keep_their_config_without_the_adaptive_settings():
    for mode in ("eps", "hab"):
        data = ExplorationConfig(mode=mode).to_dict()
        assert not set(ADAPTIVE_FIELDS) & set(data)
        assert ExplorationConfig(**data) == ExplorationConfig(mode=mode)
    assert set(ADAPTIVE_FIELDS) <= set(ExplorationConfig(mode="ahab", window=7).to_dict())
    with pytest.raises(ValueError, match="mode"):
        Habituation(ExplorationConfig(mode="ahab"))
    with pytest.raises(ValueError, match="mode"):
        AdaptiveHabituation(ExplorationConfig(mode="hab"))


def test_training_records_the_threshold_per_episode():
    from rlbam.learning.training import TrainConfig, train

    config = TrainConfig(method="vql", mode="ahab", seed=1, episodes=300,
                         exploration={"window": 20, "decay": 0.98})
    a, b = train(config), train(TrainConfig.from_dict(config.to_dict()))
    assert a.training.thresholds == b.training.thresholds and a.training.steps == b.training.steps
    assert a.training.thresholds[0] == 10 and all(10 <= t <= 40 for t in a.training.thresholds)
    assert a.training.final_tau == a.exploration.tau
    assert config.to_dict()["exploration"]["window"] == 20
