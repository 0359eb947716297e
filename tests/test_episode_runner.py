"""The one episode runner (docs/design.md#the-episode-runner): its walk is GazeEnv.step's episode."""

from dataclasses import replace

import numpy as np
import pytest

from rlbam.agents import RandomPolicy, RuleBasedController
from rlbam.agents.baselines import CrowdRuleBasedController
from rlbam.agents.confidence import decision_confidence
from rlbam.agents.policy import greedy_random_ties
from rlbam.envs import GazeEnv, GazeMOEnv
from rlbam.envs.crowd import CrowdGazeEnv
from rlbam.learning.episode_runner import DecisionCache, Label, play, run_episodes
from rlbam.world.perception import PerceptionNoise


class Rounded:
    """Q-values rounded so that many share their maximum: greedy draws often (the tie path)."""

    name = "rounded"

    def __init__(self, obs_dim, n_actions, seed):
        self.w = np.random.default_rng(0).normal(size=(obs_dim, n_actions))
        self.rng = np.random.default_rng(seed)

    def q_values(self, obs):
        return np.round(obs @ self.w)

    def greedy(self, q):
        return greedy_random_ties(q, self.rng)

    def act(self, obs):
        return self.greedy(self.q_values(obs))


def through_step(policy, env, obs):
    """The readable episode: every decision asked of the policy, every step through env.step."""
    first, ret, steps, stats = -1, 0.0, 0, []
    while True:
        if hasattr(policy, "q_values"):
            q = np.asarray(policy.q_values(obs), dtype=np.float64)
            action = int(policy.greedy(q))
            stats.append(decision_confidence(q, action))
        else:
            action = int(policy.act(obs))
        first = action if first < 0 else first
        obs, reward, terminated, truncated, _ = env.step(action)
        ret, steps = ret + float(np.sum(reward)), steps + 1
        if terminated or truncated:
            return first, bool(terminated), steps, ret, stats


ENVS = {
    "test": lambda: GazeEnv("test"),
    "stress": lambda: GazeEnv("stress", t_max=20),
    "noisy": lambda: GazeEnv("test", noise=PerceptionNoise(miss_rate=0.2, distance_sigma_m=0.3, activity_confusion=0.1, orientation_sigma_deg=20.0)),
    "mo": lambda: GazeMOEnv("stress"),
    "crowd-six": lambda: CrowdGazeEnv("test", max_persons=6),
    "crowd": lambda: CrowdGazeEnv("crowd-heldout", max_persons=12, crowd_frames=40),
}


@pytest.mark.parametrize("name", sorted(ENVS))
def test_the_runner_s_walk_is_the_episode_env_step_plays(name):
    env_a, env_b = ENVS[name](), ENVS[name]()
    size = env_a.observation_space.shape[0]
    policies = [(Rounded(size, env_a.n_actions, 4), Rounded(size, env_a.n_actions, 4)), (RandomPolicy(2), RandomPolicy(2))]
    policies.append((CrowdRuleBasedController(), CrowdRuleBasedController()) if name.startswith("crowd")
                    else (RuleBasedController(), RuleBasedController()))
    for fast, slow in policies:
        env_a.reset(seed=3), env_b.reset(seed=3)
        cache = DecisionCache()
        for k in range(3 * len(env_a.trials)):  # each trial again from other gazes, the cache shared
            a = play(fast, env_a, env_a.reset(options={"index": k})[0], cache)
            b = through_step(slow, env_b, env_b.reset(options={"index": k})[0])
            assert a == b, (name, fast.name, k)
        if hasattr(fast, "rng"):  # the same draws, in the same order
            assert fast.rng.bit_generator.state == slow.rng.bit_generator.state
        if isinstance(fast, Rounded):  # the walk met ties (and drew on them) as well as plain decisions
            assert cache.tie_decisions > 0 and any(not d.tied for d in cache.decisions.values())


