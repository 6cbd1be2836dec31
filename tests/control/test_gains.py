"""TLC gain matrices (eqs. 34-36, 40-41) against gains.json, numpy and a numerical Jacobian."""

from __future__ import annotations

import math

import numpy as np
from control_helpers import cases, close
from hypothesis import given
from hypothesis import strategies as st

from fcstack.config import load_gains, load_vehicle
from fcstack.control.gains import a322, attitude_inner_gains, attitude_outer_gains, h_inverse, pd_eigen


def h_matrix(q):
    """H(beta) of eq. 18."""
    a, b, c, d = q
    return 0.5 * np.array([[a, -b, -c, -d], [b, a, -d, c], [c, d, a, -b], [d, -c, b, a]])


def test_vector_counts(vectors):
    assert len(cases(vectors, "att_outer")) == 20
    assert len(cases(vectors, "att_inner")) == 20
    assert len(cases(vectors, "pd_eigen")) >= 4


def test_pd_eigen_eq34(vectors):
    for c in cases(vectors, "pd_eigen"):
        a1, a2 = pd_eigen(c["wn"], c["zeta"])
        close([a1, a2], [c["alpha_1"], c["alpha_2"]], what=c["label"])
    # time-varying bandwidth: alpha_2 = 2 zeta wn - wn_dot / wn
    a1, a2 = pd_eigen(2.0, 0.7, wn_dot=0.5)
    assert (a1, a2) == (4.0, 2.8 - 0.25)


def test_pd_eigen_of_the_built_in_gains_match_the_tables(vectors):
    g = load_gains()
    by_label = {c["label"]: c for c in cases(vectors, "pd_eigen")}
    loops = {"pos_outer": g.position_outer, "pos_inner": g.position_inner,
             "att_outer": g.attitude_outer, "att_inner": g.attitude_inner}
    seen = 0
    for name, loop in loops.items():
        for j in range(3):
            c = by_label.get(f"paper {name} channel {j + 1}")
            if c is None:
                continue
            seen += 1
            assert (loop.wn_rad_s[j], loop.zeta[j]) == (c["wn"], c["zeta"]), c["label"]
            close([loop.alpha1[j], loop.alpha2[j]], [c["alpha_1"], c["alpha_2"]], what=c["label"])
    assert seen >= 4


def test_attitude_outer_gains_eq35_eq36(vectors):
    for i, c in enumerate(cases(vectors, "att_outer")):
        q, w = tuple(c["beta_nom"]), tuple(c["omega_nom"])
        close(h_inverse(q), c["H_inv"], what=f"case {i} H_inv")
        close(a322(w), c["A322"], what=f"case {i} A322")
        kp, ki = attitude_outer_gains(q, w, tuple(c["alpha_31"]), tuple(c["alpha_32"]))
        close(kp, c["K_p3"], what=f"case {i} K_p3")
        close(ki, c["K_I3"], what=f"case {i} K_I3")
        tau = -np.array(kp) @ c["beta_err"] - np.array(ki) @ c["int_beta_err"]
        close(tau, c["tau_ctrl"], what=f"case {i} tau_ctrl")
        close(tau[1:], c["omega_ctrl"], what=f"case {i} omega_ctrl")


def test_attitude_inner_gains_eq40_eq41(vectors):
    v = load_vehicle()
    jm = np.diag([v.jxx, v.jyy, v.jzz])
    for i, c in enumerate(cases(vectors, "att_inner")):
        kp, ki = attitude_inner_gains(jm.tolist(), tuple(c["omega_com"]), tuple(c["alpha_41"]), tuple(c["alpha_42"]))
        close(kp, c["K_p4"], what=f"case {i} K_p4")
        close(ki, c["K_I4"], what=f"case {i} K_I4")
        close(np.linalg.solve(jm, kp) - np.diag(c["alpha_42"]), c["A42"], what=f"case {i} A42")


quat_parts = st.floats(-1.0, 1.0, allow_nan=False)
rate = st.floats(-5.0, 5.0, allow_nan=False)
alpha = st.floats(0.01, 50.0, allow_nan=False)


