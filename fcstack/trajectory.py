"""Reference trajectories: a function of time (s since the arm) to a ``Reference``."""

from __future__ import annotations

import math
from collections.abc import Callable

from fcstack.core.params import Trajectory
from fcstack.core.types import Reference


def smoothstep(u: float) -> float:
    """C2 smoothstep s(u) = u^3 (10 - 15 u + 6 u^2) on [0, 1]."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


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
    heading north, at rest.
    """

    def ref(t: float) -> Reference:
        u = t / ramp_s
        th = rate_rad_s * ramp_s * smoothstep_integral(u)
        th_dot = rate_rad_s * smoothstep(u)
        z = -climb_m_s * ramp_s * smoothstep_integral(u)
        vz = -climb_m_s * smoothstep(u)
        st, ct = math.sin(th), math.cos(th)
        return Reference(
            pos_ned_m=(radius_m * st, radius_m * (1.0 - ct), z),
            vel_ned_m_s=(radius_m * ct * th_dot, radius_m * st * th_dot, vz),
        )

    return ref


def hover(pos_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> Callable[[float], Reference]:
    r = Reference(pos_ned_m=tuple(pos_ned_m), vel_ned_m_s=(0.0, 0.0, 0.0), yaw_rad=yaw_rad)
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
