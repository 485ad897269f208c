"""Small, strict JSON field checkers shared by every input format (SPEC.md R002, R202).

Each checker raises :class:`InputError` naming the field path and what is wrong.
"""

from __future__ import annotations

from typing import Any

from .errors import InputError, format_field
from .jsontext import get_json_text, get_json_type_name

__all__ = ["check_object", "check_int", "check_cell", "check_list", "parse_size", "Path"]

Path = tuple[str | int, ...]


def _fail(path: Path, message: str) -> InputError:
    return InputError(message, field=format_field(path))


def _describe(value: Any) -> str:
    """R025: a value as JSON text (null, true, [1, 2]), cut at 40 characters."""
    return get_json_text(value)


def check_object(value: Any, path: Path, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    """A JSON object with exactly the ``required`` keys and possibly the ``optional`` ones."""
    if not isinstance(value, dict):
        raise _fail(path, f"must be an object, got {get_json_type_name(value)}")
    for key in required:
        if key not in value:
            raise _fail(path + (key,), "is missing")
    allowed = set(required) | set(optional)
    for key in sorted(k for k in value if k not in allowed):
        raise _fail(path + (key,), "is not a known field")
    return value


def check_int(value: Any, path: Path, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (never a bool or float) within ``[minimum, maximum]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(path, f"must be an integer, got {_describe(value)}")
    if minimum is not None and value < minimum:
        raise _fail(path, f"must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise _fail(path, f"must be <= {maximum}, got {value}")
    return value


def check_list(value: Any, path: Path, *, max_length: int | None = None) -> list:
    """A JSON array, at most ``max_length`` long."""
    if not isinstance(value, list):
        raise _fail(path, f"must be an array, got {get_json_type_name(value)}")
    if max_length is not None and len(value) > max_length:
        raise _fail(path, f"has {len(value)} entries, more than the limit {max_length}")
    return value


def check_cell(value: Any, path: Path, *, width: int | None = None, height: int | None = None) -> tuple[int, int]:
    """A cell ``[x, y]`` of non-negative integers, inside the area when its size is given."""
    if not isinstance(value, list) or len(value) != 2:
        raise _fail(path, f"must be [x, y], got {_describe(value)}")
    x = check_int(value[0], path + (0,), minimum=0)
    y = check_int(value[1], path + (1,), minimum=0)
    if width is not None and height is not None and (x >= width or y >= height):
        raise _fail(path, f"[{x}, {y}] is outside the {width} x {height} area")
    return (x, y)


_SIZE_UNITS = {"": 1, "K": 2 ** 10, "M": 2 ** 20, "G": 2 ** 30, "T": 2 ** 40}


def parse_size(text: str, field: str) -> int:
    """R211, R1720: a memory size: a positive number (a fraction allowed) of bytes, or with a binary
    unit K, M, G or T, optionally followed by ``iB`` or ``B`` (any case; ``4G`` = ``4GiB`` = ``4GB``
    = 2^32 bytes); at least one byte and at most 2^62.

    >>> parse_size("4G", "--max-memory"), parse_size("512mib", "--max-memory"), parse_size("1.5K", "x")
    (4294967296, 536870912, 1536)
    """
    t = str(text).strip().upper().removesuffix("IB").removesuffix("B")
    unit = t[-1:] if t[-1:] in _SIZE_UNITS and t[-1:] else ""
    number = t[:-1] if unit else t
    try:
        value = float(number)
    except ValueError:
        value = -1.0
    if not value > 0 or value != value or value * _SIZE_UNITS[unit] > 2 ** 62 or int(value * _SIZE_UNITS[unit]) < 1:
        raise InputError(f"must be a positive size such as 4G or 512M, got {text!r}", field=field)
    return int(value * _SIZE_UNITS[unit])
