"""The TLC cascade of ``tlc.TlcController`` for B vehicles at once (position mode, quaternion law), in numpy,
with or without the reference's analytic derivatives (``feedforward``).

Vectors are component-major: a 3-vector of every vehicle has shape (3, B); the reference, common to all,
is a plain tuple. Each sub-loop mirrors its scalar class operation for operation and in the same order,
so lane i gives the scalar controller's command bit for bit (IEEE arithmetic is the same elementwise in
numpy as in CPython; the only transcendental functions, of the heading, are evaluated on the shared
reference with ``math``). Samples arrive every control period (no gaps), as in the in-process simulation.

The controller vehicle may differ per lane (arrays of shape (B,)); gains are shared.
"""

from __future__ import annotations

import math

import numpy as np

from fcstack.control.attitude import inner_moments, outer_feedback
from fcstack.control.diff import _foh_coefficients
from fcstack.control.feedforward import heading_rate
from fcstack.core.params import Gains, Vehicle

_SX = (-1.0, -1.0, 1.0, 1.0)
_SY = (1.0, -1.0, -1.0, 1.0)
_SZ = (-1.0, 1.0, -1.0, 1.0)


def _c(v) -> np.ndarray:
    """A per-channel constant as a column, to broadcast against (n, B)."""
    return np.asarray(v, dtype=float).reshape(-1, 1)


class BatchDiff:
    """``diff.Differentiator`` on arrays: n channels, each of any (broadcastable) shape."""

    def __init__(self, wn_rad_s: float, zeta: float, dt_s: float):
        self.c = _foh_coefficients(wn_rad_s, zeta, dt_s)
        self.started = False

    def step(self, u):
        if not self.started:
            self.x1, self.x2, self.u = u, np.zeros_like(u), u
            self.started = True
            return self.x2
        p00, p01, p10, p11, g00, g01, g10, g11 = self.c
        a, b, u0, u1 = self.x1, self.x2, self.u, u
        self.x1 = p00 * a + p01 * b + g00 * u0 + g10 * u1
        self.x2 = p10 * a + p11 * b + g01 * u0 + g11 * u1
        self.u = u1
        return self.x2


class BatchAllocation:
    """``position.PositionAllocation`` per lane; the heading comes from the shared reference velocity."""

    def __init__(self, mg, cdv, min_speed: float, b: int):
        self.mg, self.cdv, self.min_speed = mg, cdv, min_speed
        self.yaw = np.zeros(b)
        self.q_prev = np.zeros((4, b))
        self.q_prev[0] = 1.0
        self.has_prev = np.zeros(b, bool)

    def step(self, f_com, v_com, v_heading, yaw_cmd):
        c = self.cdv
        r0x = f_com[0] + c * v_com[0] * abs(v_com[0])
        r0y = f_com[1] + c * v_com[1] * abs(v_com[1])
        r0z = f_com[2] - self.mg + c * v_com[2] * abs(v_com[2])
        thrust = np.sqrt(r0x * r0x + r0y * r0y + r0z * r0z)
        fall = thrust < 1e-9
        r3 = (-r0x / thrust, -r0y / thrust, -r0z / thrust)
        if yaw_cmd is not None:
            self.yaw = np.where(fall, self.yaw, yaw_cmd)
        elif math.hypot(v_heading[0], v_heading[1]) > self.min_speed:
            self.yaw = np.where(fall, self.yaw, math.atan2(v_heading[1], v_heading[0]))
        sa, ca = _sin_cos(self.yaw)
        bx, by = -sa, ca
        r1 = (by * r3[2], -bx * r3[2], bx * r3[1] - by * r3[0])
        n = np.sqrt(r1[0] * r1[0] + r1[1] * r1[1] + r1[2] * r1[2])
        flat = n < 1e-9
        r1 = (r1[0] / n, r1[1] / n, r1[2] / n)
        r2 = (
            r3[1] * r1[2] - r3[2] * r1[1],
            r3[2] * r1[0] - r3[0] * r1[2],
            r3[0] * r1[1] - r3[1] * r1[0],
        )
        q = quat_from_matrix(r1, r2, r3)
        dot = q[0] * self.q_prev[0] + q[1] * self.q_prev[1] + q[2] * self.q_prev[2] + q[3] * self.q_prev[3]
        q = np.where(self.has_prev & (dot < 0.0), -q, q)
        keep = fall | flat
        q = np.where(keep, self.q_prev, q)
        self.q_prev = q
        self.has_prev = self.has_prev | ~keep
        return q, np.where(fall, 0.0, thrust)


