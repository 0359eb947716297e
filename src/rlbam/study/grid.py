"""The study's grid: protocols x methods x modes x seeds, its scales, and its TOML config file.

``StudyConfig`` holds everything a study depends on; every run of the grid is a
:class:`~rlbam.files.run_store.RunSpec` whose config (training + evaluation + rlbam version) is
hashed, so a changed setting never reuses a result made under another.

A TOML file may set any of these (all optional; the command-line flags win)::

    [study]
    protocol = ["held-out"]  # or ["held-out", "seen", "held-out-2000"]: docs/design.md#study-protocols
    methods = ["dql", "vql", "mol"]
    modes = ["eps", "hab"]  # or ["eps", "hab", "ahab"]: docs/design.md#adaptive-habituation
    seeds = [0, 1, 2, 3, 4, 5, 6, 7, 8]
    tau_sweep = [10, 30, 50]  # fixed-tau HAB runs beside the grid (default none)
    sweep_methods = ["mol"]    # which methods the tau sweep trains
    episodes = 10000
    iterations = 20        # passes over the 51 test states at evaluation
    heldout = 1020         # fresh simulator frames for generalisation (0: skip)
    draws = 10             # K further draws of 51 scored beside the test set (0: skip)
    scene_pool = "stratified"  # or "pool-2000" (docs/design.md#training-scenes); held-out-2000 runs: pool-2000
    hard_scenes = {priority = 0.04, memory = 0.04, orientation = 0.04, distance = 0.04, object = 0.04}

    [env]                  # GazeEnv keyword arguments (mix_fraction, sim_frames, t_max, ...)
    [exploration]          # ExplorationConfig: tau, decay, minimum, literal, ...
    [dql]                  # DQLConfig: learning_rate, buffer_size, batch_size, ...
    [vql]                  # VQLConfig: alpha, gamma, ...
    [mol]                  # MOLConfig: alpha, weights (six, one per objective:
                           # docs/design.md#mols-objectives), ...

Each learner's table is its registry entry's ``section`` (``rlbam.agents.registry``), so a
learner registered later has its own table too.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rlbam.agents.registry import LEARNERS, STUDY_METHODS, grid_methods, learner_spec
from rlbam.files.checks import check_int, is_int
from rlbam.learning.exploration import MODES
from rlbam.files.run_store import RunSpec
from rlbam.learning.train_config import PROTOCOLS as TRAIN_PROTOCOLS

#: The grid's default methods: the registry's study methods (the paper's three). Any learner of
#: :func:`~rlbam.agents.registry.grid_methods` may be a row too.
METHODS: tuple[str, ...] = STUDY_METHODS
#: The paper's two modes, the default grid (54 runs); MODES adds ``ahab``.
PAPER_MODES: tuple[str, ...] = ("eps", "hab")
PROTOCOLS: tuple[str, ...] = tuple(TRAIN_PROTOCOLS)  # the study protocols, the first the default
#: The tables of a study that are not a learner's.
BASE_SECTIONS: tuple[str, ...] = ("env", "exploration")


def sections() -> tuple[str, ...]:
    """Every table of a study file: env, exploration, and each grid learner's section."""
    return BASE_SECTIONS + tuple(dict.fromkeys(LEARNERS[m].section for m in grid_methods()))


def _paper_sections() -> tuple[str, ...]:
    """The learner tables ``study.json`` always lists (the paper's methods'), then any other set."""
    return tuple(LEARNERS[m].section for m in STUDY_METHODS)


