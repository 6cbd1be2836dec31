"""Position loops (eqs. 44-57) and the position allocation (eqs. 58-65): force command -> attitude, thrust."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from fcstack.config import load_gains, load_vehicle
from fcstack.control.position import PositionAllocation, PositionInner, PositionOuter
from fcstack.core.quat import euler_from_quat, qdot, rotation_matrix

VEHICLE = load_vehicle()
GAINS = load_gains()
DT = 1.0 / 250.0
MG = VEHICLE.mass_kg * VEHICLE.gravity_m_s2


def test_outer_law_with_analytic_nominal_velocity():
    loop = PositionOuter(GAINS.position_outer, 10.0, 0.7, DT)
    kp, ki = GAINS.position_outer.alpha2, GAINS.position_outer.alpha1
    p_nom, p_sen, v_nom = (1.0, 2.0, -3.0), (1.5, 1.0, -3.2), (0.3, -0.1, 0.05)
    loop.step(p_sen, p_nom, v_nom, integrate=True)
    v_com = loop.step(p_sen, p_nom, v_nom, integrate=True)
    for k in range(3):
        e = p_sen[k] - p_nom[k]
        assert v_com[k] == pytest.approx(v_nom[k] - kp[k] * e - ki[k] * 2 * DT * e, abs=1e-15)


def test_outer_differentiates_the_nominal_path():
    loop = PositionOuter(GAINS.position_outer, 10.0, 0.7, DT)
    for k in range(1500):
        t = k * DT
        p = (0.5 * t, -0.2 * t, 3.0)
        loop.step(p, p, None, integrate=True)
    assert loop.v_nom == pytest.approx([0.5, -0.2, 0.0], abs=1e-12)
    assert loop.integ == [0.0, 0.0, 0.0]


def test_inner_law():
    loop = PositionInner(VEHICLE, GAINS.position_inner, 10.0, 0.7, DT)
    m = VEHICLE.mass_kg
    kp, ki = GAINS.position_inner.alpha2, GAINS.position_inner.alpha1
    v_com, v_sen = (1.0, 0.0, -0.5), (0.8, 0.1, -0.4)
    f = loop.step(v_sen, v_com, v_com, integrate=False)
    assert loop.f_nom == [0.0, 0.0, 0.0]  # first sample: at rest, no kick
    for k in range(3):
        assert f[k] == pytest.approx(-m * kp[k] * (v_sen[k] - v_com[k]), abs=1e-15)
    f = loop.step(v_sen, v_com, v_com, integrate=True)
    for k in range(3):
        e = v_sen[k] - v_com[k]
        assert f[k] == pytest.approx(-m * kp[k] * e - m * ki[k] * DT * e, abs=1e-14)


force = st.floats(-30.0, 30.0)
speed = st.floats(-8.0, 8.0)


@given(st.tuples(force, force, force), st.tuples(speed, speed, speed), st.floats(-math.pi, math.pi))
def test_allocation_delivers_the_force_command(f_com, v_com, yaw):
    """R(q) (0, 0, -T) + m g e_z - C v|v| = F_com: the plant's force with this attitude and thrust."""
    alloc = PositionAllocation(VEHICLE, 0.05)
    c = VEHICLE.cdv
    r0 = np.array(f_com) + c * np.array(v_com) * np.abs(v_com) - np.array([0.0, 0.0, MG])
    assume(np.linalg.norm(r0) > 1e-3 and np.linalg.norm(np.cross(r0, [math.cos(yaw), math.sin(yaw), 0.0])) > 1e-3)
    q, thrust = alloc.step(f_com, v_com, (0.0, 0.0, 0.0), yaw)
    assert abs(qdot(q, q) - 1.0) < 1e-14
    r = np.array(rotation_matrix(q))
    got = r @ np.array([0.0, 0.0, -thrust]) + np.array([0.0, 0.0, MG]) - c * np.array(v_com) * np.abs(v_com)
    np.testing.assert_allclose(got, f_com, rtol=0, atol=1e-11 * max(1.0, np.abs(r0).max()))
    # heading: the body x axis lies in the vertical plane of the yaw direction (eq. 62), pointing
    # forward while upright (inverted, eq. 62's r1 = b x r3 points it backwards)
    b = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    assert abs(r[:, 0] @ b) < 1e-12
    if r[2, 2] > 0.0:
        assert r[:, 0] @ np.array([math.cos(yaw), math.sin(yaw), 0.0]) > 0.0


def test_hover_force_is_level_with_weight_thrust():
    q, thrust = PositionAllocation(VEHICLE, 0.05).step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.3)
    assert thrust == pytest.approx(MG, rel=1e-15)
    phi, theta, psi = euler_from_quat(q)
    assert (phi, theta) == pytest.approx((0.0, 0.0), abs=1e-15)
    assert psi == pytest.approx(0.3, abs=1e-15)


def test_heading_follows_velocity_then_holds_below_the_minimum_speed():
    alloc = PositionAllocation(VEHICLE, 0.05)
    q, _ = alloc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), None)
    assert euler_from_quat(q)[2] == pytest.approx(math.pi / 2, abs=1e-12)  # flying east
    q, _ = alloc.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.01, 0.0, 0.0), None)
    assert euler_from_quat(q)[2] == pytest.approx(math.pi / 2, abs=1e-12)  # too slow: heading held


def test_quaternion_stays_in_the_previous_hemisphere():
    alloc = PositionAllocation(VEHICLE, 0.05)
    prev = None
    for k in range(400):  # yaw through +-180 deg, where the a >= 0 extraction would flip sign
        yaw = -math.pi + 0.02 * k
        q, _ = alloc.step((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw)
        if prev is not None:
            assert qdot(q, prev) > 0.99
        prev = q


def test_free_fall_command_keeps_the_last_attitude():
    alloc = PositionAllocation(VEHICLE, 0.05)
    q1, _ = alloc.step((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    q2, thrust = alloc.step((0.0, 0.0, MG), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    assert thrust == 0.0 and q2 == q1
