"""Mars geodetic coordinates and the local ENU tangent plane around home.

Geodetic positions are on the IAU Mars sphere (radius 3,389.5 km; planetocentric latitude,
east-positive longitude, altitude above the sphere). The local frame is the ENU tangent plane at
home (x east, y north, z up, origin at home), the world frame of the cores. The conversion goes
through Mars-centred Mars-fixed Cartesian coordinates (the ECEF analogue) on the sphere, so it
is exact at any distance, not a flat-Earth approximation.

MAVLink carries latitude and longitude as int32 degE7 (degrees x 1e7); ``to_degE7`` and
``from_degE7`` convert and range-check them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from sim_bridge.common.state import Vec3

MARS_RADIUS_M = 3_389_500.0  # IAU mean radius of the Mars sphere (ARCHITECTURE.md)

LAT_LIMIT_DEG = 90.0
LON_LIMIT_DEG = 180.0

DEGE7_PER_DEG = 10_000_000  # MAVLink int32 latitude/longitude units per degree

AngleKind = Literal["lat", "lon"]


def _limit_deg(kind: AngleKind) -> float:
    if kind == "lat":
        return LAT_LIMIT_DEG
    if kind == "lon":
        return LON_LIMIT_DEG
    raise ValueError(f"angle kind must be 'lat' or 'lon', not {kind!r}")


def _check_deg(deg: float, kind: AngleKind) -> None:
    limit = _limit_deg(kind)
    if not math.isfinite(deg):
        raise ValueError(f"{kind} must be finite, got {deg!r}")
    if abs(deg) > limit:
        raise ValueError(f"{kind} {deg!r} deg is outside [-{limit:g}, {limit:g}] deg")


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """A point on Mars: latitude and longitude in degrees (north, east positive) and altitude
    in metres above the IAU sphere. Raises ValueError for out-of-range or non-finite values."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        _check_deg(self.lat_deg, "lat")
        _check_deg(self.lon_deg, "lon")
        if not math.isfinite(self.alt_m):
            raise ValueError(f"alt_m must be finite, got {self.alt_m!r}")


JEZERO_HOME = GeoPoint(lat_deg=18.4447, lon_deg=77.4508, alt_m=0.0)


def to_degE7(deg: float, *, kind: AngleKind) -> int:
    """Degrees to MAVLink degE7 (int, degrees x 1e7, rounded to nearest).

    ``kind`` selects the range check: |lat| <= 90, |lon| <= 180. Raises ValueError outside it
    or for non-finite input.
    """
    _check_deg(deg, kind)
    return round(deg * DEGE7_PER_DEG)


def from_degE7(value: int, *, kind: AngleKind) -> float:
    """MAVLink degE7 (int) to degrees. Raises ValueError outside the range of ``kind``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"degE7 {kind} must be an int, got {value!r}")
    limit = _limit_deg(kind)
    if abs(value) > limit * DEGE7_PER_DEG:
        raise ValueError(f"{kind} {value} degE7 is outside [-{limit:g}, {limit:g}] deg")
    return value / DEGE7_PER_DEG


def _geo_to_mcmf(point: GeoPoint) -> Vec3:
    """Mars-centred Mars-fixed Cartesian position (m) of ``point`` on the sphere."""
    lat = math.radians(point.lat_deg)
    lon = math.radians(point.lon_deg)
    r = MARS_RADIUS_M + point.alt_m
    return (
        r * math.cos(lat) * math.cos(lon),
        r * math.cos(lat) * math.sin(lon),
        r * math.sin(lat),
    )


class LocalTangentPlane:
    """The ENU tangent plane at ``home``: x east, y north, z up (m), origin at home.

    ``to_enu`` and ``to_geo`` are exact inverses on the sphere (up to rounding, about 1e-9 m
    at Mars radius), however far the point is from home.
    """

    def __init__(self, home: GeoPoint = JEZERO_HOME) -> None:
        self.home = home
        lat = math.radians(home.lat_deg)
        lon = math.radians(home.lon_deg)
        sin_lat, cos_lat = math.sin(lat), math.cos(lat)
        sin_lon, cos_lon = math.sin(lon), math.cos(lon)
        # Rows: the east, north and up unit vectors at home in Mars-fixed coordinates, so
        # enu = R (p - p_home) and p = p_home + R^T enu.
        self._east = (-sin_lon, cos_lon, 0.0)
        self._north = (-sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat)
        self._up = (cos_lat * cos_lon, cos_lat * sin_lon, sin_lat)
        self._home_mcmf = _geo_to_mcmf(home)

    def to_enu(self, point: GeoPoint) -> Vec3:
        """Local ENU position (m) of the geodetic ``point``."""
        p = _geo_to_mcmf(point)
        h = self._home_mcmf
        d = (p[0] - h[0], p[1] - h[1], p[2] - h[2])
        return (_dot(self._east, d), _dot(self._north, d), _dot(self._up, d))

    def to_geo(self, pos_enu_m: Vec3) -> GeoPoint:
        """Geodetic point of the local ENU position ``pos_enu_m`` (m)."""
        e, n, u = pos_enu_m
        h = self._home_mcmf
        x = h[0] + e * self._east[0] + n * self._north[0] + u * self._up[0]
        y = h[1] + e * self._east[1] + n * self._north[1] + u * self._up[1]
        z = h[2] + e * self._east[2] + n * self._north[2] + u * self._up[2]
        horizontal = math.hypot(x, y)
        return GeoPoint(
            lat_deg=math.degrees(math.atan2(z, horizontal)),
            lon_deg=math.degrees(math.atan2(y, x)),
            alt_m=math.hypot(horizontal, z) - MARS_RADIUS_M,
        )


def surface_distance_m(a: GeoPoint, b: GeoPoint) -> float:
    """Great-circle distance (m) between the points under ``a`` and ``b`` on the Mars sphere
    (altitudes ignored): the horizontal distance a flight between them covers. Haversine
    form, accurate at every distance from millimetres to the antipode."""
    lat_a, lat_b = math.radians(a.lat_deg), math.radians(b.lat_deg)
    half_dlat = (lat_b - lat_a) / 2.0
    half_dlon = math.radians(b.lon_deg - a.lon_deg) / 2.0
    h = math.sin(half_dlat) ** 2 + math.cos(lat_a) * math.cos(lat_b) * math.sin(half_dlon) ** 2
    return 2.0 * MARS_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
