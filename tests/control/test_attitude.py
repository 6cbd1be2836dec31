"""The attitude loop's hot path (AttitudeOuter, AttitudeInner) against gains.json and the full matrices."""

from __future__ import annotations

import numpy as np
from control_helpers import DT, FixedDerivative, cases, close
from hypothesis import given
from hypothesis import strategies as st

from fcstack.config import load_vehicle
from fcstack.control.attitude import AttitudeInner, AttitudeOuter
from fcstack.control.gains import attitude_inner_gains, attitude_outer_gains
from fcstack.core.params import LoopGains
from fcstack.core.quat import kinematics

VEHICLE = load_vehicle()


def loop_gains(alpha1, alpha2) -> LoopGains:
    """LoopGains whose alpha1, alpha2 are the given ones (wn = sqrt(alpha1), zeta = alpha2 / (2 wn))."""
    wn = tuple(float(np.sqrt(a)) for a in alpha1)
    return LoopGains(wn_rad_s=wn, zeta=tuple(a2 / (2.0 * w) for a2, w in zip(alpha2, wn)))


def outer_at(q_nom, omega_nom, alpha1, alpha2, body_axes=False) -> AttitudeOuter:
    """The loop with eqs. 35-36 as printed (body_axes=False), which is what the vectors hold."""
    ao = AttitudeOuter(loop_gains(alpha1, alpha2), 20.0, 0.7, DT, body_axes=body_axes)
    ao.diff = FixedDerivative(kinematics(q_nom, omega_nom))
    return ao


def inner_at(vehicle, omega_dot, alpha1, alpha2) -> AttitudeInner:
    ai = AttitudeInner(vehicle, loop_gains(alpha1, alpha2), 40.0, 0.7, DT)
    ai.diff = FixedDerivative(omega_dot)
    return ai


def test_loop_gains_helper_reproduces_alphas():
    g = loop_gains((0.64, 2.0, 23.04), (2.2624, 0.5, 13.5744))
    close(g.alpha1, (0.64, 2.0, 23.04), 1e-15)
    close(g.alpha2, (2.2624, 0.5, 13.5744), 1e-15)


def test_outer_step_equals_vector_omega_ctrl(vectors):
    for i, c in enumerate(cases(vectors, "att_outer")):
        q_nom = tuple(c["beta_nom"])
        ao = outer_at(q_nom, tuple(c["omega_nom"]), tuple(c["alpha_31"]), tuple(c["alpha_32"]))
        ao.integ = list(c["int_beta_err"])
        q_sen = tuple(q_nom[k] + c["beta_err"][k] for k in range(4))
        omega_com = ao.step(q_sen, q_nom, q_nom, integrate=False)
        close(ao.omega_nom, c["omega_nom"], 1e-13, f"case {i} omega_nom")
        close(np.subtract(omega_com, ao.omega_nom), c["omega_ctrl"], 1e-12, f"case {i} omega_ctrl")
        close(omega_com, c["omega_com"], 1e-12, f"case {i} omega_com")
        close(ao.err, c["beta_err"], 1e-15, f"case {i} beta_err")


def test_outer_integrates_the_error_by_backward_euler():
    q_nom = (1.0, 0.0, 0.0, 0.0)
    ao = outer_at(q_nom, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (2.0, 2.0, 2.0))
    q_sen = (0.999, 0.03, -0.02, 0.01)
    ao.step(q_sen, q_nom, q_nom, integrate=True)
    ao.step(q_sen, q_nom, q_nom, integrate=True)
    ao.step(q_sen, q_nom, q_nom, integrate=False)
    close(ao.integ, [2 * DT * (q_sen[k] - q_nom[k]) for k in range(4)], 1e-15)


def test_inner_step_equals_vector_m_com(vectors):
    for i, c in enumerate(cases(vectors, "att_inner")):
        ai = inner_at(VEHICLE, c["omega_dot_com"], tuple(c["alpha_41"]), tuple(c["alpha_42"]))
        ai.integ = list(c["int_omega_err"])
        w_com = tuple(c["omega_com"])
        w_sen = tuple(w_com[k] + c["omega_err"][k] for k in range(3))
        m_com = ai.step(w_sen, w_com, w_com, integrate=False)
        close(ai.m_nom, c["M_nom"], 1e-12, f"case {i} M_nom")
        close(np.subtract(m_com, ai.m_nom), c["M_ctrl"], 1e-12, f"case {i} M_ctrl")
        close(m_com, c["M_com"], 1e-12, f"case {i} M_com")


# --- the factored hot path equals the full matrices of fcstack.control.gains -------------------------------

part = st.floats(-1.0, 1.0, allow_nan=False)
rate = st.floats(-4.0, 4.0, allow_nan=False)
alpha = st.floats(0.05, 40.0, allow_nan=False)
small = st.floats(-0.2, 0.2, allow_nan=False)
rates = st.tuples(rate, rate, rate)
alphas = st.tuples(alpha, alpha, alpha)


@st.composite
def unit_quaternions(draw):
    v = np.array([draw(part) for _ in range(4)])
    n = np.linalg.norm(v)
    return (1.0, 0.0, 0.0, 0.0) if n < 1e-3 else tuple(float(x) for x in v / n)


