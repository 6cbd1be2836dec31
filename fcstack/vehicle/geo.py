"""The geodetic origin of the local NED frame and the conversions through it (local tangent plane).

Missions and ground-station maps speak latitude, longitude and altitude; the controller flies NED
metres from the origin. Over a vehicle's range (kilometres) the tangent plane on the WGS-84 ellipsoid's
local radii is exact to centimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcstack.core.types import Vec3

_A_M = 6378137.0  # WGS-84
_E2 = 6.69437999014e-3


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL

    def _radii(self) -> tuple[float, float]:
        s = math.sin(math.radians(self.lat_deg))
        w = math.sqrt(1.0 - _E2 * s * s)
        north = _A_M * (1.0 - _E2) / (w * w * w)  # meridian radius
        east = _A_M / w * math.cos(math.radians(self.lat_deg))
        return north, east

    def ned_from_global(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        """NED metres of a point at ``alt_m`` AMSL."""
        rn, re = self._radii()
        dlon = (lon_deg - self.lon_deg + 180.0) % 360.0 - 180.0
        return (math.radians(lat_deg - self.lat_deg) * rn, math.radians(dlon) * re, self.alt_m - alt_m)

    def global_from_ned(self, pos_ned_m: Vec3) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of a NED point."""
        rn, re = self._radii()
        lon = self.lon_deg + math.degrees(pos_ned_m[1] / re) if re > 0.0 else self.lon_deg
        return (self.lat_deg + math.degrees(pos_ned_m[0] / rn), (lon + 180.0) % 360.0 - 180.0,
                self.alt_m - pos_ned_m[2])
