"""Reading and writing rlbam's ``.npz`` files (policies, agent checkpoints) so that a damaged one says so.

``np.load`` reports a truncated archive as ``zipfile.BadZipFile``, an empty file as
``EOFError`` (which a command-line app takes for Ctrl-D), a missing array as ``KeyError`` and
accepts NaN, infinite or complex weights. Here every such case is one :class:`NpzFileError`
naming the file and the part (the array, ``meta``, ``meta.config`` ...), and a float array that
is not finite, or a complex one, is refused at load (docs/design.md#damaged-policy-files).

:func:`write` is the one writer of both kinds: the arrays and a JSON ``meta`` record stored as
UTF-8 bytes, written atomically (docs/design.md#checkpoints).
"""

from __future__ import annotations

import io
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.files import jsonio
from rlbam.files.atomic_io import atomic_write_bytes

#: What reading one archive member can raise when the file is damaged.
_READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError, TypeError,
                IndexError, AttributeError, OverflowError, MemoryError)


class NpzFileError(ValueError):
    """A policy or checkpoint file that cannot be used, naming the file and the part."""

    def __init__(self, path: str | Path, part: str, reason: str) -> None:
        self.path, self.part, self.reason = str(path), part, reason
        super().__init__(f"{path}: {part}: {reason}")


def _reason(exc: BaseException) -> str:
    if isinstance(exc, EOFError):
        return "the file is empty or ends too early"
    if isinstance(exc, (zipfile.BadZipFile, zlib.error)):
        return f"damaged archive ({exc})"
    if isinstance(exc, KeyError):
        return f"missing {exc}"
    if isinstance(exc, ValueError) and "pickle" in str(exc):  # np.load's guess for unknown bytes
        return "not an .npz file (neither a zip archive nor a .npy array)"
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


@contextmanager
def part(path: str | Path, name: str) -> Iterator[None]:
    """Any error reading ``name`` of ``path`` becomes an :class:`NpzFileError` naming both."""
    try:
        yield
    except NpzFileError:
        raise
    except _READ_ERRORS as exc:
        raise NpzFileError(path, name, _reason(exc)) from None


@contextmanager
def open_npz(path: str | Path) -> Iterator[Any]:
    """``np.load(path)`` (no pickles) with its failures as :class:`NpzFileError`."""
    path = Path(path)
    with part(path, "file"):
        if path.is_dir():
            raise NpzFileError(path, "file", "is a folder, not an .npz file")
        if path.exists() and not path.is_file():  # np.load on a FIFO would wait for a writer forever
            raise NpzFileError(path, "file", "not a regular file (a FIFO, a device or a socket); give the .npz file itself")
        data = np.load(path, allow_pickle=False)
    if not hasattr(data, "files"):
        raise NpzFileError(path, "file", "not an .npz archive (one bare array)")
    try:
        yield data
    finally:
        data.close()


def shape(data: Any, key: str, path: str | Path) -> tuple[int, ...]:
    """The shape array ``key`` declares in its ``.npy`` header, read without reading the array
    (so that a file declaring a huge array is refused before anything is allocated)."""
    if key not in data.files:
        raise NpzFileError(path, key, "missing array")
    with part(path, key):
        with data.zip.open(f"{key}.npy") as fh:
            version = np.lib.format.read_magic(fh)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            declared, _, _ = read(fh)
    return tuple(int(n) for n in declared)


def array(data: Any, key: str, path: str | Path, *, finite: bool = True, kinds: str = "biuf") -> np.ndarray:
    """Array ``key`` of an open archive: present, readable, of a dtype kind in ``kinds`` (real
    numbers by default), and (``finite``) without NaN or infinity."""
    if key not in data.files:
        raise NpzFileError(path, key, "missing array")
    with part(path, key):
        value = np.asarray(data[key])
    if value.dtype.kind == "c":
        raise NpzFileError(path, key, f"complex values ({value.dtype}); weights must be real")
    if value.dtype.kind not in kinds:
        raise NpzFileError(path, key, f"unexpected array type {value.dtype}")
    if finite and value.dtype.kind == "f" and not np.isfinite(value).all():
        bad = int(np.size(value) - np.isfinite(value).sum())
        raise NpzFileError(path, key, f"{bad} value(s) are NaN or infinite")
    return value


def meta(data: Any, path: str | Path) -> dict[str, Any]:
    """The JSON ``meta`` record (a 0-d string array or UTF-8 bytes), read strictly, an object."""
    if "meta" not in data.files:
        raise NpzFileError(path, "meta", "missing (not an rlbam file)")
    with part(path, "meta"):
        raw = np.asarray(data["meta"])
        if raw.dtype.kind == "U" and raw.ndim == 0:
            text: str | bytes = str(raw[()])
        elif raw.dtype == np.uint8 and raw.ndim == 1:
            text = raw.tobytes()
        else:
            raise NpzFileError(path, "meta", f"not a JSON record ({raw.dtype}, shape {raw.shape})")
        try:
            record = jsonio.loads(text)
        except jsonio.JsonError as exc:
            raise NpzFileError(path, "meta", str(exc)) from None
    if not isinstance(record, dict):
        raise NpzFileError(path, "meta", f"must be a JSON object (got {type(record).__name__})")
    return record


def write(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write ``arrays`` and the JSON record ``meta`` (UTF-8 bytes, array ``meta``) to ``path``,
    exactly that name (``np.savez`` on a file object adds no ``.npz``), atomically."""
    if "meta" in arrays:
        raise ValueError("arrays: 'meta' is the name of the JSON record, not of an array")
    buffer = io.BytesIO()
    members: dict[str, Any] = {**arrays, "meta": np.frombuffer(jsonio.dumps(meta).encode(), dtype=np.uint8)}
    np.savez(buffer, **members)  # (numpy's stub types **kwds as allow_pickle's bool)
    return atomic_write_bytes(path, buffer.getvalue())


__all__ = ["NpzFileError", "array", "meta", "open_npz", "part", "shape", "write"]
