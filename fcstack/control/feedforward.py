"""Analytic feedforward from the reference's derivatives (the model's differential flatness).

The paper estimates every nominal derivative with the pseudo-differentiator of eq. 20, whose lag
(2 zeta / wn) costs speed x lag of position error at each stage. Where the reference knows its
derivatives they replace the estimates:

- v_nom = v_ref (eq. 44);
- dv_in/dt = a_ref + D[v_in - v_ref] (eq. 51): only the outer loop's correction is differentiated;
- the body rates of the attitude the position allocation builds (eqs. 58-63), from the thrust vector
  r0 = F + C_Dv v|v| - m g e_z, its derivative and the heading rate: with R = (r1 r2 r3),
  [omega]x = R^T R', so p = -r2 . r3', q = r1 . r3', r = r2 . r1'. The force's derivative is
  m j_ref + D[F - m a_ref], again differentiating only the feedback part.

At zero tracking error the differentiated parts are zero and the nominal force, attitude and rates
are the closed form of the trajectory.
"""

from __future__ import annotations

import math

from fcstack.control.diff import Differentiator
from fcstack.core.types import Vec3


def body_rates_from_thrust(r0: Vec3, r0_dot: Vec3, yaw_rad: float, yaw_rate_rad_s: float) -> Vec3:
    """Body rates (p, q, r) of the attitude of eqs. 59-63 while r0 and the heading move.

    r3 = -r0 / |r0|; r1 = b x r3 / |b x r3| with b = (-sin psi, cos psi, 0); r2 = r3 x r1.
    Returns zeros where that attitude is undefined (no thrust, or thrust along the heading).
    """
    n0 = math.sqrt(r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2])
    if n0 < 1e-9:
        return (0.0, 0.0, 0.0)
    r3 = (-r0[0] / n0, -r0[1] / n0, -r0[2] / n0)
    # r3' = -(I - r3 r3^T) r0' / |r0|
    k = r3[0] * r0_dot[0] + r3[1] * r0_dot[1] + r3[2] * r0_dot[2]
    r3d = ((k * r3[0] - r0_dot[0]) / n0, (k * r3[1] - r0_dot[1]) / n0, (k * r3[2] - r0_dot[2]) / n0)
    s, c = math.sin(yaw_rad), math.cos(yaw_rad)
    bx, by = -s, c
    bdx, bdy = -c * yaw_rate_rad_s, -s * yaw_rate_rad_s
    # cv = b x r3 (b_z = 0), and its derivative b' x r3 + b x r3'
    cv = (by * r3[2], -bx * r3[2], bx * r3[1] - by * r3[0])
    nc = math.sqrt(cv[0] * cv[0] + cv[1] * cv[1] + cv[2] * cv[2])
    if nc < 1e-9:
        return (0.0, 0.0, 0.0)
    cd = (
        bdy * r3[2] + by * r3d[2],
        -bdx * r3[2] - bx * r3d[2],
        bdx * r3[1] + bx * r3d[1] - bdy * r3[0] - by * r3d[0],
    )
    r1 = (cv[0] / nc, cv[1] / nc, cv[2] / nc)
    r2 = (r3[1] * r1[2] - r3[2] * r1[1], r3[2] * r1[0] - r3[0] * r1[2], r3[0] * r1[1] - r3[1] * r1[0])
    p = -(r2[0] * r3d[0] + r2[1] * r3d[1] + r2[2] * r3d[2])
    q = r1[0] * r3d[0] + r1[1] * r3d[1] + r1[2] * r3d[2]
    # r1' = (I - r1 r1^T) cv' / |cv|, and r2 is orthogonal to r1
    r = (r2[0] * cd[0] + r2[1] * cd[1] + r2[2] * cd[2]) / nc
    return (p, q, r)


def heading_rate(v: Vec3, a: Vec3, min_speed_m_s: float) -> float:
    """d/dt atan2(v_y, v_x) (the heading of eq. 60), 0 where the heading is held (slow flight)."""
    s2 = v[0] * v[0] + v[1] * v[1]
    if math.sqrt(s2) <= min_speed_m_s:
        return 0.0
    return (v[0] * a[1] - v[1] * a[0]) / s2


class RateFeedforward:
    """omega_nom of the attitude outer loop from the force command and the reference's jerk.

    ``step`` takes the force the attitude is built from (F), its nominal part m a_ref, the reference's
    m j_ref, the velocity the allocation's drag term uses and its derivative, and the heading with its
    rate; it differentiates F - m a_ref (the feedback part) with eq. 20 and returns (p, q, r).
    """

    def __init__(self, mass_kg: float, gravity_m_s2: float, cdv: float, diff_wn: float, diff_zeta: float,
                 dt_s: float):
        self.m, self.mg, self.cdv = mass_kg, mass_kg * gravity_m_s2, cdv
        self.diff = Differentiator(3, diff_wn, diff_zeta, dt_s)
        self._corr = [0.0, 0.0, 0.0]

    def reset(self) -> None:
        self.diff.reset()

    def step(self, f, a_ref: Vec3, j_ref: Vec3, v: Vec3, v_dot: Vec3, yaw_rad: float, yaw_rate_rad_s: float,
             periods: int = 1) -> Vec3:
        m, c, corr = self.m, self.cdv, self._corr
        for i in range(3):
            corr[i] = f[i] - m * a_ref[i]
        dcorr = self.diff.step(corr, periods)
        r0 = (f[0] + c * v[0] * abs(v[0]), f[1] + c * v[1] * abs(v[1]), f[2] - self.mg + c * v[2] * abs(v[2]))
        r0d = tuple(m * j_ref[i] + dcorr[i] + 2.0 * c * abs(v[i]) * v_dot[i] for i in range(3))
        return body_rates_from_thrust(r0, r0d, yaw_rad, yaw_rate_rad_s)
