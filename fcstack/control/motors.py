"""Attitude control allocation (eq. 43) with motor saturation, and the rotor model of eqs. 10-11.

Gyroscopic sign: with the rotor spin directions that eq. 10's yaw row implies (rotors 2 and 4 raise
+yaw, so they spin about -z_b), physics gives M = M_a + M_G with M_G as in eq. 11, not M_a - M_G as
eq. 12 prints. The plant and this allocation both use the physical sign, so eq. 43 becomes
Omega^2 = L^-1 (M_com - M_G, T_com). The term is about 1e-4 N m on the paper's vehicle.

Saturation: eq. 43 can ask for negative or over-limit Omega^2. The allocation keeps collective thrust
first, then roll/pitch torque, then yaw torque: it scales the yaw part down as far as needed to fit
[0, Omega_max^2], then the roll/pitch part, then clips thrust. The output is never negative, NaN or
above Omega_max.
"""

from __future__ import annotations

import math

from fcstack.core.params import Vehicle
from fcstack.core.types import Vec3

# Column signs of L (eq. 10) for motors 1..4: roll, pitch, yaw rows.
_SX = (-1.0, -1.0, 1.0, 1.0)
_SY = (1.0, -1.0, -1.0, 1.0)
_SZ = (-1.0, 1.0, -1.0, 1.0)
_GYRO = (-1.0, 1.0, -1.0, 1.0)  # (-1)^i for i = 1..4


def allocation_matrix(v: Vehicle) -> list[list[float]]:
    """L of eq. 10: (M_a, T) = L Omega^2."""
    k = v.moment_coeff_n_m_s2
    return [[k * s for s in _SX], [k * s for s in _SY], [v.kd * s for s in _SZ], [v.kt] * 4]


def allocation_inverse(v: Vehicle) -> list[list[float]]:
    """L^-1: the rows of L are orthogonal sign patterns, so L^-1 = L^T scaled row by row."""
    k = v.moment_coeff_n_m_s2
    return [[_SX[i] / (4 * k), _SY[i] / (4 * k), _SZ[i] / (4 * v.kd), 1.0 / (4 * v.kt)] for i in range(4)]


def gyroscopic_moment(jr: float, omega_body: Vec3, rotor_rad_s) -> Vec3:
    """Eq. 11: M_G = sum_i J_r (omega x e_z) (-1)^i Omega_i = J_r s (q, -p, 0)."""
    s = -rotor_rad_s[0] + rotor_rad_s[1] - rotor_rad_s[2] + rotor_rad_s[3]
    return (jr * s * omega_body[1], -jr * s * omega_body[0], 0.0)


def rotor_wrench(v: Vehicle, rotor_rad_s) -> tuple[Vec3, float]:
    """(M_a, T) of eq. 10 from actual rotor speeds."""
    w = [x * x for x in rotor_rad_s]
    k = v.moment_coeff_n_m_s2
    mx = k * (-w[0] - w[1] + w[2] + w[3])
    my = k * (w[0] - w[1] - w[2] + w[3])
    mz = v.kd * (-w[0] + w[1] - w[2] + w[3])
    return (mx, my, mz), v.kt * (w[0] + w[1] + w[2] + w[3])


def _max_scale(base, delta, hi: float) -> float:
    """Largest s in [0, 1] with 0 <= base + s delta <= hi, for base already inside."""
    s = 1.0
    for b, d in zip(base, delta):
        if d > 0.0 and b + d > hi:
            s = min(s, (hi - b) / d)
        elif d < 0.0 and b + d < 0.0:
            s = min(s, -b / d)
    return max(0.0, s)


class MotorAllocation:
    """(M_com, T_com) -> Omega_1..4 in rad/s, with the priorities above; counts saturated calls."""

    def __init__(self, vehicle: Vehicle):
        k = vehicle.moment_coeff_n_m_s2
        self.inv_k4, self.inv_kd4, self.inv_kt4 = 1.0 / (4 * k), 1.0 / (4 * vehicle.kd), 1.0 / (4 * vehicle.kt)
        self.jr = vehicle.rotor_inertia_kg_m2
        self.omega_max = vehicle.omega_max_rad_s
        self.w_max = vehicle.omega_max_rad_s ** 2
        self.saturated = False
        self.saturated_count = 0
        self.omega = [0.0, 0.0, 0.0, 0.0]

    def reset(self) -> None:
        self.saturated = False
        self.saturated_count = 0

    def allocate(self, m_com: Vec3, thrust_n: float, omega_body: Vec3, rotor_rad_s) -> list[float]:
        mg = gyroscopic_moment(self.jr, omega_body, rotor_rad_s)
        mx = (m_com[0] - mg[0]) * self.inv_k4
        my = (m_com[1] - mg[1]) * self.inv_k4
        mz = m_com[2] * self.inv_kd4
        wt = thrust_n * self.inv_kt4 if thrust_n > 0.0 else 0.0
        w_max = self.w_max
        sat = False
        if not (math.isfinite(mx) and math.isfinite(my) and math.isfinite(mz) and math.isfinite(wt)):
            mx = my = mz = 0.0
            wt = 0.0 if not math.isfinite(wt) else wt
            sat = True
        if wt > w_max:
            wt, sat = w_max, True
        # Anything this large saturates anyway; capping it keeps 0 * inf out of the scaling below.
        lim = 4.0 * w_max
        big = max(abs(mx), abs(my))
        if big > lim:
            mx, my, sat = mx * (lim / big), my * (lim / big), True
        if abs(mz) > lim:
            mz, sat = math.copysign(lim, mz), True
        base = (wt, wt, wt, wt)
        rp = [_SX[i] * mx + _SY[i] * my for i in range(4)]
        yaw = [_SZ[i] * mz for i in range(4)]
        full = [base[i] + rp[i] + yaw[i] for i in range(4)]
        if min(full) < 0.0 or max(full) > w_max:
            sat = True
            s_rp = _max_scale(base, rp, w_max)
            with_rp = [base[i] + s_rp * rp[i] for i in range(4)]
            s_yaw = _max_scale(with_rp, yaw, w_max) if s_rp == 1.0 else 0.0
            full = [with_rp[i] + s_yaw * yaw[i] for i in range(4)]
        out = self.omega
        for i in range(4):
            w = full[i]
            out[i] = 0.0 if w <= 0.0 else (self.omega_max if w >= w_max else math.sqrt(w))
        self.saturated = sat
        if sat:
            self.saturated_count += 1
        return out
