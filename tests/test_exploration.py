"""Exploration schedules: EPS decay and Algorithm 1 (habituation), walked line by line."""

from __future__ import annotations

import json
import math

import pytest

from rlbam.learning.exploration import (
    EpsilonDecay,
    Exploration,
    ExplorationConfig,
    Habituation,
    make_exploration,
)


def run_episode(expl: Exploration, steps: int, goal: bool) -> list[float]:
    """Script one episode of ``steps`` env steps; the last one reaches the goal if ``goal``.

    Returns the epsilon in force after each step (what the next action would use).
    """
    expl.begin_episode()
    trace = []
    for s in range(1, steps + 1):
        expl.after_step(s, goal_reached=goal and s == steps)
        trace.append(expl.epsilon)
    expl.end_episode(goal_reached=goal)
    return trace


def hab(**kw) -> Habituation:
    expl = make_exploration(ExplorationConfig(mode="hab", **kw))
    assert isinstance(expl, Habituation)
    return expl


# -- EPS ------------------------------------------------------------------------------------
def test_eps_three_episodes():
    expl = make_exploration(ExplorationConfig())
    assert isinstance(expl, EpsilonDecay)
    for steps in (3, 50, 1):  # long episodes never reset under EPS
        run_episode(expl, steps, goal=steps != 50)
    assert expl.epsilons == pytest.approx([1.0, 0.995, 0.990025], abs=1e-12)
    assert expl.resets_per_episode == [0, 0, 0]
    assert expl.reset_episodes == 0 and expl.total_resets == 0


def test_minimum_floor_reached_at_computed_episode():
    expl = make_exploration(ExplorationConfig())
    for _ in range(1200):
        run_episode(expl, 2, goal=True)
    first = next(i for i, e in enumerate(expl.epsilons) if e <= 0.01)
    assert first == math.ceil(math.log(0.01) / math.log(0.995)) == 919
    assert expl.epsilons[first] == 0.01
    assert min(expl.epsilons) == 0.01 and expl.epsilons[-1] == 0.01


# -- HAB, corrected (docs/design.md#habituation) -----------------------------------------------------------------
def test_hab_without_reset_is_normal_decay():
    expl = hab()
    run_episode(expl, 10, goal=True)
    run_episode(expl, 10, goal=False)  # exactly tau steps: steps > tau is false, no reset
    assert expl.epsilons == pytest.approx([1.0, 0.995])
    assert expl.epsilon == pytest.approx(0.995**2)
    assert expl.resets_per_episode == [0, 0]


def test_no_reset_at_exactly_tau_but_at_tau_plus_one():
    expl = hab(start=0.5)
    expl.begin_episode()
    for s in range(1, 11):
        expl.after_step(s, goal_reached=False)
        assert expl.epsilon == 0.5
    expl.after_step(11, goal_reached=False)
    assert expl.epsilon == 1.0


def test_goal_reached_past_tau_is_no_reset():
    expl = hab(start=0.5)
    trace = run_episode(expl, 11, goal=True)  # the 11th step hits the goal: no dishabituation
    assert trace == [0.5] * 11
    assert expl.resets_per_episode == [0]
    assert expl.epsilon == pytest.approx(0.5 * 0.995)


def test_hab_reset_then_goal_spontaneous_recovery():
    expl = hab(start=0.5)
    trace = run_episode(expl, 12, goal=True)
    # Steps 1..10 at 0.5; step 11 > tau and no goal: dishabituation, epsilon 1.0 for step 12.
    assert trace[:10] == [0.5] * 10
    assert trace[10] == 1.0
    assert expl.eps_prev == 0.5
    assert expl.resets_per_episode == [1] and expl.reset_episodes == 1
    # Spontaneous recovery: the epsilon from before the reset, not decayed.
    assert expl.epsilon == 0.5
    assert expl.epsilons == [0.5]


def test_corrected_saves_eps_prev_at_first_reset_only():
    expl = hab(start=0.4)
    trace = run_episode(expl, 30, goal=True)  # 19 failing steps past tau
    assert trace[10:29] == [1.0] * 19
    assert expl.resets_per_episode == [1]  # one dishabituation; later steps change nothing
    assert expl.total_resets == 1
    assert expl.epsilon == 0.4


def test_corrected_reset_then_truncation_continues_from_eps_prev():
    expl = hab(start=0.4)
    run_episode(expl, 50, goal=False)
    assert expl.epsilon == pytest.approx(0.4 * 0.995)
    floor = hab(start=0.01)
    run_episode(floor, 50, goal=False)
    assert floor.epsilon == 0.01  # max(min, eps_prev * decay)


# -- HAB, literal Algorithm 1 ----------------------------------------------------------------
def test_literal_reset_then_truncation_continues_from_one():
    expl = hab(start=0.4, literal=True)
    run_episode(expl, 50, goal=False)
    assert expl.epsilon == pytest.approx(1.0 * 0.995)
    assert expl.resets_per_episode == [40]  # a reset on every step past tau (11..50)
    assert expl.reset_episodes == 1 and expl.total_resets == 40


def test_literal_one_step_past_tau_recovers_like_corrected():
    expl = hab(start=0.4, literal=True)
    run_episode(expl, 12, goal=True)  # only step 11 fails past tau
    assert expl.eps_prev == 0.4
    assert expl.epsilon == 0.4


