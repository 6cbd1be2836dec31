"""MavlinkCodec: byte-exact encoders, pymavlink-equal decoding, robustness against bad input."""

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec

f32 = st.floats(width=32, allow_nan=False)
u32 = st.integers(0, 2**32 - 1)
u8 = st.integers(0, 255)


def pymav(sysid, compid, seq=0):
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = seq
    return mav


# (encoder call on a codec, the same message built with pymavlink)
def cases():
    q, w = (0.9238795, 0.0, 0.3826834, 0.0), (0.01, -0.02, 0.5)
    act = [110.5, 220.25, 330.0, 999.9] + [0.0] * 28
    return {
        "heartbeat": (
            lambda c: c.heartbeat(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC,
                                  mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0, mavlink.MAV_STATE_ACTIVE),
            mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC,
                                              mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0, mavlink.MAV_STATE_ACTIVE, 3),
        ),
        "attitude_quaternion": (
            lambda c: c.attitude_quaternion(4000, q, w),
            mavlink.MAVLink_attitude_quaternion_message(4000, *q, *w, [0.0] * 4),
        ),
        "local_position_ned": (
            lambda c: c.local_position_ned(4000, (1.5, -2.0, -10.0), (0.1, 0.0, -0.3)),
            mavlink.MAVLink_local_position_ned_message(4000, 1.5, -2.0, -10.0, 0.1, 0.0, -0.3),
        ),
        "raw_rpm": (lambda c: c.raw_rpm(3, 9549.297), mavlink.MAVLink_raw_rpm_message(3, 9549.297)),
        "actuator_output_status": (
            lambda c: c.actuator_output_status(4000, tuple(act[:4])),
            mavlink.MAVLink_actuator_output_status_message(4_000_000, 0b1111, act),
        ),
        "command_long_arm": (
            lambda c: c.command_long_arm(True, 1, 1),
            mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        ),
        "command_long_disarm": (
            lambda c: c.command_long_arm(False, 1, 1),
            mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0),
        ),
        "command_ack": (
            lambda c: c.command_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED, 1, 191),
            mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED,
                                                0, 0, 1, 191),
        ),
        "statustext": (
            lambda c: c.statustext("command watchdog: motors off", mavlink.MAV_SEVERITY_CRITICAL),
            mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_CRITICAL, b"command watchdog: motors off"),
        ),
    }


CASES = cases()


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("seq", [0, 1, 254, 255])
def test_encoder_bytes_equal_pymavlink(name, seq):
    encode, ref = CASES[name]
    codec = MavlinkCodec(1, 191)
    codec._seq = seq
    assert encode(codec) == ref.pack(pymav(1, 191, seq))


@pytest.mark.parametrize("name", sorted(CASES))
def test_round_trip_every_message(name):
    encode, ref = CASES[name]
    tx, rx = MavlinkCodec(1, 191), MavlinkCodec(1, 1)
    frame = encode(tx)
    (msg,) = rx.feed(frame)
    assert msg.get_type() == ref.get_type()
    assert msg.get_srcSystem() == 1 and msg.get_srcComponent() == 191
    for field in ref.get_fieldnames():
        got, want = msg.format_attr(field), ref.format_attr(field)
        if isinstance(want, (float, list)):
            assert got == pytest.approx(want, rel=1e-6)
        else:
            assert got == want, field
    assert rx.counters.frames_received == 1 and tx.counters.frames_sent == 1
    assert tx.counters.bytes_sent == rx.counters.bytes_received == len(frame)


@pytest.mark.parametrize("name", sorted(CASES))
def test_decode_equals_pymavlink_decode(name):
    _, ref = CASES[name]
    frame = ref.pack(pymav(1, 191, 77))
    ours = MavlinkCodec(1, 1).feed(frame)[0]
    theirs = mavlink.MAVLink(None, 1, 1).parse_buffer(frame)[0]
    assert ours == theirs  # pymavlink's __eq__: type, crc, seq, source and every field
    assert ours.to_dict() == theirs.to_dict()
    assert bytes(ours.get_msgbuf()) == frame


def test_decode_equals_pymavlink_for_messages_with_arrays_strings_and_reordering():
    msgs = [
        mavlink.MAVLink_param_value_message(b"MC_ROLL_P", 6.5, mavlink.MAV_PARAM_TYPE_REAL32, 300, 7),
        mavlink.MAVLink_timesync_message(123456789, -5),
        mavlink.MAVLink_servo_output_raw_message(1, 0, *range(1000, 1016)),
        mavlink.MAVLink_debug_vect_message(b"vec", 5, 1.0, 2.0, 3.0),
        mavlink.MAVLink_file_transfer_protocol_message(0, 1, 1, list(range(251))),
    ]
    mav = pymav(1, 1)
    for ref in msgs:
        frame = ref.pack(mav)
        ours = MavlinkCodec(1, 191).feed(frame)[0]
        theirs = mavlink.MAVLink(None, 1, 191).parse_buffer(frame)[0]
        assert ours == theirs and ours.to_dict() == theirs.to_dict()