@st.composite
def unit_quaternions(draw):
    v = np.array([draw(quat_parts) for _ in range(4)])
    n = np.linalg.norm(v)
    return (1.0, 0.0, 0.0, 0.0) if n < 1e-3 else tuple(v / n)


triple = st.tuples


@given(unit_quaternions(), triple(rate, rate, rate), triple(alpha, alpha, alpha), triple(alpha, alpha, alpha))
def test_outer_gains_equal_the_defining_products(q, w, a1, a2):
    """K_p3 = H^-1 (A322 - A_cl32) and K_I3 = -H^-1 A_cl31, with H^-1 from numpy's inverse."""
    hinv = np.linalg.inv(h_matrix(q))
    p, qq, r = w
    a322_np = 0.5 * np.array([[0, -p, -qq, -r], [p, 0, r, -qq], [qq, -r, 0, p], [r, qq, -p, 0]])
    acl31, acl32 = np.diag([0.0, *(-np.array(a1))]), np.diag([0.0, *(-np.array(a2))])
    kp, ki = attitude_outer_gains(q, w, a1, a2)
    close(kp, hinv @ (a322_np - acl32), 1e-12)
    close(ki, -hinv @ acl31, 1e-12)
    close(h_inverse(q), hinv, 1e-12)
    # and the paper's explicit first column k_p31 (eq. 35)
    a, b, c, d = q
    close(np.array(kp)[:, 0], [b * p + c * qq + d * r, a * p - c * r + d * qq,
                                     a * qq + b * r - d * p, a * r - b * qq + c * p], 1e-12)


def general_inertia(jxx, jyy, jzz, jxz):
    return np.array([[jxx, 0.0, -jxz], [0.0, jyy, 0.0], [-jxz, 0.0, jzz]])


def omega_dot(jm, w, m):
    """Eq. 7: J^-1 (M - omega x J omega)."""
    return np.linalg.solve(jm, m - np.cross(w, jm @ w))


@given(triple(rate, rate, rate), triple(alpha, alpha, alpha), triple(alpha, alpha, alpha),
       st.floats(-0.02, 0.02))
def test_general_inertia_inner_gain_against_numerical_jacobian(w, a1, a2, jxz):
    jm = general_inertia(0.0488, 0.0487, 0.0833, jxz)
    kp, ki = attitude_inner_gains(jm.tolist(), w, a1, a2)
    w0, m0, h = np.array(w), np.array([0.1, -0.2, 0.05]), 1e-3
    jac = np.empty((3, 3))
    for k in range(3):
        dw = np.zeros(3)
        dw[k] = h
        # central differences are exact (to round-off) on this quadratic function
        jac[:, k] = (omega_dot(jm, w0 + dw, m0) - omega_dot(jm, w0 - dw, m0)) / (2 * h)
    close(np.linalg.solve(jm, kp), jac + np.diag(a2), 1e-9)
    close(ki, jm @ np.diag(a1), 1e-15)


def test_inner_gain_paper_explicit_columns_with_jxz():
    """Eq. 40's k_p41 first row with J_xz: J_xx (J_pq^p q + alpha_412) - J_xz J_pq^r q."""
    jxx, jyy, jzz, jxz = 0.05, 0.06, 0.09, 0.01
    jm = general_inertia(jxx, jyy, jzz, jxz)
    p, q, r = 0.3, -0.7, 1.1
    kp, _ = attitude_inner_gains(jm.tolist(), (p, q, r), (1.0, 1.0, 1.0), (2.0, 3.0, 4.0))
    # the paper's J_pq^p etc. are the coefficients of J^-1 (-omega x J omega); the Jacobian column d/dp
    gam = jxx * jzz - jxz * jxz
    jpq_p = jxz * (jxx - jyy + jzz) / gam
    jpq_r = ((jxx - jyy) * jxx + jxz * jxz) / gam
    assert math.isclose(kp[0][0], jxx * (jpq_p * q + 2.0) - jxz * jpq_r * q, rel_tol=1e-12)
    assert math.isclose(kp[2][0], -jxz * (jpq_p * q + 2.0) + jzz * jpq_r * q, rel_tol=1e-12)
