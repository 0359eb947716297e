"""The one episode runner: every evaluation plays its greedy episodes here (docs/design.md#the-episode-runner).

:func:`run_episodes` plays a policy over the trials of an env, each under its :class:`Label`,
``passes`` times, with one :class:`DecisionCache`: the test and stress sets, the K draws, the
held-out scenes, a lab's scenes, the crowds and the validation set all go through it (their
functions in :mod:`rlbam.learning.evaluation`, :mod:`rlbam.learning.crowd_evaluation` and
:mod:`rlbam.learning.validation_scores` only say which env and which labels).

An episode is a walk over the trial's gazes: the observation of gaze ``g`` is the reset's with
its gaze flag (:meth:`~rlbam.envs.gaze.GazeEnv.gaze_flag`) moved to ``g``, the reward is the
env's :meth:`~rlbam.envs.gaze.GazeEnv.reward`, and the episode ends on the goal or after
``t_max`` decisions: what ``GazeEnv.step`` does, without copying an observation and building
an info dict per step (an env whose class has its own ``step`` is played through it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlbam.agents.confidence import decision_confidence
from rlbam.agents.policy import Policy, has_tie
from rlbam.envs.gaze import GazeEnv
from rlbam.learning.walk_tables import DecisionArrays, kept_rewards, mean_as_numpy, tie_generator

#: The longest episode the compiled walks play (their confidence means are numpy's pairwise
#: sums up to this many values, mean_as_numpy's; a longer t_max plays in Python).
COMPILED_MAX_STEPS = 128


@dataclass(frozen=True)
class Episode:
    """One greedy test episode."""

    state: str  # test-state id
    persons: str  # person bucket: nobody, 1, 2, 3, 4-6
    decided_by: str
    goal: int
    initial_gaze: int
    first_action: int
    success: bool
    steps: int
    ret: float
    # Means over the episode's decisions; None for a policy without Q-values.
    confidence: float | None = None
    margin: float | None = None
    certainty: float | None = None

    @property
    def first_correct(self) -> bool:
        return self.first_action == self.goal


@dataclass(frozen=True)
class Label:
    """What an episode is reported under: its state's (or scene's) id, person bucket and deciding factor."""

    state: str
    persons: str
    decided_by: str


class Decision:
    """A fixed policy's decision at one observation: its Q-values, whether their maximum is
    shared (then greedy draws), the action when it is not, and each action's confidence."""

    __slots__ = ("action", "index", "q", "scores", "tied", "ties")

    def __init__(self, q: np.ndarray, tied: bool, action: int) -> None:
        self.q, self.tied, self.action = q, tied, action
        self.scores: dict[int, tuple[float, float, float]] = {}
        self.index = -1  # its row in the cache's DecisionArrays (compiled walks), once there
        self.ties: tuple[int, ...] = ()  # a tie's maximising actions, in order (compiled walks)


