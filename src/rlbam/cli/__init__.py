"""The ``rlbam`` command line: one verb per stage of the pipeline.

Each module holds the commands of one stage and registers them on the one ``app``:
``scenes`` (saliency, simulate, render), ``learning`` (baselines, train, evaluate, export),
``study`` (study, report), ``robot`` (run, ros, validate); ``common`` holds what they share.
"""

# Imported in pipeline order, which is the order `rlbam --help` lists the commands in.
from rlbam.cli import scenes  # noqa: F401, I001  (each import registers its commands)
from rlbam.cli import learning  # noqa: F401
from rlbam.cli import study  # noqa: F401
from rlbam.cli import robot  # noqa: F401
from rlbam.cli.common import app

__all__ = ["app"]
