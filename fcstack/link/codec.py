"""Sans-I/O MAVLink 2 codec for the fcstack wire contract (no sockets, no clocks, no threads).

``MavlinkCodec.feed`` splits a byte stream into frames itself and builds the same message objects as
``pymavlink.dialects.v20.common`` (so ``get_type()``, fields, ``get_srcSystem()``... work as usual), but
at about a third of pymavlink's cost: one CRC call, one ``struct`` unpack and one constructor per
frame. Bad input (noise, truncated frames, CRC errors, unknown ids) never raises; it is counted.

The encoders pack payloads with precompiled ``struct`` formats, strip trailing zeros with
``bytes.rstrip`` (pymavlink walks the 140-byte ACTUATOR_OUTPUT_STATUS payload in a Python loop), and
frame, CRC and optionally sign them. Their output is byte-for-byte pymavlink's.
"""

from __future__ import annotations

import operator
import struct
from dataclasses import dataclass, fields

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.wire import ACTIVE_MASK, Peer
from fcstack.core.wire import MAVLINK1_HEADER_BYTES as _V1_HEADER_LEN
from fcstack.core.wire import MAVLINK1_STX as _V1
from fcstack.core.wire import MAVLINK2_HEADER_BYTES as _V2_HEADER_LEN
from fcstack.core.wire import MAVLINK2_SIGNATURE_BYTES as SIGNATURE_BLOCK_LEN
from fcstack.core.wire import MAVLINK2_STX as _V2
from fcstack.core.wire import MAVLINK_IFLAG_SIGNED as _IFLAG_SIGNED
from fcstack.link.signing import MavlinkSigning, SignatureVerdict

_CRC = struct.Struct("<H")


@dataclass(slots=True)
class LinkCounters:
    """What one codec has seen and produced; every dropped frame lands in exactly one drop counter."""

    frames_received: int = 0  # delivered by feed()
    frames_sent: int = 0  # produced by the encoders
    bytes_received: int = 0
    bytes_sent: int = 0
    crc_errors: int = 0
    parse_errors: int = 0  # noise runs, bad header flags, unknown ids, over-long payloads, undecodable
    wrong_source: int = 0  # good frames from a sysid/compid other than the expected peer
    seq_lost: int = 0  # frames missing according to the peer's MAVLink seq
    signature_failures: int = 0  # signed, but the HMAC does not match the key
    replayed: int = 0  # genuine signature, but a timestamp not newer than the stream's (or too old)
    unsigned_rejected: int = 0  # unsigned (or MAVLink 1) frame while a key is set
    signed_unexpected: int = 0  # a frame with the signed flag on a link without a key
    mavlink1_rejected: int = 0  # a good MAVLink 1 frame on this MAVLink 2 link
    truncated: int = 0  # datagram links: a frame cut by the end of its datagram (never carried over)

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _make_builder(cls: type[mavlink.MAVLink_message]):
    """Map a payload tuple (wire order) to constructor arguments exactly as pymavlink's ``decode``."""
    orders, lengths = cls.orders, cls.lengths
    fmt = cls.unpacker.format
    has_bytes = "s" in fmt or "c" in fmt
    if sum(lengths) == len(lengths):
        if orders == list(range(len(orders))) and not has_bytes:
            return lambda t: cls(*t)
        pick = operator.itemgetter(*orders) if len(orders) > 1 else (lambda t: (t[orders[0]],))
        if not has_bytes:
            return lambda t: cls(*pick(t))
        return lambda t: cls(*[a.rstrip(b"\x00") if type(a) is bytes else a for a in pick(t)])
    plan: list[int | slice] = []
    for order in orders:
        tip = sum(lengths[:order])
        n = lengths[order]
        plan.append(tip if n == 1 else slice(tip, tip + n))

    def build(t):
        args = []
        for p in plan:
            if type(p) is int:
                a = t[p]
            elif type(t[p.start]) is bytes:
                a = t[p.start]
            else:
                a = list(t[p])
            if type(a) is bytes:
                a = a.rstrip(b"\x00")
            args.append(a)
        return cls(*args)

    if not has_bytes and plan == [*range(len(plan) - 1), plan[-1]] and isinstance(plan[-1], slice):
        # Common shape (ATTITUDE_QUATERNION, ACTUATOR_OUTPUT_STATUS): scalars, then one trailing array.
        k, tail = len(plan) - 1, plan[-1]
        return lambda t: cls(*t[:k], list(t[tail]))
    return build


def _extra(cls: type[mavlink.MAVLink_message]) -> bytes:
    return bytes((cls.crc_extra,))