def quat_from_matrix(r1, r2, r3) -> np.ndarray:
    """``quat.quat_from_matrix`` (Shepperd) per lane, for the matrix with columns r1, r2, r3."""
    c11, c12, c13 = r1[0], r2[0], r3[0]
    c21, c22, c23 = r1[1], r2[1], r3[1]
    c31, c32, c33 = r1[2], r2[2], r3[2]
    tr = c11 + c22 + c33
    m1 = (tr >= c11) & (tr >= c22) & (tr >= c33)

    def pos(x):
        return np.where(x > 0.0, x, 0.0)  # max(0.0, x) as Python computes it

    a = 0.5 * np.sqrt(pos(1.0 + tr))
    f = 0.25 / a
    q = np.array([a, (c32 - c23) * f, (c13 - c31) * f, (c21 - c12) * f])
    if not m1.all():
        m2 = ~m1 & (c11 >= c22) & (c11 >= c33)
        m3 = ~m1 & ~m2 & (c22 >= c33)
        m4 = ~m1 & ~m2 & ~m3
        b = 0.5 * np.sqrt(pos(1.0 + c11 - c22 - c33))
        f = 0.25 / b
        q = np.where(m2, np.array([(c32 - c23) * f, b, (c12 + c21) * f, (c13 + c31) * f]), q)
        c = 0.5 * np.sqrt(pos(1.0 - c11 + c22 - c33))
        f = 0.25 / c
        q = np.where(m3, np.array([(c13 - c31) * f, (c12 + c21) * f, c, (c23 + c32) * f]), q)
        d = 0.5 * np.sqrt(pos(1.0 - c11 - c22 + c33))
        f = 0.25 / d
        q = np.where(m4, np.array([(c21 - c12) * f, (c13 + c31) * f, (c23 + c32) * f, d]), q)
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    q = np.array([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
    first = np.where(q[1] != 0.0, q[1], np.where(q[2] != 0.0, q[2], q[3]))
    flip = (q[0] < 0.0) | ((q[0] == 0.0) & (first < 0.0))
    return np.where(flip, -q, q)


def allocate(m_com, thrust_n, omega_body, rotor_rad_s, p) -> tuple[np.ndarray, np.ndarray]:
    """``motors.MotorAllocation.allocate`` per lane: (Omega (4, B), cut (3, B)), ``cut`` the priority levels
    (roll/pitch, yaw, thrust) this call had to cut; a lane is saturated where any is.

    ``p``: the per-lane constants (inv_k4, inv_kd4, inv_kt4, jr, omega_max, w_max). One function, so the
    desaturation policy can be swapped in one place.
    """
    inv_k4, inv_kd4, inv_kt4, jr, omega_max, w_max = p
    s = -rotor_rad_s[0] + rotor_rad_s[1] - rotor_rad_s[2] + rotor_rad_s[3]
    mx = (m_com[0] - jr * s * omega_body[1]) * inv_k4
    my = (m_com[1] - -jr * s * omega_body[0]) * inv_k4
    mz = m_com[2] * inv_kd4
    wt = np.where(thrust_n > 0.0, thrust_n * inv_kt4, 0.0)
    cut = np.array([~(np.isfinite(mx) & np.isfinite(my)), ~np.isfinite(mz), ~np.isfinite(wt)])
    if cut.any():
        mx, my = np.where(cut[0], 0.0, mx), np.where(cut[0], 0.0, my)
        mz, wt = np.where(cut[1], 0.0, mz), np.where(cut[2], 0.0, wt)
    lim = 4.0 * w_max
    wt = np.where(wt > lim, lim, wt)
    big = np.maximum(abs(mx), abs(my))
    over = big > lim
    if over.any():
        mx, my = np.where(over, mx * (lim / big), mx), np.where(over, my * (lim / big), my)
    mz = np.where(abs(mz) > lim, np.copysign(lim, mz), mz)
    rp = np.array([_SX[i] * mx + _SY[i] * my for i in range(4)])
    yaw = np.array([_SZ[i] * mz for i in range(4)])
    full = wt + rp + yaw
    need = (full.min(axis=0) < 0.0) | (full.max(axis=0) > w_max)
    if need.any():
        desat, level = _desaturate(rp, yaw, mz, wt, w_max)
        full = np.where(need, desat, full)
        cut |= need & level
    out = np.where(full <= 0.0, 0.0, np.where(full >= w_max, omega_max, np.sqrt(np.where(full > 0.0, full, 0.0))))
    return out, cut


def _desaturate(rp, yaw, mz, wt, w_max):
    """``MotorAllocation._desaturate`` per lane: (Omega^2 (4, B), levels cut (3, B)); roll/pitch first, then
    yaw, then collective thrust."""
    with np.errstate(divide="ignore", invalid="ignore"):
        hi, lo = rp.max(axis=0), rp.min(axis=0)
        a = np.where(hi > -lo, hi, -lo)
        cut_rp = 2.0 * a > w_max
        rp = np.where(cut_rp, (w_max / (2.0 * a)) * rp, rp)
        # motors 2 and 4 (index 1, 3) turn +yaw for mz > 0, motors 1 and 3 for mz < 0
        hi_up = np.where(mz > 0.0, np.maximum(rp[1], rp[3]), np.maximum(rp[0], rp[2]))
        lo_down = np.where(mz > 0.0, np.minimum(rp[0], rp[2]), np.minimum(rp[1], rp[3]))
        s = (w_max - (hi_up - lo_down)) / (2.0 * abs(mz))
        cut_yaw = (mz != 0.0) & (s < 1.0)
        s = np.where(s < 0.0, 0.0, s)
        yaw = np.where(cut_yaw, s * yaw, yaw)
    u = rp + yaw
    t_lo, t_hi = -u.min(axis=0), w_max - u.max(axis=0)
    low, high = wt < t_lo, wt > t_hi
    t = np.where(low, t_lo, np.where(high, t_hi, wt))
    return t + u, np.array([cut_rp, cut_yaw, low | (~low & high)])


def body_rates_from_thrust(r0, r0_dot, yaw, yaw_rate_rad_s: float):
    """``feedforward.body_rates_from_thrust`` per lane: (p, q, r), zeros where the attitude is undefined."""
    n0 = np.sqrt(r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2])
    r3 = (-r0[0] / n0, -r0[1] / n0, -r0[2] / n0)
    k = r3[0] * r0_dot[0] + r3[1] * r0_dot[1] + r3[2] * r0_dot[2]
    r3d = ((k * r3[0] - r0_dot[0]) / n0, (k * r3[1] - r0_dot[1]) / n0, (k * r3[2] - r0_dot[2]) / n0)
    s, c = _sin_cos(yaw)
    bx, by = -s, c
    bdx, bdy = -c * yaw_rate_rad_s, -s * yaw_rate_rad_s
    cv = (by * r3[2], -bx * r3[2], bx * r3[1] - by * r3[0])
    nc = np.sqrt(cv[0] * cv[0] + cv[1] * cv[1] + cv[2] * cv[2])
    cd = (
        bdy * r3[2] + by * r3d[2],
        -bdx * r3[2] - bx * r3d[2],
        bdx * r3[1] + bx * r3d[1] - bdy * r3[0] - by * r3d[0],
    )
    r1 = (cv[0] / nc, cv[1] / nc, cv[2] / nc)
    r2 = (r3[1] * r1[2] - r3[2] * r1[1], r3[2] * r1[0] - r3[0] * r1[2], r3[0] * r1[1] - r3[1] * r1[0])
    p = -(r2[0] * r3d[0] + r2[1] * r3d[1] + r2[2] * r3d[2])
    q = r1[0] * r3d[0] + r1[1] * r3d[1] + r1[2] * r3d[2]
    r = (r2[0] * cd[0] + r2[1] * cd[1] + r2[2] * cd[2]) / nc
    undefined = (n0 < 1e-9) | (nc < 1e-9)
    return tuple(np.where(undefined, 0.0, x) for x in (p, q, r))


def _integrated(integrate, integ, err, dt: float):
    """integ + err dt in the lanes that integrate (``None``: all of them), integ in the others."""
    step = integ + err * dt
    return step if integrate is None else np.where(integrate, step, integ)


def _sin_cos(yaw: np.ndarray):
    """(sin, cos) of per-lane headings: with ``math`` on the shared value, as the scalar code computes it."""
    y0 = float(yaw[0])
    if (yaw == y0).all():
        return math.sin(y0), math.cos(y0)
    return np.sin(yaw), np.cos(yaw)


class BatchRateFeedforward:
    """``feedforward.RateFeedforward`` per lane (the controller vehicle's m, m g, C_Dv as arrays)."""

    def __init__(self, m, mg, cdv, diff_wn: float, diff_zeta: float, dt_s: float):
        self.m, self.mg, self.cdv = m, mg, cdv
        self.diff = BatchDiff(diff_wn, diff_zeta, dt_s)

    def step(self, f, a_ref, j_ref, v, v_dot, yaw, yaw_rate_rad_s: float):
        m, c = self.m, self.cdv
        dcorr = self.diff.step(np.array([f[i] - m * a_ref[i] for i in range(3)]))
        r0 = (f[0] + c * v[0] * abs(v[0]), f[1] + c * v[1] * abs(v[1]), f[2] - self.mg + c * v[2] * abs(v[2]))
        r0d = tuple(m * j_ref[i] + dcorr[i] + 2.0 * c * abs(v[i]) * v_dot[i] for i in range(3))
        return body_rates_from_thrust(r0, r0d, yaw, yaw_rate_rad_s)


class BatchTlc:
    """``TlcController`` for B lanes, position mode, quaternion attitude law. ``step(nav, ref, t)`` takes
    the navigation sample as four arrays (pos (3, B), vel (3, B), q (4, B), omega (3, B))."""

    def __init__(self, vehicles: list[Vehicle], gains: Gains, control_hz: int, structure: str | None = None):
        self.b = b = len(vehicles)
        self.gains, self.dt = gains, 1.0 / control_hz
        self.structure = structure or gains.structure
        if self.structure not in ("improved", "traditional"):
            raise ValueError(f"structure must be improved or traditional, not {self.structure!r}")
        self.improved = self.structure == "improved"
        g, z, dt = gains, gains.diff_zeta, self.dt

        def col(f):
            return np.array([float(f(v)) for v in vehicles])

        m = col(lambda v: v.mass_kg)
        mg, cdv = col(lambda v: v.mass_kg * v.gravity_m_s2), col(lambda v: v.cdv)
        # position outer
        po = g.position_outer
        self.po_kp, self.po_ki = _c(po.alpha2), _c(po.alpha1)
        self.po_diff = BatchDiff(g.diff_position_wn, z, dt)
        # position inner: K = m alpha, per lane
        pi = g.position_inner
        self.m = m
        self.pi_kp = np.array([m * pi.alpha2[i] for i in range(3)])
        self.pi_ki = np.array([m * pi.alpha1[i] for i in range(3)])
        self.pi_diff = BatchDiff(g.diff_velocity_wn, z, dt)
        self.alloc_com = BatchAllocation(mg, cdv, g.heading_min_speed_m_s, b)
        self.alloc_nom = BatchAllocation(mg, cdv, g.heading_min_speed_m_s, b)
        self.rate_ff = BatchRateFeedforward(m, mg, cdv, g.diff_quaternion_wn, z, dt)
        # attitude outer
        ao = g.attitude_outer
        self.ao_a1, self.ao_a2 = ao.alpha1, ao.alpha2
        self.body_axes = g.attitude_gains_body_axes
        self.ao_diff = BatchDiff(g.diff_quaternion_wn, z, dt)
        # attitude inner
        ai = g.attitude_inner
        self.j = tuple(col(lambda v, k=k: (v.jxx, v.jyy, v.jzz, v.jxz)[k]) for k in range(4))
        self.ai_a1, self.ai_a2 = ai.alpha1, ai.alpha2
        self.ai_diff = BatchDiff(g.diff_rate_wn, z, dt)
        # motors (the same expressions as MotorAllocation.__init__)
        k = col(lambda v: v.moment_coeff_n_m_s2)
        self.motor = (1.0 / (4 * k), col(lambda v: 1.0 / (4 * v.kd)), col(lambda v: 1.0 / (4 * v.kt)),
                      col(lambda v: v.rotor_inertia_kg_m2), col(lambda v: v.omega_max_rad_s),
                      col(lambda v: v.omega_max_rad_s ** 2))
        zero3 = np.zeros((3, b))
        self.po_integ, self.pi_integ, self.ai_integ = zero3.copy(), zero3.copy(), zero3.copy()
        self.ao_integ = np.zeros((4, b))
        self.saturated = np.zeros(b, bool)
        self.cut = np.zeros((3, b), bool)
        self.saturated_count = np.zeros(b, np.int64)
        self.last_rad_s = np.tile(col(lambda v: v.hover_omega_rad_s), (4, 1))
        self.q_com = np.zeros((4, b))
        self.q_com[0] = 1.0

    def step(self, nav, ref, t_s: float) -> np.ndarray:
        """Motor speed command Omega_1..4 (rad/s), shape (4, B), answering one navigation sample per lane."""
        p_sen, v_sen, q_sen, w_sen = nav
        integrate = None if not self.saturated.any() else ~self.saturated  # None: every lane integrates
        dt = self.dt
        g = self.gains
        # position outer (PositionOuter.step)
        p_nom = ref.pos_ned_m
        d = self.po_diff.step(np.array(p_nom))
        e = p_sen - _c(p_nom)
        self.po_integ = _integrated(integrate, self.po_integ, e, dt)
        v_nom = _c(ref.vel_ned_m_s) if g.analytic_reference_derivatives else _c(d)
        v_com = v_nom - self.po_kp * e - self.po_ki * self.po_integ
        # position inner (PositionInner.step)
        v_in = v_com if self.improved else v_nom
        ff = g.analytic_reference_derivatives
        a_ref = ref.acc_ned_m_s2 if ff else None
        if a_ref is None:
            dv = self.pi_diff.step(v_in)
        else:
            dv = _c(a_ref) + self.pi_diff.step(v_in - _c(ref.vel_ned_m_s))
        e = v_sen - v_com
        self.pi_integ = _integrated(integrate, self.pi_integ, e, dt)
        f_nom = self.m * dv
        f_com = f_nom - self.pi_kp * e - self.pi_ki * self.pi_integ
        v_head = v_nom[:, 0]
        q_com, thrust = self.alloc_com.step(f_com, v_com, v_head, ref.yaw_rad)
        if self.improved:
            q_nom = q_com
        else:
            q_nom, _ = self.alloc_nom.step(f_nom, v_nom, v_head, ref.yaw_rad)
        omega_ff = None
        if a_ref is not None and ref.jerk_ned_m_s3 is not None:
            yaw_rate = ref.yaw_rate_rad_s if ref.yaw_rad is not None else heading_rate(
                tuple(v_head), a_ref, g.heading_min_speed_m_s)
            if yaw_rate is not None:
                alloc, f = (self.alloc_com, f_com) if self.improved else (self.alloc_nom, f_nom)
                omega_ff = self.rate_ff.step(f, a_ref, ref.jerk_ned_m_s3, v_in, dv, alloc.yaw, yaw_rate)
        self.q_com = q_com
        omega_com, omega_nom = self._attitude_outer(q_sen, q_com, q_nom, integrate, omega_ff)
        omega_in = omega_com if self.improved else omega_nom
        m_com = self._attitude_inner(w_sen, omega_com, omega_in, integrate)
        out, cut = allocate(m_com, thrust, w_sen, self.last_rad_s, self.motor)
        self.cut = cut
        self.saturated = sat = cut.any(axis=0)
        self.saturated_count += sat
        self.last_rad_s = out
        return out

    def _attitude_outer(self, q_sen, q_com, q_nom, integrate, omega_ff=None):
        """AttitudeOuter.step: (omega_com, omega_nom); ``omega_ff``: analytic nominal rates."""
        a, b, c, d = q_nom
        flip = a * q_com[0] + b * q_com[1] + c * q_com[2] + d * q_com[3] < 0.0
        q_com = np.where(flip, -q_com, q_com)
        flip = q_sen[0] * q_com[0] + q_sen[1] * q_com[1] + q_sen[2] * q_com[2] + q_sen[3] * q_com[3] < 0.0
        q_sen = np.where(flip, -q_sen, q_sen)
        if omega_ff is None:
            da, db, dc, dd = self.ao_diff.step(q_nom)
            p = 2.0 * (-b * da + a * db + d * dc - c * dd)
            q = 2.0 * (-c * da - d * db + a * dc + b * dd)
            r = 2.0 * (-d * da + c * db - b * dc + a * dd)
        else:
            p, q, r = omega_ff
        err = q_sen - q_com
        self.ao_integ = _integrated(integrate, self.ao_integ, err, self.dt)
        cx, cy, cz = outer_feedback(q_nom, (p, q, r), err, self.ao_integ, self.ao_a1, self.ao_a2, self.body_axes)
        return np.array([p - cx, q - cy, r - cz]), np.array([p, q, r])

    def _attitude_inner(self, omega_sen, omega_com, omega_in, integrate):
        """AttitudeInner.step: M_com (3, B)."""
        dp, dq, dr = self.ai_diff.step(omega_in)
        err = omega_sen - omega_com
        self.ai_integ = integ = _integrated(integrate, self.ai_integ, err, self.dt)
        _, m_com = inner_moments(self.j, omega_in, (dp, dq, dr), err, integ, self.ai_a1, self.ai_a2)
        return np.array(m_com)
