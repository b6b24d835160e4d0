"""FENCE and RALLY items of the mission protocol: validation and their meaning in the plane.

A fence upload (``MAV_MISSION_TYPE_FENCE``) holds polygons, each as consecutive
``NAV_FENCE_POLYGON_VERTEX_INCLUSION`` / ``_EXCLUSION`` items whose param1 is the polygon's
vertex count, and circles (``NAV_FENCE_CIRCLE_INCLUSION`` / ``_EXCLUSION``, param1 the radius
in metres), as MAVSDK's geofence plugin and QGroundControl send them. A rally upload
(``MAV_MISSION_TYPE_RALLY``) holds ``NAV_RALLY_POINT`` items. Fences bound the horizontal
position only (altitude is GF_MAX_VER_DIST's); a rally point's position is where a return
may land.

:func:`validate_fence` and :func:`validate_rally` answer with the ``MAV_MISSION_RESULT`` the
ground station shows and a sentence naming the item, as the mission's validator does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.executor import item_position_enu
from fcu.mission.fence.geometry import Vec2, polygon_defect
from fcu.mission.items import (
    ACCEPTED,
    DEFAULT_MAX_ITEMS,
    MissionItem,
    MissionResult,
    validate_position,
)
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import Vec3

POLYGON_INCLUSION = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
POLYGON_EXCLUSION = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCLUSION = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CIRCLE_EXCLUSION = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
RALLY_POINT = mavlink2.MAV_CMD_NAV_RALLY_POINT
_POLYGONS = frozenset({POLYGON_INCLUSION, POLYGON_EXCLUSION})
_CIRCLES = frozenset({CIRCLE_INCLUSION, CIRCLE_EXCLUSION})
# a polygon of more vertices than this is a corrupt count, not an airfield
MAX_POLYGON_VERTICES = 250
# less than this (m^2) a polygon encloses nothing a helicopter fits in: its vertices are
# degenerate (all on one line or on one point)
MIN_POLYGON_AREA_M2 = 1.0


@dataclass(frozen=True, slots=True)
class FencePolygon:
    """One polygon in east/north metres about home; ``first_seq`` is its first vertex item."""

    vertices_en_m: tuple[Vec2, ...]
    inclusion: bool
    first_seq: int


@dataclass(frozen=True, slots=True)
class FenceCircle:
    """One circle in east/north metres about home; ``seq`` is its item."""

    center_en_m: Vec2
    radius_m: float
    inclusion: bool
    seq: int


@dataclass(frozen=True, slots=True)
class Fence:
    """The uploaded fence; empty when none is."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    @property
    def has_inclusion(self) -> bool:
        return any(p.inclusion for p in self.polygons) or any(c.inclusion for c in self.circles)


def validate_fence(
    items: Sequence[MissionItem], ltp: LocalTangentPlane, *, max_items: int = DEFAULT_MAX_ITEMS
) -> MissionResult:
    """Check a whole fence upload; the first problem found decides the result."""
    if len(items) > max_items:
        return MissionResult(
            mavlink2.MAV_MISSION_NO_SPACE,
            f"fence has {len(items)} items but at most {max_items} fit",
        )
    index = 0
    while index < len(items):
        item = items[index]
        result = _common_checks(index, item, mavlink2.MAV_MISSION_TYPE_FENCE)
        if not result.accepted:
            return result
        if item.command in _POLYGONS:
            result, index = _validate_polygon(items, index, ltp)
        elif item.command in _CIRCLES:
            result, index = _validate_circle(item, index), index + 1
        else:
            result = MissionResult(
                mavlink2.MAV_MISSION_UNSUPPORTED,
                f"item {index}: command {item.command} is not a fence polygon vertex or circle",
            )
        if not result.accepted:
            return result
    return ACCEPTED


def validate_rally(
    items: Sequence[MissionItem], *, max_items: int = DEFAULT_MAX_ITEMS
) -> MissionResult:
    """Check a whole rally-point upload."""
    if len(items) > max_items:
        return MissionResult(
            mavlink2.MAV_MISSION_NO_SPACE,
            f"rally points are {len(items)} items but at most {max_items} fit",
        )
    for index, item in enumerate(items):
        result = _common_checks(index, item, mavlink2.MAV_MISSION_TYPE_RALLY)
        if not result.accepted:
            return result
        if item.command != RALLY_POINT:
            return MissionResult(
                mavlink2.MAV_MISSION_UNSUPPORTED,
                f"item {index}: command {item.command} is not a rally point",
            )
    return ACCEPTED


