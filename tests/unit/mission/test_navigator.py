"""The navigator: mode logic and refusals, then closed-loop flights with the real plant.

The closed loop is that of sitl.simulation: CoaxialPlant + the "feso" controller + the FCU
mixer at 400 Hz, still air, ideal navigation, a flat ground at z = 0 (skid contact) unless a
test says otherwise. The controller is rebuilt each time the reference comes back from None,
as the app resets it. Every loop is bounded by a simulated-time timeout with a stated reason.

Thresholds: in still air with ideal navigation the FESO controller tracks these references to
about a millimetre horizontally (CONTROL.md §9 reports 1.2 mm RMSE on a far harder figure-eight
under gusts) and runs 1-2 cm behind in z while the sink rate ramps, settling to a millimetre; so
2 cm on a settled position is a wide margin that still catches a wrong target, and 5 cm/s on a
final speed catches a vehicle that has not stopped.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.control.controllers import make_controller
from fcu.control.flat_gains import FlatGains
from fcu.control.mixer import mix
from fcu.mission.executor import item_position_enu
from fcu.mission.flight_modes import FlightMode
from fcu.mission.items import MissionItem, validate_mission
from fcu.mission.landing_detector import LandingDetector
from fcu.mission.nav_params import NavParams
from fcu.mission.navigator import (
    CurrentChanged,
    ItemReached,
    Navigator,
    NavigatorOutput,
    StatusText,
)
from sim_bridge.common.geodesy import JEZERO_HOME, LocalTangentPlane, to_degE7
from sim_bridge.common.params import with_params
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.dynamics import CoaxialPlant
from sim_bridge.plant.vehicle import VehicleParams

DT_S = 1.0 / 400.0
LTP = LocalTangentPlane(JEZERO_HOME)
POS_TOL_M = 0.02
STILL_MPS = 0.05
NAN = math.nan

ON_GROUND = mavlink2.MAV_LANDED_STATE_ON_GROUND
IN_AIR = mavlink2.MAV_LANDED_STATE_IN_AIR
TAKEOFF = mavlink2.MAV_LANDED_STATE_TAKEOFF
LANDING = mavlink2.MAV_LANDED_STATE_LANDING


def waypoint(seq: int, east_m: float, north_m: float, alt_m: float, **params) -> MissionItem:
    """A NAV_WAYPOINT in frame 6 (degE7 around Jezero, altitude above home)."""
    geo = LTP.to_geo((east_m, north_m, 0.0))
    params.setdefault("param4", NAN)
    return MissionItem(
        seq,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_CMD_NAV_WAYPOINT,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
        z=alt_m,
        **params,
    )


def do_item(seq: int, command: int, **params) -> MissionItem:
    return MissionItem(seq, mavlink2.MAV_FRAME_MISSION, command, **params)


class Flight:
    """The navigator flying the real plant in closed loop; the app's part is played here."""

    def __init__(
        self, *, ground: bool = True, start: Vec3 = (0.0, 0.0, 0.0), params: NavParams | None = None
    ) -> None:
        self.vehicle = VehicleParams()
        self.plant = CoaxialPlant(
            self.vehicle, VehicleState.hover(start), ground_alt_m=0.0 if ground else None
        )
        self.navigator = Navigator(params or NavParams(), LTP)
        self.controller = None
        self.armed = True
        self.disarm_requests = 0
        self.step_count = 0
        self.t_s = 0.0
        self.out: NavigatorOutput | None = None
        self.log: list[tuple[float, NavigatorOutput, VehicleState]] = []

    @property
    def state(self) -> VehicleState:
        return self.plant.state

    def step(self) -> NavigatorOutput:
        nav = self.plant.state
        out = self.navigator.update(self.t_s, nav, armed=self.armed)
        if out.request_disarm:
            self.disarm_requests += 1
        if out.reference is None:
            self.controller = None
            commands = ActuatorCommands.idle()
        else:
            if self.controller is None:
                self.controller = make_controller("feso", self.vehicle, DT_S, FlatGains())
            control = self.controller.update(
                self.t_s, nav, out.reference, self.plant.accelerometer_frd_mps2()
            )
            commands = mix(
                control.inputs, nav.euler_rad, nav.euler_rate_rad_s, self.vehicle
            ).commands
        self.log.append((self.t_s, out, nav))
        self.plant.step(commands, (0.0, 0.0, 0.0), DT_S)
        self.step_count += 1
        self.t_s = self.step_count * DT_S
        self.out = out
        return out

    def run_for(self, duration_s: float) -> None:
        for _ in range(round(duration_s / DT_S)):
            self.step()

    def wait(
        self, predicate: Callable[[NavigatorOutput], bool], timeout_s: float, reason: str
    ) -> float:
        """Step until ``predicate`` holds; the simulated time it took. Fails after the timeout."""
        t0 = self.t_s
        for _ in range(round(timeout_s / DT_S)):
            if predicate(self.step()):
                return self.t_s - t0
        raise AssertionError(
            f"{reason}: not within {timeout_s:g} s of simulated time; "
            f"vehicle at {self.state.pos_enu_m}"
        )

    def wait_landed(self, timeout_s: float) -> float:
        return self.wait(lambda out: out.request_disarm, timeout_s, "waiting for touchdown")

    def events(self) -> list[tuple[float, object, VehicleState]]:
        return [(t, e, nav) for t, out, nav in self.log for e in out.events]

    def take_off(self, altitude_m: float | None = None) -> None:
        refusal = self.navigator.takeoff(self.t_s, self.state, altitude_m, None, armed=True)
        assert refusal is None, refusal
        self.wait(lambda out: out.mode is FlightMode.HOLD, 20.0, "waiting for the takeoff to end")

    def set_mode(self, mode: FlightMode) -> None:
        refusal = self.navigator.request_mode(self.t_s, self.state, mode, armed=self.armed)
        assert refusal is None, refusal

    def fly_mission(self, items: tuple[MissionItem, ...], timeout_s: float) -> None:
        result = validate_mission(items)
        assert result.accepted, result.reason
        self.navigator.set_mission(items, 0, self.t_s, self.state)
        self.set_mode(FlightMode.MISSION)
        self.wait_landed(timeout_s)

    def reached(self) -> list[tuple[int, VehicleState]]:
        return [(e.seq, nav) for _, e, nav in self.events() if isinstance(e, ItemReached)]