def test_literal_overwrites_eps_prev_every_step_past_tau():
    expl = hab(start=0.4, literal=True)
    expl.begin_episode()
    for s in range(1, 11):
        expl.after_step(s, goal_reached=False)
    expl.after_step(11, goal_reached=False)  # line 10: eps_prev <- 0.4, eps <- 1.0
    assert (expl.eps_prev, expl.epsilon) == (0.4, 1.0)
    expl.after_step(12, goal_reached=False)  # line 10 again: eps_prev <- 1.0
    assert (expl.eps_prev, expl.epsilon) == (1.0, 1.0)
    expl.after_step(13, goal_reached=True)
    expl.end_episode(goal_reached=True)
    assert expl.epsilon == 1.0  # "spontaneous recovery" restores 1.0: the flaw docs/design.md#habituation fixes
    assert expl.resets_per_episode == [2]


def test_literal_and_corrected_agree_without_resets():
    a, b = hab(literal=True), hab()
    for steps, goal in [(3, True), (10, False), (7, True)] * 5:
        run_episode(a, steps, goal)
        run_episode(b, steps, goal)
    assert a.epsilons == b.epsilons


def test_counts_per_episode_recorded():
    expl = hab()
    script = [(5, True), (12, True), (10, False), (50, False), (11, True), (20, True)]
    for steps, goal in script:
        run_episode(expl, steps, goal)
    assert expl.resets_per_episode == [0, 1, 0, 1, 0, 1]
    assert expl.reset_episodes == 3 and expl.total_resets == 3
    assert len(expl.epsilons) == len(script) == expl.episodes
    lit = hab(literal=True)
    for steps, goal in script:
        run_episode(lit, steps, goal)
    assert lit.resets_per_episode == [0, 1, 0, 40, 0, 9]
    assert lit.reset_episodes == 3 and lit.total_resets == 50


def test_eps_prev_carries_across_episodes():
    # Corrected: a later successful reset episode restores the epsilon saved in *that* episode.
    expl = hab(start=0.6)
    run_episode(expl, 3, goal=True)  # 0.6 -> 0.597
    run_episode(expl, 15, goal=True)  # dishabituate at 0.597, recover to 0.597
    assert expl.epsilons == pytest.approx([0.6, 0.597])
    assert expl.epsilon == pytest.approx(0.597)


def test_threshold_is_the_hook_for_adaptive_tau():
    class LongerThreshold(Habituation):
        def threshold(self) -> int:
            return 20

    expl = LongerThreshold(ExplorationConfig(mode="hab"))
    run_episode(expl, 20, goal=False)
    assert expl.resets_per_episode == [0]
    run_episode(expl, 21, goal=False)
    assert expl.resets_per_episode == [0, 1]


# -- protocol, checkpointing, validation -----------------------------------------------------
def test_protocol_misuse_raises():
    expl = hab()
    with pytest.raises(RuntimeError):
        expl.after_step(1, False)
    with pytest.raises(RuntimeError):
        expl.end_episode(True)
    expl.begin_episode()
    with pytest.raises(RuntimeError):
        expl.begin_episode()
    with pytest.raises(ValueError, match="steps"):
        expl.after_step(0, False)


@pytest.mark.parametrize("literal", [False, True])
def test_state_dict_round_trip_mid_episode(literal):
    script = [(5, True), (14, True), (50, False), (3, True)]
    a = hab(literal=literal, start=0.7)
    for steps, goal in script:
        run_episode(a, steps, goal)
    a.begin_episode()
    for s in range(1, 13):
        a.after_step(s, False)
    state = json.loads(json.dumps(a.state_dict()))  # JSON-serialisable
    b = Exploration.from_state_dict(state)
    assert isinstance(b, Habituation)
    assert b.state_dict() == a.state_dict()
    for expl in (a, b):
        expl.after_step(13, True)
        expl.end_episode(True)
        run_episode(expl, 30, goal=False)
    assert a.state_dict() == b.state_dict()
    assert a.epsilons == b.epsilons and a.resets_per_episode == b.resets_per_episode


def test_load_state_dict_rejects_other_config():
    a = hab()
    with pytest.raises(ValueError, match="config"):
        make_exploration(ExplorationConfig(mode="hab", tau=20)).load_state_dict(a.state_dict())


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"mode": "boltzmann"}, "mode"),
        ({"start": 1.5}, "start"),
        ({"start": float("nan")}, "start"),
        ({"minimum": -0.1}, "minimum"),
        ({"minimum": 0.5, "start": 0.2}, "start"),
        ({"decay": 0.0}, "decay"),
        ({"decay": 1.01}, "decay"),
        ({"tau": -1}, "tau"),
        ({"tau": 10.5}, "tau"),
        ({"tau": True}, "tau"),
        ({"literal": "yes"}, "literal"),
    ],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}:") as info:
        ExplorationConfig(**kwargs)
    assert repr(next(iter(kwargs.values()))) in str(info.value) or field == "start"


def test_classes_check_their_mode():
    with pytest.raises(ValueError, match="mode"):
        Habituation(ExplorationConfig(mode="eps"))
    with pytest.raises(ValueError, match="mode"):
        EpsilonDecay(ExplorationConfig(mode="hab"))
