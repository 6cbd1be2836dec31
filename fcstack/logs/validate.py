"""What each decoded log record must hold before anything uses it: a log that is valid MCAP but carries
the wrong content (a list for ``/nav``, a missing key, a string for a number, NaN positions) is a one-line
``LogError`` naming the topic and the field, never a traceback in replay or plot."""

from __future__ import annotations

import math

from fcstack.logs.errors import LogError


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _vector(n: int):
    def check(v) -> bool:
        return isinstance(v, list | tuple) and len(v) == n and all(_number(x) for x in v)

    return check


def _optional(check):
    return lambda v: v is None or check(v)


def _stamp(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**32


def _numbers(v) -> bool:
    """A telemetry value: a number, a flag, or a list of them (NaN allowed: plots draw gaps)."""
    if isinstance(v, bool | int | float) or v is None:
        return True
    return isinstance(v, list | tuple) and all(isinstance(x, bool | int | float) or x is None for x in v)


_V3, _V4 = _vector(3), _vector(4)
# Per topic: field -> check. Fields not listed may be present (newer writers add some).
FIELDS = {
    "/nav": {"time_boot_ms": _stamp, "pos_ned_m": _V3, "vel_ned_m_s": _V3, "q_body_to_ned": _V4,
             "omega_body_rad_s": _V3},
    "/reference": {"time_boot_ms": _stamp, "t_s": _number, "pos_ned_m": _V3, "vel_ned_m_s": _V3},
    "/motor_cmd": {"time_boot_ms": _stamp, "omega_rad_s": _V4},
    "/motor_rpm": {"index": lambda v: isinstance(v, int) and 0 <= v < 4, "omega_rad_s": _number},
    "/truth": {"time_boot_ms": _stamp, "t_s": _number, "pos_ned_m": _V3, "vel_ned_m_s": _V3,
               "q_body_to_ned": _V4, "omega_body_rad_s": _V3},
    "/control": {"time_boot_ms": _stamp},
    "/events": {"kind": lambda v: isinstance(v, str), "text": lambda v: isinstance(v, str)},
}
# Checked when present: a JSON record (format 1) holds them as null when unset, a protobuf one leaves them out.
_OPTIONAL_REFERENCE = {"yaw_rad": _optional(_number), "euler_rad": _optional(_V3), "thrust_n": _optional(_number),
                       "acc_ned_m_s2": _optional(_V3), "jerk_ned_m_s3": _optional(_V3),
                       "yaw_rate_rad_s": _optional(_number)}


def check_record(path, topic: str, data) -> None:
    """Raise ``LogError`` if a record of ``topic`` cannot be what its readers expect."""
    fields = FIELDS.get(topic)
    if fields is None:
        return
    if not isinstance(data, dict):
        raise LogError(f"{path}: {topic}: a record is a {type(data).__name__}, not a table of fields")
    for name, ok in fields.items():
        if name not in data:
            raise LogError(f"{path}: {topic}: a record has no field {name!r}")
        if not ok(data[name]):
            raise LogError(f"{path}: {topic}: field {name!r} holds {str(data[name])[:60]!r}")
    if topic == "/reference":
        for name, ok in _OPTIONAL_REFERENCE.items():
            if name in data and not ok(data[name]):
                raise LogError(f"{path}: {topic}: field {name!r} holds {str(data[name])[:60]!r}")
    if topic == "/control":
        for name, value in data.items():
            if not _numbers(value):
                raise LogError(f"{path}: {topic}: field {name!r} holds {str(value)[:60]!r}")


def attachment_text(path, name: str, data: bytes) -> str:
    """A parameter file attached to the log, as text."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise LogError(f"{path}: the attachment {name} is not UTF-8 text") from None
