"""``python -m rlbam``: the ``rlbam`` command, for a Python whose scripts folder is not on PATH."""

from rlbam.cli import app

if __name__ == "__main__":
    app()
