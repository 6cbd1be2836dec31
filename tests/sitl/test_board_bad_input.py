"""Bad motor commands on the board's side, fed to the sans-I/O BoardCore on a fake clock.

A command is accepted whole or rejected whole (never clamped), every rejection is counted by reason,
a rejected command neither advances lockstep nor feeds the command watchdog nor replaces the held
command, and commands while disarmed are ignored and counted.
"""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_scenario, load_vehicle
from fcstack.core.taps import AppliedCommands
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from sitl.board import BoardCore

VEHICLE = load_vehicle()
OMEGA_MAX = VEHICLE.omega_max_rad_s
HOVER = struct.unpack("<f", struct.pack("<f", VEHICLE.hover_omega_rad_s))[0]  # as float32 on the wire
GOOD = (HOVER, HOVER, HOVER, HOVER)


def aos(codec: MavlinkCodec, time_usec: int, omega, active: int = 0b1111) -> bytes:
    return codec.encode(mavlink.MAVLink_actuator_output_status_message(time_usec, active, [*omega] + [0.0] * 28))


def armed_board(lockstep: bool) -> tuple[BoardCore, MavlinkCodec]:
    board = BoardCore(VEHICLE, load_scenario("hover"), lockstep, 0.0, 10.0, tap=AppliedCommands())
    comp = MavlinkCodec(*COMPANION)
    board.poll(0.0)
    board.receive(comp.command_long_arm(True, *BOARD), 0.001)
    assert board.armed and board.pending_ms >= 0
    board.outbox.clear()
    return board, comp


BAD = [
    ((HOVER, math.nan, HOVER, HOVER), 0b1111, "non_finite"),
    ((HOVER, HOVER, HOVER, math.inf), 0b1111, "non_finite"),
    ((-math.inf, HOVER, HOVER, HOVER), 0b1111, "non_finite"),
    ((HOVER, HOVER, -0.001, HOVER), 0b1111, "negative"),
    ((HOVER, OMEGA_MAX + 0.001, HOVER, HOVER), 0b1111, "above_max"),
    ((1e30, HOVER, HOVER, HOVER), 0b1111, "above_max"),
    (GOOD, 0b0111, "bad_active_mask"),
    (GOOD, 0b11111, "bad_active_mask"),
    (GOOD, 0, "bad_active_mask"),
]
BAD_IDS = ["nan", "inf", "minus-inf", "negative", "just-above-max", "huge", "mask-3", "mask-5", "mask-0"]


@pytest.mark.parametrize("omega, active, reason", BAD, ids=BAD_IDS)
def test_bad_command_is_rejected_whole_counted_and_does_not_advance_lockstep(omega, active, reason):
    board, comp = armed_board(lockstep=True)
    pending = board.pending_ms
    for _ in range(3):
        board.receive(aos(comp, pending * 1000, omega, active), 0.002)
    s = board.summary()
    assert s["commands_rejected"] == {reason: 3}
    assert board.world.tick == 0 and board.pending_ms == pending and board.tap.commands == []
    assert board.cmd == board.world.rotor_rad_s and board.outbox == []  # held: nothing stepped, no new sample
    assert [e["text"] for e in s["events"] if e["kind"] == "rejected"] == [f"motor command rejected: {reason}"]
    board.receive(aos(comp, pending * 1000, GOOD), 0.003)  # the good answer still advances it
    assert board.world.tick == 1 and board.tap.commands == [GOOD]


def test_time_that_answers_no_sample_is_rejected():
    board, comp = armed_board(lockstep=True)
    board.receive(aos(comp, board.pending_ms * 1000 + 1, GOOD), 0.002)
    assert board.summary()["commands_rejected"] == {"bad_time": 1} and board.world.tick == 0


@pytest.mark.parametrize("omega", [(0.0, 0.0, 0.0, 0.0), (OMEGA_MAX,) * 4, (0.0, OMEGA_MAX, HOVER, 1.0)])
def test_bounds_themselves_are_accepted(omega):
    board, comp = armed_board(lockstep=True)
    board.receive(aos(comp, board.pending_ms * 1000, omega), 0.002)
    assert board.summary()["commands_rejected"] == {} and board.tap.commands == [omega]


