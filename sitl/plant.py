"""The quadrotor plant of eqs. 4-13 with second-order motors: ``step(state, command, dt) -> state``.

``step`` takes and returns a ``PlantState``. Inside the integrator (``derivative``, ``step_array``) the
state is the flat 21-float list of the shared test vectors: 0-2 position NED (m), 3-5 velocity NED
(m/s), 6-9 quaternion body to NED (a, b, c, d), 10-12 body rates p, q, r (rad/s), 13-16 rotor speeds
Omega_1..4 (rad/s), 17-20 their rates (rad/s^2). Pure: no I/O, no clock, never imports the controller.

Gyroscopic sign: M = M_a + M_G + M_ext with M_G of eq. 11, the physical sign for the spin directions
implied by eq. 10's yaw row (eq. 12 prints M_a - M_G). See fcstack.control.motors.
"""

from __future__ import annotations

import math

from fcstack.core.params import Vehicle
from fcstack.core.types import PlantState

STATE_SIZE = 21


def rates(x, c0, c1, c2, c3, fx_ext, fy_ext, fz_ext, mx_ext, my_ext, mz_ext, constants) -> tuple[float, ...]:
    """dx/dt of the flat state for the motor command (c0..c3) and the external force and moment.

    Plain arithmetic on floats and indexable sequences, so ``sitl.batch_kernel`` compiles this very
    function for its per-vehicle loop: one source for both, the same doubles. ``constants``: ``Plant.constants``.
    """
    m, g, cdv, k, kt, kd, jr, om, wn2, tzw, jxx, jyy, jzz, jxz, ixx, iyy, izz, ixz = constants
    vx, vy, vz = x[3], x[4], x[5]
    a, b, c, d = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    o1 = min(max(x[13], 0.0), om)
    o2 = min(max(x[14], 0.0), om)
    o3 = min(max(x[15], 0.0), om)
    o4 = min(max(x[16], 0.0), om)
    w1, w2, w3, w4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
    thrust = kt * (w1 + w2 + w3 + w4)
    s = -o1 + o2 - o3 + o4
    mx = k * (-w1 - w2 + w3 + w4) + jr * s * q + mx_ext
    my = k * (w1 - w2 - w3 + w4) - jr * s * p + my_ext
    mz = kd * (-w1 + w2 - w3 + w4) + mz_ext
    # F = R (0, 0, -T) + m g e_z - C v|v| + F_ext: only R's third column is needed
    fx = -thrust * 2.0 * (b * d + a * c) - cdv * vx * abs(vx) + fx_ext
    fy = -thrust * 2.0 * (c * d - a * b) - cdv * vy * abs(vy) + fy_ext
    fz = -thrust * (a * a - b * b - c * c + d * d) + m * g - cdv * vz * abs(vz) + fz_ext
    hx, hy, hz = jxx * p - jxz * r, jyy * q, jzz * r - jxz * p
    tx = mx - (q * hz - r * hy)
    ty = my - (r * hx - p * hz)
    tz = mz - (p * hy - q * hx)
    return (
        vx, vy, vz,
        fx / m, fy / m, fz / m,
        0.5 * (-b * p - c * q - d * r),
        0.5 * (a * p - d * q + c * r),
        0.5 * (d * p + a * q - b * r),
        0.5 * (-c * p + b * q + a * r),
        ixx * tx + ixz * tz, iyy * ty, ixz * tx + izz * tz,
        x[17], x[18], x[19], x[20],
        wn2 * (c0 - x[13]) - tzw * x[17],
        wn2 * (c1 - x[14]) - tzw * x[18],
        wn2 * (c2 - x[15]) - tzw * x[19],
        wn2 * (c3 - x[16]) - tzw * x[20],
    )


def finish_step(y, omega_max: float) -> None:
    """After an RK4 step, in place: the quaternion renormalized, each rotor held in [0, omega_max] with its
    rate stopped where it pushes past the limit. Shared with ``sitl.batch_kernel`` like ``rates``."""
    n = math.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
    y[6] /= n
    y[7] /= n
    y[8] /= n
    y[9] /= n
    for i in range(13, 17):
        if y[i] < 0.0:
            y[i] = 0.0
            if y[i + 4] < 0.0:
                y[i + 4] = 0.0
        elif y[i] > omega_max:
            y[i] = omega_max
            if y[i + 4] > 0.0:
                y[i + 4] = 0.0


class Plant:
    def __init__(self, vehicle: Vehicle):
        v = vehicle
        self.v = v
        self.m, self.g, self.cdv = v.mass_kg, v.gravity_m_s2, v.cdv
        self.k = v.moment_coeff_n_m_s2
        self.kt, self.kd, self.jr = v.kt, v.kd, v.rotor_inertia_kg_m2
        self.omega_max = v.omega_max_rad_s
        self.wn2 = v.motor_wn_rad_s ** 2
        self.two_zw = 2.0 * v.motor_zeta * v.motor_wn_rad_s
        jxx, jyy, jzz, jxz = v.jxx, v.jyy, v.jzz, v.jxz
        self.j = (jxx, jyy, jzz, jxz)
        det = jxx * jzz - jxz * jxz  # inverse of [[jxx,0,-jxz],[0,jyy,0],[-jxz,0,jzz]]
        self.jinv = (jzz / det, 1.0 / jyy, jxx / det, jxz / det)
        self.constants = (self.m, self.g, self.cdv, self.k, self.kt, self.kd, self.jr, self.omega_max, self.wn2,
                          self.two_zw, *self.j, *self.jinv)

    def derivative(self, x, cmd, f_ext=(0.0, 0.0, 0.0), m_ext=(0.0, 0.0, 0.0)) -> list[float]:
        return list(rates(x, cmd[0], cmd[1], cmd[2], cmd[3], f_ext[0], f_ext[1], f_ext[2], m_ext[0], m_ext[1], m_ext[2],
                          self.constants))

    def step(self, state: PlantState, cmd, dt: float, f_ext=(0.0, 0.0, 0.0), m_ext=(0.0, 0.0, 0.0)) -> PlantState:
        """One RK4 step with the command and disturbances held; quaternion renormalized, rotors limited."""
        return PlantState.from_array(self.step_array(state.to_array(), cmd, dt, f_ext, m_ext))

    def step_array(self, x, cmd, dt: float, f_ext=(0.0, 0.0, 0.0), m_ext=(0.0, 0.0, 0.0)) -> list[float]:
        """``step`` on the flat layout, for the integrator's own loop."""
        return self.integrate(self.derivative, x, cmd, dt, f_ext, m_ext)

    def integrate(self, f, x, cmd, dt: float, f_ext, m_ext) -> list[float]:
        """One RK4 step of ``f(x, cmd, f_ext, m_ext)``: the plant's ``derivative`` or one with contact forces."""
        k1 = f(x, cmd, f_ext, m_ext)
        h = 0.5 * dt
        k2 = f([x[i] + h * k1[i] for i in range(21)], cmd, f_ext, m_ext)
        k3 = f([x[i] + h * k2[i] for i in range(21)], cmd, f_ext, m_ext)
        k4 = f([x[i] + dt * k3[i] for i in range(21)], cmd, f_ext, m_ext)
        s = dt / 6.0
        y = [x[i] + s * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(21)]
        finish_step(y, self.omega_max)
        return y
