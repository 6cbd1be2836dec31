"""Flight log writer: the control loop enqueues, a background thread encodes and writes MCAP.

The caller's ``write`` only appends a tuple to a deque (well under a microsecond); encoding (struct-
packed protobuf, about 2 us a message), the Foxglove channels, compression and file I/O run on the
writer thread. The MCAP container is written by ``foxglove-sdk``'s writer (Rust: about 1 us a message
against 10 us for the pure-Python ``mcap`` writer, which matters because the writer thread shares the
GIL with the control loop). Objects handed to ``write`` are encoded later, so pass values that are
not mutated afterwards (tuples, dataclasses such as ``NavSample``, fresh dicts).

Crash safety: metadata and attachments are written and flushed before the first message, and complete
chunks are flushed every ``flush_interval_s`` (0.5 s: a real-time log 2-3 % smaller than at 0.25 s, from
fewer, larger zstd chunks), so a killed process loses at most that much plus one poll;
``fcstack.logs.reader`` recovers the rest of a file without footer.
"""

from __future__ import annotations

import atexit
import contextlib
import struct
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from fcstack.core.interrupts import hold, release
from fcstack.core.wire import MOTOR_COUNT
from fcstack.logs.encode import to_json_bytes
from fcstack.logs.errors import LogError
from fcstack.logs.metadata import fcstack_record, media_type, stringify
from fcstack.logs.paths import default_log_path
from fcstack.logs.proto import MESSAGES, RAW_BATCH, RPM_MESSAGE, Encoder, mavlink_batch
from fcstack.logs.scene import FoxgloveScene
from fcstack.logs.schema import (
    CHANNELS,
    EVENT_KINDS,
    FOXGLOVE_TOPICS,
    META_FCSTACK,
    META_RAW_OMITTED,
    PROFILE,
    PROTO_MESSAGES,
    RAW_CAPTURE_FULL,
    RAW_CAPTURE_KEY,
    RAW_CAPTURE_NO_STREAM,
    RAW_TOPICS,
    RPM_TOPIC,
    STEP_TOPIC,
)
from fcstack.logs.steprow import StepPacker, StepRow, step_contents
from fcstack.logs.stream import stream_frames

__all__ = ["FlightLogWriter", "LogStats", "default_log_path"]

_CHUNK_SIZE = 4 << 20  # chunks are closed by the flush timer; this only bounds a burst
# Messages encoded between voluntary GIL releases (sleep(0)): without them a waking control loop can
# wait for the GIL until the 5 ms switch interval forces a handover; with them, about 8 x 15 us.
_YIELD_EVERY = 8
_MAX_ERROR_EVENTS = 10
_IDLE_GRACE_S = 0.2  # the writer thread takes over when the loop has offered no idle time for this long
_IDLE_BACKLOG = 20_000  # ... or when this many messages wait (a loop that is idle too rarely)
_U64 = 1 << 64
_U32 = 1 << 32
_RPM_KEYS = frozenset(f.name for f in MESSAGES["MotorRpm"])  # index, rpm, omega_rad_s
_RPM_ROW = struct.Struct("<Iff")  # MotorRpm's fixed32 index and float speeds


@dataclass(frozen=True, slots=True)
class LogStats:
    """What ``close()`` reports: every enqueued message is either written or counted here."""

    path: Path | None  # None for a writer without file (live view only)
    messages: int  # written, including the writer's own events
    dropped: int  # refused because the queue was full, or left behind by a failed writer
    encode_errors: int  # messages that could not be encoded (reported in /events)
    size_bytes: int
    complete: bool  # the footer and summary were written
    error: str  # "" unless writing failed


