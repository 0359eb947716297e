"""The ``rlbam`` command line: one verb per stage of the pipeline.

Each module holds the commands of one stage and registers them on the one ``app``:
``scenes`` (saliency, simulate, render), ``learning`` (baselines, train, evaluate, export),
``study`` (study, report), ``profiles`` (profiles), ``robot`` (run, ros, bag2jsonl, validate); ``common`` holds what
they share. Where typer is not installed (the ROS venv), ``app`` is
:func:`rlbam.cli.ros_only.main`: ``rlbam ros`` and ``rlbam bag2jsonl`` only. ``rlbam --version``
prints the version in both.

Layer 10, the top: may import every layer below it; nothing of rlbam imports it.
"""

import importlib.util

if importlib.util.find_spec("typer") is None:  # the ROS venv: `rlbam ros` and `rlbam bag2jsonl` only
    from rlbam.cli.ros_only import main as app
else:
    # Imported in pipeline order, which is the order `rlbam --help` lists the commands in.
    from rlbam.cli import scenes  # noqa: F401, I001  (each import registers its commands)
    from rlbam.cli import learning  # noqa: F401
    from rlbam.cli import study  # noqa: F401
    from rlbam.cli import profiles  # noqa: F401
    from rlbam.cli import robot  # noqa: F401
    from rlbam.cli import common
    from rlbam.cli.common import app
    from rlbam.cli.version import version_option

    common.app.callback()(version_option)

__all__ = ["app"]
