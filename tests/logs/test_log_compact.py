"""Log format 4's compact content, each read back exactly: the 250 Hz stream's raw frames left out (and
counted) unless asked, the navigation quaternion as its float32 values, rotor speeds a round a message."""

from __future__ import annotations

import random
import struct

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.link.nav import unit_quaternion
from fcstack.link.signing import MavlinkSigning
from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter, log_info, read_log
from fcstack.logs.proto import DESCRIPTOR_SET, message_classes
from fcstack.logs.schema import META_RAW_OMITTED, RAW_CAPTURE_FULL, RAW_CAPTURE_NO_STREAM
from fcstack.logs.stream import stream_frames
from fcstack.runtime.record import Recorder


def _datagrams() -> tuple[list[bytes], list[bytes]]:
    """(stream datagrams, other datagrams) as the board and the companion send them."""
    board, companion = MavlinkCodec(*BOARD), MavlinkCodec(*COMPANION)
    signed = MavlinkCodec(*BOARD, signing=MavlinkSigning(bytes(range(32)), lambda: 1.8e9))
    sample = (board.attitude_quaternion(4, (1.0, 0.0, 0.0, 0.0), (0.0, 0.1, 0.2))
              + board.local_position_ned(4, (1.0, 2.0, -3.0), (0.5, 0.0, 0.0)))
    stream = [sample, board.raw_rpm(2, 4700.0), companion.actuator_output_status(4, (500.0,) * 4),
              signed.attitude_quaternion(8, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))]
    damaged = bytearray(sample)
    damaged[20] ^= 0x40  # a flipped bit: the CRC fails
    other = [board.heartbeat(2, 0), board.heartbeat(2, 0) + sample,  # a heartbeat with a sample: kept whole
             bytes(damaged), sample[:-3], sample + b"\x00",  # damaged, cut, bytes after the frames
             companion.command_long_arm(True, *BOARD)]
    return stream, other


def test_only_whole_intact_stream_frames_count_as_stream():
    stream, other = _datagrams()
    assert [stream_frames(d) for d in stream] == [2, 1, 1, 1]
    assert [stream_frames(d) for d in other] == [0] * len(other)
    # What this process framed itself is whole by construction: only the CRC goes unchecked.
    assert [stream_frames(d, check_crc=False) for d in stream] == [2, 1, 1, 1]
    assert [stream_frames(d, check_crc=False) for d in other] == [0, 0, 2, 0, 0, 0]


@pytest.mark.parametrize("keep", [False, True], ids=["default", "log-raw"])
def test_the_stream_s_raw_frames_are_left_out_and_counted_unless_asked(tmp_path, keep):
    stream, other = _datagrams()
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP, raw_stream=keep) as w:
        for k, d in enumerate(stream + other):
            w.write_raw("tx" if k == 2 else "rx", 1_000 + k, d)
    log = read_log(tmp_path / "a.mcap")
    kept = [f.data for f in log.raw["rx"]] + [f.data for f in log.raw["tx"]]
    info = log_info(tmp_path / "a.mcap")["raw_mavlink"]
    if keep:
        assert sorted(kept) == sorted(stream + other) and info["raw_capture"] == RAW_CAPTURE_FULL
        assert META_RAW_OMITTED not in log.metadata and info["note"] == ""
    else:
        assert kept == other  # everything else, byte for byte, in order
        assert info["raw_capture"] == RAW_CAPTURE_NO_STREAM
        assert info["omitted_frames"] == {"rx": 4, "tx": 1} and "--log-raw" in info["note"]


def test_navigation_quaternions_from_float32_read_back_exactly_most_as_float32(tmp_path):
    rng = random.Random(7)
    f32 = struct.Struct("<4f")
    quaternions = []
    for _ in range(400):  # as the link makes them: float32 on the wire, divided by their norm
        q = [rng.gauss(0.0, 1.0) for _ in range(4)]
        n = sum(x * x for x in q) ** 0.5
        quaternions.append(unit_quaternion(*f32.unpack(f32.pack(*(x / n for x in q)))))
    quaternions += [(0.6, 0.8, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5)]  # doubles, not from float32
    with FlightLogWriter(tmp_path / "q.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for k, q in enumerate(quaternions):
            w.write("/nav", 1_000 + k, {"time_boot_ms": k, "pos_ned_m": (0.0, 0.0, 0.0), "vel_ned_m_s": (0.0, 0.0, 0.0),
                                        "q_body_to_ned": q, "omega_body_rad_s": (0.0, 0.0, 0.0)})
    back = [tuple(r.data["q_body_to_ned"]) for r in read_log(tmp_path / "q.mcap").topic("/nav")]
    assert back == quaternions  # the very doubles, whichever way each was stored
    nav_class = message_classes(DESCRIPTOR_SET)["fcstack.Nav"]
    with open(tmp_path / "q.mcap", "rb") as f:
        stored = [nav_class.FromString(m.data) for _, c, m in make_reader(f).iter_messages() if c.topic == "/nav"]
    as_float32 = [m for m in stored if m.q_normalize]
    assert len(as_float32) >= 0.9 * 400
    for m in as_float32:  # what Foxglove plots: the float32 values, within a float32 step of the sample's
        assert tuple(m.q_body_to_ned) == f32.unpack(f32.pack(*m.q_body_to_ned))
    assert [m.q_normalize for m in stored[-3:]] == [False, True, True]  # (0.6, 0.8, 0, 0) is no float32 ratio
    assert tuple(stored[-3].q_body_to_ned) == (0.6, 0.8, 0.0, 0.0)


def test_rotor_speeds_go_a_round_a_message_and_read_back_one_record_a_reading(tmp_path):
    readings = [(1_000_000 * k + 10 * i, i, 4700.0 + k + i) for k in range(5) for i in range(4)]
    readings += [(9_000_000, 0, 4800.0), (9_000_050, 1, 4801.0)]  # a round cut short by the end
    with FlightLogWriter(tmp_path / "r.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for t, i, rpm in readings:
            w.write("/motor_rpm", t, {"index": i, "rpm": rpm, "omega_rad_s": rpm * 3.141592653589793 / 30.0})
    log = read_log(tmp_path / "r.mcap")
    back = [(r.log_time_ns, r.data["index"], r.data["rpm"]) for r in log.topic("/motor_rpm")]
    assert back == readings and log.counts["/motor_rpm"] == len(readings)
    with open(tmp_path / "r.mcap", "rb") as f:
        messages = [m for _, c, m in make_reader(f).iter_messages() if c.topic == "/motor_rpm"]
    assert len(messages) == 6  # five rounds and the cut one


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(-1, 2**32), st.floats(width=64) | st.just(1e39), st.floats(width=32),
                          st.integers(-5, 2**32 + 5)), min_size=1, max_size=9))
