"""The command protocol's meaning (mavlink-protocol.md §2.3-2.4), with real collaborators.

Every test builds a real Commander around a real Navigator, MissionServer and StreamScheduler
and sends it COMMAND_LONG / COMMAND_INT requests as the MAVLink module decodes them (unset
parameters NaN, as MAVSDK sends them). Flight behaviour is checked through what the navigator
then does: its mode, its landed state and the reference it hands the controller, stepped on
simulated time with the vehicle assumed to track the reference perfectly (the app's part is
played here; the controller is not involved).

Thresholds: positions are compared to 1 cm. A degE7 step is 1e-7 deg, 5.9 mm on the Mars
sphere, so rounding a target to degE7 moves it by at most 3 mm per axis; 1 cm is above that
and far below any mix-up of frames, axes or altitude references (metres to kilometres).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.commander import (
    ACCEPTED,
    DENIED,
    FORCE_MAGIC,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    ArmCheck,
    Commander,
    CommandOutcome,
    CommandRequest,
    SendMessage,
)
from fcu.guidance.reference import FlatReference
from fcu.mission.flight_modes import FlightMode
from fcu.mission.items import MissionItem
from fcu.mission.nav_params import NavParams
from fcu.mission.navigator import Navigator, NavigatorOutput
from fcu.mission.protocol import MissionServer, Partner
from fcu.telemetry.streams import StreamScheduler
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane, to_degE7
from sim_bridge.common.state import Vec3, VehicleState

NAN = math.nan
# Home below the datum (Jezero's floor is about -2.5 km), so that an absolute altitude taken
# for a relative one, or the reverse, misses by kilometres.
HOME = GeoPoint(lat_deg=18.4447, lon_deg=77.4508, alt_m=-2550.0)
LTP = LocalTangentPlane(HOME)
GROUND = VehicleState.hover((0.0, 0.0, 0.0))
TAKEOFF_ALT_M = NavParams().takeoff_alt_m  # NAV_TKO_ALT
NAV_DT_S = 0.02  # the navigator's reference is a function of time; 50 Hz resolves it
POS_TOL_M = 0.01  # see the module docstring
# Every move here is at most ~12 m at NAV_SPEED 2 m/s and NAV_ACCEL 1 m/s^2 (under 10 s with
# the brake); after 25 s of simulated time it must be over.
MOVE_S = 25.0
GCS = Partner(255, 190)

ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
MISSION_START = mavlink2.MAV_CMD_MISSION_START
SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
SET_MISSION_CURRENT = mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT
REPOSITION = mavlink2.MAV_CMD_DO_REPOSITION
SET_MESSAGE_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
REQUEST_MESSAGE = mavlink2.MAV_CMD_REQUEST_MESSAGE
REQUEST_CAPABILITIES = mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
CUSTOM = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PX4_AUTO = 4
ATTITUDE_ID = mavlink2.MAVLINK_MSG_ID_ATTITUDE


def waypoint(seq: int, east_m: float, north_m: float, alt_m: float) -> MissionItem:
    """A NAV_WAYPOINT in frame 6 (degE7, altitude above home)."""
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return MissionItem(
        seq,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_CMD_NAV_WAYPOINT,
        param4=NAN,
        x=to_degE7(geo.lat_deg, kind="lat"),
        y=to_degE7(geo.lon_deg, kind="lon"),
        z=alt_m,
    )


MISSION = (waypoint(0, 0.0, 0.0, 3.0), waypoint(1, 5.0, 0.0, 3.0), waypoint(2, 5.0, 5.0, 3.0))


class Vehicle:
    """A commander with its real collaborators, on simulated time."""

    def __init__(self, *, nav_ok: bool = True, sim_ok: bool = True) -> None:
        self.check = ArmCheck(nav_ok=nav_ok, sim_ok=sim_ok)
        self.navigator = Navigator(NavParams(), LTP)
        self.missions = MissionServer()
        self.streams = StreamScheduler()
        self.commander = Commander(
            self.navigator, self.missions, self.streams, LTP, lambda: self.check
        )
        self.t_s = 0.0
        self.nav = GROUND
        self.out: NavigatorOutput | None = None

    def long(self, command: int, *params: float) -> CommandOutcome:
        """A COMMAND_LONG; parameters not given are NaN."""
        padded = (*params, *([NAN] * (7 - len(params))))
        return self.commander.handle(self.t_s, self.nav, CommandRequest(command, padded))

    def int_(
        self, command: int, frame: int, x: int, y: int, z: float, p1_4: tuple = (NAN,) * 4
    ) -> CommandOutcome:
        """A COMMAND_INT with x/y in degE7 and z in the frame's altitude reference."""
        params = (*p1_4, float(x), float(y), float(z))
        return self.commander.handle(self.t_s, self.nav, CommandRequest(command, params, frame))

    def step(self) -> NavigatorOutput:
        """One navigator step; the vehicle is then where the reference says (ideal tracking)."""
        out = self.navigator.update(self.t_s, self.nav, armed=self.commander.armed)
        if out.reference is not None:
            ref = out.reference
            self.nav = VehicleState.hover(ref.pos_enu_m, ref.yaw_rad, self.t_s)
        self.t_s += NAV_DT_S
        self.out = out
        return out

    def wait(
        self, predicate: Callable[[NavigatorOutput], bool], timeout_s: float, reason: str
    ) -> NavigatorOutput:
        for _ in range(round(timeout_s / NAV_DT_S)):
            out = self.step()
            if predicate(out):
                return out
        raise AssertionError(
            f"{reason}: not within {timeout_s:g} s of simulated time; at {self.nav.pos_enu_m}"
        )

    def settle(self, duration_s: float, reason: str) -> FlatReference:
        """Step ``duration_s`` of simulated time, then the reference, which must be at rest in
        HOLD (the move it was given is over)."""
        out = self.step()
        for _ in range(round(duration_s / NAV_DT_S)):
            out = self.step()
        ref = out.reference
        assert out.mode is FlightMode.HOLD, f"{reason}: still in {out.mode}"
        assert ref is not None, f"{reason}: no reference"
        assert max(map(abs, ref.vel_enu_mps)) < 1e-6, f"{reason}: moving at {ref.vel_enu_mps}"
        assert abs(ref.yaw_rate_rad_s) < 1e-6, f"{reason}: turning at {ref.yaw_rate_rad_s}"
        return ref

    def hovering(self) -> FlatReference:
        """Armed, taken off to NAV_TKO_ALT and holding there."""
        assert self.long(ARM, 1.0).result == ACCEPTED
        assert self.long(TAKEOFF).result == ACCEPTED
        # a 2.5 m climb at the default limits takes a few seconds; 15 s is ample
        return self.settle(15.0, "after the takeoff")

    def upload(self, items: tuple[MissionItem, ...]) -> None:
        """Upload ``items`` through the mission protocol and hand them on, as the app does."""
        out = self.missions.on_count(self.t_s, GCS, len(items))
        for item in items:
            out = self.missions.on_item_int(self.t_s, GCS, item)
        assert self.missions.mission == items, out
        self.navigator.set_mission(
            self.missions.mission, self.missions.current_seq, self.t_s, self.nav
        )


