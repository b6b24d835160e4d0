"""The mission executor with an ideal vehicle (navigation = reference): frames, sequencing,
acceptance, hold times, DO_JUMP, DO_CHANGE_SPEED, the inserted takeoff and the final landing.

The closed-loop flights with the real plant are in test_navigator.py.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.guidance.reference import FlatReference
from fcu.mission.executor import (
    CurrentChanged,
    ItemReached,
    MissionExecutor,
    StatusText,
    item_position_enu,
    yaw_enu_from_mission_deg,
)
from fcu.mission.flight_tasks import TaskKind
from fcu.mission.items import MissionItem, validate_mission
from fcu.mission.nav_params import NavParams
from sim_bridge.common.geodesy import JEZERO_HOME, GeoPoint, LocalTangentPlane, to_degE7
from sim_bridge.common.state import Vec3, VehicleState

LTP = LocalTangentPlane(JEZERO_HOME)
DT_S = 0.01  # the executor is time-based; 100 Hz resolves every gate below
DEGE7_STEP_M = 0.006  # one degE7 of latitude on Mars is 5.9 mm: the rounding of a global item
NAN = math.nan


def global_item(
    seq: int, command: int, east_m: float, north_m: float, alt_m: float, **params
) -> MissionItem:
    """An item in frame 6 (degE7, altitude above home) at the given ENU point."""
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return MissionItem(
        seq,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        command,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
        z=alt_m,
        **params,
    )


def waypoint(seq: int, east_m: float, north_m: float, alt_m: float, **params) -> MissionItem:
    params.setdefault("param4", NAN)
    return global_item(seq, mavlink2.MAV_CMD_NAV_WAYPOINT, east_m, north_m, alt_m, **params)


def do_item(seq: int, command: int, **params) -> MissionItem:
    return MissionItem(seq, mavlink2.MAV_FRAME_MISSION, command, **params)


def ideal_nav(t_s: float, ref: FlatReference) -> VehicleState:
    return VehicleState(
        t_s, ref.pos_enu_m, ref.vel_enu_mps, (0.0, 0.0, ref.yaw_rad), (0.0, 0.0, ref.yaw_rate_rad_s)
    )


@dataclass
class Run:
    """A mission flown by an ideal vehicle; what happened, step by step."""

    executor: MissionExecutor
    t_s: float = 0.0
    refs: list[tuple[float, FlatReference, int]] = field(default_factory=list)  # (t, ref, seq)
    events: list[tuple[float, object]] = field(default_factory=list)

    def fly(self, timeout_s: float, *, stuck_at: Vec3 | None = None) -> None:
        """Step until the mission is finished or ``timeout_s`` of simulated time has passed.

        A vehicle on the ground below 1 cm counts as landed. ``stuck_at`` freezes the
        navigation position there (a vehicle that cannot reach its waypoint).
        """
        ref = self.executor.last_reference
        assert ref is not None
        end_s = self.t_s + timeout_s
        while self.t_s < end_s and not self.executor.finished:
            nav = ideal_nav(self.t_s, ref)
            if stuck_at is not None:
                nav = VehicleState(self.t_s, stuck_at, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
            landed = abs(ref.pos_enu_m[2]) < 0.01 and math.hypot(*ref.vel_enu_mps) < 0.01
            ref, events = self.executor.update(self.t_s, nav, landed=landed)
            self.refs.append((self.t_s, ref, self.executor.current_seq))
            self.events.extend((self.t_s, e) for e in events)
            self.t_s += DT_S

    def reached(self) -> list[int]:
        return [e.seq for _, e in self.events if isinstance(e, ItemReached)]


def start(
    items: tuple[MissionItem, ...], *, on_ground: bool = True, at: Vec3 = (0.0, 0.0, 0.0), **kw
) -> Run:
    assert validate_mission(items).accepted, validate_mission(items).reason
    executor = MissionExecutor(items, LTP, NavParams(**kw))
    ref = FlatReference.hold(at)
    executor.start(0.0, ref, on_ground=on_ground)
    return Run(executor)


# -- coordinates ---------------------------------------------------------------------------------


def test_global_relative_item_is_at_its_point_above_home() -> None:
    """Given an item 3 m east, 4 m north at 2 m above home in frame 6, its ENU point is that,
    to the degE7 rounding."""
    item = waypoint(0, 3.0, 4.0, 2.0)
    assert item_position_enu(item, LTP) == pytest.approx((3.0, 4.0, 2.0), abs=DEGE7_STEP_M)


def test_global_item_altitude_is_above_the_sphere() -> None:
    """Given home 100 m above the Mars sphere, an item in frame 5 at z = 103 m is 3 m above
    home, and one in frame 6 at z = 3 m is too."""
    ltp = LocalTangentPlane(GeoPoint(JEZERO_HOME.lat_deg, JEZERO_HOME.lon_deg, 100.0))
    lat, lon = to_degE7(JEZERO_HOME.lat_deg, kind="lat"), to_degE7(JEZERO_HOME.lon_deg, kind="lon")
    absolute = MissionItem(
        0, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_CMD_NAV_WAYPOINT, x=lat, y=lon, z=103.0
    )
    relative = MissionItem(
        0,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_CMD_NAV_WAYPOINT,
        x=lat,
        y=lon,
        z=3.0,
    )
    assert item_position_enu(absolute, ltp) == pytest.approx((0.0, 0.0, 3.0), abs=1e-6)
    assert item_position_enu(relative, ltp) == pytest.approx((0.0, 0.0, 3.0), abs=1e-6)


def test_local_ned_item_is_metres_times_1e4_north_east_down() -> None:
    """Given LOCAL_NED x = 2 m north, y = -1.5 m east (x 1e4), z = -3 m, ENU is (-1.5, 2, 3)."""
    item = MissionItem(
        0, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT, x=20_000, y=-15_000, z=-3.0
    )
    assert item_position_enu(item, LTP) == pytest.approx((-1.5, 2.0, 3.0))
    assert item_position_enu(do_item(0, mavlink2.MAV_CMD_DO_JUMP), LTP) is None


@pytest.mark.parametrize(
    ("ned_deg", "enu_rad"),
    [(0.0, math.pi / 2), (90.0, 0.0), (180.0, -math.pi / 2), (-90.0, math.pi)],
)
def test_mission_yaw_degrees_ned_become_enu_radians(ned_deg, enu_rad) -> None:
    """Given a MAVLink heading (deg from north, clockwise), the ENU yaw is pi/2 minus it."""
    assert yaw_enu_from_mission_deg(ned_deg) == pytest.approx(enu_rad)
    assert yaw_enu_from_mission_deg(NAN) is None


# -- sequencing ----------------------------------------------------------------------------------


def test_mission_started_on_the_ground_takes_off_to_the_first_waypoint_altitude_first() -> None:
    """Given a first waypoint at 4 m (above NAV_TKO_ALT) 2 m east, when the mission starts on
    the ground, then the vehicle first climbs straight up to 4 m, then flies there; the
    inserted takeoff is not a mission item, so no ItemReached is reported for it."""
    run = start((waypoint(0, 2.0, 0.0, 4.0),))
    assert run.executor.task_kind is TaskKind.TAKEOFF
    run.fly(40.0)
    climb = list(
        itertools.takewhile(lambda ref: ref.pos_enu_m[2] < 3.999, (r for _, r, _ in run.refs))
    )
    assert climb
    assert all(abs(ref.pos_enu_m[0]) < 1e-9 for ref in climb)
    assert run.reached() == [0]
    assert run.executor.finished


def test_waypoints_are_reached_in_order_then_the_vehicle_lands() -> None:
    """Given three waypoints, they are reached in order; each ItemReached comes with the
    vehicle within the acceptance radius; after the last the vehicle lands and the mission
    completes."""
    items = (
        waypoint(0, 2.0, 0.0, 2.5),
        waypoint(1, 2.0, 2.0, 3.0),
        waypoint(2, 0.0, 2.0, 2.5, param2=0.3),
    )
    run = start(items)
    run.fly(80.0)
    assert run.reached() == [0, 1, 2]
    assert run.executor.finished
    final = run.refs[-1][1]
    assert final.pos_enu_m == pytest.approx((0.0, 2.0, 0.0), abs=DEGE7_STEP_M)
    texts = [e.text for _, e in run.events if isinstance(e, StatusText)]
    assert texts == ["mission complete"]
    changes = [e.seq for _, e in run.events if isinstance(e, CurrentChanged)]
    assert changes == [1, 2]


def test_hold_time_runs_after_the_item_is_reached() -> None:
    """Given a 1.5 s hold at waypoint 0, the next item becomes current 1.5 s after
    ItemReached(0), within one step."""
    run = start((waypoint(0, 1.0, 0.0, 2.5, param1=1.5), waypoint(1, 0.0, 0.0, 2.5)))
    run.fly(60.0)
    t_reached = next(t for t, e in run.events if e == ItemReached(0))
    t_next = next(t for t, e in run.events if e == CurrentChanged(1))
    assert t_next - t_reached == pytest.approx(1.5, abs=DT_S * 1.01)


def test_waypoint_is_not_reached_while_the_vehicle_is_outside_the_radius() -> None:
    """Given a vehicle whose navigation position stays 1 m from the waypoint (radius 0.5 m),
    when the trajectory has long arrived, then no ItemReached is reported."""
    run = start((waypoint(0, 0.0, 0.0, 2.5),), on_ground=False, at=(0.0, 0.0, 2.5))
    run.fly(10.0, stuck_at=(1.0, 0.0, 2.5))
    assert run.reached() == []
    assert not run.executor.finished


def test_do_jump_repeats_the_items_its_count_of_times() -> None:
    """Given A, B, DO_JUMP(to A, repeat 2), C, the items reached are A B A B A B C."""
    items = (
        waypoint(0, 1.0, 0.0, 2.5),
        waypoint(1, 1.0, 1.0, 2.5),
        do_item(2, mavlink2.MAV_CMD_DO_JUMP, param1=0.0, param2=2.0),
        waypoint(3, 0.0, 1.0, 2.5),
    )
    run = start(items)
    run.fly(120.0)
    assert run.reached() == [0, 1, 0, 1, 0, 1, 3]
    assert run.executor.finished


def test_do_change_speed_sets_the_cruise_speed_of_the_following_legs() -> None:
    """Given DO_CHANGE_SPEED 0.5 m/s before a 3 m leg and -2 (back to NAV_SPEED) before the
    next one, the first leg's top speed is 0.5 m/s and the second's is above it again."""
    items = (
        waypoint(0, 0.0, 0.0, 2.5),
        do_item(1, mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=0.5),
        waypoint(2, 3.0, 0.0, 2.5),
        do_item(3, mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=-2.0),
        waypoint(4, 3.0, 3.0, 2.5),
    )
    run = start(items)
    run.fly(80.0)
    assert run.reached() == [0, 2, 4]

    def top_speed(seq: int) -> float:
        return max(math.hypot(*ref.vel_enu_mps) for _, ref, s in run.refs if s == seq)

    assert top_speed(2) == pytest.approx(0.5, abs=0.01)
    assert top_speed(4) > 1.0


def test_takeoff_item_at_here_climbs_then_land_item_flies_to_its_point_and_lands() -> None:
    """Given TAKEOFF (x = y = 0: here) to 3 m and LAND at a point 2 m north, the vehicle climbs
    straight up, flies to the point at the same altitude, and ItemReached(1) comes only at
    touchdown there; the mission then completes."""
    items = (
        MissionItem(
            0,
            mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            mavlink2.MAV_CMD_NAV_TAKEOFF,
            param1=NAN,
            param4=NAN,
            z=3.0,
        ),
        global_item(1, mavlink2.MAV_CMD_NAV_LAND, 0.0, 2.0, 0.0, param4=NAN),
    )
    run = start(items, at=(1.0, 0.0, 0.0))
    run.fly(60.0)
    assert run.reached() == [0, 1]
    t_touch = next(t for t, e in run.events if e == ItemReached(1))
    final = run.refs[-1][1]
    assert final.pos_enu_m == pytest.approx((0.0, 2.0, 0.0), abs=DEGE7_STEP_M)
    assert next(ref.pos_enu_m[2] for t, ref, _ in run.refs if t == t_touch) < 0.01
    cruise = [ref for _, ref, _ in run.refs if abs(ref.pos_enu_m[0] - 1.0) > 0.01]
    assert min(ref.pos_enu_m[2] for ref in cruise if ref.pos_enu_m[1] < 1.99) > 2.99
    assert run.executor.finished


def test_return_item_climbs_to_the_return_altitude_flies_home_and_lands() -> None:
    """Given a waypoint 2 m east at 2.5 m and then RTL, the return climbs to NAV_RTL_ALT (5 m)
    before it leaves, lands at home and completes with ItemReached(1) at touchdown."""
    run = start((waypoint(0, 2.0, 0.0, 2.5), do_item(1, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH)))
    run.fly(80.0)
    assert run.reached() == [0, 1]
    ret = [ref for _, ref, seq in run.refs if seq == 1]
    leaving = [ref for ref in ret if 0.01 < ref.pos_enu_m[0] < 2.0 - DEGE7_STEP_M]
    assert min(ref.pos_enu_m[2] for ref in leaving) == pytest.approx(5.0, abs=1e-6)
    assert ret[-1].pos_enu_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_set_current_turns_a_running_mission_to_the_new_item() -> None:
    """Given a mission flying to item 0, when item 2 is made current, CurrentChanged(2) is
    reported and item 1 is never reached."""
    items = (waypoint(0, 3.0, 0.0, 2.5), waypoint(1, 3.0, 3.0, 2.5), waypoint(2, 0.0, 1.0, 2.5))
    run = start(items, on_ground=False, at=(0.0, 0.0, 2.5))
    run.fly(1.0)
    run.executor.set_current(2)
    run.fly(60.0)
    assert CurrentChanged(2) in [e for _, e in run.events]
    assert run.reached() == [2]


def test_a_jump_loop_without_navigation_items_stops_the_mission_and_lands() -> None:
    """Given two DO_JUMPs jumping to each other (a loop that flies nowhere), the executor
    stops with an error text and lands instead of spinning."""
    items = (
        waypoint(0, 0.0, 0.0, 2.5),
        do_item(1, mavlink2.MAV_CMD_DO_JUMP, param1=2.0, param2=100_000.0),
        do_item(2, mavlink2.MAV_CMD_DO_JUMP, param1=1.0, param2=100_000.0),
    )
    run = start(items, on_ground=False, at=(0.0, 0.0, 2.5))
    run.fly(40.0)
    errors = [
        e
        for _, e in run.events
        if isinstance(e, StatusText) and e.severity == mavlink2.MAV_SEVERITY_ERROR
    ]
    assert len(errors) == 1
    assert run.executor.finished
    assert run.refs[-1][1].pos_enu_m[2] == pytest.approx(0.0)
