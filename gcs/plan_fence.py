"""The geofence and rally points of a QGroundControl ``.plan`` (mavlink-protocol.md §5.2).

``geoFence`` (version 2) holds ``polygons`` (``{"polygon": [[lat, lon], ...], "inclusion":
bool}``) and ``circles`` (``{"circle": {"center": [lat, lon], "radius": m}, "inclusion":
bool}``); ``rallyPoints`` (version 2) holds ``points`` (``[lat, lon, alt above home]``). They
become the mission protocol's FENCE items (one vertex item per polygon corner, its vertex
count in param1; one item per circle, its radius in param1) and RALLY items, as QGC and
MAVSDK send them; and back. Every problem is a ``MissionFileError`` (a ValueError here,
named by the caller) whose message names the polygon, circle or point; the geometry (crossed
edges, vertex counts) is the vehicle's to judge, with the precise result.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.items import MissionItem
from sim_bridge.common.geodesy import DEGE7_PER_DEG, to_degE7

_FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
_RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
_VERTEX = {
    True: mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    False: mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
}
_CIRCLE = {
    True: mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    False: mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
}
_FENCE_FRAME = mavlink2.MAV_FRAME_GLOBAL_INT  # a fence's altitude is not used
_RALLY_FRAME = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # QGC's rally altitude: above home


def fence_items(doc: dict[str, Any]) -> tuple[MissionItem, ...]:
    """The FENCE items of a plan's ``geoFence`` (none when it has none)."""
    fence = doc.get("geoFence") or {}
    if not isinstance(fence, dict):
        raise ValueError("geoFence must be a JSON object")
    items: list[MissionItem] = []
    polygons = _list(fence, "polygons", "geoFence")
    for number, entry in enumerate(polygons):
        where = f"geoFence polygon {number}"
        vertices = _list(_object(entry, where), "polygon", where)
        inclusion = _inclusion(entry, where)
        for corner, vertex in enumerate(vertices):
            lat, lon = _lat_lon(vertex, f"{where} vertex {corner}")
            items.append(_item(len(items), _FENCE, _VERTEX[inclusion], len(vertices), lat, lon))
    for number, entry in enumerate(_list(fence, "circles", "geoFence")):
        where = f"geoFence circle {number}"
        circle = _object(_object(entry, where).get("circle"), f"{where} circle")
        lat, lon = _lat_lon(circle.get("center"), f"{where} center")
        radius = circle.get("radius")
        if not _is_number(radius):
            raise ValueError(f"{where}: radius must be a number of metres")
        items.append(_item(len(items), _FENCE, _CIRCLE[_inclusion(entry, where)], radius, lat, lon))
    return tuple(items)


def rally_items(doc: dict[str, Any]) -> tuple[MissionItem, ...]:
    """The RALLY items of a plan's ``rallyPoints`` (none when it has none)."""
    rally = doc.get("rallyPoints") or {}
    if not isinstance(rally, dict):
        raise ValueError("rallyPoints must be a JSON object")
    items = []
    for number, point in enumerate(_list(rally, "points", "rallyPoints")):
        where = f"rally point {number}"
        if not (isinstance(point, list) and len(point) == 3 and all(map(_is_number, point))):
            raise ValueError(f"{where} must be [latitude, longitude, altitude] numbers")
        lat, lon = _lat_lon(point[:2], where)
        items.append(
            _item(number, _RALLY, mavlink2.MAV_CMD_NAV_RALLY_POINT, 0.0, lat, lon, point[2])
        )
    return tuple(items)


def plan_sections(
    fence: tuple[MissionItem, ...], rally: tuple[MissionItem, ...]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``geoFence`` and ``rallyPoints`` objects of a plan holding ``fence`` and ``rally``."""
    polygons: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []
    index = 0
    while index < len(fence):
        item = fence[index]
        if item.command in _VERTEX.values():
            count = max(1, int(item.param1)) if math.isfinite(item.param1) else 1
            corners = fence[index : index + count]
            polygons.append(
                {
                    "inclusion": item.command == _VERTEX[True],
                    "polygon": [[_deg(v.x), _deg(v.y)] for v in corners],
                    "version": 1,
                }
            )
            index += len(corners)
        else:
            circles.append(
                {
                    "circle": {"center": [_deg(item.x), _deg(item.y)], "radius": item.param1},
                    "inclusion": item.command == _CIRCLE[True],
                    "version": 1,
                }
            )
            index += 1
    points = [[_deg(item.x), _deg(item.y), item.z] for item in rally]
    return (
        {"version": 2, "circles": circles, "polygons": polygons},
        {"version": 2, "points": points},
    )


def _item(
    seq: int, kind: int, command: int, param1: float, lat: float, lon: float, z: float = 0.0
) -> MissionItem:
    return MissionItem(
        seq=seq,
        frame=_FENCE_FRAME if kind == _FENCE else _RALLY_FRAME,
        command=command,
        param1=float(param1),
        x=to_degE7(lat, kind="lat"),
        y=to_degE7(lon, kind="lon"),
        z=float(z),
        mission_type=kind,
    )


def _lat_lon(value: object, where: str) -> tuple[float, float]:
    if not (isinstance(value, list) and len(value) == 2 and all(map(_is_number, value))):
        raise ValueError(f"{where} must be [latitude, longitude] numbers")
    lat, lon = float(value[0]), float(value[1])
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise ValueError(f"{where}: latitude {lat:g}, longitude {lon:g} are out of range")
    return lat, lon


def _inclusion(entry: dict[str, Any], where: str) -> bool:
    inclusion = entry.get("inclusion")
    if not isinstance(inclusion, bool):
        raise ValueError(f"{where}: inclusion must be true or false")
    return inclusion


def _list(parent: dict[str, Any], key: str, where: str) -> list[Any]:
    value = parent.get(key, [])
    if not isinstance(value, list):
        raise ValueError(f"{where}: {key} must be a list")
    return value


def _object(value: object, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"{where} must be a JSON object")
    return value


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _deg(value: int) -> float:
    return value / DEGE7_PER_DEG
