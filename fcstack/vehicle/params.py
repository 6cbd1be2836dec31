"""The parameter table: every gain, pseudo-differentiator bandwidth, limit and failsafe setting as a
named MAVLink float parameter (16 characters at most), and the checks a PARAM_SET passes.

Gains are the controller's (``Gains``); the autopilot's own settings are ``AutopilotSettings``; the
vehicle file's limits are shown read-only (the board checks commands against the same file).
``MIS_TAKEOFF_ALT`` keeps PX4's name because MAVSDK's ``action.set_takeoff_altitude`` sets it.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass

from fcstack.core.params import Gains, LoopGains, Vehicle

PARAM_ID_LEN = 16
_MOTION_FIELDS = ("vel_xy_m_s", "vel_z_up_m_s", "vel_z_down_m_s", "acc_xy_m_s2", "acc_z_m_s2", "jerk_m_s3",
                  "yaw_rate_rad_s")


@dataclass(frozen=True, slots=True)
class AutopilotSettings:
    takeoff_alt_m: float = 2.5  # NAV_TAKEOFF without an altitude climbs this high above home
    land_speed_m_s: float = 0.5
    land_detect_s: float = 0.5  # touchdown: stopped against a still-descending reference this long
    acceptance_radius_m: float = 1.0  # a waypoint without its own radius is reached within this
    offboard_timeout_s: float = 0.5
    gcs_failsafe: float = 1.0  # 1: ground-station loss -> hold, then land; 0: off
    gcs_timeout_s: float = 5.0
    gcs_land_after_s: float = 10.0
    fence_radius_m: float = 100.0  # 0: no horizontal fence
    fence_alt_max_m: float = 50.0  # 0: no altitude fence
    fence_land_after_s: float = 5.0
    arm_tilt_max_deg: float = 10.0
    disarm_ground_s: float = 10.0  # armed on the ground without a takeoff this long -> disarm (0: never)
    vel_xy_m_s: float = 5.0  # the setpoint generator's limits: the vehicle file's [motion] (for_vehicle)
    vel_z_up_m_s: float = 3.0
    vel_z_down_m_s: float = 1.5
    acc_xy_m_s2: float = 3.0
    acc_z_m_s2: float = 2.0
    jerk_m_s3: float = 8.0
    yaw_rate_rad_s: float = 1.0

    @classmethod
    def for_vehicle(cls, vehicle: Vehicle, **overrides) -> AutopilotSettings:
        """The defaults with the vehicle file's motion limits (its ``[motion]`` table)."""
        m = vehicle.motion
        motion = {} if m is None else {k: getattr(m, k) for k in _MOTION_FIELDS}
        return cls(**{**motion, **overrides})

    def motion_limits(self) -> dict[str, float]:
        """The setpoint generator's limits (``MotionLimits`` fields)."""
        return {k: getattr(self, k) for k in _MOTION_FIELDS}


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str
    unit: str
    lo: float
    hi: float
    doc: str
    group: str  # "gains", "setpoint", "autopilot", "failsafe", "vehicle" (read-only)
    key: tuple  # where the value lives: ("gains", field[, index]) / ("settings", field) / ("vehicle", getter)

    @property
    def read_only(self) -> bool:
        return self.group == "vehicle"


_XYZ = ("X", "Y", "Z")
_RPY = ("R", "P", "Y")
_LOOPS = (("POS_O", "position_outer", "position outer loop", _XYZ, "x y z"),
          ("POS_I", "position_inner", "velocity (position inner) loop", _XYZ, "x y z"),
          ("ATT_O", "attitude_outer", "attitude outer loop", _RPY, "roll pitch yaw"),
          ("ATT_I", "attitude_inner", "body-rate (attitude inner) loop", _RPY, "roll pitch yaw"))