def assert_near(actual: Vec3, expected: Vec3, what: str) -> None:
    error = math.dist(actual, expected)
    assert error < POS_TOL_M, f"{what}: at {actual}, expected {expected} (error {error:.4f} m)"


def geo_e7(east_m: float, north_m: float) -> tuple[int, int]:
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return to_degE7(geo.lat_deg, kind="lat"), to_degE7(geo.lon_deg, kind="lon")


# ---- arm / disarm ---------------------------------------------------------------------------


def test_arm_and_disarm_on_the_ground() -> None:
    """Given a healthy vehicle on the ground, when armed with [1, NaN...] and disarmed with
    [0, NaN...] (MAVSDK's wire values, §2.4), then both are ACCEPTED without a sentence."""
    vehicle = Vehicle()
    assert vehicle.long(ARM, 1.0) == CommandOutcome(ACCEPTED)
    assert vehicle.commander.armed
    assert vehicle.long(ARM, 0.0) == CommandOutcome(ACCEPTED)
    assert not vehicle.commander.armed
    assert vehicle.commander.rejected == 0


@pytest.mark.parametrize(
    ("nav_ok", "sim_ok", "sentence"),
    [
        (False, True, "arm refused: no navigation"),
        (True, False, "arm refused: no simulator data"),
        (False, False, "arm refused: no navigation"),  # the first failing check is named
    ],
)
def test_arm_is_refused_with_the_failing_check(nav_ok: bool, sim_ok: bool, sentence: str) -> None:
    """Given a failing pre-arm check, when armed normally, then DENIED with one sentence naming
    the check, the vehicle stays disarmed and the refusal is counted."""
    vehicle = Vehicle(nav_ok=nav_ok, sim_ok=sim_ok)
    assert vehicle.long(ARM, 1.0) == CommandOutcome(DENIED, sentence)
    assert not vehicle.commander.armed
    assert vehicle.commander.rejected == 1


