"""Analytic feedforward: on a trajectory with known derivatives the nominal force, attitude and body rates are
the closed form; without the option (the paper's default) the new reference fields change nothing."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from control_helpers import DT, close

from fcstack.config import load_gains, load_vehicle
from fcstack.control.feedforward import body_rates_from_thrust, heading_rate
from fcstack.control.position import PositionAllocation
from fcstack.control.tlc import TlcController
from fcstack.core.quat import qconj, qmul, quat_from_euler, same_hemisphere
from fcstack.core.types import NavSample, Reference
from fcstack.trajectory import spiral

VEHICLE = dataclasses.replace(load_vehicle(), cdv=0.0)  # no drag: the closed form below is the textbook one
PAPER = load_gains()
FF = dataclasses.replace(PAPER, analytic_reference_derivatives=True)
R_M, V_M_S = 10.6, 1.665
W = V_M_S / R_M


def circle(t: float) -> Reference:
    """Level circle about (0, R) at constant speed, starting at the origin heading north, turning right."""
    th = W * t
    s, c = math.sin(th), math.cos(th)
    return Reference(pos_ned_m=(R_M * s, R_M * (1.0 - c), -5.0), vel_ned_m_s=(V_M_S * c, V_M_S * s, 0.0),
                     acc_ned_m_s2=(-V_M_S * W * s, V_M_S * W * c, 0.0),
                     jerk_ned_m_s3=(-V_M_S * W * W * c, -V_M_S * W * W * s, 0.0))


def closed_form(t: float):
    """Nominal force, attitude, body rates and thrust of the circle: a coordinated right turn.

    Bank phi = atan(V^2 / (R g)) toward the centre, pitch 0, heading W t; the body turns about the vertical at
    W, so omega_body = R^T (0, 0, W) = (0, W sin phi, W cos phi)."""
    g, m = VEHICLE.gravity_m_s2, VEHICLE.mass_kg
    a_c = V_M_S * V_M_S / R_M
    phi = math.atan2(a_c, g)
    th = W * t
    force = (-m * a_c * math.sin(th), m * a_c * math.cos(th), 0.0)
    return force, quat_from_euler(phi, 0.0, th), (0.0, W * math.sin(phi), W * math.cos(phi)), m * math.hypot(g, a_c)


def on_the_circle(t: float) -> NavSample:
    ref = circle(t)
    _, q, omega, _ = closed_form(t)
    return NavSample(round(t * 1000), ref.pos_ned_m, ref.vel_ned_m_s, q, omega)


@pytest.mark.parametrize("structure", ["improved", "traditional"])
def test_circle_nominal_values_are_the_closed_form(structure):
    """Flying exactly on the circle, every nominal value is exact from the first step on (no estimate to settle)."""
    ctrl = TlcController(VEHICLE, FF, 250, structure=structure)
    for k in range(300):
        t = k * DT
        ctrl.step(on_the_circle(t), circle(t), t)
        force, q, omega, thrust = closed_form(t)
        close(ctrl.pos_inner.f_nom, force, 1e-12, f"F_nom at t={t}")
        close(same_hemisphere(ctrl.q_nom, q), q, 1e-12, f"q_nom at t={t}")
        close(ctrl.att_outer.omega_nom, omega, 1e-12, f"omega_nom at t={t}")
        close(ctrl.thrust_n, thrust, 1e-12, f"thrust at t={t}")
        close(ctrl.pos_outer.v_nom, circle(t).vel_ned_m_s, 1e-12)
    # on the nominal path the feedback is zero: the commands are the nominal values
    close(ctrl.att_outer.omega_com, omega, 1e-9)


def test_paper_estimates_lag_where_the_feedforward_does_not():
    """Without the option the same flight has the pseudo-differentiators' lag in the nominal values."""
    ctrl = TlcController(VEHICLE, PAPER, 250)
    for k in range(2500):
        t = k * DT
        ctrl.step(on_the_circle(t), circle(t), t)
    force, _, omega, _ = closed_form(t)
    err_f = np.linalg.norm(np.subtract(ctrl.pos_inner.f_nom, force))
    assert err_f > 1e-3 * np.linalg.norm(force)


