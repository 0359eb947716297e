"""Exploration schedules: epsilon decay (EPS), the bio-inspired habituation mechanism (HAB) and
adaptive habituation (AHAB, the paper's future work).

Both are independent of any learner. The training loop asks for :attr:`Exploration.epsilon`
before every action and reports what happened::

    exploration.begin_episode()
    steps = 0
    while True:
        action = agent.select(obs, exploration.epsilon)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        exploration.after_step(steps, goal_reached=terminated)
        if terminated or truncated:
            break
    exploration.end_episode(goal_reached=terminated)

**EPS** (docs/design.md#habituation): ``epsilon <- max(minimum, epsilon * decay)`` after every episode.

**HAB** (paper, Algorithm 1), in the paper's words:

* *habituation* -- the normal multiplicative decay of the exploration rate after an episode;
* *dishabituation* -- when an episode runs past the threshold tau (``steps > tau``) without
  reaching the goal, the agent is taken to be stuck and epsilon is reset to full exploration
  (1.0) for the rest of the episode;
* *spontaneous recovery* -- after an episode that reached the goal following a
  dishabituation, epsilon returns to the value saved before the reset (eps_prev).

Algorithm 1 taken literally has two flaws that docs/design.md#habituation corrects (``literal=False``, the
default):

(a) line 10 overwrites eps_prev on *every* step past tau, so from the second such step on
    eps_prev = 1.0 and spontaneous recovery "restores" 1.0 -- the corrected version saves
    eps_prev at the first dishabituation of an episode only;
(b) an episode that dishabituates and then fails (truncates) falls to line 17 and decays
    from the reset value, 1.0 x 0.995 -- the corrected version continues from
    ``max(minimum, eps_prev * decay)``, i.e. as if the reset had not happened.

With ``literal=True`` Algorithm 1's lines are followed exactly, and a dishabituation reset
fires (and is counted) on every step past tau; in the corrected version the first one of an
episode is the only one (the later ones would change nothing: epsilon is already 1.0 and
eps_prev is kept).

**AHAB** (paper, Sec. VI.B and VII: "making it adaptive"; docs/design.md#adaptive-habituation)
is HAB -- habituation, dishabituation and spontaneous recovery exactly as above, lines 9-17 --
with the threshold of line 9 following the learner's own task instead of a constant:

* tau starts at the paper's value (``tau``, 10; Algorithm 1, line 1);
* after every episode that reaches the goal *without* a dishabituation reset, its length
  joins a window of the last ``window`` such episodes (the habituated policy's own successes;
  an episode rescued by a reset is as long as its random walk, not as the task);
* once the window is full, tau for the next episode is
  ``clamp(ceil(multiplier x percentile_q(window)), tau_min, tau_max)``, the q-th percentile
  taken as an observed length (numpy's ``method="higher"``), so the same episodes always give
  the same tau.

A learner whose successful episodes are short (DQL: 2-3 steps) keeps tau at ``tau_min`` (the
paper's 10); one whose successful episodes legitimately take longer (MOL) sees tau rise, up to
``tau_max``, below the env's truncation (``t_max`` 50) so that a stuck episode is still caught.
Successes are censored at tau (a longer episode has already been reset), so the multiplier
above 1 is what lets tau climb while successes crowd against it; it stops where the q-th
percentile sits below tau / multiplier.

Records (docs/design.md#metrics): :attr:`~Exploration.epsilons` (epsilon at the start of each episode),
:attr:`~Exploration.resets_per_episode`, :attr:`~Exploration.reset_episodes` (episodes with
at least one reset -- the paper's "resets per run", Table III),
:attr:`~Exploration.total_resets` and :attr:`~Exploration.thresholds` (tau in force in each
episode).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rlbam.files.checks import check_bool, check_int, check_number

MODES: tuple[str, ...] = ("eps", "hab", "ahab")
#: The settings only adaptive habituation reads (left out of other modes' run configs, so
#: adding them changed no EPS or HAB run's config hash).
ADAPTIVE_FIELDS: tuple[str, ...] = ("tau_min", "tau_max", "percentile", "multiplier", "window")
#: Dishabituation restores full exploration (Algorithm 1, line 10).
DISHABITUATION_EPSILON = 1.0


@dataclass
class ExplorationConfig:
    """How the exploration rate evolves (Algorithm 1; docs/design.md#habituation; defaults are the paper's).

    Attributes:
        mode: ``"eps"`` (epsilon decay), ``"hab"`` (habituation, Algorithm 1) or ``"ahab"``
            (adaptive habituation: Algorithm 1 with an adaptive tau).
        start: epsilon of the first episode.
        minimum: the floor epsilon never decays below (epsilon_min).
        decay: multiplicative decay per episode (delta).
        tau: habituation threshold in steps per episode; dishabituation when ``steps > tau``.
            Under ``ahab`` the threshold of the first episodes (until the window is full).
        literal: follow Algorithm 1's pseudo-code exactly instead of the corrections of docs/design.md#habituation.
        tau_min: ``ahab``: the lowest tau (default: the paper's 10).
        tau_max: ``ahab``: the highest tau (default 40: the paper's suggested 30-50, below the
            env's truncation at 50 steps so a stuck episode is still reset).
        percentile: ``ahab``: the percentile (0-100] of the window's lengths tau follows.
        multiplier: ``ahab``: tau = multiplier x that percentile (>= 1: tau never sits below
            the lengths it follows).
        window: ``ahab``: how many recent successful, reset-free episodes the percentile is
            taken over (tau adapts once the window is full).
    """

    mode: str = "eps"
    start: float = 1.0
    minimum: float = 0.01
    decay: float = 0.995
    tau: int = 10
    literal: bool = False
    tau_min: int = 10
    tau_max: int = 40
    percentile: float = 95.0
    multiplier: float = 1.5
    window: int = 100

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)} (got {self.mode!r})")
        for name in ("start", "minimum", "decay"):
            setattr(self, name, float(check_number(name, getattr(self, name), finite=True)))
        if not 0.0 <= self.minimum <= 1.0:
            raise ValueError(f"minimum: must be in [0, 1] (got {self.minimum!r})")
        if not self.minimum <= self.start <= 1.0:
            raise ValueError(f"start: must be in [minimum={self.minimum!r}, 1] (got {self.start!r})")
        if not 0.0 < self.decay <= 1.0:
            raise ValueError(f"decay: must be in (0, 1] (got {self.decay!r})")
        check_int("tau", self.tau, 0)
        check_bool("literal", self.literal)
        for name, lo in (("tau_min", 0), ("tau_max", 0), ("window", 1)):
            check_int(name, getattr(self, name), lo)
        for name in ("percentile", "multiplier"):
            setattr(self, name, float(check_number(name, getattr(self, name), finite=True)))
        if not 0.0 < self.percentile <= 100.0:
            raise ValueError(f"percentile: must be in (0, 100] (got {self.percentile!r})")
        if self.multiplier < 1.0:
            raise ValueError(f"multiplier: must be >= 1 (got {self.multiplier!r})")
        if self.tau_max < self.tau_min:
            raise ValueError(f"tau_max: must be >= tau_min={self.tau_min!r} (got {self.tau_max!r})")
        if self.mode == "ahab" and not self.tau_min <= self.tau <= self.tau_max:
            raise ValueError(f"tau: the starting threshold of ahab must be in [tau_min={self.tau_min!r}, "
                             f"tau_max={self.tau_max!r}] (got {self.tau!r})")

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain data; the adaptive ones only under ``ahab`` (see ADAPTIVE_FIELDS)."""
        data = asdict(self)
        if self.mode != "ahab":
            for name in ADAPTIVE_FIELDS:
                data.pop(name)
        return data


class Exploration:
    """The common base: epsilon in force, the per-episode protocol, the records.

    Subclasses implement :meth:`_dishabituate` (what happens on a step past the threshold)
    and :meth:`_next_epsilon` (epsilon for the next episode).
    """

    def __init__(self, config: ExplorationConfig | None = None) -> None:
        self.config = config or ExplorationConfig()
        #: The epsilon in force for the next action.
        self.epsilon: float = self.config.start
        #: Epsilon at the start of each episode, one entry per episode begun.
        self.epsilons: list[float] = []
        #: Dishabituation resets fired in each episode (0 for every EPS episode).
        self.resets_per_episode: list[int] = []
        #: The threshold tau in force in each episode begun (EPS: the unused ``config.tau``).
        self.thresholds: list[int] = []
        self._in_episode = False
        self._steps = 0
        self._resets = 0  # resets in the current episode

    # -- records ---------------------------------------------------------------------------
    @property
    def reset_episodes(self) -> int:
        """Episodes with at least one dishabituation reset (the paper's "resets per run")."""
        return sum(1 for n in self.resets_per_episode if n > 0)

    @property
    def total_resets(self) -> int:
        """All dishabituation resets fired (with ``literal=True``, one per step past tau)."""
        return sum(self.resets_per_episode)

    @property
    def episodes(self) -> int:
        """Episodes begun so far."""
        return len(self.epsilons)

    def threshold(self) -> int:
        """The habituation threshold tau for the current episode.

        A fixed ``config.tau`` here; :class:`AdaptiveHabituation` adapts it between episodes
        (it is read on every step, and never changes within an episode).
        """
        return self.config.tau

    # -- the per-episode protocol ----------------------------------------------------------
    def begin_episode(self) -> None:
        """Start an episode (Algorithm 1, line 4: steps <- 0, reset occurred <- False)."""
        if self._in_episode:
            raise RuntimeError("begin_episode: the previous episode was not ended (call end_episode first)")
        self._in_episode = True
        self._steps = 0
        self._resets = 0
        self.epsilons.append(self.epsilon)
        self.thresholds.append(self.threshold())

    def after_step(self, steps: int, goal_reached: bool) -> None:
        """Report an env step: ``steps`` taken so far in this episode, and whether it hit the goal.

        Dishabituation (Algorithm 1, line 9): ``steps > tau`` and the goal not reached.
        """
        if not self._in_episode:
            raise RuntimeError("after_step: no episode in progress (call begin_episode first)")
        if type(steps) is not int or steps < 1:  # per env step: the checked call only to refuse
            check_int("steps", steps, 1)
        self._steps = steps
        if steps > self.threshold() and not goal_reached:
            if self._dishabituate():
                self._resets += 1

    def end_episode(self, goal_reached: bool) -> None:
        """End the episode (success or truncation) and set epsilon for the next one."""
        if not self._in_episode:
            raise RuntimeError("end_episode: no episode in progress (call begin_episode first)")
        self.epsilon = self._next_epsilon(bool(goal_reached), self._resets > 0)
        self._adapt(bool(goal_reached), self._resets > 0)
        self.resets_per_episode.append(self._resets)
        self._in_episode = False

    def _habituate(self, epsilon: float) -> float:
        """Habituation: the normal decay, floored at the minimum (Algorithm 1, line 17)."""
        return max(self.config.minimum, epsilon * self.config.decay)

    def _dishabituate(self) -> bool:
        """A step past the threshold without the goal; return True if a reset fired."""
        return False

    def _next_epsilon(self, goal_reached: bool, reset_occurred: bool) -> float:
        return self._habituate(self.epsilon)

    def _adapt(self, goal_reached: bool, reset_occurred: bool) -> None:
        """After an episode: update whatever the threshold depends on (nothing here)."""

    # -- checkpointing ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume, as plain JSON-serialisable Python."""
        return {
            "config": asdict(self.config),
            "epsilon": self.epsilon,
            "epsilons": list(self.epsilons),
            "resets_per_episode": list(self.resets_per_episode),
            "thresholds": list(self.thresholds),
            "in_episode": self._in_episode,
            "steps": self._steps,
            "resets": self._resets,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output; the config must match this schedule's."""
        config = ExplorationConfig(**state["config"])
        if config != self.config:
            raise ValueError(f"config: the saved schedule's config {config!r} differs from {self.config!r}")
        self.epsilon = float(state["epsilon"])
        self.epsilons = [float(e) for e in state["epsilons"]]
        self.resets_per_episode = [int(n) for n in state["resets_per_episode"]]
        # older checkpoints hold no thresholds: every episode ran at the fixed tau
        self.thresholds = [int(t) for t in state.get("thresholds", [self.config.tau] * len(self.epsilons))]
        if len(self.epsilons) != len(self.resets_per_episode) + int(bool(state["in_episode"])):
            raise ValueError("epsilons: one entry per episode begun expected, inconsistent with resets_per_episode")
        self._in_episode = bool(state["in_episode"])
        self._steps = int(state["steps"])
        self._resets = int(state["resets"])

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> Exploration:
        """A schedule of the saved kind, restored (``make_exploration`` + ``load_state_dict``)."""
        schedule = make_exploration(ExplorationConfig(**state["config"]))
        schedule.load_state_dict(state)
        return schedule

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(epsilon={self.epsilon:.4g}, episodes={self.episodes}, "
            f"reset_episodes={self.reset_episodes})"
        )


class EpsilonDecay(Exploration):
    """EPS: epsilon <- max(minimum, epsilon x decay) after every episode; never a reset."""

    def __init__(self, config: ExplorationConfig | None = None) -> None:
        config = config or ExplorationConfig(mode="eps")
        if config.mode != "eps":
            raise ValueError(f"mode: EpsilonDecay needs mode 'eps' (got {config.mode!r}); use make_exploration")
        super().__init__(config)


class Habituation(Exploration):
    """HAB: habituation, dishabituation and spontaneous recovery (paper, Algorithm 1).

    Corrected per docs/design.md#habituation unless ``config.literal``; see the module docstring.
    """

    MODE = "hab"

    def __init__(self, config: ExplorationConfig | None = None) -> None:
        config = config or ExplorationConfig(mode=self.MODE)
        if config.mode != self.MODE:
            raise ValueError(f"mode: {type(self).__name__} needs mode {self.MODE!r} (got {config.mode!r}); use make_exploration")
        super().__init__(config)
        #: epsilon saved at dishabituation, restored by spontaneous recovery (Algorithm 1, line 1).
        self.eps_prev: float = DISHABITUATION_EPSILON

    def _dishabituate(self) -> bool:
        if self.config.literal:
            # Line 10 as written: eps_prev <- eps on every step past tau (from the second such
            # step on, eps is already 1.0, so eps_prev becomes 1.0).
            self.eps_prev = self.epsilon
            self.epsilon = DISHABITUATION_EPSILON
            return True
        if self._resets > 0:
            return False  # already dishabituated this episode; keep the eps_prev saved then
        self.eps_prev = self.epsilon
        self.epsilon = DISHABITUATION_EPSILON
        return True

    def _next_epsilon(self, goal_reached: bool, reset_occurred: bool) -> float:
        if goal_reached and reset_occurred:
            return self.eps_prev  # spontaneous recovery (line 15)
        if reset_occurred and not self.config.literal:
            # Correction (b): a dishabituated episode that failed continues the habituation
            # from where it was before the reset, not from the reset value 1.0.
            return self._habituate(self.eps_prev)
        return self._habituate(self.epsilon)  # habituation (line 17)

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["eps_prev"] = self.eps_prev
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.eps_prev = float(state["eps_prev"])


class AdaptiveHabituation(Habituation):
    """AHAB: :class:`Habituation` whose threshold tau follows the learner's successful episodes.

    Dishabituation (line 9-11), spontaneous recovery (line 15) and habituation (line 17) are
    HAB's; only tau differs (module docstring; docs/design.md#adaptive-habituation).
    """

    MODE = "ahab"

    def __init__(self, config: ExplorationConfig | None = None) -> None:
        super().__init__(config)
        #: tau for the current (or next) episode; the paper's tau until the window is full.
        self.tau: int = self.config.tau
        #: lengths of the last ``window`` episodes that reached the goal without a reset.
        self.lengths: deque[int] = deque(maxlen=self.config.window)

    def threshold(self) -> int:
        return self.tau

    def _adapt(self, goal_reached: bool, reset_occurred: bool) -> None:
        if not goal_reached or reset_occurred:
            return  # only the habituated policy's own successes measure its task
        self.lengths.append(self._steps)
        if len(self.lengths) == self.config.window:
            self.tau = adaptive_threshold(self.lengths, self.config)

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["tau"] = self.tau
        state["lengths"] = list(self.lengths)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.tau = int(state["tau"])
        self.lengths = deque((int(n) for n in state["lengths"]), maxlen=self.config.window)


def adaptive_threshold(lengths: Iterable[int], config: ExplorationConfig) -> int:
    """AHAB's rule: clamp(ceil(multiplier x q-th percentile of ``lengths``), tau_min, tau_max)."""
    values = np.asarray(list(lengths), dtype=float)
    if values.size == 0:
        return config.tau
    # method="higher": the percentile is one of the observed lengths (no interpolation)
    level = float(np.percentile(values, config.percentile, method="higher"))
    # round first so that e.g. 1.5 x 10 is 15 exactly, never ceil(15.000000000000002) = 16
    tau = math.ceil(round(config.multiplier * level, 9))
    return int(min(config.tau_max, max(config.tau_min, tau)))


def make_exploration(config: ExplorationConfig | None = None) -> Exploration:
    """The schedule of ``config.mode``: :class:`EpsilonDecay`, :class:`Habituation` or
    :class:`AdaptiveHabituation`."""
    config = config or ExplorationConfig()
    if config.mode == "hab":
        return Habituation(config)
    if config.mode == "ahab":
        return AdaptiveHabituation(config)
    return EpsilonDecay(config)


__all__ = [
    "ADAPTIVE_FIELDS",
    "DISHABITUATION_EPSILON",
    "MODES",
    "AdaptiveHabituation",
    "EpsilonDecay",
    "Exploration",
    "ExplorationConfig",
    "Habituation",
    "adaptive_threshold",
    "make_exploration",
]
