"""The metrics of docs/design.md#metrics: confidence, margin, certainty, normalised reward, transfer, generalisation."""

import copy
import math

import numpy as np
import pytest

from rlbam.agents import RandomPolicy, RuleBasedController
from rlbam.envs import GazeEnv
from rlbam.envs.gaze import scalar_reward
from rlbam.agents.confidence import decision_confidence
from rlbam.learning.evaluation import evaluate, run_test_episodes, transfer_score


class Oracle:
    """The optimal Q-function of the trial, read from the env: Q*(s, a) = r(a), 0 at the goal."""

    name = "oracle"

    def __init__(self, env):
        self.env = env

    def q_values(self, obs):
        trial = self.env.trial
        return np.array([scalar_reward(trial, a) for a in range(8)])

    def act(self, obs):
        return int(np.argmax(self.q_values(obs)))


def test_decision_confidence_arithmetic():
    q = np.array([0.0, -3.0, -3.0, -3.0, -3.0, -3.0, -3.0, -3.0])
    conf, margin, cert = decision_confidence(q, 0)
    assert conf == pytest.approx(1 / (1 + 7 * math.exp(-3)))
    assert margin == 3.0
    p = np.exp(q) / np.exp(q).sum()
    assert cert == pytest.approx(1 + np.sum(p * np.log(p)) / math.log(8))
    conf, margin, cert = decision_confidence(np.zeros(8), 3)
    assert conf == pytest.approx(1 / 8) and margin == 0 and cert == pytest.approx(0, abs=1e-12)


def test_the_fast_confidence_is_the_readable_one_to_the_bit():
    from rlbam.agents.confidence import decision_confidence_reference

    rng = np.random.default_rng(5)
    cases = [np.zeros(8), -np.zeros(8), np.array([0.0, -0.0] * 4), np.array([-0.0, 0.0, -1, -2, -3, -4, -5, -6]),
             np.array([np.inf, 1, 2, 3, 4, 5, 6, 7]), np.array([np.nan, 1, 2, 3, 4, 5, 6, 7]),
             np.array([-np.inf] * 7 + [1.0]), np.full(14, -3.0), np.array([1e300, -1e300] * 4)]
    for n in (8, 14):
        for _ in range(300):
            q = np.round(rng.normal(size=n) * 10.0 ** rng.integers(-3, 4), rng.integers(0, 3))  # ties now and then
            cases.append(q)
            cases.append(q.astype(np.float32))
    with np.errstate(invalid="ignore", over="ignore"):
        for q in cases:
            for action in (0, int(np.argmax(q)), len(q) - 1):
                fast, slow = decision_confidence(q, action), decision_confidence_reference(q, action)
                assert np.array_equal(fast, slow, equal_nan=True), (q, action)
                assert [math.copysign(1.0, v) for v in fast] == [math.copysign(1.0, v) for v in slow], (q, action)


def test_a_perfect_q_function_scores_the_scale_spec_4_promises():
    env = GazeEnv("test")
    result = evaluate(Oracle(env), iterations=2, seed=0, env=env)["overall"]
    assert result["first_gaze_accuracy"] == 1.0 and result["success_rate"] == 1.0
    assert result["avg_steps"] == 1.0 and result["efficiency"] == pytest.approx(0.98)
    assert result["confidence"] >= 0.74 and result["q_margin"] >= 3.0
    assert result["normalised_reward"] == 1.0
    assert result["transfer_score"] == pytest.approx(0.4 + 0.3 * 0.98 + 0.2 * result["confidence"] + 0.1)


def test_random_policy_normalises_to_zero_and_baselines_have_no_confidence():
    result = evaluate(RandomPolicy(0), iterations=2, seed=0)["overall"]
    assert result["normalised_reward"] == 0.0 and result["confidence"] is None
    assert transfer_score({"success_rate": 1, "efficiency": 1, "confidence": 1, "normalised_reward": 1}) == pytest.approx(1)


