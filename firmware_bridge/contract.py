"""The wire contract (PROTOCOL.md) as data both ends read: identities, messages, rates, rules, budget.

Values are plain numbers rather than pymavlink imports so that the firmware build, the SITL and the stack
can read them without loading a dialect; the tests hold every number against pymavlink itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum, StrEnum


class ContractError(ValueError):
    """An input that the wire contract does not allow."""


class BudgetError(ContractError):
    """A direction of the serial link would need more than its allowed share of the line."""


@dataclass(frozen=True, slots=True)
class Party:
    """A MAVLink identity on the link and what its HEARTBEAT says about it."""

    sysid: int
    compid: int
    mav_type: int
    autopilot: int


# MAV_TYPE_QUADROTOR / MAV_AUTOPILOT_GENERIC, compid MAV_COMP_ID_AUTOPILOT1.
BOARD = Party(sysid=1, compid=1, mav_type=2, autopilot=0)
# MAV_TYPE_ONBOARD_CONTROLLER / MAV_AUTOPILOT_INVALID, compid MAV_COMP_ID_ONBOARD_COMPUTER.
COMPANION = Party(sysid=1, compid=191, mav_type=18, autopilot=8)


class MsgId(IntEnum):
    """Message ids of the common dialect that the contract uses."""

    HEARTBEAT = 0
    ATTITUDE_QUATERNION = 31
    LOCAL_POSITION_NED = 32
    COMMAND_LONG = 76
    COMMAND_ACK = 77
    STATUSTEXT = 253
    RAW_RPM = 339
    ACTUATOR_OUTPUT_STATUS = 375


DEFAULT_CONTROL_RATE_HZ = 250
DEFAULT_RPM_RATE_HZ = 50
HEARTBEAT_RATE_HZ = 1
MOTOR_COUNT = 4

# Arming and motor commands.
MAV_CMD_COMPONENT_ARM_DISARM = 400
ARM_PARAM1 = 1.0
DISARM_PARAM1 = 0.0
MAV_MODE_FLAG_SAFETY_ARMED = 128
ACTIVE_MASK = 0b1111
DEFAULT_OMEGA_MAX_RAD_S = 1000.0

# Watchdogs, all in wall-clock time.
COMMAND_WATCHDOG_MS = 200
NAV_WATCHDOG_MS = 100
LOCKSTEP_RESEND_MS = 100
LOCKSTEP_NO_PROGRESS_MS = 2000

SERIAL_BAUD = 921600
UART_BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit
BUDGET_LIMIT = 0.8

# MAVLink 2 framing: STX, len, incompat, compat, seq, sysid, compid, 3-byte msgid; CRC; signature.
MAVLINK2_HEADER_BYTES = 10
MAVLINK2_CRC_BYTES = 2
MAVLINK2_SIGNATURE_BYTES = 13

# Largest frame each message takes on the wire with the contract's content, after zero-truncation:
# only the trailing zeros the contract itself forces are stripped (the unused extension
# repr_offset_q of ATTITUDE_QUATERNION, actuator[4..31] of ACTUATOR_OUTPUT_STATUS); every last
# field that carries a measurement or a command is taken as non-zero.
FRAME_BYTES_MAX = {
    MsgId.HEARTBEAT: 21,
    MsgId.ATTITUDE_QUATERNION: 44,
    MsgId.LOCAL_POSITION_NED: 40,
    MsgId.ACTUATOR_OUTPUT_STATUS: 40,
    MsgId.RAW_RPM: 17,
}
# RAW_RPM's last wire field is `index`, so motor index 0 always loses one byte.
RAW_RPM_INDEX0_FRAME_BYTES_MAX = 16


class Reject(StrEnum):
    """Why a motor command is rejected whole; the names the board reference prints."""

    MASK = "mask"
    NONFINITE = "nonfinite"
    NEGATIVE = "negative"
    ABOVE_MAX = "above_max"


def check_motor_command(active: int, omega_rad_s: Sequence[float], omega_max_rad_s: float) -> Reject | None:
    """The contract's acceptance rule for ACTUATOR_OUTPUT_STATUS; None when the command is valid.

    Values are compared as given: pass the float32 values read off the wire to judge what a board sees.
    """
    if active != ACTIVE_MASK:
        return Reject.MASK
    for omega in omega_rad_s[:MOTOR_COUNT]:
        if not math.isfinite(omega):
            return Reject.NONFINITE
        if omega < 0.0:
            return Reject.NEGATIVE
        if omega > omega_max_rad_s:
            return Reject.ABOVE_MAX
    return None


def control_period_ms(control_rate_hz: float) -> int:
    """The control period, which the contract requires to be a whole number of milliseconds."""
    if not control_rate_hz > 0:
        raise ContractError(f"control rate must be positive, got {control_rate_hz!r} Hz")
    period_ms = 1000.0 / control_rate_hz
    if abs(period_ms - round(period_ms)) > 1e-9:
        raise ContractError(
            f"control rate {control_rate_hz:g} Hz gives a {period_ms:.4g} ms period; it must be whole ms"
        )
    return round(period_ms)


@dataclass(frozen=True, slots=True)
class LinkBudget:
    """Steady-state serial traffic each way against the line's capacity (worst-case frame sizes)."""

    control_rate_hz: float
    rpm_rate_hz: float
    baud: int
    signing: bool
    down_bytes_s: float  # board -> companion
    up_bytes_s: float  # companion -> board
    capacity_bytes_s: float

    @property
    def down_fraction(self) -> float:
        return self.down_bytes_s / self.capacity_bytes_s

    @property
    def up_fraction(self) -> float:
        return self.up_bytes_s / self.capacity_bytes_s

    def summary(self) -> str:
        return (
            f"{self.control_rate_hz:g} Hz control, {self.rpm_rate_hz:g} Hz rpm, {self.baud} baud, "
            f"signing {'on' if self.signing else 'off'}: down {self.down_bytes_s:.0f} B/s "
            f"({100 * self.down_fraction:.1f} %), up {self.up_bytes_s:.0f} B/s "
            f"({100 * self.up_fraction:.1f} %) of {self.capacity_bytes_s:.0f} B/s"
        )