# msgid -> (class, crc_extra as one byte, full payload length, zero padding, unpack_from, builder)
_DECODERS = {
    msgid: (cls, _extra(cls), cls.unpacker.size, bytes(cls.unpacker.size), cls.unpacker.unpack_from,
            _make_builder(cls))
    for msgid, cls in mavlink.mavlink_map.items()
}


_HEARTBEAT_ID, _HEARTBEAT_EXTRA = mavlink.MAVLINK_MSG_ID_HEARTBEAT, _extra(mavlink.MAVLink_heartbeat_message)
_ATT_ID, _ATT_EXTRA = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, _extra(mavlink.MAVLink_attitude_quaternion_message)
_POS_ID, _POS_EXTRA = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, _extra(mavlink.MAVLink_local_position_ned_message)
_RPM_ID, _RPM_EXTRA = mavlink.MAVLINK_MSG_ID_RAW_RPM, _extra(mavlink.MAVLink_raw_rpm_message)
_AOS_ID, _AOS_EXTRA = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, _extra(mavlink.MAVLink_actuator_output_status_message)
_CMD_ID, _CMD_EXTRA = mavlink.MAVLINK_MSG_ID_COMMAND_LONG, _extra(mavlink.MAVLink_command_long_message)
_ACK_ID, _ACK_EXTRA = mavlink.MAVLINK_MSG_ID_COMMAND_ACK, _extra(mavlink.MAVLink_command_ack_message)
_TEXT_ID, _TEXT_EXTRA = mavlink.MAVLINK_MSG_ID_STATUSTEXT, _extra(mavlink.MAVLink_statustext_message)

_HEARTBEAT = struct.Struct("<IBBBBB")
_ATTITUDE_QUATERNION = struct.Struct("<I7f")  # repr_offset_q (16 zero bytes) is always truncated away
_LOCAL_POSITION_NED = struct.Struct("<I6f")
_RAW_RPM = struct.Struct("<fB")
_ACTUATOR_OUTPUT_STATUS = struct.Struct("<QI4f")  # actuator[4..31] are zero, so always truncated away
_COMMAND_LONG = struct.Struct("<7fHBBB")
_COMMAND_ACK = struct.Struct("<HBBiBB")
_STATUSTEXT = struct.Struct("<B50sHB")


def _strip(payload: bytes) -> bytes:
    # MAVLink 2 zero truncation; pymavlink keeps at least one byte.
    return payload.rstrip(b"\x00") or b"\x00"


