"""The vehicle as a ground station sees it: modes, commands, parameters, missions, failsafes; sans-I/O.

Ground-station messages come in through ``handle`` (the replies for their sender are returned),
messages for every ground station go to ``outbox``. The companion asks ``reference`` for each control
step's reference while armed, arms or disarms the board as ``want_armed`` says, applies
``pending_gains`` between two steps, and tells the autopilot what navigation, the board and (where
known) ground contact say. Every target reaches the controller through the setpoint generator, so a
step in a target is never a step in the reference. Time comes in as arguments: ``now_s`` is the
companion's clock (ground-station timing), ``t_s`` the flight's time (control steps).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from fcstack.control.analysis import Delays, stability_problem
from fcstack.core.params import Gains, Vehicle
from fcstack.core.types import NavSample, Reference, Vec3
from fcstack.vehicle import params as P
from fcstack.vehicle.commands import handle_command
from fcstack.vehicle.geo import GeoOrigin
from fcstack.vehicle.mission import MissionProtocol
from fcstack.vehicle.modes import (
    AIRBORNE_MODES,
    ARMED_MODES,
    CUSTOM_MODE,
    GCS_MODES,
    Event,
    Mode,
    base_mode,
    next_mode,
)
from fcstack.vehicle.setpoint import MotionLimits, PlanError, SetpointGenerator
from fcstack.vehicle.status import VehicleStatus
from fcstack.vehicle.text import statustext

NO_DELAYS = Delays()  # sensor delays for the stability check of a gain change
GeneratorFactory = Callable[[P.AutopilotSettings, float, Reference], object]


def setpoint_generator(settings: P.AutopilotSettings, dt_s: float, start: Reference) -> SetpointGenerator:
    """The jerk-limited generator with the settings' limits (the SP_* parameters)."""
    return SetpointGenerator(MotionLimits(**settings.motion_limits()), dt_s, start)


NAV_FRESH_S = 0.3  # a sample older than this is no navigation for the pre-arm check
GROUND_SPEED_M_S = 0.3  # slower than this, near the ground's height, counts as on the ground
GROUND_HEIGHT_M = 0.5
TAKEOFF_REACHED_M = 0.3
TOUCHDOWN_SPEED_M_S = 0.15
TOUCHDOWN_LAG_M = 0.2  # the descending reference this far below a vehicle that stopped: it stands on something
FENCE_INSIDE = 0.98  # the hold point after a breach, as a fraction of the fence
OFFBOARD_WARN_S = 2.0  # an unusable setpoint stream is reported at most this often
FORCE_DISARM = 21196  # param2 of MAV_CMD_COMPONENT_ARM_DISARM that disarms in the air (PX4, ArduPilot)
_RPM_TO_RAD_S = math.pi / 30.0
_ZERO = (0.0, 0.0, 0.0)


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _tilt_deg(q) -> float:
    _, x, y, _ = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


