"""The mission items of PX4 multicopter plans: region of interest, CONDITION_YAW, loiters,
NAV_DELAY and DO_SET_HOME; validated, then flown by the real plant in closed loop.

The loop is test_navigator's (still air, ideal navigation), so headings settle to well under
a degree: 2 deg (YAW_TOL_DEG) catches a wrong target or a turn the wrong way round (which
would be off by tens of degrees) while allowing the controller's small lag.
"""

from __future__ import annotations

import itertools
import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from test_navigator import LTP, NAN, POS_TOL_M, Flight, do_item, waypoint

from fcu.guidance.reference import FlatReference
from fcu.mission.flight_modes import FlightMode
from fcu.mission.items import MissionItem, validate_mission
from fcu.mission.nav_params import NavParams
from fcu.mission.navigator import ItemReached
from fcu.mission.orbit import OrbitTask
from sim_bridge.common.geodesy import to_degE7

YAW_TOL_DEG = 2.0
ROI = mavlink2.MAV_CMD_DO_SET_ROI_LOCATION


def positional(seq: int, command: int, east_m: float, north_m: float, alt_m: float, **params):
    return MissionItem.from_fields(
        **{**waypoint(seq, east_m, north_m, alt_m, **params).to_fields(), "command": command}
    )


def yaw_ned_deg(flight: Flight) -> float:
    """The vehicle's true heading, MAVLink's way (deg from north, clockwise, 0..360)."""
    yaw_enu = flight.state.euler_rad[2]
    return math.degrees(math.pi / 2.0 - yaw_enu) % 360.0


def bearing_deg(frm, to) -> float:
    return math.degrees(math.atan2(to[0] - frm[0], to[1] - frm[1])) % 360.0


def angle_error_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


# -- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("item", "code", "words"),
    [
        (
            do_item(0, mavlink2.MAV_CMD_NAV_DELAY, param1=-1.0),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "no UTC clock",
        ),
        (
            do_item(0, mavlink2.MAV_CMD_CONDITION_YAW, param1=90.0, param3=2.0),
            mavlink2.MAV_MISSION_INVALID_PARAM3,
            "direction 2 must be -1, 0 or 1",
        ),
        (
            do_item(0, mavlink2.MAV_CMD_CONDITION_YAW, param1=400.0),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "absolute heading 400 deg",
        ),
        (
            do_item(0, mavlink2.MAV_CMD_DO_SET_SERVO, param1=5.0),
            mavlink2.MAV_MISSION_UNSUPPORTED,
            "command 183 is refused: this vehicle has no servo outputs",
        ),
        (
            do_item(0, mavlink2.MAV_CMD_DO_VTOL_TRANSITION),
            mavlink2.MAV_MISSION_UNSUPPORTED,
            "is no VTOL",
        ),
        (
            do_item(0, ROI),
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
            "needs a position but frame is MISSION",
        ),
        (
            do_item(0, mavlink2.MAV_CMD_DO_SET_HOME, param1=0.0),
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
            "needs a position",
        ),
        (
            positional(0, mavlink2.MAV_CMD_NAV_LOITER_TURNS, 1, 1, 3, param1=-2.0),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "param1 turns -2 must not be less than 0",
        ),
    ],
    ids=[
        "delay-tod",
        "yaw-dir",
        "yaw-range",
        "servo",
        "vtol",
        "roi-no-pos",
        "home-no-pos",
        "turns",
    ],
)
def test_items_that_cannot_be_flown_are_refused_naming_why(item, code, words):
    result = validate_mission((item,))
    assert result.code == code
    assert result.reason.startswith("item 0:") and words in result.reason


