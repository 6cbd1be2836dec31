"""Protobuf messages of the high-rate channels: schemas built in code, written with struct, read with protobuf.

The schemas (``fcstack.Nav``, ``fcstack.Reference``, ...) are proto2 messages whose fields have fixed
sizes: ``fixed32`` stamps, ``double`` or ``float`` scalars, packed repeated ``double``/``float`` arrays of
a fixed length, ``bool`` flags. Every message is then a fixed byte layout per set of present fields, so
the writer packs it with one precompiled ``struct`` call (about 1 us, against 5 us for building a
protobuf object and 13 us for JSON) and any protobuf reader (Foxglove, ``mcap-protobuf-support``, the
``protobuf`` package used by ``fcstack.logs.reader``) decodes it. Each channel's schema record holds a
serialized ``FileDescriptorSet``, as MCAP's protobuf profile asks.

``double`` where replay needs the exact value (navigation samples, references, commanded speeds);
zstd packs a double that holds a float32 value (a MAVLink field) in about 4 bytes, tighter than the
float32 itself, so the navigation sample stays double even where its values came as float32;
``float`` (float32) where only plots and summaries look (controller internals, the true state,
measured speeds), and there cut to ``FLOAT_BITS`` mantissa bits (controller internals 11: relative
error below 2^-11, 3.3 significant digits, finer than any plot; the true state and measured speeds 15):
the zeroed low bits compress away.

The quaternion of a navigation sample (log format 4): the link divides the board's float32 quaternion
by its norm, which leaves 52 bits of noise in each double; the log keeps the float32 values instead,
with ``q_normalize``, whenever ``normalized`` (the same division) gives the sample's quaternion back
bit for bit (about 98 % of the samples; the others keep the exact doubles), and readers divide. The
check is made on every sample as it is written, so a reader always gets the doubles the controller got.

The raw MAVLink channels hold ``MavlinkBatch`` messages since log format 3: up to ``RAW_BATCH``
datagrams (or serial chunks) each with its own log time, as an offset from the message's. One
message per datagram (``MavlinkBytes``, format 2) cost 31 bytes of MCAP record and 16 of message
index each, more than a compressed datagram itself; nobody plots raw bytes, so batching them costs
the viewers nothing.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

PACKAGE = "fcstack"
FILE_NAME = "fcstack/log.proto"

_F = descriptor_pb2.FieldDescriptorProto
# kind -> (protobuf type, struct code, wire type of a scalar)
# Mantissa bits kept of float32's 23 (truncation: |error| < 2^-bits relative), per message; 15 unless named.
FLOAT_BITS = {"Control": 11}
_DEFAULT_FLOAT_BITS = 15


def float_bits(message: str) -> int:
    return FLOAT_BITS.get(message, _DEFAULT_FLOAT_BITS)


def _float_mask(bits: int) -> int:
    return (0xFFFFFFFF << (23 - bits)) & 0xFFFFFFFF
_KINDS = {
    "double": (_F.TYPE_DOUBLE, "d", 1),
    "float": (_F.TYPE_FLOAT, "f", 5),
    "fixed32": (_F.TYPE_FIXED32, "I", 5),
    "bool": (_F.TYPE_BOOL, "?", 0),
}


@dataclass(frozen=True, slots=True)
class Field:
    name: str
    kind: str  # double, float, fixed32, bool
    count: int = 0  # 0: a scalar; n: a packed repeated field of exactly n values; ANY: of any length


ANY = -1


def _d(name: str, count: int = 0) -> Field:
    return Field(name, "double", count)


def _f(name: str, count: int = 0) -> Field:
    return Field(name, "float", count)


_STAMP = Field("time_boot_ms", "fixed32")

# A field's number is its position: new fields go at the end, so earlier files keep their meaning.
MESSAGES: dict[str, tuple[Field, ...]] = {
    "Nav": (_STAMP, _d("pos_ned_m", 3), _d("vel_ned_m_s", 3), _d("q_body_to_ned", 4), _d("omega_body_rad_s", 3),
            Field("q_normalize", "bool")),
    "Reference": (_STAMP, _d("t_s"), _d("pos_ned_m", 3), _d("vel_ned_m_s", 3), _d("yaw_rad"), _d("euler_rad", 3),
                  _d("thrust_n"), _d("acc_ned_m_s2", 3), _d("jerk_ned_m_s3", 3), _d("yaw_rate_rad_s")),
    "Control": (_STAMP, _d("t_s"), _f("pos_err_m", 3), _f("pos_int_m_s", 3), _f("vel_nom_m_s", 3),
                _f("vel_com_m_s", 3), _f("vel_err_m_s", 3), _f("vel_int_m", 3), _f("force_nom_n", 3),
                _f("force_com_n", 3), _f("q_nom", 4), _f("q_com", 4), _f("thrust_com_n"), _f("att_err", ANY),
                _f("att_int", ANY), _f("omega_nom_rad_s", 3), _f("omega_com_rad_s", 3), _f("omega_err_rad_s", 3),
                _f("omega_int_rad", 3), _f("moment_nom_n_m", 3), _f("moment_com_n_m", 3),
                _f("motor_cmd_rad_s", 4), Field("desat_cut", "fixed32", 3), Field("desat_cut_counts", "fixed32", 3)),
    "MotorCmd": (_STAMP, _d("omega_rad_s", 4), Field("saturated", "bool")),
    "MotorRpm": (Field("index", "fixed32"), _f("rpm"), _f("omega_rad_s")),
    # Format 4: the readings of one round (RAW_RPM of each motor) in one message, each with its own log
    # time as an offset (ns) from the message's: /motor_rpm had four MCAP records a round.
    "MotorRpms": (Field("index", "fixed32", ANY), _f("rpm", ANY), _f("omega_rad_s", ANY),
                  Field("time_offset_ns", "fixed32", ANY)),
    "Truth": (_STAMP, _d("t_s"), _f("pos_ned_m", 3), _f("vel_ned_m_s", 3), _f("q_body_to_ned", 4),
              _f("omega_body_rad_s", 3), _f("rotor_rad_s", 4)),
}
# One control step in one message (log format 3): each part a message of its own above, field n = part n.
STEP_MESSAGE = "Step"
STEP_PARTS = (("nav", "Nav"), ("reference", "Reference"), ("control", "Control"), ("motor_cmd", "MotorCmd"))
MAVLINK_MESSAGE = "MavlinkBytes"  # one field: bytes data = 1 (a datagram or a serial chunk); format 2
MAVLINK_BATCH = "MavlinkBatch"  # repeated bytes data = 1; packed sint64 time_offset_ns = 2 (from log time)
RAW_BATCH = 64  # datagrams per MavlinkBatch at most (a flush writes a shorter one)
RPM_MESSAGE = "MotorRpms"


def _file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    fd = descriptor_pb2.FileDescriptorProto(name=FILE_NAME, package=PACKAGE, syntax="proto2")
    for name, fields in MESSAGES.items():
        msg = fd.message_type.add(name=name)
        for number, f in enumerate(fields, start=1):
            proto_type = _KINDS[f.kind][0]
            fp = msg.field.add(name=f.name, number=number, type=proto_type,
                               label=_F.LABEL_REPEATED if f.count else _F.LABEL_OPTIONAL)
            if f.count:
                fp.options.packed = True
    step = fd.message_type.add(name=STEP_MESSAGE)
    for number, (part, message) in enumerate(STEP_PARTS, start=1):
        step.field.add(name=part, number=number, type=_F.TYPE_MESSAGE, type_name=f".{PACKAGE}.{message}",
                       label=_F.LABEL_OPTIONAL)
    raw = fd.message_type.add(name=MAVLINK_MESSAGE)
    raw.field.add(name="data", number=1, type=_F.TYPE_BYTES, label=_F.LABEL_OPTIONAL)
    batch = fd.message_type.add(name=MAVLINK_BATCH)
    batch.field.add(name="data", number=1, type=_F.TYPE_BYTES, label=_F.LABEL_REPEATED)
    offsets = batch.field.add(name="time_offset_ns", number=2, type=_F.TYPE_SINT64, label=_F.LABEL_REPEATED)
    offsets.options.packed = True
    return fd


_FILE = _file_descriptor()
DESCRIPTOR_SET = descriptor_pb2.FileDescriptorSet(file=[_FILE]).SerializeToString()


def full_name(message: str) -> str:
    return f"{PACKAGE}.{message}"


def message_classes(schema_data: bytes) -> dict[str, type]:
    """Message classes of a serialized FileDescriptorSet, by full name (for any protobuf channel)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    out = {}
    for fd in fds.file:
        for msg in fd.message_type:
            name = f"{fd.package}.{msg.name}" if fd.package else msg.name
            out[name] = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    return out


