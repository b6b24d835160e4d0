"""Mars geodetic <-> local ENU tangent-plane conversions and MAVLink degE7 helpers."""

from __future__ import annotations

import math
import random

import pytest

from sim_bridge.common.geodesy import (
    JEZERO_HOME,
    MARS_RADIUS_M,
    GeoPoint,
    LocalTangentPlane,
    from_degE7,
    to_degE7,
)
from sim_bridge.common.state import Vec3

ROUND_TRIP_TOL_M = 1e-6


def _assert_enu_close(a: Vec3, b: Vec3, tol: float) -> None:
    err = max(abs(x - y) for x, y in zip(a, b))
    assert err <= tol, f"{a} != {b} (max error {err:.3e} m, limit {tol:.0e} m)"


def test_default_home_is_jezero() -> None:
    ltp = LocalTangentPlane()
    assert ltp.home == JEZERO_HOME == GeoPoint(18.4447, 77.4508, 0.0)
    assert MARS_RADIUS_M == 3_389_500.0


def test_home_maps_to_origin() -> None:
    ltp = LocalTangentPlane(JEZERO_HOME)
    _assert_enu_close(ltp.to_enu(JEZERO_HOME), (0.0, 0.0, 0.0), 1e-9)
    home = ltp.to_geo((0.0, 0.0, 0.0))
    assert home.lat_deg == pytest.approx(JEZERO_HOME.lat_deg, abs=1e-12)
    assert home.lon_deg == pytest.approx(JEZERO_HOME.lon_deg, abs=1e-12)
    assert home.alt_m == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "pos_enu_m",
    [(1000.0, 0.0, 0.0), (0.0, 1000.0, 0.0), (0.0, 0.0, 1000.0), (-1000.0, -1000.0, -10.0)],
    ids=["east", "north", "up", "southwest-down"],
)
def test_one_km_offsets_round_trip(pos_enu_m: Vec3) -> None:
    ltp = LocalTangentPlane(JEZERO_HOME)
    point = ltp.to_geo(pos_enu_m)
    _assert_enu_close(ltp.to_enu(point), pos_enu_m, ROUND_TRIP_TOL_M)


def test_one_km_north_and_east_move_the_right_coordinates() -> None:
    """Given 1 km north, latitude grows and longitude stays; given 1 km east, longitude grows
    by 1 km / (R cos lat) and latitude drops slightly (the plane leaves the parallel)."""
    ltp = LocalTangentPlane(JEZERO_HOME)
    north = ltp.to_geo((0.0, 1000.0, 0.0))
    assert north.lon_deg == pytest.approx(JEZERO_HOME.lon_deg, abs=1e-12)
    assert north.lat_deg - JEZERO_HOME.lat_deg == pytest.approx(
        math.degrees(math.atan(1000.0 / MARS_RADIUS_M)), rel=1e-9
    )
    east = ltp.to_geo((1000.0, 0.0, 0.0))
    assert east.lat_deg < JEZERO_HOME.lat_deg
    dlon_expected = math.degrees(1000.0 / (MARS_RADIUS_M * math.cos(math.radians(18.4447))))
    assert east.lon_deg - JEZERO_HOME.lon_deg == pytest.approx(dlon_expected, rel=1e-6)
    # a point on the tangent plane sits above the sphere by sqrt(R^2 + d^2) - R ~ d^2 / 2R
    assert north.alt_m == pytest.approx(math.hypot(MARS_RADIUS_M, 1000.0) - MARS_RADIUS_M, abs=1e-6)
    assert north.alt_m == pytest.approx(1000.0**2 / (2 * MARS_RADIUS_M), rel=1e-3)


@pytest.mark.parametrize("seed", range(5))
def test_random_points_within_10_km_round_trip(seed: int) -> None:
    rng = random.Random(seed)
    home = GeoPoint(rng.uniform(-80, 80), rng.uniform(-180, 180), rng.uniform(-5000, 5000))
    ltp = LocalTangentPlane(home)
    for _ in range(50):
        pos = (rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4), rng.uniform(-1e3, 1e3))
        _assert_enu_close(ltp.to_enu(ltp.to_geo(pos)), pos, ROUND_TRIP_TOL_M)


