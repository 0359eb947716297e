"""Are two studies' numbers identical? Their run files compared field by field, apart from what
legitimately differs between two computations of the same run (docs/design.md#identical-numbers):
the timing, the provenance (code version, numeric libraries, CPU) and the results hash that
covers both.

    rlbam compare studies/a studies/b
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rlbam.files import jsonio

#: a run file's top-level fields that are not its numbers
NOT_NUMBERS = ("timing", "provenance", "results_hash")


@dataclass
class Comparison:
    """The outcome: runs in both, runs only in one, and each differing run's first differences."""

    common: list[str] = field(default_factory=list)
    only_a: list[str] = field(default_factory=list)
    only_b: list[str] = field(default_factory=list)
    differences: dict[str, list[str]] = field(default_factory=dict)

    @property
    def identical(self) -> bool:
        return not (self.only_a or self.only_b or self.differences)


def _runs(study_dir: Path) -> dict[str, Path]:
    runs = Path(study_dir) / "runs"
    if not runs.is_dir():
        raise FileNotFoundError(f"{study_dir}: no runs/ directory (not a study or run store written by rlbam)")
    return {p.name: p for p in sorted(runs.glob("*.json")) if not p.name.startswith(".")}


def differences(a: Any, b: Any, where: str = "", limit: int = 10) -> list[str]:
    """Where two JSON values differ (paths, at most ``limit``); numbers compared exactly."""
    out: list[str] = []

    def walk(x: Any, y: Any, path: str) -> None:
        if len(out) >= limit:
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for key in sorted(set(x) | set(y)):
                if key not in x or key not in y:
                    out.append(f"{path}.{key}: only in {'the second' if key not in x else 'the first'}")
                else:
                    walk(x[key], y[key], f"{path}.{key}")
        elif isinstance(x, list) and isinstance(y, list):
            if len(x) != len(y):
                out.append(f"{path}: {len(x)} against {len(y)} entries")
                return
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, f"{path}[{i}]")
        elif type(x) is not type(y) or x != y:
            out.append(f"{path}: {x!r} against {y!r}")

    walk(a, b, where)
    return out


def compare_studies(a: str | Path, b: str | Path, limit: int = 10) -> Comparison:
    """Compare every run file of study ``a`` with the one of the same name (method, mode, seed,
    protocol and config hash) in ``b``."""
    runs_a, runs_b = _runs(Path(a)), _runs(Path(b))
    result = Comparison(common=sorted(set(runs_a) & set(runs_b)), only_a=sorted(set(runs_a) - set(runs_b)),
                        only_b=sorted(set(runs_b) - set(runs_a)))
    for name in result.common:
        x, y = (jsonio.load(path) for path in (runs_a[name], runs_b[name]))
        keep = lambda d: {k: v for k, v in d.items() if k not in NOT_NUMBERS} if isinstance(d, dict) else d  # noqa: E731
        found = differences(keep(x), keep(y), limit=limit)
        if found:
            result.differences[name] = found
    return result


__all__ = ["Comparison", "NOT_NUMBERS", "compare_studies", "differences"]