class Autopilot:
    def __init__(self, vehicle: Vehicle, gains: Gains, settings: P.AutopilotSettings, control_hz: int,
                 origin: GeoOrigin | None, scripted: Callable[[float], Reference] | None = None,
                 scripted_duration_s: float = 0.0, *, generator: GeneratorFactory = setpoint_generator,
                 delays: Delays = NO_DELAYS):
        self.vehicle, self.gains, self.settings = vehicle, gains, settings
        self.control_hz, self.dt = control_hz, 1.0 / control_hz
        self.origin, self.scripted, self.scripted_duration_s = origin, scripted, scripted_duration_s
        self.delays = delays
        self._make_generator = generator
        self.gen = generator(settings, self.dt, Reference())
        self.mode = Mode.DISARMED
        self.outbox: list = []
        self.events: list[tuple[str, str]] = []  # (log event kind, text) for the flight log; the companion empties it
        self.errors: dict[str, int] = {}
        self.mission = MissionProtocol(origin, self.errors)
        self.pending_gains: Gains | None = None
        self.param_changes: dict[str, float] = {}  # the changes in pending_gains, by parameter name
        self.nav: NavSample | None = None
        self.nav_s = -math.inf
        self.nav_ok = True  # the companion clears it while navigation is refused or lost
        self.board_ok = False
        self.contact: bool | None = None  # ground contact, where the board reports it
        self.rotor_rpm = [0.0, 0.0, 0.0, 0.0]
        self.ref: Reference | None = None
        self.t_s = 0.0
        self.home_ned_m: Vec3 | None = None
        self.last_gcs_s: float | None = None
        self._text_id = 0
        self._target: tuple | None = None  # the generator's last target: ("pos", p, yaw) or ("vel", v, yaw)
        self._yaw = 0.0
        self._braking = False
        self._mode_since = 0.0
        self._touch_since: float | None = None
        self._gcs_lost_s: float | None = None
        self._fence_s: float | None = None
        self._setpoint: tuple | None = None
        self._setpoint_s = -math.inf
        self._offboard_warned_s = -math.inf
        self._mi = 0  # the mission item flown (MISSION_CURRENT)
        self._mi_target: Vec3 | None = None
        self._mi_reached_s: float | None = None
        self._takeoff_target: Vec3 | None = None
        self._rtl_target: Vec3 | None = None

    # --- what the companion tells -------------------------------------------------------------------

    @property
    def want_armed(self) -> bool:
        return self.mode in ARMED_MODES

    def observe(self, nav: NavSample, now_s: float) -> None:
        """Each complete navigation sample, armed or not."""
        self.nav, self.nav_s = nav, now_s

    def gcs_heartbeat(self, now_s: float) -> None:
        self.last_gcs_s = now_s
        if self._gcs_lost_s is not None:
            self._gcs_lost_s = None
            self._say(mavlink.MAV_SEVERITY_INFO, "ground station regained", "info")

    def start_scripted(self, now_s: float) -> None:
        """The scripted flight (--trajectory) arms now."""
        self._go(Event.SCRIPT, now_s, "scripted trajectory")

    def scripted_done(self, now_s: float) -> None:
        if self.mode is Mode.SCRIPTED:
            self._go(Event.DONE, now_s, "scripted trajectory complete")

    def board_disarmed(self, now_s: float, why: str) -> None:
        """The board disarmed by itself, or refused to arm."""
        if self.mode is not Mode.DISARMED:
            self._say(mavlink.MAV_SEVERITY_WARNING, why, "disarm")
            self._set_mode(Mode.DISARMED, now_s)

    def tick(self, now_s: float) -> None:
        """Time passing without control steps (disarmed): stalled mission uploads."""
        why = self.mission.expire(now_s)
        if why:
            self._say(mavlink.MAV_SEVERITY_WARNING, why, "rejected")

    # --- the reference, once per control step -------------------------------------------------------

    def reference(self, nav: NavSample, t_s: float, now_s: float, scripted_ref: Reference | None = None) -> Reference:
        """``scripted_ref``: ``scripted(t_s)`` when the caller has it already (worked out ahead)."""
        self.nav, self.nav_s, self.t_s = nav, now_s, t_s
        mode = self.mode
        if mode is Mode.SCRIPTED:
            ref = self.ref = scripted_ref if scripted_ref is not None else self.scripted(t_s)
            return ref
        if mode is not Mode.GROUND:
            self._failsafes(nav, t_s, now_s)
        self._mode_step(nav, t_s, now_s)
        try:
            ref = self.ref = self.gen.step()
        except PlanError as exc:  # a target it cannot reach within its limits: stop where the reference is
            self._refuse_target(f"{exc}: holding where the reference is")
            ref = self.ref = self.gen.step()
        return ref

    def _refuse_target(self, why: str) -> None:
        self.errors["target_refused"] = self.errors.get("target_refused", 0) + 1
        self._say(mavlink.MAV_SEVERITY_WARNING, why, "rejected")
        here = self.gen.reference
        self._target = ("pos", here.pos_ned_m, self._yaw)
        self.gen.go_to(here.pos_ned_m, here.yaw_rad)  # (and the turn, from where it is)

    def _mode_step(self, nav: NavSample, t_s: float, now_s: float) -> None:
        mode = self.mode
        if mode is Mode.HOLD:
            if self._braking and self.gen.at_target:
                self._braking = False
                self._go_to(self.gen_pos(), self._yaw)
        elif mode is Mode.MISSION:
            self._mission_step(nav, t_s, now_s)
        elif mode is Mode.OFFBOARD:
            if now_s - self._setpoint_s > self.settings.offboard_timeout_s:
                self._say(mavlink.MAV_SEVERITY_WARNING, f"offboard setpoints stopped for "
                          f"{self.settings.offboard_timeout_s:g} s: hold", "watchdog")
                self._go(Event.FALLBACK, now_s, "")
        elif mode is Mode.TAKEOFF:
            target = self._takeoff_target
            if abs(nav.pos_ned_m[2] - target[2]) < TAKEOFF_REACHED_M and self.gen.at_target:
                self._say(mavlink.MAV_SEVERITY_INFO, f"takeoff complete at {self.home_ned_m[2] - target[2]:.1f} m: "
                          "hold", "info")
                self._go(Event.DONE, now_s, "", hold_at=target)
        elif mode is Mode.LAND:
            self._touchdown_step(nav, t_s, now_s)
        elif mode is Mode.RTL:
            target = self._rtl_target
            if self.gen.at_target and math.hypot(nav.pos_ned_m[0] - target[0], nav.pos_ned_m[1] - target[1]) \
                    < self.settings.acceptance_radius_m:
                self._go(Event.DONE, now_s, "over home")
        elif mode is Mode.GROUND:
            limit = self.settings.disarm_ground_s
            if limit > 0.0 and t_s - self._mode_since > limit:
                self._say(mavlink.MAV_SEVERITY_INFO, f"no takeoff within {limit:g} s of arming: disarmed", "disarm")
                self._go(Event.DISARM, now_s, "")

    def gen_pos(self) -> Vec3:
        return self.ref.pos_ned_m if self.ref is not None else self.nav.pos_ned_m

    def _touchdown_step(self, nav: NavSample, t_s: float, now_s: float) -> None:
        ref = self.ref
        vz = nav.vel_ned_m_s[2]
        stopped = (abs(vz) < TOUCHDOWN_SPEED_M_S and ref is not None
                   and ref.pos_ned_m[2] - nav.pos_ned_m[2] > TOUCHDOWN_LAG_M)
        if self.contact or stopped:
            if self._touch_since is None:
                self._touch_since = t_s
            if self.contact or t_s - self._touch_since >= self.settings.land_detect_s:
                self._say(mavlink.MAV_SEVERITY_INFO, "landed: touchdown detected"
                          + (" (ground contact)" if self.contact else "") + ", disarming", "disarm")
                self._go(Event.DONE, now_s, "")
        else:
            self._touch_since = None

    def _failsafes(self, nav: NavSample, t_s: float, now_s: float) -> None:
        s, mode = self.settings, self.mode
        if s.gcs_failsafe and self.last_gcs_s is not None:
            if self._gcs_lost_s is None:
                if mode in GCS_MODES and now_s - self.last_gcs_s > s.gcs_timeout_s:
                    self._gcs_lost_s = now_s
                    self._say(mavlink.MAV_SEVERITY_CRITICAL, f"failsafe: no ground-station heartbeat for "
                              f"{now_s - self.last_gcs_s:.1f} s: hold, land in {s.gcs_land_after_s:g} s", "watchdog")
                    if mode is not Mode.HOLD:
                        self._go(Event.FALLBACK, now_s, "")
            elif mode is Mode.HOLD and now_s - self._gcs_lost_s > s.gcs_land_after_s:
                self._say(mavlink.MAV_SEVERITY_CRITICAL, "failsafe: ground station still lost: land", "watchdog")
                self._go(Event.LAND, now_s, "")
        if mode is Mode.LAND:
            return
        p = nav.pos_ned_m
        if self._fence_s is None:
            r, alt_max = s.fence_radius_m, s.fence_alt_max_m
            dist = math.hypot(p[0], p[1])
            out_r = r > 0.0 and dist > r
            out_alt = alt_max > 0.0 and -p[2] > alt_max
            if out_r or out_alt:
                k = FENCE_INSIDE * r / dist if out_r else 1.0
                hold = (p[0] * k, p[1] * k, -FENCE_INSIDE * alt_max if out_alt else p[2])
                self._fence_s = t_s
                what = f"{dist:.1f} m from the origin (fence {r:g} m)" if out_r else \
                    f"{-p[2]:.1f} m above the origin (fence {alt_max:g} m)"
                self._say(mavlink.MAV_SEVERITY_CRITICAL, f"geofence: {what}: hold at the boundary, land in "
                          f"{s.fence_land_after_s:g} s", "watchdog")
                self._go(Event.FALLBACK, now_s, "", hold_at=hold)
        elif t_s - self._fence_s > s.fence_land_after_s and mode is Mode.HOLD:
            self._say(mavlink.MAV_SEVERITY_CRITICAL, "geofence: landing", "watchdog")
            self._fence_s = math.inf  # reported once; cleared at the disarm
            self._go(Event.LAND, now_s, "")

    # --- modes ----------------------------------------------------------------------------------------

    def _go(self, event: Event, now_s: float, why: str, hold_at: Vec3 | None = None) -> bool:
        new = next_mode(self.mode, event)
        if new is None:
            return False
        self._set_mode(new, now_s, hold_at, event)
        return True

    def can(self, event: Event) -> bool:
        return next_mode(self.mode, event) is not None

    def _set_mode(self, new: Mode, now_s: float, hold_at: Vec3 | None = None, event: Event | None = None) -> None:
        old = self.mode
        self.mode = new
        self._mode_since = self.t_s
        if old is Mode.SCRIPTED and new is not Mode.DISARMED and self.ref is not None:
            r = self.ref  # take over from the scripted trajectory where it is, at its speed
            self.gen.reset(Reference(pos_ned_m=r.pos_ned_m, vel_ned_m_s=r.vel_ned_m_s,
                                     yaw_rad=r.yaw_rad if r.yaw_rad is not None else _yaw(self.nav.q_body_to_ned),
                                     acc_ned_m_s2=r.acc_ned_m_s2 or _ZERO, jerk_ned_m_s3=_ZERO, yaw_rate_rad_s=0.0))
            self._yaw = r.yaw_rad if r.yaw_rad is not None else _yaw(self.nav.q_body_to_ned)
        self._braking = False
        if new is Mode.GROUND:
            nav = self.nav
            self.home_ned_m = nav.pos_ned_m
            self._yaw = _yaw(nav.q_body_to_ned)
            self._fence_s = self._gcs_lost_s = None
            start = Reference(pos_ned_m=nav.pos_ned_m, vel_ned_m_s=_ZERO, yaw_rad=self._yaw, acc_ned_m_s2=_ZERO,
                              jerk_ned_m_s3=_ZERO, yaw_rate_rad_s=0.0)
            self.gen.reset(start)
            self.ref = start
            self._go_to(nav.pos_ned_m, self._yaw)
        elif new is Mode.HOLD:
            if hold_at is not None:
                self._go_to(hold_at, self._yaw)
            else:  # stop first, then hold where it stopped: no turning back
                self._braking = True
                self._go_velocity(_ZERO, self._yaw)
        elif new is Mode.LAND:
            self._touch_since = None
            self._go_velocity((0.0, 0.0, self.settings.land_speed_m_s), self._yaw)
        elif new is Mode.RTL:
            home, here = self.home_ned_m, self.gen_pos()
            self._rtl_target = (home[0], home[1], here[2])
            self._go_to(self._rtl_target, self._yaw)
        elif new is Mode.OFFBOARD:
            self._apply_setpoint(force=True)
        elif new is Mode.DISARMED:
            self._fence_s = self._gcs_lost_s = None
            self._target = None
        if new is not old:
            self.events.append(("info", f"mode {old.value} -> {new.value}"))

    def _within_reach(self, pos) -> bool:
        """Within the navigation limit of the origin on every axis: no target beyond what navigation may report."""
        limit = self.vehicle.nav_limits.position_m
        return all(abs(c) <= limit for c in pos)  # (NaN fails too)

    def _go_to(self, pos: Vec3, yaw: float) -> None:
        if not self._within_reach(pos):
            self._refuse_target(f"target ({pos[0]:.6g}, {pos[1]:.6g}, {pos[2]:.6g}) m beyond the navigation "
                                f"limit of {self.vehicle.nav_limits.position_m:g} m: holding where the reference is")
            return
        self._target = ("pos", pos, yaw)
        self.gen.go_to(pos, yaw)

    def _go_velocity(self, vel: Vec3, yaw: float) -> None:
        self._target = ("vel", vel, yaw)
        self.gen.go_velocity(vel, yaw)

    # --- commands (fcstack.vehicle.commands decides; these act) ---------------------------------------

    def on_ground(self) -> bool:
        if self.contact is not None:
            return self.contact
        nav = self.nav
        if nav is None:
            return False
        v = nav.vel_ned_m_s
        ground_z = self.home_ned_m[2] if self.home_ned_m is not None else 0.0
        return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) < GROUND_SPEED_M_S and \
            nav.pos_ned_m[2] > ground_z - GROUND_HEIGHT_M

    def pre_arm_problem(self, now_s: float) -> str | None:
        nav = self.nav
        if nav is None or now_s - self.nav_s > NAV_FRESH_S:
            return "no navigation"
        if not self.nav_ok or not all(math.isfinite(x) for x in (*nav.pos_ned_m, *nav.vel_ned_m_s,
                                                                   *nav.q_body_to_ned)):
            return "navigation unhealthy"
        if not self.board_ok:
            return "no board heartbeat"
        if not self.on_ground():
            return "not on the ground"
        tilt = _tilt_deg(nav.q_body_to_ned)
        if tilt > self.settings.arm_tilt_max_deg:
            return f"not level (tilt {tilt:.1f} deg, limit {self.settings.arm_tilt_max_deg:g} deg)"
        return None

    def arm(self, now_s: float) -> None:
        self._go(Event.ARM, now_s, "")
        self._say(mavlink.MAV_SEVERITY_INFO, "armed", "arm")

    def disarm(self, now_s: float, forced: bool) -> None:
        self._say(mavlink.MAV_SEVERITY_WARNING if forced else mavlink.MAV_SEVERITY_INFO,
                  "disarmed" + (" (forced, in the air)" if forced else ""), "disarm")
        self._go(Event.DISARM, now_s, "")

    def takeoff(self, now_s: float, alt_above_home_m: float) -> None:
        home = self.home_ned_m
        here = self.gen_pos()
        self._takeoff_target = (here[0], here[1], home[2] - alt_above_home_m)
        self._go(Event.TAKEOFF, now_s, "")
        self._go_to(self._takeoff_target, self._yaw)
        self._say(mavlink.MAV_SEVERITY_INFO, f"takeoff to {alt_above_home_m:g} m", "info")

    def change(self, event: Event, now_s: float, text: str) -> None:
        self._go(event, now_s, "")
        if text:
            self._say(mavlink.MAV_SEVERITY_INFO, text, "info")

    def offboard_ready(self, now_s: float) -> bool:
        return self._setpoint is not None and now_s - self._setpoint_s <= self.settings.offboard_timeout_s

    # --- offboard setpoints ---------------------------------------------------------------------------

    def _on_setpoint(self, msg, now_s: float) -> None:
        mask = msg.type_mask
        yaw = self._yaw if mask & mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        pos_ignored = mask & 0x7
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            why = f"offboard setpoint in frame {msg.coordinate_frame} ignored: only MAV_FRAME_LOCAL_NED"
        elif pos_ignored == 0 and all(math.isfinite(v) for v in (msg.x, msg.y, msg.z, yaw)):
            if self._within_reach((msg.x, msg.y, msg.z)):
                self._set_setpoint(("pos", (msg.x, msg.y, msg.z), yaw), now_s)
                return
            why = f"offboard setpoint beyond the navigation limit of {self.vehicle.nav_limits.position_m:g} m ignored"
        elif pos_ignored == 0x7 and not mask & 0x38 and all(math.isfinite(v) for v in (msg.vx, msg.vy, msg.vz, yaw)):
            self._set_setpoint(("vel", (msg.vx, msg.vy, msg.vz), yaw), now_s)
            return
        else:
            why = f"offboard setpoint with type mask {mask:#x} ignored: give a position or a velocity"
        self.errors["offboard_refused"] = self.errors.get("offboard_refused", 0) + 1
        if now_s - self._offboard_warned_s > OFFBOARD_WARN_S:
            self._offboard_warned_s = now_s
            self._say(mavlink.MAV_SEVERITY_WARNING, why, "rejected")

    def _set_setpoint(self, sp: tuple, now_s: float) -> None:
        changed = sp != self._setpoint
        self._setpoint, self._setpoint_s = sp, now_s
        if changed and self.mode is Mode.OFFBOARD:
            self._apply_setpoint()

    def _apply_setpoint(self, force: bool = False) -> None:
        kind, v, yaw = self._setpoint
        self._yaw = yaw
        if kind == "pos":
            self._go_to(v, yaw)
        else:
            self._go_velocity(v, yaw)

    # --- missions -------------------------------------------------------------------------------------

    def start_mission(self, now_s: float, first: int | None = None) -> None:
        if self.mission.take_pending():
            self._mi = 0
        if first is not None:
            self._mi = first
        if not 0 <= self._mi < len(self.mission.plan):
            self._mi = 0
        self._go(Event.MISSION, now_s, "")
        self._say(mavlink.MAV_SEVERITY_INFO, f"mission started at item {self._mi} of {len(self.mission.plan)}", "info")
        self._mission_item(now_s)

    def _mission_item(self, now_s: float) -> None:
        plan = self.mission.plan
        it = plan[self._mi]
        self.outbox.append(self._mission_current())
        self._mi_reached_s = None
        here, home = self.gen_pos(), self.home_ned_m
        yaw = it.params[3]
        if math.isfinite(yaw):
            self._yaw = math.radians(yaw)
        if it.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._go(Event.RTL, now_s, "")
            return
        pos = it.pos_ned_m(self.origin, home)
        if it.command == mavlink.MAV_CMD_NAV_TAKEOFF:
            pos = (here[0], here[1], pos[2])
        elif it.command == mavlink.MAV_CMD_NAV_LAND:
            pos = (pos[0], pos[1], here[2])  # over the landing point first, then down
        self._mi_target = pos
        self._go_to(pos, self._yaw)

    def _mission_current(self):
        state = mavlink.MISSION_STATE_ACTIVE if self.mode is Mode.MISSION else (
            mavlink.MISSION_STATE_NOT_STARTED if self.mission.plan else mavlink.MISSION_STATE_NO_MISSION)
        return mavlink.MAVLink_mission_current_message(self._mi, len(self.mission.plan), state, 0)

    def _mission_step(self, nav: NavSample, t_s: float, now_s: float) -> None:
        it = self.mission.plan[self._mi]
        if self._mi_reached_s is None:
            radius = it.params[1] if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and it.params[1] > 0.0 \
                else self.settings.acceptance_radius_m
            if math.dist(nav.pos_ned_m, self._mi_target) > radius:
                return
            last = self._mi + 1 >= len(self.mission.plan)
            if last and it.command == mavlink.MAV_CMD_NAV_WAYPOINT and not self.gen.at_target:
                return  # the last waypoint is reached at rest
            self._mi_reached_s = t_s
            self.outbox.append(mavlink.MAVLink_mission_item_reached_message(it.seq))
            self.events.append(("info", f"mission item {it.seq} reached"))
            if it.command == mavlink.MAV_CMD_NAV_LAND:
                self._go(Event.LAND, now_s, "")
                return
        hold = it.params[0] if it.command == mavlink.MAV_CMD_NAV_WAYPOINT else 0.0
        if t_s - self._mi_reached_s < hold:
            return
        if self._mi + 1 < len(self.mission.plan):
            self._mi += 1
            self._mission_item(now_s)
        else:
            self._say(mavlink.MAV_SEVERITY_INFO, "mission complete: hold", "info")
            self._go(Event.DONE, now_s, "", hold_at=self._mi_target)

    def set_current(self, seq: int, now_s: float) -> bool:
        if not 0 <= seq < len(self.mission.plan):
            return False
        self._mi = seq
        if self.mode is Mode.MISSION:
            self._mission_item(now_s)
        else:
            self.outbox.append(self._mission_current())
        return True

    # --- parameters -----------------------------------------------------------------------------------

    def _param_value(self, spec: P.ParamSpec, value: float | None = None):
        v = P.value_of(spec, self.gains, self.settings, self.vehicle) if value is None else value
        return mavlink.MAVLink_param_value_message(spec.name.encode(), P.float32(v), mavlink.MAV_PARAM_TYPE_REAL32,
                                                   len(P.PARAMS), P.INDEX[spec.name])

    def _on_param_set(self, msg, sender, now_s: float) -> list:
        name = P.param_id(msg.param_id)
        spec = P.BY_NAME.get(name)
        if spec is None:
            return self._param_refused(None, f"PARAM_SET {name!r}: no such parameter", "param_unknown")
        value = P.float32(float(msg.param_value))  # what the wire carries, whoever sent it
        if msg.param_type != mavlink.MAV_PARAM_TYPE_REAL32:
            return self._param_refused(spec, f"PARAM_SET {name}: type {msg.param_type} refused: parameters are "
                                       "MAV_PARAM_TYPE_REAL32")
        why = P.check_value(spec, value)
        if why:
            return self._param_refused(spec, f"PARAM_SET refused: {why}")
        current = P.value_of(spec, self.gains, self.settings, self.vehicle)
        if P.float32(current) == value:  # the value as read back: nothing changes
            return [self._param_value(spec)]
        gains, settings = P.with_value(spec, value, self.gains, self.settings)
        if spec.group == "gains":
            problem = stability_problem(self.vehicle, gains, self.delays, self.control_hz)
            if problem:
                return self._param_refused(spec, f"PARAM_SET {name} = {value:g} refused: {problem}")
            self.pending_gains = gains
            self.param_changes[name] = value
        self.gains, self.settings = gains, settings
        if spec.group == "setpoint":
            self._new_generator()
        self._say(mavlink.MAV_SEVERITY_INFO, f"{name} set to {value:g}", "info")
        self.outbox.append(self._param_value(spec))  # every ground station learns the new value
        return []

    def _param_refused(self, spec, text: str, counter: str = "param_refused") -> list:
        self.errors[counter] = self.errors.get(counter, 0) + 1
        self._say(mavlink.MAV_SEVERITY_WARNING, text, "rejected")
        return [] if spec is None else [self._param_value(spec)]

    def take_gains(self) -> tuple[Gains, dict] | None:
        """Gains changed since the last call (to apply before the next step) and the changed parameters."""
        g = self.pending_gains
        if g is None:
            return None
        changes, self.pending_gains, self.param_changes = self.param_changes, None, {}
        return g, changes

    def _new_generator(self) -> None:
        start = self.ref or Reference()
        self.gen = self._make_generator(self.settings, self.dt, start)
        if self._target is not None:
            kind, v, yaw = self._target
            (self.gen.go_to if kind == "pos" else self.gen.go_velocity)(v, yaw)

    # --- ground-station messages ----------------------------------------------------------------------

    def handle(self, msg, sender: tuple[int, int], now_s: float) -> list:
        """One decoded ground-station message; the replies for its sender."""
        mid = type(msg).id
        if mid in (mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT):
            return handle_command(self, msg, sender, now_s)
        if mid == mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            self._on_setpoint(msg, now_s)
            return []
        if mid == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            return [self._param_value(spec) for spec in P.PARAMS]
        if mid == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            if 0 <= msg.param_index < len(P.PARAMS):
                return [self._param_value(P.PARAMS[msg.param_index])]
            name = P.param_id(msg.param_id)
            spec = P.BY_NAME.get(name)
            if spec is None:
                return self._param_refused(None, f"PARAM_REQUEST_READ {name!r}: no such parameter", "param_unknown")
            return [self._param_value(spec)]
        if mid == mavlink.MAVLINK_MSG_ID_PARAM_SET:
            return self._on_param_set(msg, sender, now_s)
        if mid == mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT:
            if not self.set_current(int(msg.seq), now_s):
                self.errors["mission_refused"] = self.errors.get("mission_refused", 0) + 1
                self._say(mavlink.MAV_SEVERITY_WARNING, f"MISSION_SET_CURRENT {msg.seq}: no such item "
                          f"(the plan has {len(self.mission.plan)})", "rejected")
            return []
        if mid == mavlink.MAVLINK_MSG_ID_SET_MODE:
            return handle_command(self, msg, sender, now_s)
        if mid in _MISSION_IDS:
            replies, change = self.mission.handle(msg, sender, now_s, self.mode is Mode.MISSION)
            if self.mission.last_error:
                self._say(mavlink.MAV_SEVERITY_WARNING, self.mission.last_error, "rejected")
                self.mission.last_error = ""
            if change == "uploaded":
                self._mi = 0
                self._say(mavlink.MAV_SEVERITY_INFO, f"mission of {len(self.mission.plan)} items received", "info")
            elif change == "pending":
                self._say(mavlink.MAV_SEVERITY_INFO, "mission received: it replaces the one flown when started",
                          "info")
            elif change == "cleared":
                self._mi = 0
                self._say(mavlink.MAV_SEVERITY_INFO, "mission cleared", "info")
            return replies
        return []

    def refuse(self, counter: str, text: str) -> None:
        self.errors[counter] = self.errors.get(counter, 0) + 1
        self._say(mavlink.MAV_SEVERITY_WARNING, text, "rejected")

    def _say(self, severity: int, text: str, kind: str) -> None:
        self._text_id = self._text_id % 65535 + 1
        self.outbox.extend(statustext(severity, text, self._text_id))
        self.events.append((kind, text))

    # --- telemetry ------------------------------------------------------------------------------------

    def status(self) -> VehicleStatus:
        mode = self.mode
        if mode in (Mode.DISARMED, Mode.GROUND):
            landed = mavlink.MAV_LANDED_STATE_ON_GROUND
        elif mode is Mode.TAKEOFF:
            landed = mavlink.MAV_LANDED_STATE_TAKEOFF
        elif mode is Mode.LAND:
            landed = mavlink.MAV_LANDED_STATE_LANDING
        else:
            landed = mavlink.MAV_LANDED_STATE_IN_AIR
        nav_ok = self.nav is not None and self.nav_ok
        return VehicleStatus(
            armed=mode in ARMED_MODES, mode=mode, custom_mode=CUSTOM_MODE[mode], base_mode=base_mode(mode),
            landed_state=landed, nav=self.nav, nav_ok=nav_ok, board_ok=self.board_ok, reference=self.ref,
            origin=self.origin, home_ned_m=self.home_ned_m,
            rotor_rad_s=tuple(r * _RPM_TO_RAD_S for r in self.rotor_rpm), mission_current=self._mi,
            mission_count=len(self.mission.plan), sim_time_s=self.t_s, errors=dict(self.errors),
            param_count=len(P.PARAMS))

    @property
    def airborne(self) -> bool:
        """In a flying mode and not known to stand: ground contact, or a touchdown being confirmed. A vehicle
        at rest in the air looks, to navigation, like one on the ground: only these tell them apart."""
        if self.mode not in AIRBORNE_MODES:
            return False
        return not (self.contact or (self.mode is Mode.LAND and self._touch_since is not None))


_MISSION_IDS = frozenset((
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM,
    mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST, mavlink.MAVLINK_MSG_ID_MISSION_ACK,
))