def test_one_degree_north_is_one_degree_of_arc() -> None:
    """Given a point 1 deg of latitude north of home on the sphere, the arc to it is
    R pi/180 ~ 59,157 m; in the tangent plane it lies R sin(1 deg) north and R (1 - cos 1 deg)
    ~ 516 m below home (curvature), with no east offset."""
    ltp = LocalTangentPlane(JEZERO_HOME)
    point = GeoPoint(JEZERO_HOME.lat_deg + 1.0, JEZERO_HOME.lon_deg, 0.0)
    east, north, up = ltp.to_enu(point)
    one_deg = math.radians(1.0)
    arc_m = MARS_RADIUS_M * one_deg
    assert arc_m == pytest.approx(59_157.9, abs=1.0)
    assert east == pytest.approx(0.0, abs=1e-6)
    assert north == pytest.approx(MARS_RADIUS_M * math.sin(one_deg), abs=1.0)
    assert up == pytest.approx(-MARS_RADIUS_M * (1 - math.cos(one_deg)), abs=1.0)
    # the great-circle arc recovered from the tangent-plane position
    arc_from_enu = MARS_RADIUS_M * math.atan2(math.hypot(east, north), MARS_RADIUS_M + up)
    assert arc_from_enu == pytest.approx(arc_m, abs=1.0)


@pytest.mark.parametrize("lat_deg", [0.0, 18.4447, -90.0, 90.0, -12.3456789, 45.00000005])
def test_degE7_latitude_round_trip(lat_deg: float) -> None:
    e7 = to_degE7(lat_deg, kind="lat")
    assert isinstance(e7, int)
    assert from_degE7(e7, kind="lat") == pytest.approx(lat_deg, abs=0.5e-7)
    assert to_degE7(from_degE7(e7, kind="lat"), kind="lat") == e7


@pytest.mark.parametrize("lon_deg", [0.0, 77.4508, -180.0, 180.0, 179.9999999])
def test_degE7_longitude_round_trip(lon_deg: float) -> None:
    e7 = to_degE7(lon_deg, kind="lon")
    assert from_degE7(e7, kind="lon") == pytest.approx(lon_deg, abs=0.5e-7)
    assert to_degE7(from_degE7(e7, kind="lon"), kind="lon") == e7


def test_degE7_of_jezero() -> None:
    assert to_degE7(JEZERO_HOME.lat_deg, kind="lat") == 184_447_000
    assert to_degE7(JEZERO_HOME.lon_deg, kind="lon") == 774_508_000


@pytest.mark.parametrize(
    ("value", "kind"),
    [
        (90.0001, "lat"),
        (-91.0, "lat"),
        (180.0001, "lon"),
        (-181.0, "lon"),
        (math.nan, "lat"),
        (math.inf, "lon"),
        (-math.inf, "lat"),
    ],
)
def test_to_degE7_rejects_out_of_range_and_non_finite(value: float, kind: str) -> None:
    with pytest.raises(ValueError, match=kind):
        to_degE7(value, kind=kind)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("value", "kind"),
    [(900_000_001, "lat"), (-900_000_001, "lat"), (1_800_000_001, "lon"), (2**31, "lon")],
)
def test_from_degE7_rejects_out_of_range(value: int, kind: str) -> None:
    with pytest.raises(ValueError, match="outside"):
        from_degE7(value, kind=kind)  # type: ignore[arg-type]


def test_from_degE7_rejects_non_integers() -> None:
    with pytest.raises(ValueError, match="int"):
        from_degE7(1.5, kind="lat")  # type: ignore[arg-type]


def test_unknown_kind_is_rejected() -> None:
    with pytest.raises(ValueError, match="kind"):
        to_degE7(1.0, kind="alt")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("lat", "lon", "alt"),
    [(91.0, 0.0, 0.0), (0.0, -180.5, 0.0), (math.nan, 0.0, 0.0), (0.0, 0.0, math.inf)],
)
def test_geopoint_rejects_invalid_coordinates(lat: float, lon: float, alt: float) -> None:
    with pytest.raises(ValueError):
        GeoPoint(lat, lon, alt)
