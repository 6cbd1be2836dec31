"""Attitude loop: quaternion outer loop (eqs. 18-37) and body-rate inner loop (eqs. 38-42)."""

from __future__ import annotations

from fcstack.control.diff import Differentiator
from fcstack.core.params import LoopGains, Vehicle
from fcstack.core.quat import rates_from_quat_derivative
from fcstack.core.types import Quat, Vec3


def outer_feedback(q_nom, omega_nom, err, integ, a1, a2, body_axes: bool):
    """omega_ctrl of the quaternion outer loop (negated): the gains of eqs. 35-36 applied factored.

    Plain arithmetic on its arguments, so the same expressions serve floats here and arrays of many
    vehicles in ``fcstack.control.batch`` (the same operations in the same order: the same doubles).
    """
    a, b, c, d = q_nom
    p, q, r = omega_nom
    e0, e1, e2, e3 = err
    # u = A322 e (eq. 29); rows 2-4 of 2 Q^T x below are the body-axis part of H^-1 x.
    u0 = 0.5 * (-p * e1 - q * e2 - r * e3)
    u1 = 0.5 * (p * e0 + r * e2 - q * e3)
    u2 = 0.5 * (q * e0 - r * e1 + p * e3)
    u3 = 0.5 * (r * e0 + q * e1 - p * e2)
    i0, i1, i2, i3 = integ
    if body_axes:
        # omega_ctrl = -[H^-1 A322 e] - alpha_2 . [H^-1 e] - alpha_1 . [H^-1 int e]
        cx = 2.0 * (-b * u0 + a * u1 + d * u2 - c * u3) + a2[0] * 2.0 * (-b * e0 + a * e1 + d * e2 - c * e3) \
            + a1[0] * 2.0 * (-b * i0 + a * i1 + d * i2 - c * i3)
        cy = 2.0 * (-c * u0 - d * u1 + a * u2 + b * u3) + a2[1] * 2.0 * (-c * e0 - d * e1 + a * e2 + b * e3) \
            + a1[1] * 2.0 * (-c * i0 - d * i1 + a * i2 + b * i3)
        cz = 2.0 * (-d * u0 + c * u1 - b * u2 + a * u3) + a2[2] * 2.0 * (-d * e0 + c * e1 - b * e2 + a * e3) \
            + a1[2] * 2.0 * (-d * i0 + c * i1 - b * i2 + a * i3)
    else:
        # eqs. 35-36 as printed: y = (A322 - A_cl32) e - A_cl31 int e, omega_ctrl = -rows 2-4 of H^-1 y
        y0 = u0
        y1 = u1 + a2[0] * e1 + a1[0] * i1
        y2 = u2 + a2[1] * e2 + a1[1] * i2
        y3 = u3 + a2[2] * e3 + a1[2] * i3
        cx = 2.0 * (-b * y0 + a * y1 + d * y2 - c * y3)
        cy = 2.0 * (-c * y0 - d * y1 + a * y2 + b * y3)
        cz = 2.0 * (-d * y0 + c * y1 - b * y2 + a * y3)
    return cx, cy, cz


def inner_moments(j, omega_in, omega_in_dot, err, integ, a1, a2):
    """(M_nom, M_com) of the rate loop (eqs. 38-42) for J = [[jxx,0,-jxz],[0,jyy,0],[-jxz,0,jzz]].

    Plain arithmetic, shared with ``fcstack.control.batch`` like ``outer_feedback``.
    """
    jxx, jyy, jzz, jxz = j
    p, q, r = omega_in
    dp, dq, dr = omega_in_dot
    # J omega and J omega_dot with J = [[jxx,0,-jxz],[0,jyy,0],[-jxz,0,jzz]]
    hx, hy, hz = jxx * p - jxz * r, jyy * q, jzz * r - jxz * p
    mx = jxx * dp - jxz * dr + (q * hz - r * hy)
    my = jyy * dq + (r * hx - p * hz)
    mz = jzz * dr - jxz * dp + (p * hy - q * hx)
    ex, ey, ez = err
    # K_p4 e = [h]x e - omega x (J e) + J (alpha_2 . e)
    jex, jey, jez = jxx * ex - jxz * ez, jyy * ey, jzz * ez - jxz * ex
    sx, sy, sz = a2[0] * ex, a2[1] * ey, a2[2] * ez
    ix, iy, iz = a1[0] * integ[0], a1[1] * integ[1], a1[2] * integ[2]
    kx = (hy * ez - hz * ey) - (q * jez - r * jey) + jxx * sx - jxz * sz + jxx * ix - jxz * iz
    ky = (hz * ex - hx * ez) - (r * jex - p * jez) + jyy * sy + jyy * iy
    kz = (hx * ey - hy * ex) - (p * jey - q * jex) + jzz * sz - jxz * sx + jzz * iz - jxz * ix
    return (mx, my, mz), (mx - kx, my - ky, mz - kz)


