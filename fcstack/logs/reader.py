"""Read a flight log, complete or cut short by a crash.

One sequential pass over the records (no footer needed): a file without footer, for instance from a
killed process, yields every complete chunk and then ends in a short read; that is reported as
``complete=False``, not as an error. CRCs are checked so a half-written chunk is never half-read.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from google.protobuf.message import DecodeError
from mcap.exceptions import InvalidMagic, McapError
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from zstandard import ZstdError

from fcstack.logs import proto
from fcstack.logs.errors import LogError
from fcstack.logs.schema import (
    FORMAT_NAME,
    FORMAT_VERSION,
    META_FCSTACK,
    RAW_TOPICS,
    RPM_TOPIC,
    STEP_TOPIC,
    STEP_TOPICS,
)
from fcstack.logs.validate import check_record

# A short or damaged tail shows up as any of these: EOF, struct, record length, CRC (ValueError),
# zstd or lz4 (RuntimeError) decompression, or a huge bogus length.
_TRUNCATION_ERRORS = (McapError, struct.error, ValueError, RuntimeError, ZstdError, MemoryError)
_MAGIC = b"\x89MCAP0\r\n"
_DIRECTION_OF = {topic: d for d, topic in RAW_TOPICS.items()}


@dataclass(frozen=True, slots=True)
class LogRecord:
    log_time_ns: int
    data: object  # a dict for every fcstack topic (JSON or protobuf); a protobuf message on /foxglove/*


@dataclass(frozen=True, slots=True)
class RawFrame:
    log_time_ns: int
    direction: str  # "rx" or "tx"
    data: bytes


@dataclass
class FlightLog:
    """A flight log in memory; every list is sorted by log time (ties keep write order)."""

    path: Path
    complete: bool
    truncation: str  # why reading stopped early, "" for a complete file
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    channels: dict[str, str] = field(default_factory=dict)  # topic -> message encoding
    messages: dict[str, list[LogRecord]] = field(default_factory=dict)  # JSON topics
    raw: dict[str, list[RawFrame]] = field(default_factory=lambda: {"rx": [], "tx": []})
    counts: dict[str, int] = field(default_factory=dict)  # topic -> messages, loaded or not
    spans: dict[str, tuple[int, int]] = field(default_factory=dict)  # topic -> first, last log time (ns)
    start_ns: int | None = None  # first and last log time over all messages, loaded or not
    end_ns: int | None = None

    def topic(self, name: str) -> list[LogRecord]:
        return self.messages.get(name, [])

    @property
    def events(self) -> list[LogRecord]:
        return self.topic("/events")

    @property
    def info(self) -> dict[str, str]:
        return self.metadata.get(META_FCSTACK, {})

    @property
    def time_base(self) -> str:
        return self.info.get("time_base", "")

    def raw_stream(self, direction: str) -> bytes:
        """One direction's bytes in log-time order, ready for any MAVLink parser."""
        return b"".join(f.data for f in self.raw[direction])


def read_log(path: str | Path, topics: Iterable[str] | None = None) -> FlightLog:
    """Load a flight log; LogError (one line) if it is missing, not MCAP, or not an fcstack log.

    ``topics`` limits what is decoded and kept (e.g. ``["/events"]``); every message is still counted.
    """
    path = Path(path)
    wanted = None if topics is None else frozenset(topics)
    try:
        with open(path, "rb") as f:
            head = f.read(len(_MAGIC))
            _check_magic(path, head)
            f.seek(0)
            log = _read_records(path, f, wanted)
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    _check_ours(log)
    for records in log.messages.values():
        records.sort(key=_log_time)
    for frames in log.raw.values():
        frames.sort(key=_log_time)
    return log


def _log_time(item) -> int:
    return item.log_time_ns


def _check_magic(path: Path, head: bytes) -> None:
    if not head:
        raise LogError(f"{path}: empty file (0 bytes), not a flight log")
    if head != _MAGIC[: len(head)]:
        raise LogError(f"{path}: not an MCAP file (bad magic bytes)")
    if len(head) < len(_MAGIC):
        raise LogError(f"{path}: MCAP file cut short inside its magic bytes ({len(head)} bytes)")


def _read_records(path: Path, f, wanted: frozenset[str] | None) -> FlightLog:
    log = FlightLog(path=path, complete=False, truncation="", metadata={}, attachments={})
    channels: dict[int, Channel] = {}
    decoders = _Decoders()
    seen_header = False
    try:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Message):
                _add_message(log, channels, record, wanted, decoders)
            elif isinstance(record, Channel):
                channels[record.id] = record
                log.channels[record.topic] = record.message_encoding
            elif isinstance(record, Schema):
                decoders.schemas[record.id] = record
            elif isinstance(record, Metadata):
                log.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment):
                log.attachments[record.name] = bytes(record.data)
            elif isinstance(record, Header):
                seen_header = True
            elif isinstance(record, Footer):
                log.complete = True
    except InvalidMagic:
        log.complete = False
        log.truncation = "bad magic bytes after the footer"
    except _TRUNCATION_ERRORS as exc:
        log.complete = False
        log.truncation = f"file ends early or is damaged after {f.tell()} bytes ({_why(exc)})"
    else:
        if not log.complete:
            log.truncation = "no footer"
    if not seen_header and not log.metadata:
        raise LogError(f"{path}: MCAP file cut short before its header ({f.tell()} bytes)")
    return log


