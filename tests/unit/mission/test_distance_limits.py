"""MIS_DIST_1WP and NAV_REPOS_DIST: how far a mission's first waypoint and a DO_REPOSITION
target may be from the vehicle (fcu.mission.distance_limits), the mission protocol's hook and
the commander's answer.

The acceptance case of the limit: PX4 SITL's home (Zurich, 47.397742 N 8.545594 E), which
MAVSDK's examples use, is 3,689 km from Jezero along the Mars sphere.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from test_commander import LTP, REPOSITION, Vehicle

from fcu.commander import DENIED, CommandOutcome
from fcu.mission.distance_limits import (
    TOO_FAR_RESULT,
    first_waypoint,
    first_waypoint_check,
    format_distance,
    reposition_refusal,
)
from fcu.mission.items import MissionItem
from fcu.mission.nav_params import NavParams
from fcu.mission.protocol import MissionServer, Partner, SendAck, SendStatusText
from sim_bridge.common.geodesy import (
    JEZERO_HOME,
    MARS_RADIUS_M,
    GeoPoint,
    LocalTangentPlane,
    surface_distance_m,
    to_degE7,
)

ZURICH = GeoPoint(47.397742, 8.545594, 488.0)
JEZERO = LocalTangentPlane(JEZERO_HOME)
LIMIT_M = NavParams().first_wp_dist_max_m
GCS = Partner(255, 190)
WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
REL_ALT_INT = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
GLOBAL_INT = mavlink2.MAV_FRAME_GLOBAL_INT


def at(seq: int, geo: GeoPoint, command: int = WAYPOINT, frame: int = REL_ALT_INT) -> MissionItem:
    return MissionItem(
        seq,
        frame,
        command,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
        z=3.0,
    )


def east_of_home(seq: int, east_m: float, ltp: LocalTangentPlane = JEZERO) -> MissionItem:
    return at(seq, ltp.to_geo((east_m, 0.0, 0.0)))


# ---- the distance ----------------------------------------------------------------------------


def test_surface_distance_is_the_great_circle_on_the_mars_sphere() -> None:
    """A quarter meridian is pi R / 2; a degree of latitude is pi R / 180 (59.16 km); the
    distance is symmetric and ignores altitude."""
    pole, equator = GeoPoint(90.0, 0.0, 0.0), GeoPoint(0.0, 0.0, 5000.0)
    assert math.isclose(surface_distance_m(equator, pole), math.pi * MARS_RADIUS_M / 2)
    one_degree = surface_distance_m(GeoPoint(10.0, 5.0, 0.0), GeoPoint(11.0, 5.0, 0.0))
    assert math.isclose(one_degree, math.pi * MARS_RADIUS_M / 180, rel_tol=1e-12)
    assert surface_distance_m(ZURICH, JEZERO_HOME) == surface_distance_m(JEZERO_HOME, ZURICH)
    assert surface_distance_m(ZURICH, ZURICH) == 0.0


def test_zurich_is_3689_km_from_jezero() -> None:
    # 18.4447 N 77.4508 E to 47.3977 N 8.5456 E: cos c = sin 18.44 sin 47.40 + cos 18.44
    # cos 47.40 cos 68.91 = 0.4641, c = 62.35 deg of arc, 62.35 x 59.158 km = 3,689 km
    distance_m = surface_distance_m(ZURICH, JEZERO_HOME)
    assert 3_685e3 < distance_m < 3_692e3, distance_m


@pytest.mark.parametrize(
    ("distance_m", "text"),
    [(0.4, "0 m"), (899.6, "900 m"), (12_345.0, "12.3 km"), (1_712_345.0, "1,712 km")],
)
def test_distances_read_in_a_statustext(distance_m: float, text: str) -> None:
    assert format_distance(distance_m) == text


# ---- the first waypoint ----------------------------------------------------------------------


def test_the_zurich_mission_is_refused_at_jezero_and_accepted_at_zurich() -> None:
    """Given PX4 SITL's home coordinates as take-off and waypoint, when the vehicle is on the
    pad at Jezero, then the mission is refused naming item 0 and its distance; on the pad at
    Zurich (--home 47.397742,8.545594,488) it is accepted."""
    zurich = LocalTangentPlane(ZURICH)
    items = [
        at(0, ZURICH, mavlink2.MAV_CMD_NAV_TAKEOFF),
        east_of_home(1, 10.0, zurich),
        at(2, ZURICH, mavlink2.MAV_CMD_NAV_LAND),
    ]
    refused = first_waypoint_check(items, (0.0, 0.0, 0.0), JEZERO, LIMIT_M)
    assert refused.code == TOO_FAR_RESULT == mavlink2.MAV_MISSION_INVALID_PARAM5_X
    assert refused.reason.startswith("first waypoint too far away: item 0 is 3,689 km"), refused
    assert refused.reason.endswith("km from the vehicle, MIS_DIST_1WP is 900 m"), refused
    assert first_waypoint_check(items, (0.0, 0.0, 0.0), zurich, LIMIT_M).accepted


def test_the_limit_is_inclusive_and_measured_from_the_vehicle_not_home() -> None:
    """899 m away is accepted and 901 m refused (900 m limit); a vehicle 800 m east of home
    may start a mission 1,600 m east of home (800 m from it), and may not start one at home
    when it is 1,000 m away."""
    here = (0.0, 0.0, 0.0)
    assert first_waypoint_check([east_of_home(0, 899.0)], here, JEZERO, LIMIT_M).accepted
    assert not first_waypoint_check([east_of_home(0, 901.0)], here, JEZERO, LIMIT_M).accepted
    assert first_waypoint_check([east_of_home(0, 1600.0)], (800.0, 0, 5), JEZERO, LIMIT_M).accepted
    refused = first_waypoint_check([east_of_home(0, 0.0)], (1000.0, 0, 5), JEZERO, LIMIT_M)
    assert "item 0 is 1000 m from the vehicle" in refused.reason, refused


def test_only_the_first_positional_item_counts() -> None:
    """Items without a position (DO_CHANGE_SPEED, a global item at 0, 0, "here") are skipped;
    the second waypoint may be far (PX4's MIS_DIST_1WP is about the first one only)."""
    speed = MissionItem(0, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_DO_CHANGE_SPEED)
    here_takeoff = MissionItem(1, REL_ALT_INT, mavlink2.MAV_CMD_NAV_TAKEOFF, z=3.0)
    items = [speed, here_takeoff, east_of_home(2, 950.0), east_of_home(3, 5000.0)]
    seq, point = first_waypoint(items, JEZERO)
    # degE7 rounds to 1e-7 deg, 6 mm on Mars: the point is where the item says to 1 cm
    assert seq == 2 and math.isclose(surface_distance_m(point, JEZERO_HOME), 950.0, abs_tol=0.01)
    refused = first_waypoint_check(items, (0.0, 0.0, 0.0), JEZERO, LIMIT_M)
    assert "item 2 is 950 m" in refused.reason, refused
    assert first_waypoint_check(items[:2], (0.0, 0.0, 0.0), JEZERO, LIMIT_M).accepted


def test_a_local_ned_waypoint_is_measured_too() -> None:
    far_north = MissionItem(
        0, mavlink2.MAV_FRAME_LOCAL_NED, WAYPOINT, x=1200 * 10_000, y=0, z=-3.0
    )  # x north 1,200 m, in metres x 1e4
    refused = first_waypoint_check([far_north], (0.0, 0.0, 0.0), JEZERO, LIMIT_M)
    assert "item 0 is 1200 m" in refused.reason, refused


def test_a_limit_of_zero_disables_the_check() -> None:
    assert first_waypoint_check([at(0, ZURICH)], (0.0, 0.0, 0.0), JEZERO, 0.0).accepted
    assert reposition_refusal(ZURICH, JEZERO_HOME, 0.0) is None


def test_an_offboard_global_setpoint_is_refused_in_its_own_name() -> None:
    text = reposition_refusal(ZURICH, JEZERO_HOME, LIMIT_M, what="SET_POSITION_TARGET_GLOBAL_INT")
    assert text is not None and text.startswith(
        "SET_POSITION_TARGET_GLOBAL_INT refused: target too far away, 3,689 km from the vehicle"
    ), text
    assert reposition_refusal(JEZERO_HOME, JEZERO_HOME, LIMIT_M, what="x") is None


def test_the_mission_protocol_refuses_what_its_mission_check_refuses() -> None:
    """Given the node's check installed, when a valid mission to Zurich is uploaded at
    Jezero, then the final MISSION_ACK carries the check's code, a STATUSTEXT its sentence,
    and the active mission is unchanged."""
    server = MissionServer()
    server.mission_check = lambda items: first_waypoint_check(items, (0, 0, 0), JEZERO, LIMIT_M)
    server.on_count(0.0, GCS, 1)
    out = server.on_item_int(0.0, GCS, at(0, ZURICH))
    assert out[0] == SendAck(GCS, TOO_FAR_RESULT)
    assert isinstance(out[1], SendStatusText)
    assert out[1].text.startswith("mission rejected: first waypoint too far away: item 0 is")
    assert server.mission == () and server.counters.uploads_rejected == 1
    server.on_count(0.0, GCS, 1)
    out = server.on_item_int(0.0, GCS, east_of_home(0, 10.0))
    assert out[0] == SendAck(GCS, mavlink2.MAV_MISSION_ACCEPTED) and len(server.mission) == 1


# ---- DO_REPOSITION --------------------------------------------------------------------------


def test_a_reposition_beyond_nav_repos_dist_is_denied_naming_the_distance() -> None:
    """Given a hovering vehicle, when MAVSDK's goto sends DO_REPOSITION (COMMAND_INT, frame
    GLOBAL_INT, z AMSL) to Zurich, then it is DENIED with the distance and the limit, and the
    vehicle holds where it is; a target 500 m away is accepted."""
    vehicle = Vehicle()
    hover = vehicle.hovering()
    goto_params = (math.nan, 1.0, math.nan, 0.0)  # speed, CHANGE_MODE flag, -, yaw (rad)

    def goto(geo: GeoPoint) -> CommandOutcome:
        x, y = to_degE7(geo.lat_deg, kind="lat"), to_degE7(geo.lon_deg, kind="lon")
        return vehicle.int_(REPOSITION, GLOBAL_INT, x, y, geo.alt_m + 5.0, goto_params)

    outcome = goto(ZURICH)
    assert outcome.result == DENIED
    assert outcome.text is not None, outcome
    assert outcome.text.startswith("reposition refused: target too far away, 3,6"), outcome
    assert outcome.text.endswith("km from the vehicle, NAV_REPOS_DIST is 900 m"), outcome
    held = vehicle.settle(2.0, "after the refused reposition")
    assert math.dist(held.pos_enu_m, hover.pos_enu_m) < 1e-9, held
    near = goto(LTP.to_geo((500.0, 0.0, 0.0)))
    assert near == CommandOutcome(mavlink2.MAV_RESULT_ACCEPTED), near
