"""Time-varying TLC gains: eq. 34 (PD-eigenstructure) and the explicit matrices of eqs. 35-36, 40-41.

The controller's hot path applies these gains in factored form (fewer multiplications, nothing
allocated); the full matrices here are what the tests and the logs compare against.
"""

from __future__ import annotations

from fcstack.control.matrix import matmul
from fcstack.core.types import Quat, Vec3


def pd_eigen(wn_rad_s: float, zeta: float, wn_dot: float = 0.0) -> tuple[float, float]:
    """Eq. 34: (alpha_1, alpha_2) so the error obeys e'' + alpha_2 e' + alpha_1 e = 0 with bandwidth wn(t)."""
    return wn_rad_s * wn_rad_s, 2.0 * zeta * wn_rad_s - wn_dot / wn_rad_s


def h_inverse(q: Quat) -> list[list[float]]:
    """H^-1(beta) = 2 Q(beta)^T, Q the orthogonal left-product matrix (2 H of eq. 18)."""
    a, b, c, d = q
    return [
        [2 * a, 2 * b, 2 * c, 2 * d],
        [-2 * b, 2 * a, 2 * d, -2 * c],
        [-2 * c, -2 * d, 2 * a, 2 * b],
        [-2 * d, 2 * c, -2 * b, 2 * a],
    ]


def a322(omega: Vec3) -> list[list[float]]:
    """Eq. 29: d(H(beta) tau)/d beta at the nominal rates."""
    p, q, r = omega
    return [
        [0.0, -0.5 * p, -0.5 * q, -0.5 * r],
        [0.5 * p, 0.0, 0.5 * r, -0.5 * q],
        [0.5 * q, -0.5 * r, 0.0, 0.5 * p],
        [0.5 * r, 0.5 * q, -0.5 * p, 0.0],
    ]


def attitude_outer_gains(q_nom: Quat, omega_nom: Vec3, alpha1: Vec3, alpha2: Vec3):
    """(K_p3, K_I3) of eqs. 35-36, full 4x4: K_p3 = H^-1 (A322 - A_cl32), K_I3 = -H^-1 A_cl31."""
    hinv = h_inverse(q_nom)
    a = a322(omega_nom)
    m = [row[:] for row in a]
    for j in range(3):
        m[j + 1][j + 1] += alpha2[j]  # minus A_cl32 = +diag(0, alpha_j2)
    kp = matmul(hinv, m)
    acl31 = [[0.0] * 4 for _ in range(4)]
    for j in range(3):
        acl31[j + 1][j + 1] = alpha1[j]
    ki = matmul(hinv, acl31)
    return kp, ki


def attitude_inner_gains(jm: list[list[float]], omega: Vec3, alpha1: Vec3, alpha2: Vec3):
    """(K_p4, K_I4) of eqs. 40-41 for a general inertia matrix J (with J_xz).

    K_p4 = J (A42 + diag(alpha_2)), with J A42 = [J omega]x - [omega]x J the Jacobian of -omega x J omega,
    and K_I4 = J diag(alpha_1).
    """
    p, q, r = omega
    jw = [sum(jm[i][k] * omega[k] for k in range(3)) for i in range(3)]
    sk_jw = [[0.0, -jw[2], jw[1]], [jw[2], 0.0, -jw[0]], [-jw[1], jw[0], 0.0]]
    sk_w = [[0.0, -r, q], [r, 0.0, -p], [-q, p, 0.0]]
    wj = matmul(sk_w, jm)
    kp = [[sk_jw[i][k] - wj[i][k] + jm[i][k] * alpha2[k] for k in range(3)] for i in range(3)]
    ki = [[jm[i][k] * alpha1[k] for k in range(3)] for i in range(3)]
    return kp, ki
