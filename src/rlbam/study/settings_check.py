"""Every setting of a study checked before any work starts (docs/design.md#study-settings-checked-up-front).

A study's TOML file and flags are checked whole, in the driver, before a worker starts:

* every key of ``[study]`` against :class:`~rlbam.study.grid.StudyConfig`'s fields, and every
  key of ``[env]``, ``[exploration]``, ``[dql]``, ``[vql]``, ``[mol]`` against the fields of
  the config it feeds (the env's keyword arguments, ``ExplorationConfig``, each learner's
  config), an unknown key refused with the nearest known one (``difflib``);
* each value's type against the field's annotation (a seed is an integer, never ``true``,
  ``0.9`` or ``"012"``), read from the dataclasses, so a field added later is covered too;
* then the configs are built once (each learner's and the exploration's own range checks, the
  env's), and the memory a setting reserves (DQL's replay buffers, the scene pool) is compared
  with what the machine has.

Errors are one line: ``[dql] buffer_size: must be ... (got ...)``.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import os
import types
import typing
from typing import Any, Union

from rlbam.files.checks import is_int, is_number

#: A study lists at most this many seeds (6,000 runs of the paper's grid), so that a range is
#: refused before it is expanded.
MAX_SEEDS = 1000
#: The scene pool's size at most (frames analysed per process).
MAX_SIM_FRAMES = 1_000_000


def suggest(key: str, known: typing.Iterable[str]) -> str:
    """``; did you mean 'x'?`` for the nearest known key, or an empty string."""
    near = difflib.get_close_matches(key, list(known), n=1)
    return f"; did you mean {near[0]!r}?" if near else ""


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return "any value"
    if hint is type(None):
        return "none (leave it out)"
    if hint is bool:
        return "true or false"
    if hint is int:
        return "an integer"
    if hint is float:
        return "a number"
    if hint is str:
        return "a string"
    if origin in (Union, types.UnionType):
        return " or ".join(_describe(a) for a in args if a is not type(None))
    if origin in (tuple, list):
        if origin is tuple and args and args[-1] is not Ellipsis:
            return f"a list of {len(args)} ({', '.join(_describe(a) for a in args)})"
        inner = _describe(args[0]) if args else "values"
        return f"a list of {inner.removeprefix('an ').removeprefix('a ')}s" if args else "a list"
    if origin is dict or hint is dict:
        return "a table"
    return getattr(hint, "__name__", str(hint))


def conforms(value: Any, hint: Any) -> bool:
    """Whether ``value`` (plain TOML/JSON data) has the type ``hint`` names; a hint this does not
    know (a class) is left to the dataclass's own checks (True)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return is_int(value)
    if hint is float:
        return is_number(value)
    if hint is str:
        return isinstance(value, str)
    if origin in (Union, types.UnionType):
        return any(conforms(value, a) for a in args)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            return False
        if origin is tuple and args and args[-1] is not Ellipsis:
            return len(value) == len(args) and all(conforms(v, a) for v, a in zip(value, args))
        return not args or all(conforms(v, args[0]) for v in value)
    if origin is dict or hint is dict:
        return isinstance(value, dict)
    if isinstance(hint, type):
        return isinstance(value, hint) or isinstance(value, dict)  # a config given as its table
    return True


def _hints(cls: Any) -> dict[str, Any]:
    if dataclasses.is_dataclass(cls):
        names = [f.name for f in dataclasses.fields(cls)]
        hints = typing.get_type_hints(cls)
        return {n: hints.get(n, Any) for n in names}
    sig = inspect.signature(cls.__init__)
    hints = typing.get_type_hints(cls.__init__)
    return {n: hints.get(n, Any) for n, p in sig.parameters.items()
            if n != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}


def check_table(where: str, table: Any, cls: Any, *, exclude: tuple[str, ...] = ()) -> None:
    """Every key of ``table`` is a field of ``cls`` (not in ``exclude``) and of its type."""
    if not isinstance(table, dict):
        raise ValueError(f"{where}: must be a table of settings (got {table!r})")
    hints = {k: v for k, v in _hints(cls).items() if k not in exclude}
    for key, value in table.items():
        if key not in hints:
            raise ValueError(f"{where} {key}: unknown setting{suggest(str(key), hints)} "
                             f"(known: {', '.join(sorted(hints))})")
        if not conforms(value, hints[key]):
            raise ValueError(f"{where} {key}: must be {_describe(hints[key])} (got {value!r})")


def _section_classes() -> dict[str, tuple[Any, tuple[str, ...]]]:
    from rlbam.agents.registry import grid_methods, learner_spec
    from rlbam.envs.gaze import GazeEnv
    from rlbam.learning.exploration import ExplorationConfig

    out: dict[str, tuple[Any, tuple[str, ...]]] = {
        # the grid sets these itself: a run's scenes, pool seed, mode and seed
        "env": (GazeEnv, ("scenes",)),
        "exploration": (ExplorationConfig, ("mode",)),
    }
    for method in grid_methods():
        spec = learner_spec(method)
        out[spec.section] = (spec.config, ("seed",))
    return out