@given(unit_quaternions(), rates, alphas, alphas, st.tuples(small, small, small, small),
       st.tuples(small, small, small, small))
def test_outer_hot_path_equals_full_gain_matrices(q_nom, w_nom, a1, a2, err, integ):
    q_sen = tuple(q_nom[k] + err[k] for k in range(4))
    ao = outer_at(q_nom, w_nom, a1, a2)
    ao.integ = list(integ)
    omega_com = ao.step(q_sen, q_nom, q_nom, integrate=False)
    kp, ki = attitude_outer_gains(q_nom, ao.omega_nom, a1, a2)
    tau = -np.array(kp) @ np.array(ao.err) - np.array(ki) @ np.array(integ)
    close(np.subtract(omega_com, ao.omega_nom), tau[1:], 1e-12)
    close(ao.omega_nom, w_nom, 1e-12)


@given(unit_quaternions(), unit_quaternions(), rates)
def test_outer_is_blind_to_quaternion_signs(q_nom, q_sen, w_nom):
    """q and -q are one attitude: flipping the sensed or the commanded quaternion changes nothing.

    Exactly 180 deg apart (<q_sen, q_com> = 0) both turning directions are equally right, so the sign
    picks one: that single case is left out.
    """
    from hypothesis import assume

    assume(abs(sum(a * b for a, b in zip(q_nom, q_sen))) > 1e-9)
    a1, a2 = (0.64, 0.64, 0.64), (2.26, 2.26, 2.26)
    q_com = q_nom
    ref = outer_at(q_nom, w_nom, a1, a2).step(q_sen, q_com, q_nom, integrate=False)
    neg = tuple(-x for x in q_sen)
    close(outer_at(q_nom, w_nom, a1, a2).step(neg, q_com, q_nom, integrate=False), ref, 1e-14)
    neg_com = tuple(-x for x in q_com)
    close(outer_at(q_nom, w_nom, a1, a2).step(q_sen, neg_com, q_nom, integrate=False), ref, 1e-14)


@given(rates, rates, st.tuples(small, small, small), st.tuples(small, small, small), alphas, alphas,
       st.floats(-0.02, 0.02))
def test_inner_hot_path_equals_full_gain_matrices_general_inertia(w_com, w_dot, err, integ, a1, a2, jxz):
    from dataclasses import replace

    v = replace(VEHICLE, jxz=jxz)
    jm = np.array([[v.jxx, 0.0, -jxz], [0.0, v.jyy, 0.0], [-jxz, 0.0, v.jzz]])
    ai = inner_at(v, w_dot, a1, a2)
    ai.integ = list(integ)
    w_sen = tuple(w_com[k] + err[k] for k in range(3))
    m_com = ai.step(w_sen, w_com, w_com, integrate=False)
    w = np.array(w_com)
    close(ai.m_nom, jm @ np.array(w_dot) + np.cross(w, jm @ w), 1e-13)
    kp, ki = attitude_inner_gains(jm.tolist(), w_com, a1, a2)
    close(np.subtract(m_com, ai.m_nom), -np.array(kp) @ np.array(err) - np.array(ki) @ np.array(integ), 1e-12)


def test_inner_nominal_moment_eq38_explicit_form():
    """Eq. 38 as printed, with J_xz."""
    from dataclasses import replace

    v = replace(VEHICLE, jxz=0.004)
    jxx, jyy, jzz, jxz = v.jxx, v.jyy, v.jzz, v.jxz
    (p, q, r), (dp, dq, dr) = (0.4, -1.2, 0.9), (2.0, -0.5, 1.5)
    ai = inner_at(v, (dp, dq, dr), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0))
    ai.step((p, q, r), (p, q, r), (p, q, r), integrate=False)
    close(ai.m_nom, [
        jxx * dp + (jzz - jyy) * q * r - jxz * (dr + q * p),
        jyy * dq + (jxx - jzz) * p * r + jxz * (p * p - r * r),
        jzz * dr + (jyy - jxx) * q * p + jxz * (q * r - dp),
    ], 1e-14)


def test_body_axes_law_is_its_matrix_form_and_equals_eqs_35_36_at_identity(vectors):
    from fcstack.control.gains import a322, h_inverse

    for i, c in enumerate(cases(vectors, "att_outer")):
        q_nom = tuple(c["beta_nom"])
        a1, a2 = tuple(c["alpha_31"]), tuple(c["alpha_32"])
        ao = outer_at(q_nom, tuple(c["omega_nom"]), a1, a2, body_axes=True)
        ao.integ = list(c["int_beta_err"])
        q_sen = tuple(q_nom[k] + c["beta_err"][k] for k in range(4))
        omega_com = ao.step(q_sen, q_nom, q_nom, integrate=False)
        hinv = np.array(h_inverse(q_nom))
        kp = hinv @ np.array(a322(c["omega_nom"])) + np.diag((0.0, *a2)) @ hinv
        ki = np.diag((0.0, *a1)) @ hinv
        want = -(kp @ np.array(c["beta_err"]) + ki @ np.array(c["int_beta_err"]))[1:]
        close(np.subtract(omega_com, ao.omega_nom), want, 1e-12, f"case {i}")
        if q_nom == (1.0, 0.0, 0.0, 0.0):
            close(want, c["omega_ctrl"], 1e-12, f"case {i} at identity")
