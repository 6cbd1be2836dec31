"""Each sub-loop's linearized closed-loop error dynamics have the requested eigenvalues (eqs. 33-34).

The gains are read off the hot-path classes themselves (their output is linear in the error and its
integral), the plant side is linearized numerically, and the eigenvalues of A_cl on the state
(int e, e) are compared with the roots of s^2 + 2 zeta wn s + wn^2 of every channel. Dampings near 1
are avoided: a double root is only found to sqrt(eps) by any eigenvalue routine.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from control_helpers import DT, FixedDerivative
from hypothesis import given
from hypothesis import strategies as st

from fcstack.config import load_gains, load_vehicle
from fcstack.control.attitude import AttitudeInner, AttitudeOuter
from fcstack.control.gains import attitude_outer_gains
from fcstack.control.position import PositionInner, PositionOuter
from fcstack.core.params import LoopGains
from fcstack.core.quat import kinematics

VEHICLE = load_vehicle()


def requested_roots(g: LoopGains) -> list[complex]:
    out: list[complex] = []
    for wn, z in zip(g.wn_rad_s, g.zeta):
        out.extend(complex(x) for x in np.roots([1.0, 2.0 * z * wn, wn * wn]))
    return out


def assert_eigenvalues(a_cl: np.ndarray, want: list[complex], what: str = "") -> None:
    eig = [complex(x) for x in np.linalg.eigvals(a_cl)]
    assert len(eig) == len(want), what
    scale = max(1.0, max(abs(w) for w in want))
    got = list(eig)
    for w in sorted(want, key=lambda c: (c.real, c.imag)):
        k = int(np.argmin([abs(g - w) for g in got]))
        assert abs(got[k] - w) < 1e-8 * scale, (
            f"{what}: requested roots {sorted(want, key=abs)}, eigenvalues {sorted(eig, key=abs)}")
        got.pop(k)


def closed_loop(k_int: np.ndarray, k_err: np.ndarray) -> np.ndarray:
    """A_cl of e' = k_err e + k_int int(e) on the state (int e, e)."""
    n = k_err.shape[0]
    return np.block([[np.zeros((n, n)), np.eye(n)], [k_int, k_err]])


wn = st.floats(0.05, 20.0)
zeta = st.one_of(st.floats(0.2, 0.85), st.floats(1.2, 3.0))


@st.composite
def loop_gains(draw):
    return LoopGains(wn_rad_s=(draw(wn), draw(wn), draw(wn)), zeta=(draw(zeta), draw(zeta), draw(zeta)))


vec = st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), st.floats(-5.0, 5.0))


def test_built_in_gains_give_the_table_eigenvalues():
    g = load_gains()
    for loop in (g.position_outer, g.position_inner, g.attitude_outer, g.attitude_inner):
        roots = requested_roots(loop)
        assert all(r.real < 0.0 for r in roots)
    check_position_outer(g.position_outer, (1.0, -2.0, 3.0), (0.5, 0.1, -0.2))
    check_position_inner(g.position_inner, (0.5, 0.1, -0.2), (0.3, -0.3, 0.1))
    check_attitude_inner(VEHICLE, g.attitude_inner, (0.2, -0.4, 0.1), (1.0, 0.5, -0.5))
    check_attitude_outer(g.attitude_outer, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, -0.3))


# --- position outer: P' = v = v_com, e = P - P_nom, e' = v_ctrl -----------------------------------------


def check_position_outer(g: LoopGains, p_nom, v_nom):
    loop = PositionOuter(g, 10.0, 0.7, DT)
    loop.diff = FixedDerivative(v_nom)

    def v_ctrl(e, i):
        loop.integ = list(i)
        v = loop.step(tuple(p_nom[k] + e[k] for k in range(3)), p_nom, None, integrate=False)
        return np.array(v) - np.array(v_nom)

    k_err = np.column_stack([v_ctrl(np.eye(3)[k], np.zeros(3)) for k in range(3)])
    k_int = np.column_stack([v_ctrl(np.zeros(3), np.eye(3)[k]) for k in range(3)])
    assert_eigenvalues(closed_loop(k_int, k_err), requested_roots(g), "position outer")


