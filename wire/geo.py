"""Frames and geodesy: body FRD to NED, and the local NED origin on a flat earth.

NED: x north, y east, z down, metres from the origin; yaw psi from north, clockwise seen from
above. Body FRD: forward, starboard, down. MAVLink carries latitude and longitude as integers
in degE7 (degrees * 1e7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3
DEGE7 = 1e7  # MAVLink's integer latitude/longitude: degrees * 1e7


def body_to_ned(psi_rad: float, forward_starboard: np.ndarray) -> np.ndarray:
    """R(psi) of seed eq. (3) on a horizontal vector: [forward, starboard] -> [north, east]."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    a, b = forward_starboard[0], forward_starboard[1]
    return np.array([c * a - s * b, s * a + c * b])


def to_dege7(deg: float) -> int:
    return round(deg * DEGE7)


@dataclass(frozen=True)
class GeoOrigin:
    """The NED origin of the local frame (documented default: off Monterey, CA)."""

    lat_deg: float = 36.8
    lon_deg: float = -121.9
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        # checked where it is made: it goes out as int32 degE7 and mm (GPS_GLOBAL_ORIGIN)
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"origin lat {self.lat_deg:g}, lon {self.lon_deg:g} is off the "
                             "globe (lat -90 .. 90, lon -180 .. 180)")
        if not (math.isfinite(self.alt_m) and abs(self.alt_m) * 1e3 <= 2**31 - 1):
            raise ValueError(f"origin altitude {self.alt_m:g} m: finite, within +-2147483 m "
                             "(int32 mm)")

    def _metres_per_radian(self) -> tuple[float, float]:
        """Flat earth at the origin: (north, east) metres per radian of latitude, longitude,
        from the WGS-84 meridional and prime-vertical radii of curvature."""
        lat0 = math.radians(self.lat_deg)
        s2 = math.sin(lat0) ** 2
        r_meridian = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5
        r_normal = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s2)
        return r_meridian, r_normal * math.cos(lat0)

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        per_rad_north, per_rad_east = self._metres_per_radian()
        dlon = (lon_deg - self.lon_deg + 180.0) % 360.0 - 180.0
        return (math.radians(lat_deg - self.lat_deg) * per_rad_north,
                math.radians(dlon) * per_rad_east)

    def to_global(self, north_m: float, east_m: float) -> tuple[float, float]:
        per_rad_north, per_rad_east = self._metres_per_radian()
        return (self.lat_deg + math.degrees(north_m / per_rad_north),
                self.lon_deg + math.degrees(east_m / per_rad_east))