def _gain_specs() -> list[ParamSpec]:
    out = []
    for prefix, field, what, axes, axis_names in _LOOPS:
        names = axis_names.split()
        for i, axis in enumerate(axes):
            out.append(ParamSpec(f"{prefix}_WN_{axis}", "rad/s", 1e-4, 1e4,
                                 f"{what} bandwidth wn, {names[i]} (eq. 34)", "gains", ("gains", field, "wn_rad_s", i)))
        for i, axis in enumerate(axes):
            out.append(ParamSpec(f"{prefix}_ZETA_{axis}", "", 1e-3, 100.0,
                                 f"{what} damping zeta, {names[i]} (eq. 34)", "gains", ("gains", field, "zeta", i)))
    for name, field, what in (("DIFF_POS_WN", "diff_position_wn", "position"),
                              ("DIFF_VEL_WN", "diff_velocity_wn", "velocity"),
                              ("DIFF_QUAT_WN", "diff_quaternion_wn", "quaternion"),
                              ("DIFF_RATE_WN", "diff_rate_wn", "body-rate")):
        out.append(ParamSpec(name, "rad/s", 1e-3, 1e5, f"{what} pseudo-differentiator bandwidth (eq. 20)", "gains",
                             ("gains", field)))
    out.append(ParamSpec("DIFF_ZETA", "", 1e-3, 100.0, "pseudo-differentiators' damping (eq. 20)", "gains",
                         ("gains", "diff_zeta")))
    out.append(ParamSpec("HDG_MIN_SPD", "m/s", 0.0, 100.0, "below this speed the heading holds its last value",
                         "gains", ("gains", "heading_min_speed_m_s")))
    return out


_SETTINGS = (
    ("SP_VEL_XY", "vel_xy_m_s", "m/s", 0.1, 20.0, "setpoint generator: horizontal speed limit", "setpoint"),
    ("SP_VEL_UP", "vel_z_up_m_s", "m/s", 0.1, 10.0, "setpoint generator: climb rate limit", "setpoint"),
    ("SP_VEL_DN", "vel_z_down_m_s", "m/s", 0.1, 10.0, "setpoint generator: descent rate limit", "setpoint"),
    ("SP_ACC_XY", "acc_xy_m_s2", "m/s^2", 0.1, 10.0, "setpoint generator: horizontal acceleration limit",
     "setpoint"),
    ("SP_ACC_Z", "acc_z_m_s2", "m/s^2", 0.1, 10.0, "setpoint generator: vertical acceleration limit", "setpoint"),
    ("SP_JERK", "jerk_m_s3", "m/s^3", 0.1, 100.0, "setpoint generator: jerk limit", "setpoint"),
    ("SP_YAW_RATE", "yaw_rate_rad_s", "rad/s", 0.05, 5.0, "setpoint generator: yaw rate limit", "setpoint"),
    ("MIS_TAKEOFF_ALT", "takeoff_alt_m", "m", 0.5, 100.0, "takeoff altitude above home when the command gives none",
     "autopilot"),
    ("MIS_ACC_RAD", "acceptance_radius_m", "m", 0.1, 50.0, "waypoint acceptance radius when the item gives none",
     "autopilot"),
    ("LND_SPEED", "land_speed_m_s", "m/s", 0.1, 3.0, "descent rate when landing", "autopilot"),
    ("LND_DET_TIME", "land_detect_s", "s", 0.1, 5.0, "touchdown: stopped against the descending reference this long",
     "autopilot"),
    ("ARM_TILT_MAX", "arm_tilt_max_deg", "deg", 1.0, 60.0, "pre-arm check: the largest tilt counted as level",
     "autopilot"),
    ("DISARM_GND_S", "disarm_ground_s", "s", 0.0, 600.0,
     "armed on the ground without a takeoff this long: disarm (0: never)", "autopilot"),
    ("OFB_TIMEOUT", "offboard_timeout_s", "s", 0.1, 10.0, "offboard: no setpoint this long -> hold", "failsafe"),
    ("FS_GCS_ENABLE", "gcs_failsafe", "", 0.0, 1.0, "ground-station loss failsafe: 1 on, 0 off", "failsafe"),
    ("FS_GCS_TIMEOUT", "gcs_timeout_s", "s", 1.0, 120.0,
     "no ground-station heartbeat this long in a ground-station mode -> hold", "failsafe"),
    ("FS_GCS_LAND_S", "gcs_land_after_s", "s", 0.0, 600.0, "ground station still lost this long after the hold -> land",
     "failsafe"),
    ("GF_RADIUS", "fence_radius_m", "m", 0.0, 1e4, "geofence: horizontal radius around the origin (0: off)",
     "failsafe"),
    ("GF_ALT_MAX", "fence_alt_max_m", "m", 0.0, 1e4, "geofence: highest altitude above the origin (0: off)",
     "failsafe"),
    ("GF_LAND_S", "fence_land_after_s", "s", 0.0, 600.0, "geofence: hold at the boundary this long, then land",
     "failsafe"),
)

