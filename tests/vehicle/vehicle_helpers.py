"""Autopilots, navigation samples and messages for the vehicle tests."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_gains, load_vehicle
from fcstack.core.types import NavSample
from fcstack.vehicle.autopilot import Autopilot
from fcstack.vehicle.geo import GeoOrigin
from fcstack.vehicle.params import AutopilotSettings

GCS = (255, 190)
ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)


def make_autopilot(settings: AutopilotSettings | None = None, origin=ORIGIN, **kw) -> Autopilot:
    vehicle = load_vehicle()
    return Autopilot(vehicle, load_gains(), settings or AutopilotSettings.for_vehicle(vehicle), 250, origin, **kw)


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
    """The STATUSTEXTs in the outbox, chunks joined back into whole texts."""
    out, parts = [], []
    for m in ap.outbox:
        if type(m).id != mavlink.MAVLINK_MSG_ID_STATUSTEXT:
            continue
        parts.append(m.text)
        if m.id == 0 or len(m.text.encode()) < 50:
            out.append("".join(parts))
            parts = []
    return out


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
