"""Plane geometry on (east, north) metres for fences: polygons, circles and segments.

Polygons are vertex sequences, either orientation, implicitly closed. Points exactly on an
edge count as inside (a vehicle on the boundary has not left the fence yet); the margin is
what keeps planned paths away from it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec2 = tuple[float, float]

_EPS_M = 1e-9  # coordinates closer than this (m) are the same point


def point_in_polygon(point: Vec2, polygon: Sequence[Vec2]) -> bool:
    """True if ``point`` is inside ``polygon`` or on its boundary (even-odd rule)."""
    x, y = point
    inside = False
    for (x1, y1), (x2, y2) in _edges(polygon):
        if (y1 > y) != (y2 > y):
            crossing_x = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if crossing_x > x:
                inside = not inside
    # the even-odd rule may go either way on the boundary itself: there it counts as inside
    return inside or distance_to_polygon_edges(point, polygon) <= _EPS_M


def distance_segment_segment(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> float:
    """Distance (m) between the segments a-b and c-d (0 if they cross or touch)."""
    if segments_cross(a, b, c, d):
        return 0.0
    return min(
        distance_point_segment(a, c, d),
        distance_point_segment(b, c, d),
        distance_point_segment(c, a, b),
        distance_point_segment(d, a, b),
    )


def distance_segment_polygon_edges(a: Vec2, b: Vec2, polygon: Sequence[Vec2]) -> float:
    """Distance (m) from the segment a-b to the nearest edge of ``polygon``."""
    return min(distance_segment_segment(a, b, c, d) for c, d in _edges(polygon))


def distance_point_segment(point: Vec2, a: Vec2, b: Vec2) -> float:
    """Distance (m) from ``point`` to the segment ``a``-``b``."""
    px, py = point
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    if length2 <= _EPS_M * _EPS_M:
        return math.hypot(px - ax, py - ay)
    u = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / length2))
    return math.hypot(px - (ax + u * dx), py - (ay + u * dy))


def distance_to_polygon_edges(point: Vec2, polygon: Sequence[Vec2]) -> float:
    """Distance (m) from ``point`` to the nearest edge of ``polygon``."""
    return min(distance_point_segment(point, a, b) for a, b in _edges(polygon))


def segments_cross(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool:
    """True if the segments a-b and c-d share a point (touching counts)."""
    d1, d2 = _orient(c, d, a), _orient(c, d, b)
    d3, d4 = _orient(a, b, c), _orient(a, b, d)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4):
        return True
    return (
        (d1 == 0 and _on_segment(c, d, a))
        or (d2 == 0 and _on_segment(c, d, b))
        or (d3 == 0 and _on_segment(a, b, c))
        or (d4 == 0 and _on_segment(a, b, d))
    )


def polygon_area_m2(polygon: Sequence[Vec2]) -> float:
    """Unsigned area (m^2) of a simple polygon (shoelace formula)."""
    twice = sum(x1 * y2 - x2 * y1 for (x1, y1), (x2, y2) in _edges(polygon))
    return abs(twice) / 2.0


def polygon_defect(polygon: Sequence[Vec2], min_area_m2: float = 1.0) -> str:
    """Why ``polygon`` cannot be a fence, as the end of a sentence; empty if it can.

    A fence polygon needs at least three vertices, no two consecutive at the same point, an
    area (not all on one line) and no edge crossing another (a figure of eight has no inside).
    """
    n = len(polygon)
    if n < 3:
        return f"has {n} vertices but needs at least 3"
    for i, (a, b) in enumerate(_edges(polygon)):
        if math.dist(a, b) <= _EPS_M:
            return f"repeats vertex {i} as vertex {(i + 1) % n}"
    edges = list(_edges(polygon))
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # the closing edge meets the first at vertex 0
            if segments_cross(*edges[i], *edges[j]):
                return f"crosses itself (edge {i} meets edge {j})"
    if polygon_area_m2(polygon) < min_area_m2:
        return f"encloses {polygon_area_m2(polygon):.3g} m^2, less than {min_area_m2:g} m^2"
    return ""


def _edges(polygon: Sequence[Vec2]):
    n = len(polygon)
    for i in range(n):
        yield polygon[i], polygon[(i + 1) % n]


def _orient(a: Vec2, b: Vec2, c: Vec2) -> float:
    """Sign of the turn a -> b -> c: > 0 counter-clockwise, < 0 clockwise, 0 collinear."""
    value = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    return 0.0 if abs(value) <= _EPS_M * _EPS_M else value


def _on_segment(a: Vec2, b: Vec2, p: Vec2) -> bool:
    """For collinear ``p``: True if it lies within the bounding box of a-b."""
    return (
        min(a[0], b[0]) - _EPS_M <= p[0] <= max(a[0], b[0]) + _EPS_M
        and min(a[1], b[1]) - _EPS_M <= p[1] <= max(a[1], b[1]) + _EPS_M
    )