class DecisionCache:
    """Decisions of observations already seen by one fixed policy, and episodes already played.

    An observation recurs whenever a scene and a gaze do: within an episode (a stuck policy
    cycles for up to 50 steps), across the passes over the same states, and across the sets
    of one evaluation. Evaluation's policy does not change, so each distinct observation's
    Q-values (and each decision's confidence, a function of the Q-values and the action) are
    computed once; the numbers are the same as computing them every step. One cache may serve
    every env of one evaluation of one policy (its keys are observations, envs and trials).

    Whole episodes recur too (a state starts from one of 8 gazes in each of the 20 passes): an
    episode none of whose decisions met a tie is a function of its env, trial and first
    observation (greedy draws only on ties, :class:`~rlbam.agents.policy.Policy`), so its
    outcome is kept and a recurrence takes it without playing; an episode with a tie draws,
    and is played.
    """

    def __init__(self) -> None:
        self.decisions: dict[bytes, Decision] = {}  # observation -> decision
        self.by_values: dict[bytes, Decision] = {}  # Q-values -> decision
        self.walks: dict[bytes, list[Decision | None]] = {}  # observation without its gaze -> decision per gaze
        self.by_q: dict[tuple[bytes, int], tuple[float, float, float]] = {}  # (Q-values, action) -> confidences
        self.tie_decisions = 0  # decisions made on a tie so far
        self.episodes: dict[tuple[int, int, bytes], tuple] = {}  # (id(env), id(trial), first obs) -> outcome
        self.actions: dict[bytes, int] = {}  # observation -> a deterministic policy's act (Policy.deterministic)
        self.rewards: dict[tuple[int, int], dict[int, Any]] = {}  # (id(env), id(trial)) -> {previous * n + action: reward}
        self._alive: dict[int, Any] = {}  # the envs and trials whose ids key the dicts above (ids stay theirs)
        self.arrays: dict[int, DecisionArrays] = {}  # actions -> the decisions compiled walks read
        self.reward_rows: dict[int, dict[int, tuple[Any, np.ndarray]]] = {}  # id(env) -> id(trial) -> its rewards

    def decision(self, policy: Any, obs: np.ndarray) -> Decision:
        """The decision at ``obs`` (Q-values computed on its first sight)."""
        key = obs.tobytes()
        found = self.decisions.get(key)
        if found is None:
            q = np.asarray(policy.q_values(obs), dtype=np.float64)
            # a decision is a function of its Q-values: observations with the same (a table's
            # state, or an unseen one) share it
            qkey = q.tobytes()
            found = self.by_values.get(qkey)
            if found is None:
                tied = has_tie(q)
                greedy = getattr(policy, "greedy", None)
                # a function of q alone without a tie: asked once (with a tie it draws, every decision)
                action = int(greedy(q)) if greedy is not None and not tied else -1
                found = self.by_values[qkey] = Decision(q, tied, action)
            self.decisions[key] = found
        return found

    def scores(self, decision: Decision, action: int) -> tuple[float, float, float]:
        """Softmax confidence, Q-margin and certainty of ``action`` at ``decision``."""
        found = decision.scores.get(action)
        if found is None:
            # many observations share their Q-values (a table's state, or an unseen one)
            by_q = (decision.q.tobytes(), action)
            found = self.by_q.get(by_q)
            if found is None:
                found = self.by_q[by_q] = decision_confidence(decision.q, action)
            decision.scores[action] = found
        return found

    def memo_key(self, env: GazeEnv, obs: np.ndarray) -> tuple[int, int, bytes]:
        trial = env.trial
        self._alive.setdefault(id(env), env)
        self._alive.setdefault(id(trial), trial)
        return id(env), id(trial), obs.tobytes()

    def rewards_of(self, env: GazeEnv, trial: Any) -> dict[int, Any]:
        """The rewards of ``env``'s steps in ``trial`` met so far (a function of the gaze and the action)."""
        self._alive.setdefault(id(env), env)
        self._alive.setdefault(id(trial), trial)
        return self.rewards.setdefault((id(env), id(trial)), {})

    def reward_row(self, env: GazeEnv, trial: Any) -> np.ndarray:
        """The compiled walks' rewards of ``env``'s steps in ``trial``: the float the walk adds at
        ``previous * n + action`` (NaN: not asked yet), kept for every later run on ``env`` if it
        is kept (:func:`keep_rewards`), else in this cache."""
        store = kept_rewards(env)
        if store is None:
            self._alive.setdefault(id(env), env)
            store = self.reward_rows.setdefault(id(env), {})
        found = store.get(id(trial))
        if found is None:  # the trial is kept with its row, so its id stays its own
            found = store[id(trial)] = (trial, np.full(env.n_actions ** 2, np.nan))
        return found[1]


Outcome = tuple[int, bool, int, float, list[tuple[float, float, float]]]


