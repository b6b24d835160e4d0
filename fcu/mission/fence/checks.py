"""Is a point, or a mission's path, inside the fence? (PX4's geofence semantics.)

Inside means: within at least one inclusion polygon or circle when there is any inclusion
(several inclusions are a union, as in PX4), outside every exclusion, no farther from home
than GF_MAX_HOR_DIST horizontally and no higher above home than GF_MAX_VER_DIST (a limit of
0 is off). Home is the world ENU origin unless a DO_SET_HOME moved it.

A mission is checked at upload along its path, not only at its points: from home to the
first position, then leg by leg (straight lines, as the vehicle flies them), every point of
each leg at least ``GF_MARGIN`` inside. The first item whose leg leaves the fence is named.
The test is exact (segment against edges and circles: a 2 km leg costs as little as a 2 m
one, so a long plan's upload does not hold up the control loop) except with several
inclusion zones, whose union is checked on samples every :data:`SAMPLE_SPACING_M`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.executor import has_position, item_altitude_enu, item_goal_enu
from fcu.mission.fence.fence_items import Fence
from fcu.mission.fence.fence_params import GeofenceParams
from fcu.mission.fence.geometry import (
    distance_point_segment,
    distance_segment_polygon_edges,
    distance_to_polygon_edges,
    point_in_polygon,
)
from fcu.mission.items import ACCEPTED, POSITIONAL_COMMANDS, MissionItem, MissionResult
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import Vec3

# With several inclusion zones legs are sampled this densely (m): half the 1 m default margin
SAMPLE_SPACING_M = 0.5
MAX_SAMPLES_PER_LEG = 400  # a leg longer than 200 m is sampled more coarsely

# Items the vehicle flies to (their position is on its path); ROI and home are not flown to.
_FLOWN_TO = POSITIONAL_COMMANDS - {mavlink2.MAV_CMD_DO_SET_ROI_LOCATION}


def violation(
    fence: Fence,
    params: GeofenceParams,
    pos_enu_m: Vec3,
    home_enu_m: Vec3 = (0.0, 0.0, 0.0),
    margin_m: float = 0.0,
) -> str:
    """Why ``pos_enu_m`` is outside the fence (with ``margin_m`` to spare), as a phrase;
    empty when it is inside."""
    east, north, up = pos_enu_m
    point = (east, north)
    horizontal = math.hypot(east - home_enu_m[0], north - home_enu_m[1])
    if params.max_hor_dist_m > 0.0 and horizontal > params.max_hor_dist_m - margin_m:
        return (
            f"{horizontal:.1f} m from home, beyond GF_MAX_HOR_DIST {params.max_hor_dist_m:g} m"
            + _less(margin_m)
        )
    height = up - home_enu_m[2]
    if params.max_ver_dist_m > 0.0 and height > params.max_ver_dist_m - margin_m:
        return (
            f"{height:.1f} m above home, beyond GF_MAX_VER_DIST {params.max_ver_dist_m:g} m"
            + _less(margin_m)
        )
    for polygon in fence.polygons:
        if polygon.inclusion:
            continue
        vertices = polygon.vertices_en_m
        if point_in_polygon(point, vertices) or distance_to_polygon_edges(point, vertices) < (
            margin_m
        ):
            return f"inside the exclusion polygon of item {polygon.first_seq}" + _less(margin_m)
    for circle in fence.circles:
        if not circle.inclusion and math.dist(point, circle.center_en_m) < (
            circle.radius_m + margin_m
        ):
            return f"inside the exclusion circle of item {circle.seq}" + _less(margin_m)
    if fence.has_inclusion and not _inside_an_inclusion(fence, point, margin_m):
        return "outside every inclusion fence" + _less(margin_m)
    return ""


def check_mission(
    items: Sequence[MissionItem],
    fence: Fence,
    params: GeofenceParams,
    ltp: LocalTangentPlane,
    home_enu_m: Vec3 = (0.0, 0.0, 0.0),
    ground_alt_enu_m: float = 0.0,
) -> MissionResult:
    """ACCEPTED if the mission's path stays inside the fence, else the first item leaving it."""
    if fence.empty and params.max_hor_dist_m <= 0.0 and params.max_ver_dist_m <= 0.0:
        return ACCEPTED
    here = (home_enu_m[0], home_enu_m[1], ground_alt_enu_m)
    for item in items:
        if item.command not in _FLOWN_TO:
            continue
        if has_position(item):
            target = item_goal_enu(item, ltp, here)
            if item.command == mavlink2.MAV_CMD_NAV_LAND:
                target = (target[0], target[1], here[2])  # flown at altitude, then down
        else:
            target = here
        if item.command != mavlink2.MAV_CMD_NAV_LAND:
            target = (target[0], target[1], item_altitude_enu(item, ltp, target))
        problem = _leg_problem(fence, params, here, target, home_enu_m)
        if problem:
            return MissionResult(
                mavlink2.MAV_MISSION_ERROR,
                f"item {item.seq}: path leaves the geofence ({problem})",
            )
        here = target
    return ACCEPTED