def test_one_cache_across_sets_changes_no_episode():
    policy_a, policy_b = Rounded(131, 8, 1), Rounded(131, 8, 1)
    shared = DecisionCache()
    stress = GazeEnv("stress")
    labels = [Label(f"s{k}", "-", "-") for k in range(len(stress.trials))]
    run_episodes(policy_a, GazeEnv("test"), [Label(f"t{k}", "-", "-") for k in range(51)], passes=2, cache=shared)
    run_episodes(policy_b, GazeEnv("test"), [Label(f"t{k}", "-", "-") for k in range(51)], passes=2)
    assert run_episodes(policy_a, stress, labels, passes=3, seed=2, cache=shared) == \
        run_episodes(policy_b, GazeEnv("stress"), labels, passes=3, seed=2)
    assert policy_a.rng.bit_generator.state == policy_b.rng.bit_generator.state


def test_the_runner_names_what_is_wrong():
    env = GazeEnv("test")
    with pytest.raises(ValueError, match="iterations"):
        run_episodes(RandomPolicy(0), env, [Label("a", "-", "-")], passes=0)
    with pytest.raises(ValueError, match="labels: 52 for an env of 51 trials"):
        run_episodes(RandomPolicy(0), env, [Label("a", "-", "-")] * 52)


def tied_table_agent(env, seed):
    """A VQL agent whose rows take 3 values (ties of every size, 2 to 8: numpy's rejection
    thresholds of integers(n) are not 0 for n = 3, 5, 6, 7) and some states left unseen (all 8
    tied): compiled walks draw its ties themselves."""
    from rlbam.agents.vql import VQLAgent, VQLConfig

    agent = VQLAgent(VQLConfig(seed=seed))
    values = np.random.default_rng(seed + 1)
    for trial in env.trials[::2]:
        for g in range(env.n_actions):
            obs = trial.base_obs.copy()
            obs[env.gaze_flag(g)] = 1.0
            agent.row_for_update(agent.key(obs))[:] = values.integers(-2, 1, size=env.n_actions)
    return agent


def reference_run(policy, env, passes, seed):
    """run_episodes's episodes the readable way: every reset, every step through env.step."""
    env.reset(seed=seed)
    out = []
    for _ in range(passes):
        for k in range(len(env.trials)):
            obs, _ = env.reset(options={"index": k})
            goal, gaze = env.goal, env.gaze
            first, success, steps, ret, stats = through_step(policy, env, obs)
            means = [float(np.mean(col)) for col in zip(*stats)] if stats else [None] * 3
            out.append((goal, gaze, first, success, steps, ret, *means))
    return out


@pytest.mark.parametrize("name", ["test", "stress", "noisy", "mo"])
def test_compiled_walks_are_the_episodes_env_step_plays(name):
    """The compiled walks (docs/design.md#compiled-walks) give every episode and every draw of the
    readable play: a tabular policy's ties drawn in the kernel, a policy's own greedy's in Python."""
    from rlbam.learning.episode_runner import EpisodeRunner
    from rlbam.learning.walk_tables import tie_generator

    env_a, env_b, env_c = ENVS[name](), ENVS[name](), ENVS[name]()
    size = env_a.observation_space.shape[0]
    pairs = [(tied_table_agent(env_a, 5), tied_table_agent(env_a, 5), tied_table_agent(env_a, 5)),
             (Rounded(size, 8, 4), Rounded(size, 8, 4), Rounded(size, 8, 4))]
    labels = [Label(f"s{k}", "-", "-") for k in range(len(env_a.trials))]
    for fast, slow, python in pairs:
        cache = DecisionCache()
        episodes = run_episodes(fast, env_a, labels, passes=3, seed=7, cache=cache)
        got = [(e.goal, e.initial_gaze, e.first_action, e.success, e.steps, e.ret, e.confidence, e.margin,
                e.certainty) for e in episodes]
        assert got == reference_run(slow, env_b, 3, 7), (name, fast.name)
        assert fast.rng.bit_generator.state == slow.rng.bit_generator.state  # the same draws, in order
        assert env_a.np_random.bit_generator.state == env_b.np_random.bit_generator.state
        assert EpisodeRunner(python, env_c, compiled=False).run(labels, passes=3, seed=7) == episodes
        assert (tie_generator(fast) is not None) == (fast.name == "vql")
        assert sum(d.tied for d in cache.by_values.values()) and sum(not d.tied for d in cache.by_values.values())
        assert_left_alike(env_a, env_c)


