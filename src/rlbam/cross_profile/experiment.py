"""Culture-specific saliency profiles compared (docs/design.md#culture-specific-profiles).

Per profile, the study runner trains and scores DQL (modes eps/hab, or one of them) into its own
resumable study directory, every run's env settings carrying that profile. The comparison then
asks two questions:

* where do the profiles' ground truths differ? The share of the 51 test states, of the stress
  set and of fresh simulator scenes per scenario whose EA argmax changes between each pair;
* how do the learned policies differ? Every trained policy is scored under its own ground truth
  and under every other profile's (the cross-profile matrix): the policy sees scenes as it was
  trained to (encoded with its own profile, as on the robot), the goal is the other profile's.

A TOML file may set (all optional; the command-line flags win)::

    [profiles]
    names = ["paper", "low-contact", "high-contact"]   # named profiles or profile .toml files
    scenario_scenes = 300  # fresh simulator scenes per scenario for the disagreement rates
    examples = 4           # example scenes drawn in the report

    [study]                # the study settings of each profile's DQL runs
    modes = ["hab"]
    seeds = [0, 1, 2]
    episodes = 10000
    iterations = 20
    heldout = 1020

    [env]                  # GazeEnv settings (not profile: [profiles] names sets it per study)
    [exploration]
    [dql]
"""

from __future__ import annotations

import re
import tempfile
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from itertools import combinations
from pathlib import Path
from typing import Any

from rlbam.files.checks import check_int
from rlbam.files.run_record import RunRecord
from rlbam.envs.gaze import GazeEnv
from rlbam.world.observation import encode_scene
from rlbam.world.profile_file import env_settings, resolve_profile, same_tables
from rlbam.world.saliency import PROFILE_NOTES, PROFILES, SaliencyProfile, get_profile, ground_truth
from rlbam.world.scene import TARGETS, Scene
from rlbam.study.grid import StudyConfig

DEFAULT_PROFILES: tuple[str, ...] = ("paper", "low-contact", "high-contact")
RESULTS_FILE = "profiles.json"
FORMAT = "rlbam-profiles/1"
#: What the cross-profile matrix holds: (test set, metric).
CROSS_METRICS: tuple[tuple[str, str], ...] = (
    ("test", "first_gaze_accuracy"), ("test", "success_rate"),
    ("stress", "first_gaze_accuracy"), ("fresh", "first_gaze_accuracy"))
_SET_NAMES = {"test": "51 test states", "stress": "stress set", "fresh": "fresh simulator scenes"}
#: Fresh scenes per scenario: streams of this length, one frame taken every _STRIDE frames.
_STREAM_SECONDS = 10.0
_STRIDE = 10
_SCENARIO_SEED = 5_000_011  # far from the training and held-out simulator seeds