def test_same_seed_same_initial_gazes():
    a = run_test_episodes(RandomPolicy(1), iterations=1, seed=5)
    b = run_test_episodes(RandomPolicy(1), iterations=1, seed=5)
    assert a == b
    c = run_test_episodes(RandomPolicy(1), iterations=1, seed=6)
    assert [e.initial_gaze for e in a] != [e.initial_gaze for e in c]
    assert len({e.initial_gaze for e in a}) == 8


def test_generalisation_is_scored_on_fresh_scenes_with_somebody_present():
    result = evaluate(RuleBasedController(), iterations=1, seed=0, heldout=200)
    gen = result["generalisation"]
    assert 0 < gen["episodes"] <= 200
    assert "nobody" not in gen["by_persons"]
    assert sum(v["episodes"] for v in gen["by_persons"].values()) == gen["episodes"]


def test_too_few_fresh_scenes_for_anybody_to_be_in_them_is_an_error_naming_heldout():
    # seed 0's first 10 simulator frames are empty rooms: nothing to score generalisation on
    with pytest.raises(ValueError, match=r"heldout: the 5 fresh simulator frames of seed 0 hold no scene with a person"):
        evaluate(RuleBasedController(), iterations=1, seed=0, heldout=5)
    assert evaluate(RuleBasedController(), iterations=1, seed=1, heldout=5)["generalisation"]["episodes"] == 5


def test_recurring_observations_reuse_their_q_values_and_change_no_number():
    """play() computes each distinct observation's Q once per episode; a readable reference that
    asks every step gives the same episodes, on the stress set where many episodes are stuck."""
    from rlbam.learning.episode_runner import play

    class Counting:
        name = "stuck-ish"

        def __init__(self):
            self.calls, self.rng = 0, np.random.default_rng(3)
            self.w = np.random.default_rng(0).normal(size=(131, 8))

        def q_values(self, obs):
            self.calls += 1
            return obs @ self.w

        def greedy(self, q):
            return int(np.argmax(q))

        def act(self, obs):
            return self.greedy(self.q_values(obs))

    def reference(policy, env, obs):
        first, ret, steps, stats = -1, 0.0, 0, []
        while True:
            q = np.asarray(policy.q_values(obs), dtype=np.float64)
            action = policy.greedy(q)
            stats.append(decision_confidence(q, action))
            first = action if first < 0 else first
            obs, reward, terminated, truncated, _ = env.step(action)
            ret, steps = ret + reward, steps + 1
            if terminated or truncated:
                return first, bool(terminated), steps, ret, stats

    fast, slow = Counting(), Counting()
    env_a, env_b = GazeEnv("stress"), GazeEnv("stress")
    env_a.reset(seed=1), env_b.reset(seed=1)
    decisions = 0
    for k in range(51):
        a, b = reference(slow, env_b, env_b.reset(options={"index": k})[0]), play(fast, env_a, env_a.reset(options={"index": k})[0])
        assert a == b
        decisions += a[2]
    assert slow.calls == decisions and fast.calls < decisions / 3


def test_the_episode_mean_is_numpys_to_the_last_bit():
    from rlbam.learning.episode_runner import mean_as_numpy

    rng = np.random.default_rng(11)
    cases = [(-0.0,), (0.0, -0.0), (1e16, 1.0, 1.0), (float("inf"), 1.0), (float("nan"), 2.0), (-0.0,) * 8, (-0.0,) * 13,
             (-0.0,) * 16, (float("inf"),) * 4 + (-float("inf"),) * 5, (1e16,) + (1.0,) * 20, (float("nan"),) + (1.0,) * 9]
    for n in list(range(1, 140)) + [200]:  # episodes are 1..t_max (50) decisions long
        for _ in range(60):
            cases.append(tuple((rng.normal(size=n) * 10.0 ** rng.integers(-3, 17, size=n)).tolist()))
    for values in cases:
        assert np.array_equal(mean_as_numpy(values), float(np.mean(values)), equal_nan=True), values
        assert math.copysign(1.0, mean_as_numpy(values)) == math.copysign(1.0, float(np.mean(values)))


