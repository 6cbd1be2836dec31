"""Ground contact for the plant: a flat, rigid ground at NED z = ``z_ned_m``, a rigid landing gear with
Coulomb friction, touchdown and lift-off as events. ``step_array`` replaces ``Plant.step_array`` for a
scenario with a ground; without one the plant runs exactly as before.

The model, chosen so that contact never creates energy and the vehicle never sinks:

- The gear is rigid and its footprint at the body origin's height: a vehicle on the ground has z equal to
  the ground's, level, its body rates zero while its weight is on the gear (the gear holds the attitude
  against the rotors' moments; it stands up level at the touchdown, which changes no energy at that
  height).
- A touchdown is found inside the physics step (the step is cut where z reaches the ground, to 1e-9 m,
  from above, so the small remainder is a drop, never a lift), and it is perfectly inelastic: the
  downward velocity and the body rates go, and friction takes up to mu times the normal impulse off the
  horizontal velocity.
- On the ground the normal force cancels whatever pushes the vehicle down (weight minus thrust), so z
  stays the ground's to the bit; when the rotors lift more than the weight the normal force is zero and
  the vehicle leaves (a lift-off). Friction is mu N: a vehicle at rest stays at rest while the horizontal
  push is at most mu N; a sliding one decelerates along its velocity and stops, never reverses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.plant import Plant

ROOT_TOL_M = 1e-9  # a touchdown is located to this height above the ground
ROOT_ITERATIONS = 60


@dataclass(frozen=True, slots=True)
class ContactEvent:
    kind: str  # "touchdown" | "liftoff"
    dt_s: float  # into the physics step where it happened
    speed_down_m_s: float  # touchdown: the vertical speed it arrived with (0 for a lift-off)
    speed_horizontal_m_s: float


def _level(x: list[float]) -> None:
    """Roll and pitch to 0, yaw kept: the vehicle stands on its gear."""
    a, b, c, d = x[6], x[7], x[8], x[9]
    psi = math.atan2(2.0 * (a * d + b * c), 1.0 - 2.0 * (c * c + d * d))
    x[6], x[7], x[8], x[9] = math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi)


class GroundContact:
    """The plant on a flat ground. ``events``: the contact events of the last ``step_array`` (a touchdown
    and the lift-off right after it can share a step)."""

    def __init__(self, plant: Plant, z_ned_m: float, friction_coeff: float):
        self.plant, self.z, self.mu = plant, z_ned_m, friction_coeff
        self.events: list[ContactEvent] = []
        self._slide: tuple[float, float] | None = None  # the unit sliding direction during a ground step

    def on_ground(self, x) -> bool:
        """Touching and not moving up."""
        return x[2] >= self.z and x[5] >= 0.0

    def step_array(self, x, cmd, dt: float, f_ext=(0.0, 0.0, 0.0), m_ext=(0.0, 0.0, 0.0)) -> list[float]:
        if self.events:
            self.events = []
        if self.on_ground(x):
            return self._ground_step(list(x), cmd, dt, f_ext, m_ext, dt)
        y = self.plant.step_array(x, cmd, dt, f_ext, m_ext)
        if y[2] <= self.z:
            return y
        return self._touchdown(x, y, cmd, dt, f_ext, m_ext)

    # --- on the ground --------------------------------------------------------------------------------

    def _ground_derivative(self, x, cmd, f_ext, m_ext):
        d = self.plant.derivative(x, cmd, f_ext, m_ext)
        slide = self._slide
        down = d[5]  # what the vehicle's own forces would do vertically
        if down <= 0.0:  # thrust lifts at least the weight: no normal force, free flight
            return d
        d[5] = 0.0
        for i in range(6, 13):  # the gear holds the attitude
            d[i] = 0.0
        fr = self.mu * down  # friction deceleration: mu N / m
        ax, ay = d[3], d[4]
        if slide is not None:
            d[3], d[4] = ax - fr * slide[0], ay - fr * slide[1]
        else:
            ah = math.hypot(ax, ay)
            if ah <= fr:
                d[3] = d[4] = 0.0
            else:  # the push beats static friction: it starts to slide along the push
                d[3], d[4] = ax - fr * ax / ah, ay - fr * ay / ah
        return d

    def _ground_step(self, x, cmd, dt, f_ext, m_ext, end_s: float) -> list[float]:
        """RK4 with the contact forces; the sliding direction is the one at the start of the step. A
        lift-off is an event at ``end_s`` into the physics step."""
        if x[5] > 0.0:  # arriving downward (a state put on the ground moving down): the impact first
            self._impact(x)
        elif self.plant.derivative(x, cmd, f_ext, m_ext)[5] > 0.0:
            x[10] = x[11] = x[12] = 0.0  # weight on the gear: no rotation (takes energy, never gives)
        vh = math.hypot(x[3], x[4])
        slide = (x[3] / vh, x[4] / vh) if vh > 0.0 else None
        self._slide = slide
        y = self.plant.integrate(self._ground_derivative, x, cmd, dt, f_ext, m_ext)
        if slide is not None and y[3] * slide[0] + y[4] * slide[1] <= 0.0:
            y[3] = y[4] = 0.0  # friction stopped it inside the step: it stops, it does not come back
        if not self.on_ground(y):  # moving up: the next step is in the air
            self.events.append(ContactEvent("liftoff", end_s, 0.0, math.hypot(y[3], y[4])))
        return y

    def _impact(self, s: list[float]) -> tuple[float, float]:
        """A perfectly inelastic touchdown of state ``s`` (in place): (vertical, horizontal) speed before."""
        vn = s[5] if s[5] > 0.0 else 0.0
        s[5] = 0.0
        vh = math.hypot(s[3], s[4])
        if vh > 0.0:
            keep = max(vh - self.mu * vn, 0.0) / vh  # friction impulse: at most mu times the normal one
            s[3] *= keep
            s[4] *= keep
        s[10] = s[11] = s[12] = 0.0
        _level(s)
        return vn, vh

    # --- touchdown ------------------------------------------------------------------------------------

    def _touchdown(self, x0, y, cmd, dt, f_ext, m_ext) -> list[float]:
        """The step from ``x0`` (above) ended below the ground in ``y``: cut it where z reaches the ground
        (regula falsi on the step length, Illinois-modified), resolve the impact, finish on the ground."""
        step = self.plant.step_array
        g = self.z
        lo, s_lo, hi = 0.0, list(x0), dt
        f_lo, f_hi = x0[2] - g, y[2] - g  # <= 0 (at or above the ground), > 0; halved by Illinois
        side = 0
        for _ in range(ROOT_ITERATIONS):
            if g - s_lo[2] <= ROOT_TOL_M:
                break
            h = lo + (hi - lo) * (-f_lo) / (f_hi - f_lo)
            if not lo < h < hi:
                h = 0.5 * (lo + hi)
            s = step(x0, cmd, h, f_ext, m_ext)
            fh = s[2] - g
            if fh > 0.0:
                hi, f_hi = h, fh
                if side == -1:
                    f_lo *= 0.5
                side = -1
            else:
                lo, f_lo, s_lo = h, fh, s
                if side == 1:
                    f_hi *= 0.5
                side = 1
        s = s_lo
        s[2] = g  # at most ROOT_TOL_M down: potential energy only drops
        vn, vh = self._impact(s)
        self.events.append(ContactEvent("touchdown", lo, vn, vh))
        if dt - lo > 0.0:
            s = self._ground_step(s, cmd, dt - lo, f_ext, m_ext, dt)
        return s
