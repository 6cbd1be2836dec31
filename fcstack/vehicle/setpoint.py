"""Online jerk-limited references: a target (a point to reach at rest, or a velocity) in, one ``Reference``
per control period out, with continuous position, velocity and acceleration and bounded jerk, so a step
in a setpoint never reaches the controller as a step.

The profiles are ruckig's (time-optimal, jerk-limited, recomputed from the current state whenever the
target changes, so a retarget mid-motion is as smooth as a start). Position is three degrees of freedom
(north, east, down), phase-synchronized so a move from rest runs on the straight line; yaw is a fourth,
separate one, unwrapped inside and wrapped to (-pi, pi] outside, always turning the short way.

Horizontal limits bound the norm in the north-east plane: ruckig's limits are per axis, so the speed
limit is split along the direction of the move (a box whose diagonal is the limit), and the acceleration
and jerk limits likewise, each axis keeping a floor of its share so a retarget can brake a sideways
velocity briskly. A retarget that leaves an axis to brake from outside its share plans with the other axis
cut to what the norm leaves it, then plans again with the whole shares once the braking is over.
"""

from __future__ import annotations

import math

from ruckig import (
    ControlInterface,
    InputParameter,
    OutputParameter,
    Result,
    Ruckig,
    RuckigError,
    Synchronization,
)

from fcstack.core.params import MotionLimits
from fcstack.core.types import Reference, Vec3

__all__ = ["MotionLimits", "PlanError", "SetpointGenerator", "wrap_pi"]

_TWO_PI = 2.0 * math.pi
_VEL_FLOOR = 0.2  # an axis's least share of the speed limit: one it must come back along is not crawled
_ACC_FLOOR = 0.5  # an axis's least share of the acceleration and jerk limits
# Shares of the jerk limit tried for an axis that must brake (the other gets the rest of the norm).
_BRAKE_JERK = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
_ROOM_FLOOR = 1e-6  # ruckig needs limits > 0: the least side left to the other axis while one brakes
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


def _peak(v: float, a: float, jerk: float) -> float:
    """The largest |velocity| an axis reaches from (v, a) before its acceleration, turned round at
    ``jerk``, stops pushing it further."""
    rise = a * a / (2.0 * jerk) if a * v > 0.0 else 0.0
    return abs(v) + rise


def _on_limit(limit: float, x: float) -> float:
    """``limit``, or ``|x|`` where it exceeds the limit only by rounding (a relative 1e-9)."""
    ax = abs(x)
    return ax if limit < ax <= limit * (1.0 + 1e-9) else limit


def _leave_room(box: list[float], now: Vec3, limit: float) -> bool:
    """If ``now`` lies outside ``box`` on one horizontal axis (it can on one at most, its norm being
    within ``limit``), cut the other axis's side to what the norm leaves it, in place; True if cut."""
    for i, j in ((0, 1), (1, 0)):
        if abs(now[i]) > box[i]:
            room = math.sqrt(max(limit * limit - now[i] * now[i], 0.0))
            box[j] = min(box[j], max(room, _ROOM_FLOOR * limit))
            return True
    return False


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


class PlanError(RuntimeError):
    """ruckig could not go on with the profile (a target too far for its limits, say): the generator's state
    is still the last step's, from which a new target can be planned."""