def test_new_reference_fields_are_ignored_by_default():
    """Paper gains: nonsense acceleration, jerk and yaw rate in the reference leave every command unchanged."""
    a, b = TlcController(VEHICLE, PAPER, 250), TlcController(VEHICLE, PAPER, 250)
    for k in range(200):
        t = k * DT
        ref = circle(t)
        odd = dataclasses.replace(ref, acc_ned_m_s2=(9.0, -9.0, 3.0), jerk_ned_m_s3=(1.0, 2.0, 3.0), yaw_rate_rad_s=5.0)
        nav = on_the_circle(t)
        assert a.step(nav, ref, t) == b.step(nav, odd, t)


def test_each_missing_derivative_falls_back_to_its_differentiator():
    """Acceleration without jerk: the nominal force is exact, the body rates are estimated (eq. 19 on the
    differentiated attitude), so they lag at first; neither: the force is estimated too."""
    acc_only, bare = TlcController(VEHICLE, FF, 250), TlcController(VEHICLE, FF, 250)
    for k in range(50):
        t = k * DT
        ref = circle(t)
        nav = on_the_circle(t)
        acc_only.step(nav, dataclasses.replace(ref, jerk_ned_m_s3=None), t)
        bare.step(nav, Reference(pos_ned_m=ref.pos_ned_m, vel_ned_m_s=ref.vel_ned_m_s), t)
    force, _, omega, _ = closed_form(t)
    close(acc_only.pos_inner.f_nom, force, 1e-12)
    close(acc_only.pos_outer.v_nom, circle(t).vel_ned_m_s, 1e-12)
    assert np.linalg.norm(np.subtract(acc_only.att_outer.omega_nom, omega)) > 1e-3 * W
    assert np.linalg.norm(np.subtract(bare.pos_inner.f_nom, force)) > 1e-2 * np.linalg.norm(force)
    close(bare.pos_outer.v_nom, circle(t).vel_ned_m_s, 1e-12)  # the velocity is still the reference's


def test_body_rates_match_the_allocations_attitude_differentiated():
    """body_rates_from_thrust against a central difference of the position allocation's own quaternion, on the
    spiral's ramp (changing speed, climb, drag and heading)."""
    vehicle = load_vehicle()
    ref = spiral(10.6, 0.25, 0.2, 10.0)
    m, g, c = vehicle.mass_kg, vehicle.gravity_m_s2, vehicle.cdv
    h = 1e-5

    def attitude(t):
        r = ref(t)
        alloc = PositionAllocation(vehicle, 0.05)
        f = tuple(m * x for x in r.acc_ned_m_s2)
        return alloc.step(f, r.vel_ned_m_s, r.vel_ned_m_s, None)[0]

    for t in (2.0, 4.5, 7.0, 9.5, 30.0):
        r = ref(t)
        v, a, j = r.vel_ned_m_s, r.acc_ned_m_s2, r.jerk_ned_m_s3
        r0 = tuple(m * a[i] + c * v[i] * abs(v[i]) - (m * g if i == 2 else 0.0) for i in range(3))
        r0d = tuple(m * j[i] + 2.0 * c * abs(v[i]) * a[i] for i in range(3))
        yaw = math.atan2(v[1], v[0])
        got = body_rates_from_thrust(r0, r0d, yaw, heading_rate(v, a, 0.05))
        q0, q1 = attitude(t - h), same_hemisphere(attitude(t + h), attitude(t - h))
        dq = qmul(qconj(q0), q1)  # body-frame increment over 2 h
        want = tuple(2.0 * x / (2.0 * h) for x in dq[1:])
        close(got, want, 1e-6, f"t={t}")


def test_heading_rate_is_held_when_slow():
    assert heading_rate((0.01, 0.0, 0.0), (0.0, 1.0, 0.0), 0.05) == 0.0
    close(heading_rate((2.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.05), 0.5)