def test_the_new_items_are_accepted():
    items = (
        positional(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 3),
        positional(1, ROI, 10, 10, 0),
        do_item(2, mavlink2.MAV_CMD_DO_SET_ROI_NONE),
        do_item(3, mavlink2.MAV_CMD_CONDITION_YAW, param1=90.0, param2=10.0, param3=1.0),
        positional(4, mavlink2.MAV_CMD_NAV_LOITER_TURNS, 1, 1, 3, param1=1.0, param3=2.0),
        positional(5, mavlink2.MAV_CMD_NAV_LOITER_UNLIM, 1, 1, 3),
        do_item(6, mavlink2.MAV_CMD_NAV_DELAY, param1=3.0, param2=-1, param3=-1, param4=-1),
        do_item(7, mavlink2.MAV_CMD_DO_SET_HOME, param1=1.0),
        positional(8, mavlink2.MAV_CMD_DO_SET_HOME, 2, 2, 0, param1=0.0),
    )
    assert validate_mission(items).accepted


# -- flights ----------------------------------------------------------------------------------


def test_roi_turns_the_vehicle_to_face_it_at_every_waypoint_until_cleared():
    """Given an ROI 10 m north of home, waypoints east and west of it end facing it; after
    DO_SET_ROI_NONE the last waypoint keeps the heading it had (param4 NaN)."""
    roi = (0.0, 10.0)
    items = (
        positional(0, ROI, roi[0], roi[1], 0.0),
        waypoint(1, 4.0, 0.0, 2.5),
        waypoint(2, -4.0, 2.0, 2.5, param1=1.0),
        do_item(3, mavlink2.MAV_CMD_DO_SET_ROI_NONE),
        waypoint(4, -4.0, -2.0, 2.5, param1=1.0),
    )
    flight = Flight()
    flight.navigator.set_mission(items, 0, flight.t_s, flight.state)
    flight.set_mode(FlightMode.MISSION)
    headings = {}
    for seq in (1, 2, 4):
        flight.wait(
            lambda out, s=seq: any(isinstance(e, ItemReached) and e.seq == s for e in out.events),
            60.0,
            f"waiting for item {seq}",
        )
        flight.run_for(1.0)  # inside the hold; the heading has settled
        headings[seq] = (yaw_ned_deg(flight), flight.state.pos_enu_m)
    for seq in (1, 2):
        yaw, pos = headings[seq]
        want = bearing_deg(pos, roi)
        assert angle_error_deg(yaw, want) < YAW_TOL_DEG, (
            f"item {seq}: yaw {yaw:.1f}, ROI {want:.1f}"
        )
    assert angle_error_deg(headings[4][0], headings[2][0]) < YAW_TOL_DEG


@pytest.mark.parametrize(
    ("params", "expected_deg", "way"),
    [
        ((270.0, 0.0, 0.0, 0.0), 270.0, -1),  # absolute, the short way from 90: ccw
        ((270.0, 0.0, 1.0, 0.0), 270.0, 1),  # absolute, asked clockwise: the long way
        ((200.0, 0.0, 1.0, 1.0), 290.0, 1),  # relative 200 deg clockwise from 90
        ((45.0, 0.0, -1.0, 1.0), 45.0, -1),  # relative 45 deg counter-clockwise
    ],
    ids=["abs-short", "abs-cw", "rel-cw-200", "rel-ccw"],
)
def test_condition_yaw_turns_in_place_the_way_asked(params, expected_deg, way):
    """The vehicle starts facing east (90 deg) on the pad; the heading's sweep from 90 deg to
    the target must go the asked way (clockwise: the NED heading increases)."""
    items = (
        positional(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 2.5),
        do_item(
            1,
            mavlink2.MAV_CMD_CONDITION_YAW,
            param1=params[0],
            param2=params[1],
            param3=params[2],
            param4=params[3],
        ),
        waypoint(2, 0.0, 0.0, 2.5, param1=1.0),
    )
    flight = Flight()
    flight.navigator.set_mission(items, 0, flight.t_s, flight.state)
    flight.set_mode(FlightMode.MISSION)
    flight.wait(
        lambda out: any(isinstance(e, ItemReached) and e.seq == 1 for e in out.events),
        60.0,
        "waiting for the turn",
    )
    yaw = yaw_ned_deg(flight)
    assert angle_error_deg(yaw, expected_deg) < YAW_TOL_DEG, f"heading {yaw:.1f} deg"
    # the sweep: unwrapped NED heading over the flight, its net change has the asked sign
    yaws = [math.pi / 2.0 - nav.euler_rad[2] for _, _, nav in flight.log]
    net_deg = math.degrees(yaws[-1] - yaws[0])
    assert net_deg * way > 0.0, f"turned {net_deg:.1f} deg, wanted sign {way}"
    assert flight.state.pos_enu_m[:2] == pytest.approx((0.0, 0.0), abs=POS_TOL_M)