@dataclass
class ProfilesStudyConfig:
    """Which profiles to compare, and the DQL study run under each."""

    profiles: tuple[str, ...] = DEFAULT_PROFILES
    modes: tuple[str, ...] = ("hab",)
    seeds: tuple[int, ...] = (0, 1, 2)
    episodes: int = 10_000
    iterations: int = 20
    heldout: int = 1020
    scenario_scenes: int = 300
    examples: int = 4
    env: dict[str, Any] = field(default_factory=dict)
    exploration: dict[str, Any] = field(default_factory=dict)
    dql: dict[str, Any] = field(default_factory=dict)
    #: where relative profile .toml paths are looked up (the config file's folder)
    base_dir: Path | None = None

    def __post_init__(self) -> None:
        self.profiles = tuple(self.profiles)
        self.modes = tuple(self.modes)
        self.seeds = tuple(int(s) for s in self.seeds)
        if len(self.profiles) < 2:
            raise ValueError(f"profiles: name at least two profiles to compare (got {list(self.profiles)!r})")
        for name in ("scenario_scenes", "examples"):
            check_int(name, getattr(self, name), lo=0)
        if "profile" in self.env:
            raise ValueError("env.profile: the profiles study sets each study's profile; list them in profiles instead")
        resolved = self.resolved()
        slugs = [slug(p.name) for p in resolved]
        if len(set(slugs)) != len(slugs):
            raise ValueError(f"profiles: the profiles' names must differ (got {[p.name for p in resolved]!r})")
        self.study_config(resolved[0])  # the study settings are checked once, here

    def resolved(self) -> list[SaliencyProfile]:
        out = []
        for name in self.profiles:
            value: Any = name
            if self.base_dir is not None and str(name).endswith(".toml") and not Path(name).is_absolute():
                candidate = self.base_dir / name
                value = candidate if candidate.is_file() else name
            try:
                out.append(resolve_profile(value))
            except ValueError as exc:
                raise ValueError(f"profiles: {exc}") from None
        return out

    def study_config(self, profile: SaliencyProfile) -> StudyConfig:
        """The DQL study of one profile: the profile in every run's env settings (and hash)."""
        return StudyConfig(methods=("dql",), modes=self.modes, seeds=self.seeds, episodes=self.episodes,
                           iterations=self.iterations, heldout=self.heldout,
                           env={**self.env, **env_settings(profile)}, exploration=dict(self.exploration),
                           learners={"dql": dict(self.dql)})

    def to_dict(self) -> dict[str, Any]:
        return {"profiles": list(self.profiles), "modes": list(self.modes), "seeds": list(self.seeds),
                "episodes": self.episodes, "iterations": self.iterations, "heldout": self.heldout,
                "scenario_scenes": self.scenario_scenes, "examples": self.examples,
                "env": dict(self.env), "exploration": dict(self.exploration), "dql": dict(self.dql)}


_STUDY_KEYS = ("modes", "seeds", "episodes", "iterations", "heldout")
_PROFILES_KEYS = {"names": "profiles", "scenario_scenes": "scenario_scenes", "examples": "examples"}
_TABLES = ("profiles", "study", "env", "exploration", "dql")


def load_config(path: str | Path | None = None, **overrides: Any) -> ProfilesStudyConfig:
    """The defaults, then the TOML file, then ``overrides`` (None = not given)."""
    settings: dict[str, Any] = {}
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"--config: no such file {path}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from None
        unknown = sorted(set(data) - set(_TABLES))
        if unknown:
            raise ValueError(f"{path}: unknown table [{unknown[0]}]; expected one of {', '.join(_TABLES)}")
        for table, keys in (("profiles", _PROFILES_KEYS), ("study", {k: k for k in _STUDY_KEYS})):
            given = data.get(table, {})
            bad = sorted(set(given) - set(keys))
            if bad:
                hint = " (the profiles study trains DQL only)" if bad[0] == "methods" else ""
                raise ValueError(f"{path}: {table}.{bad[0]}: unknown setting{hint}; expected one of {', '.join(keys)}")
            settings.update({keys[k]: v for k, v in given.items()})
        for table in ("env", "exploration", "dql"):
            if table in data:
                settings[table] = data[table]
        settings["base_dir"] = path.parent
    settings.update({k: v for k, v in overrides.items() if v is not None})
    known = {f.name for f in fields(ProfilesStudyConfig)}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown setting")
    return ProfilesStudyConfig(**settings)


def slug(name: str) -> str:
    """A profile's name as a directory name."""
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.") or "profile"


# ----------------------------------------------------------------------- ground truths


def scenario_scenes(scenario: str, n: int, seed: int = 0) -> list[Scene]:
    """``n`` fresh frames of one simulator scenario (streams of 10 s, one frame in ten), scored by
    nobody yet: the scenes are drawn with the paper's profile (their EAM follows the paper's cue
    table, which the named culture profiles keep)."""
    from rlbam.world.simulator import simulate

    out: list[Scene] = []
    k = 0
    while len(out) < n:
        stream = simulate(scenario, _STREAM_SECONDS, _SCENARIO_SEED + 1000 * seed + k)
        out.extend(stream[::_STRIDE][: n - len(out)])
        k += 1
    return out