class AttitudeOuter:
    """beta_nom, beta_com -> omega_com = omega_nom + omega_ctrl.

    omega_nom inverts eq. 18 (eq. 19) on the pseudo-differentiated nominal quaternion. The feedback is
    tau_ctrl = -K_p3 beta_err - K_I3 int beta_err with the time-varying gains of eqs. 35-36, of which rows
    2-4 are omega_ctrl (tau = (0, omega)). The gains are applied factored: K_p3 e = H^-1 (A322 e +
    diag(0, alpha_2) e) and K_I3 i = H^-1 diag(0, alpha_1) i, with H^-1 = 2 Q^T.

    Where the alphas act: eqs. 35-36 put diag(0, alpha) on the raw quaternion components (b, c, d)
    and then drop row 1 of tau (tau_0 = 0 is not a control). That is exact at the identity, but away
    from it the gain about the nominal attitude's own rotation axis shrinks by cos^2(angle / 2): half
    the requested bandwidth at Case A's 90 deg pitch, none at 180 deg. With ``body_axes`` (the default)
    the alphas act after H^-1, on the body-axis error: K_p3 = H^-1 A322 + diag(0, alpha_2) H^-1,
    K_I3 = diag(0, alpha_1) H^-1, identical to eqs. 35-36 at the identity, and the linearized error has
    the requested eigenvalues at every nominal attitude. ``body_axes=False`` applies eqs. 35-36 as
    printed.

    Double cover: the command is put in the hemisphere of the nominal quaternion the gains are built
    from, and the sensed quaternion in the hemisphere of the command, before differencing. Flipping only
    the command against unflipped gains would turn the feedback positive.
    """

    def __init__(self, gains: LoopGains, diff_wn: float, diff_zeta: float, dt_s: float, body_axes: bool = True):
        self.a1, self.a2, self.dt = gains.alpha1, gains.alpha2, dt_s
        self.body_axes = body_axes
        self.diff = Differentiator(4, diff_wn, diff_zeta, dt_s)
        self.reset()

    def reset(self) -> None:
        self.diff.reset()
        self.err = [0.0, 0.0, 0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0, 0.0]
        self.q_com: Quat = (1.0, 0.0, 0.0, 0.0)
        self.omega_nom: Vec3 = (0.0, 0.0, 0.0)
        self.omega_com: Vec3 = (0.0, 0.0, 0.0)

    def step(self, q_sen: Quat, q_com: Quat, q_nom: Quat, integrate: bool, periods: int = 1,
             omega_nom: Vec3 | None = None) -> Vec3:
        """``omega_nom``: the nominal rates when known analytically, in place of eq. 19 on the
        pseudo-differentiated q_nom."""
        a, b, c, d = q_nom
        if a * q_com[0] + b * q_com[1] + c * q_com[2] + d * q_com[3] < 0.0:
            q_com = (-q_com[0], -q_com[1], -q_com[2], -q_com[3])
        if q_sen[0] * q_com[0] + q_sen[1] * q_com[1] + q_sen[2] * q_com[2] + q_sen[3] * q_com[3] < 0.0:
            q_sen = (-q_sen[0], -q_sen[1], -q_sen[2], -q_sen[3])
        self.q_com = q_com
        if omega_nom is None:
            p, q, r = rates_from_quat_derivative(q_nom, self.diff.step(q_nom, periods))
        else:
            p, q, r = omega_nom
        err, integ, dt = self.err, self.integ, self.dt * periods
        for i in range(4):
            err[i] = q_sen[i] - q_com[i]
            if integrate:
                integ[i] += err[i] * dt
        cx, cy, cz = outer_feedback(q_nom, (p, q, r), err, integ, self.a1, self.a2, self.body_axes)
        self.omega_nom = (p, q, r)
        self.omega_com = (p - cx, q - cy, r - cz)
        return self.omega_com


class AttitudeInner:
    """omega_in -> M_com = M_nom + M_ctrl (eqs. 38-42) for a general inertia with J_xz.

    M_nom = J omega_in' + omega_in x J omega_in; M_ctrl = -K_p4 omega_err - K_I4 int omega_err with
    K_p4 = [J omega]x - [omega]x J + J diag(alpha_2) and K_I4 = J diag(alpha_1), at omega_in.
    omega_in is the outer loop's command (improved) or nominal rate (traditional); the error is always
    against the command.
    """

    def __init__(self, vehicle: Vehicle, gains: LoopGains, diff_wn: float, diff_zeta: float, dt_s: float):
        self.j = (vehicle.jxx, vehicle.jyy, vehicle.jzz, vehicle.jxz)
        self.a1, self.a2, self.dt = gains.alpha1, gains.alpha2, dt_s
        self.diff = Differentiator(3, diff_wn, diff_zeta, dt_s)
        self.reset()

    def reset(self) -> None:
        self.diff.reset()
        self.err = [0.0, 0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0]
        self.m_nom: Vec3 = (0.0, 0.0, 0.0)
        self.m_com: Vec3 = (0.0, 0.0, 0.0)

    def step(self, omega_sen: Vec3, omega_com: Vec3, omega_in: Vec3, integrate: bool, periods: int = 1) -> Vec3:
        dp, dq, dr = self.diff.step(omega_in, periods)
        err, integ, dt = self.err, self.integ, self.dt * periods
        for i in range(3):
            err[i] = omega_sen[i] - omega_com[i]
            if integrate:
                integ[i] += err[i] * dt
        self.m_nom, self.m_com = inner_moments(self.j, omega_in, (dp, dq, dr), err, integ, self.a1, self.a2)
        return self.m_com
