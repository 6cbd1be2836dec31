"""The wire contract's numbers (docs/PROTOCOL.md), defined once: identities, messages, rates, masks, limits,
watchdogs and frame sizes. Every other module imports them from here.

Values are plain numbers rather than pymavlink imports so that any layer (and the firmware build) can
read them without loading a dialect; the tests hold every number against pymavlink itself.
"""

from __future__ import annotations

from enum import IntEnum

Peer = tuple[int, int]  # (sysid, compid)

# Identities: the board is MAV_COMP_ID_AUTOPILOT1 and says MAV_TYPE_QUADROTOR / MAV_AUTOPILOT_GENERIC in
# its heartbeat; the companion is MAV_COMP_ID_ONBOARD_COMPUTER, MAV_TYPE_ONBOARD_CONTROLLER /
# MAV_AUTOPILOT_INVALID.
BOARD: Peer = (1, 1)
COMPANION: Peer = (1, 191)
BOARD_MAV_TYPE = 2
BOARD_AUTOPILOT = 0
COMPANION_MAV_TYPE = 18
COMPANION_AUTOPILOT = 8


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
HEARTBEAT_PERIOD_S = 1.0 / HEARTBEAT_RATE_HZ
MOTOR_COUNT = 4

# Arming and motor commands.
MAV_CMD_COMPONENT_ARM_DISARM = 400
ARM_PARAM1 = 1.0
DISARM_PARAM1 = 0.0
MAV_MODE_FLAG_SAFETY_ARMED = 128
ACTIVE_MASK = 0b1111
DEFAULT_OMEGA_MAX_RAD_S = 1000.0
# HEARTBEAT custom_mode bit 0 of the board: the SITL runs in lockstep (the companion picks its watchdog).
CUSTOM_MODE_LOCKSTEP = 1

# Navigation samples: the quaternion's norm may be off by this much (float32); within it it is renormalised.
QUAT_NORM_TOL = 1e-3

# Watchdogs, all in wall-clock time.
COMMAND_WATCHDOG_MS = 200
NAV_WATCHDOG_MS = 100
LOCKSTEP_RESEND_MS = 100
LOCKSTEP_NO_PROGRESS_MS = 2000
COMMAND_WATCHDOG_S = COMMAND_WATCHDOG_MS / 1000.0
NAV_WATCHDOG_S = NAV_WATCHDOG_MS / 1000.0
LOCKSTEP_RESEND_S = LOCKSTEP_RESEND_MS / 1000.0
LOCKSTEP_NO_PROGRESS_S = LOCKSTEP_NO_PROGRESS_MS / 1000.0

SERIAL_BAUD = 921600
UART_BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit
BUDGET_LIMIT = 0.8

# MAVLink 2 framing: STX, len, incompat, compat, seq, sysid, compid, 3-byte msgid; CRC; signature.
MAVLINK2_STX = 0xFD
MAVLINK1_STX = 0xFE
MAVLINK2_HEADER_BYTES = 10
MAVLINK1_HEADER_BYTES = 6
MAVLINK2_CRC_BYTES = 2
MAVLINK2_SIGNATURE_BYTES = 13
MAVLINK_IFLAG_SIGNED = 0x01
SIGNING_KEY_LEN = 32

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