def test_answer_to_another_sample_is_stale_in_lockstep():
    board, comp = armed_board(lockstep=True)
    for stamp in (board.pending_ms - 4, board.pending_ms + 4, 0):
        board.receive(aos(comp, stamp * 1000, GOOD), 0.002)
    assert board.stats.commands_stale == 3 and board.world.tick == 0


@pytest.mark.parametrize("omega, active, reason", BAD, ids=BAD_IDS)
def test_bad_commands_do_not_replace_the_held_command_nor_feed_the_watchdog(omega, active, reason):
    board, comp = armed_board(lockstep=False)
    board.receive(aos(comp, board.pending_ms * 1000, GOOD), 0.002)
    t = 0.002
    while not board.done and t < 1.0:
        t += 0.001
        board.poll(t)
        if board.pending_ms >= 0 and not board.done:
            board.receive(aos(comp, board.pending_ms * 1000, omega, active), t)
        if not board.done:
            assert board.cmd == GOOD
    s = board.summary()
    assert s["reason"] == "command watchdog: motors stopped and disarmed"
    watchdog = [e for e in s["events"] if e["kind"] == "watchdog"]
    assert len(watchdog) == 1 and 0.200 <= watchdog[0]["t_wall_s"] - 0.002 <= 0.201
    assert board.cmd == (0.0, 0.0, 0.0, 0.0) and not board.armed
    assert s["commands_rejected"][reason] > 150 and s["commands_applied"] == 1


def test_commands_while_disarmed_are_ignored_and_counted():
    board = BoardCore(VEHICLE, load_scenario("hover"), True, 0.0, 10.0, tap=AppliedCommands())
    comp = MavlinkCodec(*COMPANION)
    x0 = board.world.state
    t = 0.0
    for _ in range(50):
        board.poll(t)
        board.receive(aos(comp, board.pending_ms * 1000, (OMEGA_MAX,) * 4), t)
        t += 0.004
    assert board.stats.commands_disarmed == 50 and board.stats.commands_applied == 0
    assert board.world.tick == 0 and board.world.state == x0 and board.tap.commands == []
    # After the companion's disarm, too.
    board.receive(comp.command_long_arm(True, *BOARD), t)
    board.receive(aos(comp, board.pending_ms * 1000, GOOD), t)
    board.receive(comp.command_long_arm(False, *BOARD), t)
    assert board.done and not board.failed
    board.receive(aos(comp, board.pending_ms * 1000, GOOD), t)
    assert board.stats.commands_disarmed == 51 and board.stats.commands_applied == 1
    assert board.summary()["commands_while_disarmed"] == 51


def test_commands_from_another_system_are_dropped_before_anything_else():
    board, _ = armed_board(lockstep=True)
    stranger = MavlinkCodec(2, 191)
    board.receive(aos(stranger, board.pending_ms * 1000, GOOD), 0.002)
    board.receive(stranger.command_long_arm(False, *BOARD), 0.002)
    s = board.summary()
    assert s["link"]["wrong_source"] == 2 and board.armed and board.world.tick == 0
    assert s["commands_applied"] == 0 and s["commands_rejected"] == {}


def test_noise_and_messages_with_an_id_field_do_not_break_the_board():
    board, comp = armed_board(lockstep=True)
    for fake_id in (mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, mavlink.MAVLINK_MSG_ID_COMMAND_LONG):
        board.receive(comp.encode(mavlink.MAVLink_statustext_message(6, b"x", fake_id, 0)), 0.002)
    board.receive(bytes(range(256)) * 3, 0.002)
    good = aos(comp, board.pending_ms * 1000, GOOD)
    board.receive(good[:17], 0.002)
    board.receive(good, 0.002)
    s = board.summary()
    assert s["link"]["parse_errors"] + s["link"]["crc_errors"] >= 2
    assert board.armed and board.world.tick == 1 and board.tap.commands == [GOOD]