@dataclass
class StudyConfig:
    """The 3 methods x 2 modes x 9 seeds ablation of the paper, and what shapes each run.

    ``protocol`` lists the study protocols to run (each one the whole grid); the first is the
    report's main protocol. ``modes`` may add ``ahab`` (3 x 3 x 9 = 81 runs).

    ``tau_sweep`` adds fixed-threshold HAB runs of ``sweep_methods`` (the paper's "30-50 steps"
    for MOL, docs/design.md#adaptive-habituation): one per tau, seed and method, under the main
    protocol, named ``mol-hab-tau30-s0-...``. A tau equal to the grid's own (``exploration.tau``,
    10) is the grid's HAB run when ``hab`` is among the modes, so it is not trained twice.
    """

    protocol: tuple[str, ...] = ("held-out",)
    methods: tuple[str, ...] = METHODS
    modes: tuple[str, ...] = PAPER_MODES
    seeds: tuple[int, ...] = tuple(range(9))
    tau_sweep: tuple[int, ...] = ()
    sweep_methods: tuple[str, ...] = ("mol",)
    episodes: int = 10_000
    iterations: int = 20
    heldout: int = 1020
    #: training scenes of every run: None (each protocol's own) or "file" with ``env.scene_file``,
    #: a lab's scene file (docs/design.md#own-scenes)
    scenes: str | None = None
    #: the K further draws of 51 every run is scored on (docs/design.md#further-draws; 0: none)
    draws: int = 10
    #: training frames of every held-out and seen run (None: the protocol's, "stratified";
    #: held-out-2000 runs always train on "pool-2000"): docs/design.md#training-scenes
    scene_pool: str | None = None
    #: hard-rule scene shares of the stratified pool (empty: the defaults)
    hard_scenes: dict[str, Any] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)
    exploration: dict[str, Any] = field(default_factory=dict)
    #: each learner's settings by its section (``{"dql": {"learning_rate": ...}}``: the TOML tables
    #: [dql], [vql], [mol], ...; :meth:`to_dict` lists them as tables of their own)
    learners: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.protocol, str):
            self.protocol = (self.protocol,)
        self.protocol = tuple(self.protocol)
        self.methods = tuple(self.methods)
        self.modes = tuple(self.modes)
        self.seeds = tuple(int(s) for s in self.seeds)
        self.tau_sweep = tuple(self.tau_sweep)
        self.sweep_methods = tuple(self.sweep_methods)
        for name, allowed in (("protocol", PROTOCOLS), ("methods", grid_methods()), ("modes", MODES),
                              ("sweep_methods", grid_methods())):
            values = getattr(self, name)
            bad = [v for v in values if v not in allowed]
            if bad or not values:
                raise ValueError(f"{name}: must be a non-empty list of {', '.join(allowed)} (got {list(values)!r})")
            if len(set(values)) != len(values):
                raise ValueError(f"{name}: lists a value twice (got {list(values)!r})")
        if not self.seeds or any(s < 0 for s in self.seeds) or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds: must be distinct integers >= 0 (got {list(self.seeds)!r})")
        if not all(is_int(t) and t >= 0 for t in self.tau_sweep) or len(set(self.tau_sweep)) != len(self.tau_sweep):
            raise ValueError(f"tau_sweep: must be distinct integers >= 0 (got {list(self.tau_sweep)!r})")
        for name, lo in (("episodes", 1), ("iterations", 1), ("heldout", 0)):
            check_int(name, getattr(self, name), lo=lo)
        from rlbam.world.data.draws import K
        from rlbam.world.training_scenes import check_hard_shares, check_pool

        check_int("draws", self.draws, lo=0, hi=K, expected=f"an integer 0..{K} (the shipped draws)")
        if self.scene_pool is not None:
            check_pool(self.scene_pool)
        if not isinstance(self.hard_scenes, dict):
            raise ValueError(f"hard_scenes: must be a table of shares per rule (got {self.hard_scenes!r})")
        if self.hard_scenes:
            check_hard_shares(self.hard_scenes)
        for name in BASE_SECTIONS:
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name}: must be a table of settings (got {getattr(self, name)!r})")
        if not isinstance(self.learners, dict):
            raise ValueError(f"learners: must be a table of learner tables (got {self.learners!r})")
        for name, table in self.learners.items():
            if name not in sections():
                raise ValueError(f"[{name}]: no learner has this table; expected one of {', '.join(sections()[2:])}")
            if not isinstance(table, dict):
                raise ValueError(f"{name}: must be a table of settings (got {table!r})")
        self.learners = {name: dict(table) for name, table in self.learners.items() if table}  # empty: the defaults

    def learner_settings(self, method: str) -> dict[str, Any]:
        """The study's settings of ``method``'s learner (its table; empty if none)."""
        return dict(self.learners.get(learner_spec(method).section, {}))

    # -- the grid ---------------------------------------------------------------------------
    def train_config(self, method: str, mode: str, seed: int, protocol: str = "held-out",
                     tau: int | None = None) -> Any:
        from rlbam.learning.training import TrainConfig

        exploration = dict(self.exploration)
        if tau is not None:
            exploration["tau"] = tau
        return TrainConfig(
            method=method,
            mode=mode,
            seed=seed,
            episodes=self.episodes,
            protocol=protocol,
            scenes=self.scenes,
            # held-out-2000 is the earlier pool by definition; every other protocol takes the study's
            scene_pool=None if protocol == "held-out-2000" else self.scene_pool,
            hard_scenes=(dict(self.hard_scenes) or None)
            if protocol != "held-out-2000" and (self.scene_pool or "stratified") == "stratified" else None,
            agent=self.learner_settings(method) or None,
            exploration=exploration or None,  # type: ignore[arg-type]  # a dict: TrainConfig.__post_init__ builds the ExplorationConfig
            env=dict(self.env),
        )

    def sweep_taus(self) -> tuple[int, ...]:
        """The tau sweep's values that need runs of their own (the grid's tau is its HAB runs)."""
        grid_tau = int(self.exploration.get("tau", 10))
        return tuple(t for t in self.tau_sweep if not ("hab" in self.modes and t == grid_tau))

    def _spec(self, method: str, mode: str, seed: int, protocol: str, tau: int | None = None) -> RunSpec:
        train = self.train_config(method, mode, seed, protocol, tau).to_dict()
        return RunSpec.of(train, iterations=self.iterations, heldout=self.heldout, stress=True, draws=self.draws,
                          variant="" if tau is None else f"tau{tau}")

    def specs(self) -> list[RunSpec]:
        """Every run of the grid, DQL first (the longest runs start first), then the tau sweep's."""
        out = []
        for method in self.methods:
            for protocol in self.protocol:
                for mode in self.modes:
                    for seed in self.seeds:
                        out.append(self._spec(method, mode, seed, protocol))
        for method in self.sweep_methods:
            if method not in self.methods:
                continue
            for tau in self.sweep_taus():
                for seed in self.seeds:
                    out.append(self._spec(method, "hab", seed, self.protocol[0], tau))
        return out

    def to_dict(self) -> dict[str, Any]:
        """The settings as ``study.json`` holds them: a learner's table under its section's name
        (the paper's three always, then any other given)."""
        data = asdict(self)
        for key in ("protocol", "methods", "modes", "seeds", "tau_sweep", "sweep_methods"):
            data[key] = list(data[key])
        learners = data.pop("learners")
        for section in dict.fromkeys(_paper_sections() + tuple(learners)):
            data[section] = dict(learners.get(section, {}))
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StudyConfig:
        """A study from :meth:`to_dict`'s layout (or a TOML file's, flattened): the learner tables
        as top-level keys."""
        # every key and type checked against the fields first (docs/design.md#study-settings-checked-up-front)
        from rlbam.study.settings_check import check_study_data

        checked = check_study_data(data, cls, sections())
        learners = {name: checked.pop(name) for name in sections()[len(BASE_SECTIONS):] if name in checked}
        return cls(**checked, learners=learners)