@given(loop_gains(), vec, vec)
def test_position_outer_eigenvalues(g, p_nom, v_nom):
    check_position_outer(g, p_nom, v_nom)


# --- position inner: m v' = F_com (allocation exact), F_nom = m v_com', e' = F_ctrl / m ---------------------


def check_position_inner(g: LoopGains, v_com, a_com):
    loop = PositionInner(VEHICLE, g, 10.0, 0.7, DT)
    loop.diff = FixedDerivative(a_com)
    m = VEHICLE.mass_kg

    def e_dot(e, i):
        loop.integ = list(i)
        f = loop.step(tuple(v_com[k] + e[k] for k in range(3)), v_com, v_com, integrate=False)
        return np.array(f) / m - np.array(a_com)

    k_err = np.column_stack([e_dot(np.eye(3)[k], np.zeros(3)) for k in range(3)])
    k_int = np.column_stack([e_dot(np.zeros(3), np.eye(3)[k]) for k in range(3)])
    assert_eigenvalues(closed_loop(k_int, k_err), requested_roots(g), "position inner")


@given(loop_gains(), vec, vec)
def test_position_inner_eigenvalues(g, v_com, a_com):
    check_position_inner(g, v_com, a_com)


# --- attitude inner: omega' = J^-1 (M_com - omega x J omega), e = omega - omega_com --------------------------


def check_attitude_inner(vehicle, g: LoopGains, w_com, w_dot_com):
    loop = AttitudeInner(vehicle, g, 40.0, 0.7, DT)
    loop.diff = FixedDerivative(w_dot_com)
    jm = np.array([[vehicle.jxx, 0.0, -vehicle.jxz], [0.0, vehicle.jyy, 0.0], [-vehicle.jxz, 0.0, vehicle.jzz]])
    wc = np.array(w_com)

    def e_dot(e, i):
        loop.integ = list(i)
        w = wc + e
        m = loop.step(tuple(w), w_com, w_com, integrate=False)
        return np.linalg.solve(jm, np.array(m) - np.cross(w, jm @ w)) - np.array(w_dot_com)

    h = 1e-3  # central differences: exact to round-off on these (at most quadratic) maps
    cols = []
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        cols.append((e_dot(d[:3], d[3:]) - e_dot(-d[:3], -d[3:])) / (2 * h))
    jac = np.column_stack(cols)
    close_to_zero = e_dot(np.zeros(3), np.zeros(3))
    assert np.abs(close_to_zero).max() < 1e-12  # the nominal moment alone tracks omega_com exactly
    assert_eigenvalues(closed_loop(jac[:, 3:], jac[:, :3]), requested_roots(g), "attitude inner")


@given(loop_gains(), vec, vec, st.floats(-0.02, 0.02))
def test_attitude_inner_eigenvalues_general_inertia(g, w_com, w_dot_com, jxz):
    check_attitude_inner(replace(VEHICLE, jxz=jxz), g, w_com, w_dot_com)


# --- attitude outer: beta' = H(beta) (0, omega_com), tau = (0, omega): on the 3-dim tangent space -----------