def fence_from_items(items: Sequence[MissionItem], ltp: LocalTangentPlane) -> Fence:
    """The fence of validated FENCE items, in east/north metres about home."""
    polygons: list[FencePolygon] = []
    circles: list[FenceCircle] = []
    index = 0
    while index < len(items):
        item = items[index]
        if item.command in _POLYGONS:
            count = int(item.param1)
            group = items[index : index + count]
            polygons.append(
                FencePolygon(
                    tuple(_en(vertex, ltp) for vertex in group),
                    item.command == POLYGON_INCLUSION,
                    item.seq,
                )
            )
            index += count
        else:
            circles.append(
                FenceCircle(_en(item, ltp), item.param1, item.command == CIRCLE_INCLUSION, item.seq)
            )
            index += 1
    return Fence(tuple(polygons), tuple(circles))


def rally_points_enu(items: Sequence[MissionItem], ltp: LocalTangentPlane) -> tuple[Vec3, ...]:
    """World ENU positions (m) of validated rally points."""
    return tuple(item_position_enu(item, ltp) or (0.0, 0.0, 0.0) for item in items)


def _en(item: MissionItem, ltp: LocalTangentPlane) -> Vec2:
    pos = item_position_enu(item, ltp) or (0.0, 0.0, 0.0)
    return (pos[0], pos[1])


def _common_checks(index: int, item: MissionItem, mission_type: int) -> MissionResult:
    if item.seq != index:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_SEQUENCE,
            f"item {index}: seq is {item.seq} but must be {index}",
        )
    if item.mission_type != mission_type:
        return MissionResult(
            mavlink2.MAV_MISSION_UNSUPPORTED,
            f"item {index}: mission_type {item.mission_type} in an upload of type {mission_type}",
        )
    if item.command in _POLYGONS or item.command in _CIRCLES or item.command == RALLY_POINT:
        if item.frame == mavlink2.MAV_FRAME_MISSION or item.frame not in _POSITION_FRAMES:
            return MissionResult(
                mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
                f"item {index}: frame {item.frame} is not a position frame",
            )
        # fences bound the horizontal position only: their altitude is not used, and QGC
        # and MAVSDK send 0 or NaN in it; a rally point's altitude must be a number
        checked = item if item.command == RALLY_POINT else _without_altitude(item)
        return validate_position(index, checked)
    return ACCEPTED


def _without_altitude(item: MissionItem) -> MissionItem:
    return MissionItem.from_fields(**{**item.to_fields(), "z": 0.0})


def _validate_polygon(
    items: Sequence[MissionItem], start: int, ltp: LocalTangentPlane
) -> tuple[MissionResult, int]:
    """Check the polygon whose first vertex is ``items[start]``; the index after it."""
    first = items[start]
    kind = "inclusion" if first.command == POLYGON_INCLUSION else "exclusion"
    count_value = first.param1
    invalid = mavlink2.MAV_MISSION_INVALID_PARAM1
    if not math.isfinite(count_value) or count_value != int(count_value):
        return (
            MissionResult(
                invalid, f"item {start}: param1 vertex count {count_value} is not a whole number"
            ),
            start,
        )
    count = int(count_value)
    if not 3 <= count <= MAX_POLYGON_VERTICES:
        return (
            MissionResult(
                invalid,
                f"item {start}: {kind} polygon of {count} vertices, must be 3 to"
                f" {MAX_POLYGON_VERTICES}",
            ),
            start,
        )
    group = items[start : start + count]
    for offset, vertex in enumerate(group):
        index = start + offset
        if offset > 0:
            result = _common_checks(index, vertex, mavlink2.MAV_MISSION_TYPE_FENCE)
            if not result.accepted:
                return result, index
        if vertex.command != first.command or vertex.param1 != count_value:
            return (
                MissionResult(
                    invalid,
                    f"item {index}: {kind} polygon of {count} vertices from item {start} ends"
                    f" after {offset} (command {vertex.command}, count {vertex.param1:g})",
                ),
                index,
            )
    if len(group) < count:
        return (
            MissionResult(
                invalid,
                f"item {start}: {kind} polygon of {count} vertices has only {len(group)}",
            ),
            start,
        )
    defect = polygon_defect([_en(v, ltp) for v in group], MIN_POLYGON_AREA_M2)
    if defect:
        return (
            MissionResult(
                mavlink2.MAV_MISSION_INVALID,
                f"item {start}: {kind} polygon (items {start}-{start + count - 1}) {defect}",
            ),
            start,
        )
    return ACCEPTED, start + count


def _validate_circle(item: MissionItem, index: int) -> MissionResult:
    radius = item.param1
    if not math.isfinite(radius) or radius <= 0.0:
        kind = "inclusion" if item.command == CIRCLE_INCLUSION else "exclusion"
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            f"item {index}: {kind} circle radius {radius:g} m must be a positive number",
        )
    return ACCEPTED


_POSITION_FRAMES = frozenset(
    {
        mavlink2.MAV_FRAME_GLOBAL,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink2.MAV_FRAME_GLOBAL_INT,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_FRAME_LOCAL_NED,
    }
)