class MavlinkCodec:
    """Frames and parses MAVLink 2 for one local identity (``sysid``, ``compid``).

    ``peer``: the (sysid, compid) whose frames are delivered; others are dropped and counted
    (``None`` delivers every source). ``signing``: sign everything sent and demand a genuine
    signature on everything received. ``datagrams``: each ``feed`` is one whole datagram (UDP), so a
    frame never spans two and a partial one at the end is dropped, not carried into the next.
    ``accept_mavlink1``: deliver MAVLink 1 frames (the contract's links are MAVLink 2 only).
    ``monitor``: a passive listener without the key (tests, tools): signed frames are delivered unverified.

    A frame whose signature block does not verify (or that claims one on a link without a key) is
    dropped and parsing resumes right after its CRC, so the 13 bytes it claimed are read again: a
    forged or cut signed frame never swallows the genuine frame behind it.
    """

    def __init__(
        self,
        sysid: int,
        compid: int,
        signing: MavlinkSigning | None = None,
        peer: Peer | None = None,
        datagrams: bool = False,
        accept_mavlink1: bool = False,
        monitor: bool = False,
    ) -> None:
        if not (0 <= sysid <= 255 and 0 <= compid <= 255):
            raise ValueError(f"sysid/compid must be 0..255, got {sysid}/{compid}")
        self.sysid = sysid
        self.compid = compid
        self.peer = peer
        self.signing = signing
        self.datagrams = datagrams
        self.accept_mavlink1 = accept_mavlink1
        self.monitor = monitor
        self.counters = LinkCounters()
        self._seq = 0
        self._pending = b""
        self._last_seq: dict[Peer, int] = {}
        self._iflags = _IFLAG_SIGNED if signing is not None else 0
        self._tails: dict[int, bytes] = {}
        # The bytes of the last feed if every one of them belonged to a delivered frame (whole, CRC and
        # signature checked), else None: a log counts such a datagram without checking it again.
        self.intact: bytes | None = None
        # Scratch pymavlink object for encode(): only its payload packing is used, never its signing.
        self._scratch = mavlink.MAVLink(None, sysid, compid)

    # ------------------------------------------------------------------ decoding

    def feed(self, data: bytes | bytearray | memoryview) -> list[mavlink.MAVLink_message]:
        """Parse every complete frame in ``data`` (on a stream, plus what earlier calls left, and keep a
        trailing partial; on datagrams, ``data`` alone)."""
        c = self.counters
        c.bytes_received += len(data)
        self.intact = None
        whole = not self._pending  # bytes carried over were another call's
        if self._pending:
            buf = self._pending + bytes(data)
        else:
            buf = data if type(data) is bytes else bytes(data)
        delivered = 0  # bytes of the frames delivered
        out: list[mavlink.MAVLink_message] = []
        n = len(buf)
        i = 0
        # True right after a bad frame header/CRC: the noise that follows belongs to that error.
        resync = False
        decoders = _DECODERS
        crc16 = mcrf4xx
        peer = self.peer
        signing = self.signing
        last_seqs = self._last_seq
        datagrams = self.datagrams
        while i < n:
            magic = buf[i]
            if magic == _V2:
                if n - i < _V2_HEADER_LEN:
                    break
                mlen = buf[i + 1]
                iflags = buf[i + 2]
                msgid = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
                dec = decoders.get(msgid)
                if dec is None or iflags & ~_IFLAG_SIGNED or mlen > dec[2]:
                    c.parse_errors += 1
                    resync = True
                    i += 1
                    continue
                end_crc = i + _V2_HEADER_LEN + mlen
                end = end_crc + 2 + (SIGNATURE_BLOCK_LEN if iflags else 0)
                if end > n:
                    if not datagrams:
                        break
                    c.truncated += 1
                    resync = True
                    i += 1
                    continue
            elif magic == _V1:
                if n - i < _V1_HEADER_LEN:
                    break
                mlen = buf[i + 1]
                iflags = 0
                msgid = buf[i + 5]
                dec = decoders.get(msgid)
                if dec is None or mlen > dec[2]:
                    c.parse_errors += 1
                    resync = True
                    i += 1
                    continue
                end_crc = i + _V1_HEADER_LEN + mlen
                end = end_crc + 2
                if end > n:
                    if not datagrams:
                        break
                    c.truncated += 1
                    resync = True
                    i += 1
                    continue
            else:
                j = _next_magic(buf, i + 1)
                if not resync:
                    c.parse_errors += 1
                resync = False
                i = j
                continue

            crc = buf[end_crc] | buf[end_crc + 1] << 8
            if crc16(dec[1], crc16(buf[i + 1:end_crc], 0xFFFF)) != crc:
                c.crc_errors += 1
                resync = True
                i += 1
                continue
            resync = False
            start = i
            i = end
            if magic == _V2:
                seq = buf[start + 4]
                src = (buf[start + 5], buf[start + 6])
                head_len = _V2_HEADER_LEN
            else:
                seq = buf[start + 2]
                src = (buf[start + 3], buf[start + 4])
                head_len = _V1_HEADER_LEN
            if magic == _V1 and not self.accept_mavlink1:
                c.mavlink1_rejected += 1
                continue
            if peer is not None and src != peer:
                c.wrong_source += 1
                if iflags:
                    i = end_crc + 2  # its signature block is unverified: read those bytes again
                continue
            frame = buf[start:end]
            signed = False
            if signing is not None:
                if not iflags:
                    c.unsigned_rejected += 1
                    continue
                verdict = signing.verify(frame, src[0], src[1])
                if verdict is not SignatureVerdict.OK:
                    if verdict is SignatureVerdict.BAD_SIGNATURE:
                        c.signature_failures += 1
                        i = end_crc + 2  # the 13 bytes were no signature: they may start a real frame
                    else:
                        c.replayed += 1
                    continue
                signed = True
            elif iflags and not self.monitor:
                c.signed_unexpected += 1
                i = end_crc + 2
                continue
            last = last_seqs.get(src)
            if last is not None:
                gap = (seq - last - 1) & 0xFF
                # 255 is a repeat of the previous frame (duplicate datagram), not 255 losses.
                if gap != 255:
                    c.seq_lost += gap
            last_seqs[src] = seq
            try:
                payload = buf[start + head_len:end_crc]
                cls, _, size, pad, unpack_from, build = dec
                msg = build(unpack_from(payload + pad if mlen < size else payload))
                # The constructor made a header already; filling it in is cheaper than a new one.
                h = msg._header
                h.mlen = mlen
                h.seq = seq
                h.srcSystem = src[0]
                h.srcComponent = src[1]
                if iflags:
                    h.incompat_flags = iflags
                if magic == _V2 and buf[start + 3]:
                    h.compat_flags = buf[start + 3]
                msg._crc = crc
                msg._msgbuf = frame
                msg._payload = payload
                if signed:
                    msg._signed = True
                    msg._link_id = frame[-13]
            except Exception:  # noqa: BLE001 - a frame that passed its CRC but does not decode is counted
                c.parse_errors += 1
                continue
            c.frames_received += 1
            delivered += end - start
            out.append(msg)
        self._pending = buf[i:] if i < n and not datagrams else b""
        if whole and delivered == n:
            self.intact = buf
        return out

    # ------------------------------------------------------------------ encoding

    def _tail(self, msgid: int) -> bytes:
        tail = self._tails.get(msgid)
        if tail is None:
            tail = bytes((self.sysid, self.compid, msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16))
            self._tails[msgid] = tail
        return tail

    def _frame(self, msgid: int, crc_extra: bytes, payload: bytes) -> bytes:
        seq = self._seq
        self._seq = (seq + 1) & 0xFF
        body = bytes((len(payload), self._iflags, 0, seq)) + self._tail(msgid) + payload
        frame = b"\xfd" + body + _CRC.pack(mcrf4xx(crc_extra, mcrf4xx(body, 0xFFFF)))
        if self.signing is not None:
            frame = self.signing.sign(frame)
        c = self.counters
        c.frames_sent += 1
        c.bytes_sent += len(frame)
        return frame

    def encode(self, msg: mavlink.MAVLink_message) -> bytes:
        """Frame any pymavlink message (slow path, for messages without a dedicated encoder)."""
        packed = msg.pack(self._scratch)
        cls = type(msg)  # not msg.id: some messages (RAW_IMU, STATUSTEXT...) have a field named id
        return self._frame(cls.id, _extra(cls), packed[_V2_HEADER_LEN:_V2_HEADER_LEN + packed[1]])

    def heartbeat(
        self,
        mav_type: int,
        autopilot: int,
        base_mode: int = 0,
        custom_mode: int = 0,
        system_status: int = mavlink.MAV_STATE_ACTIVE,
    ) -> bytes:
        payload = _HEARTBEAT.pack(custom_mode, mav_type, autopilot, base_mode, system_status, 3)
        return self._frame(_HEARTBEAT_ID, _HEARTBEAT_EXTRA, _strip(payload))

    def attitude_quaternion(
        self,
        time_boot_ms: int,
        q: tuple[float, float, float, float],
        omega: tuple[float, float, float],
    ) -> bytes:
        """``q`` = (w, x, y, z) body to NED; ``omega`` = (p, q, r) body rad/s."""
        payload = _ATTITUDE_QUATERNION.pack(time_boot_ms, q[0], q[1], q[2], q[3], omega[0], omega[1], omega[2])
        return self._frame(_ATT_ID, _ATT_EXTRA, _strip(payload))

    def local_position_ned(
        self,
        time_boot_ms: int,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
    ) -> bytes:
        payload = _LOCAL_POSITION_NED.pack(time_boot_ms, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2])
        return self._frame(_POS_ID, _POS_EXTRA, _strip(payload))

    def raw_rpm(self, index: int, rpm: float) -> bytes:
        return self._frame(_RPM_ID, _RPM_EXTRA, _strip(_RAW_RPM.pack(rpm, index)))

    def actuator_output_status(self, time_boot_ms: int, omega4: tuple[float, float, float, float]) -> bytes:
        """Motor command answering the sample ``time_boot_ms``: Omega_1..4 in rad/s."""
        payload = _ACTUATOR_OUTPUT_STATUS.pack(
            time_boot_ms * 1000, ACTIVE_MASK, omega4[0], omega4[1], omega4[2], omega4[3]
        )
        return self._frame(_AOS_ID, _AOS_EXTRA, _strip(payload))

    def command_long_arm(self, arm: bool, target_sysid: int, target_compid: int) -> bytes:
        payload = _COMMAND_LONG.pack(
            1.0 if arm else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, target_sysid, target_compid, 0,
        )
        return self._frame(_CMD_ID, _CMD_EXTRA, _strip(payload))

    def command_ack(self, command: int, result: int, target_sysid: int = 0, target_compid: int = 0) -> bytes:
        payload = _COMMAND_ACK.pack(command, result, 0, 0, target_sysid, target_compid)
        return self._frame(_ACK_ID, _ACK_EXTRA, _strip(payload))

    def statustext(self, text: str, severity: int) -> bytes:
        """``text`` is cut to the field's 50 characters; non-ASCII becomes ``?`` (pymavlink reads ASCII)."""
        raw = text[:50].encode("ascii", "replace")
        return self._frame(_TEXT_ID, _TEXT_EXTRA, _strip(_STATUSTEXT.pack(severity, raw, 0, 0)))


def _next_magic(buf: bytes, start: int) -> int:
    """Index of the next possible frame start at or after ``start`` (len(buf) if none)."""
    a = buf.find(b"\xfd", start)
    b = buf.find(b"\xfe", start)
    if a < 0:
        return b if b >= 0 else len(buf)
    if b < 0:
        return a
    return a if a < b else b
