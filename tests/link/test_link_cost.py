"""The codec must stay well ahead of plain pymavlink on the hot path (ratios, so any machine will do)."""

import timeit

from pymavlink.dialects.v20 import common as mavlink

from fcstack.link import MavlinkCodec

ACT = [110.5, 220.25, 330.0, 999.9]


def best_us(fn, number=2000):
    return min(timeit.repeat(fn, number=number, repeat=7)) / number * 1e6


def test_actuator_output_status_encode_at_least_3x_faster_than_pymavlink():
    codec, mav = MavlinkCodec(1, 191), mavlink.MAVLink(None, 1, 191)
    ours = best_us(lambda: codec.actuator_output_status(4000, ACT))
    theirs = best_us(lambda: mavlink.MAVLink_actuator_output_status_message(4_000_000, 15, ACT + [0.0] * 28).pack(mav))
    assert ours * 3 < theirs, (ours, theirs)


def test_navigation_parse_at_least_1_5x_faster_than_pymavlink():
    tx = MavlinkCodec(1, 1)
    frame = tx.attitude_quaternion(4, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3)) + tx.local_position_ned(
        4, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
    rx, pm = MavlinkCodec(1, 191), mavlink.MAVLink(None, 1, 191)
    assert len(rx.feed(frame)) == len(pm.parse_buffer(frame)) == 2
    ours = best_us(lambda: rx.feed(frame))
    theirs = best_us(lambda: pm.parse_buffer(frame))
    assert ours * 1.5 < theirs, (ours, theirs)