def test_force_arms_despite_a_failing_check() -> None:
    """Given no navigation, when armed with p2 = 21196 (PX4's force, §2.4), then it arms."""
    vehicle = Vehicle(nav_ok=False)
    assert vehicle.long(ARM, 1.0, float(FORCE_MAGIC)).result == ACCEPTED
    assert vehicle.commander.armed


@pytest.mark.parametrize("p1", [0.5, 2.0, -1.0, NAN])
def test_arm_disarm_with_p1_not_0_or_1_is_denied(p1: float) -> None:
    """Given p1 outside {0, 1} (invalid per common.xml), then DENIED with a sentence that
    quotes the value, and the armed state is unchanged."""
    vehicle = Vehicle()
    outcome = vehicle.long(ARM, p1)
    assert outcome.result == DENIED
    assert outcome.text == f"arm/disarm refused: param1 {p1:g} is not 0 or 1"
    assert not vehicle.commander.armed


def test_disarm_in_the_air_needs_force() -> None:
    """Given a vehicle hovering after a takeoff, when disarmed normally, then DENIED (a
    disarm in flight drops it) and it stays armed in the air; when disarmed with 21196, then
    ACCEPTED and the navigator is idle on the ground (no reference)."""
    vehicle = Vehicle()
    vehicle.hovering()
    assert not vehicle.navigator.on_ground

    outcome = vehicle.long(ARM, 0.0)
    assert outcome == CommandOutcome(DENIED, "disarm refused: in air (force with 21196)")
    assert vehicle.commander.armed

    assert vehicle.long(ARM, 0.0, float(FORCE_MAGIC)).result == ACCEPTED
    assert not vehicle.commander.armed
    assert vehicle.navigator.on_ground
    assert vehicle.step().reference is None


# ---- takeoff --------------------------------------------------------------------------------


def test_takeoff_without_altitude_climbs_to_nav_tko_alt() -> None:
    """Given an armed vehicle, when NAV_TAKEOFF comes with p7 NaN (unset), then ACCEPTED and
    the reference climbs to NAV_TKO_ALT above the take-off point and holds there."""
    vehicle = Vehicle()
    ref = vehicle.hovering()
    assert_near(ref.pos_enu_m, (0.0, 0.0, TAKEOFF_ALT_M), "after the takeoff")


def test_takeoff_to_a_given_altitude() -> None:
    """Given an armed vehicle, when NAV_TAKEOFF asks for 4 m (MAVSDK's p7, §2.4), then the
    reference settles 4 m up."""
    vehicle = Vehicle()
    assert vehicle.long(ARM, 1.0).result == ACCEPTED
    assert vehicle.long(TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, 4.0).result == ACCEPTED
    ref = vehicle.settle(MOVE_S, "waiting for the climb to 4 m")
    assert_near(ref.pos_enu_m, (0.0, 0.0, 4.0), "after the takeoff")


