"""One ground-station link as the vehicle's autopilot presents it: messages in, replies and telemetry out.

Sans-I/O: decoded pymavlink messages and ``now_s`` in, pymavlink messages out (the runtime encodes them
with the link's codec). ``GroundLink`` answers what belongs to the link itself, as PX4's MAVLink module
does: HEARTBEAT (a ground station's presence goes to the vehicle's ``gcs_heartbeat``), TIMESYNC,
MAV_CMD_SET_MESSAGE_INTERVAL / GET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE and the older
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES. Everything else goes to the vehicle's ``handle``; without a
vehicle that commands (a watch-only view), every command is answered MAV_RESULT_UNSUPPORTED.

Telemetry is built from the vehicle's status snapshot (``VehicleStatus``: ``fcstack.vehicle.status``) at
the rates of ``DEFAULT_RATES_HZ`` (PX4 SITL's to a ground station, where it has the message), each
changeable per link with MAV_CMD_SET_MESSAGE_INTERVAL.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink

from fcstack.vehicle.commands import command_ack, param_int

M = mavlink
OUR_SYSID, OUR_COMPID = 1, 1  # MAV_COMP_ID_AUTOPILOT1: what MAVSDK's first_autopilot() and QGroundControl look for
MAV_TYPE = M.MAV_TYPE_QUADROTOR
MAV_AUTOPILOT = M.MAV_AUTOPILOT_GENERIC  # honest: not PX4, though its custom modes use PX4's layout

DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,  # PX4 says 1 Hz; MAVSDK's position_velocity_ned wants more
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.5,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.5,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 1.0,  # the measured rotor speeds, rad/s (as SERVO_OUTPUT_RAW)
}
# What fcstack.vehicle.autopilot.Autopilot implements, for AUTOPILOT_VERSION: float parameters
# (PARAM_VALUE as MAV_PARAM_TYPE_REAL32), MISSION_ITEM_INT, COMMAND_INT, SET_POSITION_TARGET_LOCAL_NED.
AUTOPILOT_CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                          | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                          | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
MAX_MSG_ID = 0xFFFFFF  # MAVLink 2's 24-bit message ids
MAX_RATE_HZ = 50.0  # a link asking for more gets this: telemetry must stay small beside a 250 Hz loop
# Messages a ground station may ask for once (MAV_CMD_REQUEST_MESSAGE) beside the streamed ones.
ON_REQUEST = (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)

# Sensor bits of SYS_STATUS: the navigation unit is the vehicle's gyros, accelerometers, heading and
# position (AHRS and "GPS"); the board is the motor outputs; PREARM_CHECK is healthy when arming could pass.
NAV_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
               | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS)
BOARD_SENSORS = M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK

_SEVERITY = {"error": M.MAV_SEVERITY_ERROR, "warning": M.MAV_SEVERITY_WARNING, "arm": M.MAV_SEVERITY_NOTICE,
             "disarm": M.MAV_SEVERITY_NOTICE}


class Vehicle(Protocol):
    """What ``GroundLink`` needs of the autopilot (``fcstack.vehicle.autopilot.Autopilot``)."""

    outbox: list

    def handle(self, msg, sender: tuple[int, int], now_s: float) -> list: ...

    def gcs_heartbeat(self, now_s: float) -> None: ...

    def status(self) -> Any: ...


def severity_of(kind: str) -> int:
    """MAV_SEVERITY for an event kind of the flight log (error, warning, arm, disarm, info...)."""
    return _SEVERITY.get(kind, M.MAV_SEVERITY_INFO)


def euler_from_quat(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians, ZYX, of a scalar-first body-to-NED quaternion (as ATTITUDE reports)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def version_number(version: str) -> int:
    """``flight_sw_version`` of AUTOPILOT_VERSION: major, minor, patch, type (0: development) a byte each."""
    nums = []
    for part in version.split(".")[:3]:
        digits = part[:len(part) - len(part.lstrip("0123456789"))]  # the leading digits: "3rc1" is 3
        nums.append(min(255, int(digits)) if digits else 0)
    nums += [0] * (3 - len(nums))
    return nums[0] << 24 | nums[1] << 16 | nums[2] << 8


class GroundLink:
    """One link's ground-station protocol state: message intervals, the telemetry schedule, TIMESYNC.

    ``vehicle``: the autopilot (None: watch only, commands answered UNSUPPORTED). ``status``: the
    status snapshot (``VehicleStatus``) telemetry is built from, called once per batch of due messages.
    ``capabilities``: MAV_PROTOCOL_CAPABILITY bits the vehicle implements (AUTOPILOT_VERSION).
    """

    def __init__(self, vehicle: Vehicle | None, status: Callable[[], Any], now_s: float, *, capabilities: int,
                 version: str = "0.0.0", uid: int = 0) -> None:
        self.vehicle = vehicle
        self._status = status
        self.capabilities = capabilities | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        self.sw_version = version_number(version)
        self.uid = uid
        self.interval_s: dict[int, float | None] = {mid: 1.0 / hz for mid, hz in DEFAULT_RATES_HZ.items()}
        self._next_s: dict[int, float] = {mid: now_s for mid in DEFAULT_RATES_HZ}
        self._home_sent = None
        self._mode_sent: tuple[int, int] | None = None
        self.counters = {"received": 0, "to_vehicle": 0, "not_for_us": 0, "gcs_heartbeats": 0,
                         "commands_unsupported": 0, "telemetry_sent": 0}
        self._builders = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self._gps_global_origin,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self._position_target,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self._motor_speeds,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
        }

    # ------------------------------------------------------------------ input

    def receive(self, msg, now_s: float) -> list:
        """The replies to one message from a ground station (for that link)."""
        self.counters["received"] += 1
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if sender == (OUR_SYSID, OUR_COMPID):
            self.counters["not_for_us"] += 1  # our own frames looped back (a relay echoing)
            return []
        mid = type(msg).id  # not msg.id: STATUSTEXT, RAW_IMU... have a field named id
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.type == M.MAV_TYPE_GCS:
                self.counters["gcs_heartbeats"] += 1
                if self.vehicle is not None:
                    self.vehicle.gcs_heartbeat(now_s)
            return []
        if mid == M.MAVLINK_MSG_ID_TIMESYNC:
            return self._timesync(msg, now_s)
        if mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            if msg.target_system not in (0, OUR_SYSID) or msg.target_component not in (0, OUR_COMPID):
                self.counters["not_for_us"] += 1
                return []
            mine = self._link_command(msg, sender, now_s)
            if mine is not None:
                return mine
        if self.vehicle is None:
            if mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
                self.counters["commands_unsupported"] += 1
                return [command_ack(msg.command, M.MAV_RESULT_UNSUPPORTED, sender)]
            return []
        self.counters["to_vehicle"] += 1
        return self.vehicle.handle(msg, sender, now_s)

    def _timesync(self, msg, now_s: float) -> list:
        if msg.tc1 != 0:
            return []  # an answer to someone's request, not a request
        reply = M.MAVLink_timesync_message(int(now_s * 1e9), msg.ts1)
        if hasattr(reply, "target_system"):  # the extension fields of newer dialects
            reply.target_system, reply.target_component = msg.get_srcSystem(), msg.get_srcComponent()
        return [reply]

    def _link_command(self, msg, sender, now_s: float) -> list | None:
        cmd = msg.command
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid = param_int(msg.param1, 0, MAX_MSG_ID)
            result = M.MAV_RESULT_DENIED if mid is None else self.set_interval(mid, msg.param2, now_s)
            return [command_ack(cmd, result, sender)]
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = param_int(msg.param1, 0, MAX_MSG_ID)
            if mid not in self._builders:
                return [command_ack(cmd, M.MAV_RESULT_DENIED, sender)]
            iv = self.interval_s.get(mid)
            us = -1 if iv is None else int(round(iv * 1e6))
            return [command_ack(cmd, M.MAV_RESULT_ACCEPTED, sender), M.MAVLink_message_interval_message(mid, us)]
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            build = self._builders.get(param_int(msg.param1, 0, MAX_MSG_ID))
            out = build(self._status()) if build is not None else None
            if out is None:
                return [command_ack(cmd, M.MAV_RESULT_DENIED if build is None else M.MAV_RESULT_TEMPORARILY_REJECTED,
                                  sender)]
            return [command_ack(cmd, M.MAV_RESULT_ACCEPTED, sender), out]
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return [command_ack(cmd, M.MAV_RESULT_ACCEPTED, sender), self._autopilot_version(self._status())]
        return None

    def set_interval(self, msg_id: int, interval_us: float, now_s: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default, > 0 microseconds; the MAV_RESULT."""
        if msg_id not in self._builders or msg_id == M.MAVLINK_MSG_ID_HEARTBEAT or not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED  # HEARTBEAT stays at 1 Hz: it is the link's liveness
        if interval_us == -1:
            self.interval_s[msg_id] = None
            return M.MAV_RESULT_ACCEPTED
        if interval_us == 0:
            hz = DEFAULT_RATES_HZ.get(msg_id)
            self.interval_s[msg_id] = None if hz is None else 1.0 / hz
        elif interval_us > 0:
            self.interval_s[msg_id] = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        else:
            return M.MAV_RESULT_DENIED
        self._next_s[msg_id] = now_s
        return M.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ output

    @property
    def next_due_s(self) -> float:
        """When the next telemetry message is due."""
        iv = self.interval_s
        return min((t for mid, t in self._next_s.items() if iv.get(mid) is not None), default=math.inf)

    def due(self, now_s: float) -> list:
        """The telemetry messages due at ``now_s``, built from one status snapshot."""
        status = None
        out = []
        iv = self.interval_s
        for mid, t in self._next_s.items():
            period = iv.get(mid)
            if period is None or t > now_s:
                continue
            # Fixed cadence; after a stall (a busy loop), restart from now rather than catch up in a burst.
            nxt = t + period
            self._next_s[mid] = nxt if nxt > now_s else now_s + period
            if status is None:
                status = self._status()
            msg = self._builders[mid](status)
            if msg is not None:
                out.append(msg)
        if status is not None and (status.custom_mode, status.base_mode) != self._mode_sent:
            # A mode change (or an arm) is told at once, not up to a second later: clients act on the
            # heartbeat's mode (MAVSDK's offboard keeps streaming only while it reads OFFBOARD there). A
            # heartbeat built in this batch already set _mode_sent to this status's.
            out.append(self._heartbeat(status))
        if status is not None and status.home_ned_m != self._home_sent:
            # A new home (set at the arm) is told at once, as PX4 does: clients wait for it (MAVSDK's
            # health, a takeoff to an altitude above home).
            self._home_sent = status.home_ned_m
            home = self._home_position(status)
            if home is not None and all(type(m).id != M.MAVLINK_MSG_ID_HOME_POSITION for m in out):
                out.append(home)
        self.counters["telemetry_sent"] += len(out)
        return out

    # --- builders: one message from a status snapshot (None: nothing to say yet) --------------------

    def _heartbeat(self, s) -> Any:
        self._mode_sent = (s.custom_mode, s.base_mode)
        state = M.MAV_STATE_ACTIVE if s.armed else M.MAV_STATE_STANDBY
        if s.armed and not s.nav_ok:
            state = M.MAV_STATE_CRITICAL
        return M.MAVLink_heartbeat_message(MAV_TYPE, MAV_AUTOPILOT, s.base_mode, s.custom_mode, state, 3)

    def _sys_status(self, s) -> Any:
        present = NAV_SENSORS | BOARD_SENSORS | PREARM
        health = (NAV_SENSORS if s.nav_ok else 0) | (BOARD_SENSORS if s.board_ok else 0)
        if s.nav_ok and s.board_ok and (s.armed or s.landed_state == M.MAV_LANDED_STATE_ON_GROUND):
            health |= PREARM
        errors = sum(s.errors.values()) if s.errors else 0
        return M.MAVLink_sys_status_message(present, present, health, 0, 0xFFFF, -1, -1, 0, min(errors, 0xFFFF),
                                            0, 0, 0, 0)

    def _attitude(self, s) -> Any:
        n = s.nav
        if n is None:
            return None
        roll, pitch, yaw = euler_from_quat(n.q_body_to_ned)
        return M.MAVLink_attitude_message(n.time_boot_ms, roll, pitch, yaw, *n.omega_body_rad_s)

    def _attitude_quaternion(self, s) -> Any:
        n = s.nav
        if n is None:
            return None
        return M.MAVLink_attitude_quaternion_message(n.time_boot_ms, *n.q_body_to_ned, *n.omega_body_rad_s,
                                                     [0.0, 0.0, 0.0, 0.0])

    def _local_position(self, s) -> Any:
        n = s.nav
        if n is None:
            return None
        return M.MAVLink_local_position_ned_message(n.time_boot_ms, *n.pos_ned_m, *n.vel_ned_m_s)

    def _global_position(self, s) -> Any:
        n, o = s.nav, s.origin
        if n is None or o is None:
            return None
        lat, lon, alt = o.global_from_ned(n.pos_ned_m)
        home_d = s.home_ned_m[2] if s.home_ned_m is not None else 0.0
        yaw = euler_from_quat(n.q_body_to_ned)[2]
        hdg = int(round(math.degrees(yaw) * 100.0)) % 36000
        v = n.vel_ned_m_s
        return M.MAVLink_global_position_int_message(
            n.time_boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
            int(round((home_d - n.pos_ned_m[2]) * 1000.0)), *(_cm_s(x) for x in v), hdg)

    def _gps_global_origin(self, s) -> Any:
        o = s.origin
        if o is None:
            return None
        return M.MAVLink_gps_global_origin_message(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                                   int(round(o.alt_m * 1000.0)), 0)

    def _home_position(self, s) -> Any:
        o, home = s.origin, s.home_ned_m
        if o is None or home is None:
            return None
        lat, lon, alt = o.global_from_ned(home)
        return M.MAVLink_home_position_message(int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
                                               *home, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0)

    def _position_target(self, s) -> Any:
        r = s.reference
        if r is None or r.euler_rad is not None:
            return None
        mask = 0
        acc = r.acc_ned_m_s2
        if acc is None:
            acc = (0.0, 0.0, 0.0)
            mask |= (M.POSITION_TARGET_TYPEMASK_AX_IGNORE | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
                     | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
        yaw = r.yaw_rad
        if yaw is None:
            yaw, mask = 0.0, mask | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        rate = r.yaw_rate_rad_s
        if rate is None:
            rate, mask = 0.0, mask | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        t_ms = s.nav.time_boot_ms if s.nav is not None else 0
        return M.MAVLink_position_target_local_ned_message(t_ms, M.MAV_FRAME_LOCAL_NED, mask, *r.pos_ned_m,
                                                           *r.vel_ned_m_s, *acc, yaw, rate)

    def _extended_sys_state(self, s) -> Any:
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, s.landed_state)

    def _motor_speeds(self, s) -> Any:
        w = s.rotor_rad_s
        if w is None:
            return None
        t_us = s.nav.time_boot_ms * 1000 if s.nav is not None else 0
        speeds = [x if math.isfinite(x) else 0.0 for x in w]
        return M.MAVLink_actuator_output_status_message(t_us, (1 << len(speeds)) - 1, speeds + [0.0] * (32 - len(speeds)))

    def _autopilot_version(self, s) -> Any:
        return M.MAVLink_autopilot_version_message(
            self.capabilities, self.sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.uid, [0] * 18)


def _cm_s(v_m_s: float) -> int:
    return max(-32768, min(32767, int(round(v_m_s * 100.0))))