def assert_left_alike(env_a, env_c):
    """The envs as their last reset left them (the compiled walks start a noise-free GazeEnv's
    episodes with begin_trial): the same trial, gaze and generator, and the same observation
    and reward from the next step."""
    assert env_a.trials.index(env_a.trial) == env_c.trials.index(env_c.trial) and env_a.gaze == env_c.gaze
    assert env_a.np_random.bit_generator.state == env_c.np_random.bit_generator.state
    step_a, step_c = env_a.step(0), env_c.step(0)
    assert np.array_equal(step_a[0], step_c[0]) and np.array_equal(step_a[1], step_c[1]) and step_a[2:4] == step_c[2:4]


def test_compiled_walks_play_a_trial_that_is_no_walk_through_the_env():
    """A trial whose scene already shows a gaze flag is no walk from another gaze: on a noise-free
    GazeEnv (its episodes begun with begin_trial) it is reset for real and played through env.step,
    in its turn, as the readable play does."""
    from rlbam.learning.episode_runner import EpisodeRunner

    env_a, env_b, env_c = GazeEnv("test"), GazeEnv("test"), GazeEnv("test")
    shared = env_a.trials[0].base_obs.copy()
    for env in (env_a, env_b, env_c):
        for k in (0, 7):
            # the env's own flagged copy: the trials are the process's pool cache, never modified
            trial = env.test_trials[k]
            obs = trial.base_obs.copy()
            obs[env.gaze_flag(3)] = 1.0
            env.test_trials[k] = replace(trial, base_obs=obs)
    assert np.array_equal(GazeEnv("test").trials[0].base_obs, shared)  # other envs see the cache's trial
    fast, slow, python = (tied_table_agent(env_a, 2) for _ in range(3))
    labels = [Label(f"s{k}", "-", "-") for k in range(len(env_a.trials))]
    episodes = run_episodes(fast, env_a, labels, passes=4, seed=5)
    got = [(e.goal, e.initial_gaze, e.first_action, e.success, e.steps, e.ret, e.confidence, e.margin, e.certainty)
           for e in episodes]
    assert got == reference_run(slow, env_b, 4, 5)
    assert fast.rng.bit_generator.state == slow.rng.bit_generator.state
    assert EpisodeRunner(python, env_c, compiled=False).run(labels, passes=4, seed=5) == episodes
    assert_left_alike(env_a, env_c)