class EpisodeRunner:
    """Plays one policy's greedy episodes on one env, with one :class:`DecisionCache`.

    What every episode asks of the policy and the env (its verbs, the gaze flags, ``t_max``)
    is read once here; :meth:`run` plays labelled trials pass after pass, :meth:`episode`
    one :class:`Episode`, :meth:`play` one episode's outcome.
    """

    def __init__(self, policy: Policy, env: GazeEnv, cache: DecisionCache | None = None,
                 compiled: bool = True) -> None:
        self.policy, self.env = policy, env
        self.compiled = compiled  # False: every walk in Python (the reference the compiled walks are tested against)
        self.cache = cache if cache is not None else DecisionCache()
        self.q_policy = getattr(policy, "q_values", None) is not None
        self.greedy: Callable[[np.ndarray], Any] | None = getattr(policy, "greedy", None) if self.q_policy else None
        self.flags = [env.gaze_flag(a) for a in range(env.n_actions)]
        # an env whose class has a step of its own is played through it
        self.own_step = type(env).step is not GazeEnv.step
        # a policy without Q-values whose act is a function of the observation alone (a rule-based
        # controller): each observation's act asked once, an episode from a first observation played once
        self.deterministic = not self.q_policy and getattr(policy, "deterministic", False) is True

    def run(self, labels: Sequence[Label], *, passes: int = 1, seed: int = 0,
            progress: Callable[[int], None] | None = None) -> list[Episode]:
        """:func:`run_episodes` (see there)."""
        env = self.env
        if passes < 1:
            raise ValueError(f"iterations: must be >= 1 (got {passes!r})")
        if len(labels) > len(env.trials):
            raise ValueError(f"labels: {len(labels)} for an env of {len(env.trials)} trials; give one per trial")
        env.reset(seed=seed)  # seeds the initial gazes; each pass then walks the trials in order
        if self.compiled and self.greedy is not None and not self.own_step and env.t_max <= COMPILED_MAX_STEPS:
            return _CompiledRun(self).run(labels, passes, progress)
        episodes: list[Episode] = []
        for _ in range(passes):
            for k, label in enumerate(labels):
                obs, _ = env.reset(options={"index": k})
                episodes.append(self.episode(label, obs))
                if progress is not None:
                    progress(1)
        return episodes

    def episode(self, label: Label, obs: np.ndarray) -> Episode:
        """One greedy episode of the env (just reset to ``obs``) as an :class:`Episode` under ``label``."""
        env, cache = self.env, self.cache
        goal, initial = env.goal, env.gaze
        memo = None
        if self.greedy is not None or self.deterministic and not self.own_step:
            memo = cache.memo_key(env, obs)
            known = cache.episodes.get(memo)
            if known is not None:  # the same trial from the same observation, and no tie on the way
                return Episode(label.state, label.persons, label.decided_by, goal, initial, *known)
            ties = cache.tie_decisions
        first, success, steps, ret, stats = self.play(obs)
        conf = margin = cert = None
        if stats:
            conf, margin, cert = (mean_as_numpy(col) for col in zip(*stats))
        if memo is not None and cache.tie_decisions == ties:
            cache.episodes[memo] = (first, success, steps, ret, conf, margin, cert)
        return Episode(label.state, label.persons, label.decided_by, goal, initial, first, success, steps, ret, conf,
                       margin, cert)

    def play(self, obs: np.ndarray) -> Outcome:
        """One episode from ``obs`` (the env just reset to it): first action, success, steps,
        return, and each decision's confidences (none for a policy without Q-values)."""
        env, flags = self.env, self.flags
        gaze = env.gaze
        base = obs.copy()
        base[flags[gaze]] = 0.0
        if self.greedy is not None and not self.own_step and not base[flags].any():
            # the decisions along this scene's gazes, shared by every episode that sees it
            key = base.tobytes()
            walk = self.cache.walks.get(key)
            if walk is None:
                walk = self.cache.walks[key] = [None] * env.n_actions
            return self._walk(env.trial, gaze, base, walk)
        return self._through_step(obs)

    def _walk(self, trial: Any, gaze: int, base: np.ndarray, walk: list[Decision | None]) -> Outcome:
        """The episode as a walk over the trial's gazes: each decision is its gaze's in ``walk``
        (made on the first visit), each reward the env's (kept per trial), the end GazeEnv.step's
        (the goal, or ``t_max`` decisions); tested equal to playing through the env's step."""
        env, cache, greedy, flags = self.env, self.cache, self.greedy, self.flags
        assert greedy is not None
        goal, t_max, n = trial.goal, env.t_max, env.n_actions
        rewards = cache.rewards_of(env, trial)
        first, ret, steps = -1, 0.0, 0
        stats: list[tuple[float, float, float]] = []
        while True:
            decision = walk[gaze]
            if decision is None:
                obs = base.copy()
                obs[flags[gaze]] = 1.0
                decision = walk[gaze] = cache.decision(self.policy, obs)
            if decision.tied:
                cache.tie_decisions += 1
                action = int(greedy(decision.q))
                if not 0 <= action < n:
                    raise ValueError(f"action: must be 0..{n - 1} (got {action!r})")
            else:
                action = decision.action
            conf = decision.scores.get(action)
            stats.append(conf if conf is not None else cache.scores(decision, action))
            if first < 0:
                first = action
            key = gaze * n + action
            reward = rewards.get(key)
            if reward is None:
                reward = rewards[key] = env.reward(trial, gaze, action)
            if type(reward) is float:  # the scalar env's reward; np.ndim costs more than the rest of the step
                ret += reward
            else:
                ret += float(np.sum(reward)) if np.ndim(reward) else float(reward)
            steps += 1
            if action == goal:
                return first, True, steps, ret, stats
            if steps >= t_max:
                return first, False, steps, ret, stats
            gaze = action

    def _through_step(self, obs: np.ndarray) -> Outcome:
        """The episode through ``env.step`` (a baseline's act reads every observation; an env
        with a step of its own)."""
        env, cache, policy, greedy = self.env, self.cache, self.policy, self.greedy
        first, ret, steps = -1, 0.0, 0
        stats: list[tuple[float, float, float]] = []
        acts = cache.actions if self.deterministic else None
        while True:
            if acts is not None:
                key = obs.tobytes()
                action = acts.get(key, -1)
                if action < 0:
                    action = acts[key] = int(policy.act(obs))
            elif not self.q_policy:
                action = int(policy.act(obs))
            else:
                decision = cache.decision(policy, obs)
                if decision.tied:
                    cache.tie_decisions += 1
                if greedy is None:  # Q-values without greedy: act decides
                    action = int(policy.act(obs))
                else:
                    action = int(greedy(decision.q)) if decision.tied else decision.action
                stats.append(cache.scores(decision, action))
            if first < 0:
                first = action
            obs, reward, terminated, truncated, _ = env.step(action)
            if type(reward) is float:
                ret += reward
            else:
                ret += float(np.sum(reward)) if np.ndim(reward) else float(reward)
            steps += 1
            if terminated or truncated:
                return first, bool(terminated), steps, ret, stats


