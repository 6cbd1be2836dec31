"""The board side's one check of a motor command (ACTUATOR_OUTPUT_STATUS): accepted whole or rejected whole."""

from __future__ import annotations

import enum
import math

from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.types import MotorCommand
from fcstack.core.wire import ACTIVE_MASK

_AOS_ID = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS
_isfinite = math.isfinite


class CommandRejection(enum.Enum):
    """Why a motor command was refused whole (the board never clamps)."""

    WRONG_MESSAGE = "wrong_message"
    BAD_ACTIVE_MASK = "bad_active_mask"
    BAD_TIME = "bad_time"  # time_usec is not a whole number of milliseconds, so answers no sample
    NON_FINITE = "non_finite"
    NEGATIVE = "negative"
    ABOVE_MAX = "above_max"


def validate_motor_command(
    msg: mavlink.MAVLink_message, omega_max_rad_s: float
) -> MotorCommand | CommandRejection:
    """Board side of the contract: an ACTUATOR_OUTPUT_STATUS is accepted whole or rejected whole."""
    if type(msg).id != _AOS_ID:
        return CommandRejection.WRONG_MESSAGE
    time_usec = msg.time_usec
    if msg.active == ACTIVE_MASK and time_usec % 1000:
        return CommandRejection.BAD_TIME
    a = msg.actuator
    omega = (a[0], a[1], a[2], a[3])
    reason = check_motor_values(msg.active, omega, omega_max_rad_s)
    if reason is not None:
        return reason
    return MotorCommand(time_usec // 1000, omega)


def check_motor_values(active: int, omega_rad_s, omega_max_rad_s: float) -> CommandRejection | None:
    """The contract's acceptance rule on the values themselves; None when they are valid.

    Values are compared as given: pass the float32 values read off the wire to judge what a board sees.
    """
    if active != ACTIVE_MASK:
        return CommandRejection.BAD_ACTIVE_MASK
    for w in omega_rad_s[:4]:  # motor by motor, as the board firmware checks them
        if not _isfinite(w):
            return CommandRejection.NON_FINITE
        if w < 0.0:
            return CommandRejection.NEGATIVE
        if w > omega_max_rad_s:
            return CommandRejection.ABOVE_MAX
    return None
