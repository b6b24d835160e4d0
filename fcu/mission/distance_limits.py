"""How far the vehicle may be sent from where it is: MIS_DIST_1WP and NAV_REPOS_DIST (pure).

PX4 refuses a mission whose first waypoint is farther than ``MIS_DIST_1WP`` (900 m) from the
vehicle's current position: a mission left over from another take-off site, or typed for
another place (PX4 SITL's Zurich coordinates on the Mars sphere are 3,689 km from Jezero),
must not send the vehicle off towards it. The same limit, ``NAV_REPOS_DIST``, guards
DO_REPOSITION. Distances are horizontal, along the Mars sphere between the points under the
vehicle and under the target; a limit of 0 disables its check.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.executor import has_position, item_position_enu
from fcu.mission.items import ACCEPTED, GLOBAL_FRAMES, MissionItem, MissionResult
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane, surface_distance_m
from sim_bridge.common.state import Vec3

# The item's position (x/y, params 5/6) is what is refused: the code MAVSDK and QGC report
# for an item whose x is unusable, as for a latitude out of range (fcu.mission.items)
TOO_FAR_RESULT = mavlink2.MAV_MISSION_INVALID_PARAM5_X


def format_distance(distance_m: float) -> str:
    """``830 m``, ``1.2 km`` or ``1,713 km``: what a STATUSTEXT line has room for."""
    if distance_m < 10_000.0:
        return f"{distance_m:.0f} m"
    if distance_m < 100_000.0:
        return f"{distance_m / 1000.0:.1f} km"
    return f"{distance_m / 1000.0:,.0f} km"


def first_waypoint(
    items: tuple[MissionItem, ...] | list[MissionItem], ltp: LocalTangentPlane
) -> tuple[int, GeoPoint] | None:
    """The seq and the point under the first item naming a horizontal position (PX4 skips the
    items without one; a global item at 0, 0 means "here" and has none), or None."""
    for item in items:
        if not has_position(item):
            continue
        if item.frame in GLOBAL_FRAMES:
            return item.seq, GeoPoint(item.lat_deg, item.lon_deg, 0.0)
        position_enu_m = item_position_enu(item, ltp)
        if position_enu_m is not None:
            return item.seq, ltp.to_geo(position_enu_m)
    return None


def first_waypoint_check(
    items: tuple[MissionItem, ...] | list[MissionItem],
    here_enu_m: Vec3,
    ltp: LocalTangentPlane,
    limit_m: float,
) -> MissionResult:
    """ACCEPTED, or the MAV_MISSION_RESULT and sentence refusing a mission whose first
    waypoint is farther than ``limit_m`` from ``here_enu_m`` (``limit_m`` <= 0: no check)."""
    if limit_m <= 0.0:
        return ACCEPTED
    first = first_waypoint(items, ltp)
    if first is None:
        return ACCEPTED
    seq, point = first
    distance_m = surface_distance_m(ltp.to_geo(here_enu_m), point)
    if distance_m <= limit_m:
        return ACCEPTED
    return MissionResult(
        TOO_FAR_RESULT,
        f"first waypoint too far away: item {seq} is {format_distance(distance_m)} from the"
        f" vehicle, MIS_DIST_1WP is {limit_m:g} m",
    )


def reposition_refusal(
    target: GeoPoint, here: GeoPoint, limit_m: float, what: str = "reposition"
) -> str | None:
    """None, or why a DO_REPOSITION (or another ``what``: an offboard global setpoint) to the
    point under ``target`` is refused: farther than ``limit_m`` from the vehicle at ``here``
    (``limit_m`` <= 0: no check)."""
    if limit_m <= 0.0:
        return None
    distance_m = surface_distance_m(here, target)
    if distance_m <= limit_m:
        return None
    return (
        f"{what} refused: target too far away, {format_distance(distance_m)} from the"
        f" vehicle, NAV_REPOS_DIST is {limit_m:g} m"
    )
