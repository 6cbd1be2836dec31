"""MAVLink 2 signing: key files, pymavlink interoperability, forgery and replay resistance."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import ConfigError
from fcstack.config.signing_key import load_key
from fcstack.link.codec import MavlinkCodec
from fcstack.link.signing import MavlinkSigning

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
EPOCH_2015 = 1420070400
T0_TICKS = 123_456_700_000  # 1234567 s after 2015-01-01: exact in float seconds


def clock_at(ticks):
    return lambda: EPOCH_2015 + ticks / 100_000


def board(key=KEY, ticks=T0_TICKS):
    return MavlinkCodec(1, 1, signing=MavlinkSigning(key, link_id=0, clock_s=clock_at(ticks)))


def companion(key=KEY, ticks=T0_TICKS):
    return MavlinkCodec(1, 191, signing=MavlinkSigning(key, link_id=0, clock_s=clock_at(ticks)), peer=(1, 1))


def pymav_signed(key, ticks, sysid=1, compid=1):
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 0
    mav.signing.timestamp = ticks
    return mav


def with_timestamp(frame: bytes, ticks: int) -> bytes:
    """The same frame claiming another signing timestamp (signature left as is, so it is now wrong)."""
    return frame[:-12] + ticks.to_bytes(6, "little") + frame[-6:]


# ------------------------------------------------------------------------------------ key files


def test_load_key_raw_and_hex(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert load_key(raw) == KEY
    hexfile = tmp_path / "hex.key"
    hexfile.write_text(KEY.hex().upper() + "\n")
    assert load_key(hexfile) == KEY


@pytest.mark.parametrize("content", [b"", b"short", bytes(31), bytes(33), b"zz" * 32, KEY.hex().encode()[:-1]])
def test_load_key_rejects_anything_else(tmp_path, content):
    path = tmp_path / "bad.key"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match="expected 32 raw bytes or 64 hex characters") as info:
        load_key(path)
    assert "\n" not in str(info.value)


def test_load_key_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_key(tmp_path / "nope.key")


# ------------------------------------------------------------------------------ interoperability


def test_signed_frames_are_byte_for_byte_pymavlink():
    codec = board()
    mav = pymav_signed(KEY, T0_TICKS)
    for i in range(3):
        mav.seq = i
        ref = mavlink.MAVLink_attitude_quaternion_message(i, 1, 0, 0, 0, 0, 0, 0, [0] * 4).pack(mav)
        assert codec.attitude_quaternion(i, (1, 0, 0, 0), (0, 0, 0)) == ref
    mav.seq = 3
    ref = mavlink.MAVLink_actuator_output_status_message(5000, 15, [1.0, 2.0, 3.0, 4.0] + [0.0] * 28).pack(mav)
    assert codec.actuator_output_status(5, (1.0, 2.0, 3.0, 4.0)) == ref


def test_pymavlink_accepts_our_signed_frames_and_we_accept_its():
    tx = board()
    theirs = pymav_signed(KEY, T0_TICKS, sysid=1, compid=191)
    msgs = theirs.parse_buffer(tx.heartbeat(2, 3) + tx.raw_rpm(0, 5.0))
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "RAW_RPM"] and all(m.get_signed() for m in msgs)
    frame = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(pymav_signed(KEY, T0_TICKS + 5))
    rx = companion()
    (msg,) = rx.feed(frame)
    assert msg.get_signed() and msg.get_link_id() == 0


# ------------------------------------------------------------------------------------- rejection


def test_unsigned_frames_rejected_when_a_key_is_set():
    rx = companion()
    unsigned = MavlinkCodec(1, 1).heartbeat(2, 3)
    v1 = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 1, 1), force_mavlink1=True)
    assert rx.feed(unsigned + v1) == []
    assert rx.counters.unsigned_rejected == 1 and rx.counters.mavlink1_rejected == 1
    assert rx.counters.frames_received == 0


def test_wrong_key_rejected():
    rx = companion()
    assert rx.feed(board(key=OTHER_KEY).heartbeat(2, 3)) == []
    assert rx.counters.signature_failures == 1


def test_tampered_signed_frame_with_valid_crc_rejected():
    frame = bytearray(board().local_position_ned(1, (1, 2, 3), (0, 0, 0)))
    frame[14] ^= 0x01  # change x, then repair the CRC so only the signature can notice
    from fastcrc.crc16 import mcrf4xx

    end = 10 + frame[1]
    crc = mcrf4xx(bytes((mavlink.MAVLink_local_position_ned_message.crc_extra,)), mcrf4xx(bytes(frame[1:end]), 0xFFFF))
    frame[end:end + 2] = crc.to_bytes(2, "little")
    rx = companion()
    assert rx.feed(bytes(frame)) == []
    assert rx.counters.signature_failures == 1 and rx.counters.crc_errors == 0


def test_forged_huge_timestamp_does_not_block_the_real_sender():
    tx, rx = board(), companion()
    first = tx.heartbeat(2, 3)
    assert len(rx.feed(first)) == 1
    forged = with_timestamp(tx.heartbeat(2, 3), 2**48 - 1)
    genuine = [tx.raw_rpm(0, float(i)) for i in range(3)]
    msgs = rx.feed(forged + b"".join(genuine))
    assert [m.frequency for m in msgs] == [0.0, 1.0, 2.0]
    assert rx.counters.signature_failures == 1 and rx.counters.replayed == 0
    # Our outgoing timestamp was not dragged to the forged value either.
    reply = rx.heartbeat(2, 3)
    assert int.from_bytes(reply[-12:-6], "little") < 2**40


def test_pymavlink_alone_is_blocked_by_the_same_forgery():
    # Why the codec does its own check: pymavlink 2.4.50 stores the timestamp before the HMAC check.
    tx = board()
    theirs = pymav_signed(KEY, T0_TICKS, sysid=1, compid=191)
    theirs.robust_parsing = True
    theirs.parse_buffer(tx.heartbeat(2, 3))
    forged = with_timestamp(tx.heartbeat(2, 3), 2**48 - 1)
    after = theirs.parse_buffer(forged + tx.raw_rpm(0, 1.0))
    assert [m.get_type() for m in after] == ["BAD_DATA", "BAD_DATA"]


def test_replayed_signed_frame_rejected():
    tx, rx = board(), companion()
    old = tx.raw_rpm(0, 1.0)
    new = tx.raw_rpm(0, 2.0)
    assert len(rx.feed(old + new)) == 2
    assert rx.feed(old) == [] and rx.feed(new) == []
    assert rx.counters.replayed == 2
    assert len(rx.feed(tx.raw_rpm(0, 3.0))) == 1


def test_recording_older_than_a_minute_rejected_on_a_new_stream():
    recorded = board(ticks=T0_TICKS).heartbeat(2, 3)
    rx = companion(ticks=T0_TICKS + 61 * 100_000)
    assert rx.feed(recorded) == []
    assert rx.counters.replayed == 1
    fresh = companion(ticks=T0_TICKS + 59 * 100_000)
    assert len(fresh.feed(recorded)) == 1


def test_streams_are_tracked_per_source_and_link_id():
    rx = MavlinkCodec(1, 191, signing=MavlinkSigning(KEY, clock_s=clock_at(T0_TICKS)))
    a = MavlinkCodec(1, 1, signing=MavlinkSigning(KEY, link_id=0, clock_s=clock_at(T0_TICKS + 1000)))
    b = MavlinkCodec(1, 1, signing=MavlinkSigning(KEY, link_id=1, clock_s=clock_at(T0_TICKS)))
    c = MavlinkCodec(2, 1, signing=MavlinkSigning(KEY, link_id=0, clock_s=clock_at(T0_TICKS)))
    assert len(rx.feed(a.heartbeat(2, 3) + b.heartbeat(2, 3) + c.heartbeat(2, 3))) == 3


def test_outgoing_timestamps_strictly_increase_even_if_the_clock_steps_back():
    now = [EPOCH_2015 + 1000.0]
    signing = MavlinkSigning(KEY, clock_s=lambda: now[0])
    codec = MavlinkCodec(1, 1, signing=signing)
    stamps = []
    for step in (0.0, 0.0, -5.0, 0.0, 10.0):
        now[0] += step
        stamps.append(int.from_bytes(codec.heartbeat(2, 3)[-12:-6], "little"))
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_bad_key_length_and_link_id():
    with pytest.raises(ValueError):
        MavlinkSigning(bytes(16), clock_s=lambda: 0.0)
    with pytest.raises(ValueError):
        MavlinkSigning(KEY, link_id=256, clock_s=lambda: 0.0)


@settings(max_examples=200, deadline=None)
@given(noise=st.binary(max_size=400), cut=st.integers(0, 60))
def test_noise_and_truncated_signed_frames_never_raise(noise, cut):
    tx, rx = board(), companion()
    frame = tx.attitude_quaternion(1, (1, 0, 0, 0), (0, 0, 0))
    rx.feed(noise + frame[:cut])
    good = b"".join(tx.attitude_quaternion(2 + i, (1, 0, 0, 0), (0, 0, 0)) for i in range(8))
    msgs = rx.feed(good)
    assert msgs and msgs[-1].time_boot_ms == 9