#: Named scales. ``paper`` is the paper's study; ``quick`` keeps every cell of the grid but
#: fewer seeds and episodes, so the whole pipeline runs to a report in about a minute.
SCALES: dict[str, dict[str, Any]] = {
    "paper": {},
    "quick": {"seeds": (0, 1, 2), "episodes": 1500, "iterations": 5, "heldout": 300},
}


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a study TOML file into StudyConfig keyword arguments (tables flattened)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None
    out: dict[str, Any] = dict(data.pop("study", {}))
    for section in sections():
        if section in data:
            out[section] = data.pop(section)
    if data:
        raise ValueError(f"{path}: unknown table [{sorted(data)[0]}]; expected [study] or one of {', '.join(sections())}")
    return out


def build_config(scale: str = "paper", toml: str | Path | None = None, **overrides: Any) -> StudyConfig:
    """Scale defaults, then the TOML file, then the command line's overrides (None = unset)."""
    if scale not in SCALES:
        raise ValueError(f"scale: must be one of {', '.join(SCALES)} (got {scale!r})")
    settings: dict[str, Any] = dict(SCALES[scale])
    if toml is not None:
        settings.update(load_toml(toml))
    settings.update({k: v for k, v in overrides.items() if v is not None})
    config = StudyConfig.from_dict(settings)
    from rlbam.study.settings_check import check_study_config

    check_study_config(config)  # every run's configs built once, and the memory they reserve
    return config