@pytest.mark.parametrize("altitude_m", [0.0, -1.0])
def test_takeoff_to_zero_or_below_is_denied(altitude_m: float) -> None:
    vehicle = Vehicle()
    vehicle.long(ARM, 1.0)
    outcome = vehicle.long(TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, altitude_m)
    assert outcome == CommandOutcome(DENIED, f"takeoff refused: altitude {altitude_m:g} m <= 0")
    assert vehicle.navigator.on_ground


def test_takeoff_while_disarmed_is_temporarily_rejected() -> None:
    """Given a disarmed vehicle, then NAV_TAKEOFF is TEMPORARILY_REJECTED (arming cures it)
    with a sentence that says so, and nothing leaves the ground."""
    vehicle = Vehicle()
    outcome = vehicle.long(TAKEOFF)
    assert outcome.result == TEMPORARILY_REJECTED
    assert outcome.text is not None and "disarmed" in outcome.text
    assert vehicle.step().reference is None


# ---- mission start --------------------------------------------------------------------------


def test_mission_start_without_a_mission_is_denied() -> None:
    vehicle = Vehicle()
    outcome = vehicle.long(MISSION_START, 0.0)
    assert outcome == CommandOutcome(DENIED, "mission start refused: no mission uploaded")
    assert not vehicle.commander.armed


@pytest.mark.parametrize("first", [3.0, -2.0, 0.5])
def test_mission_start_at_a_first_item_outside_the_mission_is_denied(first: float) -> None:
    """Given a three-item mission, when started at an item it does not have (PX4 requires p1
    in [-1, count), §2.4), then DENIED with the valid range, and the vehicle stays disarmed."""
    vehicle = Vehicle()
    vehicle.upload(MISSION)
    outcome = vehicle.long(MISSION_START, first)
    assert outcome == CommandOutcome(
        DENIED, f"mission start refused: first item {first:g} not in 0..2"
    )
    assert not vehicle.commander.armed


def test_mission_start_arms_and_starts_the_mission() -> None:
    """Given a three-item mission on a disarmed vehicle, when MISSION_START comes with p1 = 1,
    then ACCEPTED, the vehicle arms (as PX4 does), the mode is MISSION from item 1 and the
    next step leaves the ground (a takeoff first)."""
    vehicle = Vehicle()
    vehicle.upload(MISSION)
    assert vehicle.long(MISSION_START, 1.0, NAN) == CommandOutcome(ACCEPTED)
    assert vehicle.commander.armed
    assert vehicle.missions.current_seq == 1
    out = vehicle.step()
    assert out.mode is FlightMode.MISSION
    assert out.mission_seq == 1
    assert out.mission_state == mavlink2.MISSION_STATE_ACTIVE
    assert out.landed_state == mavlink2.MAV_LANDED_STATE_TAKEOFF


def test_mission_start_is_denied_when_arming_is_refused() -> None:
    vehicle = Vehicle(sim_ok=False)
    vehicle.upload(MISSION)
    assert vehicle.long(MISSION_START) == CommandOutcome(DENIED, "arm refused: no simulator data")
    assert not vehicle.commander.armed
    assert vehicle.step().reference is None


# ---- DO_SET_MODE ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("sub", "mode"),
    [(3, FlightMode.HOLD), (5, FlightMode.RTL), (6, FlightMode.LAND), (2, FlightMode.TAKEOFF)],
)
def test_set_mode_in_the_px4_layout_is_recorded_on_the_ground(sub: int, mode: FlightMode) -> None:
    """Given a disarmed vehicle, when DO_SET_MODE comes as MAVSDK sends it (p1 = 1 custom,
    p2 = 4 AUTO, p3 = sub mode, §2.4-2.5), then ACCEPTED and the navigator reports that mode."""
    vehicle = Vehicle()
    assert vehicle.long(SET_MODE, float(CUSTOM), PX4_AUTO, float(sub)) == CommandOutcome(ACCEPTED)
    assert vehicle.step().mode is mode