def _update(otg: Ruckig, inp: InputParameter, out: OutputParameter, what: str) -> Result:
    try:
        res = otg.update(inp, out)
    except (RuckigError, ValueError) as exc:  # (a result the binding has no name for is a ValueError)
        raise PlanError(f"setpoint generator: ruckig failed{what}: {exc}".rstrip(": ")) from None
    if res is not Result.Working and res is not Result.Finished:
        raise PlanError(f"setpoint generator: ruckig failed{what} ({res})")
    return res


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
        self._replan = False  # a profile planned with cut shares, to plan again once the braking is over
        self._nominal = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._target = [0.0, 0.0, 0.0]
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
        self._plan_to(target)
        self._turn(yaw_rad)

    def _plan_to(self, target: list[float]) -> None:
        inp, lim = self._start(), self.limits
        dx, dy = target[0] - self._p[0], target[1] - self._p[1]
        vx, vy = _shares(dx, dy, _VEL_FLOOR)
        ax, ay = _shares(dx, dy, _ACC_FLOOR)
        v, a, j = lim.vel_xy_m_s, lim.acc_xy_m_s2, lim.jerk_m_s3
        vbox, abox, jbox = [v * vx, v * vy], [a * ax, a * ay], [j * ax, j * ay]
        v0, a0 = self._v, self._a
        for i in (0, 1):  # cruising on a limit, rounded a hair past it, is on it (ruckig cannot plan the hair)
            vbox[i], abox[i] = _on_limit(vbox[i], v0[i]), _on_limit(abox[i], a0[i])
        self._nominal = (vbox[0], vbox[1], abox[0], abox[1], jbox[0], jbox[1])
        # Under way, one axis's velocity can lie outside its new share, or get there before its acceleration
        # can be turned round: ruckig brakes it on that axis, and the other axis, free to use its whole
        # share meanwhile, would take the norm past the limit. So the braking axis gets most of the jerk,
        # the other only the speed the norm leaves it (likewise for the acceleration), until the braking is
        # over; then the profile is planned again with the whole shares (``step``).
        self._replan = False
        for i, k in ((0, 1), (1, 0)):
            if _peak(v0[i], a0[i], jbox[i]) > vbox[i]:
                # The split of the jerk that leaves the other axis the most speed beyond its own peak.
                def margin(f: float, i=i, k=k) -> float:
                    room = math.sqrt(max(v * v - _peak(v0[i], a0[i], f * j) ** 2, 0.0))
                    return room - _peak(v0[k], a0[k], math.sqrt(1.0 - f * f) * j)
                f = max((jbox[i] / j, *_BRAKE_JERK), key=margin)
                jbox[i], jbox[k] = f * j, math.sqrt(1.0 - f * f) * j
                room = math.sqrt(max(v * v - _peak(v0[i], a0[i], jbox[i]) ** 2, 0.0))
                vbox[k] = min(vbox[k], max(room, _ROOM_FLOOR * v))
                self._replan = True
                break
        self._replan |= _leave_room(abox, self._a, a)
        self._target = target
        inp.control_interface = ControlInterface.Position
        inp.target_position = target
        inp.target_velocity = [0.0, 0.0, 0.0]
        inp.target_acceleration = [0.0, 0.0, 0.0]
        inp.max_velocity = [vbox[0], vbox[1], lim.vel_z_down_m_s]
        inp.min_velocity = [-vbox[0], -vbox[1], -lim.vel_z_up_m_s]
        self._set_acc_jerk(abox, jbox)
        self._moving = True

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
        a = lim.acc_xy_m_s2
        abox = [a * ax, a * ay]
        _leave_room(abox, self._a, a)
        self._replan = False
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = [vx, vy, vz]
        inp.target_acceleration = [0.0, 0.0, 0.0]
        self._set_acc_jerk(abox, (lim.jerk_m_s3 * ax, lim.jerk_m_s3 * ay))
        self._moving = True
        self._turn(yaw_rad)

    def _start(self) -> InputParameter:
        """ruckig's input, starting from the current state (a new profile from where the last one is)."""
        inp = self._inp
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            list(self._p), list(self._v), list(self._a))
        return inp

    def _set_acc_jerk(self, abox, jbox) -> None:
        inp, lim = self._inp, self.limits
        inp.max_acceleration = [abox[0], abox[1], lim.acc_z_m_s2]
        inp.min_acceleration = [-abox[0], -abox[1], -lim.acc_z_m_s2]
        inp.max_jerk = [jbox[0], jbox[1], lim.jerk_m_s3]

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
            res = _update(self._otg, self._inp, out, "")
            out.pass_to_input(self._inp)
            p, v, a, j = out.new_position, out.new_velocity, out.new_acceleration, out.new_jerk
            self._p, self._v, self._a = (p[0], p[1], p[2]), (v[0], v[1], v[2]), (a[0], a[1], a[2])
            if res is Result.Finished:  # the profile is over: at rest, or at the target velocity
                self._moving = False
                self._jerk = _ZERO
            else:
                self._jerk = (j[0], j[1], j[2])
                if self._replan and self._inside_nominal():
                    self._plan_to(self._target)  # braking over: the whole shares again, from here
            changed = True
        elif self._v != _ZERO:  # cruising at a reached velocity target
            p, v, dt = self._p, self._v, self.dt_s
            self._p = (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)
            changed = True
        if self._turning:
            yi, yo = self._yaw_inp, self._yaw_out
            res = _update(self._yaw_otg, yi, yo, " on yaw")
            yo.pass_to_input(yi)
            self._yaw = wrap_pi(yo.new_position[0])
            self._yaw_rate = 0.0 if res is Result.Finished else yo.new_velocity[0]
            self._turning = res is not Result.Finished
            changed = True
        if changed:  # at rest the same (frozen) reference is handed out again
            self._ref = Reference(pos_ned_m=self._p, vel_ned_m_s=self._v, yaw_rad=self._yaw, acc_ned_m_s2=self._a,
                                  jerk_ned_m_s3=self._jerk, yaw_rate_rad_s=self._yaw_rate)
        return self._ref

    def _inside_nominal(self) -> bool:
        """The state fits the whole shares: no axis needs braking any more."""
        vx, vy, ax, ay, jx, jy = self._nominal
        v, a = self._v, self._a
        return (_peak(v[0], a[0], jx) <= vx and _peak(v[1], a[1], jy) <= vy
                and abs(a[0]) <= ax and abs(a[1]) <= ay)

    @property
    def reference(self) -> Reference:
        """The latest reference (the start state before the first ``step``)."""
        return self._ref

    @property
    def at_target(self) -> bool:
        """The position target reached at rest (or the velocity target reached), and the yaw target."""
        return not self._moving and not self._turning