class _Counting:
    """A learner's policy verbs, counting the decisions actually played."""

    def __init__(self, agent):
        self.agent, self.name, self.decisions = agent, agent.name, 0

    def q_values(self, obs):
        return self.agent.q_values(obs)

    def greedy(self, q):
        self.decisions += 1
        return self.agent.greedy(q)

    def act(self, obs):
        return self.agent.act(obs)


def _played_one_by_one(policy, test_set, iterations, seed):
    """The readable evaluation: every episode played, none replayed."""
    from rlbam.world.data import load_test_states
    from rlbam.learning.episode_runner import Episode, play

    env = GazeEnv(test_set)
    env.reset(seed=seed)
    out = []
    for _ in range(iterations):
        for k, state in enumerate(load_test_states(name=test_set)):
            obs, _ = env.reset(options={"index": k})
            goal, initial = env.goal, env.gaze
            first, success, steps, ret, stats = play(policy, env, obs)
            conf, margin, cert = (float(np.mean(c)) for c in zip(*stats))
            out.append(Episode(state.id, state.persons, state.decided_by, goal, initial, first, success, steps, ret,
                               conf, margin, cert))
    return out


@pytest.mark.parametrize("method", ["vql", "dql"])
def test_replayed_episodes_equal_played_ones_and_draw_the_same(method):
    from rlbam.learning.training import TrainConfig, train

    # the earlier pool: after 300 episodes on it the tabular agent knows some stress states (no tie there)
    result = train(TrainConfig(method=method, seed=3, episodes=300, scene_pool="pool-2000"))
    for test_set in ("test", "stress"):
        fast, slow = _Counting(copy.deepcopy(result.agent)), _Counting(copy.deepcopy(result.agent))
        replayed = run_test_episodes(fast, iterations=6, seed=5, test_set=test_set)
        assert replayed == _played_one_by_one(slow, test_set, 6, 5)
        assert fast.agent.rng.bit_generator.state == slow.agent.rng.bit_generator.state
        assert fast.decisions < slow.decisions  # episodes without a tie were replayed, not played


def test_steps_count_a_failure_as_t_max_beside_the_success_only_mean():
    from rlbam.learning.evaluation import Episode, episode_rates

    def ep(success, steps):
        return Episode("s", "1", "ea", 0, 0, 0 if success else 1, success, steps, 0.0)

    # nine episodes right at once and one stuck to the cut: the success-only mean hides the stuck one
    rates = episode_rates([ep(True, 1)] * 9 + [ep(False, 50)], t_max=50)
    assert rates["avg_steps_success"] == 1.0
    assert rates["avg_steps"] == pytest.approx((9 * 1 + 50) / 10)
    none = episode_rates([ep(False, 50)] * 3)
    assert none["avg_steps"] == 50.0 and none["avg_steps_success"] is None


def test_the_summaries_means_are_numpy_s():
    """episode_rates's means (mean_as_numpy for a state's few episodes) are np.mean's to the bit."""
    from rlbam.learning.episode_runner import Episode
    from rlbam.learning.evaluation import episode_rates

    rng = np.random.default_rng(5)
    for n in (1, 3, 7, 8, 20, 127, 128, 129, 1020):
        eps = [Episode("s", "1", "-", 0, 1, int(rng.integers(8)), bool(rng.random() < 0.7), int(rng.integers(1, 51)),
                       float(rng.normal()), float(rng.random()), float(rng.random()), float(rng.random()) * -0.0)
               for _ in range(n)]
        got = episode_rates(eps)
        succ = [e.steps for e in eps if e.success]
        want = {"avg_steps": float(np.mean([e.steps if e.success else 50 for e in eps])),
                "avg_steps_success": float(np.mean(succ)) if succ else None,
                "efficiency": float(np.mean([max(0.0, 1.0 - e.steps / 50) if e.success else 0.0 for e in eps])),
                "avg_return": float(np.mean([e.ret for e in eps])), "confidence": float(np.mean([e.confidence for e in eps])),
                "certainty": float(np.mean([e.certainty for e in eps]))}
        for key, value in want.items():
            assert repr(got[key]) == repr(value), (n, key)