def test_set_mode_mission_needs_a_mission() -> None:
    """Given no mission, AUTO.MISSION is DENIED; given one, it is ACCEPTED (armed flag 128 set
    as MAVSDK does for an armed vehicle: [129, 4, 4], §2.4) and the mission starts."""
    vehicle = Vehicle()
    outcome = vehicle.long(SET_MODE, float(CUSTOM), PX4_AUTO, 4.0)
    assert outcome == CommandOutcome(DENIED, "mission refused: no mission uploaded")

    vehicle.upload(MISSION)
    vehicle.long(ARM, 1.0)
    assert vehicle.long(SET_MODE, 129.0, PX4_AUTO, 4.0).result == ACCEPTED
    out = vehicle.step()
    assert out.mode is FlightMode.MISSION
    assert out.landed_state == mavlink2.MAV_LANDED_STATE_TAKEOFF


@pytest.mark.parametrize("base", [0.0, float(mavlink2.MAV_MODE_FLAG_SAFETY_ARMED), NAN])
def test_set_mode_without_the_custom_mode_flag_is_unsupported(base: float) -> None:
    vehicle = Vehicle()
    outcome = vehicle.long(SET_MODE, base, PX4_AUTO, 3.0)
    assert outcome.result == UNSUPPORTED
    assert outcome.text == "set mode refused: only custom modes (PX4 layout) are supported"


@pytest.mark.parametrize(
    ("main", "sub"), [(4.0, 9.0), (4.0, 1.0), (1.0, 0.0), (NAN, 3.0), (4.0, NAN), (4.0, 3.5)]
)
def test_set_mode_to_a_mode_this_vehicle_does_not_fly_is_denied(main: float, sub: float) -> None:
    """Given an unknown or unset (NaN) main or sub mode, then DENIED with a sentence quoting
    both, and the mode does not change."""
    vehicle = Vehicle()
    outcome = vehicle.long(SET_MODE, float(CUSTOM), main, sub)
    assert outcome == CommandOutcome(DENIED, f"set mode refused: mode {main:g}.{sub:g} unsupported")
    assert vehicle.step().mode is FlightMode.HOLD


def test_set_mode_hold_in_the_air_stops_a_reposition() -> None:
    """Given a vehicle flying a 10 m reposition, when AUTO.LOITER is set, then the reference
    brakes and settles short of the target."""
    vehicle = Vehicle()
    vehicle.hovering()
    x, y = geo_e7(10.0, 0.0)
    assert vehicle.int_(REPOSITION, 6, x, y, TAKEOFF_ALT_M).result == ACCEPTED
    vehicle.wait(
        lambda o: o.reference is not None and o.reference.pos_enu_m[0] > 2.0,
        20.0,
        "waiting for the reposition to get under way",
    )
    assert vehicle.long(SET_MODE, float(CUSTOM), PX4_AUTO, 3.0).result == ACCEPTED
    ref = vehicle.settle(MOVE_S, "waiting for the brake to end")
    assert 2.0 < ref.pos_enu_m[0] < 9.0, f"held at {ref.pos_enu_m}"


# ---- DO_SET_MISSION_CURRENT -----------------------------------------------------------------


def test_set_mission_current_moves_the_current_item() -> None:
    vehicle = Vehicle()
    vehicle.upload(MISSION)
    assert vehicle.long(SET_MISSION_CURRENT, 2.0) == CommandOutcome(ACCEPTED)
    assert vehicle.missions.current_seq == 2
    assert vehicle.step().mission_seq == 2


@pytest.mark.parametrize("seq", [NAN, -1.0])
def test_set_mission_current_minus_one_or_unset_keeps_the_item(seq: float) -> None:
    vehicle = Vehicle()
    vehicle.upload(MISSION)
    vehicle.long(SET_MISSION_CURRENT, 1.0)
    assert vehicle.long(SET_MISSION_CURRENT, seq).result == ACCEPTED
    assert vehicle.missions.current_seq == 1
    assert vehicle.step().mission_seq == 1


