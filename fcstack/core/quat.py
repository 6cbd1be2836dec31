"""Quaternion and rotation helpers on plain tuples (scalar first, Hamilton, body to NED).

Plain floats on purpose: these run several times per control step, where numpy's per-call overhead on
3- and 4-vectors costs more than the arithmetic.
"""

from __future__ import annotations

import math

from fcstack.core.types import Quat, Vec3

Mat3 = tuple[Vec3, Vec3, Vec3]


def qmul(p: Quat, q: Quat) -> Quat:
    """Hamilton product p (x) q."""
    a1, b1, c1, d1 = p
    a2, b2, c2, d2 = q
    return (
        a1 * a2 - b1 * b2 - c1 * c2 - d1 * d2,
        a1 * b2 + b1 * a2 + c1 * d2 - d1 * c2,
        a1 * c2 - b1 * d2 + c1 * a2 + d1 * b2,
        a1 * d2 + b1 * c2 - c1 * b2 + d1 * a2,
    )


def qconj(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def qnormalize(q: Quat) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def qdot(p: Quat, q: Quat) -> float:
    return p[0] * q[0] + p[1] * q[1] + p[2] * q[2] + p[3] * q[3]


def same_hemisphere(q: Quat, ref: Quat) -> Quat:
    """q or -q, whichever is nearer ref: q and -q are one attitude (the double cover)."""
    if q[0] * ref[0] + q[1] * ref[1] + q[2] * ref[2] + q[3] * ref[3] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


def rotation_matrix(q: Quat) -> Mat3:
    """R_b^e of eq. 3: v_ned = R v_body."""
    a, b, c, d = q
    return (
        (a * a + b * b - c * c - d * d, 2.0 * (b * c - a * d), 2.0 * (b * d + a * c)),
        (2.0 * (b * c + a * d), a * a - b * b + c * c - d * d, 2.0 * (c * d - a * b)),
        (2.0 * (b * d - a * c), 2.0 * (c * d + a * b), a * a - b * b - c * c + d * d),
    )


def rotate(q: Quat, v: Vec3) -> Vec3:
    """R(q) v without forming R."""
    (r0, r1, r2) = rotation_matrix(q)
    x, y, z = v
    return (
        r0[0] * x + r0[1] * y + r0[2] * z,
        r1[0] * x + r1[1] * y + r1[2] * z,
        r2[0] * x + r2[1] * y + r2[2] * z,
    )


def quat_from_matrix(m: Mat3) -> Quat:
    """Unit quaternion of a rotation matrix by Shepperd's method, scalar part >= 0.

    Eq. 64 is only the branch that divides by a; it fails near 180 deg. Here the largest of a^2, b^2,
    c^2, d^2 is taken from the diagonal and the others from off-diagonal sums, so no division is by a
    small number. Where a == 0 exactly the first nonzero of (b, c, d) is made positive.
    """
    c11, c12, c13 = m[0]
    c21, c22, c23 = m[1]
    c31, c32, c33 = m[2]
    tr = c11 + c22 + c33
    if tr >= c11 and tr >= c22 and tr >= c33:
        a = 0.5 * math.sqrt(max(0.0, 1.0 + tr))
        f = 0.25 / a
        q = (a, (c32 - c23) * f, (c13 - c31) * f, (c21 - c12) * f)
    elif c11 >= c22 and c11 >= c33:
        b = 0.5 * math.sqrt(max(0.0, 1.0 + c11 - c22 - c33))
        f = 0.25 / b
        q = ((c32 - c23) * f, b, (c12 + c21) * f, (c13 + c31) * f)
    elif c22 >= c33:
        c = 0.5 * math.sqrt(max(0.0, 1.0 - c11 + c22 - c33))
        f = 0.25 / c
        q = ((c13 - c31) * f, (c12 + c21) * f, c, (c23 + c32) * f)
    else:
        d = 0.5 * math.sqrt(max(0.0, 1.0 - c11 - c22 + c33))
        f = 0.25 / d
        q = ((c21 - c12) * f, (c13 + c31) * f, (c23 + c32) * f, d)
    q = qnormalize(q)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    elif q[0] == 0.0:
        for x in q[1:]:
            if x != 0.0:
                if x < 0.0:
                    q = (-q[0], -q[1], -q[2], -q[3])
                break
    return q


def quat_from_euler(phi: float, theta: float, psi: float) -> Quat:
    """Eq. 66 (aircraft ZYX: R = Rz(psi) Ry(theta) Rx(phi)) with the d-row's sign corrected."""
    cf, sf = math.cos(0.5 * phi), math.sin(0.5 * phi)
    ct, st = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cp, sp = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    )


def euler_from_quat(q: Quat) -> Vec3:
    """(roll, pitch, yaw) of the ZYX convention; pitch in [-pi/2, pi/2], ill-conditioned near +-pi/2."""
    a, b, c, d = q
    s = 2.0 * (a * c - b * d)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    phi = math.atan2(2.0 * (c * d + a * b), a * a - b * b - c * c + d * d)
    theta = math.asin(s)
    psi = math.atan2(2.0 * (b * c + a * d), a * a + b * b - c * c - d * d)
    return (phi, theta, psi)


def kinematics(q: Quat, omega: Vec3) -> Quat:
    """beta_dot = C(beta) omega of eq. 6 (equal to eq. 18's H(beta) (0, omega))."""
    a, b, c, d = q
    p, qq, r = omega
    return (
        0.5 * (-b * p - c * qq - d * r),
        0.5 * (a * p - d * qq + c * r),
        0.5 * (d * p + a * qq - b * r),
        0.5 * (-c * p + b * qq + a * r),
    )


def rates_from_quat_derivative(q: Quat, q_dot: Quat) -> Vec3:
    """Eq. 19: omega = rows 2-4 of 2 Q(beta)^T beta_dot, the inverse of eq. 18."""
    a, b, c, d = q
    da, db, dc, dd = q_dot
    return (
        2.0 * (-b * da + a * db + d * dc - c * dd),
        2.0 * (-c * da - d * db + a * dc + b * dd),
        2.0 * (-d * da + c * db - b * dc + a * dd),
    )


def attitude_error_xi(q: Quat, q_com: Quat) -> float:
    """Eq. 67: xi = 2 - sqrt(1 + tr(R_com^T R)) = 2 - 2 |cos(angle / 2)|, in [0, 2].

    Computed from the vector part s = |sin(angle / 2)| of q_com^* (x) q as 2 s^2 / (1 + sqrt(1 - s^2)):
    the same number without forming either matrix, and without the cancellation that 2 - 2 cos suffers
    for small errors.
    """
    e = qmul(qconj(q_com), q)
    s2 = e[1] * e[1] + e[2] * e[2] + e[3] * e[3]
    n2 = s2 + e[0] * e[0]  # |e|^2, 1 up to round-off; dividing by it keeps xi exact near 180 deg too
    return min(2.0, 2.0 * s2 / (n2 + abs(e[0]) * math.sqrt(n2)))