@example([(0, 1e39, 1.0, 0), (1, 4700.0, 492.0, 0)])
def test_readings_as_the_companion_queues_them_are_written_as_mappings_are(tmp_path_factory, readings):
    """Readings queued as tuples (the companion's short path) give the bytes, and refuse what, the mappings'
    path does; a speed too large for float32 is one encode error, not a failed log."""
    tmp = tmp_path_factory.mktemp("rounds")
    written = {}
    for form in ("tuple", "mapping"):
        with FlightLogWriter(tmp / f"{form}.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
            w._idle_at = float("inf")  # the loop's idle time drains it, as in a flight, not the writer thread
            for index, rpm, omega, offset in readings:
                t = 1_000_000_000 + offset
                w.write("/motor_rpm", t, (index, rpm, omega) if form == "tuple"
                        else {"index": index, "rpm": rpm, "omega_rad_s": omega})
            while w.idle_work():
                pass
        stats = w.close()
        assert stats.complete and stats.dropped == 0
        with open(tmp / f"{form}.mcap", "rb") as f:
            written[form] = ([(m.log_time, m.data) for _, c, m in make_reader(f).iter_messages() if c.topic == "/motor_rpm"],
                             stats.encode_errors)
    assert written["tuple"] == written["mapping"]
    assert written["tuple"][1] >= sum(1 for index, rpm, _, _ in readings if 0 <= index < 2**32 and abs(rpm) > 3.5e38)


def test_a_datagram_the_link_delivered_whole_is_counted_without_a_second_check(tmp_path):
    """The companion's decoder marks a datagram every byte of which it delivered in checked frames
    (``MavlinkCodec.intact``); the recorder then lets the writer count it without checking its CRCs
    again. Whatever the decoder did not deliver whole (damaged, cut, trailing bytes, and another
    source's frame, intact as it is) stays in the raw log byte for byte."""
    stream, other = _datagrams()
    foreign = MavlinkCodec(7, 1).attitude_quaternion(4, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    codec = MavlinkCodec(*COMPANION, peer=BOARD, datagrams=True, monitor=True)
    received = [stream[0], stream[1], stream[3], *other[:-1], foreign]
    whole = []
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP, raw_stream=False) as w:
        rec = Recorder(w, True, codec=codec)
        for d in received:
            codec.feed(d)
            whole.append(codec.intact is d)
            rec.raw("rx", 0.0, d)
    assert whole == [True, True, True, True, True, False, False, False, False]
    log = read_log(tmp_path / "a.mcap")
    assert [f.data for f in log.raw["rx"]] == [*other[:-1], foreign]
    assert log_info(tmp_path / "a.mcap")["raw_mavlink"]["omitted_frames"]["rx"] == 4


def test_intact_names_only_the_bytes_of_one_call_delivered_whole():
    board = MavlinkCodec(*BOARD)
    sample = (board.attitude_quaternion(4, (1.0, 0.0, 0.0, 0.0), (0.0, 0.1, 0.2))
              + board.local_position_ned(4, (1.0, 2.0, -3.0), (0.5, 0.0, 0.0)))
    line = MavlinkCodec(*COMPANION, peer=BOARD)  # a serial line: a frame may span two calls
    line.feed(sample[:30])
    assert line.intact is None
    line.feed(sample[30:])  # completes the first frame with bytes of the call before
    assert line.intact is None
    line.feed(sample)
    assert line.intact is sample
    line.feed(bytearray(sample))  # a copy was parsed, not the caller's object
    assert line.intact == sample and line.intact is not None
    line.feed(b"")
    assert line.intact == b""