_INT_RANGES = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1), "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1), "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}


def random_value(ftype, rng, zero):
    if ftype == "char":
        return b"a"
    if ftype in ("float", "double"):
        return 0.0 if zero else struct.unpack("<f", struct.pack("<f", rng.uniform(-1e6, 1e6)))[0]
    lo, hi = _INT_RANGES[ftype]
    return 0 if zero else rng.randint(lo, hi)


def random_message(cls, rng, zero):
    """Any message of the dialect, filled with random values (or zeros, to exercise truncation)."""
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char" and n:
            args.append(b"" if zero else bytes(rng.choice(b"abcXYZ_09") for _ in range(rng.randint(1, n))))
        elif n:
            args.append([random_value(ftype, rng, zero) for _ in range(n)])
        else:
            args.append(random_value(ftype, rng, zero))
    return cls(*args)


@pytest.mark.parametrize("zero", [False, True], ids=["random", "zeros"])
def test_decode_equals_pymavlink_for_every_message_of_the_dialect(zero):
    import random

    rng = random.Random(7)
    mav = pymav(3, 4)
    rx = MavlinkCodec(1, 191)
    for _, cls in sorted(mavlink.mavlink_map.items()):
        ref = random_message(cls, rng, zero)
        frame = ref.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        theirs = mavlink.MAVLink(None, 1, 191).parse_buffer(frame)[0]
        (ours,) = rx.feed(frame)
        assert ours == theirs and ours.to_dict() == theirs.to_dict(), cls.msgname
        assert ours.get_header().__dict__ == theirs.get_header().__dict__, cls.msgname
    assert rx.counters.frames_received == len(mavlink.mavlink_map)


def test_generic_encode_equals_pymavlink_for_every_message_of_the_dialect():
    import random

    rng = random.Random(11)
    codec, mav = MavlinkCodec(1, 191), pymav(1, 191)
    for _, cls in sorted(mavlink.mavlink_map.items()):
        ref = random_message(cls, rng, zero=False)
        assert codec.encode(ref) == ref.pack(mav), cls.msgname
        mav.seq = (mav.seq + 1) % 256


@settings(max_examples=150, deadline=None)
@given(t=u32, q=st.tuples(f32, f32, f32, f32), w=st.tuples(f32, f32, f32), seq=u8)
def test_attitude_encoder_matches_pymavlink_for_any_values(t, q, w, seq):
    codec = MavlinkCodec(1, 1)
    codec._seq = seq
    ref = mavlink.MAVLink_attitude_quaternion_message(t, *q, *w, [0.0] * 4)
    assert codec.attitude_quaternion(t, q, w) == ref.pack(pymav(1, 1, seq))


@settings(max_examples=150, deadline=None)
@given(t=st.integers(0, 2**32 - 1), omega=st.tuples(f32, f32, f32, f32))
def test_actuator_encoder_matches_pymavlink_for_any_values(t, omega):
    # Zeros included: trailing-zero truncation must cut exactly where pymavlink's loop does.
    codec = MavlinkCodec(1, 191)
    ref = mavlink.MAVLink_actuator_output_status_message(t * 1000, 0b1111, list(omega) + [0.0] * 28)
    assert codec.actuator_output_status(t, omega) == ref.pack(pymav(1, 191))


@settings(max_examples=100, deadline=None)
@given(p=st.tuples(f32, f32, f32), v=st.tuples(f32, f32, f32), index=u8, rpm=f32)
def test_position_and_rpm_encoders_match_pymavlink(p, v, index, rpm):
    codec = MavlinkCodec(1, 1)
    assert codec.local_position_ned(7, p, v) == mavlink.MAVLink_local_position_ned_message(7, *p, *v).pack(
        pymav(1, 1, 0))
    assert codec.raw_rpm(index, rpm) == mavlink.MAVLink_raw_rpm_message(index, rpm).pack(pymav(1, 1, 1))


def test_nan_survives_round_trip_and_is_not_dropped_by_the_codec():
    # Value checks belong to NavAssembler / validate_motor_command, not to the framing layer.
    tx, rx = MavlinkCodec(1, 191), MavlinkCodec(1, 1)
    (msg,) = rx.feed(tx.actuator_output_status(8, (math.nan, 1.0, 2.0, 3.0)))
    assert math.isnan(msg.actuator[0]) and msg.actuator[1:4] == [1.0, 2.0, 3.0]


