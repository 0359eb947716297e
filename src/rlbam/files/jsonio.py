"""Strict JSON in and out: the one reader and the one writer of every JSON rlbam touches.

Python's ``json`` module is lenient where a robot's input must not be: a repeated key
silently keeps the last value, ``NaN`` and ``Infinity`` are accepted, a 400-digit number
overflows later in arithmetic, deep nesting raises ``RecursionError``, and ``json.dumps``
writes bare ``NaN`` (not JSON). Here (see docs/design.md#strict-json):

* :func:`loads` / :func:`load` refuse duplicate keys, NaN/Infinity, numbers longer than
  :data:`MAX_NUMBER_CHARS` characters or out of float range, nesting deeper than
  :data:`MAX_DEPTH`, lone UTF-16 surrogates and text that is not UTF-8, each with a
  :class:`JsonError` naming the file, the line and the field;
* :func:`read_lines` splits a JSON-lines stream on ``\\n`` only (never on U+2028, U+0085,
  ``\\x1c`` or ``\\r`` as ``str.splitlines`` does) and caps a line at ``max_bytes``: a longer
  line becomes an :class:`OverlongLine` (read past, never held in memory) and the stream goes on;
* :func:`dumps` never writes NaN or infinity: it raises naming the field, or, with
  ``nonfinite="null"``, writes ``null`` (JSON's "no value") where a figure is undefined.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

#: Deepest nesting of objects and lists accepted (rlbam's own files go 5 deep).
MAX_DEPTH = 64
#: Longest number literal accepted, in characters (a float64 needs at most 24).
MAX_NUMBER_CHARS = 64
#: Longest line of a JSON-lines stream, in bytes (a six-person scene is about 600).
MAX_LINE_BYTES = 1 << 20


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class JsonError(ValueError):
    """Text that is not strict JSON. ``field`` is where (a key, ``document``, ``line``)."""

    def __init__(self, reason: str, *, field: str = "document", value: Any = None,
                 source: str | None = None, line: int | None = None) -> None:
        self.reason, self.field, self.value, self.source, self.line = reason, field, value, source, line
        where = (f"{source}: " if source else "") + (f"line {line}: " if line is not None else "")
        got = "" if value is None else f" (got {_show(value)})"
        super().__init__(f"{where}{field}: {reason}{got}")

    def at(self, source: str | None = None, line: int | None = None) -> JsonError:
        """The same error, located in ``source`` (a file name) and/or at ``line``."""
        return JsonError(self.reason, field=self.field, value=self.value,
                         source=source if source is not None else self.source,
                         line=line if line is not None else self.line)


class _Refused:
    """Put in the decoded tree where a value is refused, so that the error can name its field."""

    __slots__ = ("reason", "text")

    def __init__(self, reason: str, text: str) -> None:
        self.reason, self.text = reason, text


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            value = _Refused("duplicate key (JSON leaves which one counts undefined)", key)
        out[key] = value
    return out


def _int(text: str) -> Any:
    if len(text) > MAX_NUMBER_CHARS:
        return _Refused(f"number longer than {MAX_NUMBER_CHARS} digits", text)
    return int(text)


def _float(text: str) -> Any:
    if len(text) > MAX_NUMBER_CHARS:
        return _Refused(f"number longer than {MAX_NUMBER_CHARS} characters", text)
    value = float(text)
    return value if math.isfinite(value) else _Refused("number out of the float range", text)


def _constant(name: str) -> Any:
    return _Refused(f"{name} is not JSON (no NaN or infinity)", name)


def _path_to(data: Any, target: Any, path: str = "") -> str | None:
    """The JSON path (``persons[0].x``) of the object ``target`` inside ``data``."""
    if data is target:
        return path or "document"
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for key, child in items:
        found = _path_to(child, target, (f"{path}.{key}" if path else str(key)) if isinstance(data, dict) else f"{path}[{key}]")
        if found:
            return found
    return None


def _check_tree(data: Any, surrogates: bool) -> None:
    """Refused values, nesting depth and (when the text has \\u escapes) lone surrogates,
    without recursion (a container is met before anything inside it)."""
    stack: list[tuple[Any, int]] = [(data, 1)]
    look = (dict, list, _Refused, str) if surrogates else (dict, list, _Refused)
    plain = _NOT_LOOKED_AT - {str} if surrogates else _NOT_LOOKED_AT  # the types `look` leaves out
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
            if surrogates:
                for key in item:
                    _check_text(key, data, item)
        elif isinstance(item, list):
            # a list of plain values (a run record's 10,000-entry series) pushes nothing: its
            # element types are read at C speed instead of one isinstance per element
            children = () if plain.issuperset(map(type, item)) else item
        elif isinstance(item, _Refused):
            raise JsonError(item.reason, field=_path_to(data, item) or "document", value=item.text)
        else:
            if isinstance(item, str):
                _check_text(item, data, item)
            continue
        if depth > MAX_DEPTH:
            raise JsonError(f"nested deeper than {MAX_DEPTH} levels")
        stack.extend((child, depth + 1) for child in children if isinstance(child, look))


#: The exact types of decoded values that :func:`_check_tree` never looks inside (str: unless
#: the text has \\u escapes).
_NOT_LOOKED_AT = frozenset({int, float, bool, type(None), str})


def _check_text(text: str, data: Any, holder: Any) -> None:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise JsonError("string holds a lone UTF-16 surrogate (not Unicode text)",
                        field=_path_to(data, holder) or "string", value=text) from None


def decode_utf8(data: bytes, *, source: str | None = None, line: int | None = None) -> str:
    """``data`` as UTF-8 text, or a :class:`JsonError` naming the file, the line and the byte."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise JsonError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", field="encoding",
                        value=data[exc.start:exc.start + 4], source=source, line=line) from None


