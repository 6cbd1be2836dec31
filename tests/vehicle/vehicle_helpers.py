"""A stand-in setpoint generator of ``SetpointGenerator``'s signature, and message builders for the tests."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_gains, load_vehicle
from fcstack.core.types import NavSample, Reference
from fcstack.vehicle.autopilot import Autopilot
from fcstack.vehicle.geo import GeoOrigin
from fcstack.vehicle.params import AutopilotSettings

GCS = (255, 190)
ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)


class StandInGenerator:
    """A critically damped follower (continuous velocity) within the speed limits; enough to drive the modes."""

    WN = 1.5

    def __init__(self, limits: dict, dt_s: float, start: Reference):
        self.limits, self.dt = limits, dt_s
        self.reset(start)

    def reset(self, ref: Reference) -> None:
        self.p, self.v = list(ref.pos_ned_m), list(ref.vel_ned_m_s)
        self.yaw = ref.yaw_rad or 0.0
        self.target, self.kind, self.yaw_target = list(self.p), "pos", self.yaw

    def go_to(self, pos_ned_m, yaw_rad=None) -> None:
        self.kind, self.target = "pos", list(pos_ned_m)
        self.yaw_target = self.yaw if yaw_rad is None else yaw_rad

    def go_velocity(self, vel_ned_m_s, yaw_rad=None) -> None:
        self.kind, self.target = "vel", list(vel_ned_m_s)
        self.yaw_target = self.yaw if yaw_rad is None else yaw_rad

    def step(self) -> Reference:
        w, dt, lim = self.WN, self.dt, self.limits
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            if self.kind == "pos":
                a = w * w * (self.target[i] - self.p[i]) - 2.0 * w * self.v[i]
            else:
                a = 2.0 * w * (self.target[i] - self.v[i])
            amax = lim["acc_xy_m_s2"] if i < 2 else lim["acc_z_m_s2"]
            a = max(-amax, min(amax, a))
            vmax = lim["vel_xy_m_s"] if i < 2 else (lim["vel_z_down_m_s"] if self.v[i] + a * dt > 0 else
                                                    lim["vel_z_up_m_s"])
            self.v[i] = max(-vmax, min(vmax, self.v[i] + a * dt))
            self.p[i] += self.v[i] * dt
            acc[i] = a
        self.yaw += max(-0.01, min(0.01, self.yaw_target - self.yaw))
        return Reference(pos_ned_m=tuple(self.p), vel_ned_m_s=tuple(self.v), yaw_rad=self.yaw,
                         acc_ned_m_s2=tuple(acc), jerk_ned_m_s3=(0.0, 0.0, 0.0), yaw_rate_rad_s=0.0)

    @property
    def at_target(self) -> bool:
        if self.kind == "pos":
            return math.dist(self.p, self.target) < 0.05 and math.hypot(*self.v) < 0.05
        return math.dist(self.v, self.target) < 0.05


def standin(settings: AutopilotSettings, dt_s: float, start: Reference) -> StandInGenerator:
    return StandInGenerator(settings.motion_limits(), dt_s, start)


def make_autopilot(settings: AutopilotSettings | None = None, origin=ORIGIN, **kw) -> Autopilot:
    return Autopilot(load_vehicle(), load_gains(), settings or AutopilotSettings(), 250, origin,
                     generator=standin, **kw)


def nav_at(pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), stamp=0) -> NavSample:
    return NavSample(stamp, tuple(pos), tuple(vel), q, (0.0, 0.0, 0.0))


def ready(ap: Autopilot, now_s: float = 0.0) -> Autopilot:
    """Board seen, navigation fresh, on the ground at the origin."""
    ap.board_ok = True
    ap.observe(nav_at(), now_s)
    return ap


def command(cmd: int, *params: float):
    p = list(params) + [0.0] * (7 - len(params))
    return mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p)


def acks(replies) -> list[int]:
    return [r.result for r in replies if type(r).id == mavlink.MAVLINK_MSG_ID_COMMAND_ACK]


def texts(ap: Autopilot) -> list[str]:
    return [m.text for m in ap.outbox if type(m).id == mavlink.MAVLINK_MSG_ID_STATUSTEXT]


def fly(ap: Autopilot, seconds: float, now0: float, t0: float, follow: bool = True, nav=None):
    """Step the autopilot with a vehicle that follows its reference exactly (``follow``) or sits at ``nav``."""
    dt = ap.dt
    n = round(seconds / dt)
    ref = ap.ref
    for k in range(n):
        t = t0 + k * dt
        if follow:
            r = ref or ap.ref
            sample = nav_at(r.pos_ned_m, r.vel_ned_m_s) if r is not None else ap.nav
        else:
            sample = nav
        ref = ap.reference(sample, t, now0 + k * dt)
    return now0 + n * dt, t0 + n * dt
