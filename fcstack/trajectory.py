"""Reference trajectories: a function of time (s since the arm) to a ``Reference``."""

from __future__ import annotations

import math
from collections.abc import Callable

from fcstack.params import Trajectory
from fcstack.types import Reference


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


def make_reference(tr: Trajectory) -> Callable[[float], Reference]:
    p = tr.params
    if tr.kind == "spiral":
        return spiral(p["radius_m"], p["rate_rad_s"], p["climb_m_s"], p["ramp_s"])
    if tr.kind == "hover":
        return hover(p["pos_ned_m"], p["yaw_rad"])
    if tr.kind == "pitch-sine":
        return pitch_sine(p["pitch_offset_rad"], p["amplitude_rad"], p["frequency_rad_s"], p["thrust_n"])
    raise ValueError(f"unknown trajectory kind {tr.kind!r}")
