"""The flight's geodetic origin and local NED metres as latitude, longitude and altitude (for maps).

A local tangent plane on a spherical earth: over the few kilometres a companion flies, its error is
centimetres, and every ground station converts the same way back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcstack.core.types import Vec3

EARTH_RADIUS_M = 6371008.8  # mean radius (IUGG)


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """Where NED (0, 0, 0) is: WGS-84 latitude and longitude in degrees, altitude above mean sea level in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -90.0 < self.lat_deg < 90.0):
            raise ValueError(f"latitude {self.lat_deg} must be within -90..90 degrees (poles excluded)")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"longitude {self.lon_deg} must be within -180..180 degrees")
        if not (math.isfinite(self.alt_m) and -500.0 <= self.alt_m <= 10000.0):
            raise ValueError(f"altitude {self.alt_m} m must be within -500..10000 m")


def parse_origin(text: str) -> GeoOrigin:
    """``LAT,LON,ALT`` (degrees, degrees, metres AMSL); ``ValueError`` with a one-line reason."""
    parts = text.split(",")
    if len(parts) != 3:
        raise ValueError(f"{text!r}: expected LAT,LON,ALT (degrees, degrees, metres above sea level)")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"{text!r}: LAT,LON,ALT must be numbers") from None
    return GeoOrigin(lat, lon, alt)


def ned_to_geodetic(origin: GeoOrigin, pos_ned_m: Vec3) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m AMSL) of a point ``pos_ned_m`` metres from the origin."""
    lat = origin.lat_deg + math.degrees(pos_ned_m[0] / EARTH_RADIUS_M)
    lon = origin.lon_deg + math.degrees(pos_ned_m[1] / (EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg))))
    return lat, lon, origin.alt_m - pos_ned_m[2]


def geodetic_to_ned(origin: GeoOrigin, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
    """The inverse of ``ned_to_geodetic``."""
    n = math.radians(lat_deg - origin.lat_deg) * EARTH_RADIUS_M
    e = math.radians(lon_deg - origin.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg))
    return n, e, origin.alt_m - alt_m
