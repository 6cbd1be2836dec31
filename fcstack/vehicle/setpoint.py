"""Online jerk-limited references: a target (a point to reach at rest, or a velocity) in, one ``Reference``
per control period out, with continuous position, velocity and acceleration and bounded jerk, so a step
in a setpoint never reaches the controller as a step.

The profiles are ruckig's (time-optimal, jerk-limited, recomputed from the current state whenever the
target changes, so a retarget mid-motion is as smooth as a start). Position is three degrees of freedom
(north, east, down), phase-synchronized so a move from rest runs on the straight line; yaw is a fourth,
separate one, unwrapped inside and wrapped to (-pi, pi] outside, always turning the short way.

Horizontal limits bound the norm in the north-east plane: ruckig's limits are per axis, so the speed
limit is split along the direction of the move (a box whose diagonal is the limit), and the acceleration
and jerk limits likewise, with each axis keeping at least half of its share so a retarget can brake a
sideways velocity briskly.
"""

from __future__ import annotations

import math

from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, Synchronization

from fcstack.core.params import MotionLimits
from fcstack.core.types import Reference, Vec3

__all__ = ["MotionLimits", "SetpointGenerator", "wrap_pi"]

_TWO_PI = 2.0 * math.pi
_VEL_FLOOR = 0.2  # an axis's least share of the speed limit: one it must come back along is not crawled
_ACC_FLOOR = 0.5  # an axis's least share of the acceleration and jerk limits
_ZERO = (0.0, 0.0, 0.0)


def wrap_pi(a: float) -> float:
    """``a`` in (-pi, pi]."""
    w = math.fmod(a + math.pi, _TWO_PI)
    if w <= 0.0:
        w += _TWO_PI
    return w - math.pi


def _vec(v, what: str) -> Vec3:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{what} must be finite")
    return (x, y, z)


def _check_yaw(yaw_rad: float | None) -> None:
    if yaw_rad is not None and not math.isfinite(yaw_rad):
        raise ValueError("target yaw must be finite")


def _shares(dx: float, dy: float, floor: float) -> tuple[float, float]:
    """Per-axis shares of a horizontal limit for a move along (dx, dy): each at least ``floor``, scaled
    so the box they make has a diagonal of 1 (the norm never passes the limit)."""
    n = math.hypot(dx, dy)
    if n == 0.0:
        fx = fy = 1.0
    else:
        fx, fy = max(abs(dx) / n, floor), max(abs(dy) / n, floor)
    s = 1.0 / math.hypot(fx, fy)
    return fx * s, fy * s


