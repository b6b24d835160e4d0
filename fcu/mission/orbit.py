"""Turning in place and flying circles: the references of CONDITION_YAW and NAV_LOITER_TURNS.

Both are built from the navigator's own move primitives, so they keep its C4 continuity and
its speed, acceleration and yaw-rate limits:

- :func:`turn_steps`: a heading change as rest-to-rest yaw moves in place, each less than half
  a turn, so that a move that goes "the short way" goes the way asked, even for a relative turn
  of more than 180 deg.
- :func:`orbit_task`: circles about a centre through :data:`POINTS_PER_TURN` pass-through
  waypoints per turn (a regular polygon flown without stopping), from and back to the
  still reference it starts at, on the circle at the centre's altitude.

Angles on the wire are MAVLink's (deg, NED, clockwise from north); here yaw is ENU (rad from
east, counter-clockwise), so clockwise is a decreasing ENU yaw.
"""

from __future__ import annotations

import dataclasses
import math

from fcu.guidance.reference import FlatReference
from fcu.guidance.waypoints import Waypoint, WaypointTrajectory
from fcu.mission.flight_tasks import FlightTask, HoldTask, Step, TaskKind, TrajectoryTask, goto_task
from fcu.mission.nav_params import NavParams
from sim_bridge.common.frames import euler_ned_frd_to_enu_flu
from sim_bridge.common.state import Vec3

POINTS_PER_TURN = 12  # a 12-gon's pass-through speed keeps close to the circle's radius
_MAX_PART_RAD = 0.9 * math.pi  # each in-place yaw move stays clear of the half-turn ambiguity
_CLOCKWISE = 1.0
_COUNTER_CLOCKWISE = -1.0


def heading_change_rad(params: tuple[float, float, float, float], yaw_enu_rad: float) -> float:
    """The ENU yaw change (rad, signed) CONDITION_YAW's params ask for from ``yaw_enu_rad``.

    param1 angle (deg), param3 direction (1 clockwise, -1 counter-clockwise, 0 shortest),
    param4 1 relative to the heading now, 0 absolute (deg from north, clockwise).
    """
    angle_deg, _, direction, relative = params
    if relative == 1.0:
        # a relative angle turns clockwise unless asked counter-clockwise (common.xml)
        sign = _COUNTER_CLOCKWISE if direction == _COUNTER_CLOCKWISE else _CLOCKWISE
        return -sign * math.radians(angle_deg)
    target = euler_ned_frd_to_enu_flu((0.0, 0.0, math.radians(angle_deg)))[2]
    change = math.remainder(target - yaw_enu_rad, math.tau)
    if direction == _CLOCKWISE and change > 0.0:
        change -= math.tau
    elif direction == _COUNTER_CLOCKWISE and change < 0.0:
        change += math.tau
    return change


def turn_steps(params: tuple[float, float, float, float], nav: NavParams) -> list[Step]:
    """Steps that turn in place as CONDITION_YAW's params say, at most at param2 deg/s."""
    rate_deg_s = params[1]
    limits = nav
    if rate_deg_s > 0.0:
        limits = dataclasses.replace(
            nav, yaw_rate_rad_s=min(nav.yaw_rate_rad_s, math.radians(rate_deg_s))
        )
    plan: dict[str, float] = {}  # the parts and the end yaw, decided by the first part

    def part(index: int) -> Step:
        def build(t0_s: float, ref: FlatReference) -> FlightTask:
            if index == 0:  # the change is decided from the heading after the brake
                change = heading_change_rad(params, ref.yaw_rad)
                plan["parts"] = max(1, math.ceil(abs(change) / _MAX_PART_RAD))
                plan["end"] = ref.yaw_rad + change
            parts = int(plan["parts"])
            if index >= parts:
                return HoldTask(ref)
            remaining = plan["end"] - ref.yaw_rad
            yaw = ref.yaw_rad + remaining / (parts - index)
            return goto_task(t0_s, ref, ref.pos_enu_m, yaw, limits.speed_mps, limits)

        return build

    # an absolute heading is at most a full turn away (3 parts); a relative turn may be more
    angle_rad = abs(math.radians(params[0]))
    count = math.ceil(angle_rad / _MAX_PART_RAD) if params[3] == 1.0 else 3
    return [part(i) for i in range(count)]


def orbit_task(
    t0_s: float,
    start: FlatReference,
    centre_enu_m: Vec3,
    turns: float,
    clockwise: bool,
    speed_mps: float,
    params: NavParams,
) -> FlightTask:
    """``turns`` circles about ``centre_enu_m`` through the still ``start`` (on the circle),
    ending back at rest where it began, heading kept."""
    x0, y0, z0 = start.pos_enu_m
    cx, cy = centre_enu_m[0], centre_enu_m[1]
    radius = math.hypot(x0 - cx, y0 - cy)
    phase0 = math.atan2(y0 - cy, x0 - cx)
    sign = -1.0 if clockwise else 1.0
    points = max(1, round(turns * POINTS_PER_TURN))
    waypoints = [Waypoint(start.pos_enu_m, start.yaw_rad)]
    for k in range(1, points + 1):
        angle = phase0 + sign * math.tau * k / POINTS_PER_TURN
        last = k == points
        pos = (cx + radius * math.cos(angle), cy + radius * math.sin(angle), z0)
        waypoints.append(Waypoint(pos, None, pass_through=not last))
    trajectory = WaypointTrajectory(
        waypoints,
        speed_max_mps=speed_mps,
        accel_max_mps2=params.accel_mps2,
        yaw_rate_max_rad_s=params.yaw_rate_rad_s,
    )
    return TrajectoryTask(TaskKind.MOVE, trajectory, t0_s)
