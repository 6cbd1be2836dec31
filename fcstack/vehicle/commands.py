"""COMMAND_LONG / COMMAND_INT / SET_MODE: each command checked and answered with one COMMAND_ACK.

A refusal is DENIED (not allowed now: the reason is a STATUSTEXT) or TEMPORARILY_REJECTED (retry
later: no navigation yet, no offboard setpoints yet), counted; a command not known is UNSUPPORTED.
NAV_TAKEOFF's altitude (param7) is above home in COMMAND_LONG, as ArduPilot and MAVProxy send it, and
in COMMAND_INT as its frame says; NaN or 0 takes ``MIS_TAKEOFF_ALT``.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fcstack.vehicle.modes import Event, Mode, requested_event

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
LATER = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED


def param_int(value: float, lo: int, hi: int) -> int | None:
    """A command's float parameter that carries a whole number (a message id, a mode): the number, as a C
    cast truncates it, if it is finite and within ``lo..hi``; else None (the command is refused, not raised on)."""
    if not (math.isfinite(value) and lo <= value < hi + 1):
        return None
    return int(value)


def command_ack(command: int, result: int, sender: tuple[int, int]):
    """The COMMAND_ACK of ``command`` for its ``sender`` (system, component)."""
    return mavlink.MAVLink_command_ack_message(command, result, 0, 0, sender[0], sender[1])


def handle_command(ap, msg, sender: tuple[int, int], now_s: float) -> list:
    if type(msg).id == mavlink.MAVLINK_MSG_ID_SET_MODE:
        result = _set_mode(ap, requested_event(msg.custom_mode), msg.custom_mode, now_s)
        return [command_ack(mavlink.MAV_CMD_DO_SET_MODE, result, sender)]
    cmd = msg.command
    is_int = type(msg).id == mavlink.MAVLINK_MSG_ID_COMMAND_INT
    p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x if is_int else msg.param5,
         msg.y if is_int else msg.param6, msg.z if is_int else msg.param7)
    handler = _HANDLERS.get(cmd)
    if handler is None:
        ap.errors["command_unsupported"] = ap.errors.get("command_unsupported", 0) + 1
        return [command_ack(cmd, UNSUPPORTED, sender)]
    result = handler(ap, p, msg.frame if is_int else None, now_s)
    return [command_ack(cmd, result, sender)]


def _refuse(ap, result: int, text: str) -> int:
    ap.refuse("command_denied", text)
    return result


def _arm_disarm(ap, p, frame, now_s: float) -> int:
    if p[0] == 1.0:
        if ap.mode is not Mode.DISARMED:
            return ACCEPTED  # already armed
        why = ap.pre_arm_problem(now_s)
        if why is not None:
            retry = why in ("no navigation", "no board heartbeat")
            return _refuse(ap, LATER if retry else DENIED, f"arm refused: {why}")
        ap.arm(now_s)
        return ACCEPTED
    if p[0] != 0.0:
        return _refuse(ap, DENIED, f"arm/disarm: param1 {p[0]:g} is neither 1 (arm) nor 0 (disarm)")
    if ap.mode is Mode.DISARMED:
        return ACCEPTED
    forced = p[1] == 21196.0
    if ap.airborne and not forced:
        return _refuse(ap, DENIED, "disarm refused: in the air (land first, or force with param2 21196)")
    ap.disarm(now_s, ap.airborne)
    return ACCEPTED


def _takeoff(ap, p, frame, now_s: float) -> int:
    if ap.mode is Mode.DISARMED:
        return _refuse(ap, DENIED, "takeoff refused: disarmed (arm first)")
    if not ap.can(Event.TAKEOFF):
        return _refuse(ap, DENIED, f"takeoff refused in {ap.mode.value}")
    alt = p[6]
    if math.isnan(alt) or alt == 0.0:  # not given (a takeoff to the ground is no takeoff)
        alt = ap.settings.takeoff_alt_m
    elif frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
        if ap.origin is None:
            return _refuse(ap, DENIED, "takeoff refused: an AMSL altitude needs the geodetic origin")
        alt -= ap.origin.alt_m - ap.home_ned_m[2]
    fence = ap.settings.fence_alt_max_m
    if not (math.isfinite(alt) and alt > 0.0) or (fence > 0.0 and alt > fence):
        return _refuse(ap, DENIED, f"takeoff refused: altitude {alt:g} m above home is not within 0.."
                       f"{fence if fence > 0.0 else math.inf:g} m")
    ap.takeoff(now_s, alt)
    return ACCEPTED


def _land(ap, p, frame, now_s: float) -> int:
    if ap.mode is Mode.DISARMED:
        return _refuse(ap, DENIED, "land refused: disarmed")
    if ap.mode in (Mode.LAND, Mode.GROUND):  # landing already, or on the ground
        return ACCEPTED
    ap.change(Event.LAND, now_s, "landing")
    return ACCEPTED


def _rtl(ap, p, frame, now_s: float) -> int:
    if not ap.can(Event.RTL) or ap.home_ned_m is None:
        return _refuse(ap, DENIED, f"return to launch refused in {ap.mode.value}")
    ap.change(Event.RTL, now_s, "returning to launch")
    return ACCEPTED


def _mission_start(ap, p, frame, now_s: float) -> int:
    return _set_mode(ap, Event.MISSION, None, now_s, first=param_int(p[0], 0, 0xFFFF))


def _do_set_mode(ap, p, frame, now_s: float) -> int:
    base, main, sub = (param_int(v, 0, 0xFF) for v in p[:3])
    if None in (base, main, sub):
        return _refuse(ap, DENIED, f"set mode refused: base mode {p[0]:g}, custom mode {p[1]:g} and submode "
                       f"{p[2]:g} must be whole numbers 0..255")
    if not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return _refuse(ap, DENIED, "set mode refused: only custom modes (base mode flag CUSTOM_MODE_ENABLED)")
    custom = (main << 16) | (sub << 24)
    return _set_mode(ap, requested_event(custom), custom, now_s)


def _set_mode(ap, event: Event | None, custom: int | None, now_s: float, first: int | None = None) -> int:
    if event is None:
        main, sub = (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
        return _refuse(ap, DENIED, f"set mode refused: custom mode {main}/{sub} is not one of this vehicle's")
    if ap.mode is Mode.DISARMED and event is not Event.HOLD:
        return _refuse(ap, DENIED, f"{event.value} refused: disarmed (arm first)")
    if event is Event.TAKEOFF:
        return _takeoff(ap, (0.0,) * 6 + (math.nan,), None, now_s)
    if event is Event.LAND:
        return _land(ap, (), None, now_s)
    if event is Event.RTL:
        return _rtl(ap, (), None, now_s)
    if not ap.can(event):
        return _refuse(ap, DENIED, f"{event.value} refused in {ap.mode.value}")
    if event is Event.OFFBOARD and not ap.offboard_ready(now_s):
        return _refuse(ap, LATER, f"offboard refused: no setpoint in the last {ap.settings.offboard_timeout_s:g} s "
                       "(stream SET_POSITION_TARGET_LOCAL_NED first)")
    if event is Event.MISSION:
        if not ap.mission.next_plan:  # (a clear received while a mission flew is kept aside as an empty plan)
            return _refuse(ap, DENIED, "mission refused: no mission uploaded")
        ap.start_mission(now_s, first)
        return ACCEPTED
    ap.change(event, now_s, f"mode {event.value}" if event is not Event.HOLD or ap.mode is not Mode.HOLD else "")
    return ACCEPTED


_HANDLERS = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    mavlink.MAV_CMD_NAV_TAKEOFF: _takeoff,
    mavlink.MAV_CMD_NAV_LAND: _land,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    mavlink.MAV_CMD_MISSION_START: _mission_start,
    mavlink.MAV_CMD_DO_SET_MODE: _do_set_mode,
}