def _why(exc: Exception) -> str:
    name = type(exc).__name__
    if isinstance(exc, struct.error) or name == "EndOfFile":
        return "short read"
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{name}: {text}" if text else name


class _Decoders:
    """Protobuf message classes per schema, built from the file's own descriptors on first use."""

    def __init__(self):
        self.schemas: dict[int, Schema] = {}
        self._by_channel: dict[int, type | None] = {}
        self._classes: dict[bytes, dict[str, type]] = {}

    def message_class(self, channel: Channel) -> type | None:
        try:
            return self._by_channel[channel.id]
        except KeyError:
            pass
        cls = None
        schema = self.schemas.get(channel.schema_id)
        if schema is not None and schema.encoding == "protobuf":
            classes = self._classes.get(schema.data)
            if classes is None:
                try:
                    classes = proto.message_classes(bytes(schema.data))
                except Exception:  # noqa: BLE001 (a damaged or hostile descriptor: its messages stay undecoded)
                    classes = {}
                self._classes[schema.data] = classes
            cls = classes.get(schema.name)
        self._by_channel[channel.id] = cls
        return cls


def _undecodable(data) -> dict:
    return {"undecodable": bytes(data).hex()}


_DECODE_ERRORS = (DecodeError, ValueError, RecursionError)


def _decode(decoders: _Decoders, channel: Channel, message: Message):
    """The protobuf message ``message`` holds; one of ``_DECODE_ERRORS`` if it cannot be decoded."""
    cls = decoders.message_class(channel)
    if cls is None:
        raise DecodeError("no protobuf schema for the channel")
    return cls.FromString(bytes(message.data))


def _count(log: FlightLog, topic: str, first: int, last: int, n: int = 1) -> None:
    log.counts[topic] = log.counts.get(topic, 0) + n
    span = log.spans.get(topic)
    log.spans[topic] = (first, last) if span is None else (min(span[0], first), max(span[1], last))
    if log.start_ns is None or first < log.start_ns:
        log.start_ns = first
    if log.end_ns is None or last > log.end_ns:
        log.end_ns = last


def _schema_is(decoders: _Decoders, channel: Channel, message_name: str) -> bool:
    schema = decoders.schemas.get(channel.schema_id)
    return schema is not None and schema.name == proto.full_name(message_name)


def _add_batch(log: FlightLog, channel: Channel, message: Message, wanted, decoders) -> bool:
    """A format 3 raw channel's ``MavlinkBatch``: every datagram counted and kept with its own log time.
    False if the message is not one (format 2's ``MavlinkBytes``, or another schema)."""
    if not _schema_is(decoders, channel, proto.MAVLINK_BATCH):
        return False
    t = message.log_time
    try:
        batch = _decode(decoders, channel, message)
        if len(batch.time_offset_ns) != len(batch.data):
            raise DecodeError("as many times as datagrams")
        times = [t + d for d in batch.time_offset_ns]
    except _DECODE_ERRORS:
        _count(log, channel.topic, t, t)  # a damaged batch: counted as one message, its bytes not passed on
        return True
    if not times:
        return True
    _count(log, channel.topic, min(times), max(times), len(times))
    if wanted is None or channel.topic in wanted:
        direction = _DIRECTION_OF[channel.topic]
        log.raw[direction].extend(RawFrame(ti, direction, bytes(d)) for ti, d in zip(times, batch.data))
    return True


def _add_step(log: FlightLog, channel: Channel, message: Message, wanted, decoders) -> None:
    """A ``/step`` message (format 3): its parts become records of ``/nav``, ``/reference``, ``/control``
    and ``/motor_cmd``, as if written one by one, so every reader sees the same topics in each format."""
    t = message.log_time
    try:
        step = _decode(decoders, channel, message)
    except _DECODE_ERRORS:
        _count(log, STEP_TOPIC, t, t)  # a damaged step: counted and kept as such
        if wanted is None or STEP_TOPIC in wanted:
            log.messages.setdefault(STEP_TOPIC, []).append(LogRecord(t, _undecodable(message.data)))
        return
    for part, topic in zip(proto.STEP_PARTS, STEP_TOPICS):
        if not step.HasField(part[0]):
            continue
        _count(log, topic, t, t)
        log.channels.setdefault(topic, channel.message_encoding)
        if wanted is not None and topic not in wanted:
            continue
        data = proto.to_dict(getattr(step, part[0]))
        check_record(log.path, topic, data)
        log.messages.setdefault(topic, []).append(LogRecord(t, data))