def test_statustext_is_cut_to_50_characters_and_sent_as_ascii():
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    (msg,) = rx.feed(tx.statustext("x" * 49 + "yz", mavlink.MAV_SEVERITY_INFO))
    assert msg.text == "x" * 49 + "y"
    (msg,) = rx.feed(tx.statustext("Ω too high", mavlink.MAV_SEVERITY_INFO))
    assert msg.text == "? too high"


def test_many_frames_in_one_chunk_and_byte_by_byte():
    tx = MavlinkCodec(1, 1)
    stream = b"".join(tx.attitude_quaternion(i, (1, 0, 0, 0), (0, 0, 0)) for i in range(50))
    rx = MavlinkCodec(1, 191)
    assert [m.time_boot_ms for m in rx.feed(stream)] == list(range(50))
    rx2 = MavlinkCodec(1, 191)
    got = []
    for k in range(len(stream)):
        got += rx2.feed(stream[k:k + 1])
    assert [m.time_boot_ms for m in got] == list(range(50))
    assert rx2.counters.parse_errors == rx2.counters.crc_errors == 0


def test_truncated_frame_completed_later_and_truncated_frame_followed_by_a_new_one():
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    frame = tx.local_position_ned(5, (1, 2, 3), (4, 5, 6))
    for cut in range(1, len(frame)):
        assert rx.feed(frame[:cut]) == []
        (msg,) = rx.feed(frame[cut:])
        assert msg.time_boot_ms == 5
    # A frame cut short (the sender died mid-frame) and then a whole new one: the new one survives.
    rx = MavlinkCodec(1, 191)
    nxt = tx.local_position_ned(6, (1, 2, 3), (4, 5, 6))
    msgs = rx.feed(frame[:20]) + rx.feed(nxt)
    assert [m.time_boot_ms for m in msgs] == [6]
    assert rx.counters.crc_errors == 1


def test_crc_error_counted_and_stream_resynchronises():
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    bad = bytearray(tx.raw_rpm(0, 100.0))
    bad[11] ^= 0x40
    msgs = rx.feed(bytes(bad) + tx.raw_rpm(1, 200.0))
    assert [m.index for m in msgs] == [1]
    assert rx.counters.crc_errors == 1 and rx.counters.frames_received == 1


def test_unknown_message_id_is_a_parse_error():
    frame = bytearray(MavlinkCodec(1, 1).raw_rpm(0, 1.0))
    frame[7:10] = (0x7F, 0x7F, 0x7F)  # msgid 0x7f7f7f is in no dialect
    rx = MavlinkCodec(1, 191)
    assert rx.feed(bytes(frame)) == []
    assert rx.counters.parse_errors >= 1


def test_mavlink1_frames_are_decoded_only_when_asked_for():
    ref = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
    frame = ref.pack(pymav(1, 1), force_mavlink1=True)
    assert frame[0] == 0xFE
    (msg,) = MavlinkCodec(1, 191, accept_mavlink1=True).feed(frame)
    assert msg == mavlink.MAVLink(None).parse_buffer(frame)[0]
    rx = MavlinkCodec(1, 191)  # the contract's links are MAVLink 2: a MAVLink 1 frame is refused, counted
    assert rx.feed(frame + MavlinkCodec(1, 1).heartbeat(2, 3))[0].get_type() == "HEARTBEAT"
    assert rx.counters.mavlink1_rejected == 1 and rx.counters.frames_received == 1


