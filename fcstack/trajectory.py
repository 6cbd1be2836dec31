"""Reference trajectories: a function of time (s since the arm) to a ``Reference``."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from fcstack.core.params import Trajectory
from fcstack.core.types import Reference


def smoothstep(u: float) -> float:
    """C2 smoothstep s(u) = u^3 (10 - 15 u + 6 u^2) on [0, 1]."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def smoothstep_derivatives(u: float) -> tuple[float, float]:
    """(s'(u), s''(u)): 30 u^2 (1 - u)^2 and 60 u (1 - u) (1 - 2 u), zero outside (0, 1)."""
    if u <= 0.0 or u >= 1.0:
        return 0.0, 0.0
    w = 1.0 - u
    return 30.0 * u * u * w * w, 60.0 * u * w * (1.0 - 2.0 * u)


def smoothstep_integral(u: float) -> float:
    """Integral of s from 0 to u: u^4 (5/2 - 3 u + u^2), and 1/2 + (u - 1) past u = 1."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 0.5 + (u - 1.0)
    return u ** 4 * (2.5 - 3.0 * u + u * u)


def spiral(radius_m: float, rate_rad_s: float, climb_m_s: float, ramp_s: float) -> Callable[[float], Reference]:
    """Case B's spiral: a horizontal circle about (0, R) in NED, climbing, both rates ramped in by s(t/ramp).

    x = R sin(th), y = R (1 - cos(th)), z = -climb integral; th' = rate s(t/ramp). Starts at the origin
    heading north, at rest. Velocity, acceleration and jerk are the exact derivatives.
    """

    def ref(t: float) -> Reference:
        u = t / ramp_s
        s = smoothstep(u)
        ds, dds = smoothstep_derivatives(u)
        th = rate_rad_s * ramp_s * smoothstep_integral(u)
        w1 = rate_rad_s * s  # first, second and third derivatives of th
        w2 = rate_rad_s * ds / ramp_s
        w3 = rate_rad_s * dds / (ramp_s * ramp_s)
        st, ct = math.sin(th), math.cos(th)
        r = radius_m
        return Reference(
            pos_ned_m=(r * st, r * (1.0 - ct), -climb_m_s * ramp_s * smoothstep_integral(u)),
            vel_ned_m_s=(r * ct * w1, r * st * w1, -climb_m_s * s),
            acc_ned_m_s2=(r * (ct * w2 - st * w1 * w1), r * (st * w2 + ct * w1 * w1), -climb_m_s * ds / ramp_s),
            jerk_ned_m_s3=(r * (ct * w3 - 3.0 * st * w1 * w2 - ct * w1 ** 3),
                           r * (st * w3 + 3.0 * ct * w1 * w2 - st * w1 ** 3),
                           -climb_m_s * dds / (ramp_s * ramp_s)),
        )

    return ref


def hover(pos_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> Callable[[float], Reference]:
    r = Reference(pos_ned_m=tuple(pos_ned_m), vel_ned_m_s=(0.0, 0.0, 0.0), yaw_rad=yaw_rad,
                  acc_ned_m_s2=(0.0, 0.0, 0.0), jerk_ned_m_s3=(0.0, 0.0, 0.0), yaw_rate_rad_s=0.0)
    return lambda t: r


def pitch_sine(pitch_offset_rad: float, amplitude_rad: float, frequency_rad_s: float, thrust_n: float):
    """Case A: roll = yaw = 0, pitch = offset + amplitude sin(frequency t), constant thrust."""

    def ref(t: float) -> Reference:
        return Reference(
            euler_rad=(0.0, pitch_offset_rad + amplitude_rad * math.sin(frequency_rad_s * t), 0.0),
            thrust_n=thrust_n,
        )

    return ref


def _spline_reference(spline, t_end: float, yaw_rad: float | None, acc=None) -> Callable[[float], Reference]:
    """Position and its first three derivatives from a cubic spline in time; held at the last point after
    ``t_end`` (and at the first before 0). ``acc``: a spline of given accelerations to use instead of the
    position spline's own second derivative."""
    d1, d2, d3 = spline.derivative(1), spline.derivative(2), spline.derivative(3)
    a_of = acc if acc is not None else d2
    zero = (0.0, 0.0, 0.0)

    def vec(f, t: float) -> tuple[float, float, float]:
        v = f(t)
        return (float(v[0]), float(v[1]), float(v[2]))

    def ref(t: float) -> Reference:
        if t <= 0.0 or t >= t_end:
            end = 0.0 if t <= 0.0 else t_end
            return Reference(pos_ned_m=vec(spline, end), vel_ned_m_s=zero, yaw_rad=yaw_rad, acc_ned_m_s2=zero,
                             jerk_ned_m_s3=zero, yaw_rate_rad_s=None if yaw_rad is None else 0.0)
        return Reference(pos_ned_m=vec(spline, t), vel_ned_m_s=vec(d1, t), yaw_rad=yaw_rad,
                         acc_ned_m_s2=vec(a_of, t), jerk_ned_m_s3=vec(d3, t),
                         yaw_rate_rad_s=None if yaw_rad is None else 0.0)

    return ref


