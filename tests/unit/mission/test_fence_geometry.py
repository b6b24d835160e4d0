"""Fence geometry, FENCE/RALLY validation and the fence checks against known answers.

Distances are exact in the plane: a unit square, a 20 m square and circles whose answers are
known by hand. Items carry degE7 coordinates: 1e-7 deg is 5.9 mm on the Mars sphere
(3389.5 km), so a converted vertex is within half of that, 3 mm, of where it was put;
VERTEX_TOL_M allows it.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.fence.checks import check_mission, violation
from fcu.mission.fence.fence_items import (
    CIRCLE_EXCLUSION,
    CIRCLE_INCLUSION,
    POLYGON_EXCLUSION,
    POLYGON_INCLUSION,
    RALLY_POINT,
    Fence,
    FenceCircle,
    FencePolygon,
    fence_from_items,
    rally_points_enu,
    validate_fence,
    validate_rally,
)
from fcu.mission.fence.fence_params import GeofenceParams
from fcu.mission.fence.geometry import (
    distance_point_segment,
    distance_to_polygon_edges,
    point_in_polygon,
    polygon_defect,
    segments_cross,
)
from fcu.mission.fence.monitor import FenceMonitor
from fcu.mission.items import MissionItem
from sim_bridge.common.geodesy import JEZERO_HOME, LocalTangentPlane, to_degE7

LTP = LocalTangentPlane(JEZERO_HOME)
FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
FIELD = ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0))  # a 20 m airfield
NO_LIMITS = GeofenceParams()
NAN = math.nan
VERTEX_TOL_M = 0.003


def fence_item(seq, command, east_m, north_m, param1, *, mission_type=FENCE, z=0.0):
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return MissionItem(
        seq,
        mavlink2.MAV_FRAME_GLOBAL_INT,
        command,
        param1=param1,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
        z=z,
        mission_type=mission_type,
    )


def polygon_items(vertices, command=POLYGON_INCLUSION, first_seq=0):
    return [
        fence_item(first_seq + i, command, e, n, float(len(vertices)))
        for i, (e, n) in enumerate(vertices)
    ]


def waypoint(seq, east_m, north_m, alt_m, command=mavlink2.MAV_CMD_NAV_WAYPOINT):
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return MissionItem(
        seq,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        command,
        param4=NAN,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
        z=alt_m,
    )


# -- geometry -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("point", "inside"),
    [
        ((0.5, 0.5), True),
        ((1.5, 0.5), False),
        ((1.0, 0.5), True),  # on an edge: not left yet
        ((0.0, 0.0), True),  # on a vertex
        ((-1e-6, 0.5), False),
        ((0.5, 1.0 + 1e-6), False),
    ],
)
def test_point_in_square(point, inside):
    assert point_in_polygon(point, SQUARE) is inside


def test_point_in_a_concave_polygon_is_not_in_its_notch():
    """Given a U shape, the notch between its arms is outside although the hull covers it."""
    u_shape = ((0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3))
    assert not point_in_polygon((1.5, 2.0), u_shape)
    assert point_in_polygon((0.5, 2.0), u_shape)
    assert point_in_polygon((2.5, 2.0), u_shape)


def test_orientation_does_not_matter():
    assert point_in_polygon((0.5, 0.5), tuple(reversed(SQUARE)))


def test_distances_to_segments_and_edges():
    assert distance_point_segment((0.5, 2.0), (0.0, 0.0), (1.0, 0.0)) == pytest.approx(2.0)
    assert distance_point_segment((3.0, 4.0), (0.0, 0.0), (0.0, 0.0)) == pytest.approx(5.0)
    assert distance_point_segment((-3.0, 4.0), (0.0, 0.0), (1.0, 0.0)) == pytest.approx(5.0)
    assert distance_to_polygon_edges((0.5, 0.25), SQUARE) == pytest.approx(0.25)


def test_segments_cross_including_touching_and_collinear_overlap():
    assert segments_cross((0, 0), (1, 1), (0, 1), (1, 0))
    assert segments_cross((0, 0), (1, 0), (1, 0), (2, 1))  # touching at an end
    assert segments_cross((0, 0), (2, 0), (1, 0), (3, 0))  # collinear overlap
    assert not segments_cross((0, 0), (1, 0), (2, 0), (3, 0))  # collinear, apart
    assert not segments_cross((0, 0), (1, 0), (0, 1), (1, 1))  # parallel


@pytest.mark.parametrize(
    ("polygon", "defect"),
    [
        (SQUARE, ""),
        (((0, 0), (1, 0)), "has 2 vertices"),
        (((0, 0), (1, 0), (1, 0), (0, 1)), "repeats vertex 1"),
        (((0, 0), (1, 0), (2, 0)), "encloses 0 m^2"),
        (((0, 0), (2, 2), (2, 0), (0, 2)), "crosses itself"),  # a bow tie
    ],
    ids=["square", "two", "repeated", "collinear", "bow-tie"],
)
def test_polygon_defects_are_named(polygon, defect):
    found = polygon_defect(polygon, min_area_m2=0.5)
    assert (defect in found) if defect else found == ""


# -- FENCE and RALLY validation --------------------------------------------------------------


def test_a_polygon_and_a_circle_fence_is_accepted_and_converted():
    items = [
        *polygon_items(FIELD),
        fence_item(4, CIRCLE_EXCLUSION, 3.0, 4.0, 2.0),
    ]
    assert validate_fence(items, LTP).accepted
    fence = fence_from_items(items, LTP)
    (polygon,) = fence.polygons
    assert polygon.inclusion and polygon.first_seq == 0
    for got, want in zip(polygon.vertices_en_m, FIELD, strict=True):
        assert got == pytest.approx(want, abs=VERTEX_TOL_M)
    (circle,) = fence.circles
    assert not circle.inclusion
    assert circle.center_en_m == pytest.approx((3.0, 4.0), abs=VERTEX_TOL_M)
    assert circle.radius_m == 2.0


@pytest.mark.parametrize(
    ("items", "code", "words"),
    [
        (
            polygon_items(FIELD)[:3],
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 0: inclusion polygon of 4 vertices has only 3",
        ),
        (
            [
                fence_item(i, POLYGON_INCLUSION, e, n, 2.0)
                for i, (e, n) in enumerate(((0, 0), (5, 0)))
            ],
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 0: inclusion polygon of 2 vertices, must be 3",
        ),
        (
            [fence_item(0, POLYGON_INCLUSION, 0, 0, NAN)],
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "vertex count nan is not a whole number",
        ),
        (
            [
                *polygon_items(FIELD)[:2],
                fence_item(2, POLYGON_EXCLUSION, 10, 10, 4.0),
                fence_item(3, POLYGON_EXCLUSION, -10, 10, 4.0),
            ],
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 2: inclusion polygon of 4 vertices from item 0 ends after 2",
        ),
        (
            polygon_items(((0, 0), (10, 10), (10, 0), (0, 10)), POLYGON_EXCLUSION),
            mavlink2.MAV_MISSION_INVALID,
            "item 0: exclusion polygon (items 0-3) crosses itself",
        ),
        (
            polygon_items(((0, 0), (5, 0), (10, 0))),
            mavlink2.MAV_MISSION_INVALID,
            "less than 1 m^2",  # the vertices' degE7 rounding leaves a sliver
        ),
        (
            [fence_item(0, CIRCLE_INCLUSION, 0, 0, 0.0)],
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 0: inclusion circle radius 0 m must be a positive number",
        ),
        (
            [fence_item(0, CIRCLE_EXCLUSION, 0, 0, NAN)],
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "exclusion circle radius nan m",
        ),
        (
            [fence_item(0, mavlink2.MAV_CMD_NAV_WAYPOINT, 0, 0, 0.0)],
            mavlink2.MAV_MISSION_UNSUPPORTED,
            "item 0: command 16 is not a fence polygon vertex or circle",
        ),
        (
            [fence_item(1, CIRCLE_INCLUSION, 0, 0, 5.0)],
            mavlink2.MAV_MISSION_INVALID_SEQUENCE,
            "seq is 1 but must be 0",
        ),
    ],
    ids=[
        "cut-short",
        "two-vertices",
        "nan-count",
        "mixed-group",
        "bow-tie",
        "collinear",
        "zero-radius",
        "nan-radius",
        "waypoint-in-fence",
        "bad-seq",
    ],
)
def test_bad_fences_are_refused_with_the_precise_result(items, code, words):
    result = validate_fence(items, LTP)
    assert result.code == code
    assert words in result.reason


def test_fence_vertex_out_of_range_latitude_is_param5():
    item = MissionItem(
        0,
        mavlink2.MAV_FRAME_GLOBAL_INT,
        CIRCLE_INCLUSION,
        param1=5.0,
        x=910_000_000,
        mission_type=FENCE,
    )
    result = validate_fence([item], LTP)
    assert result.code == mavlink2.MAV_MISSION_INVALID_PARAM5_X


def test_rally_points_are_validated_and_converted():
    items = [
        fence_item(0, RALLY_POINT, 5.0, -3.0, 0.0, mission_type=RALLY, z=10.0),
        fence_item(1, RALLY_POINT, -2.0, 8.0, 0.0, mission_type=RALLY, z=10.0),
    ]
    assert validate_rally(items).accepted
    points = rally_points_enu(items, LTP)
    assert points[0][:2] == pytest.approx((5.0, -3.0), abs=VERTEX_TOL_M)
    bad_alt = [fence_item(0, RALLY_POINT, 5.0, -3.0, 0.0, mission_type=RALLY, z=NAN)]
    assert validate_rally(bad_alt).code == mavlink2.MAV_MISSION_INVALID_PARAM7
    waypoint_in_rally = [fence_item(0, 16, 5.0, -3.0, 0.0, mission_type=RALLY)]
    assert validate_rally(waypoint_in_rally).code == mavlink2.MAV_MISSION_UNSUPPORTED


# -- the checks ------------------------------------------------------------------------------


def airfield(margin_m=1.0, **limits):
    fence = Fence(
        (FencePolygon(FIELD, True, 0),),
        (FenceCircle((5.0, 5.0), 2.0, False, 4),),
    )
    return fence, GeofenceParams(margin_m=margin_m, **limits)


@pytest.mark.parametrize(
    ("pos", "words"),
    [
        ((0.0, 0.0, 3.0), ""),
        ((11.0, 0.0, 3.0), "outside every inclusion fence"),
        ((5.0, 6.0, 3.0), "inside the exclusion circle of item 4"),
        ((9.9, 0.0, 3.0), ""),  # inside, within the margin: the flight check has none
    ],
)
def test_violation_of_a_point(pos, words):
    fence, params = airfield()
    assert violation(fence, params, pos) == words


def test_margin_keeps_points_off_the_boundary():
    fence, params = airfield()
    assert "margin" in violation(fence, params, (9.5, 0.0, 3.0), margin_m=1.0)
    assert violation(fence, params, (8.9, 0.0, 3.0), margin_m=1.0) == ""


def test_max_distances_from_home():
    params = GeofenceParams(max_hor_dist_m=10.0, max_ver_dist_m=5.0)
    assert violation(Fence(), params, (6.0, 8.0, 1.0)) == ""  # exactly 10 m: not beyond
    assert "GF_MAX_HOR_DIST 10 m" in violation(Fence(), params, (6.0, 8.1, 1.0))
    assert "GF_MAX_VER_DIST 5 m" in violation(Fence(), params, (0.0, 0.0, 5.5))
    # measured from home, wherever DO_SET_HOME put it
    assert violation(Fence(), params, (16.0, 8.0, 1.0), home_enu_m=(10.0, 0.0, 0.0)) == ""


def test_a_mission_inside_the_fence_is_accepted():
    fence, params = airfield()
    items = (waypoint(0, 0.0, 0.0, 3.0, 22), waypoint(1, 8.0, -8.0, 3.0), waypoint(2, -8, 0, 3))
    assert check_mission(items, fence, params, LTP).accepted


def test_a_mission_whose_point_is_outside_is_refused_naming_the_item():
    fence, params = airfield()
    items = (waypoint(0, 0.0, 0.0, 3.0, 22), waypoint(1, 8.0, -8.0, 3.0), waypoint(2, 12, 0, 3))
    result = check_mission(items, fence, params, LTP)
    assert result.code == mavlink2.MAV_MISSION_ERROR
    assert result.reason.startswith("item 2: path leaves the geofence")
    assert "outside every inclusion fence" in result.reason


def test_a_leg_through_an_exclusion_is_refused_although_its_ends_are_clear():
    """Both ends are clear of the exclusion circle about (5, 5); the straight leg between
    (2, 8) and (8, 2) passes through its centre."""
    fence, params = airfield()
    items = (waypoint(0, 2.0, 8.0, 3.0), waypoint(1, 8.0, 2.0, 3.0))
    result = check_mission(items, fence, params, LTP)
    assert result.reason.startswith("item 1:")
    assert "exclusion circle of item 4" in result.reason


def test_a_mission_above_the_height_limit_is_refused():
    params = GeofenceParams(max_ver_dist_m=4.0)
    items = (waypoint(0, 0.0, 0.0, 3.0, 22), waypoint(1, 2.0, 0.0, 6.0))
    result = check_mission(items, Fence(), params, LTP)
    assert result.reason.startswith("item 1:") and "GF_MAX_VER_DIST" in result.reason


def test_without_fence_or_limits_every_mission_passes():
    items = (waypoint(0, 5000.0, 0.0, 3.0),)
    assert check_mission(items, Fence(), NO_LIMITS, LTP).accepted


def test_monitor_fires_once_per_breach_and_again_after_coming_back():
    fence, params = airfield()
    monitor = FenceMonitor(fence)
    assert monitor.check(0.0, (0.0, 0.0, 3.0), params) is None
    first = monitor.check(1.0, (10.5, 0.0, 3.0), params)
    assert first is not None and first.reason == "outside every inclusion fence"
    assert monitor.check(1.1, (11.0, 0.0, 3.0), params) is None  # still out: said once
    assert monitor.check(2.0, (9.0, 0.0, 3.0), params) is None  # back in
    assert monitor.check(3.0, (10.5, 0.0, 3.0), params) is not None
    assert monitor.breaches == 2


def test_a_leg_across_the_notch_of_a_concave_fence_is_refused():
    """Given a U-shaped inclusion (arms at x 0..3 and 7..10, 10 m high, joined below y = 3),
    a leg from the top of one arm to the other has both ends inside but crosses the notch."""
    u_shape = ((0, 0), (10, 0), (10, 10), (7, 10), (7, 3), (3, 3), (3, 10), (0, 10))
    fence = Fence((FencePolygon(u_shape, True, 0),))
    params = GeofenceParams(margin_m=0.5)
    ok = (waypoint(0, 1.5, 1.5, 3.0), waypoint(1, 1.5, 8.0, 3.0), waypoint(2, 1.5, 1.5, 3.0))
    across = (waypoint(0, 1.5, 1.5, 3.0), waypoint(1, 1.5, 8.0, 3.0), waypoint(2, 8.5, 8.0, 3.0))
    home = (1.5, 1.5, 0.0)  # home in the left arm
    assert check_mission(ok, fence, params, LTP, home).accepted
    result = check_mission(across, fence, params, LTP, home)
    assert (
        result.reason
        == "item 2: path leaves the geofence (leaves the inclusion fence less its 0.5 m margin)"
    )


def test_two_overlapping_inclusions_are_one_union():
    """Given two overlapping 10 m squares, a leg from one into the other is inside; with the
    squares apart, the same leg crosses the gap between them and is refused."""

    def square(x0):
        return FencePolygon(((x0, -5.0), (x0 + 10.0, -5.0), (x0 + 10.0, 5.0), (x0, 5.0)), True, 0)

    params = GeofenceParams(margin_m=0.5)
    items = (waypoint(0, 2.0, 0.0, 3.0), waypoint(1, 16.0, 0.0, 3.0))
    home = (2.0, 0.0, 0.0)
    overlapping = Fence((square(0.0), square(8.0)))
    assert check_mission(items, overlapping, params, LTP, home).accepted
    apart = Fence((square(0.0), square(12.0)))
    result = check_mission(items, apart, params, LTP, home)
    assert "item 1:" in result.reason and "outside every inclusion fence" in result.reason


def test_a_leg_through_an_exclusion_polygon_is_refused():
    fence = Fence((FencePolygon(((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)), False, 7),))
    items = (waypoint(0, -5.0, 0.5, 3.0), waypoint(1, 5.0, 0.5, 3.0))
    result = check_mission(items, fence, GeofenceParams(), LTP, (-5.0, 0.5, 0.0))
    assert result.reason.startswith("item 1:")
    assert "crosses the exclusion polygon of item 7" in result.reason
