"""The autopilot's modes, their custom-mode numbers and the one table of transitions between them.

Custom modes use PX4's layout (main mode in bits 16-23, sub mode in bits 24-31): MAVSDK decodes the
custom mode of every autopilot that is not ArduPilot as PX4's, so its flight_mode(), offboard.start(),
mission.start_mission() and action.hold() work unchanged. The vehicle shows HOLD while disarmed and
while armed on the ground, as PX4 shows its loiter mode there.
"""

from __future__ import annotations

import enum

from pymavlink.dialects.v20 import common as mavlink

PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_TAKEOFF = 2
PX4_SUB_LOITER = 3
PX4_SUB_MISSION = 4
PX4_SUB_RTL = 5
PX4_SUB_LAND = 6
SUB_SCRIPTED = 100  # fcstack's own: a trajectory given with --trajectory (MAVSDK shows Unknown)


def custom_mode_number(main: int, sub: int) -> int:
    return (main << 16) | (sub << 24)


def split_custom_mode(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


class Mode(enum.Enum):
    DISARMED = "disarmed"
    GROUND = "ground"  # armed, on the ground, waiting for a takeoff
    TAKEOFF = "takeoff"
    HOLD = "hold"  # position hold: where every other mode falls back
    MISSION = "mission"
    OFFBOARD = "offboard"
    RTL = "rtl"  # back over home at the altitude it flies, then land
    LAND = "land"
    SCRIPTED = "scripted"


class Event(enum.Enum):
    ARM = "arm"
    DISARM = "disarm"  # commanded (forced if airborne), auto-disarm on the ground, touchdown
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    OFFBOARD = "offboard"
    RTL = "rtl"
    LAND = "land"
    SCRIPT = "script"  # the scripted flight starts (it arms itself)
    DONE = "done"  # the mode's goal is reached: takeoff altitude, mission end
    FALLBACK = "fallback"  # offboard stream lost, geofence, ground station lost: hold


ARMED_MODES = frozenset(m for m in Mode if m is not Mode.DISARMED)
AIRBORNE_MODES = frozenset((Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.OFFBOARD, Mode.RTL, Mode.LAND, Mode.SCRIPTED))
# Modes entered by a ground station: its loss is a failsafe in these (a scripted flight needs none).
GCS_MODES = frozenset((Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.OFFBOARD, Mode.RTL))

M, E = Mode, Event
_FLYING = (M.TAKEOFF, M.HOLD, M.MISSION, M.OFFBOARD, M.RTL, M.LAND)
# The autopilot's one table of transitions; a pair not listed is refused (COMMAND_ACK DENIED).
TRANSITIONS: dict[tuple[Mode, Event], Mode] = {
    (M.DISARMED, E.ARM): M.GROUND,
    (M.DISARMED, E.SCRIPT): M.SCRIPTED,
    (M.DISARMED, E.HOLD): M.DISARMED,
    (M.GROUND, E.DISARM): M.DISARMED,
    (M.GROUND, E.TAKEOFF): M.TAKEOFF,
    (M.GROUND, E.MISSION): M.MISSION,
    (M.GROUND, E.OFFBOARD): M.OFFBOARD,
    (M.GROUND, E.HOLD): M.GROUND,
    (M.GROUND, E.LAND): M.GROUND,
    (M.TAKEOFF, E.DONE): M.HOLD,
    (M.MISSION, E.DONE): M.HOLD,
    (M.RTL, E.DONE): M.LAND,
    (M.LAND, E.DONE): M.DISARMED,  # touchdown
    **{(m, E.DISARM): M.DISARMED for m in _FLYING},
    **{(m, E.HOLD): M.HOLD for m in _FLYING},
    **{(m, E.FALLBACK): M.HOLD for m in _FLYING if m is not M.LAND},
    **{(m, E.LAND): M.LAND for m in _FLYING},
    **{(m, E.RTL): M.RTL for m in _FLYING},
    **{(m, E.MISSION): M.MISSION for m in _FLYING},
    **{(m, E.OFFBOARD): M.OFFBOARD for m in _FLYING},
    (M.HOLD, E.TAKEOFF): M.TAKEOFF,
    (M.LAND, E.TAKEOFF): M.TAKEOFF,
    (M.SCRIPTED, E.DONE): M.DISARMED,
    (M.SCRIPTED, E.DISARM): M.DISARMED,
    (M.SCRIPTED, E.HOLD): M.HOLD,
    (M.SCRIPTED, E.FALLBACK): M.HOLD,
    (M.SCRIPTED, E.LAND): M.LAND,
    (M.SCRIPTED, E.RTL): M.RTL,
}
del M, E

_HOLD_NUMBER = custom_mode_number(PX4_MAIN_AUTO, PX4_SUB_LOITER)
CUSTOM_MODE: dict[Mode, int] = {
    Mode.DISARMED: _HOLD_NUMBER,
    Mode.GROUND: _HOLD_NUMBER,
    Mode.HOLD: _HOLD_NUMBER,
    Mode.TAKEOFF: custom_mode_number(PX4_MAIN_AUTO, PX4_SUB_TAKEOFF),
    Mode.MISSION: custom_mode_number(PX4_MAIN_AUTO, PX4_SUB_MISSION),
    Mode.RTL: custom_mode_number(PX4_MAIN_AUTO, PX4_SUB_RTL),
    Mode.LAND: custom_mode_number(PX4_MAIN_AUTO, PX4_SUB_LAND),
    Mode.OFFBOARD: custom_mode_number(PX4_MAIN_OFFBOARD, 0),
    Mode.SCRIPTED: custom_mode_number(PX4_MAIN_AUTO, SUB_SCRIPTED),
}
# What a DO_SET_MODE custom mode asks for (main, sub) -> event; sub 0 stands for any sub mode of OFFBOARD.
REQUESTS: dict[tuple[int, int], Event] = {
    (PX4_MAIN_AUTO, PX4_SUB_LOITER): Event.HOLD,
    (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF): Event.TAKEOFF,
    (PX4_MAIN_AUTO, PX4_SUB_MISSION): Event.MISSION,
    (PX4_MAIN_AUTO, PX4_SUB_RTL): Event.RTL,
    (PX4_MAIN_AUTO, PX4_SUB_LAND): Event.LAND,
    (PX4_MAIN_OFFBOARD, 0): Event.OFFBOARD,
}


def base_mode(mode: Mode) -> int:
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if mode in ARMED_MODES:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    if mode not in (Mode.DISARMED, Mode.GROUND):
        flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    return flags


def requested_event(custom_mode: int) -> Event | None:
    main, sub = split_custom_mode(custom_mode)
    if main == PX4_MAIN_OFFBOARD:
        sub = 0
    return REQUESTS.get((main, sub))


def next_mode(mode: Mode, event: Event) -> Mode | None:
    """The mode ``event`` leads to from ``mode``, None if the table has no such transition."""
    return TRANSITIONS.get((mode, event))