class _CompiledRun:
    """:meth:`EpisodeRunner.run` for a greedy policy, its walks compiled (docs/design.md#compiled-walks).

    The resets are the env's, in order; each episode's walk row is its trial and the reset's
    observation without its gaze flag. Before the walks are played, the decisions they are sure
    to meet are made in Python (the one at each initial gaze, and from each the untied action's
    gaze, short of the goal); :func:`walk_kernel.play_walks` plays them, and stops where a draw
    leads to a gaze not decided yet: that decision is made and the episode played again from its
    start (its draws too). Then the env's rewards of the steps taken are asked and added in order."""

    def __init__(self, runner: EpisodeRunner) -> None:
        self.runner, self.env, self.cache = runner, runner.env, runner.cache
        self.n = n = self.env.n_actions
        self.arrays = self.cache.arrays.get(n) or self.cache.arrays.setdefault(n, DecisionArrays(n))
        self.rng = tie_generator(runner.policy)
        self.rows: dict[tuple[int, bytes], int] = {}
        self.info: list[tuple[Any, np.ndarray, list[Decision | None], np.ndarray]] = []  # trial, base, walk, rewards
        self.walk = np.full((64, n), -1, dtype=np.int64)  # row, gaze -> decision index
        self.expanded = bytearray()  # row * n + gaze: its decision and its successors' are made
        self.labels: list[Label] = []  # the episodes to play: label, goal, row, initial gaze
        self.goals: list[int] = []
        self.ep_rows: list[int] = []
        self.ep_gazes: list[int] = []

    def run(self, labels: Sequence[Label], passes: int, progress: Callable[[int], None] | None) -> list[Episode]:
        env = self.env
        episodes: list[Episode] = []
        seen: dict[tuple[int, Any], int] = {}  # (trial, reset's observation or initial gaze) -> row
        reset, options = env.reset, [{"index": k} for k in range(len(labels))]
        # a noise-free GazeEnv's reset observation is its trial's base_obs with the gaze flag: the
        # reset's draws alone (begin_trial), no observation copies or info dict per episode
        plain = type(env).reset is GazeEnv.reset and type(env).begin_trial is GazeEnv.begin_trial
        begin: Callable[..., Any] | None = env.begin_trial if plain and env.noise.is_zero else None  # never None then
        ep_labels, goals, ep_rows, ep_gazes = self.labels, self.goals, self.ep_rows, self.ep_gazes
        for _ in range(passes):
            for k, label in enumerate(labels):
                if begin is not None:
                    trial = begin(options=options[k])
                    gaze = env.gaze
                    r = seen.get((id(trial), gaze), -1)  # this trial from this initial gaze before
                    if r < 0:
                        obs = trial.base_obs.copy()
                        obs[self.runner.flags[gaze]] = 1.0
                else:
                    obs, _ = reset(options=options[k])
                    trial, gaze = env.trial, env.gaze
                    r = seen.get((id(trial), obs.tobytes()), -1)  # this trial from this observation before
                if r < 0:
                    r = self.row_of(trial, obs, gaze)
                    if r < 0:  # not a walk: played through the env's step, in its turn
                        self.flush(episodes, progress)
                        if begin is not None:  # the reset's observation in the env (no draws: index and gaze given)
                            obs, _ = reset(options={"index": k, "gaze": gaze})
                        episodes.append(self.runner.episode(label, obs))
                        if progress is not None:
                            progress(1)
                        continue
                    seen[(id(trial), gaze) if begin is not None else (id(trial), obs.tobytes())] = r
                ep_labels.append(label)
                goals.append(trial.goal)
                ep_rows.append(r)
                ep_gazes.append(gaze)
        self.flush(episodes, progress)
        if begin is not None and labels:  # the env as the last reset left it, its observation too (no draws)
            reset(options={"index": len(labels) - 1, "gaze": env.gaze})
        return episodes

    def row_of(self, trial: Any, obs: np.ndarray, gaze: int) -> int:
        """The walk row of ``trial`` from a reset's ``obs`` at ``gaze`` (-1: not a walk)."""
        flags, n = self.runner.flags, self.n
        base = obs.copy()
        base[flags[gaze]] = 0.0
        if base[flags].any():
            return -1
        key = (id(trial), base.tobytes())
        r = self.rows.get(key)
        if r is None:
            r = self.rows[key] = len(self.info)
            walk = self.cache.walks.get(key[1])
            if walk is None:
                walk = self.cache.walks[key[1]] = [None] * n
            self.info.append((trial, base, walk, self.cache.reward_row(self.env, trial)))
            if r == self.walk.shape[0]:
                self.walk = np.concatenate([self.walk, np.full_like(self.walk, -1)])
            self.expanded.extend(bytes(n))
        return r

    def expand(self, r: int, gaze: int) -> None:
        """Make the decisions of row ``r`` at ``gaze`` and along its untied actions."""
        cache, policy, flags, n, walk_ids = self.cache, self.runner.policy, self.runner.flags, self.n, self.walk
        trial, base, walk, _ = self.info[r]
        goal = trial.goal
        self.expanded[r * n + gaze] = 1
        todo = [gaze]
        while todo:
            g = todo.pop()
            d = walk[g]
            if d is None:
                obs = base.copy()
                obs[flags[g]] = 1.0
                d = walk[g] = cache.decision(policy, obs)
            if d.index < 0:
                d.index = self.add(d)
            walk_ids[r, g] = d.index
            # an untied action's gaze is the walk's next (a tie's: made when a draw goes there)
            s = d.action
            if not d.tied and s != goal and not self.expanded[r * n + s]:
                self.expanded[r * n + s] = 1
                todo.append(s)

    def add(self, d: Decision) -> int:
        """``d`` into the decision arrays: its action or tied actions, every action's confidences."""
        n, q = self.n, d.q
        if q.shape != (n,):
            raise ValueError(f"q_values: must give {n} values (got shape {q.shape})")
        if d.tied:
            values = q.tolist()
            best = values[int(q.argmax())]
            d.ties = tuple(i for i, v in enumerate(values) if v == best)  # greedy_random_ties's candidates
        elif not 0 <= d.action < n:
            raise ValueError(f"action: must be 0..{n - 1} (got {d.action!r})")
        return self.arrays.add(d.tied, d.action, d.ties, q)  # its confidences at the next commit

    def flush(self, episodes: list[Episode], progress: Callable[[int], None] | None) -> None:
        """Play the pending episodes and append them to ``episodes``."""
        n, env, expanded = self.n, self.env, self.expanded
        if not self.labels:
            return
        E, t_max = len(self.labels), env.t_max
        ep_row = np.array(self.ep_rows, dtype=np.int64)
        ep_gaze = np.array(self.ep_gazes, dtype=np.int64)
        for r, g in zip(self.ep_rows, self.ep_gazes):
            if not expanded[r * n + g]:
                self.expand(r, g)
        # numba's start-up (~0.6 s, once a process) is paid by the processes that score a policy
        from rlbam.agents.tabular_kernel import pack_generator, unpack_generator
        from rlbam.learning import walk_kernel

        row_goal = np.array([info[0].goal for info in self.info], dtype=np.int64)
        gen = pack_generator(self.rng) if self.rng is not None else np.zeros(6, dtype=np.uint64)
        gen0, st = np.zeros_like(gen), np.zeros(1, dtype=np.int64)
        out = np.zeros((E, 7), dtype=np.float64)
        stats = np.zeros((3, t_max), dtype=np.float64)
        step_key = np.zeros(E * t_max, dtype=np.int64)
        in_python: dict[int, tuple] = {}
        e = 0
        try:
            while True:
                a = self.arrays
                a.commit()
                status, e, r, g = walk_kernel.play_walks(
                    e, ep_row, ep_gaze, row_goal, self.walk, a.tied, a.action, a.n_ties, a.ties, a.p, a.margin,
                    a.cert, t_max, self.rng is not None, gen, gen0, st, out, stats, step_key)
                if status == walk_kernel.DONE:
                    break
                if status == walk_kernel.NEED_DECISION:
                    self.expand(r, g)
                else:  # a tie greedy draws in Python: this episode is the Python walk's
                    trial, base, walk, _ = self.info[int(ep_row[e])]
                    first, success, steps, ret, scores = self.runner._walk(trial, int(ep_gaze[e]), base, walk)
                    in_python[e] = (first, success, steps, ret, *(mean_as_numpy(col) for col in zip(*scores)))
                    e += 1
        finally:
            if self.rng is not None:
                unpack_generator(gen, self.rng)  # the state the draws leave it in
        rets = self.returns(out, int(st[0]), step_key)
        firsts, steps_of = out[:, 0].astype(np.int64).tolist(), out[:, 2].astype(np.int64).tolist()
        successes, rest = (out[:, 1] == 1.0).tolist(), out[:, 4:].tolist()
        for e, (label, goal, initial, first, success, steps, ret, (conf, margin, cert)) in enumerate(zip(
                self.labels, self.goals, self.ep_gazes, firsts, successes, steps_of, rets.tolist(), rest)):
            if in_python and e in in_python:
                first, success, steps, ret, conf, margin, cert = in_python[e]
            episodes.append(Episode(label.state, label.persons, label.decided_by, goal, initial, first, success, steps,
                                    ret, conf, margin, cert))
            if progress is not None:
                progress(1)
        for pending in (self.labels, self.goals, self.ep_rows, self.ep_gazes):
            pending.clear()

    def returns(self, out: np.ndarray, used: int, step_key: np.ndarray) -> np.ndarray:
        """Each walk's return: the env's reward of each step taken (kept per trial), added in order."""
        from rlbam.learning.walk_kernel import sum_returns

        env, n = self.env, self.n
        keys = step_key[:used]
        rows, steps = np.divmod(keys, n * n)
        values = np.stack([info[3] for info in self.info])[rows, steps]
        missing = np.isnan(values)
        if missing.any():  # the steps taken for the first time: their rewards asked of the env
            for k in np.unique(keys[missing]).tolist():
                r, step = divmod(k, n * n)
                trial, _, _, row = self.info[r]
                reward = env.reward(trial, *divmod(step, n))
                # the Python walk's float of the reward
                row[step] = reward if type(reward) is float else float(np.sum(reward)) if np.ndim(reward) else float(reward)
            values[missing] = np.stack([info[3] for info in self.info])[rows[missing], steps[missing]]
        rets = np.zeros(out.shape[0], dtype=np.float64)
        sum_returns(out[:, 3].astype(np.int64), out[:, 2].astype(np.int64), values, rets)
        return rets


