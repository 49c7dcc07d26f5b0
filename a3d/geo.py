"""Local NED metres <-> WGS-84 latitude/longitude, as PX4's map projection does it.

PX4 projects with an azimuthal equidistant projection around a reference point (its EKF
origin), on a sphere of the earth's mean radius (``lib/geo/geo.cpp``). The mock autopilot
uses the same, so a ground station's map and the local frame agree to the centimetre over
a route's few kilometres; so do routes drawn on a map (``sim.world.route_import``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6371000.0


@dataclass(frozen=True)
class GeoOrigin:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL of the local frame's z = 0 (the ground: the world is flat)

    def to_global(self, north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of a local NED point."""
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        x, y = north_m / EARTH_RADIUS_M, east_m / EARTH_RADIUS_M
        c = math.hypot(x, y)
        if c < 1e-15:
            return self.lat_deg, self.lon_deg, self.alt_m - down_m
        sin_c, cos_c = math.sin(c), math.cos(c)
        lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
        lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
        return math.degrees(lat), math.degrees(lon), self.alt_m - down_m

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Local NED of a global point."""
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        cos_d_lon = math.cos(lon - lon0)
        arg = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_d_lon
        c = math.acos(max(-1.0, min(1.0, arg)))
        k = c / math.sin(c) if abs(c) > 1e-15 else 1.0
        north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_d_lon)
        east = k * math.cos(lat) * math.sin(lon - lon0)
        return north * EARTH_RADIUS_M, east * EARTH_RADIUS_M, self.alt_m - alt_m
