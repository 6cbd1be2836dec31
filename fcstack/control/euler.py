"""The traditional Euler-angle attitude outer loop of Case A, the baseline the quaternion loop beats.

The same TLC recipe on the Euler kinematics Theta' = E(Theta) omega: omega_nom = E^-1(Theta_nom)
Theta_nom', and omega_ctrl = -E^-1 ((A_1 + diag alpha_2) Theta_err + diag alpha_1 int Theta_err) with
A_1 = d(E(Theta) omega_nom)/d Theta. E and A_1 carry 1/cos(theta) and 1/cos^2(theta), and the sensed
Euler angles are ill-defined at theta = +-90 deg, so the loop fails there: that is the singularity.
"""

from __future__ import annotations

import math

from fcstack.control.diff import Differentiator
from fcstack.core.params import LoopGains
from fcstack.core.quat import euler_from_quat
from fcstack.core.types import Quat, Vec3


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class EulerAttitudeOuter:
    def __init__(self, gains: LoopGains, diff_wn: float, diff_zeta: float, dt_s: float):
        self.a1, self.a2, self.dt = gains.alpha1, gains.alpha2, dt_s
        self.diff = Differentiator(3, diff_wn, diff_zeta, dt_s)
        self.reset()

    def reset(self) -> None:
        self.diff.reset()
        self.err = [0.0, 0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0]
        self.omega_nom: Vec3 = (0.0, 0.0, 0.0)
        self.omega_com: Vec3 = (0.0, 0.0, 0.0)

    def step(self, q_sen: Quat, euler_com: Vec3, integrate: bool, periods: int = 1) -> Vec3:
        phi, th, _ = euler_com
        dphi, dth, dpsi = self.diff.step(euler_com, periods)
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(th), math.cos(th)
        # omega_nom = E^-1 Theta_nom'
        p = dphi - st * dpsi
        q = cf * dth + sf * ct * dpsi
        r = -sf * dth + cf * ct * dpsi
        sen = euler_from_quat(q_sen)
        for i in range(3):
            self.err[i] = _wrap(sen[i] - euler_com[i])
            if integrate:
                self.integ[i] += self.err[i] * self.dt * periods
        e, ig, a1, a2 = self.err, self.integ, self.a1, self.a2
        tt, sec = st / ct, 1.0 / ct
        u = sf * q + cf * r
        w = cf * q - sf * r
        # A_1 rows (d/dphi, d/dtheta; nothing depends on psi)
        y0 = tt * w * e[0] + sec * sec * u * e[1] + a2[0] * e[0] + a1[0] * ig[0]
        y1 = -u * e[0] + a2[1] * e[1] + a1[1] * ig[1]
        y2 = sec * w * e[0] + u * st * sec * sec * e[1] + a2[2] * e[2] + a1[2] * ig[2]
        self.omega_nom = (p, q, r)
        self.omega_com = (p - (y0 - st * y2), q - (cf * y1 + sf * ct * y2), r - (-sf * y1 + cf * ct * y2))
        return self.omega_com
