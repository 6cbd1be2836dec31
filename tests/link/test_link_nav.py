"""NavAssembler pairing and validation; the board-side motor command check."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.types import MotorCommand, NavSample
from fcstack.link.codec import MavlinkCodec
from fcstack.link.command import CommandRejection, validate_motor_command
from fcstack.link.nav import NavAssembler, Repeat

Q_LEVEL = (1.0, 0.0, 0.0, 0.0)
S = math.sqrt(0.5)


def att(t, q=Q_LEVEL, omega=(0.1, -0.2, 0.3)):
    return mavlink.MAVLink_attitude_quaternion_message(t, *q, *omega, [0.0] * 4)


def pos(t, p=(1.0, 2.0, -3.0), v=(0.5, -0.5, 0.25)):
    return mavlink.MAVLink_local_position_ned_message(t, *p, *v)


def only_nonzero(counters):
    return {k: v for k, v in counters.as_dict().items() if v}


def test_pair_becomes_one_sample_in_either_order():
    nav = NavAssembler()
    assert nav.push(att(4)) is None
    sample = nav.push(pos(4))
    assert sample == NavSample(4, (1.0, 2.0, -3.0), (0.5, -0.5, 0.25), Q_LEVEL, (0.1, -0.2, 0.3))
    assert nav.push(pos(8, p=(7.0, 8.0, 9.0))) is None
    sample = nav.push(att(8, q=(S, 0.0, 0.0, S)))
    assert sample.time_boot_ms == 8 and sample.pos_ned_m == (7.0, 8.0, 9.0)
    assert sample.q_body_to_ned == pytest.approx((S, 0.0, 0.0, S))
    assert only_nonzero(nav.counters) == {"samples": 2}
    assert nav.last_time_boot_ms == 8


def test_samples_decoded_from_the_wire():
    tx, rx, nav = MavlinkCodec(1, 1), MavlinkCodec(1, 191, peer=(1, 1)), NavAssembler()
    wire = tx.attitude_quaternion(12, (S, S, 0.0, 0.0), (1.0, 2.0, 3.0)) + tx.local_position_ned(
        12, (4.0, 5.0, 6.0), (7.0, 8.0, 9.0)) + tx.heartbeat(2, 3)
    results = [nav.push(m) for m in rx.feed(wire)]
    assert results[0] is None and results[2] is None
    sample = results[1]
    assert sample.time_boot_ms == 12 and sample.omega_body_rad_s == (1.0, 2.0, 3.0)
    assert math.fsum(c * c for c in sample.q_body_to_ned) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", ["q", "omega", "pos", "vel"])
def test_non_finite_values_dropped(bad, where):
    nav = NavAssembler()
    q = (bad, 0.0, 0.0, 0.0) if where == "q" else Q_LEVEL
    omega = (0.0, bad, 0.0) if where == "omega" else (0.0, 0.0, 0.0)
    p = (0.0, 0.0, bad) if where == "pos" else (0.0, 0.0, 0.0)
    v = (bad, 0.0, 0.0) if where == "vel" else (0.0, 0.0, 0.0)
    assert nav.push(att(4, q, omega)) is None
    assert nav.push(pos(4, p, v)) is None  # the other half of a refused one never pairs
    assert only_nonzero(nav.counters) == {"non_finite": 1, "poisoned": 1}


def test_quaternion_renormalised_within_tolerance():
    nav = NavAssembler()
    k = 1.0009
    nav.push(att(4, q=(k * S, 0.0, k * S, 0.0)))
    sample = nav.push(pos(4))
    assert sample.q_body_to_ned == pytest.approx((S, 0.0, S, 0.0), abs=1e-12)
    assert math.fsum(c * c for c in sample.q_body_to_ned) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("k", [1.0011, 0.9989, 0.0, 2.0])
def test_quaternion_norm_beyond_tolerance_rejected(k):
    nav = NavAssembler()
    assert nav.push(att(4, q=(k, 0.0, 0.0, 0.0))) is None
    assert nav.push(pos(4)) is None
    assert only_nonzero(nav.counters) == {"bad_quaternion_norm": 1, "poisoned": 1}


def test_time_going_backwards_dropped():
    nav = NavAssembler()
    nav.push(att(8))
    nav.push(pos(8))
    assert nav.push(att(4)) is None and nav.push(pos(4)) is None
    assert nav.counters.backwards == 2
    nav.push(att(12))
    assert nav.push(att(10)) is None  # older than a half already waiting
    assert nav.counters.backwards == 3
    assert isinstance(nav.push(pos(12)), NavSample)


def test_position_without_matching_attitude_dropped_when_newer_stamp_arrives():
    nav = NavAssembler()
    assert nav.push(pos(4)) is None
    assert nav.push(att(8)) is None  # pos(4) can never be paired now
    assert nav.counters.unpaired == 1
    assert nav.push(pos(8)).time_boot_ms == 8
    assert nav.push(att(12)) is None
    assert nav.push(att(16)) is None  # att(12) replaced before its position came
    assert nav.counters.unpaired == 2
    assert nav.push(pos(16)).time_boot_ms == 16
    assert nav.counters.samples == 2


def test_duplicate_half_before_pairing_counted_identical_kept_conflicting_dropped():
    nav = NavAssembler()
    nav.push(att(4, omega=(1.0, 1.0, 1.0)))
    nav.push(att(4, omega=(1.0, 1.0, 1.0)))  # the same half twice (a duplicated datagram)
    assert nav.push(pos(4)).omega_body_rad_s == (1.0, 1.0, 1.0)
    assert only_nonzero(nav.counters) == {"samples": 1, "duplicate": 1}
    nav.push(att(8, omega=(1.0, 1.0, 1.0)))
    nav.push(att(8, omega=(2.0, 2.0, 2.0)))  # two different halves for one stamp: trust neither
    assert nav.push(pos(8)) is None
    assert only_nonzero(nav.counters) == {"samples": 1, "duplicate": 2, "poisoned": 2}


def test_repeat_of_last_completed_sample_reported_distinctly():
    nav = NavAssembler()
    nav.push(att(20))
    assert isinstance(nav.push(pos(20)), NavSample)
    # Lockstep re-send after 100 ms without an answer: the same pair again.
    assert nav.push(att(20)) is None
    assert nav.push(pos(20)) == Repeat(20)
    assert nav.push(pos(20)) is None
    assert nav.push(att(20)) == Repeat(20)
    assert nav.counters.repeats == 2 and nav.counters.samples == 1
    nav.push(att(24))
    assert isinstance(nav.push(pos(24)), NavSample)


def test_half_of_a_repeat_then_the_next_sample():
    nav = NavAssembler()
    nav.push(att(20))
    nav.push(pos(20))
    assert nav.push(att(20)) is None  # the repeated position got lost
    nav.push(att(24))
    assert nav.push(pos(24)).time_boot_ms == 24
    assert nav.counters.unpaired == 1 and nav.counters.repeats == 0


def test_repeat_completes_a_sample_whose_first_half_was_lost():
    nav = NavAssembler()
    assert nav.push(att(20)) is None  # pos(20) lost: no answer, so the SITL re-sends
    assert nav.push(att(20)) is None
    assert nav.push(pos(20)).time_boot_ms == 20
    assert nav.counters.repeats == 0


def test_other_messages_ignored_and_reset_forgets_stamps():
    nav = NavAssembler()
    assert nav.push(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)) is None
    # A payload field named id must not be mistaken for the message id.
    assert nav.push(mavlink.MAVLink_statustext_message(6, b"hi", id=31)) is None
    assert nav.push(mavlink.MAVLink_statustext_message(6, b"hi", id=32)) is None
    nav.push(att(100))
    nav.push(pos(100))
    nav.reset()
    nav.push(att(0))
    assert nav.push(pos(0)).time_boot_ms == 0
    assert nav.counters.backwards == 0


# ------------------------------------------------------------------------------- motor commands

OMEGA_MAX = 1000.0


def aos(time_usec=4000, omega=(100.0, 200.0, 300.0, 400.0), active=0b1111):
    return mavlink.MAVLink_actuator_output_status_message(time_usec, active, list(omega) + [0.0] * 28)


def test_valid_command_accepted_including_the_limits():
    assert validate_motor_command(aos(), OMEGA_MAX) == MotorCommand(4, (100.0, 200.0, 300.0, 400.0))
    assert validate_motor_command(aos(omega=(0.0, 0.0, OMEGA_MAX, OMEGA_MAX)), OMEGA_MAX) == MotorCommand(
        4, (0.0, 0.0, OMEGA_MAX, OMEGA_MAX))


def test_valid_command_from_the_wire():
    frame = MavlinkCodec(1, 191).actuator_output_status(1234, (1.5, 2.5, 3.5, 999.5))
    (msg,) = MavlinkCodec(1, 1, peer=(1, 191)).feed(frame)
    assert validate_motor_command(msg, OMEGA_MAX) == MotorCommand(1234, (1.5, 2.5, 3.5, 999.5))


@pytest.mark.parametrize(
    "msg, reason",
    [
        (aos(omega=(math.nan, 1.0, 1.0, 1.0)), CommandRejection.NON_FINITE),
        (aos(omega=(1.0, 1.0, 1.0, math.inf)), CommandRejection.NON_FINITE),
        (aos(omega=(1.0, -math.inf, 1.0, 1.0)), CommandRejection.NON_FINITE),
        (aos(omega=(1.0, 1.0, -0.001, 1.0)), CommandRejection.NEGATIVE),
        (aos(omega=(1.0, 1.0, 1.0, OMEGA_MAX + 0.01)), CommandRejection.ABOVE_MAX),
        (aos(active=0b0111), CommandRejection.BAD_ACTIVE_MASK),
        (aos(active=0b11111), CommandRejection.BAD_ACTIVE_MASK),
        (aos(active=0), CommandRejection.BAD_ACTIVE_MASK),
        (aos(time_usec=4001), CommandRejection.BAD_TIME),
        (mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3), CommandRejection.WRONG_MESSAGE),
        (mavlink.MAVLink_statustext_message(6, b"x", id=375), CommandRejection.WRONG_MESSAGE),
    ],
)
def test_bad_command_rejected_whole_never_clamped(msg, reason):
    assert validate_motor_command(msg, OMEGA_MAX) is reason


@pytest.mark.parametrize(("field", "value"), [("rate", 36.0), ("rate", -1e6), ("pos", 1.0e4 + 1), ("pos", -1e30),
                                               ("vel", 101.0), ("vel", -1e30)])
def test_implausible_values_are_refused_and_their_partner_never_pairs(field, value):
    nav = NavAssembler()
    omega = (0.0, 0.0, value) if field == "rate" else (0.0, 0.0, 0.0)
    p = (value, 0.0, 0.0) if field == "pos" else (0.0, 0.0, 0.0)
    v = (0.0, value, 0.0) if field == "vel" else (0.0, 0.0, 0.0)
    assert nav.push(pos(4, p, v)) is None
    assert nav.push(att(4, Q_LEVEL, omega)) is None
    assert only_nonzero(nav.counters) == {"implausible": 1, "poisoned": 1}
    assert isinstance(nav.push(att(8)), type(None)) and isinstance(nav.push(pos(8)), NavSample)


def test_a_forged_half_never_pairs_with_the_genuine_one():
    """Two different position halves for one stamp: neither is trusted, the genuine attitude finds none."""
    nav = NavAssembler()
    assert nav.push(pos(4, (5.0, 0.0, 0.0))) is None  # forged
    assert nav.push(pos(4, (0.0, 0.0, 0.0))) is None  # genuine
    assert nav.push(att(4)) is None
    assert nav.counters.samples == 0 and nav.counters.poisoned == 2
    assert isinstance(nav.push(pos(8)), type(None)) and isinstance(nav.push(att(8)), NavSample)