def check_study_data(data: dict[str, Any], study_class: Any, sections: tuple[str, ...]) -> dict[str, Any]:
    """The raw settings of a study (TOML tables flattened, flags merged) for ``study_class``
    (StudyConfig, whose ``sections`` are tables), checked key by key and type by type; returns
    them with a lone string given for a list of strings as a one-item list."""
    if not isinstance(data, dict):
        raise ValueError(f"study: must be a table of settings (got {data!r})")
    # the learner tables are given by their sections' names, not as StudyConfig's ``learners``
    hints = {k: v for k, v in _hints(study_class).items() if k != "learners"}
    out = dict(data)
    for key, value in data.items():
        if key in sections:
            continue
        if key not in hints:
            raise ValueError(f"[study] {key}: unknown study setting{suggest(str(key), hints)} "
                             f"(known: {', '.join(sorted(k for k in hints if k not in sections))})")
        hint = hints[key]
        if isinstance(value, str) and typing.get_origin(hint) is tuple and typing.get_args(hint)[:1] == (str,):
            value = out[key] = [value]
        if not conforms(value, hint):
            raise ValueError(f"[study] {key}: must be {_describe(hint)} (got {value!r})")
    seeds = out.get("seeds")
    if seeds is not None and len(seeds) > MAX_SEEDS:
        raise ValueError(f"[study] seeds: at most {MAX_SEEDS} seeds (got {len(seeds)})")
    classes = _section_classes()
    for section in sections:
        if section in out:
            if section not in classes:
                continue  # a table this check does not know: its config's own checks decide
            cls, exclude = classes[section]
            check_table(f"[{section}]", out[section], cls, exclude=exclude)
    return out


def available_memory() -> int | None:
    """Bytes of memory this machine has for the study (``MemAvailable``, else physical)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _gib(n: float) -> str:
    return f"{n / 2**30:,.1f} GiB"


def check_study_config(config: Any, memory: int | None = None) -> None:
    """Build every config the study's runs will build (each learner's, the exploration's, the
    env's), so that a value out of range is refused now and not in a worker; then check the
    memory the replay buffers and the scene pool reserve against ``memory`` (default: what the
    machine has available)."""
    from rlbam.world.observation import OBS_DIM
    from rlbam.learning.training import make_env

    sections = {"env": config.env, "exploration": config.exploration,
                **{m: config.learner_settings(m) for m in config.methods}}
    sim_frames = config.env.get("sim_frames")
    if sim_frames is not None and not (is_int(sim_frames) and 1 <= sim_frames <= MAX_SIM_FRAMES):
        raise ValueError(f"[env] sim_frames: must be an integer 1..{MAX_SIM_FRAMES:,} (got {sim_frames!r})")
    train_configs = []
    for method in config.methods:
        for protocol in config.protocol:
            for mode in config.modes:
                try:
                    train_configs.append(config.train_config(method, mode, config.seeds[0], protocol))
                except (TypeError, ValueError) as exc:
                    text = str(exc)
                    name = text.split(":", 1)[0].strip()
                    section = next((s for s in (method, "exploration", "env") if name in sections[s] or
                                    name.removeprefix(f"{s}.") in sections[s]), None)
                    raise ValueError(f"[{section}] {text}" if section else text) from None
    try:  # the env of one run of each kind, with a small pool (the checks, not the pool, matter)
        seen: set[tuple[str, str]] = set()
        for tc in train_configs:
            if (tc.method, tc.protocol) in seen:
                continue
            seen.add((tc.method, tc.protocol))
            small = dataclasses.replace(tc, env={**tc.env, "sim_frames": min(int(sim_frames or 2000), 20)})
            make_env(small).close()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"[env] {exc}") from None
    memory = available_memory() if memory is None else memory
    if memory is None:
        return
    n_dql = sum(1 for s in config.specs() if s.method == "dql") if "dql" in config.methods else 0
    if n_dql:
        dql = next(tc.agent for tc in train_configs if tc.method == "dql")
        itemsize = 8 if getattr(dql, "dtype", "float32") == "float64" else 4
        per_run = dql.buffer_size * (2 * OBS_DIM + 3) * itemsize  # obs, next obs, action/reward/done
        if per_run * n_dql > memory:
            most = max(1, memory // (n_dql * (2 * OBS_DIM + 3) * itemsize))
            raise ValueError(f"[dql] buffer_size: {dql.buffer_size:,} transitions reserve {_gib(per_run)} of replay "
                             f"memory per run, {_gib(per_run * n_dql)} for the study's {n_dql} DQL runs; this machine "
                             f"has {_gib(memory)} available (at most {most:,} transitions)")


__all__ = ["MAX_SEEDS", "MAX_SIM_FRAMES", "available_memory", "check_study_config", "check_study_data",
           "check_table", "conforms", "suggest"]
