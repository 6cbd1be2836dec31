"""The channels of an fcstack flight log (MCAP) and the metadata every log carries.

Topics (stable: readers, plots and Foxglove layouts depend on these names):

| topic | encoding | content |
|---|---|---|
| ``/nav`` | json | navigation sample as received: time_boot_ms, pos_ned_m, vel_ned_m_s, q_body_to_ned, omega_body_rad_s |
| ``/reference`` | json | reference: pos_ned_m, vel_ned_m_s, yaw_rad or euler_rad, thrust_n, ... (free object) |
| ``/control`` | json | controller internals: a flat object of named numbers and number arrays |
| ``/motor_cmd`` | json | time_boot_ms, omega_rad_s[4] (rad/s), saturated |
| ``/motor_rpm`` | json | index 0..3, rpm, omega_rad_s: a measured motor speed (RAW_RPM) |
| ``/link`` | json | link counters (received, sent, dropped, rejected, ...): an object of numbers |
| ``/events`` | json | kind (arm, disarm, watchdog, rejected, info, error), text, fields |
| ``/mavlink/rx`` | mavlink2 | raw bytes received, one datagram or serial read chunk per message |
| ``/mavlink/tx`` | mavlink2 | raw bytes sent, one datagram or serial write per message |

JSON has no NaN or infinity: non-finite numbers are written as ``null``, so numeric fields allow null.
Concatenating one raw channel's messages in log-time order gives the byte stream for any MAVLink parser.

Metadata records (MCAP ``Metadata``, all values strings):

- ``fcstack``: format, format_version, version (package), time_base, command_line, created_utc; its
  presence marks a file as an fcstack flight log.
- ``vehicle``, ``gains``, ``scenario``: a ``name`` key and the parameters as dotted keys (see
  ``fcstack.logs.metadata.params_metadata``); their TOML text goes in attachments
  ``vehicle.toml``, ``gains.toml``, ``scenario.toml``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

FORMAT_NAME = "fcstack-flight-log"
FORMAT_VERSION = 1
PROFILE = ""  # no registered MCAP profile covers JSON plus raw MAVLink channels

META_FCSTACK = "fcstack"
META_VEHICLE = "vehicle"
META_GAINS = "gains"
META_SCENARIO = "scenario"

TIME_BASE_LOCKSTEP = "lockstep: log time = navigation sample time"
TIME_BASE_REAL_TIME = "real time: monotonic clock"

EVENT_KINDS = ("arm", "disarm", "watchdog", "rejected", "info", "error")

RAW_ENCODING = "mavlink2"
RAW_TOPICS = {"rx": "/mavlink/rx", "tx": "/mavlink/tx"}


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    topic: str
    message_encoding: str
    schema_name: str  # "" for a schema-less channel
    schema: dict | None
    description: str

    def schema_bytes(self) -> bytes:
        return b"" if self.schema is None else json.dumps(self.schema, indent=1).encode()


_NUMBER = {"type": ["number", "null"]}
_INT = {"type": "integer"}


def _vec(n: int, unit: str, nullable: bool = False) -> dict:
    kind = ["array", "null"] if nullable else "array"
    return {"type": kind, "items": _NUMBER, "minItems": n, "maxItems": n, "description": unit}


def _object(title: str, properties: dict, required: list[str], additional: bool | dict = False) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": additional,
    }


_NAV = _object(
    "fcstack navigation sample",
    {
        "time_boot_ms": {**_INT, "description": "sample time, ms since board boot"},
        "pos_ned_m": _vec(3, "position NED, m"),
        "vel_ned_m_s": _vec(3, "velocity NED, m/s"),
        "q_body_to_ned": _vec(4, "attitude quaternion w,x,y,z, body FRD to NED"),
        "omega_body_rad_s": _vec(3, "body rates p,q,r, rad/s"),
    },
    ["time_boot_ms", "pos_ned_m", "vel_ned_m_s", "q_body_to_ned", "omega_body_rad_s"],
)

_SCALAR_OR_ARRAY = {"anyOf": [_NUMBER, {"type": "array", "items": _NUMBER}]}

_REFERENCE = _object(
    "fcstack trajectory reference",
    {
        "time_boot_ms": _INT,
        "t_s": {**_NUMBER, "description": "trajectory time, s"},
        "pos_ned_m": _vec(3, "reference position NED, m", nullable=True),
        "vel_ned_m_s": _vec(3, "reference velocity NED, m/s", nullable=True),
        "acc_ned_m_s2": _vec(3, "reference acceleration NED, m/s^2", nullable=True),
        "yaw_rad": {**_NUMBER, "description": "reference heading, rad"},
        "yaw_rate_rad_s": _NUMBER,
        "euler_rad": _vec(3, "attitude reference roll, pitch, yaw, rad (attitude mode)", nullable=True),
        "q_ref_to_ned": _vec(4, "reference attitude w,x,y,z", nullable=True),
        "thrust_n": {**_NUMBER, "description": "reference collective thrust, N"},
    },
    [],
    True,
)

_CONTROL = _object(
    "fcstack controller internals",
    {"time_boot_ms": _INT},
    [],
    _SCALAR_OR_ARRAY,
)

_MOTOR_CMD = _object(
    "fcstack motor command",
    {
        "time_boot_ms": {**_INT, "description": "the navigation sample this command answers"},
        "omega_rad_s": _vec(4, "commanded rotor speeds Omega_1..4, rad/s"),
        "saturated": {"type": "boolean", "description": "some speed was limited to [0, omega_max]"},
    },
    ["time_boot_ms", "omega_rad_s", "saturated"],
)

_MOTOR_RPM = _object(
    "fcstack measured motor speed",
    {
        "index": {"type": "integer", "minimum": 0, "maximum": 3},
        "rpm": _NUMBER,
        "omega_rad_s": _NUMBER,
    },
    ["index", "rpm", "omega_rad_s"],
)

_TRUTH = _object(
    "fcstack true plant state (SITL only)",
    {
        "time_boot_ms": {**_INT, "description": "stamp of the sample sent for this state"},
        "t_s": {**_NUMBER, "description": "simulated time since the arm, s"},
        "pos_ned_m": _vec(3, "true position NED, m"),
        "vel_ned_m_s": _vec(3, "true velocity NED, m/s"),
        "q_body_to_ned": _vec(4, "true attitude w,x,y,z"),
        "omega_body_rad_s": _vec(3, "true body rates, rad/s"),
        "rotor_rad_s": _vec(4, "true rotor speeds Omega_1..4, rad/s"),
    },
    ["time_boot_ms", "t_s", "pos_ned_m", "vel_ned_m_s", "q_body_to_ned", "omega_body_rad_s", "rotor_rad_s"],
)

_LINK = _object("fcstack link counters", {}, [], {"type": ["number", "null"]})

_EVENTS = _object(
    "fcstack event",
    {
        "kind": {"enum": list(EVENT_KINDS)},
        "text": {"type": "string"},
        "fields": {"type": "object"},
    },
    ["kind", "text", "fields"],
)

CHANNELS: tuple[ChannelSpec, ...] = (
    ChannelSpec("/nav", "json", "fcstack.Nav", _NAV, "navigation sample as received"),
    ChannelSpec("/reference", "json", "fcstack.Reference", _REFERENCE, "trajectory reference"),
    ChannelSpec("/control", "json", "fcstack.Control", _CONTROL, "controller internals"),
    ChannelSpec("/motor_cmd", "json", "fcstack.MotorCmd", _MOTOR_CMD, "commanded rotor speeds"),
    ChannelSpec("/motor_rpm", "json", "fcstack.MotorRpm", _MOTOR_RPM, "measured rotor speed"),
    ChannelSpec("/truth", "json", "fcstack.Truth", _TRUTH, "true plant state (SITL and board emulator)"),
    ChannelSpec("/link", "json", "fcstack.Link", _LINK, "link counters"),
    ChannelSpec("/events", "json", "fcstack.Event", _EVENTS, "arm, disarm, watchdog, rejected, info, error"),
    ChannelSpec(RAW_TOPICS["rx"], RAW_ENCODING, "", None, "raw MAVLink 2 bytes received"),
    ChannelSpec(RAW_TOPICS["tx"], RAW_ENCODING, "", None, "raw MAVLink 2 bytes sent"),
)

CHANNEL_BY_TOPIC = {c.topic: c for c in CHANNELS}
JSON_TOPICS = tuple(c.topic for c in CHANNELS if c.message_encoding == "json")