@pytest.mark.parametrize("seq", [3.0, -2.0, 1.5])
def test_set_mission_current_outside_the_mission_fails(seq: float) -> None:
    """Given a three-item mission, a seq it does not have is refused with the valid range,
    and the current item stays. common.xml (MAV_CMD_DO_SET_MISSION_CURRENT): "The command
    will ACK with MAV_RESULT_FAILED if the sequence number is out of range (including if
    there is no mission item)"."""
    vehicle = Vehicle()
    vehicle.upload(MISSION)
    outcome = vehicle.long(SET_MISSION_CURRENT, seq)
    assert outcome.text == f"mission set current refused: seq {seq:g} not in 0..2"
    assert vehicle.missions.current_seq == 0
    assert outcome.result == mavlink2.MAV_RESULT_FAILED


def test_set_mission_current_without_a_mission_says_there_is_none() -> None:
    """Given no mission, the refusal says that no mission is uploaded (a range "0..-1" tells
    the operator nothing)."""
    vehicle = Vehicle()
    outcome = vehicle.long(SET_MISSION_CURRENT, 0.0)
    assert outcome.result != ACCEPTED
    assert outcome.text is not None and "no mission" in outcome.text, outcome.text


def test_set_mission_current_to_item_0_with_reset_restarts_the_mission() -> None:
    """Given the current item 2, when p1 = 0 and p2 = 1 (reset), then the mission restarts at
    item 0."""
    vehicle = Vehicle()
    vehicle.upload(MISSION)
    vehicle.long(SET_MISSION_CURRENT, 2.0)
    assert vehicle.long(SET_MISSION_CURRENT, 0.0, 1.0).result == ACCEPTED
    assert vehicle.missions.current_seq == 0


@pytest.mark.parametrize(("seq", "expected"), [(-1.0, 1), (2.0, 2)])
def test_set_mission_current_reset_keeps_the_requested_item(seq: float, expected: int) -> None:
    """Given the current item 1, when p2 = 1 (reset) comes with p1 = -1 or p1 = 2, then the
    current item is the one p1 names. common.xml: reset "sets jump counters to initial values
    (to reset counters without changing the current mission item set the param1 to -1)";
    the reset does not choose the item."""
    vehicle = Vehicle()
    vehicle.upload(MISSION)
    vehicle.long(SET_MISSION_CURRENT, 1.0)
    assert vehicle.long(SET_MISSION_CURRENT, seq, 1.0).result == ACCEPTED
    assert vehicle.missions.current_seq == expected


# ---- DO_REPOSITION --------------------------------------------------------------------------


def test_reposition_by_command_int_in_frame_6_flies_to_the_point() -> None:
    """Given a hover, when DO_REPOSITION comes as MAVSDK's goto sends it (COMMAND_INT), in
    frame 6 (GLOBAL_RELATIVE_ALT_INT: degE7 x/y, z above home) with a point 10 m east and 5 m
    south at 3 m, then ACCEPTED and the reference settles at (10, -5, 3) ENU."""
    vehicle = Vehicle()
    vehicle.hovering()
    x, y = geo_e7(10.0, -5.0)
    frame = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert vehicle.int_(REPOSITION, frame, x, y, 3.0) == CommandOutcome(ACCEPTED)
    ref = vehicle.settle(MOVE_S, "waiting for the reposition to end")
    assert_near(ref.pos_enu_m, (10.0, -5.0, 3.0), "after the reposition")


def test_reposition_by_command_int_in_an_absolute_frame_subtracts_the_home_altitude() -> None:
    """Given a home 2550 m below the datum, when z is an absolute altitude (GLOBAL_INT) 3 m
    above home, then the reference settles 3 m up, not kilometres off."""
    vehicle = Vehicle()
    vehicle.hovering()
    x, y = geo_e7(-4.0, 6.0)
    z = HOME.alt_m + 3.0
    assert vehicle.int_(REPOSITION, mavlink2.MAV_FRAME_GLOBAL_INT, x, y, z).result == ACCEPTED
    ref = vehicle.settle(MOVE_S, "waiting for the reposition to end")
    assert_near(ref.pos_enu_m, (-4.0, 6.0, 3.0), "after the reposition")