# -- writing ------------------------------------------------------------------------------------------


_NONE = type(None)


def field_layout(number: int, kind: str, count: int) -> tuple[tuple[int, ...], str]:
    """One field's constant bytes (its tag, and a packed field's one-byte length) and its ``struct``
    format after them: ``count`` values of ``kind``, 0 for a scalar."""
    _, code, wire = _KINDS[kind]
    if not count:
        tag = varint(number << 3 | wire)
        return tag, f"{len(tag)}B{code}"
    size = struct.calcsize("<" + code) * count
    if size >= 0x80:
        raise ValueError(f"{count} values do not fit a one-byte length")
    tag = (*varint(number << 3 | 2), size)
    return tag, f"{len(tag)}B{count}{code}"


def length_delimited(number: int, size: int) -> tuple[int, ...]:
    """The tag and length of a length-delimited field (a nested message) of ``size`` bytes."""
    return (*varint(number << 3 | 2), *varint(size))


class Encoder:
    """Packs a mapping (or an object with the schema's attributes) into one message's protobuf bytes.

    Fields may be missing (proto2 optional) or None (left out, as JSON wrote null); the byte layout for
    each set of present keys is built once and cached. Keys the schema does not know are skipped and
    collected in ``unknown`` (the writer reports them once).
    """

    def __init__(self, message: str):
        self.name = full_name(message)
        self._mask = _float_mask(float_bits(message))
        self._fields = {f.name: (number, f) for number, f in enumerate(MESSAGES[message], start=1)}
        self._order = tuple(self._fields)
        self._any = tuple(f.name for f in MESSAGES[message] if f.count == ANY)  # quaternion or Euler errors
        self._plans: dict[tuple, tuple] = {}
        self.unknown: set[str] = set()
        self._prepare = _PREPARE.get(message)

    def encode(self, obj) -> bytes:
        if not isinstance(obj, dict):
            obj = {k: getattr(obj, k) for k in self._order if hasattr(obj, k)}
        if self._prepare is not None:
            obj = self._prepare(obj)
        if _NONE in map(type, obj.values()):  # (not "None in values": numpy arrays compare elementwise)
            present = tuple(k for k, v in obj.items() if v is not None)
        else:
            present = tuple(obj)
        key = present
        if self._any:  # a layout for each set of lengths of the fields without a fixed count (None: absent)
            key += tuple(None if (v := obj.get(k)) is None else len(v) for k in self._any)
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = self._plan(present, obj)
        pack, steps, mask = plan
        try:
            data = pack(obj)
        except (ValueError, struct.error) as exc:
            raise ValueError(self._why(steps, obj, exc)) from None
        if mask:
            return (int.from_bytes(data, "little") & mask).to_bytes(len(data), "little")
        return data

    def _why(self, steps, obj, exc: Exception) -> str:
        for _, name, count in steps:
            if count and len(obj[name]) != count:
                return f"{self.name}.{name} needs {count} values, got {len(obj[name])}"
        return f"{self.name}: {exc}"

    def _compiled(self, steps: tuple, packer: struct.Struct):
        """``encode(o) -> bytes`` for one layout: one ``packer.pack`` call with the tags as constants.

        Generated once per layout (a few per channel) because a loop over the fields in Python costs
        several times the pack itself on every message of the 250 Hz channels.
        """
        body, args, lengths = [], [], []
        for i, (tag, name, count) in enumerate(steps):
            body.append(f"    v{i} = o[{name!r}]")
            if count:
                lengths.append(f"len(v{i}) != {count}")
            args += [str(t) for t in tag] + [f"*v{i}" if count else f"v{i}"]
        if lengths:
            body.append(f"    if {' or '.join(lengths)}:\n        raise ValueError('length')")
        body.append(f"    return pack({', '.join(args)})")
        namespace = {"pack": packer.pack}
        exec(compile("def encode(o):\n" + "\n".join(body) + "\n", f"<{self.name} encoder>", "exec"), namespace)  # noqa: S102 (built from our own schema)
        return namespace["encode"]

    def _plan(self, present: tuple, obj) -> tuple:
        fmt = ["<"]
        steps = []
        float_at: list[tuple[int, int]] = []  # (byte offset, how many) of float32 values
        for name in present:
            known = self._fields.get(name)
            if known is None:
                self.unknown.add(name)
                continue
            number, f = known
            count = len(obj[name]) if f.count == ANY else f.count
            if f.count == ANY and not count:
                continue  # an empty repeated field is an absent one
            try:
                tag, field_fmt = field_layout(number, f.kind, count)
            except ValueError as exc:
                raise ValueError(f"{self.name}.{name}: {exc}") from None
            fmt.append(field_fmt)
            steps.append((tag, name, count))
            count = count or 1
            if f.kind == "float":
                float_at.append((struct.calcsize("".join(fmt)) - 4 * count, count))
        packer = struct.Struct("".join(fmt))
        mask = 0
        if float_at:
            mask = (1 << (8 * packer.size)) - 1
            for offset, count in float_at:
                for i in range(count):
                    shift = 8 * (offset + 4 * i)
                    mask &= ~((0xFFFFFFFF & ~self._mask) << shift)
        steps = tuple(steps)
        return self._compiled(steps, packer), steps, mask


