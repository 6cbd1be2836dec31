"""Attitude control allocation (eq. 43) with motor saturation, and the rotor model of eqs. 10-11.

Gyroscopic sign: with the rotor spin directions that eq. 10's yaw row implies (rotors 2 and 4 raise
+yaw, so they spin about -z_b), physics gives M = M_a + M_G with M_G as in eq. 11, not M_a - M_G as
eq. 12 prints. The plant and this allocation both use the physical sign, so eq. 43 becomes
Omega^2 = L^-1 (M_com - M_G, T_com). The term is about 1e-4 N m on the paper's vehicle.

Desaturation: eq. 43 can ask for negative or over-limit Omega^2. The allocation then keeps, in this
order (PX4's mixer order), the roll/pitch moment, the yaw moment, the collective thrust, all in Omega^2
space where eq. 10 is linear. Per motor w_i = t + rp_i + s_y yaw_i with rp_i in [-a, a],
a = |Mx'| + |My'| (scaled by s_rp = W / 2a, direction kept, when 2a > W = Omega_max^2); s_y the
largest share of the yaw moment in [0, 1] that still fits beside them; the thrust t the command moved
into the one interval where every motor fits (lowered near Omega_max, raised near 0). Each level
that was cut is counted. The output is never negative, NaN or above Omega_max.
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


CUT_LEVELS = ("roll_pitch", "yaw", "thrust")  # priority order, highest first


class MotorAllocation:
    """(M_com, T_com) -> Omega_1..4 in rad/s with attitude-first desaturation.

    ``saturated``: the last call could not deliver (M_com, T_com) exactly; ``cut``: which priority
    levels it cut (roll_pitch, yaw, thrust); ``saturated_count`` and ``cut_counts`` count calls.
    """

    def __init__(self, vehicle: Vehicle):
        k = vehicle.moment_coeff_n_m_s2
        self.inv_k4, self.inv_kd4, self.inv_kt4 = 1.0 / (4 * k), 1.0 / (4 * vehicle.kd), 1.0 / (4 * vehicle.kt)
        self.jr = vehicle.rotor_inertia_kg_m2
        self.omega_max = vehicle.omega_max_rad_s
        self.w_max = vehicle.omega_max_rad_s ** 2
        self.omega = [0.0, 0.0, 0.0, 0.0]
        self.reset()

    def reset(self) -> None:
        self.saturated = False
        self.saturated_count = 0
        self.cut = [False, False, False]
        self.cut_counts = [0, 0, 0]

    def cut_steps(self) -> dict[str, int]:
        """How many calls cut each priority level, by name (for summaries)."""
        return dict(zip(CUT_LEVELS, self.cut_counts))

    def allocate(self, m_com: Vec3, thrust_n: float, omega_body: Vec3, rotor_rad_s) -> list[float]:
        mg = gyroscopic_moment(self.jr, omega_body, rotor_rad_s)
        mx = (m_com[0] - mg[0]) * self.inv_k4
        my = (m_com[1] - mg[1]) * self.inv_k4
        mz = m_com[2] * self.inv_kd4
        wt = thrust_n * self.inv_kt4 if thrust_n > 0.0 else 0.0
        w_max = self.w_max
        cut = self.cut
        cut[0] = cut[1] = cut[2] = False
        if not (math.isfinite(mx) and math.isfinite(my)):
            mx = my = 0.0
            cut[0] = True
        if not math.isfinite(mz):
            mz, cut[1] = 0.0, True
        if not math.isfinite(wt):
            wt, cut[2] = 0.0, True
        # Anything this large saturates anyway; capping it keeps inf - inf out of the sums below.
        lim = 4.0 * w_max
        if wt > lim:
            wt = lim
        big = max(abs(mx), abs(my))
        if big > lim:
            mx, my = mx * (lim / big), my * (lim / big)
        if abs(mz) > lim:
            mz = math.copysign(lim, mz)
        # Written out motor by motor: three comprehensions cost more than the arithmetic in them.
        sx, sy, sz = _SX, _SY, _SZ
        rp = [sx[0] * mx + sy[0] * my, sx[1] * mx + sy[1] * my, sx[2] * mx + sy[2] * my, sx[3] * mx + sy[3] * my]
        yaw = [sz[0] * mz, sz[1] * mz, sz[2] * mz, sz[3] * mz]
        full = [wt + rp[0] + yaw[0], wt + rp[1] + yaw[1], wt + rp[2] + yaw[2], wt + rp[3] + yaw[3]]
        if min(full) < 0.0 or max(full) > w_max:
            full = self._desaturate(rp, yaw, mz, wt)
        out = self.omega
        for i in range(4):
            w = full[i]
            out[i] = 0.0 if w <= 0.0 else (self.omega_max if w >= w_max else math.sqrt(w))
        sat = cut[0] or cut[1] or cut[2]
        self.saturated = sat
        if sat:
            self.saturated_count += 1
            for j in range(3):
                if cut[j]:
                    self.cut_counts[j] += 1
        return out

    def _desaturate(self, rp: list[float], yaw: list[float], mz: float, wt: float) -> list[float]:
        """The per-motor Omega^2 that keeps roll/pitch, then yaw, then thrust (module docstring)."""
        w_max, cut = self.w_max, self.cut
        # 1. roll/pitch: rp spans [-a, a]; it fits beside some thrust iff 2a <= W, else scale it down.
        a = max(rp) if max(rp) > -min(rp) else -min(rp)
        if 2.0 * a > w_max:
            s = w_max / (2.0 * a)
            rp = [s * x for x in rp]
            cut[0] = True
        # 2. yaw: the motors spinning one way (+yaw_i) rise by s |mz|, the others fall by as much; only
        # a rising motor against a falling one can exceed the span W.
        if mz != 0.0:
            hi_up = max(rp[i] for i in range(4) if yaw[i] > 0.0)
            lo_down = min(rp[i] for i in range(4) if yaw[i] < 0.0)
            s = (w_max - (hi_up - lo_down)) / (2.0 * abs(mz))
            if s < 1.0:
                s = 0.0 if s < 0.0 else s
                yaw = [s * x for x in yaw]
                cut[1] = True
        u = [rp[i] + yaw[i] for i in range(4)]
        # 3. thrust: into [-min u, W - max u], never empty after steps 1 and 2.
        t_lo, t_hi = -min(u), w_max - max(u)
        t = wt
        if t < t_lo:
            t, cut[2] = t_lo, True
        elif t > t_hi:
            t, cut[2] = t_hi, True
        return [t + u[i] for i in range(4)]