def test_reposition_by_command_long_takes_float_degrees_and_nan_keeps() -> None:
    """Given a hover, when DO_REPOSITION comes by COMMAND_LONG with lat/lon NaN (keep) and an
    absolute altitude 4 m above home, then the reference climbs straight up to 4 m; then with
    float degrees of a point 6 m north and altitude NaN (keep), it flies there at 4 m."""
    vehicle = Vehicle()
    vehicle.hovering()
    assert vehicle.long(REPOSITION, NAN, NAN, NAN, NAN, NAN, NAN, HOME.alt_m + 4.0).result == (
        ACCEPTED
    )
    ref = vehicle.settle(MOVE_S, "waiting for the climb")
    assert_near(ref.pos_enu_m, (0.0, 0.0, 4.0), "after the climb")

    geo = LTP.to_geo((0.0, 6.0, 0.0))
    assert vehicle.long(REPOSITION, NAN, NAN, NAN, NAN, geo.lat_deg, geo.lon_deg).result == (
        ACCEPTED
    )
    ref = vehicle.settle(MOVE_S, "waiting for the move north")
    assert_near(ref.pos_enu_m, (0.0, 6.0, 4.0), "after the move")


def test_reposition_yaw_is_ned_radians() -> None:
    """Given a hover facing east (ENU yaw 0), when DO_REPOSITION keeps the position and asks
    for p4 = 0 rad (north in NED, as PX4 and MAVSDK mean it), then the reference turns to
    face north: ENU yaw pi/2."""
    vehicle = Vehicle()
    vehicle.hovering()
    assert vehicle.long(REPOSITION, NAN, NAN, NAN, 0.0).result == ACCEPTED
    ref = vehicle.settle(MOVE_S, "waiting for the turn")
    assert ref.yaw_rad == pytest.approx(math.pi / 2, abs=1e-3)


def test_reposition_command_int_zero_zero_keeps_the_horizontal_position() -> None:
    vehicle = Vehicle()
    vehicle.hovering()
    frame = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert vehicle.int_(REPOSITION, frame, 0, 0, 3.5).result == ACCEPTED
    ref = vehicle.settle(MOVE_S, "waiting for the climb")
    assert_near(ref.pos_enu_m, (0.0, 0.0, 3.5), "after the climb")


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda v: v.int_(REPOSITION, mavlink2.MAV_FRAME_LOCAL_NED, 1, 1, 1.0), "frame 1"),
        (lambda v: v.long(REPOSITION, NAN, NAN, NAN, NAN, 95.0, 0.0, NAN), "lat"),
    ],
)
def test_reposition_to_an_unusable_target_is_denied(
    make: Callable[[Vehicle], CommandOutcome], words: str
) -> None:
    vehicle = Vehicle()
    vehicle.hovering()
    outcome = make(vehicle)
    assert outcome.result == DENIED
    assert outcome.text is not None and outcome.text.startswith("reposition refused")
    assert words in outcome.text


def test_reposition_on_the_ground_is_refused() -> None:
    """Disarmed, a reposition is TEMPORARILY_REJECTED (arming cures it); armed on the ground
    it is DENIED (a reposition does not take off)."""
    vehicle = Vehicle()
    x, y = geo_e7(3.0, 3.0)
    frame = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert vehicle.int_(REPOSITION, frame, x, y, 3.0) == CommandOutcome(
        TEMPORARILY_REJECTED, "reposition refused: disarmed"
    )
    vehicle.long(ARM, 1.0)
    assert vehicle.int_(REPOSITION, frame, x, y, 3.0) == CommandOutcome(
        DENIED, "reposition refused: on the ground"
    )


# ---- messages -------------------------------------------------------------------------------


