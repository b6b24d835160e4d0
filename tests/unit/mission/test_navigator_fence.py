"""The navigator with a geofence and rally points, flying the real plant in closed loop.

The loop is test_navigator's (CoaxialPlant, FESO, the mixer at 400 Hz, still air, ideal
navigation), so the thresholds are its: POS_TOL_M (2 cm) on a settled position.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from test_fence_geometry import FIELD, polygon_items
from test_navigator import (
    LTP,
    POS_TOL_M,
    Flight,
    waypoint,
)

from fcu.mission.fence.fence_items import RALLY_POINT
from fcu.mission.fence.fence_params import (
    GF_ACTION_HOLD,
    GF_ACTION_LAND,
    GF_ACTION_RETURN,
    GF_ACTION_WARN,
    GeofenceParams,
)
from fcu.mission.flight_modes import FlightMode
from fcu.mission.items import MissionItem
from fcu.mission.navigator import StatusText
from sim_bridge.common.geodesy import to_degE7

RALLY = mavlink2.MAV_MISSION_TYPE_RALLY


def rally(seq: int, east_m: float, north_m: float) -> MissionItem:
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return MissionItem(
        seq,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        RALLY_POINT,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
        z=5.0,
        mission_type=RALLY,
    )


def texts(flight: Flight) -> list[str]:
    return [e.text for _, e, _ in flight.events() if isinstance(e, StatusText)]


def breached(out) -> bool:
    return any(
        isinstance(e, StatusText) and e.text.startswith("geofence breached") for e in out.events
    )


def fenced_flight(action: int) -> Flight:
    """Airborne at 2.5 m over home inside a 6 m x 6 m inclusion square (±3 m)."""
    flight = Flight()
    small = tuple((e * 0.3, n * 0.3) for e, n in FIELD)
    flight.navigator.set_fence(polygon_items(small))
    flight.navigator.fence_params = GeofenceParams(action=action)
    flight.take_off()
    return flight


def fly_out(flight: Flight) -> None:
    """Reposition to 6 m east, beyond the fence's east edge at 3 m."""
    assert (
        flight.navigator.goto(flight.t_s, flight.state, (6.0, 0.0, 2.5), None, armed=True) is None
    )


@pytest.mark.parametrize(
    ("action", "mode", "words"),
    [
        (GF_ACTION_HOLD, FlightMode.HOLD, ": holding"),
        (GF_ACTION_LAND, FlightMode.LAND, ": landing"),
        (GF_ACTION_RETURN, FlightMode.RTL, ": returning"),
    ],
    ids=["hold", "land", "return"],
)
def test_a_breach_is_said_once_and_acted_on_as_gf_action_says(action, mode, words):
    """Given a ±3 m fence, when the vehicle is sent 6 m east, then on crossing x = 3 m the
    breach is said (CRITICAL) once and the vehicle goes into the GF_ACTION mode; in HOLD it
    stops within a braking distance of the fence (at 2 m/s and 1 m/s^2 the C4 brake needs
    about 1.05 v^2/a = 4.2 m; the move has not reached full speed by 3 m, so 3 m of
    overshoot is a bound), so it never reaches the 6 m target."""
    flight = fenced_flight(action)
    fly_out(flight)
    flight.wait(breached, 20.0, "waiting for the breach")
    assert flight.out is not None and flight.out.mode is mode
    breach_x = flight.state.pos_enu_m[0]
    assert 3.0 <= breach_x < 3.2, f"breach declared at x = {breach_x:.3f} m, the fence is at 3 m"
    said = [t for t in texts(flight) if t.startswith("geofence breached")]
    assert len(said) == 1 and said[0].endswith(words), said
    if mode is FlightMode.HOLD:
        flight.run_for(8.0)
        assert 3.0 < flight.state.pos_enu_m[0] < 6.0
        assert len([t for t in texts(flight) if t.startswith("geofence")]) == 1
    else:
        flight.wait_landed(60.0)
        x = flight.state.pos_enu_m[0]
        if mode is FlightMode.RTL:
            assert flight.state.pos_enu_m == pytest.approx((0.0, 0.0, 0.0), abs=POS_TOL_M)
        else:
            assert 3.0 < x < 6.0, f"landed at x = {x:.3f} m"