def check_attitude_outer(g: LoopGains, q_nom, w_nom, body_axes: bool = True):
    """Error e = beta - beta_com in the paper's coordinates, restricted to the tangent space of beta_com.

    beta_com = beta_nom moves with beta_com' = H(beta_com) (0, omega_nom); the inner loop is taken as
    perfect (omega = omega_com). A unit beta = beta_com + e has e orthogonal to beta_com to first order,
    so the linearization lives on the 3-dim space U spanned by the rest of an orthonormal basis.
    """
    qn = np.array(q_nom)
    loop = AttitudeOuter(g, 20.0, 0.7, DT, body_axes=body_axes)
    loop.diff = FixedDerivative(kinematics(q_nom, w_nom))
    u = np.linalg.svd(qn.reshape(1, 4))[2][1:].T  # 4x3, orthonormal, orthogonal to q_nom
    beta_com_dot = np.array(kinematics(q_nom, w_nom))

    def eps_dot(eps, iota):
        e = u @ eps
        loop.integ = list(u @ iota)
        beta = tuple(qn + e)
        w = loop.step(beta, q_nom, q_nom, integrate=False)
        return u.T @ (np.array(kinematics(beta, w)) - beta_com_dot)

    h = 1e-4
    cols = []
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        cols.append((eps_dot(d[:3], d[3:]) - eps_dot(-d[:3], -d[3:])) / (2 * h))
    jac = np.column_stack(cols)
    assert_eigenvalues(closed_loop(jac[:, 3:], jac[:, :3]), requested_roots(g), f"attitude outer at {tuple(float(x) for x in q_nom)}")


@given(loop_gains(), vec)
def test_attitude_outer_eigenvalues_at_identity_nominal(g, w_nom):
    check_attitude_outer(g, (1.0, 0.0, 0.0, 0.0), w_nom)


@st.composite
def unit_quaternions(draw):
    v = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
    n = np.linalg.norm(v)
    return (1.0, 0.0, 0.0, 0.0) if n < 1e-2 else tuple(float(x) for x in v / n)


@given(loop_gains(), unit_quaternions(), vec)
def test_attitude_outer_eigenvalues_at_random_nominal(g, q_nom, w_nom):
    check_attitude_outer(g, q_nom, w_nom)


def test_attitude_outer_eigenvalues_at_pitch_90_deg_hover():
    """Case A's nominal attitude, at rest, with the built-in gains."""
    s = np.sqrt(0.5)
    check_attitude_outer(load_gains().attitude_outer, (s, 0.0, s, 0.0), (0.0, 0.0, 0.0))


def test_eqs_35_36_as_printed_lose_bandwidth_away_from_level():
    """Why the body-axis form is the default: with tau_0 dropped, the printed gains give the requested
    eigenvalues at the identity only; at 90 deg pitch they do not."""
    g = load_gains().attitude_outer
    check_attitude_outer(g, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), body_axes=False)
    s = np.sqrt(0.5)
    with pytest.raises(AssertionError):
        check_attitude_outer(g, (s, 0.0, s, 0.0), (0.0, 0.0, 0.0), body_axes=False)


@given(loop_gains(), unit_quaternions(), vec)
def test_eq33_holds_when_all_four_rows_of_tau_act(g, q_nom, w_nom):
    """A_3 - B_3 K_3 = A_cl3 exactly for the 4-channel design of eqs. 26-36 (before tau_0 is dropped)."""
    a, b, c, d = q_nom
    h = 0.5 * np.array([[a, -b, -c, -d], [b, a, -d, c], [c, d, a, -b], [d, -c, b, a]])
    p, q, r = w_nom
    a322 = 0.5 * np.array([[0, -p, -q, -r], [p, 0, r, -q], [q, -r, 0, p], [r, q, -p, 0]])
    kp, ki = (np.array(m) for m in attitude_outer_gains(q_nom, w_nom, g.alpha1, g.alpha2))
    a3 = np.block([[np.zeros((4, 4)), np.eye(4)], [np.zeros((4, 4)), a322]])
    b3 = np.vstack([np.zeros((4, 4)), h])
    acl = a3 - b3 @ np.hstack([ki, kp])
    want = np.block([[np.zeros((4, 4)), np.eye(4)],
                     [np.diag([0.0, *(-np.array(g.alpha1))]), np.diag([0.0, *(-np.array(g.alpha2))])]])
    np.testing.assert_allclose(acl, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))