def test_loiter_unlim_holds_until_another_mode():
    items = (
        positional(0, mavlink2.MAV_CMD_NAV_LOITER_UNLIM, 2.0, 1.0, 2.5, param4=NAN),
        waypoint(1, 0.0, 0.0, 2.5),
    )
    flight = Flight()
    flight.navigator.set_mission(items, 0, flight.t_s, flight.state)
    flight.set_mode(FlightMode.MISSION)
    flight.wait(
        lambda out: out.mission_seq == 0 and any(isinstance(e, ItemReached) for e in out.events),
        40.0,
        "waiting for the loiter point",
    )
    flight.run_for(30.0)  # far beyond any hold time: still there, still item 0
    assert flight.out is not None and flight.out.mission_seq == 0
    assert flight.state.pos_enu_m == pytest.approx((2.0, 1.0, 2.5), abs=POS_TOL_M)
    flight.set_mode(FlightMode.RTL)
    flight.wait_landed(60.0)


def test_loiter_turns_flies_circles_of_the_radius_the_way_asked():
    """Given 2 turns of radius 3 m clockwise about (0, 5), from the entry point (3, 5) on the
    track stays within 5 cm of the circle (the reference is on it; in still air FESO tracks to
    millimetres; a wrong radius or centre is off by metres), sweeps 2 turns clockwise, and
    the item is reached after that."""
    centre = (0.0, 5.0)
    items = (
        positional(
            0, mavlink2.MAV_CMD_NAV_LOITER_TURNS, centre[0], centre[1], 2.5, param1=2.0, param3=3.0
        ),
        waypoint(1, 0.0, 0.0, 2.5),
    )
    flight = Flight()
    flight.fly_mission(items, timeout_s=120.0)
    on_circle = []
    started = False
    for _, out, nav in flight.log:
        if out.mission_seq != 0:
            break
        r = math.hypot(nav.pos_enu_m[0] - centre[0], nav.pos_enu_m[1] - centre[1])
        started = started or math.dist(nav.pos_enu_m[:2], (3.0, 5.0)) < POS_TOL_M
        if started:
            angle = math.atan2(nav.pos_enu_m[1] - centre[1], nav.pos_enu_m[0] - centre[0])
            on_circle.append((r, angle))
    assert on_circle, "the vehicle never reached the circle"
    worst = max(abs(r - 3.0) for r, _ in on_circle)
    assert worst < 0.05, f"track {worst:.3f} m off the circle"
    angles = [a for _, a in on_circle]
    swept = sum(math.remainder(b - a, math.tau) for a, b in itertools.pairwise(angles))
    assert swept == pytest.approx(-2 * math.tau, abs=0.3), f"swept {math.degrees(swept):.0f} deg"