def test_warn_only_says_it_and_flies_on():
    flight = fenced_flight(GF_ACTION_WARN)
    fly_out(flight)
    flight.run_for(12.0)
    assert flight.state.pos_enu_m[0] == pytest.approx(6.0, abs=POS_TOL_M)
    assert [t for t in texts(flight) if t.startswith("geofence")] == [
        "geofence breached: outside every inclusion fence: warning only"
    ]


def test_return_lands_at_the_nearest_rally_point():
    """Given rally points 8 m east and 20 m west, the vehicle holding 6 m east returns to the
    nearer one (2 m away, home is 6 m away) and lands there."""
    flight = Flight()
    flight.navigator.set_rally_points([rally(0, 8.0, 0.0), rally(1, -20.0, 0.0)])
    flight.take_off()
    assert (
        flight.navigator.goto(flight.t_s, flight.state, (6.0, 0.0, 2.5), None, armed=True) is None
    )
    flight.run_for(8.0)
    flight.set_mode(FlightMode.RTL)
    flight.wait_landed(60.0)
    assert flight.state.pos_enu_m == pytest.approx((8.0, 0.0, 0.0), abs=POS_TOL_M)


def test_return_goes_home_when_home_is_nearer_than_every_rally_point():
    flight = Flight()
    flight.navigator.set_rally_points([rally(0, 30.0, 0.0)])
    flight.take_off()
    assert (
        flight.navigator.goto(flight.t_s, flight.state, (3.0, 0.0, 2.5), None, armed=True) is None
    )
    flight.run_for(6.0)
    flight.set_mode(FlightMode.RTL)
    flight.wait_landed(60.0)
    assert flight.state.pos_enu_m == pytest.approx((0.0, 0.0, 0.0), abs=POS_TOL_M)


def test_a_mission_return_item_uses_the_rally_point_too():
    flight = Flight()
    flight.navigator.set_rally_points([rally(0, 4.0, 4.0)])
    items = (
        waypoint(0, 3.0, 3.0, 2.5),
        MissionItem(1, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    )
    flight.fly_mission(items, timeout_s=90.0)
    assert flight.state.pos_enu_m == pytest.approx((4.0, 4.0, 0.0), abs=POS_TOL_M)


def test_the_navigator_checks_missions_against_its_fence():
    flight = Flight()
    flight.navigator.set_fence(polygon_items(FIELD))
    inside = (waypoint(0, 5.0, 5.0, 2.5),)
    outside = (waypoint(0, 5.0, 5.0, 2.5), waypoint(1, 15.0, 0.0, 2.5))
    assert flight.navigator.check_mission(inside).accepted
    result = flight.navigator.check_mission(outside)
    assert not result.accepted and result.reason.startswith("item 1:")
    # a cleared fence checks nothing
    flight.navigator.set_fence([])
    assert flight.navigator.check_mission(outside).accepted
    assert math.isfinite(result.code)


def test_arming_outside_the_fence_is_refused_unless_gf_action_is_none():
    """Given a ±3 m fence and the vehicle on the ground 5 m east (outside), arming is
    refused naming the fence; with GF_ACTION 0 it is not; inside it is not."""
    flight = Flight(start=(5.0, 0.0, 0.0))
    small = tuple((e * 0.3, n * 0.3) for e, n in FIELD)
    flight.navigator.set_fence(polygon_items(small))
    flight.armed = False
    flight.step()
    refusal = flight.navigator.arm_refusal()
    assert refusal == "arm refused: outside the geofence (outside every inclusion fence)"
    flight.navigator.fence_params = GeofenceParams(action=0)
    assert flight.navigator.arm_refusal() is None
    inside = Flight()
    inside.navigator.set_fence(polygon_items(small))
    inside.armed = False
    inside.step()
    assert inside.navigator.arm_refusal() is None
