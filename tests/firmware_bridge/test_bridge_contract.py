"""The contract's numbers against pymavlink, and the serial budget against packed traffic."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fcstack.core import wire as w
from fcstack.link.command import CommandRejection, check_motor_values
from firmware_bridge import contract as c


def _mav(sysid: int, compid: int, signing: bool = False) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if signing:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = 1
    return mav


def _nonzero(rng: random.Random) -> float:
    return rng.choice((-1.0, 1.0)) * rng.uniform(0.001, 50.0)


def _heartbeat(mav: mavlink.MAVLink) -> bytes:
    return mav.heartbeat_encode(w.BOARD_MAV_TYPE, w.BOARD_AUTOPILOT, 0, 0, 0).pack(mav)


def _nav_sample(mav: mavlink.MAVLink, rng: random.Random, t_ms: int) -> list[bytes]:
    """Worst case: every field the contract fills is non-zero; the unused repr_offset_q stays zero."""
    q = [_nonzero(rng) for _ in range(4)]
    return [
        mav.attitude_quaternion_encode(t_ms, *q, *(_nonzero(rng) for _ in range(3))).pack(mav),
        mav.local_position_ned_encode(t_ms, *(_nonzero(rng) for _ in range(6))).pack(mav),
    ]


def _motor_command(mav: mavlink.MAVLink, rng: random.Random, t_ms: int) -> bytes:
    omega = [rng.uniform(1.0, w.DEFAULT_OMEGA_MAX_RAD_S) for _ in range(4)] + [0.0] * 28
    return mav.actuator_output_status_encode(t_ms * 1000, w.ACTIVE_MASK, omega).pack(mav)


def _rpm_set(mav: mavlink.MAVLink, rng: random.Random) -> list[bytes]:
    return [mav.raw_rpm_encode(i, rng.uniform(100.0, 9549.0)).pack(mav) for i in range(4)]


def test_identities_ids_and_rules_match_pymavlink():
    assert (w.BOARD[0], w.BOARD[1]) == (1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    assert (w.BOARD_MAV_TYPE, w.BOARD_AUTOPILOT) == (
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_AUTOPILOT_GENERIC,
    )
    assert (w.COMPANION[0], w.COMPANION[1]) == (1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
    assert (w.COMPANION_MAV_TYPE, w.COMPANION_AUTOPILOT) == (
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_AUTOPILOT_INVALID,
    )
    for msg_id in w.MsgId:
        assert getattr(mavlink, f"MAVLINK_MSG_ID_{msg_id.name}") == msg_id
    assert w.MAV_CMD_COMPONENT_ARM_DISARM == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    assert w.MAV_MODE_FLAG_SAFETY_ARMED == mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert (w.COMMAND_WATCHDOG_MS, w.NAV_WATCHDOG_MS) == (200, 100)
    assert (w.LOCKSTEP_RESEND_MS, w.LOCKSTEP_NO_PROGRESS_MS) == (100, 2000)


def test_worst_case_frame_sizes_are_what_pymavlink_packs():
    rng = random.Random(1)
    mav = _mav(1, 1)
    att, pos = _nav_sample(mav, rng, 1234)
    rpm = _rpm_set(mav, rng)
    assert len(att) == w.FRAME_BYTES_MAX[w.MsgId.ATTITUDE_QUATERNION] == 44
    assert len(pos) == w.FRAME_BYTES_MAX[w.MsgId.LOCAL_POSITION_NED] == 40
    assert len(_motor_command(mav, rng, 4)) == w.FRAME_BYTES_MAX[w.MsgId.ACTUATOR_OUTPUT_STATUS] == 40
    assert [len(f) for f in rpm] == [w.RAW_RPM_INDEX0_FRAME_BYTES_MAX] + [
        w.FRAME_BYTES_MAX[w.MsgId.RAW_RPM]
    ] * 3
    assert len(_heartbeat(mav)) == w.FRAME_BYTES_MAX[w.MsgId.HEARTBEAT]
    # Zeros in the content only ever shorten a frame.
    assert len(mav.attitude_quaternion_encode(0, 1, 0, 0, 0, 0, 0, 0).pack(mav)) < len(att)
    assert len(mav.actuator_output_status_encode(0, w.ACTIVE_MASK, [0.0] * 32).pack(mav)) < 40
    # Signing adds the same 13 bytes to every frame.
    signed = _mav(1, 1, signing=True)
    assert len(_motor_command(signed, rng, 4)) == 40 + w.MAVLINK2_SIGNATURE_BYTES
    assert len(_heartbeat(signed)) == w.FRAME_BYTES_MAX[w.MsgId.HEARTBEAT] + w.MAVLINK2_SIGNATURE_BYTES


@pytest.mark.parametrize("rate_hz", [250, 500, 1000])
@pytest.mark.parametrize("signing", [False, True])
def test_budget_equals_one_second_of_packed_worst_case_traffic(rate_hz, signing):
    rng = random.Random(rate_hz)
    board, companion = _mav(1, 1, signing), _mav(1, 191, signing)
    period_ms = c.control_period_ms(rate_hz)
    down = up = 0
    for t_ms in range(0, 1000, period_ms):
        down += sum(map(len, _nav_sample(board, rng, t_ms)))
        up += len(_motor_command(companion, rng, t_ms))
    down += sum(len(f) for _ in range(w.DEFAULT_RPM_RATE_HZ) for f in _rpm_set(board, rng))
    down += len(_heartbeat(board))
    up += len(_heartbeat(companion))
    budget = c.link_budget(rate_hz, w.DEFAULT_RPM_RATE_HZ, w.SERIAL_BAUD, signing)
    assert (budget.down_bytes_s, budget.up_bytes_s) == (down, up)
    assert budget.capacity_bytes_s == 92160
    assert math.isclose(budget.down_fraction, down / 92160)
    assert math.isclose(budget.up_fraction, up / 92160)


def test_budget_figures_at_921600_baud():
    unsigned_250 = c.link_budget(250, 50, 921600, signing=False)
    assert (unsigned_250.down_bytes_s, unsigned_250.up_bytes_s) == (24371, 10021)
    signed_1k = c.link_budget(1000, 50, 921600, signing=True)
    assert (signed_1k.down_bytes_s, signed_1k.up_bytes_s) == (115984, 53034)
    assert "1000 Hz control" in signed_1k.summary() and "125.9 %" in signed_1k.summary()


def test_check_budget_limits_each_direction():
    c.check_budget(c.link_budget(500, 50, 921600, signing=True))  # 66 % down
    with pytest.raises(c.BudgetError) as err:
        c.check_budget(c.link_budget(1000, 50, 921600, signing=False))
    message = str(err.value)
    assert "\n" not in message and message.startswith("board->companion needs 87371 B/s, 94.8 %")
    uplink_heavy = c.LinkBudget(
        250, 50, 921600, False, down_bytes_s=100.0, up_bytes_s=80000.0, capacity_bytes_s=92160.0
    )
    with pytest.raises(c.BudgetError, match="^companion->board needs 80000 B/s, 86.8 %"):
        c.check_budget(uplink_heavy)
    c.check_budget(uplink_heavy, limit=0.9)
    at_limit = c.LinkBudget(
        250, 50, 921600, False, down_bytes_s=73728.0, up_bytes_s=0.0, capacity_bytes_s=92160.0
    )
    c.check_budget(at_limit)  # exactly 80 % is allowed


def test_budget_refuses_inputs_outside_the_contract():
    with pytest.raises(c.ContractError, match="whole ms"):
        c.link_budget(300)
    with pytest.raises(c.ContractError, match="positive"):
        c.link_budget(0)
    with pytest.raises(c.ContractError, match="baud"):
        c.link_budget(250, 50, 0)
    with pytest.raises(c.ContractError, match="rpm"):
        c.link_budget(250, -1)
    assert [c.control_period_ms(r) for r in (250, 500, 1000, 200)] == [4, 2, 1, 5]


def test_motor_command_rule():
    ok = (0.0, 1.0, 999.0, 1000.0)
    assert check_motor_values(0b1111, ok, 1000.0) is None
    assert check_motor_values(0b0111, ok, 1000.0) is CommandRejection.BAD_ACTIVE_MASK
    assert check_motor_values(0b11111, ok, 1000.0) is CommandRejection.BAD_ACTIVE_MASK
    assert check_motor_values(0b1111, (1.0, math.nan, 1.0, 1.0), 1000.0) is CommandRejection.NON_FINITE
    assert check_motor_values(0b1111, (1.0, 1.0, math.inf, 1.0), 1000.0) is CommandRejection.NON_FINITE
    assert check_motor_values(0b1111, (1.0, 1.0, 1.0, -1e-30), 1000.0) is CommandRejection.NEGATIVE
    assert check_motor_values(0b1111, (1000.0001, 1.0, 1.0, 1.0), 1000.0) is CommandRejection.ABOVE_MAX
    assert check_motor_values(0b1111, (-0.0, 1.0, 1.0, 1.0), 1000.0) is None