_VEHICLE = (
    ("MOT_OMEGA_MAX", "omega_max_rad_s", "rad/s", "largest rotor speed command (vehicle file)"),
    ("NAV_LIM_POS", "nav_limits.position_m", "m", "navigation plausibility limit: position (vehicle file)"),
    ("NAV_LIM_VEL", "nav_limits.velocity_m_s", "m/s", "navigation plausibility limit: velocity (vehicle file)"),
    ("NAV_LIM_RATE", "nav_limits.rate_rad_s", "rad/s", "navigation plausibility limit: body rate (vehicle file)"),
)

PARAMS: tuple[ParamSpec, ...] = (
    *_gain_specs(),
    *(ParamSpec(n, u, lo, hi, d, g, ("settings", f)) for n, f, u, lo, hi, d, g in _SETTINGS),
    *(ParamSpec(n, u, -math.inf, math.inf, d, "vehicle", ("vehicle", f)) for n, f, u, d in _VEHICLE),
)
BY_NAME: dict[str, ParamSpec] = {p.name: p for p in PARAMS}
INDEX: dict[str, int] = {p.name: i for i, p in enumerate(PARAMS)}


def float32(x: float) -> float:
    """``x`` as the wire carries it (PARAM_VALUE is a float32)."""
    try:
        return struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def value_of(spec: ParamSpec, gains: Gains, settings: AutopilotSettings, vehicle: Vehicle) -> float:
    where, *path = spec.key
    if where == "gains":
        v = getattr(gains, path[0])
        if len(path) == 3:
            v = getattr(v, path[1])[path[2]]
        return float(v)
    if where == "settings":
        return float(getattr(settings, path[0]))
    obj = vehicle
    for part in path[0].split("."):
        obj = getattr(obj, part)
    return float(obj)


def _with(loop: LoopGains, field: str, index: int, value: float) -> LoopGains:
    v = list(getattr(loop, field))
    v[index] = value
    return dataclasses.replace(loop, **{field: tuple(v)})


def with_value(spec: ParamSpec, value: float, gains: Gains, settings: AutopilotSettings
               ) -> tuple[Gains, AutopilotSettings]:
    """The gains and settings with ``spec`` set to ``value`` (not checked: see ``check``)."""
    where, *path = spec.key
    if where == "gains":
        if len(path) == 3:
            loop = getattr(gains, path[0])
            return dataclasses.replace(gains, **{path[0]: _with(loop, path[1], path[2], value)}), settings
        return dataclasses.replace(gains, **{path[0]: value}), settings
    return gains, dataclasses.replace(settings, **{path[0]: value})


def check_value(spec: ParamSpec, value: float) -> str | None:
    """Why ``value`` cannot be set (one line), or None; the stability of new gains is checked apart."""
    if spec.read_only:
        return f"{spec.name} is read-only (it comes from the vehicle file)"
    if not math.isfinite(value):
        return f"{spec.name}: {value} is not a finite number"
    if not spec.lo <= value <= spec.hi:
        return f"{spec.name}: {value:g} is outside {spec.lo:g}..{spec.hi:g} {spec.unit}".rstrip()
    if spec.name == "FS_GCS_ENABLE" and value not in (0.0, 1.0):
        return f"{spec.name}: {value:g} must be 0 or 1"
    return None


def param_id(raw) -> str:
    """A PARAM_* message's param_id as text (pymavlink gives str or bytes, NUL-padded to 16)."""
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).decode("ascii", "replace")
    return raw.split("\x00", 1)[0]




def markdown_table(gains: Gains, settings: AutopilotSettings, vehicle: Vehicle) -> list[str]:
    """The parameter table as Markdown lines (the README's), with the values of these gains and settings."""
    lines = ["| Parameter | Default | Range | Unit | Meaning |", "|---|---|---|---|---|"]
    for p in PARAMS:
        rng = "read-only" if p.read_only else f"{p.lo:g} .. {p.hi:g}"
        lines.append(f"| `{p.name}` | {value_of(p, gains, settings, vehicle):g} | {rng} | {p.unit} | {p.doc} |")
    return lines
