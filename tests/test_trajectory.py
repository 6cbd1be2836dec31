"""Reference trajectories: the smoothstep ramp, Case B's spiral, hover and Case A's pitch sine."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fcstack.config import load_scenario, load_trajectory
from fcstack.core.params import Trajectory
from fcstack.trajectory import hover, make_reference, pitch_sine, smoothstep, smoothstep_integral, spiral


def test_smoothstep_ends_and_middle():
    assert smoothstep(-1.0) == 0.0 and smoothstep(0.0) == 0.0
    assert smoothstep(1.0) == 1.0 and smoothstep(3.0) == 1.0
    assert smoothstep(0.5) == 0.5


@given(st.floats(0.0, 1.0))
def test_smoothstep_is_c2_with_the_quintic_form(u):
    assert smoothstep(u) == pytest.approx(6 * u ** 5 - 15 * u ** 4 + 10 * u ** 3, abs=1e-14)
    assert 0.0 <= smoothstep(u) <= 1.0


def test_smoothstep_first_and_second_derivatives_vanish_at_the_ends():
    h = 1e-5  # a linear ramp would give d1 ~ 0.5 and d2 ~ 1 / h here
    for u in (0.0, 1.0):
        d1 = (smoothstep(u + h) - smoothstep(u - h)) / (2 * h)
        d2 = (smoothstep(u + h) - 2 * smoothstep(u) + smoothstep(u - h)) / (h * h)
        assert abs(d1) < 1e-8 and abs(d2) < 1e-3


@given(st.floats(-0.5, 2.5))
def test_smoothstep_integral_is_the_integral(u):
    h = 1e-5
    assert (smoothstep_integral(u + h) - smoothstep_integral(u - h)) / (2 * h) == pytest.approx(
        smoothstep(u), abs=1e-8)
    assert smoothstep_integral(1.0) == 0.5
    assert smoothstep_integral(u) >= 0.0


def test_spiral_starts_at_rest_at_the_origin():
    ref = spiral(10.6, 0.25, 0.2, 10.0)(0.0)
    assert ref.pos_ned_m == (0.0, 0.0, 0.0)
    assert ref.vel_ned_m_s == (0.0, 0.0, 0.0)
    assert ref.yaw_rad is None and ref.euler_rad is None


@given(st.floats(0.0, 60.0))
def test_spiral_velocity_is_the_derivative_of_position(t):
    f = spiral(10.6, 0.25, 0.2, 10.0)
    h = 1e-5
    a, b, r = f(t + h).pos_ned_m, f(max(0.0, t - h)).pos_ned_m, f(t)
    dt = t + h - max(0.0, t - h)
    for k in range(3):
        assert (a[k] - b[k]) / dt == pytest.approx(r.vel_ned_m_s[k], abs=1e-6)


@given(st.floats(10.0, 200.0))
def test_spiral_after_the_ramp_is_a_climbing_circle(t):
    radius, rate, climb, ramp = 10.6, 0.25, 0.2, 10.0
    r = spiral(radius, rate, climb, ramp)(t)
    x, y, z = r.pos_ned_m
    assert math.hypot(x, y - radius) == pytest.approx(radius, abs=1e-9)  # circle about (0, R) in NED
    assert math.hypot(r.vel_ned_m_s[0], r.vel_ned_m_s[1]) == pytest.approx(radius * rate, rel=1e-12)
    assert r.vel_ned_m_s[2] == pytest.approx(-climb, rel=1e-12)  # climbing: NED z decreases
    assert z == pytest.approx(-climb * (t - ramp / 2), rel=1e-12)


def test_hover_and_pitch_sine():
    r = hover((1.0, 2.0, -3.0), 0.5)(42.0)
    assert (r.pos_ned_m, r.vel_ned_m_s, r.yaw_rad) == ((1.0, 2.0, -3.0), (0.0, 0.0, 0.0), 0.5)
    f = pitch_sine(math.pi / 2, 0.2, 0.8, 28.0)
    assert f(0.0).euler_rad == (0.0, math.pi / 2, 0.0)
    assert f(2.0).euler_rad[1] == pytest.approx(math.pi / 2 + 0.2 * math.sin(1.6), abs=1e-15)
    assert f(2.0).thrust_n == 28.0


def test_make_reference_from_the_scenarios():
    a = make_reference(load_scenario("case-a").trajectory)(math.pi / 1.6)
    assert a.euler_rad[1] == pytest.approx(math.pi / 2 + 0.2, abs=1e-12)
    b = make_reference(load_scenario("case-b").trajectory)(30.0)
    assert b.pos_ned_m == spiral(10.6, 0.25, 0.2, 10.0)(30.0).pos_ned_m
    h = make_reference(load_trajectory("hover"))(5.0)
    assert h.pos_ned_m == (0.0, 0.0, 0.0) and h.yaw_rad == 0.0
    with pytest.raises(ValueError, match="unknown trajectory kind"):
        make_reference(Trajectory(kind="figure-eight"))