def test_nav_delay_waits_in_place_for_its_seconds():
    items = (
        waypoint(0, 2.0, 0.0, 2.5),
        do_item(1, mavlink2.MAV_CMD_NAV_DELAY, param1=5.0, param2=-1, param3=-1, param4=-1),
        waypoint(2, 0.0, 0.0, 2.5),
    )
    flight = Flight()
    flight.fly_mission(items, timeout_s=90.0)
    times = {e.seq: t for t, e, _ in flight.events() if isinstance(e, ItemReached)}
    waited = times[2] - times[1]
    # item 1 is reached at once (the brake from rest is a hold), item 2's 2 m leg at 2 m/s
    # with 1 m/s^2 takes 2.5-4 s more: the delay shows as 5 s on top of that
    assert 7.0 < waited < 10.0, f"{waited:.2f} s from the delay to the next waypoint"
    positions = [nav.pos_enu_m for t, _, nav in flight.log if times[1] <= t <= times[1] + 5.0]
    assert max(math.dist(p, (2.0, 0.0, 2.5)) for p in positions) < POS_TOL_M


def test_do_set_home_moves_where_the_return_goes():
    home = (3.0, -2.0)
    geo = LTP.to_geo((home[0], home[1], 0.0))
    set_home = MissionItem(
        1,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_CMD_DO_SET_HOME,
        param1=0.0,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
    )
    items = (
        waypoint(0, 1.0, 1.0, 2.5),
        set_home,
        MissionItem(2, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    )
    flight = Flight()
    flight.fly_mission(items, timeout_s=90.0)
    assert flight.state.pos_enu_m == pytest.approx((*home, 0.0), abs=POS_TOL_M)
    assert flight.navigator.home_enu_m[:2] == pytest.approx(home, abs=0.01)


@pytest.mark.parametrize("radius_m", [1.5, 10.0])
def test_orbit_reference_is_consistent_within_the_limit_and_ends_at_rest(radius_m):
    """The orbit's closed-form derivatives match finite differences of the one below (to
    1e-3 of their scale, far above the 1e-5 s step's truncation error), its acceleration
    stays within NAV_ACCEL, and one turn ends at rest where it began."""
    params = NavParams()
    start = FlatReference.hold((radius_m, 0.0, 3.0), 0.3)
    task = OrbitTask(0.0, start, (0.0, 0.0, 3.0), 1.0, True, 2.5, params)
    step = 1e-5
    pairs = (
        ("pos_enu_m", "vel_enu_mps"),
        ("vel_enu_mps", "acc_enu_mps2"),
        ("acc_enu_mps2", "jerk_enu_mps3"),
        ("jerk_enu_mps3", "snap_enu_mps4"),
    )
    samples = [task.duration_s * k / 97 for k in range(98)]
    for t in samples:
        a, b = task.reference_at(t), task.reference_at(t + step)
        assert math.hypot(*a.acc_enu_mps2) <= params.accel_mps2
        for value, derivative in pairs:
            numeric = [(q - p) / step for p, q in zip(getattr(a, value), getattr(b, value))]
            assert numeric == pytest.approx(getattr(a, derivative), abs=1e-3), (t, derivative)
    end = task.reference_at(task.duration_s + 1.0)
    assert end.pos_enu_m == pytest.approx((radius_m, 0.0, 3.0), abs=1e-9)
    assert end.vel_enu_mps == (0.0, 0.0, 0.0) and end.yaw_rad == 0.3


def test_a_waypoint_without_altitude_is_flown_at_the_altitude_of_the_leg_before():
    """Given a frame-0 waypoint whose altitude is NaN (QGC's null, as in its PX4 test plan),
    the mission is accepted and the waypoint is reached level with the one before (2.5 m)."""
    items = (
        waypoint(0, 2.0, 0.0, 2.5),
        MissionItem.from_fields(**{**waypoint(1, 2.0, 3.0, 0.0).to_fields(), "frame": 0, "z": NAN}),
    )
    assert validate_mission(items).accepted
    flight = Flight()
    flight.fly_mission(items, timeout_s=60.0)
    (reached,) = [nav for seq, nav in flight.reached() if seq == 1]
    assert reached.pos_enu_m == pytest.approx((2.0, 3.0, 2.5), abs=POS_TOL_M)
