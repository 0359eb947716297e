"""Writing results so that an interrupted run never leaves a half-written file behind."""

from __future__ import annotations

import io
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

from rlbam.files import jsonio


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temp file in the same folder and an atomic rename.

    A ``path`` that is a device, FIFO or socket (``/dev/stdout``, a pipe) is written into, not
    replaced: renaming a file over ``/dev/full`` would destroy the device node.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        mode = None
    if mode is not None and not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
        with open(path, "wb") as handle:
            handle.write(data)
            handle.flush()
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be read by others
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def write_json(path: str | Path, data: Any, *, nonfinite: str = "error") -> Path:
    """``data`` as strict JSON (never a bare NaN: see :func:`rlbam.files.jsonio.dumps`), atomically."""
    return atomic_write_text(path, jsonio.dumps(data, nonfinite=nonfinite, indent=2, sort_keys=False) + "\n")


def atomic_savefig(figure: Any, path: str | Path, **options: Any) -> Path:
    """A matplotlib figure saved atomically: a killed report never leaves half a PNG."""
    path = Path(path)
    buffer = io.BytesIO()
    figure.savefig(buffer, format=path.suffix.lstrip(".") or "png", **options)
    return atomic_write_bytes(path, buffer.getvalue())