def loads(text: str | bytes, *, source: str | None = None, line: int | None = None) -> Any:
    """Strict :func:`json.loads`; every refusal is a :class:`JsonError` (never another exception)."""
    if isinstance(text, (bytes, bytearray)):
        text = decode_utf8(bytes(text), source=source, line=line)
    try:
        data = json.loads(text, object_pairs_hook=_pairs, parse_int=_int, parse_float=_float,
                          parse_constant=_constant)
        _check_tree(data, "\\u" in text or "\\U" in text)
    except JsonError as exc:
        raise exc.at(source, line) from None
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno} column {exc.colno}" if line is None else f"column {exc.colno}"
        raise JsonError(f"not valid JSON ({exc.msg} at {where})", value=text.strip()[:60] or text[:60],
                        source=source, line=line) from None
    except RecursionError:
        raise JsonError(f"nested deeper than {MAX_DEPTH} levels", source=source, line=line) from None
    except (ValueError, OverflowError) as exc:  # e.g. int's own digit limit
        raise JsonError(f"cannot read a value ({exc})", source=source, line=line) from None
    return data


def load(path: str | Path) -> Any:
    """A whole JSON file, strictly; errors name the file (OSError is left to the caller)."""
    return loads(Path(path).read_bytes(), source=str(path))


class OverlongLine:
    """A line of a JSON-lines stream longer than the cap: read past, not kept."""

    def __init__(self, length: int, max_bytes: int) -> None:
        self.length, self.max_bytes = length, max_bytes

    @property
    def reason(self) -> str:
        return f"line longer than {self.max_bytes} bytes ({self.length:,} bytes or more), not read"


def read_lines(handle: IO[bytes], max_bytes: int = MAX_LINE_BYTES) -> Iterator[bytes | OverlongLine]:
    """The lines of a binary stream, split on ``\\n`` only, each at most ``max_bytes``.

    A longer line is read past in ``max_bytes`` pieces (memory stays bounded) and yielded
    as one :class:`OverlongLine`, so line numbers stay right. The last line may lack its
    ``\\n`` (a stream that ended mid-line).
    """
    while True:
        chunk = handle.readline(max_bytes + 1)
        if not chunk:
            return
        if len(chunk) <= max_bytes or chunk.endswith(b"\n") and len(chunk) == max_bytes + 1:
            yield chunk
            continue
        length = len(chunk)
        while not chunk.endswith(b"\n"):
            chunk = handle.readline(max_bytes + 1)
            if not chunk:
                break
            length += len(chunk)
        yield OverlongLine(length, max_bytes)


def split_lines(data: bytes) -> list[bytes]:
    """A whole file's JSON lines, split on ``\\n`` only (a final newline adds no line)."""
    lines = data.split(b"\n")
    if lines and lines[-1] == b"":
        lines.pop()
    return lines


def _nonfinite_path(data: Any, path: str = "") -> str | None:
    if isinstance(data, float) and not math.isfinite(data):
        return path or "value"
    if isinstance(data, dict):
        for key, value in data.items():
            found = _nonfinite_path(value, f"{path}.{key}" if path else str(key))
            if found:
                return found
    elif isinstance(data, (list, tuple)):
        for i, value in enumerate(data):
            found = _nonfinite_path(value, f"{path}[{i}]")
            if found:
                return found
    return None


def finite_or_null(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON null), recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        kinds = set(map(type, value))
        if kinds <= _PLAIN or (kinds <= _NUMBERS and all(map(math.isfinite, value))):
            return list(value)  # a run's 10,000-entry series: checked at C speed, not walked
        return [finite_or_null(v) for v in value]
    return value


_PLAIN = {str, bool, int, type(None)}
_NUMBERS = {bool, int, float}


def dumps(data: Any, *, nonfinite: str = "error", **options: Any) -> str:
    """Strict :func:`json.dumps`: NaN/infinity raise ``ValueError`` naming the field, or with
    ``nonfinite="null"`` become ``null``. Other options go to :func:`json.dumps`."""
    if nonfinite == "null":
        data = finite_or_null(data)
    elif nonfinite != "error":
        raise ValueError(f"nonfinite: must be 'error' or 'null' (got {nonfinite!r})")
    try:
        return json.dumps(data, allow_nan=False, **options)
    except ValueError as exc:
        where = _nonfinite_path(data)
        if where is None:
            raise
        raise ValueError(f"{where}: a NaN or infinite number cannot be written as JSON") from exc


__all__ = ["MAX_DEPTH", "MAX_LINE_BYTES", "MAX_NUMBER_CHARS", "JsonError", "OverlongLine", "decode_utf8", "dumps",
           "finite_or_null", "load", "loads", "read_lines", "split_lines"]