def waypoints(points_ned_m, speed_m_s: float, yaw_rad: float | None = None) -> Callable[[float], Reference]:
    """Through the points in turn, each leg a C2 minimum-jerk profile s(u) = 10u^3 - 15u^4 + 6u^5 that
    leaves and reaches its points at rest, timed so the speed peaks at ``speed_m_s`` (15/8 of the leg's
    mean): no overshoot, continuous velocity, acceleration and jerk; then holds the last point.
    ``yaw_rad`` None: face the direction of travel (eq. 60)."""
    pts = [tuple(float(c) for c in p) for p in points_ned_m]
    legs = []  # (t_start, duration, start, delta)
    t0 = 0.0
    for a, b in zip(pts, pts[1:]):
        delta = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
        duration = 1.875 * math.sqrt(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2) / speed_m_s
        legs.append((t0, duration, a, delta))
        t0 += duration
    t_end = t0
    zero = (0.0, 0.0, 0.0)
    yaw_rate = None if yaw_rad is None else 0.0

    def ref(t: float) -> Reference:
        if t >= t_end:
            return Reference(pos_ned_m=pts[-1], vel_ned_m_s=zero, yaw_rad=yaw_rad, acc_ned_m_s2=zero,
                             jerk_ned_m_s3=zero, yaw_rate_rad_s=yaw_rate)
        t = max(t, 0.0)
        start, duration, a, d = next(leg for leg in legs if t < leg[0] + leg[1])
        u = (t - start) / duration
        s0 = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        s1 = 30.0 * u * u * (1.0 - u) * (1.0 - u) / duration
        s2 = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u * u) / duration ** 2
        s3 = 60.0 * (1.0 - 6.0 * u + 6.0 * u * u) / duration ** 3
        return Reference(pos_ned_m=(a[0] + d[0] * s0, a[1] + d[1] * s0, a[2] + d[2] * s0),
                         vel_ned_m_s=(d[0] * s1, d[1] * s1, d[2] * s1), yaw_rad=yaw_rad,
                         acc_ned_m_s2=(d[0] * s2, d[1] * s2, d[2] * s2),
                         jerk_ned_m_s3=(d[0] * s3, d[1] * s3, d[2] * s3), yaw_rate_rad_s=yaw_rate)

    return ref


def sampled(t_s, pos_ned_m, vel_ned_m_s=None, acc_ned_m_s2=None) -> Callable[[float], Reference]:
    """A trajectory given as samples (a CSV file): a cubic spline through the positions, through the
    given velocities too when there are some (Hermite), and the given accelerations when there are some."""
    t = np.asarray(t_s, dtype=float)
    p = np.asarray(pos_ned_m, dtype=float)
    if vel_ned_m_s is not None:
        spline = CubicHermiteSpline(t, p, np.asarray(vel_ned_m_s, dtype=float))
    else:
        spline = CubicSpline(t, p, bc_type="not-a-knot" if len(t) > 3 else "natural")
    acc = None
    if acc_ned_m_s2 is not None:
        acc = CubicSpline(t, np.asarray(acc_ned_m_s2, dtype=float), bc_type="natural")
    return _spline_reference(spline, float(t[-1]), None, acc)


def make_reference(tr: Trajectory) -> Callable[[float], Reference]:
    p = tr.params
    if tr.kind == "spiral":
        return spiral(p["radius_m"], p["rate_rad_s"], p["climb_m_s"], p["ramp_s"])
    if tr.kind == "hover":
        return hover(p["pos_ned_m"], p["yaw_rad"])
    if tr.kind == "pitch-sine":
        return pitch_sine(p["pitch_offset_rad"], p["amplitude_rad"], p["frequency_rad_s"], p["thrust_n"])
    if tr.kind == "waypoints":
        return waypoints(p["points_ned_m"], p["speed_m_s"], p.get("yaw_rad"))
    if tr.kind == "csv":
        return sampled(p["t_s"], p["pos_ned_m"], p.get("vel_ned_m_s"), p.get("acc_ned_m_s2"))
    raise ValueError(f"unknown trajectory kind {tr.kind!r}")