class FlightLogWriter:
    """Write one flight log. ``metadata`` maps record names to string maps, ``attachments`` names to bytes.

    ``path=None``: no file; the records only reach other sinks of ``context`` (a live view's server).

    The time base (how log time was taken: ``schema.TIME_BASE_LOCKSTEP`` or ``TIME_BASE_REAL_TIME``,
    both UTC) is given as ``time_base=`` or as ``metadata["fcstack"]["time_base"]``.
    ``float_digits=9`` rounds floats in JSON messages to 9 significant digits (exact for float32).
    ``foxglove=False`` leaves out the ``/foxglove/*`` channels derived from the flight's records.
    ``raw_stream=False`` leaves the 250 Hz stream's frames out of the raw channels (``fcstack.logs.stream``;
    counted in the ``raw_omitted`` metadata record at the end); the default keeps every frame.
    """

    def __init__(
        self,
        path: str | Path | None,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        attachments: Mapping[str, bytes | str] | None = None,
        *,
        time_base: str | None = None,
        command_line: str | None = None,
        overwrite: bool = False,
        queue_limit: int = 200_000,
        flush_interval_s: float = 0.5,
        poll_s: float = 0.01,
        float_digits: int | None = None,
        foxglove: bool = True,
        raw_stream: bool = True,
    ) -> None:
        self.path = None if path is None else Path(path)
        records = stringify(metadata or {})
        own = fcstack_record(records.pop(META_FCSTACK, {}), time_base, command_line)
        own[RAW_CAPTURE_KEY] = RAW_CAPTURE_FULL if raw_stream else RAW_CAPTURE_NO_STREAM
        blobs = _attachment_bytes(attachments or {})
        try:
            self._file = _File(_open(self.path, overwrite))
        except FileExistsError:
            raise LogError(f"{self.path}: file exists; a flight log is never overwritten") from None
        except OSError as exc:
            raise LogError(f"cannot create log {self.path}: {exc.strerror or exc}") from None

        try:
            codes = self._start(own, records, blobs)
        except (OSError, RuntimeError) as exc:  # the MCAP writer reports I/O errors as RuntimeError
            exc = self._file.error or exc
            with contextlib.suppress(Exception):  # a writer left to the garbage collector may outlive Python
                self._mcap.close()
            with contextlib.suppress(OSError):
                self._file.close()
                if not overwrite:
                    self.path.unlink()
            raise LogError(f"cannot write log {self.path}: {exc.strerror or exc}") from None

        self._codes = {t: c for t, c in codes.items() if t not in FOXGLOVE_TOPICS}  # written by the scene only
        self._scene_codes = {t: codes[t] for t in FOXGLOVE_TOPICS}
        self._scene = FoxgloveScene() if foxglove else None
        self._scene_of = {codes[t]: t for t in ("/nav", "/reference", "/truth", "/events", STEP_TOPIC)} if foxglove else {}
        self._step_id = codes[STEP_TOPIC]
        self._raw_codes = {d: codes[t] for d, t in RAW_TOPICS.items()}
        self._batches: dict[int, list[tuple[int, bytes]]] = {c: [] for c in self._raw_codes.values()}
        self._raw_stream = bool(raw_stream)
        self._omitted = {d: 0 for d in self._raw_codes}  # stream frames left out, per direction
        self._rpm_id = codes[RPM_TOPIC]
        self._rpm_encoder = Encoder(RPM_MESSAGE)
        self._rpms: list[tuple[int, int, float, float]] = []  # (log time ns, index, rpm, omega): one round
        self._rpm_unknown: set[str] = set()  # keys of /motor_rpm readings not in the schema, reported
        self._events_id = codes["/events"]
        self._kinds = frozenset(EVENT_KINDS)
        self._queue: deque = deque()
        self._limit = int(queue_limit)
        self._dropped = dict.fromkeys(codes.values(), 0)
        self._written = 0
        self._lock = threading.Lock()  # one drainer at a time: the loop's idle time or the writer thread
        self._idle_at = 0.0  # when the loop last offered idle time
        self._next_flush = time.monotonic() + float(flush_interval_s)
        self._flushed = 0  # messages known to be in the file (written before the last good flush)
        self._lost_buffered = 0
        self._encode_errors = 0
        self._last_time_ns = 0
        self._error = ""
        self._flush_interval_s = float(flush_interval_s)
        self._poll_s = float(poll_s)
        self._float_digits = None if float_digits is None else int(float_digits)
        self._stop = threading.Event()
        self._close_lock = threading.Lock()
        self._stats: LogStats | None = None
        self._thread = threading.Thread(target=self._run, name="fcstack-log-writer", daemon=True)
        self._thread.start()
        atexit.register(self.close)

    def _start(
        self, own: dict[str, str], records: dict[str, dict[str, str]], blobs: dict[str, bytes]
    ) -> dict:
        """Header, metadata, attachments and channels, flushed before any message."""
        self.context = foxglove.Context()  # a live view may add a WebSocket server to it
        # Single-threaded compression: zstd's worker threads would take the cores the loop and the SITL use.
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=_CHUNK_SIZE, profile=PROFILE,
                                   compression_threads=0)
        self._mcap = _NoFile() if self.path is None else foxglove.open_mcap(
            self._file, context=self.context, writer_options=options)
        self._file.check()
        self._mcap.write_metadata(META_FCSTACK, own)
        for name, record in records.items():
            self._mcap.write_metadata(name, record)
        created_ns = time.time_ns()
        for name, data in blobs.items():
            self._mcap.attach(log_time=created_ns, create_time=created_ns, name=name, media_type=media_type(name),
                              data=data)
        self._channels: list[foxglove.Channel] = []
        self._topic_of: dict[int, str] = {}
        self._json: set[int] = set()
        self._encoders: dict[int, Encoder] = {}
        self._raw: set[int] = set()
        codes: dict[str, int] = {}
        for cid, spec in enumerate(CHANNELS):
            schema = foxglove.Schema(name=spec.schema_name, encoding=spec.schema_encoding, data=spec.schema_bytes())
            self._channels.append(foxglove.Channel(spec.topic, message_encoding=spec.message_encoding, schema=schema,
                                                   context=self.context))
            codes[spec.topic] = cid
            self._topic_of[cid] = spec.topic
            if spec.message_encoding == "json":
                self._json.add(cid)
            elif spec.topic in PROTO_MESSAGES:
                self._encoders[cid] = Encoder(PROTO_MESSAGES[spec.topic])
            elif spec.topic == STEP_TOPIC:
                self._encoders[cid] = self._step_packer = StepPacker()
            elif spec.topic in RAW_TOPICS.values():
                self._raw.add(cid)
        # The SDK channel's own log(), without the Python wrapper's per-call checks (bytes are ours).
        self._logs = [channel.base.log for channel in self._channels]
        self._mcap.flush()  # a truncated file keeps its metadata and attachments
        self._file.check()
        return codes

    # -- caller side: cheap, no encoding, never blocks ------------------------------------------

    def write(self, topic: str, log_time_ns: int, obj) -> None:
        """Enqueue one message: a mapping or dataclass on its topic; on ``/step`` a ``StepRow`` (the
        loop's form: packed in one call) or a tuple of the four parts' mappings; on ``/motor_rpm`` also an
        ``(index, rpm, omega_rad_s)`` tuple."""
        try:
            cid = self._codes[topic]
        except KeyError:
            raise self._rejected(f"unknown log topic {topic!r}") from None
        q = self._queue
        if len(q) < self._limit:
            q.append((cid, log_time_ns, obj))
        else:
            self._dropped[cid] += 1

    def write_raw(self, direction: str, log_time_ns: int, data: bytes, delivered: bool | None = None) -> None:
        """Enqueue raw MAVLink bytes, ``direction`` "rx" (received) or "tx" (sent). Without ``raw_stream``
        a datagram of the 250 Hz stream alone is counted instead. ``delivered``: what the link's decoder
        made of a received datagram (``MavlinkCodec.intact``): True, every byte in frames it checked and
        delivered (counted without checking the CRCs again); False, it refused some (kept whole, as
        evidence); None, not known (counted if its CRCs check)."""
        try:
            cid = self._raw_codes[direction]
        except KeyError:
            raise self._rejected(f"raw direction must be 'rx' or 'tx', not {direction!r}") from None
        if type(data) is not bytes:
            data = bytes(data)  # a reused receive buffer would change under the writer thread
        if not self._raw_stream and delivered is not False:
            # Counted here rather than queued: the stream is most datagrams, each a piece of idle work.
            n = stream_frames(data, check_crc=direction == "rx" and not delivered)  # what was sent was framed here
            if n:
                self._omitted[direction] += n
                return
        q = self._queue
        if len(q) < self._limit:
            q.append((cid, log_time_ns, data))
        else:
            self._dropped[cid] += 1

    def event(self, log_time_ns: int, kind: str, text: str, **fields) -> None:
        """Enqueue an event on ``/events``; ``kind`` is one of arm, disarm, watchdog, rejected, info, error."""
        if kind not in self._kinds:
            raise LogError(f"event kind must be one of {', '.join(EVENT_KINDS)}, not {kind!r}")
        self.write("/events", log_time_ns, (kind, str(text), fields))

    @property
    def error(self) -> str:
        """Empty while writing works; otherwise why the writer thread stopped (later messages count as dropped)."""
        return self._error

    def _rejected(self, reason: str) -> LogError:
        if self._stop.is_set():
            return LogError(f"log {self.path} is closed")
        return LogError(reason)

    # -- closing ---------------------------------------------------------------------------------

    def close(self) -> LogStats:
        """Write what is queued, a final error event if anything was dropped, and the footer. Idempotent.
        A stop signal meanwhile waits until the log is whole."""
        hold()
        try:
            return self._close()
        finally:
            release()

    def _close(self) -> LogStats:
        with self._close_lock:
            if self._stats is not None:
                return self._stats
            self._stop.set()
            self._codes = {}
            self._raw_codes = {}
            self._thread.join()
            atexit.unregister(self.close)
            left = len(self._queue)  # only a failed writer, or a write racing close, leaves any
            self._queue.clear()
            try:
                size = 0 if self.path is None else self.path.stat().st_size
            except OSError:
                size = 0
            self._stats = LogStats(
                path=self.path,
                messages=self._written,
                dropped=sum(self._dropped.values()) + left + self._lost_buffered,
                encode_errors=self._encode_errors,
                size_bytes=size,
                complete=not self._error,
                error=self._error,
            )
            return self._stats

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- writer thread ---------------------------------------------------------------------------

    # -- draining: in the control loop's idle time, else on the writer thread --------------------

    def idle_work(self) -> bool:
        """Encode and write one queued message, or flush if a flush is due; False if there was nothing to do.

        The control loop calls this while it waits for its next input (``fcstack.runtime.idle``): the
        work then never competes with a step for the GIL, and a step that arrives meanwhile waits
        for one message (a few microseconds), not for a writer thread's time slice. The writer
        thread keeps doing the work whenever the loop has not (other callers, a loop never idle). The
        flush is here too: the SDK compresses and writes a chunk holding the GIL (about 0.1 ms for a
        quarter second of a real-time flight, 1-2 ms in lockstep), so it stalls the loop wherever it
        runs; here it runs right after a step, not when a sample arrives.
        """
        if self._limit == 0:
            return False
        # A stop signal waits for this piece: cut halfway, it wrote a message twice or kept the lock.
        hold()
        try:
            if not self._lock.acquire(blocking=False):
                return False
            try:
                self._idle_at = time.monotonic()
                if self._idle_at >= self._next_flush:
                    self._flush(self._idle_at)
                    return True
                q = self._queue
                if not q:
                    return False
                cid = q[0][0]
                self._take(*q[0])
                q.popleft()
                # A round of rotor speeds (a datagram's four readings, queued together) is one piece.
                while cid == self._rpm_id and self._rpms and q and q[0][0] == cid:
                    self._take(*q[0])
                    q.popleft()
                return True
            except Exception as exc:  # noqa: BLE001 (the flight goes on; the failure is reported by close())
                self._fail(exc)
                return False
            finally:
                self._lock.release()
        finally:
            release()

    def _flush(self, now: float) -> None:
        self._put_batches()
        self._mcap.flush()
        self._file.check()
        self._flushed = self._written
        self._next_flush = now + self._flush_interval_s

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                # Leave the encoding to the loop's idle time while it keeps up; take over when it does not.
                if now - self._idle_at > _IDLE_GRACE_S or len(self._queue) > _IDLE_BACKLOG:
                    with self._lock:
                        self._drain()
                        if time.monotonic() >= self._next_flush:
                            self._flush(time.monotonic())
                self._stop.wait(self._poll_s)
            with self._lock:
                self._drain()
                self._put_batches()
                self._write_summary_event()
                if not self._raw_stream:
                    self._mcap.write_metadata(META_RAW_OMITTED, {f"{d}_frames": str(n) for d, n in self._omitted.items()})
                self._mcap.close()
                self._file.check()
                self._file.close()
        except Exception as exc:  # noqa: BLE001 (disk full, file gone: report via error/close(), keep flying)
            self._fail(exc)

    def _fail(self, exc: Exception) -> None:
        exc = self._file.error or exc
        detail = (exc.strerror or exc) if isinstance(exc, OSError) else exc
        self._error = f"writing {self.path} failed: {type(exc).__name__}: {detail}"
        # What the MCAP writer buffered since its last good flush is lost with the file: count it so.
        self._lost_buffered = self._written - self._flushed + sum(len(f) for f in self._batches.values())
        self._batches = {c: [] for c in self._batches}
        self._written = self._flushed
        self._limit = 0  # from now on every write() is counted as dropped, nothing piles up
        with contextlib.suppress(Exception):
            self._mcap.close()
        with contextlib.suppress(OSError, ValueError):
            self._file.close()

    def _drain(self) -> None:
        q = self._queue
        pop = q.popleft
        n = 0
        while q and self._limit:
            self._take(*q[0])
            pop()  # only once written: after a failure the message still counts as dropped
            n += 1
            if n % _YIELD_EVERY == 0:
                time.sleep(0)

    def _take(self, cid: int, log_time_ns, obj) -> None:
        """One queued message: the loop's two high-rate records (a step's row, a rotor-speed tuple) by a
        short path, anything else (and whatever that path refuses) by ``_add``, which reports what is wrong."""
        if type(log_time_ns) is int and 0 <= log_time_ns < _U64:
            if cid == self._step_id and type(obj) is StepRow:
                try:
                    data = self._step_packer.encode(obj)
                except (TypeError, ValueError, OverflowError, RecursionError, KeyError):
                    self._add(cid, log_time_ns, obj)  # the same error again, reported as for any message
                    return
                if self._step_packer.unknown:
                    self._report_unknown(cid, self._step_packer, log_time_ns)
                self._put(cid, log_time_ns, data, 3 if obj.control is None else 4)  # a record for each part
                scene = self._scene
                if scene is not None and log_time_ns >= scene.quiet_until_ns:  # at 25 Hz, of 250 steps a second
                    self._add_scene("/nav", log_time_ns, obj.nav)
                    self._add_scene("/reference", log_time_ns, obj.ref)
                return
            if cid == self._rpm_id and type(obj) is tuple and len(obj) == 3:
                try:
                    self._batch_rpm(log_time_ns, obj)
                    return
                except ValueError:
                    pass  # reported by _add
        self._add(cid, log_time_ns, obj)

    def _add(self, cid: int, log_time_ns, obj) -> None:
        when = self._last_time_ns  # the error event's time when the message's own is unusable
        try:
            if type(log_time_ns) is not int:
                log_time_ns = int(log_time_ns)
            if not 0 <= log_time_ns < _U64:
                raise ValueError(f"log time {log_time_ns} ns is outside 0..2^64")
            when = log_time_ns
            if cid == self._events_id and type(obj) is tuple:
                kind, text, fields = obj
                obj = {"kind": kind, "text": text, "fields": fields}
            if cid == self._rpm_id:
                self._batch_rpm(log_time_ns, obj)
                return
            encoder = self._encoders.get(cid)
            count = 1
            if encoder is not None:
                data = encoder.encode(obj)
                if encoder.unknown:
                    self._report_unknown(cid, encoder, when)
                if cid == self._step_id:
                    count, nav, ref = step_contents(obj)  # readers see each part as a record
            elif cid in self._json:
                data = to_json_bytes(obj, self._float_digits)
            else:
                self._batch(cid, log_time_ns, _as_bytes(obj))
                return
        except (TypeError, ValueError, OverflowError, RecursionError, KeyError) as exc:
            self._encode_errors += 1
            if self._encode_errors <= _MAX_ERROR_EVENTS:
                self._own_event(
                    "error",
                    f"cannot log a message on {self._topic_of[cid]}: {exc}",
                    {"topic": self._topic_of[cid]},
                    when,
                )
            return
        self._put(cid, log_time_ns, data, count)
        topic = self._scene_of.get(cid)
        if topic == STEP_TOPIC and log_time_ns >= self._scene.quiet_until_ns:  # at 25 Hz, of 250 steps a second
            if nav is not None:
                self._add_scene("/nav", log_time_ns, nav)
            if ref is not None:
                self._add_scene("/reference", log_time_ns, ref)
        elif topic is not None:
            self._add_scene(topic, log_time_ns, obj)

    def _add_scene(self, topic: str, log_time_ns: int, obj) -> None:
        try:
            derived = self._scene.feed(topic, log_time_ns, obj)
        except Exception as exc:  # noqa: BLE001 (derived view data: a failure costs it, never the flight's records)
            self._encode_errors += 1
            if self._encode_errors <= _MAX_ERROR_EVENTS:
                self._own_event("error", f"cannot derive Foxglove messages from {topic}: {exc}", {"topic": topic},
                                log_time_ns)
            return
        codes = self._scene_codes
        for fox_topic, t, data in derived:
            self._put(codes[fox_topic], t, data)

    def _report_unknown(self, cid: int, encoder: Encoder, when: int) -> None:
        names = sorted(encoder.unknown)
        encoder.unknown.clear()
        self._own_event("error", f"{self._topic_of[cid]}: keys not in the {encoder.name} schema were not logged: "
                        + ", ".join(names), {"topic": self._topic_of[cid], "keys": names}, when)

    def _put(self, cid: int, log_time_ns: int, data: bytes, count: int = 1) -> None:
        self._logs[cid](data, log_time_ns)
        self._written += count
        self._last_time_ns = max(self._last_time_ns, log_time_ns)

    def _batch(self, cid: int, log_time_ns: int, data: bytes) -> None:
        """Raw bytes wait for a batch (``MavlinkBatch``), written when full and before every flush (the
        stream's frames, unless ``raw_stream``, were only counted by ``write_raw``)."""
        frames = self._batches[cid]
        frames.append((log_time_ns, data))
        if len(frames) >= RAW_BATCH:
            self._put_batch(cid, frames)

    def _put_batch(self, cid: int, frames: list[tuple[int, bytes]]) -> None:
        first = min(t for t, _ in frames)
        self._batches[cid] = []
        self._put(cid, first, mavlink_batch(first, frames), len(frames))

    def _put_batches(self) -> None:
        for cid, frames in self._batches.items():
            if frames:
                self._put_batch(cid, frames)
        if self._rpms:
            self._put_rpms()

    def _batch_rpm(self, log_time_ns: int, reading) -> None:
        """A measured speed (already checked by the ``MotorRpm`` encoder) waits for its round: a
        ``MotorRpms`` message is written with every ``MOTOR_COUNT`` readings and before every flush.
        A reading is a mapping or object with ``index``, ``rpm`` and ``omega_rad_s``, or those three as a tuple."""
        if type(reading) is tuple and len(reading) == 3:
            values = reading
        elif isinstance(reading, dict):
            values = (reading.get("index"), reading.get("rpm"), reading.get("omega_rad_s"))
            unknown = reading.keys() - _RPM_KEYS - self._rpm_unknown
            if unknown:  # reported once, as the encoders do
                self._rpm_unknown |= unknown
                single = self._encoders[self._rpm_id]
                single.unknown.update(unknown)
                self._report_unknown(self._rpm_id, single, log_time_ns)
        else:
            values = (getattr(reading, "index", None), getattr(reading, "rpm", None), getattr(reading, "omega_rad_s", None))
        if None in values:
            raise ValueError("a measured speed needs its index, rpm and omega_rad_s")
        try:  # what packing the round would refuse (a type, a range) is refused here, alone
            _RPM_ROW.pack(*values)
        except (struct.error, OverflowError) as exc:
            raise ValueError(f"a measured speed: {exc}") from None
        if self._rpms and not 0 <= log_time_ns - self._rpms[0][0] < _U32:
            self._put_rpms()  # offsets are fixed32 from the round's first reading
        self._rpms.append((log_time_ns, *values))
        if len(self._rpms) >= MOTOR_COUNT:
            self._put_rpms()

    def _put_rpms(self) -> None:
        rows, self._rpms = self._rpms, []
        times, index, rpm, omega = zip(*rows)
        first = times[0]
        data = self._rpm_encoder.encode({"index": index, "rpm": rpm, "omega_rad_s": omega,
                                         "time_offset_ns": tuple(t - first for t in times)})
        self._put(self._rpm_id, first, data, len(rows))

    def _own_event(self, kind: str, text: str, fields: dict, log_time_ns: int | None = None) -> None:
        body = {"kind": kind, "text": text, "fields": fields}
        when = self._last_time_ns if log_time_ns is None else log_time_ns
        self._put(self._events_id, when, to_json_bytes(body))

    def _write_summary_event(self) -> None:
        dropped = {self._topic_of[c]: n for c, n in self._dropped.items() if n}
        total = sum(dropped.values())
        if total or self._encode_errors:
            text = f"log writer lost {total} message(s) to a full queue and {self._encode_errors} to encoding"
            self._own_event(
                "error",
                text,
                {"dropped": total, "dropped_by_topic": dropped, "encode_errors": self._encode_errors},
            )