def scene_sets(scenario_n: int, seed: int = 0) -> dict[str, list[tuple[str, Scene]]]:
    """The scenes the ground truths are compared on: ``test``, ``stress`` and one set per
    simulator scenario (``scenario:NAME``), each scene with a label."""
    from rlbam.world.data import load_test_states
    from rlbam.world.simulator import SCENARIOS

    sets: dict[str, list[tuple[str, Scene]]] = {
        name: [(s.id, s.scene) for s in load_test_states(name=name)] for name in ("test", "stress")}
    if scenario_n:
        for scenario in SCENARIOS:
            sets[f"scenario:{scenario}"] = [(f"{scenario}-{i}", s) for i, s in
                                            enumerate(scenario_scenes(scenario, scenario_n, seed))]
    return sets


def pairs(profiles: Sequence[SaliencyProfile]) -> list[tuple[SaliencyProfile, SaliencyProfile]]:
    return list(combinations(profiles, 2))


def disagreement(profiles: Sequence[SaliencyProfile], sets: Mapping[str, Sequence[tuple[str, Scene]]],
                 ) -> dict[str, Any]:
    """Per scene set and pair of profiles: how many scenes' EA argmax differs, and which."""
    out: dict[str, Any] = {}
    for set_name, scenes in sets.items():
        truths = {p.name: [ground_truth(s, p) for _, s in scenes] for p in profiles}
        rows = {}
        for a, b in pairs(profiles):
            differ = [label for (label, _), ga, gb in zip(scenes, truths[a.name], truths[b.name]) if ga != gb]
            rows[f"{a.name}|{b.name}"] = {"a": a.name, "b": b.name, "n": len(scenes), "differ": len(differ),
                                          "share": len(differ) / len(scenes) if scenes else None, "scenes": differ}
        out[set_name] = rows
    return out


def term_changes(scene: Scene, a: SaliencyProfile, b: SaliencyProfile) -> list[str]:
    """The persons whose proxemics P(d) or orientation O(theta) differ between two profiles."""
    out = []
    for p in scene.persons:
        za, zb = a.zone(p.distance), b.zone(p.distance)
        oa, ob = a.orientation_value(p.theta_deg), b.orientation_value(p.theta_deg)
        parts = []
        if za != zb:
            parts.append(f"{za} -> {zb} zone, P {a.proxemics[za]:g} -> {b.proxemics[zb]:g}")
        if oa != ob:
            parts.append(f"{a.orientation_level(p.theta_deg)}, O {oa:g} -> {ob:g}")
        if parts:
            out.append(f"P{p.slot} ({p.activity}, {p.distance:.2f} m, theta {p.theta_deg:.0f} deg): " + "; ".join(parts))
    return out


def pick_examples(profiles: Sequence[SaliencyProfile], sets: Mapping[str, Sequence[tuple[str, Scene]]],
                  n: int) -> list[dict[str, Any]]:
    """Up to ``n`` scenes whose ground truths differ, taken in turn from each scene set and, within
    it, each pair of profiles (the first profile's pairs first), so that the examples vary."""
    scene_of = {label: scene for scenes in sets.values() for label, scene in scenes}
    queues: list[list[dict[str, Any]]] = []
    for set_name, scenes in sets.items():
        for a, b in pairs(profiles):
            queue: list[dict[str, Any]] = []
            for label, scene in scenes:
                ga, gb = ground_truth(scene, a), ground_truth(scene, b)
                if ga != gb:
                    queue.append({"scene": label, "set": set_name, "a": a.name, "b": b.name,
                                  "target_a": TARGETS[ga], "target_b": TARGETS[gb],
                                  "why": term_changes(scene, a, b)})
            if queue:
                queues.append(queue)
    out: list[dict[str, Any]] = []
    seen: set[str] = set()
    while len(out) < n and any(queues):
        for queue in queues:
            while queue and queue[0]["scene"] in seen:
                queue.pop(0)
            if queue and len(out) < n:
                item = queue.pop(0)
                seen.add(item["scene"])
                out.append(item)
    for item in out:
        item["_scene"] = scene_of[item["scene"]]
    return out


