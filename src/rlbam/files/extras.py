"""The optional extras (pyproject's ``[project.optional-dependencies]``): import one with an error
that names what needed it and the ``pip install`` that brings it (docs/install.md says what each
extra adds). The core -- the simulator, the numpy learners, the study, its report and the robot
runtime -- needs none of them."""

from __future__ import annotations

import importlib
from typing import Any


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


def import_extra(module: str, extra: str, what: str) -> Any:
    """``import module`` (e.g. ``"torch"``), or :class:`MissingExtraError` saying that ``what``
    (e.g. ``"the torch reference learner (backend 'torch')"``) needs the extra ``extra``."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name is not None and e.name != module and not module.startswith(e.name + "."):
            raise  # the module is there but one of its own dependencies is not: say that, not ours
        raise MissingExtraError(
            f"{what} needs {module.split('.')[0]}, which is not installed: pip install 'rlbam[{extra}]'"
        ) from e


def torch_for(what: str) -> Any:
    """torch, for ``what`` (the ``[torch]`` extra)."""
    return import_extra("torch", "torch", what)


__all__ = ["MissingExtraError", "import_extra", "torch_for"]
