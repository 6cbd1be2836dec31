"""Position loop: outer (eqs. 44-50), inner (eqs. 51-57) and position allocation (eqs. 58-65)."""

from __future__ import annotations

import math

from fcstack.control.diff import Differentiator
from fcstack.core.params import LoopGains, Vehicle
from fcstack.core.quat import quat_from_matrix, same_hemisphere
from fcstack.core.types import Quat, Vec3


class PositionOuter:
    """P_nom -> v_com = v_nom + v_ctrl, v_ctrl = -K_p1 P_err - K_I1 int P_err (K = diag alphas, eqs. 48-49)."""

    def __init__(self, gains: LoopGains, diff_wn: float, diff_zeta: float, dt_s: float):
        self.k_p, self.k_i, self.dt = gains.alpha2, gains.alpha1, dt_s
        self.diff = Differentiator(3, diff_wn, diff_zeta, dt_s)
        self.reset()

    def reset(self) -> None:
        self.diff.reset()
        self.err = [0.0, 0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0]
        self.v_nom = [0.0, 0.0, 0.0]
        self.v_com = [0.0, 0.0, 0.0]

    def step(self, p_sen: Vec3, p_nom: Vec3, v_nom_analytic: Vec3 | None, integrate: bool,
             periods: int = 1) -> list[float]:
        d = self.diff.step(p_nom, periods)
        dt = self.dt * periods
        v_nom = self.v_nom
        for i in range(3):
            e = p_sen[i] - p_nom[i]
            self.err[i] = e
            if integrate:
                self.integ[i] += e * dt
            v_nom[i] = d[i] if v_nom_analytic is None else v_nom_analytic[i]
            self.v_com[i] = v_nom[i] - self.k_p[i] * e - self.k_i[i] * self.integ[i]
        return self.v_com


class PositionInner:
    """v_in -> F_com = m dv_in/dt - K_p2 v_err - K_I2 int v_err (eqs. 51-57).

    v_in is the outer loop's command in the improved structure and its nominal value in the traditional
    one; the error is always against the command. With the reference's acceleration ``a_ref`` (and
    velocity ``v_ref``) the derivative is a_ref + d(v_in - v_ref)/dt: only the correction is estimated.
    """

    def __init__(self, vehicle: Vehicle, gains: LoopGains, diff_wn: float, diff_zeta: float, dt_s: float):
        m = vehicle.mass_kg
        self.m, self.dt = m, dt_s
        a1, a2 = gains.alpha1, gains.alpha2
        self.k_p = (m * a2[0], m * a2[1], m * a2[2])
        self.k_i = (m * a1[0], m * a1[1], m * a1[2])
        self.diff = Differentiator(3, diff_wn, diff_zeta, dt_s)
        self.reset()

    def reset(self) -> None:
        self.diff.reset()
        self.err = [0.0, 0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0]
        self.f_nom = [0.0, 0.0, 0.0]
        self.f_com = [0.0, 0.0, 0.0]
        self.dv_in = [0.0, 0.0, 0.0]

    def step(self, v_sen: Vec3, v_com, v_in, integrate: bool, periods: int = 1, a_ref: Vec3 | None = None,
             v_ref: Vec3 | None = None) -> list[float]:
        if a_ref is None:
            dv = self.diff.step(v_in, periods)
        else:
            dc = self.diff.step([v_in[0] - v_ref[0], v_in[1] - v_ref[1], v_in[2] - v_ref[2]], periods)
            dv = [a_ref[0] + dc[0], a_ref[1] + dc[1], a_ref[2] + dc[2]]
        self.dv_in = dv
        dt = self.dt * periods
        for i in range(3):
            e = v_sen[i] - v_com[i]
            self.err[i] = e
            if integrate:
                self.integ[i] += e * dt
            self.f_nom[i] = self.m * dv[i]
            self.f_com[i] = self.f_nom[i] - self.k_p[i] * e - self.k_i[i] * self.integ[i]
        return self.f_com


class PositionAllocation:
    """Force command -> (attitude quaternion, thrust): eqs. 58-65 with a robust DCM-to-quaternion step.

    r3 points against the required thrust vector (body z is down); the heading is atan2 of the nominal
    horizontal velocity (eq. 60 as intended) or a commanded yaw; the quaternion is kept in the hemisphere
    of the previous one so its derivative is continuous.
    """

    def __init__(self, vehicle: Vehicle, heading_min_speed_m_s: float):
        self.mg = vehicle.mass_kg * vehicle.gravity_m_s2
        self.cdv = vehicle.cdv
        self.min_speed = heading_min_speed_m_s
        self.reset()

    def reset(self, yaw_rad: float = 0.0) -> None:
        self.yaw = yaw_rad
        self.q_prev: Quat | None = None

    def step(self, f_com, v_com, v_heading, yaw_cmd: float | None) -> tuple[Quat, float]:
        c = self.cdv
        r0x = f_com[0] + c * v_com[0] * abs(v_com[0])
        r0y = f_com[1] + c * v_com[1] * abs(v_com[1])
        r0z = f_com[2] - self.mg + c * v_com[2] * abs(v_com[2])
        thrust = math.sqrt(r0x * r0x + r0y * r0y + r0z * r0z)
        if thrust < 1e-9:  # free fall commanded: keep the last attitude
            return (self.q_prev or (1.0, 0.0, 0.0, 0.0)), 0.0
        r3 = (-r0x / thrust, -r0y / thrust, -r0z / thrust)
        if yaw_cmd is not None:
            self.yaw = yaw_cmd
        elif math.hypot(v_heading[0], v_heading[1]) > self.min_speed:
            self.yaw = math.atan2(v_heading[1], v_heading[0])
        ca, sa = math.cos(self.yaw), math.sin(self.yaw)
        # b = e_z x a / |.| = (-sin, cos, 0); r1 = b x r3 / |.| (eq. 62); r2 = r3 x r1 (eq. 63)
        bx, by = -sa, ca
        r1 = (by * r3[2], -bx * r3[2], bx * r3[1] - by * r3[0])
        n = math.sqrt(r1[0] * r1[0] + r1[1] * r1[1] + r1[2] * r1[2])
        if n < 1e-9:  # thrust horizontal along the heading: heading undefined, keep the last attitude
            return (self.q_prev or (1.0, 0.0, 0.0, 0.0)), thrust
        r1 = (r1[0] / n, r1[1] / n, r1[2] / n)
        r2 = (
            r3[1] * r1[2] - r3[2] * r1[1],
            r3[2] * r1[0] - r3[0] * r1[2],
            r3[0] * r1[1] - r3[1] * r1[0],
        )
        q = quat_from_matrix(((r1[0], r2[0], r3[0]), (r1[1], r2[1], r3[1]), (r1[2], r2[2], r3[2])))
        if self.q_prev is not None:
            q = same_hemisphere(q, self.q_prev)
        self.q_prev = q
        return q, thrust