def play(policy: Policy, env: GazeEnv, obs: np.ndarray, cache: DecisionCache | None = None) -> Outcome:
    """Play one episode of ``env`` (just reset to ``obs``) greedily: first action, success,
    steps, return, and each decision's confidences (none for a policy without Q-values).

    ``cache`` may be shared by every episode of one evaluation of one policy (default: this
    episode's own).
    """
    return EpisodeRunner(policy, env, cache).play(obs)


def play_episode(label: Label, env: GazeEnv, obs: np.ndarray, policy: Policy,
                 cache: DecisionCache | None = None) -> Episode:
    """One greedy episode of ``env`` (just reset to ``obs``) as an :class:`Episode` under ``label``."""
    return EpisodeRunner(policy, env, cache).episode(label, obs)


def run_episodes(policy: Policy, env: GazeEnv, labels: Sequence[Label], *, passes: int = 1, seed: int = 0,
                 cache: DecisionCache | None = None, progress: Callable[[int], None] | None = None) -> list[Episode]:
    """``passes`` greedy episodes on each of the first ``len(labels)`` trials of ``env`` (trial
    ``k`` under ``labels[k]``), pass after pass; the env is reset with ``seed`` first, so the
    same seed gives the same initial gazes (and every policy scored alike meets the same ones).

    ``cache``: one :class:`DecisionCache` for every set of one evaluation of one policy
    (default: this call's own).
    """
    return EpisodeRunner(policy, env, cache).run(labels, passes=passes, seed=seed, progress=progress)


def scene_labels(env: GazeEnv, name: str = "scene") -> list[Label]:
    """A label per trial of ``env`` from its scene: ``{name}-{k}``, the person bucket, and
    the factor that decided its target under the env's profile."""
    from rlbam.world.data import person_bucket
    from rlbam.world.saliency import deciding_factor

    return [Label(f"{name}-{k}", person_bucket(len(t.scene.persons)), deciding_factor(t.scene, env.profile))
            for k, t in enumerate(env.trials)]


def count_labels(env: GazeEnv, name: str) -> list[Label]:
    """A label per trial of ``env``: ``{name}-{k}``, its person count (crowds are counted, not
    bucketed) and ``decided_by`` ``"-"``."""
    return [Label(f"{name}-{k}", str(len(t.scene.persons)), "-") for k, t in enumerate(env.trials)]


__all__ = ["COMPILED_MAX_STEPS", "Decision", "DecisionCache", "Episode", "EpisodeRunner", "Label", "count_labels",
           "mean_as_numpy", "play", "play_episode", "run_episodes", "scene_labels"]
