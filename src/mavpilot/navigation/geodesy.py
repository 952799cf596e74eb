"""Geodetic <-> local NED conversions about a home origin.

Flat-earth (local tangent plane) with WGS-84 radii of curvature at the
origin: errors stay below a centimetre within a few kilometres of home,
which covers every mission these vehicles fly. Latitude/longitude in
degrees, altitude in metres above mean sea level, NED in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_A_M = 6378137.0  # WGS-84 semi-major axis
_E2 = 6.69437999014e-3  # WGS-84 first eccentricity squared


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """Home: the origin of the local NED frame."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    @property
    def radii_m(self) -> tuple[float, float]:
        """(meridian radius, prime-vertical radius * cos(lat)): metres per radian N and E."""
        lat = math.radians(self.lat_deg)
        s = math.sin(lat)
        den = 1.0 - _E2 * s * s
        r_n = _A_M * (1.0 - _E2) / den ** 1.5
        r_e = _A_M / math.sqrt(den)
        return r_n, r_e * math.cos(lat)


def lla_to_ned(lat_deg: float, lon_deg: float, alt_m: float, origin: GeoOrigin) -> np.ndarray:
    """Local NED position (m) of a geodetic point relative to ``origin``."""
    r_n, r_e = origin.radii_m
    north = math.radians(lat_deg - origin.lat_deg) * r_n
    dlon = (lon_deg - origin.lon_deg + 180.0) % 360.0 - 180.0
    east = math.radians(dlon) * r_e
    return np.array([north, east, origin.alt_m - alt_m])


def ned_to_lla(pos_ned_m, origin: GeoOrigin) -> tuple[float, float, float]:
    """Geodetic (lat_deg, lon_deg, alt_m) of a local NED position."""
    r_n, r_e = origin.radii_m
    lat = origin.lat_deg + math.degrees(float(pos_ned_m[0]) / r_n)
    lon = origin.lon_deg + math.degrees(float(pos_ned_m[1]) / r_e)
    return lat, lon, origin.alt_m - float(pos_ned_m[2])


#: Default home: ArduPilot SITL's CMAC field (Canberra), familiar to SITL users.
DEFAULT_HOME = GeoOrigin(-35.363262, 149.165237, 584.0)
