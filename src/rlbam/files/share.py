"""The files rlbam ships beside its code: ``examples`` (scene and profile files, scripts),
``launch`` (the ROS launch file) and ``rviz`` (its RViz layout). A wheel holds them in
``rlbam/share/NAME`` (setup.py copies them there); a source checkout, editable install included,
keeps them at the top of the tree."""

from __future__ import annotations

from pathlib import Path

#: The shipped folders.
SHARED = ("examples", "launch", "rviz")

_PACKAGE = Path(__file__).resolve().parents[1]  # src/rlbam, or site-packages/rlbam


def shared_path(name: str) -> Path:
    """The folder ``name`` (one of :data:`SHARED`) of this installation; ``FileNotFoundError``
    when this install has none (a wheel built without it)."""
    if name not in SHARED:
        raise ValueError(f"shared_path: {name!r} is not a shipped folder (one of {', '.join(SHARED)})")
    for candidate in (_PACKAGE / "share" / name, _PACKAGE.parents[1] / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"{name}/: not in this rlbam install ({_PACKAGE / 'share' / name} is missing); "
                            "reinstall rlbam from its wheel or source tree")


__all__ = ["SHARED", "shared_path"]