def _leg_problem(
    fence: Fence, params: GeofenceParams, start: Vec3, end: Vec3, home_enu_m: Vec3
) -> str:
    margin = params.margin_m
    # the distance from home and the height are largest at an end of a straight leg, and
    # an end inside an exclusion or outside the inclusions is found there too
    for point in (start, end):
        problem = violation(fence, params, point, home_enu_m, margin)
        if problem:
            return f"at {point[0]:.1f} m east, {point[1]:.1f} m north: {problem}"
    a, b = (start[0], start[1]), (end[0], end[1])
    for polygon in fence.polygons:
        if not polygon.inclusion and distance_segment_polygon_edges(a, b, polygon.vertices_en_m) < (
            margin
        ):
            return f"crosses the exclusion polygon of item {polygon.first_seq}" + _less(margin)
    for circle in fence.circles:
        if not circle.inclusion and distance_point_segment(circle.center_en_m, a, b) < (
            circle.radius_m + margin
        ):
            return f"crosses the exclusion circle of item {circle.seq}" + _less(margin)
    inclusions = [p for p in fence.polygons if p.inclusion]
    inclusion_circles = [c for c in fence.circles if c.inclusion]
    if len(inclusions) + len(inclusion_circles) == 1:
        # one zone: both ends are inside it, so the leg is if it keeps off its edges (a
        # circle is convex: both ends inside is enough)
        if inclusions and distance_segment_polygon_edges(a, b, inclusions[0].vertices_en_m) < (
            margin
        ):
            return "leaves the inclusion fence" + _less(margin)
        return ""
    if len(inclusions) + len(inclusion_circles) > 1:
        length = math.dist(a, b)
        samples = min(MAX_SAMPLES_PER_LEG, max(1, math.ceil(length / SAMPLE_SPACING_M)))
        for k in range(1, samples):
            u = k / samples
            point = (a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]))
            if not _inside_an_inclusion(fence, point, margin):
                return (
                    f"at {point[0]:.1f} m east, {point[1]:.1f} m north: outside every"
                    " inclusion fence" + _less(margin)
                )
    return ""


def _inside_an_inclusion(fence: Fence, point: tuple[float, float], margin_m: float) -> bool:
    for polygon in fence.polygons:
        vertices = polygon.vertices_en_m
        if (
            polygon.inclusion
            and point_in_polygon(point, vertices)
            and distance_to_polygon_edges(point, vertices) >= margin_m
        ):
            return True
    return any(
        circle.inclusion and math.dist(point, circle.center_en_m) <= circle.radius_m - margin_m
        for circle in fence.circles
    )


def _less(margin_m: float) -> str:
    return f" less its {margin_m:g} m margin" if margin_m > 0.0 else ""
