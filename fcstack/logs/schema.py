"""The channels of an fcstack flight log (MCAP) and the metadata every log carries.

Topics (stable: readers, plots and Foxglove layouts depend on these names):

| topic | encoding | content |
|---|---|---|
| ``/step`` | protobuf ``fcstack.Step`` | one control step: its ``nav``, ``reference``, ``control`` and ``motor_cmd`` (below) in one message; readers see the four topics |
| ``/nav`` | protobuf ``fcstack.Nav`` | navigation sample as received: time_boot_ms, pos_ned_m, vel_ned_m_s, q_body_to_ned, omega_body_rad_s (the exact doubles: float32 where that is exact, as from MAVLink) |
| ``/reference`` | protobuf ``fcstack.Reference`` | t_s, pos_ned_m, vel_ned_m_s, yaw_rad or euler_rad, thrust_n; with analytic derivatives acc_ned_m_s2, jerk_ned_m_s3, yaw_rate_rad_s (double) |
| ``/control`` | protobuf ``fcstack.Control`` | controller internals (float32: plots only), every ``CONTROL_PERIOD_MS`` and at every saturated step |
| ``/motor_cmd`` | protobuf ``fcstack.MotorCmd`` | time_boot_ms, omega_rad_s[4] (double), saturated |
| ``/motor_rpm`` | protobuf ``fcstack.MotorRpms`` | index 0..3, rpm, omega_rad_s: measured motor speeds (RAW_RPM), a round of them a message; readers see one record a reading, as ``fcstack.MotorRpm`` (format 3 and older) wrote them |
| ``/truth`` | protobuf ``fcstack.Truth`` | the true plant state (float32), SITL logs |
| ``/link`` | json | link counters (received, sent, dropped, rejected, ...): an object of numbers |
| ``/gains`` | json | time_boot_ms (the first step it applies to), changes (parameter -> value), reset (the controller was reset first), gains_toml: a gain change in flight |
| ``/events`` | json | kind (arm, disarm, watchdog, rejected, info, error, touchdown, liftoff), text, fields |
| ``/mavlink/rx`` | protobuf ``fcstack.MavlinkBatch`` | raw bytes received: datagrams or serial read chunks, each with its log time |
| ``/mavlink/tx`` | protobuf ``fcstack.MavlinkBatch`` | raw bytes sent: datagrams or serial writes, each with its log time |
| ``/foxglove/*`` | protobuf ``foxglove.*`` | FrameTransform, PoseInFrame, SceneUpdate, Log (see ``fcstack.logs.scene``) |

Log time is UTC (ns since the Unix epoch) in every mode; the simulated or board time is the
``time_boot_ms`` (and ``t_s``) field. Format 2 logs (one ``fcstack.MavlinkBytes`` message per datagram,
/control with 15 mantissa bits) and format 1 logs (JSON high-rate channels, ``mavlink2`` raw
channels, lockstep log time from 0) still read. JSON has no NaN: non-finite numbers there are ``null``.
Concatenating one raw channel's payloads in log-time order gives the byte stream for any MAVLink parser.

Metadata records (MCAP ``Metadata``, all values strings):

- ``fcstack``: format, format_version, version (package), time_base, command_line, created_utc,
  raw_capture (format 4: ``full`` or without the 250 Hz stream's frames); its presence marks a file
  as an fcstack flight log.
- ``raw_omitted`` (format 4, at the end of a log without the stream's raw frames): rx_frames,
  tx_frames, how many frames were left out.
- ``vehicle``, ``gains``, ``scenario``: a ``name`` key and the parameters as dotted keys (see
  ``fcstack.logs.metadata.params_metadata``); their TOML text goes in attachments
  ``vehicle.toml``, ``gains.toml``, ``scenario.toml``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from fcstack.logs import proto, scene

FORMAT_NAME = "fcstack-flight-log"
FORMAT_VERSION = 4
# 1: JSON high-rate channels, mavlink2-encoded raw channels, lockstep time from 0
# 2: protobuf channels, one MavlinkBytes message per datagram; 3: MavlinkBatch raw messages, one /step a step
# 4: /nav's quaternion as float32 where exact, /control at 50 Hz, raw MAVLink without the 250 Hz stream unless
#    asked for, /motor_rpm a round of readings a message
PROFILE = ""  # no registered MCAP profile covers JSON plus raw MAVLink channels

META_FCSTACK = "fcstack"
META_VEHICLE = "vehicle"
META_GAINS = "gains"
META_SCENARIO = "scenario"

TIME_BASE_LOCKSTEP = "lockstep: log time = UTC at the first sample + navigation sample time"
TIME_BASE_REAL_TIME = "real time: UTC at the start + monotonic clock"
OLD_TIME_BASES = ("lockstep: log time = navigation sample time", "real time: monotonic clock")  # format 1

EVENT_KINDS = ("arm", "disarm", "watchdog", "rejected", "info", "error", "touchdown", "liftoff")

RAW_ENCODING = "mavlink2"
RAW_TOPICS = {"rx": "/mavlink/rx", "tx": "/mavlink/tx"}
# What the raw channels hold, in the ``fcstack`` record (format 4; earlier logs hold every frame).
RAW_CAPTURE_KEY = "raw_capture"
RAW_CAPTURE_FULL = "full"
RAW_CAPTURE_NO_STREAM = "without the 250 Hz stream"  # fcstack.logs.stream: in /step and /motor_rpm instead
META_RAW_OMITTED = "raw_omitted"  # at the end of such a log: rx_frames, tx_frames left out

# /control is logged every CONTROL_PERIOD_MS of sample time (50 Hz) and at every step that saturates.
CONTROL_PERIOD_MS = 20


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    topic: str
    message_encoding: str  # json or protobuf
    schema_name: str
    schema: dict | None  # the JSON Schema of a json channel
    description: str
    schema_data: bytes = b""  # the FileDescriptorSet of a protobuf channel

    @property
    def schema_encoding(self) -> str:
        return "protobuf" if self.message_encoding == "protobuf" else "jsonschema"

    def schema_bytes(self) -> bytes:
        if self.message_encoding == "protobuf":
            return self.schema_data
        return b"" if self.schema is None else json.dumps(self.schema, indent=1).encode()


def _proto(topic: str, message: str, description: str) -> ChannelSpec:
    return ChannelSpec(topic, "protobuf", proto.full_name(message), None, description, proto.DESCRIPTOR_SET)


def _foxglove(topic: str, cls, description: str) -> ChannelSpec:
    schema = cls.get_schema()
    return ChannelSpec(topic, schema.encoding, schema.name, None, description, bytes(schema.data))


_NUMBER = {"type": ["number", "null"]}
def _object(title: str, properties: dict, required: list[str], additional: bool | dict = False) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": additional,
    }


_LINK = _object("fcstack link counters", {}, [], {"type": ["number", "null"]})

_GAINS = _object(
    "fcstack gain change",
    {
        "time_boot_ms": {"type": "integer"},
        "changes": {"type": "object", "additionalProperties": {"type": ["number", "null"]}},
        "reset": {"type": "boolean"},
        "gains_toml": {"type": "string"},
    },
    ["time_boot_ms", "changes", "reset", "gains_toml"],
)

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
    _proto("/step", proto.STEP_MESSAGE, "one control step: nav, reference, control, motor_cmd"),
    _proto("/nav", "Nav", "navigation sample as received"),
    _proto("/reference", "Reference", "trajectory reference"),
    _proto("/control", "Control", "controller internals"),
    _proto("/motor_cmd", "MotorCmd", "commanded rotor speeds"),
    _proto("/motor_rpm", proto.RPM_MESSAGE, "measured rotor speeds"),
    _proto("/truth", "Truth", "true plant state (SITL and board emulator)"),
    ChannelSpec("/link", "json", "fcstack.Link", _LINK, "link counters"),
    ChannelSpec("/gains", "json", "fcstack.Gains", _GAINS, "gain changes in flight, whole gain sets"),
    ChannelSpec("/events", "json", "fcstack.Event", _EVENTS, "arm, disarm, watchdog, rejected, info, error"),
    _proto(RAW_TOPICS["rx"], proto.MAVLINK_BATCH, "raw MAVLink 2 bytes received"),
    _proto(RAW_TOPICS["tx"], proto.MAVLINK_BATCH, "raw MAVLink 2 bytes sent"),
    _foxglove(scene.TOPIC_TF, scene.TOPICS[scene.TOPIC_TF], "frames world->ned, ned->base_link, ned->reference"),
    _foxglove(scene.TOPIC_POSE, scene.TOPICS[scene.TOPIC_POSE], "vehicle pose in ned (25 Hz)"),
    _foxglove(scene.TOPIC_REFERENCE_POSE, scene.TOPICS[scene.TOPIC_REFERENCE_POSE], "reference pose in ned (25 Hz)"),
    _foxglove(scene.TOPIC_SCENE, scene.TOPICS[scene.TOPIC_SCENE], "flown and reference paths, vehicle outline"),
    _foxglove(scene.TOPIC_LOG, scene.TOPICS[scene.TOPIC_LOG], "events and board STATUSTEXT"),
)

CHANNEL_BY_TOPIC = {c.topic: c for c in CHANNELS}
JSON_TOPICS = tuple(c.topic for c in CHANNELS if c.message_encoding == "json")
STEP_TOPIC = "/step"
STEP_TOPICS = tuple(f"/{part}" for part, _ in proto.STEP_PARTS)  # where readers find a step's parts
RPM_TOPIC = "/motor_rpm"
PROTO_MESSAGES = {c.topic: c.schema_name.split(".", 1)[1] for c in CHANNELS
                  if c.schema_data is proto.DESCRIPTOR_SET and c.topic not in (*RAW_TOPICS.values(), STEP_TOPIC)}
PROTO_MESSAGES[RPM_TOPIC] = "MotorRpm"  # what one reading is (the writer batches them as RPM_MESSAGE)
FOXGLOVE_TOPICS = tuple(scene.TOPICS)