class StepEncoder:
    """Packs a step, a tuple of the parts' mappings in ``STEP_PARTS`` order (None: part left out), into
    one ``Step`` message: each part packed by its own ``Encoder``, as a length-delimited field."""

    def __init__(self):
        self.name = full_name(STEP_MESSAGE)
        self._parts = tuple((bytes((number << 3 | 2,)), part, Encoder(message))
                            for number, (part, message) in enumerate(STEP_PARTS, start=1))
        self.unknown: set[str] = set()

    def encode(self, parts) -> bytes:
        if len(parts) != len(self._parts):
            raise ValueError(f"{self.name} takes {len(self._parts)} parts, got {len(parts)}")
        out = []
        for (tag, name, encoder), obj in zip(self._parts, parts):
            if obj is None:
                continue
            data = encoder.encode(obj)
            if encoder.unknown:
                self.unknown.update(f"{name}.{k}" for k in encoder.unknown)
                encoder.unknown.clear()
            out.append(tag + bytes(varint(len(data))) + data)
        return b"".join(out)


def normalized(q) -> tuple[float, float, float, float]:
    """``q`` divided by its norm, in doubles: how a reader restores a ``q_normalize`` sample's quaternion
    (a zero quaternion stays zero)."""
    q0, q1, q2, q3 = q
    norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if not norm:
        return (q0, q1, q2, q3)
    return (q0 / norm, q1 / norm, q2 / norm, q3 / norm)


