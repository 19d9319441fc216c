"""The one guarded path by which every input file is read (scenario, plan, dwell file, mesh).

:func:`checked_file` refuses a path that is missing, a folder, not a regular file (a FIFO, a
device), a symlink loop, unreadable or larger than its limit; :func:`read_text` then refuses
text that is binary or not UTF-8 (naming the encoding when it has a byte-order mark);
:func:`read_data` parses JSON or YAML and :func:`check_values` walks the result: nesting
depth, the number of values once YAML aliases are expanded, string keys, and every number
finite and within :data:`~ribbonplan.limits.MAX_MAGNITUDE`. Each refusal is one
:class:`~ribbonplan.errors.InputError` (of the caller's subclass) naming the file, the field
and the problem. The limits are those of :mod:`ribbonplan.limits`.
"""

from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from ribbonplan.errors import InputError
from ribbonplan.limits import MAX_MAGNITUDE, MAX_NESTING, MAX_TEXT_BYTES, MAX_VALUES

#: PyYAML's safe loader, in C (libyaml) where PyYAML was built with it: the same documents,
#: several times faster.
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: libyaml's error for a document nested past its own limit (1000 levels).
LIBYAML_TOO_DEEP = "exceeded maximum nesting depth"

_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


def checked_file(
    path: str | Path, error: type[InputError] = InputError, limit: int = MAX_TEXT_BYTES
) -> Path:
    """``path`` as a :class:`Path`, once it is known to be a readable regular file of at most
    ``limit`` bytes; else ``error`` naming the file."""
    path = Path(path)
    name = str(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise error("", "cannot read: it does not exist", name) from None
    except OSError as problem:  # ELOOP (a symlink loop), EACCES on a folder, ENAMETOOLONG...
        raise error("", f"cannot read: {problem.strerror}", name) from None
    if stat.S_ISDIR(info.st_mode):
        raise error("", "is a folder, not a file", name)
    if not stat.S_ISREG(info.st_mode):
        raise error("", "is not a regular file (a device, FIFO or socket)", name)
    if info.st_size > limit:
        raise error("", f"is {info.st_size} bytes, more than the limit of {limit} bytes", name)
    if not os.access(path, os.R_OK):
        raise error("", "cannot read: permission denied", name)
    return path


def read_bytes(
    path: str | Path, error: type[InputError] = InputError, limit: int = MAX_TEXT_BYTES
) -> bytes:
    """The bytes of a :func:`checked_file` (at most ``limit``, even if it grows meanwhile)."""
    path = checked_file(path, error, limit)
    try:
        with path.open("rb") as handle:
            data = handle.read(limit + 1)
    except OSError as problem:
        raise error("", f"cannot read: {problem.strerror}", str(path)) from None
    if len(data) > limit:
        raise error("", f"is more than the limit of {limit} bytes", str(path))
    return data


def read_text(
    path: str | Path, error: type[InputError] = InputError, limit: int = MAX_TEXT_BYTES
) -> str:
    """The text of a UTF-8 file (a UTF-8 byte-order mark is dropped); ``error`` naming the
    file when it is binary or in another encoding."""
    data = read_bytes(path, error, limit)
    name = str(path)
    for mark, encoding in _BOMS:
        if data.startswith(mark):
            raise error("", f"is {encoding} text; save it as UTF-8", name)
    if b"\x00" in data:
        raise error("", f"is binary, not text (a NUL byte at offset {data.index(0)})", name)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as problem:
        line = data[: problem.start].count(b"\n") + 1
        byte = data[problem.start]
        raise error(
            "", f"is not UTF-8 text (byte 0x{byte:02x} on line {line}); save it as UTF-8", name
        ) from None


def read_data(
    path: str | Path,
    error: type[InputError] = InputError,
    kind: str | None = None,
    first: Callable[[Any], None] | None = None,
) -> Any:
    """Parse a JSON (``kind="json"``, or a ``.json`` suffix) or YAML file read by
    :func:`read_text`, and :func:`check_values` the result; ``first(data)``, when given, is
    called before (a cheap check, such as a count of entries, that refuses a huge file
    before its every value is walked)."""
    text = read_text(path, error)
    kind = kind or ("json" if Path(path).suffix.lower() == ".json" else "yaml")
    data = parse_text(text, kind, error, str(path))
    if first is not None:
        first(data)
    check_values(data, error, str(path))
    return data


def parse_text(text: str, kind: str, error: type[InputError], name: str) -> Any:
    """JSON or YAML ``text`` as plain data; ``error`` naming ``name`` when it does not parse
    (including nesting past the parser's recursion limit)."""
    label = "JSON" if kind == "json" else "YAML"
    too_deep = error("", f"is nested too deeply (the limit is {MAX_NESTING} levels)", name)
    try:
        return json.loads(text) if kind == "json" else yaml.load(text, Loader=YAML_LOADER)
    except RecursionError:
        raise too_deep from None
    except json.JSONDecodeError as problem:
        raise error("", f"is not JSON: {problem}", name) from None
    except yaml.YAMLError as problem:
        if getattr(problem, "problem", None) == LIBYAML_TOO_DEEP:
            raise too_deep from None
        first = str(problem).strip().splitlines()[0] if str(problem).strip() else "syntax"
        raise error("", f"is not valid YAML: {first}", name) from None
    except (ValueError, TypeError, OverflowError) as problem:  # bad dates, huge integers
        raise error("", f"is not valid {label}: {problem}", name) from None


def check_values(data: Any, error: type[InputError] = InputError, name: str | None = None) -> int:
    """Check parsed data: nesting at most :data:`MAX_NESTING`, at most :data:`MAX_VALUES`
    values once aliases are expanded, string keys, only JSON types, every number finite and
    at most :data:`MAX_MAGNITUDE` in magnitude. Returns the number of values."""
    return _check(data, "", 0, {}, error, name)


def _check(
    node: Any,
    where: str,
    depth: int,
    seen: dict[int, int],
    error: type[InputError],
    name: str | None,
) -> int:
    """The number of values in ``node`` (at ``where``, ``depth`` deep), checked; ``seen``
    holds the sizes of the containers already checked, by id (YAML aliases share them)."""
    if isinstance(node, dict | list):
        if id(node) in seen:  # a YAML alias: checked already, only its size counts again
            return seen[id(node)]
        if depth >= MAX_NESTING:
            raise error(where, f"is nested more than {MAX_NESTING} deep", name)
        total = 1
        for key, value in node.items() if isinstance(node, dict) else enumerate(node):
            if isinstance(node, dict) and not isinstance(key, str):
                raise error(where, f"has a key {key!r} that is not a string", name)
            inner = _inner_path(where, key, value)
            total += _check(value, inner, depth + 1, seen, error, name)
            if total > MAX_VALUES:
                raise error(where, f"expands to more than {MAX_VALUES} values", name)
        seen[id(node)] = total
        return total
    if node is None or isinstance(node, bool | str):
        return 1
    if isinstance(node, int | float):
        _check_number(node, where, error, name)
        return 1
    kind = type(node).__name__
    raise error(where, f"holds a {kind}, not a number, string, list or mapping", name)


def _inner_path(where: str, key: str | int, value: Any) -> str:
    """``where.key``, or ``where[key]`` with the item's name, ``ribbons[1] (r2)``."""
    if isinstance(key, str):
        return f"{where}.{key}" if where else key
    name = value.get("name") if isinstance(value, dict) else None
    return f"{where}[{key}]" + (f" ({name})" if isinstance(name, str) else "")


def _check_number(
    value: int | float, where: str, error: type[InputError], name: str | None
) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise error(where, f"holds a non-finite number ({value})", name)
    if abs(value) > MAX_MAGNITUDE:
        huge = isinstance(value, int) and value.bit_length() > 1000
        shown = "a huge integer" if huge else f"{float(value):.3g}"
        raise error(where, f"{shown} is larger in magnitude than {MAX_MAGNITUDE:g}", name)