def test_a_datagram_is_the_unit_no_frame_spans_two():
    """The reproducer: 13 zero bytes and a CRC-valid frame with the signed flag but no signature must not
    take the first 13 bytes of the next genuine datagram as its signature."""
    poison = bytes(13) + bytes.fromhex("fd0901000002010000000000000002000004031fea")
    board = MavlinkCodec(*BOARD)
    genuine = board.attitude_quaternion(8, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) + board.local_position_ned(
        8, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
    for datagrams in (True, False):
        rx = MavlinkCodec(*COMPANION, peer=BOARD, datagrams=datagrams)
        rx.feed(poison)
        got = [m.get_type() for m in rx.feed(genuine)]
        assert got == ["ATTITUDE_QUATERNION", "LOCAL_POSITION_NED"], datagrams
        assert rx.counters.frames_received == 2
    rx = MavlinkCodec(*COMPANION, peer=BOARD, datagrams=True)
    assert [m.get_type() for m in rx.feed(genuine[:-5])] == ["ATTITUDE_QUATERNION"]
    assert rx.counters.truncated >= 1
    assert len(rx.feed(genuine)) == 2  # nothing of the cut datagram was carried over


def test_wrong_source_is_dropped_and_counted():
    rx = MavlinkCodec(*COMPANION, peer=BOARD)
    good = MavlinkCodec(*BOARD).heartbeat(2, 3)
    other_sys = MavlinkCodec(2, 1).heartbeat(2, 3)
    other_comp = MavlinkCodec(1, 191).heartbeat(2, 3)
    msgs = rx.feed(other_sys + good + other_comp)
    assert len(msgs) == 1 and msgs[0].get_srcSystem() == 1 and msgs[0].get_srcComponent() == 1
    assert rx.counters.wrong_source == 2 and rx.counters.frames_received == 1


def test_sequence_gaps_count_lost_frames_across_wraparound():
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(1, 191, peer=(1, 1))
    tx._seq = 250
    frames = [tx.raw_rpm(0, float(i)) for i in range(12)]  # seq 250..255, 0..5
    keep = [f for i, f in enumerate(frames) if i not in (2, 6, 7)]  # lose seq 252, 0, 1
    rx.feed(b"".join(keep))
    assert rx.counters.seq_lost == 3
    rx.feed(keep[-1])  # a duplicated datagram is not 255 lost frames
    assert rx.counters.seq_lost == 3


@settings(max_examples=300, deadline=None)
@given(noise=st.binary(min_size=1, max_size=600))
def test_random_bytes_never_raise_and_are_counted(noise):
    rx = MavlinkCodec(1, 191)
    msgs = rx.feed(noise)
    c = rx.counters
    assert msgs == [] or c.frames_received == len(msgs)
    assert c.parse_errors + c.crc_errors > 0 or msgs or rx._pending
    # Whatever the noise left pending, the stream recovers within a few good frames.
    tx = MavlinkCodec(1, 1)
    good = b"".join(tx.attitude_quaternion(i, (1, 0, 0, 0), (0, 0, 0)) for i in range(10))
    stamps = [m.time_boot_ms for m in rx.feed(good) if m.get_type() == "ATTITUDE_QUATERNION"]
    assert stamps and stamps[-1] == 9


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_flipped_bits_never_raise_are_counted_and_the_stream_recovers(data):
    tx = MavlinkCodec(1, 1)
    frame = bytearray(tx.actuator_output_status(3, (1.0, 2.0, 3.0, 4.0)))
    for bit in data.draw(st.lists(st.integers(0, len(frame) * 8 - 1), min_size=1, max_size=3, unique=True)):
        frame[bit // 8] ^= 1 << (bit % 8)
    rx = MavlinkCodec(1, 191)
    assert rx.feed(bytes(frame)) == []  # CRC-16 catches up to 3 flipped bits in a 40-byte frame
    good = b"".join(tx.actuator_output_status(10 + i, (1.0, 2.0, 3.0, 4.0)) for i in range(10))
    msgs = rx.feed(good)
    assert msgs and msgs[-1].time_usec == 19_000
    c = rx.counters
    assert c.parse_errors + c.crc_errors >= 1


@settings(max_examples=100, deadline=None)
@given(chunks=st.lists(st.integers(1, 64), min_size=1, max_size=40))
def test_any_chunking_yields_the_same_messages(chunks):
    tx = MavlinkCodec(1, 1)
    stream = b"".join(
        tx.attitude_quaternion(i, (1, 0, 0, 0), (0, 0, 0)) + tx.local_position_ned(i, (0, 0, 0), (0, 0, 0))
        for i in range(8)
    )
    rx = MavlinkCodec(1, 191)
    got, pos = [], 0
    for n in chunks:
        got += rx.feed(stream[pos:pos + n])
        pos += n
    got += rx.feed(stream[pos:])
    assert [(m.get_type(), m.time_boot_ms) for m in got] == [
        (kind, i) for i in range(8) for kind in ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED")
    ]


def test_feed_accepts_bytearray_and_memoryview():
    frame = MavlinkCodec(1, 1).heartbeat(2, 3)
    assert len(MavlinkCodec(1, 191).feed(bytearray(frame))) == 1
    assert len(MavlinkCodec(1, 191).feed(memoryview(frame))) == 1


def test_actuator_output_status_is_40_bytes_on_the_wire():
    frame = MavlinkCodec(1, 191).actuator_output_status(1, (500.0, 500.0, 500.0, 500.0))
    assert len(frame) == 40
    assert struct.unpack_from("<QI", frame, 10) == (1000, 0b1111)