_FLOAT4 = struct.Struct("<4f")


def float32_quaternion(q) -> tuple[float, float, float, float] | None:
    """``q`` as float32 values, if ``normalized`` of those gives ``q`` back exactly; else None (also for
    a value that is no quaternion: the encoder reports what is wrong with it)."""
    try:
        q32 = _FLOAT4.unpack(_FLOAT4.pack(*q))
        return q32 if normalized(q32) == tuple(q) else None
    except (struct.error, OverflowError, TypeError, ValueError):
        return None


def _float32_quaternion(nav: dict) -> dict:
    """``nav`` with its quaternion as float32 values and ``q_normalize`` set, if ``float32_quaternion``
    keeps it; else ``nav`` as it is."""
    q = nav.get("q_body_to_ned")
    if q is None or "q_normalize" in nav:
        return nav
    q32 = float32_quaternion(q)
    if q32 is None:
        return nav
    out = dict(nav)
    out["q_body_to_ned"], out["q_normalize"] = q32, True
    return out


_PREPARE = {"Nav": _float32_quaternion}  # per message: a rewrite before packing, undone by ``to_dict``


def varint(n: int) -> tuple[int, ...]:
    """The bytes of ``n`` (0 or more) as a protobuf varint."""
    out = []
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return tuple(out)


def mavlink_bytes(data: bytes) -> bytes:
    """``MavlinkBytes{data}``: field 1, length-delimited (log format 2)."""
    return bytes((0x0A, *varint(len(data)))) + data


def mavlink_batch(first_ns: int, frames: list[tuple[int, bytes]]) -> bytes:
    """``MavlinkBatch`` of (log time ns, bytes) pairs; offsets from ``first_ns``, zigzag varints."""
    parts = []
    offsets = bytearray()
    for t, data in frames:
        parts.append(bytes((0x0A, *varint(len(data)))))
        parts.append(data)
        d = t - first_ns
        offsets += bytes(varint((d << 1) ^ (d >> 63) if d < 0 else d << 1))
    parts.append(bytes((0x12, *varint(len(offsets)))))
    parts.append(bytes(offsets))
    return b"".join(parts)


# -- reading ------------------------------------------------------------------------------------------


def to_dict(message) -> dict:
    """The present fields of a decoded message: scalars as Python numbers, repeated fields as lists."""
    out = {}
    for fd, value in message.ListFields():
        if fd.is_repeated if hasattr(fd, "is_repeated") else fd.label == fd.LABEL_REPEATED:
            out[fd.name] = list(value)
        else:
            out[fd.name] = value
    if out.pop("q_normalize", False) and len(out.get("q_body_to_ned", ())) == 4:  # (else the record check says why)
        out["q_body_to_ned"] = list(normalized(out["q_body_to_ned"]))
    return out