def test_compiled_walks_draw_as_the_generator_across_blocks():
    """Walks that draw more than a block of raw outputs, from a generator holding a 32-bit half:
    the same draws and the same final state as greedy_random_ties drawing alone."""
    from rlbam.agents.vql import VQLAgent, VQLConfig

    env_a, env_b = GazeEnv("stress"), GazeEnv("stress")
    fast, slow = VQLAgent(VQLConfig(seed=3)), VQLAgent(VQLConfig(seed=3))  # unseen: every decision a tie of 8
    for agent in (fast, slow):
        agent.rng.integers(3)  # leaves the high half of an output for the next integers
    labels = [Label(f"s{k}", "-", "-") for k in range(len(env_a.trials))]
    episodes = run_episodes(fast, env_a, labels, passes=40, seed=1)
    assert sum(e.steps for e in episodes) > 3 * 4096  # a draw a step: thousands of outputs, halves kept between
    got = [(e.goal, e.initial_gaze, e.first_action, e.success, e.steps, e.ret, e.confidence, e.margin, e.certainty)
           for e in episodes]
    assert got == reference_run(slow, env_b, 40, 1)
    assert fast.rng.bit_generator.state == slow.rng.bit_generator.state


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # the infinite rows, alike both ways
def test_every_action_s_confidences_at_once_are_each_action_s():
    """decision_confidences (every action of a row) and decision_confidences_of_rows (every row of
    many, the compiled walks' batch) give decision_confidence's bits, whatever the batch's size."""
    from rlbam.agents.confidence import decision_confidences, decision_confidences_of_rows

    rng = np.random.default_rng(0)
    special = [np.zeros(8), np.array([1.0, np.nan, 0, 0, 0, 0, 0, 0]), np.array([-0.0, 0.0, -1, -1, -1, -1, -1, -1]),
               np.array([np.inf, 1, 2, 3, 4, 5, 6, 7]), np.array([-np.inf, 1, 2, 3, 4, 5, 6, 7]), np.full(8, -np.inf)]
    for m in (1, 2, 7, 8, 9, 300):
        rows = np.concatenate([rng.normal(size=(m, 8)) * rng.choice([1e-3, 1.0, 40.0]), np.array(special)])
        rows[::3] = np.round(rows[::3])
        batch = decision_confidences_of_rows(rows)
        for k, q in enumerate(rows):
            p, margin, cert = decision_confidences(q)
            assert np.array_equal(np.array(batch[0][k] + [batch[1][k], batch[2][k]]), np.array(p + [margin, cert]),
                                  equal_nan=True), (m, k)
            for a in range(8):
                assert np.array_equal(np.array((p[a], margin, cert)), np.array(decision_confidence(q, a)), equal_nan=True)


def test_an_env_s_kept_rewards_change_no_episode():
    """An env whose rewards are kept across runs (evaluation's own, walk_tables.keep_rewards) gives
    every later run, with another policy and cache, the episodes of a fresh env."""
    from rlbam.learning.walk_tables import keep_rewards

    for make in (lambda: GazeEnv("test"), lambda: GazeMOEnv("stress")):
        kept = keep_rewards(make())
        labels = [Label(f"s{k}", "-", "-") for k in range(len(kept.trials))]
        for seed in (1, 2, 1):
            fresh = make()
            a, b = tied_table_agent(fresh, seed), tied_table_agent(fresh, seed)
            assert run_episodes(a, kept, labels, passes=2, seed=seed) == run_episodes(b, fresh, labels, passes=2, seed=seed)


class NotDeclared:
    """A controller's act without its ``deterministic`` flag: every step asks it, every episode is played."""

    def __init__(self, controller):
        self.controller, self.name = controller, controller.name

    def act(self, obs):
        return self.controller.act(obs)


@pytest.mark.parametrize("name", ["test", "stress", "noisy", "mo", "crowd-six"])
def test_a_deterministic_policy_s_replayed_episodes_are_the_played_ones(name):
    """A policy declaring ``deterministic`` (the rule-based controllers) is asked once per
    observation and its episodes from a first observation seen before are replayed: the same
    episodes as asking it every step and playing every episode, the env's draws alike."""
    from rlbam.agents import SOnlyController

    env_a, env_b = ENVS[name](), ENVS[name]()
    controllers = ([CrowdRuleBasedController] if name.startswith("crowd") else [RuleBasedController, SOnlyController])
    labels = [Label(f"s{k}", "-", "-") for k in range(len(env_a.trials))]
    for make in controllers:
        fast, slow = make(), NotDeclared(make())
        assert fast.deterministic and not hasattr(slow, "deterministic")
        cache = DecisionCache()
        episodes = run_episodes(fast, env_a, labels, passes=4, seed=3, cache=cache)
        assert episodes == run_episodes(slow, env_b, labels, passes=4, seed=3), (name, fast.name)
        assert env_a.np_random.bit_generator.state == env_b.np_random.bit_generator.state
        assert cache.actions and cache.episodes
        assert sum(e.steps for e in episodes) > len(cache.actions)  # observations met again, asked once
