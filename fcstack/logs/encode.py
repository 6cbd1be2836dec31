"""JSON encoding of log messages, run on the writer's thread, never on the control loop's.

Accepted values: dicts, lists, tuples, numbers, strings, bools, None, slotted or plain dataclasses
(``NavSample``), and anything with ``tolist()`` (numpy arrays and scalars). Non-finite floats become
``null``, since strict JSON readers (browsers, Foxglove) reject ``NaN``.
"""

from __future__ import annotations

import dataclasses
import json
import math

_field_names: dict[type, tuple[str, ...]] = {}


def _dataclass_dict(obj) -> dict:
    cls = type(obj)
    names = _field_names.get(cls)
    if names is None:
        names = tuple(f.name for f in dataclasses.fields(obj))
        _field_names[cls] = names
    return {name: getattr(obj, name) for name in names}


def _default(obj):
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _dataclass_dict(obj)
    tolist = getattr(obj, "tolist", None)
    if tolist is not None:
        return tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    raise TypeError(f"cannot log a value of type {type(obj).__name__}")


_strict = json.JSONEncoder(separators=(",", ":"), allow_nan=False, default=_default).encode


def _finite(value):
    """A copy of ``value`` with non-finite floats as None; the slow path, taken only when needed."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    return _finite(_default(value))


def _rounded(value, spec: str):
    """A copy of ``value`` with floats cut to the significant digits of ``spec`` (e.g. ".9g")."""
    if isinstance(value, float):
        return float(format(value, spec)) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _rounded(v, spec) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v, spec) for v in value]
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    return _rounded(_default(value), spec)


def to_json_bytes(obj, float_digits: int | None = None) -> bytes:
    """Compact UTF-8 JSON; raises TypeError for a value it cannot represent.

    Floats are exact (shortest round-trip repr) unless ``float_digits`` asks for that many significant
    digits: 9 keeps every float32 exact (all MAVLink floats are float32) and shrinks logs by a third.
    """
    if float_digits is not None:
        return _strict(_rounded(obj, f".{int(float_digits)}g")).encode()
    try:
        return _strict(obj).encode()
    except ValueError:
        return _strict(_finite(obj)).encode()