def _add_rpms(log: FlightLog, channel: Channel, message: Message, wanted, decoders) -> bool:
    """A format 4 ``MotorRpms`` message: each reading a ``/motor_rpm`` record of its own, with its own log
    time, as format 3 wrote them. False if the message is not one (a ``MotorRpm`` of an older log)."""
    if not _schema_is(decoders, channel, proto.RPM_MESSAGE):
        return False
    t = message.log_time
    try:
        rpms = _decode(decoders, channel, message)
        columns = (rpms.index, rpms.rpm, rpms.omega_rad_s, rpms.time_offset_ns)
        if len({len(c) for c in columns}) != 1:
            raise DecodeError("as many indexes, speeds and times as readings")
    except _DECODE_ERRORS:
        _count(log, RPM_TOPIC, t, t)  # a damaged round: counted and kept as such
        if wanted is None or RPM_TOPIC in wanted:
            log.messages.setdefault(RPM_TOPIC, []).append(LogRecord(t, _undecodable(message.data)))
        return True
    if not rpms.index:
        return True
    times = [t + d for d in rpms.time_offset_ns]
    _count(log, RPM_TOPIC, min(times), max(times), len(times))
    if wanted is None or RPM_TOPIC in wanted:
        for ti, i, rpm, omega in zip(times, *columns[:3]):
            data = {"index": i, "rpm": rpm, "omega_rad_s": omega}
            check_record(log.path, RPM_TOPIC, data)
            log.messages.setdefault(RPM_TOPIC, []).append(LogRecord(ti, data))
    return True


def _add_message(log: FlightLog, channels: dict[int, Channel], message: Message, wanted, decoders) -> None:
    channel = channels.get(message.channel_id)
    if channel is None:
        return  # a message before its channel record: not written by a valid MCAP writer
    topic = channel.topic
    if topic == RPM_TOPIC and channel.message_encoding == "protobuf" and _add_rpms(
            log, channel, message, wanted, decoders):
        return
    if topic == STEP_TOPIC and channel.message_encoding == "protobuf" and schema_package(channel, decoders) == \
            proto.PACKAGE:
        _add_step(log, channel, message, wanted, decoders)
        return
    direction = _DIRECTION_OF.get(topic)
    if direction is not None and channel.message_encoding == "protobuf" and _add_batch(
            log, channel, message, wanted, decoders):
        return
    t = message.log_time
    _count(log, topic, t, t)
    if wanted is not None and topic not in wanted:
        return
    encoding = channel.message_encoding
    if encoding == "json":
        try:
            data = json.loads(message.data)
        except ValueError:
            data = _undecodable(message.data)
    elif encoding == "protobuf":
        try:
            data = _decode(decoders, channel, message)
        except _DECODE_ERRORS:
            if direction is not None:
                return  # a damaged raw frame: counted, not passed on to a MAVLink parser as if intact
            data = _undecodable(message.data)
        else:
            if direction is not None:
                data = data.data
            elif schema_package(channel, decoders) == proto.PACKAGE:
                data = proto.to_dict(data)
    else:
        data = bytes(message.data)  # format 1 raw channels (mavlink2): the bytes themselves
    if direction is not None:
        log.raw[direction].append(RawFrame(message.log_time, direction, bytes(data)))
        return
    if not (isinstance(data, dict) and "undecodable" in data):  # a damaged message is kept as such, counted
        check_record(log.path, topic, data)  # valid MCAP with the wrong content is a LogError here, not later
    log.messages.setdefault(topic, []).append(LogRecord(message.log_time, data))


def schema_package(channel: Channel, decoders: _Decoders) -> str:
    schema = decoders.schemas.get(channel.schema_id)
    return schema.name.split(".", 1)[0] if schema is not None else ""


def _check_ours(log: FlightLog) -> None:
    own = log.metadata.get(META_FCSTACK)
    if own is None:
        if log.complete:
            raise LogError(
                f"{log.path}: MCAP file without fcstack metadata (no '{META_FCSTACK}' record): "
                "not an fcstack flight log"
            )
        raise LogError(
            f"{log.path}: MCAP file without fcstack metadata (no '{META_FCSTACK}' record; {log.truncation})"
        )
    if own.get("format") != FORMAT_NAME:
        raise LogError(
            f"{log.path}: '{META_FCSTACK}' metadata names format {own.get('format')!r}, not {FORMAT_NAME!r}"
        )
    try:
        version = int(own.get("format_version", ""))
    except ValueError:
        raise LogError(f"{log.path}: '{META_FCSTACK}' metadata has no valid format_version") from None
    if version > FORMAT_VERSION:
        raise LogError(
            f"{log.path}: log format version {version} is newer than this fcstack reads ({FORMAT_VERSION})"
        )
    if not own.get("time_base"):
        raise LogError(f"{log.path}: '{META_FCSTACK}' metadata has no time_base")
