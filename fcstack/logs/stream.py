"""The 250 Hz stream's raw frames, which a log leaves out of its raw MAVLink channels unless asked.

A navigation sample (ATTITUDE_QUATERNION + LOCAL_POSITION_NED), a motor command
(ACTUATOR_OUTPUT_STATUS) and a measured rotor speed (RAW_RPM) are logged decoded, exactly (``/step``,
``/motor_rpm``); their raw frames, two thirds of a flight log compressed, repeat those values with
sequence numbers and CRCs. A datagram or serial chunk is left out only if it is nothing but whole,
intact MAVLink 2 frames of those messages; anything else (every other message, a cut or damaged
frame, bytes between frames) stays, so what the raw channels keep is still a stream any MAVLink
parser reads. On the companion, whose recorder knows the link's decoder, a received datagram is left
out only if the decoder delivered every byte of it (its frames are then not checked a second time):
what the link refused (another source's frame, a replayed or unsigned one) stays too.
"""

from __future__ import annotations

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.wire import (
    MAVLINK2_CRC_BYTES,
    MAVLINK2_HEADER_BYTES,
    MAVLINK2_SIGNATURE_BYTES,
    MAVLINK2_STX,
    MAVLINK_IFLAG_SIGNED,
    MsgId,
)
from fcstack.logs.reader import FlightLog
from fcstack.logs.schema import META_RAW_OMITTED, RAW_CAPTURE_FULL, RAW_CAPTURE_KEY

STREAM_MESSAGES = (MsgId.ATTITUDE_QUATERNION, MsgId.LOCAL_POSITION_NED, MsgId.ACTUATOR_OUTPUT_STATUS, MsgId.RAW_RPM)
_CRC_EXTRA = {int(m): bytes((mavlink.mavlink_map[m].crc_extra,)) for m in STREAM_MESSAGES}


def stream_frames(data: bytes, check_crc: bool = True) -> int:
    """How many frames ``data`` holds if it is only whole, intact MAVLink 2 frames of the stream; else 0.

    ``check_crc=False`` for bytes this process framed itself (what it sent): whole frames, but not
    checked for damage they cannot have."""
    i, n, end = 0, 0, len(data)
    while i < end:
        if data[i] != MAVLINK2_STX or i + MAVLINK2_HEADER_BYTES > end:
            return 0
        extra = _CRC_EXTRA.get(data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16)
        if extra is None:
            return 0
        crc_at = i + MAVLINK2_HEADER_BYTES + data[i + 1]
        stop = crc_at + MAVLINK2_CRC_BYTES + (MAVLINK2_SIGNATURE_BYTES if data[i + 2] & MAVLINK_IFLAG_SIGNED else 0)
        if stop > end or (check_crc and mcrf4xx(extra, mcrf4xx(data[i + 1:crc_at], 0xFFFF))
                          != data[crc_at] | data[crc_at + 1] << 8):
            return 0
        i, n = stop, n + 1
    return n


def raw_capture(log: FlightLog) -> dict:
    """What the log's raw channels hold: ``raw_capture`` (``full``, or without the 250 Hz stream),
    ``omitted_frames`` (rx, tx; None where a log cut short never counted them) and a ``note`` for
    people ("" for a full capture)."""
    capture = log.info.get(RAW_CAPTURE_KEY, RAW_CAPTURE_FULL)  # logs before format 4 kept every frame
    if capture == RAW_CAPTURE_FULL:
        return {"raw_capture": capture, "omitted_frames": {"rx": 0, "tx": 0}, "note": ""}
    counted = log.metadata.get(META_RAW_OMITTED, {})
    omitted = {d: int(counted[f"{d}_frames"]) if counted.get(f"{d}_frames", "").isdigit() else None
               for d in ("rx", "tx")}
    how_many = (f"{sum(omitted.values())} frames" if None not in omitted.values()
                else "frames (not counted: the log was cut short)")
    names = ", ".join(m.name for m in STREAM_MESSAGES)
    note = (f"the log's raw MAVLink is {capture}: {how_many} of {names} were not captured; their values are "
            "in /step and /motor_rpm (fcstack log export --csv); run with --log-raw for every frame")
    return {"raw_capture": capture, "omitted_frames": omitted, "note": note}