def link_budget(
    control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ,
    rpm_rate_hz: float = DEFAULT_RPM_RATE_HZ,
    baud: int = SERIAL_BAUD,
    signing: bool = False,
) -> LinkBudget:
    """Bytes per second each way for the contract's streams; COMMAND_LONG/ACK and STATUSTEXT are rare."""
    control_period_ms(control_rate_hz)
    if not rpm_rate_hz >= 0:
        raise ContractError(f"rpm rate must be zero or positive, got {rpm_rate_hz!r} Hz")
    if not (isinstance(baud, int) and baud > 0):
        raise ContractError(f"baud must be a positive integer, got {baud!r}")
    sig = MAVLINK2_SIGNATURE_BYTES if signing else 0
    nav_sample = (
        FRAME_BYTES_MAX[MsgId.ATTITUDE_QUATERNION] + FRAME_BYTES_MAX[MsgId.LOCAL_POSITION_NED] + 2 * sig
    )
    rpm_set = RAW_RPM_INDEX0_FRAME_BYTES_MAX + (MOTOR_COUNT - 1) * FRAME_BYTES_MAX[MsgId.RAW_RPM]
    rpm_set += MOTOR_COUNT * sig
    heartbeat = FRAME_BYTES_MAX[MsgId.HEARTBEAT] + sig
    command = FRAME_BYTES_MAX[MsgId.ACTUATOR_OUTPUT_STATUS] + sig
    return LinkBudget(
        control_rate_hz=control_rate_hz,
        rpm_rate_hz=rpm_rate_hz,
        baud=baud,
        signing=signing,
        down_bytes_s=control_rate_hz * nav_sample + rpm_rate_hz * rpm_set + HEARTBEAT_RATE_HZ * heartbeat,
        up_bytes_s=control_rate_hz * command + HEARTBEAT_RATE_HZ * heartbeat,
        capacity_bytes_s=baud / UART_BITS_PER_BYTE,
    )


def check_budget(budget: LinkBudget, limit: float = BUDGET_LIMIT) -> None:
    """Raise BudgetError when either direction needs more than ``limit`` of the line."""
    for name, need, fraction in (
        ("board->companion", budget.down_bytes_s, budget.down_fraction),
        ("companion->board", budget.up_bytes_s, budget.up_fraction),
    ):
        if fraction > limit:
            raise BudgetError(
                f"{name} needs {need:.0f} B/s, {100 * fraction:.1f} % of {budget.capacity_bytes_s:.0f} B/s "
                f"at {budget.baud} baud (limit {100 * limit:.0f} %): lower the control rate or raise the baud"
            )
