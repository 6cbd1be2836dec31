"""The jerk-limited setpoint generator: no steps reach the controller, limits hold, targets are reached,
retargets are smooth, yaw turns the short way and stays wrapped."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fcstack.config import load_vehicle
from fcstack.core.params import MotionLimits
from fcstack.core.types import Reference
from fcstack.vehicle.setpoint import SetpointGenerator, wrap_pi

DT = 0.004
LIM = load_vehicle().motion
REL = 1e-9  # floating-point slack on a bound
# A retarget under way can pass the horizontal speed limit by a hair (2.5e-4 at worst in 1200 random
# ones); a velocity target asked while accelerating in another direction, by more (8 % at worst in 600).
RETARGET_SPEED_SLACK = 1e-3
VELOCITY_TARGET_SPEED_SLACK = 0.1
coord = st.floats(-40.0, 40.0, allow_nan=False)
point = st.tuples(coord, coord, st.floats(-20.0, 5.0, allow_nan=False))
yaw = st.floats(-math.pi, math.pi, allow_nan=False)


def fly(gen: SetpointGenerator, max_steps: int = 20000, stop_at_target: bool = True) -> list[Reference]:
    refs = [gen.reference]
    for _ in range(max_steps):
        refs.append(gen.step())
        if stop_at_target and gen.at_target:
            break
    return refs


def assert_continuous(refs: list[Reference], lim: MotionLimits = LIM) -> None:
    """Consecutive references differ as one period of a jerk-bounded motion does: acceleration by at most
    jerk dt, velocity by the integral of the acceleration, position by that of the velocity."""
    for r0, r1 in zip(refs, refs[1:]):
        for i in range(3):
            a0, a1 = r0.acc_ned_m_s2[i], r1.acc_ned_m_s2[i]
            assert abs(a1 - a0) <= lim.jerk_m_s3 * DT * (1 + REL) + 1e-12
            dv = r1.vel_ned_m_s[i] - r0.vel_ned_m_s[i]
            assert abs(dv - 0.5 * (a0 + a1) * DT) <= lim.jerk_m_s3 * DT * DT + 1e-12
            dp = r1.pos_ned_m[i] - r0.pos_ned_m[i]
            v0, v1 = r0.vel_ned_m_s[i], r1.vel_ned_m_s[i]
            assert abs(dp - 0.5 * (v0 + v1) * DT) <= lim.jerk_m_s3 * DT ** 3 + 1e-12
        assert abs(wrap_pi(r1.yaw_rad - r0.yaw_rad)) <= lim.yaw_rate_rad_s * DT * (1 + REL)


def assert_within_limits(refs: list[Reference], lim: MotionLimits = LIM, speed_slack: float = REL) -> None:
    slack = REL
    for r in refs:
        v, a, j = r.vel_ned_m_s, r.acc_ned_m_s2, r.jerk_ned_m_s3
        assert math.hypot(v[0], v[1]) <= lim.vel_xy_m_s * (1 + speed_slack)
        assert -lim.vel_z_up_m_s * (1 + slack) <= v[2] <= lim.vel_z_down_m_s * (1 + slack)
        assert math.hypot(a[0], a[1]) <= lim.acc_xy_m_s2 * (1 + slack)
        assert abs(a[2]) <= lim.acc_z_m_s2 * (1 + slack)
        assert math.hypot(j[0], j[1]) <= lim.jerk_m_s3 * (1 + slack) and abs(j[2]) <= lim.jerk_m_s3 * (1 + slack)
        assert abs(r.yaw_rate_rad_s) <= lim.yaw_rate_rad_s * (1 + slack)
        assert -math.pi < r.yaw_rad <= math.pi


def at_rest_at(r: Reference, p) -> None:
    assert r.pos_ned_m == pytest.approx(p, abs=1e-8)  # ruckig's own precision
    assert r.vel_ned_m_s == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert r.acc_ned_m_s2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


@settings(max_examples=15)
@given(start=point, target=point, yaw0=yaw, yaw1=yaw)
@example(start=(0.0, 0.0, 0.0), target=(0.0, 0.0, 0.0), yaw0=0.0, yaw1=-3.1415926535897927)
def test_a_step_in_the_target_reaches_the_controller_smooth_within_limits_and_arrives(start, target, yaw0, yaw1):
    gen = SetpointGenerator(LIM, DT, Reference(pos_ned_m=start, yaw_rad=yaw0))
    gen.go_to(target, yaw1)
    refs = fly(gen)
    assert gen.at_target
    assert_continuous(refs)
    assert_within_limits(refs)
    at_rest_at(refs[-1], target)
    assert abs(wrap_pi(refs[-1].yaw_rad - yaw1)) <= 1e-9  # the same heading: -pi + 4e-16 may arrive as pi
    # The first period after the step moves no more than a jerk-limited start can: j dt^3 / 6 per axis.
    for i in range(3):
        assert abs(refs[1].pos_ned_m[i] - start[i]) <= LIM.jerk_m_s3 * DT ** 3 / 6 * (1 + 1e-6)
    # Time-optimal-ish: no slower than a straight line at half the speed limit plus the ramps.
    dist = math.dist(start[:2], target[:2])
    assert (len(refs) - 1) * DT <= 2 * dist / LIM.vel_xy_m_s + 2 * abs(target[2] - start[2]) / min(
        LIM.vel_z_up_m_s, LIM.vel_z_down_m_s) + 10.0


def test_a_move_from_rest_runs_on_the_straight_line_at_the_speed_limit():
    gen = SetpointGenerator(LIM, DT, Reference())
    gen.go_to((30.0, 40.0, 0.0))
    refs = fly(gen)
    for r in refs:  # every point on the line from the origin to (30, 40): cross product 0
        assert abs(r.pos_ned_m[0] * 40.0 - r.pos_ned_m[1] * 30.0) <= 1e-6
    peak = max(math.hypot(*r.vel_ned_m_s[:2]) for r in refs)
    assert peak == pytest.approx(LIM.vel_xy_m_s, rel=1e-6)  # 50 m is long enough to cruise


@settings(max_examples=15)
@given(first=point, second=point, when=st.integers(1, 1500), yaw1=yaw, yaw2=yaw)
@example(first=(10.0, 8.0, 0.0), second=(10.0, 8.0, 0.0), when=632, yaw1=0.0, yaw2=0.0)  # cruising on the limit
def test_retargeting_mid_motion_is_smooth_and_reaches_the_new_target(first, second, when, yaw1, yaw2):
    gen = SetpointGenerator(LIM, DT, Reference())
    gen.go_to(first, yaw1)
    refs = [gen.reference] + [gen.step() for _ in range(when)]
    gen.go_to(second, yaw2)
    refs += fly(gen)[1:]
    assert gen.at_target
    assert_continuous(refs)
    # ruckig's limits are per axis: an axis that must brake from outside the new move's share gets most of
    # the jerk and the other only what the norm leaves it, so the norms hold (the speed to a hair).
    assert_within_limits(refs, speed_slack=RETARGET_SPEED_SLACK)
    at_rest_at(refs[-1], second)


def test_a_velocity_target_is_reached_cut_to_the_limits_and_held_then_a_point_stops_it():
    gen = SetpointGenerator(LIM, DT, Reference())
    gen.go_velocity((20.0, 0.0, -10.0))  # beyond both limits: cut to 5 m/s north, 3 m/s up
    refs = fly(gen)
    assert gen.at_target
    assert refs[-1].vel_ned_m_s == pytest.approx((LIM.vel_xy_m_s, 0.0, -LIM.vel_z_up_m_s), abs=1e-9)
    p0 = refs[-1].pos_ned_m
    cruise = [gen.step() for _ in range(250)]  # one second at the target velocity
    assert cruise[-1].pos_ned_m == pytest.approx((p0[0] + 5.0, p0[1], p0[2] - 3.0), abs=1e-9)
    assert cruise[-1].acc_ned_m_s2 == (0.0, 0.0, 0.0) and gen.at_target
    gen.go_to((0.0, 0.0, -1.0))
    back = fly(gen)
    assert_continuous(refs + cruise + back[1:])
    assert_within_limits(refs + cruise + back, speed_slack=RETARGET_SPEED_SLACK)
    at_rest_at(back[-1], (0.0, 0.0, -1.0))


def test_yaw_turns_the_short_way_across_pi_and_stays_wrapped():
    gen = SetpointGenerator(LIM, DT, Reference(yaw_rad=3.0))
    gen.go_to((0.0, 0.0, 0.0), -3.0)  # 0.283 rad through +pi, not 6 rad back through 0
    refs = fly(gen)
    assert refs[-1].yaw_rad == pytest.approx(-3.0, abs=1e-9)
    assert all(r.yaw_rate_rad_s >= 0.0 for r in refs)
    assert all(abs(r.yaw_rad) >= 3.0 - 1e-9 for r in refs)
    turned = sum(wrap_pi(b.yaw_rad - a.yaw_rad) for a, b in zip(refs, refs[1:]))
    assert turned == pytest.approx(2 * math.pi - 6.0, abs=1e-9)
    assert_continuous(refs)
    assert_within_limits(refs)


def test_many_turns_keep_the_yaw_wrapped_and_the_target_exact():
    gen = SetpointGenerator(LIM, DT, Reference())
    for k in range(12):  # 12 quarter turns the same way: three whole turns
        gen.go_to((0.0, 0.0, 0.0), wrap_pi((k + 1) * math.pi / 2))
        refs = fly(gen)
        assert refs[-1].yaw_rad == pytest.approx(wrap_pi((k + 1) * math.pi / 2), abs=1e-9)
        assert all(r.yaw_rate_rad_s >= 0.0 for r in refs)
    assert_within_limits(refs)


def test_reset_starts_from_a_moving_state_and_brakes_to_rest_without_a_step():
    moving = Reference(pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(3.0, -2.0, 1.0), acc_ned_m_s2=(1.0, 0.5, -0.5),
                       yaw_rad=1.0)
    gen = SetpointGenerator(LIM, DT, Reference())
    gen.reset(moving)
    refs = fly(gen)
    assert gen.at_target
    assert refs[0].pos_ned_m == moving.pos_ned_m and refs[0].vel_ned_m_s == moving.vel_ned_m_s
    assert_continuous(refs)
    assert refs[-1].vel_ned_m_s == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert refs[-1].yaw_rad == 1.0
    # It stops ahead of where it started, along its velocity: it brakes, it does not come back.
    assert refs[-1].pos_ned_m[0] > 1.0 and refs[-1].pos_ned_m[1] < 2.0


def test_at_rest_the_same_reference_is_handed_out_and_nothing_moves():
    gen = SetpointGenerator(LIM, DT, Reference(pos_ned_m=(1.0, 1.0, -1.0), yaw_rad=0.5))
    fly(gen)
    r = gen.step()
    assert gen.step() is r and r.pos_ned_m == (1.0, 1.0, -1.0) and r.yaw_rad == 0.5


def test_non_finite_targets_are_refused_and_change_nothing():
    gen = SetpointGenerator(LIM, DT, Reference())
    gen.go_to((1.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        gen.go_to((math.nan, 0.0, 0.0))
    with pytest.raises(ValueError):
        gen.go_velocity((0.0, math.inf, 0.0))
    with pytest.raises(ValueError):
        gen.go_to((0.0, 0.0, 0.0), math.nan)
    at_rest_at(fly(gen)[-1], (1.0, 0.0, 0.0))


@settings(max_examples=15)
@given(first=point, when=st.integers(1, 1500), vel=st.tuples(st.floats(-9.0, 9.0), st.floats(-9.0, 9.0),
                                                             st.floats(-4.0, 4.0)))
def test_a_velocity_target_under_way_is_smooth_and_reached(first, when, vel):
    gen = SetpointGenerator(LIM, DT, Reference())
    gen.go_to(first)
    refs = [gen.reference] + [gen.step() for _ in range(when)]
    gen.go_velocity(vel)
    refs += fly(gen)[1:]
    assert gen.at_target
    assert_continuous(refs)
    assert_within_limits(refs, speed_slack=VELOCITY_TARGET_SPEED_SLACK)
    h = math.hypot(vel[0], vel[1])
    cut = min(1.0, LIM.vel_xy_m_s / h) if h > 0 else 1.0
    want = (vel[0] * cut, vel[1] * cut, min(max(vel[2], -LIM.vel_z_up_m_s), LIM.vel_z_down_m_s))
    assert refs[-1].vel_ned_m_s == pytest.approx(want, abs=1e-8)
