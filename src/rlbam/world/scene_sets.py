"""A training set of scenes built from simulated streams (``rlbam scenes``; docs/own-data.md).

A 30 Hz stream is mostly near-duplicates: a person walking moves a few centimetres a frame. A
training set wants distinct moments, so each stream is thinned: its frames at least
``min_spacing_s`` apart (:func:`thin`), optionally only those where the EA target changes (the
decisions that matter, ``rule="target"``), and never a frame equal by content to the one kept
before it (a still room). Every kept frame carries its stream as ``group``
(``scenario/seed``), so the held-out split of a scene file (:mod:`rlbam.world.user_scenes`)
keeps each stream on one side.

Streams come round-robin over the scenarios for each seed in turn (:func:`stream_order`), so a
set cut at ``count`` holds the scenarios in about equal shares. A recording (``rlbam bag2jsonl``'s
30 Hz scene lines) is thinned the same way, stream by stream (:func:`recorded_streams`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlbam.world.saliency import PAPER, SaliencyProfile, ground_truth
from rlbam.world.scene import Scene

RULES = ("every", "target")  # thinning: every frame min_spacing_s apart, or only where the target changes
DEFAULT_SPACING_S = 1.0


@dataclass(frozen=True)
class SetScene:
    """A kept frame and where it came from."""

    scene: Scene
    scenario: str  # the simulated scenario, or the recording's stream name
    seed: int | None = None  # None: a recorded stream, whose name is its group

    @property
    def group(self) -> str:
        return self.scenario if self.seed is None else f"{self.scenario}/{self.seed}"

    def to_line(self) -> dict[str, Any]:
        """The scene JSON of a scene file's line, with its ``group``."""
        return {**self.scene.to_dict(), "group": self.group}


def stream_order(scenarios: Sequence[str], seeds: Iterable[int]) -> Iterator[tuple[str, int]]:
    """(scenario, seed) of each stream: every scenario for the first seed, then the next seed."""
    for seed in seeds:
        for scenario in scenarios:
            yield scenario, seed


def thin(frames: Sequence[Scene], min_spacing_s: float = DEFAULT_SPACING_S, rule: str = "every",
         profile: SaliencyProfile = PAPER) -> list[Scene]:
    """The frames of one stream that a training set keeps (module docstring)."""
    if rule not in RULES:
        raise ValueError(f"rule: must be one of {', '.join(RULES)} (got {rule!r})")
    if not min_spacing_s >= 0 or not np.isfinite(min_spacing_s):
        raise ValueError(f"min_spacing_s: must be a finite number >= 0 (got {min_spacing_s!r})")
    kept: list[Scene] = []
    last_target: int | None = None
    for frame in frames:
        if kept and frame.t - kept[-1].t < min_spacing_s - 1e-9:
            continue
        if kept and frame.content == kept[-1].content:
            continue  # a still room: the same observation again
        if rule == "target":
            target = ground_truth(frame, profile)
            if target == last_target:
                continue
            last_target = target
        kept.append(frame)
    return kept


def recorded_streams(path: Any) -> list[tuple[str, list[Scene]]]:
    """The streams of a recorded scene file (``rlbam bag2jsonl``'s, a lab's), each ``(group, frames)``:
    its lines' own ``group`` where they carry one, else each run of consecutive frames at most
    1 s apart (:func:`rlbam.world.user_scenes.group_keys`), named ``<file stem>/<k>``."""
    from pathlib import Path

    from rlbam.world.user_scenes import group_keys, load_scene_file

    loaded = load_scene_file(path)
    keys = group_keys(loaded.scenes, loaded.groups)
    streams: dict[str, list[Scene]] = {}
    names: dict[str, str] = {}
    for scene, key, group in zip(loaded.scenes, keys, loaded.groups):
        names.setdefault(key, group if group is not None else f"{Path(path).stem}/{len(names)}")
        streams.setdefault(key, []).append(scene)
    return [(names[k], frames) for k, frames in streams.items()]


def distribution(scenes: Sequence[Scene], profile: SaliencyProfile = PAPER) -> dict[str, Any]:
    """Persons and deciding factors of a set (:func:`rlbam.world.training_distribution.summarize`,
    each scene once)."""
    from rlbam.world.observation import encode_scene
    from rlbam.world.training_distribution import factor_label, summarize

    @dataclass
    class _Trial:
        scene: Scene
        goal: int
        base_obs: np.ndarray

    trials, labels = [], {}
    for i, scene in enumerate(scenes):
        goal = ground_truth(scene, profile)
        trials.append(_Trial(scene, goal, encode_scene(scene, profile)))
        labels[i] = factor_label(scene, goal, profile)
    return summarize(trials, profile=profile, labels=labels)


__all__ = ["DEFAULT_SPACING_S", "RULES", "SetScene", "distribution", "recorded_streams", "stream_order", "thin"]