def draw_example(example: Mapping[str, Any], profiles: Mapping[str, SaliencyProfile], path: Path) -> Path:
    """One PNG: the scene drawn with ``rlbam.world.render`` under both profiles, side by side."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.image import imread

    from rlbam.files.atomic_io import atomic_savefig
    from rlbam.world.render import render_scene

    scene = example["_scene"]
    fig = Figure(figsize=(14.0, 5.4), dpi=90)
    FigureCanvasAgg(fig)
    with tempfile.TemporaryDirectory() as tmp:
        for i, side in enumerate(("a", "b")):
            prof = profiles[example[side]]
            png = render_scene(scene, Path(tmp) / f"{side}.png", profile=prof,
                               title=f"{example['scene']} under {prof.name}: target {example['target_' + side]}")
            ax = fig.add_axes((0.5 * i, 0.0, 0.5, 1.0))
            ax.imshow(imread(png))
            ax.set_axis_off()
    return atomic_savefig(fig, path)


# ------------------------------------------------------------------------- policies


class CrossProfileEnv(GazeEnv):
    """Given scenes as a policy trained under ``observe`` sees them (the observation encoded with
    that profile, as the robot encodes it with the policy's), goal and reward under ``profile``."""

    def __init__(self, scenes: Sequence[Scene], *, observe: Any, profile: Any) -> None:
        self.observe = get_profile(observe)
        super().__init__(list(scenes), profile=profile)

    def trial_pools(self, scenes: Any, sim_frames: int, sim_seed: int) -> tuple[list[Any], list[Any]]:
        test, sim = super().trial_pools(scenes, sim_frames, sim_seed)
        return [replace(t, base_obs=encode_scene(t.scene, self.observe)) for t in test], sim

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        if options and "scene" in options:
            raise ValueError("options.scene: a CrossProfileEnv plays its given scenes only (options.index)")
        return super().reset(seed=seed, options=options)


def cross_scores(policy: Any, observe: SaliencyProfile, score: SaliencyProfile, *, iterations: int, seed: int,
                 heldout: int) -> dict[str, dict[str, Any]]:
    """A policy trained under ``observe`` scored on ``score``'s ground truth: the test states and
    the stress set (``iterations`` passes, as in the study) and ``heldout`` fresh scenes (once
    each). With ``score`` = ``observe`` these are the study's own figures."""
    from rlbam.world.data import load_test_states
    from rlbam.learning.episode_runner import run_episodes, scene_labels
    from rlbam.learning.evaluation import run_test_episodes, summarize

    out: dict[str, dict[str, Any]] = {}
    for name in ("test", "stress"):
        env = CrossProfileEnv([s.scene for s in load_test_states(name=name)], observe=observe, profile=score)
        summary = summarize(run_test_episodes(policy, iterations=iterations, seed=seed, env=env, test_set=name))
        overall = summary["overall"]
        out[name] = {"first_gaze_accuracy": overall["first_gaze_accuracy"], "success_rate": overall["success_rate"],
                     # the policy's usual first choice per state (it sees its own encoding whatever the goal)
                     "first_choices": [row["first_choice"] for row in summary["per_state"].values()]}
    if heldout:
        fresh = [t.scene for t in GazeEnv("heldout", sim_frames=heldout, sim_seed=seed, profile=observe).trials]
        env = CrossProfileEnv(fresh, observe=observe, profile=score)
        overall = summarize(run_episodes(policy, env, scene_labels(env), seed=seed))["overall"]
        out["fresh"] = {"first_gaze_accuracy": overall["first_gaze_accuracy"], "success_rate": overall["success_rate"]}
    return out


def cross_matrix(config: ProfilesStudyConfig, out_dir: Path,
                 progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Every stored DQL run of every profile's study, scored under every profile.

    Returns ``runs`` (one row per run and scoring profile) and ``matrix``
    [mode][metric key][trained under][scored under] = mean, SD over seeds."""
    from rlbam.agents.registry import load_learner
    from rlbam.study import stats
    from rlbam.files.run_store import RunStore

    profiles = config.resolved()
    rows: list[dict[str, Any]] = []
    for trained in profiles:
        store = RunStore(out_dir / slug(trained.name))
        for spec in config.study_config(trained).specs():
            if not store.is_done(spec):
                continue
            agent = load_learner(store.checkpoint_path(spec))
            for scored in profiles:
                if progress is not None:
                    progress(f"{spec.mode} seed {spec.seed}: trained under {trained.name}, scored under {scored.name}")
                scores = cross_scores(agent, trained, scored, iterations=config.iterations, seed=spec.seed,
                                      heldout=config.heldout)
                rows.append({"mode": spec.mode, "seed": spec.seed, "trained": trained.name, "scored": scored.name,
                             "run": spec.filename, **scores})
    matrix: dict[str, Any] = {}
    for mode in config.modes:
        for set_name, metric in CROSS_METRICS:
            key = f"{set_name}.{metric}"
            table = {}
            for trained in profiles:
                table[trained.name] = {
                    scored.name: stats.describe(
                        r[set_name][metric] for r in rows
                        if r["mode"] == mode and r["trained"] == trained.name and r["scored"] == scored.name
                        and set_name in r)
                    for scored in profiles}
            matrix.setdefault(mode, {})[key] = table
    return {"runs": rows, "matrix": matrix, "policy_disagreement": policy_disagreement(rows, profiles, config.modes)}


def policy_disagreement(rows: Sequence[Mapping[str, Any]], profiles: Sequence[SaliencyProfile],
                        modes: Sequence[str]) -> dict[str, Any]:
    """Per mode and pair of profiles: the share of test states (and stress states) on which the
    policies trained under the two, seed for seed, usually look first at different targets
    (mean, SD over the seeds both have); and, as a yardstick, between two seeds of one profile
    (``A|A``: mean, SD over the pairs of seeds)."""
    from rlbam.study import stats

    own = {(r["mode"], r["trained"], r["seed"]): r for r in rows if r["trained"] == r["scored"]}
    out: dict[str, Any] = {}
    for mode in modes:
        for a, b in pairs(profiles):
            entry = {}
            for set_name in ("test", "stress"):
                shares = []
                for (m, trained, seed), ra in own.items():
                    rb = own.get((mode, b.name, seed))
                    if m != mode or trained != a.name or rb is None:
                        continue
                    ca, cb = ra[set_name]["first_choices"], rb[set_name]["first_choices"]
                    shares.append(sum(x != y for x, y in zip(ca, cb)) / len(ca))
                entry[set_name] = stats.describe(shares)
            out.setdefault(mode, {})[f"{a.name}|{b.name}"] = {"a": a.name, "b": b.name, **entry}
        for a in profiles:  # the yardstick: two seeds of one profile differ this much by chance
            entry = {}
            for set_name in ("test", "stress"):
                seeds = sorted(seed for (m, trained, seed) in own if m == mode and trained == a.name)
                shares = []
                for i, j in combinations(seeds, 2):
                    ca = own[mode, a.name, i][set_name]["first_choices"]
                    cb = own[mode, a.name, j][set_name]["first_choices"]
                    shares.append(sum(x != y for x, y in zip(ca, cb)) / len(ca))
                entry[set_name] = stats.describe(shares)
            out.setdefault(mode, {})[f"{a.name}|{a.name}"] = {"a": a.name, "b": a.name, "seeds": True, **entry}
    return out


# ------------------------------------------------------------------------------ running


def run_profiles(config: ProfilesStudyConfig, out_dir: str | Path, *, workers: int | None = None,
                 progress: Callable[[str, Any], None] | None = None,
                 warn: Callable[[str], None] | None = None) -> dict[str, list[RunRecord]]:
    """Run each profile's DQL study into ``out_dir/<profile>`` (each resumable, as ``rlbam study``):
    {profile name: its run records}; ``progress(profile name, StudyProgress)``."""
    from rlbam.study.runner import run_study

    out_dir = Path(out_dir)
    results = {}
    for prof in config.resolved():
        report = None if progress is None else (lambda p, name=prof.name: progress(name, p))
        results[prof.name] = run_study(config.study_config(prof), out_dir / slug(prof.name), workers=workers,
                                       progress=report, warn=warn)
    return results


def _note(profile: SaliencyProfile) -> str | None:
    """A named profile's note; none for a profile file, even one that took a registered name."""
    named = PROFILES.get(profile.name)
    return PROFILE_NOTES.get(profile.name) if named is not None and same_tables(named, profile) else None


def compare(config: ProfilesStudyConfig, out_dir: str | Path,
            progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The comparison of the stored studies: disagreement rates, the cross matrix, examples."""
    out_dir = Path(out_dir)
    profiles = config.resolved()
    if progress is not None:
        progress("ground truths")
    sets = scene_sets(config.scenario_scenes)
    data = {
        "format": FORMAT,
        "config": config.to_dict(),
        "profiles": {p.name: {"tables": p.to_dict(), "note": _note(p), "dir": slug(p.name)} for p in profiles},
        "sets": {name: len(scenes) for name, scenes in sets.items()},
        "disagreement": disagreement(profiles, sets),
        **cross_matrix(config, out_dir, progress),
    }
    examples = pick_examples(profiles, sets, config.examples)
    by_name = {p.name: p for p in profiles}
    for i, ex in enumerate(examples, 1):
        if progress is not None:
            progress(f"example {i} of {len(examples)}")
        path = draw_example(ex, by_name, out_dir / "examples" / f"example-{i}-{slug(ex['scene'])}.png")
        ex["png"] = str(path.relative_to(out_dir))
        del ex["_scene"]
    data["examples"] = examples
    return data


# ------------------------------------------------------------------------------ report


def _pct_ms(entry: Mapping[str, Any]) -> str:
    from rlbam.reporting.numbers import DASH

    if entry.get("mean") is None:
        return DASH
    text = f"{100 * entry['mean']:.1f}"
    return (text + (f" ± {100 * entry['sd']:.1f}" if entry.get("sd") is not None else "")) + " %"


def build_doc(data: Mapping[str, Any], out_dir: Path) -> Any:
    from rlbam.reporting.document import Bullets, Doc, Heading, Image, Para, Table
    from rlbam.reporting.numbers import fmt_pct
    from rlbam.reporting.provenance import code_version

    doc = Doc()
    names = list(data["profiles"])
    cfg = data["config"]
    doc.add(Para("Culture-specific saliency profiles compared (docs/design.md#culture-specific-profiles). Every "
                 f"number is computed from the stored runs of {len(names)} DQL studies (one per profile: modes "
                 f"{', '.join(cfg['modes'])}, seeds {', '.join(map(str, cfg['seeds']))}, {cfg['episodes']:,} "
                 "episodes each) and from the profiles' tables."))
    doc.add(Heading(2, "1. Profiles"))
    rows = []
    for name, p in data["profiles"].items():
        t = p["tables"]
        o = t["orientation"]
        rows.append([name, f"{t['personal_limit_m']:g} m", f"{t['social_limit_m']:g} m",
                     f"{o['facing']:g} / {o['turned']:g} / {o['away']:g}", p["note"] or "a profile file", p["dir"] + "/"])
    doc.add(Table(["profile", "personal <", "social <", "O facing / turned / away", "what it encodes", "study"], rows))

    doc.add(Heading(2, "2. Where the ground truths differ"))
    doc.add(Para("Share of scenes whose elicited-attention target (the EA argmax) changes between two profiles. "
                 "Fresh scenes per scenario are simulator frames never trained on "
                 f"({cfg['scenario_scenes']} per scenario, one frame in ten of 10 s streams)."))
    pair_keys = list(next(iter(data["disagreement"].values())).keys()) if data["disagreement"] else []
    headers = ["scenes", "n"] + [k.replace("|", " vs ") for k in pair_keys]
    rows = []
    for set_name, entries in data["disagreement"].items():
        label = _SET_NAMES.get(set_name, set_name.replace("scenario:", "scenario "))
        rows.append([label, str(data["sets"][set_name])] +
                    [f"{fmt_pct(entries[k]['share'])} ({entries[k]['differ']})" for k in pair_keys])
    doc.add(Table(headers, rows))
    listed = []
    for set_name in ("test", "stress"):
        for k in pair_keys:
            e = data["disagreement"].get(set_name, {}).get(k)
            if e and e["scenes"]:
                listed.append(f"{_SET_NAMES[set_name]}, {k.replace('|', ' vs ')}: {', '.join(e['scenes'])}")
    if listed:
        doc.add(Para("The states whose target changes:"), Bullets(listed))

    doc.add(Heading(2, "3. The learned policies under each profile's ground truth"))
    doc.add(Para("Each DQL policy trained under the row's profile, scored against the column's ground truth "
                 "(it sees scenes encoded with its own profile, as on the robot). Mean ± SD over seeds; the "
                 "diagonal is the study's own score."))
    for mode, metrics in data["matrix"].items():
        for key, table in metrics.items():
            set_name, metric = key.split(".", 1)
            caption = f"DQL-{mode.upper()}: {metric.replace('_', ' ')} on the {_SET_NAMES[set_name]}"
            rows = [[f"trained under {a}"] + [_pct_ms(table[a][b]) for b in names] for a in names]
            doc.add(Table(["", *[f"scored under {b}" for b in names]], rows, caption))

    if data.get("policy_disagreement"):
        doc.add(Para("Where the learned policies differ: the share of states on which the policies trained under "
                     "two profiles (seed for seed) usually look first at different targets, beside the share whose "
                     "ground truth differs; and, as a yardstick, between two seeds of one profile. Mean ± SD over "
                     "seeds (over pairs of seeds for the yardstick)."))
        rows = []
        for mode, entries in data["policy_disagreement"].items():
            for key, e in entries.items():
                truth = data["disagreement"]
                if e.get("seeds"):  # two seeds of one profile: the ground truths are the same
                    rows.append([f"DQL-{mode.upper()}", f"{e['a']}, seed vs seed", _pct_ms(e["test"]), "0.0 %",
                                 _pct_ms(e["stress"]), "0.0 %"])
                    continue
                rows.append([f"DQL-{mode.upper()}", f"{e['a']} vs {e['b']}", _pct_ms(e["test"]),
                             fmt_pct(truth.get("test", {}).get(key, {}).get("share")), _pct_ms(e["stress"]),
                             fmt_pct(truth.get("stress", {}).get(key, {}).get("share"))])
        doc.add(Table(["policies", "profiles", "test states: policies differ", "ground truths differ",
                       "stress set: policies differ", "ground truths differ"], rows))

    doc.add(Heading(2, "4. Example scenes"))
    if not data["examples"]:
        doc.add(Para("No scene's ground truth differs between the profiles."))
    for i, ex in enumerate(data["examples"], 1):
        why = "; ".join(ex["why"]) or "the tie order"
        caption = (f"Example {i}: {ex['scene']} ({_SET_NAMES.get(ex['set'], ex['set'])}): target {ex['target_a']} "
                   f"under {ex['a']}, {ex['target_b']} under {ex['b']}. Changed: {why}.")
        doc.add(Image(out_dir / ex["png"], ex["png"], caption))

    doc.add(Heading(2, "5. Limits"))
    doc.add(Para("The named profiles encode coarse, population-level tendencies reported by cross-cultural "
                 "studies of proxemics and gaze; their numbers are our choices, not values measured by those "
                 "studies, and no profile is a model of any person."))
    version = code_version()
    doc.add(Para(f"rlbam {version.get('version')}" + (f", commit {version['commit']}" if version.get("commit") else "")
                 + (" (with uncommitted changes)" if version.get("dirty") else "")))
    return doc


def write_report(data: Mapping[str, Any], out_dir: str | Path) -> tuple[Path, Path, Path]:
    """``profiles.json`` (strict JSON), ``report.md`` and a self-contained ``report.html``."""
    from rlbam.files.atomic_io import write_json
    from rlbam.reporting.document import write_documents

    out_dir = Path(out_dir)
    json_path = write_json(out_dir / RESULTS_FILE, data, nonfinite="null")
    md, html = write_documents(build_doc(data, out_dir), "RLBAM culture-specific profiles: comparison", out_dir)
    return json_path, md, html