class SetpointGenerator:
    """One instance per flight: ``go_to`` / ``go_velocity`` set the target, ``step`` advances one period.

    Starts (and ``reset`` restarts) from a given state, braking it smoothly to rest where it is.
    """

    def __init__(self, limits: MotionLimits, dt_s: float, start: Reference):
        if not dt_s > 0.0:
            raise ValueError("dt_s must be > 0")
        self.limits, self.dt_s = limits, dt_s
        self._otg = Ruckig(3, dt_s)
        self._inp = InputParameter(3)
        self._out = OutputParameter(3)
        self._inp.synchronization = Synchronization.Phase  # a straight line whenever it can be one
        self._yaw_otg = Ruckig(1, dt_s)
        self._yaw_inp = InputParameter(1)
        self._yaw_out = OutputParameter(1)
        yi = self._yaw_inp
        yi.max_velocity, yi.min_velocity = [limits.yaw_rate_rad_s], [-limits.yaw_rate_rad_s]
        yi.max_acceleration, yi.min_acceleration = [limits.yaw_acc], [-limits.yaw_acc]
        yi.max_jerk = [limits.yaw_jerk]
        yi.target_velocity, yi.target_acceleration = [0.0], [0.0]
        self._moving = self._turning = False
        self._jerk: Vec3 = _ZERO
        self._yaw = self._yaw_rate = 0.0
        self.reset(start)

    # --- targets ------------------------------------------------------------------------------------

    def reset(self, ref: Reference) -> None:
        """Start from ``ref``'s position, velocity and acceleration (None: 0) and yaw (None: keep the
        current one) and brake to rest; the next ``step`` continues from there."""
        self._p, self._v = _vec(ref.pos_ned_m, "position"), _vec(ref.vel_ned_m_s, "velocity")
        self._a = _vec(ref.acc_ned_m_s2 or _ZERO, "acceleration")
        self._jerk = _vec(ref.jerk_ned_m_s3 or _ZERO, "jerk")
        yi = self._yaw_inp
        if ref.yaw_rad is not None:
            self._yaw, self._yaw_rate = wrap_pi(ref.yaw_rad), ref.yaw_rate_rad_s or 0.0
        yi.current_position, yi.current_velocity, yi.current_acceleration = [self._yaw], [self._yaw_rate], [0.0]
        self._ref = Reference(pos_ned_m=self._p, vel_ned_m_s=self._v, yaw_rad=self._yaw, acc_ned_m_s2=self._a,
                              jerk_ned_m_s3=self._jerk, yaw_rate_rad_s=self._yaw_rate)
        self.go_velocity((0.0, 0.0, 0.0), self._yaw)

    def go_to(self, pos_ned_m: Vec3, yaw_rad: float | None = None) -> None:
        """Reach ``pos_ned_m`` and stop there; turn to ``yaw_rad`` (None: keep the yaw target)."""
        target = list(_vec(pos_ned_m, "target position"))
        _check_yaw(yaw_rad)
        inp, lim = self._start(), self.limits
        dx, dy = target[0] - self._p[0], target[1] - self._p[1]
        vx, vy = _shares(dx, dy, _VEL_FLOOR)
        ax, ay = _shares(dx, dy, _ACC_FLOOR)
        inp.control_interface = ControlInterface.Position
        inp.target_position = target
        inp.target_velocity = [0.0, 0.0, 0.0]
        inp.target_acceleration = [0.0, 0.0, 0.0]
        inp.max_velocity = [lim.vel_xy_m_s * vx, lim.vel_xy_m_s * vy, lim.vel_z_down_m_s]
        inp.min_velocity = [-lim.vel_xy_m_s * vx, -lim.vel_xy_m_s * vy, -lim.vel_z_up_m_s]
        self._set_acc_jerk(ax, ay)
        self._moving = True
        self._turn(yaw_rad)

    def go_velocity(self, vel_ned_m_s: Vec3, yaw_rad: float | None = None) -> None:
        """Reach the velocity ``vel_ned_m_s`` (cut to the limits: horizontal norm, up and down) and keep
        it; turn to ``yaw_rad`` (None: keep the yaw target)."""
        vx, vy, vz = _vec(vel_ned_m_s, "target velocity")
        _check_yaw(yaw_rad)
        inp, lim = self._start(), self.limits
        h = math.hypot(vx, vy)
        if h > lim.vel_xy_m_s:
            vx, vy = vx * lim.vel_xy_m_s / h, vy * lim.vel_xy_m_s / h
        vz = min(max(vz, -lim.vel_z_up_m_s), lim.vel_z_down_m_s)
        ax, ay = _shares(vx - self._v[0], vy - self._v[1], _ACC_FLOOR)
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = [vx, vy, vz]
        inp.target_acceleration = [0.0, 0.0, 0.0]
        self._set_acc_jerk(ax, ay)
        self._moving = True
        self._turn(yaw_rad)

    def _start(self) -> InputParameter:
        """ruckig's input, starting from the current state (a new profile from where the last one is)."""
        inp = self._inp
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            list(self._p), list(self._v), list(self._a))
        return inp

    def _set_acc_jerk(self, ax: float, ay: float) -> None:
        inp, lim = self._inp, self.limits
        a, j = lim.acc_xy_m_s2, lim.jerk_m_s3
        inp.max_acceleration = [a * ax, a * ay, lim.acc_z_m_s2]
        inp.min_acceleration = [-a * ax, -a * ay, -lim.acc_z_m_s2]
        inp.max_jerk = [j * ax, j * ay, j]

    def _turn(self, yaw_rad: float | None) -> None:
        if yaw_rad is None:
            return
        yi = self._yaw_inp
        cur = wrap_pi(yi.current_position[0])  # keep the unwrapped angle small: shift by whole turns
        yi.current_position = [cur]
        yi.target_position = [cur + wrap_pi(yaw_rad - cur)]  # the short way
        self._turning = True

    # --- time ---------------------------------------------------------------------------------------

    def step(self) -> Reference:
        """The reference one period later."""
        changed = False
        if self._moving:
            out = self._out
            res = self._otg.update(self._inp, out)
            if res is not Result.Working and res is not Result.Finished:
                raise RuntimeError(f"setpoint generator: ruckig failed ({res})")
            out.pass_to_input(self._inp)
            p, v, a, j = out.new_position, out.new_velocity, out.new_acceleration, out.new_jerk
            self._p, self._v, self._a = (p[0], p[1], p[2]), (v[0], v[1], v[2]), (a[0], a[1], a[2])
            if res is Result.Finished:  # the profile is over: at rest, or at the target velocity
                self._moving = False
                self._jerk = _ZERO
            else:
                self._jerk = (j[0], j[1], j[2])
            changed = True
        elif self._v != _ZERO:  # cruising at a reached velocity target
            p, v, dt = self._p, self._v, self.dt_s
            self._p = (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)
            changed = True
        if self._turning:
            yi, yo = self._yaw_inp, self._yaw_out
            res = self._yaw_otg.update(yi, yo)
            if res is not Result.Working and res is not Result.Finished:
                raise RuntimeError(f"setpoint generator: ruckig failed on yaw ({res})")
            yo.pass_to_input(yi)
            self._yaw = wrap_pi(yo.new_position[0])
            self._yaw_rate = 0.0 if res is Result.Finished else yo.new_velocity[0]
            self._turning = res is not Result.Finished
            changed = True
        if changed:  # at rest the same (frozen) reference is handed out again
            self._ref = Reference(pos_ned_m=self._p, vel_ned_m_s=self._v, yaw_rad=self._yaw, acc_ned_m_s2=self._a,
                                  jerk_ned_m_s3=self._jerk, yaw_rate_rad_s=self._yaw_rate)
        return self._ref

    @property
    def reference(self) -> Reference:
        """The latest reference (the start state before the first ``step``)."""
        return self._ref

    @property
    def at_target(self) -> bool:
        """The position target reached at rest (or the velocity target reached), and the yaw target."""
        return not self._moving and not self._turning