def test_set_message_interval_changes_the_stream() -> None:
    """Given ATTITUDE at its 50 Hz default, when its interval is set to 100 000 us (10 Hz),
    then ACCEPTED and the scheduler reports 100 000 us; p2 = 0 restores the default."""
    vehicle = Vehicle()
    default = vehicle.streams.interval_us(ATTITUDE_ID)
    assert vehicle.long(SET_MESSAGE_INTERVAL, ATTITUDE_ID, 100_000.0) == CommandOutcome(ACCEPTED)
    assert vehicle.streams.interval_us(ATTITUDE_ID) == 100_000
    assert vehicle.long(SET_MESSAGE_INTERVAL, ATTITUDE_ID, 0.0).result == ACCEPTED
    assert vehicle.streams.interval_us(ATTITUDE_ID) == default


def test_set_message_interval_nan_is_denied_and_changes_nothing() -> None:
    vehicle = Vehicle()
    before = vehicle.streams.interval_us(ATTITUDE_ID)
    outcome = vehicle.long(SET_MESSAGE_INTERVAL, ATTITUDE_ID, NAN)
    assert outcome == CommandOutcome(DENIED, "message interval refused: interval is not a number")
    assert vehicle.streams.interval_us(ATTITUDE_ID) == before


def test_set_message_interval_of_a_message_not_streamed_is_unsupported() -> None:
    vehicle = Vehicle()
    battery = mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS
    assert vehicle.long(SET_MESSAGE_INTERVAL, battery, 1e6).result == UNSUPPORTED
    assert vehicle.commander.rejected == 1


@pytest.mark.parametrize(
    "message_id",
    [
        mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,  # 148, MAVSDK asks on discovery (§2.2)
        mavlink2.MAVLINK_MSG_ID_HOME_POSITION,  # 242
        mavlink2.MAVLINK_MSG_ID_HEARTBEAT,
        ATTITUDE_ID,  # any streamed message
    ],
)
def test_request_message_is_accepted_with_the_message_to_send(message_id: int) -> None:
    vehicle = Vehicle()
    outcome = vehicle.long(REQUEST_MESSAGE, float(message_id))
    assert outcome == CommandOutcome(ACCEPTED, send=(SendMessage(message_id),))


def test_request_message_interval_carries_the_message_asked_about() -> None:
    """MESSAGE_INTERVAL (244) is about another message, named in p2: that id goes along."""
    vehicle = Vehicle()
    outcome = vehicle.long(REQUEST_MESSAGE, 244.0, float(ATTITUDE_ID))
    assert outcome == CommandOutcome(ACCEPTED, send=(SendMessage(244, float(ATTITUDE_ID)),))


@pytest.mark.parametrize(("message_id", "result"), [(147.0, UNSUPPORTED), (NAN, DENIED)])
def test_request_message_we_cannot_send_is_refused(message_id: float, result: int) -> None:
    vehicle = Vehicle()
    outcome = vehicle.long(REQUEST_MESSAGE, message_id)
    assert outcome.result == result
    assert outcome.send == ()


def test_request_autopilot_capabilities() -> None:
    """MAVSDK's legacy request (520, p1 = 1, §2.2) gets AUTOPILOT_VERSION; p1 = 0 asks for
    nothing and is accepted without a message."""
    vehicle = Vehicle()
    assert vehicle.long(REQUEST_CAPABILITIES, 1.0) == CommandOutcome(
        ACCEPTED, send=(SendMessage(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION),)
    )
    assert vehicle.long(REQUEST_CAPABILITIES, 0.0) == CommandOutcome(ACCEPTED)


def test_unknown_command_is_unsupported_and_counted() -> None:
    """Given a command this vehicle does not implement (DO_SET_SERVO), then UNSUPPORTED with
    no side effect, and every non-ACCEPTED answer counts in ``rejected``."""
    vehicle = Vehicle(nav_ok=False)
    assert vehicle.long(mavlink2.MAV_CMD_DO_SET_SERVO, 1.0, 1500.0) == CommandOutcome(UNSUPPORTED)
    assert vehicle.commander.rejected == 1
    vehicle.long(ARM, 1.0)  # DENIED: no navigation
    vehicle.long(TAKEOFF)  # TEMPORARILY_REJECTED: disarmed
    vehicle.long(REQUEST_MESSAGE, 148.0)  # ACCEPTED: not counted
    assert vehicle.commander.rejected == 3