def _open(path: Path | None, overwrite: bool):
    if path is None:
        return _NoFile()
    return open(path, "wb" if overwrite else "xb")  # noqa: SIM115 (lives until close)


class _NoFile:
    """No file: the writer only feeds its channels' other sinks (a live view's WebSocket server)."""

    def write(self, data) -> int:
        return len(data)

    def seek(self, offset: int, whence: int = 0) -> int:
        return 0

    def tell(self) -> int:
        return 0

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass

    def write_metadata(self, name, record) -> None:
        pass

    def attach(self, **kwargs) -> None:
        pass


class _File:
    """The log file as the MCAP writer sees it: the first I/O error is kept, since the writer only logs it."""

    def __init__(self, f):
        self._f = f
        self.error: OSError | None = None

    def _io(self, fn, *args):
        if self.error is not None:
            raise self.error
        try:
            return fn(*args)
        except OSError as exc:
            self.error = exc
            raise

    def write(self, data) -> int:
        return self._io(self._f.write, data)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._io(self._f.seek, offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        self._io(self._f.flush)

    def check(self) -> None:
        if self.error is not None:
            raise self.error

    def close(self) -> None:
        self._f.close()


def _attachment_bytes(attachments: Mapping[str, bytes | str]) -> dict[str, bytes]:
    out = {}
    for name, data in attachments.items():
        if isinstance(data, str):
            data = data.encode()
        elif isinstance(data, (bytearray, memoryview)):
            data = bytes(data)
        elif not isinstance(data, bytes):
            raise LogError(f"attachment {name!r} must be bytes or text, not {type(data).__name__}")
        out[str(name)] = data
    return out


def _as_bytes(obj) -> bytes:
    if isinstance(obj, bytes):
        return obj
    if isinstance(obj, (bytearray, memoryview)):
        return bytes(obj)
    raise TypeError(f"a raw MAVLink channel takes bytes, not {type(obj).__name__}")
