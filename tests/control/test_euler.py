"""The Euler-angle baseline loop: inversion of Theta' = E(Theta) omega and its closed-loop error dynamics."""

from __future__ import annotations

import math

import numpy as np
from control_helpers import DT, FixedDerivative
from hypothesis import given
from hypothesis import strategies as st

from fcstack.control.euler import EulerAttitudeOuter
from fcstack.core.params import LoopGains
from fcstack.core.quat import euler_from_quat, kinematics, qnormalize, quat_from_euler


def euler_rates(theta, w) -> np.ndarray:
    """E(Theta) omega for the ZYX convention."""
    phi, th, _ = theta
    p, q, r = w
    sf, cf, tt = math.sin(phi), math.cos(phi), math.tan(th)
    return np.array([p + tt * (sf * q + cf * r), cf * q - sf * r, (sf * q + cf * r) / math.cos(th)])


angle = st.floats(-3.0, 3.0)
pitch = st.floats(-1.2, 1.2)
rate = st.floats(-2.0, 2.0)
wn = st.floats(0.2, 5.0)
zeta = st.floats(0.3, 2.0)


@given(st.tuples(angle, pitch, angle), st.tuples(rate, rate, rate))
def test_euler_rates_formula_matches_quaternion_kinematics(theta, w):
    """The test's own E(Theta) agrees with differentiating euler_from_quat along q' = q (x) (0, omega) / 2."""
    q = quat_from_euler(*theta)
    qd = kinematics(q, w)
    h = 1e-6
    a = euler_from_quat(qnormalize(tuple(q[k] + h * qd[k] for k in range(4))))
    b = euler_from_quat(qnormalize(tuple(q[k] - h * qd[k] for k in range(4))))
    num = [math.remainder(a[k] - b[k], 2 * math.pi) / (2 * h) for k in range(3)]
    np.testing.assert_allclose(num, euler_rates(theta, w), rtol=0, atol=1e-6)


@given(st.tuples(angle, pitch, angle), st.tuples(rate, rate, rate))
def test_nominal_rates_invert_the_euler_kinematics(theta, theta_dot):
    loop = EulerAttitudeOuter(LoopGains((1.0,) * 3, (1.0,) * 3), 20.0, 0.7, DT)
    loop.diff = FixedDerivative(theta_dot)
    loop.step(quat_from_euler(*theta), theta, integrate=False)
    np.testing.assert_allclose(euler_rates(theta, loop.omega_nom), theta_dot, rtol=0, atol=1e-12)


@given(st.tuples(angle, pitch, angle), st.tuples(rate, rate, rate), st.tuples(wn, wn, wn),
       st.tuples(zeta, zeta, zeta))
def test_closed_loop_error_dynamics_are_the_requested_ones(theta_com, theta_dot, w, z):
    """With omega = omega_com, Theta_err' = -alpha_2 Theta_err - alpha_1 int Theta_err to first order."""
    g = LoopGains(w, z)
    loop = EulerAttitudeOuter(g, 20.0, 0.7, DT)
    loop.diff = FixedDerivative(theta_dot)
    tc = np.array(theta_com)

    def e_dot(e, i):
        loop.integ = list(i)
        sen = tc + e
        w_com = loop.step(quat_from_euler(*sen), theta_com, integrate=False)
        return euler_rates(sen, w_com) - np.array(theta_dot)

    h = 1e-6
    jac = np.empty((3, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        jac[:, k] = (e_dot(d[:3], d[3:]) - e_dot(-d[:3], -d[3:])) / (2 * h)
    scale = max(1.0, max(g.alpha1), max(g.alpha2))
    np.testing.assert_allclose(jac[:, :3], -np.diag(g.alpha2), rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(jac[:, 3:], -np.diag(g.alpha1), rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(e_dot(np.zeros(3), np.zeros(3)), 0.0, atol=1e-12)


def test_yaw_error_wraps():
    loop = EulerAttitudeOuter(LoopGains((1.0,) * 3, (1.0,) * 3), 20.0, 0.7, DT)
    loop.step(quat_from_euler(0.0, 0.0, math.pi - 0.01), (0.0, 0.0, -math.pi + 0.01), integrate=False)
    assert abs(loop.err[2] + 0.02) < 1e-12
