"""What telemetry shows of the vehicle: one frozen snapshot, taken when asked."""

from __future__ import annotations

from dataclasses import dataclass, field

from fcstack.core.types import NavSample, Reference, Vec3, Vec4
from fcstack.vehicle.geo import GeoOrigin
from fcstack.vehicle.modes import Mode


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    armed: bool
    mode: Mode
    custom_mode: int
    base_mode: int
    landed_state: int  # MAV_LANDED_STATE
    nav: NavSample | None  # the latest sample
    nav_ok: bool
    board_ok: bool
    reference: Reference | None  # the last control step's
    origin: GeoOrigin | None
    home_ned_m: Vec3 | None
    rotor_rad_s: Vec4
    mission_current: int
    mission_count: int
    sim_time_s: float
    errors: dict = field(default_factory=dict)  # counters of refused input, by kind
    param_count: int = 0