def speed(v: Vec3) -> float:
    return math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)


# -- mode logic and refusals (no flight needed) --------------------------------------------------


def still_nav(pos: Vec3 = (0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState.hover(pos)


def test_refusals_are_one_sentence_each() -> None:
    """Given a fresh navigator on the ground, commands that cannot be obeyed are refused with
    a sentence naming the reason, and nothing changes."""
    nav = Navigator(NavParams(), LTP)
    here = still_nav()
    assert (
        nav.request_mode(0.0, here, FlightMode.MISSION, armed=True)
        == "mission refused: no mission uploaded"
    )
    assert nav.takeoff(0.0, here, None, None, armed=False) == "takeoff refused: disarmed"
    assert (
        nav.goto(0.0, here, (1.0, 0.0, 2.0), None, armed=True)
        == "reposition refused: on the ground"
    )
    assert nav.goto(0.0, here, (1.0, 0.0, 2.0), None, armed=False) == "reposition refused: disarmed"
    assert nav.set_mission_current(0) == "mission current refused: no mission uploaded"
    assert (
        nav.takeoff(0.0, here, -1.0, None, armed=True)
        == "takeoff refused: altitude -1 m is not above the ground"
    )
    out = nav.update(0.0, here, armed=True)
    assert (out.reference, out.landed_state, out.mission_state) == (
        None,
        ON_GROUND,
        mavlink2.MISSION_STATE_NO_MISSION,
    )


def test_modes_on_the_ground_are_recorded_and_land_or_return_do_nothing() -> None:
    """Given a navigator on the ground, HOLD, LAND and RTL are accepted (armed or not) and the
    reference stays None: the vehicle stays idle on the ground."""
    nav = Navigator(NavParams(), LTP)
    here = still_nav()
    for mode, armed in ((FlightMode.LAND, True), (FlightMode.RTL, True), (FlightMode.HOLD, False)):
        assert nav.request_mode(0.0, here, mode, armed=armed) is None
        out = nav.update(0.0, here, armed=armed)
        assert out.mode is mode
        assert out.reference is None
        assert out.landed_state == ON_GROUND
        assert not out.request_disarm


def test_mission_selected_before_arming_starts_at_arming() -> None:
    """Given a mission and MISSION selected while disarmed (PX4 allows it), the navigator
    records it and stays idle; at the first armed step the mission starts with a takeoff."""
    nav = Navigator(NavParams(), LTP)
    here = still_nav()
    nav.set_mission((waypoint(0, 1.0, 0.0, 2.5),), 0, 0.0, here)
    assert nav.request_mode(0.0, here, FlightMode.MISSION, armed=False) is None
    idle = nav.update(0.0, here, armed=False)
    assert idle.reference is None
    assert idle.mission_state == mavlink2.MISSION_STATE_NOT_STARTED
    armed = nav.update(0.01, here, armed=True)
    assert armed.mode is FlightMode.MISSION
    assert armed.reference is not None
    assert armed.landed_state == TAKEOFF
    assert armed.mission_state == mavlink2.MISSION_STATE_ACTIVE


def test_disarm_returns_to_idle_and_keeps_the_mission_item() -> None:
    """Given a mission under way at item 1, when the vehicle is disarmed, the reference is None,
    the vehicle is on the ground and item 1 is still current (the mission is paused)."""
    nav = Navigator(NavParams(), LTP)
    here = still_nav()
    nav.set_mission((waypoint(0, 1.0, 0.0, 2.5), waypoint(1, 0.0, 0.0, 2.5)), 0, 0.0, here)
    assert nav.request_mode(0.0, here, FlightMode.MISSION, armed=True) is None
    assert nav.set_mission_current(1) is None
    assert (
        nav.set_mission_current(5)
        == "mission current refused: seq 5 is outside the mission of 2 items"
    )
    changed = nav.update(0.0, here, armed=True)
    assert CurrentChanged(1) in changed.events
    nav.on_disarmed()
    out = nav.update(0.01, here, armed=False)
    assert out.reference is None
    assert out.landed_state == ON_GROUND
    assert out.mission_seq == 1
    assert out.mission_state == mavlink2.MISSION_STATE_PAUSED


def test_new_mission_while_flying_one_switches_to_hold_and_says_so() -> None:
    """Given a mission in flight, when a new mission is accepted, the navigator switches to HOLD
    and reports a warning text."""
    nav = Navigator(NavParams(), LTP)
    here = still_nav()
    nav.set_mission((waypoint(0, 1.0, 0.0, 2.5),), 0, 0.0, here)
    assert nav.request_mode(0.0, here, FlightMode.MISSION, armed=True) is None
    nav.update(0.0, here, armed=True)
    nav.set_mission((waypoint(0, 0.0, 1.0, 2.5),), 0, 0.01, here)
    out = nav.update(0.01, here, armed=True)
    assert out.mode is FlightMode.HOLD
    texts = [e for e in out.events if isinstance(e, StatusText)]
    assert [e.severity for e in texts] == [mavlink2.MAV_SEVERITY_WARNING]
    assert out.mission_state == mavlink2.MISSION_STATE_NOT_STARTED


# -- closed loop -----------------------------------------------------------------------------------


def test_takeoff_climbs_from_the_ground_to_2_5_m_and_holds() -> None:
    """Given the vehicle armed on the ground at z = 0, when it takes off with no altitude, it
    reports TAKEOFF while climbing, then HOLD and IN_AIR, and settles at NAV_TKO_ALT = 2.5 m."""
    flight = Flight()
    assert flight.step().landed_state == ON_GROUND
    flight.take_off()
    states = [out.landed_state for _, out, _ in flight.log]
    assert TAKEOFF in states
    flight.run_for(2.0)
    assert flight.out is not None
    assert flight.out.landed_state == IN_AIR
    assert flight.state.pos_enu_m == pytest.approx((0.0, 0.0, 2.5), abs=POS_TOL_M)
    assert speed(flight.state.vel_enu_mps) < STILL_MPS
    assert flight.plant.hard_landings == 0


def test_three_waypoint_mission_in_frame_6_reaches_each_in_order_and_lands() -> None:
    """Given three waypoints around Jezero in frame 6 (acceptance radii 0.5, 0.5 and 0.3 m),
    when the mission is flown from the ground, then ItemReached comes for 0, 1, 2 in order,
    each with the vehicle within that item's radius, and the vehicle lands at the last one,
    the mission complete."""
    items = (
        waypoint(0, 2.0, 0.0, 2.5),
        waypoint(1, 2.0, 2.0, 3.0, param1=0.5),
        waypoint(2, 0.0, 2.0, 2.5, param2=0.3),
    )
    flight = Flight()
    flight.fly_mission(items, timeout_s=60.0)
    reached = flight.reached()
    assert [seq for seq, _ in reached] == [0, 1, 2]
    for (seq, nav), radius in zip(reached, (0.5, 0.5, 0.3), strict=True):
        target = item_position_enu(items[seq], LTP)
        assert target is not None
        miss = math.dist(nav.pos_enu_m, target)
        assert miss <= radius, f"item {seq} reached {miss:.3f} m from its point (radius {radius} m)"
    assert flight.out is not None
    assert flight.out.mission_state == mavlink2.MISSION_STATE_COMPLETE
    assert flight.out.mode is FlightMode.MISSION
    assert flight.state.pos_enu_m == pytest.approx((0.0, 2.0, 0.0), abs=POS_TOL_M)
    assert flight.plant.hard_landings == 0


def test_hold_brakes_a_moving_vehicle_and_holds_it_still() -> None:
    """Given a reposition 4 m east under way at speed (2 s into it, still accelerating), when
    HOLD is requested, the reference never accelerates beyond NAV_ACCEL, the vehicle stops
    short of the reposition target (the brake plans 3.5 m), and then stays still within 2 cm
    for 2 s."""
    flight = Flight()
    flight.take_off()
    assert (
        flight.navigator.goto(flight.t_s, flight.state, (4.0, 0.0, 2.5), None, armed=True) is None
    )
    flight.run_for(2.0)
    moving = speed(flight.state.vel_enu_mps)
    assert moving > 0.5, "the vehicle should be under way when HOLD is requested"
    start = len(flight.log)
    flight.set_mode(FlightMode.HOLD)
    flight.wait(
        lambda out: out.reference is not None and speed(out.reference.vel_enu_mps) == 0.0,
        10.0,
        "waiting for the brake to end",
    )
    braking = flight.log[start:]
    assert (
        max(speed(out.reference.acc_enu_mps2) for _, out, _ in braking)
        <= NavParams().accel_mps2 + 1e-6
    )
    stop = flight.state.pos_enu_m
    assert stop[0] < 4.0 - 0.25, "a brake from the first half of the move stops short of it"
    flight.run_for(2.0)
    assert flight.state.pos_enu_m == pytest.approx(stop, abs=POS_TOL_M)
    assert speed(flight.state.vel_enu_mps) < STILL_MPS
    assert flight.out is not None and flight.out.mode is FlightMode.HOLD


def test_return_climbs_flies_home_and_lands() -> None:
    """Given the vehicle holding 3 m east, 2 m north at 2.5 m, when RTL is requested, it climbs
    to NAV_RTL_ALT (5 m) before leaving, flies home, lands there, asks once to be disarmed and
    stays in RTL mode on the ground."""
    flight = Flight()
    flight.take_off()
    assert (
        flight.navigator.goto(flight.t_s, flight.state, (3.0, 2.0, 2.5), None, armed=True) is None
    )
    flight.run_for(8.0)
    start = len(flight.log)
    flight.set_mode(FlightMode.RTL)
    flight.wait_landed(60.0)
    ret = flight.log[start:]
    leaving = [
        nav
        for _, _, nav in ret
        if math.hypot(*nav.pos_enu_m[:2]) < math.hypot(3.0, 2.0) - 0.1 and nav.pos_enu_m[2] > 1.0
    ]
    assert leaving
    assert (
        min(nav.pos_enu_m[2] for nav in leaving if math.hypot(*nav.pos_enu_m[:2]) > 0.1)
        >= 5.0 - POS_TOL_M
    )
    assert flight.state.pos_enu_m == pytest.approx((0.0, 0.0, 0.0), abs=POS_TOL_M)
    assert flight.out is not None
    assert flight.out.mode is FlightMode.RTL
    assert flight.out.landed_state == ON_GROUND
    flight.run_for(0.5)  # the app has not disarmed yet: the request is not repeated
    assert flight.disarm_requests == 1
    assert flight.plant.hard_landings == 0


def test_do_jump_repeats_in_closed_loop() -> None:
    """Given A, B, DO_JUMP(to A, once), C with 1.5 m legs, the real vehicle reaches A B A B C."""
    items = (
        waypoint(0, 1.5, 0.0, 2.5),
        waypoint(1, 1.5, 1.5, 2.5),
        do_item(2, mavlink2.MAV_CMD_DO_JUMP, param1=0.0, param2=1.0),
        waypoint(3, 0.0, 1.5, 2.5),
    )
    flight = Flight()
    flight.fly_mission(items, timeout_s=90.0)
    assert [seq for seq, _ in flight.reached()] == [0, 1, 0, 1, 3]


def test_do_change_speed_slows_the_next_leg_in_closed_loop() -> None:
    """Given a 2 m leg at NAV_SPEED, DO_CHANGE_SPEED 0.5 m/s, then a 3 m leg, the vehicle's top
    speed on the second leg is 0.5 m/s (2 cm/s of tracking margin) while the first leg was
    faster."""
    items = (
        waypoint(0, 2.0, 0.0, 2.5),
        do_item(1, mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=0.5),
        waypoint(2, 2.0, 3.0, 2.5),
    )
    flight = Flight()
    flight.fly_mission(items, timeout_s=60.0)
    assert [seq for seq, _ in flight.reached()] == [0, 2]

    def top_speed(seq: int) -> float:
        return max(
            math.hypot(*nav.vel_enu_mps[:2])
            for _, out, nav in flight.log
            if out.mission_seq == seq and out.landed_state == IN_AIR
        )

    assert top_speed(0) > 1.0
    assert 0.45 < top_speed(2) <= 0.5 + 0.02


@pytest.mark.parametrize("ground", [True, False], ids=["ground-contact", "free-flight"])
def test_land_is_detected_after_the_hold_time_and_asks_for_disarm_once(ground) -> None:
    """Given the vehicle holding at 2.5 m, when LAND is requested, it reports LANDING while it
    descends; touchdown is declared at ground altitude once the descent has reached the ground
    and the vehicle has looked landed (near the ground, still) for NAV_LAND_T; request_disarm
    is set exactly once; after disarm the reference is None. With and without ground contact
    in the plant."""
    flight = Flight(ground=ground)
    flight.take_off()
    flight.run_for(1.0)
    flight.set_mode(FlightMode.LAND)
    start = len(flight.log)
    flight.wait_landed(30.0)
    landing = flight.log[start:]
    assert all(out.landed_state == LANDING for _, out, _ in landing[:-1])
    assert landing[-1][1].landed_state == ON_GROUND
    looked_landed = list(
        itertools.takewhile(
            lambda entry: LandingDetector.looks_landed(entry[2], 0.0), reversed(landing)
        )
    )
    assert len(looked_landed) * DT_S >= NavParams().land_time_s
    assert landing[-1][1].reference.pos_enu_m[2] == 0.0  # the descent had reached the ground
    assert abs(flight.state.pos_enu_m[2]) < POS_TOL_M
    # The z channel (thrust through the 25 rad/s prefilter) lags the sink-rate ramps: about
    # 0.05 m/s of overshoot measured, so 0.1 m/s of margin. Running 1-2 cm below the
    # reference, the skids meet the ground in the final ramp at about 0.15 m/s: under half the
    # landing speed is soft (hard landings start at 1 m/s).
    sink = max(-nav.vel_enu_mps[2] for _, _, nav in landing)
    assert sink <= NavParams().land_speed_mps + 0.1
    if ground:
        assert flight.plant.touchdowns == 1
        assert flight.plant.last_touchdown_mps < 0.5 * NavParams().land_speed_mps
    assert flight.out is not None and flight.out.mode is FlightMode.LAND
    assert [e.text for _, e, _ in flight.events() if isinstance(e, StatusText)] == ["landed"]
    flight.run_for(0.2)
    assert flight.disarm_requests == 1
    flight.armed = False
    flight.navigator.on_disarmed()
    assert flight.step().reference is None


def test_hold_pauses_a_mission_and_mission_resumes_at_the_current_item() -> None:
    """Given a mission flying to item 1, when HOLD is requested the mission is paused (state
    PAUSED, item 1 current); when MISSION is requested again it resumes at item 1 and ends
    as usual, each item reached once."""
    items = (waypoint(0, 1.5, 0.0, 2.5), waypoint(1, 1.5, 2.0, 2.5), waypoint(2, 0.0, 2.0, 2.5))
    flight = Flight()
    flight.navigator.set_mission(items, 0, flight.t_s, flight.state)
    flight.set_mode(FlightMode.MISSION)
    flight.wait(lambda out: out.mission_seq == 1, 30.0, "waiting for item 1 to become current")
    flight.run_for(1.0)
    flight.set_mode(FlightMode.HOLD)
    out = flight.step()
    assert (out.mode, out.mission_seq) == (FlightMode.HOLD, 1)
    assert out.mission_state == mavlink2.MISSION_STATE_PAUSED
    flight.run_for(4.0)
    assert speed(flight.state.vel_enu_mps) < STILL_MPS
    flight.set_mode(FlightMode.MISSION)
    flight.wait_landed(60.0)
    assert [seq for seq, _ in flight.reached()] == [0, 1, 2]
    assert flight.state.pos_enu_m == pytest.approx((0.0, 2.0, 0.0), abs=POS_TOL_M)


def test_a_swapped_parameter_table_takes_effect_at_the_next_command() -> None:
    """Given the parameter server swaps in NAV_TKO_ALT = 1.5 m, the next takeoff without an
    altitude climbs to 1.5 m (the reference's end, followed by an ideal vehicle)."""
    nav = Navigator(NavParams(), LTP)
    nav.params = with_params(nav.params, {"NAV_TKO_ALT": 1.5})
    here = still_nav()
    assert nav.takeoff(0.0, here, None, None, armed=True) is None
    out = nav.update(0.0, here, armed=True)
    for k in range(1, 2000):  # 20 s at 100 Hz, far beyond the climb's 4 s
        if out.mode is FlightMode.HOLD:
            break
        ref = out.reference
        assert ref is not None
        state = VehicleState(k * 0.01, ref.pos_enu_m, ref.vel_enu_mps, (0.0,) * 3, (0.0,) * 3)
        out = nav.update(k * 0.01, state, armed=True)
    assert out.mode is FlightMode.HOLD
    assert out.reference is not None
    assert out.reference.pos_enu_m == pytest.approx((0.0, 0.0, 1.5))
