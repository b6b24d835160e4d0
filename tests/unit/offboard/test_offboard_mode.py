"""OFFBOARD mode through the real commander and navigator (offboard.md §1.6, §2.3, §2.4).

The commander is built around its real navigator as in test_commander; the offboard signal is
a flag the test sets (the service's wall clock is not involved here). The vehicle tracks the
reference perfectly (test_commander's Vehicle). Positions to 1 cm as there.
"""

from __future__ import annotations

import math

from test_commander import ACCEPTED, ARM, CUSTOM, SET_MODE, TEMPORARILY_REJECTED, Vehicle

from fcu.commander import Commander
from fcu.guidance.setpoint_follower import SetpointTarget
from fcu.mission.flight_modes import FlightMode
from fcu.mission.navigator import LANDED_IN_AIR, LANDED_ON_GROUND

PX4_OFFBOARD = 6
PX4_AUTO, PX4_HOLD = 4, 3


class OffboardVehicle(Vehicle):
    def __init__(self) -> None:
        super().__init__()
        self.signal = False
        self.commander = Commander(
            self.navigator,
            self.missions,
            self.streams,
            self.commander.ltp,
            lambda: self.check,
            offboard_available=lambda: self.signal,
        )

    def setpoint(self, target: SetpointTarget) -> None:
        """What the service does with a valid setpoint: proof of life, then to the navigator."""
        self.signal = True
        self.navigator.offboard_setpoint(self.t_s, target)

    def offboard(self) -> int:
        return self.long(SET_MODE, CUSTOM, PX4_OFFBOARD, 0).result


def test_disarmed_the_switch_is_accepted_with_or_without_setpoints():
    """PX4's table: disarmed, DO_SET_MODE OFFBOARD is ACCEPTED even with no signal, and the
    mode is then OFFBOARD (HEARTBEAT custom_mode 6 << 16)."""
    vehicle = OffboardVehicle()
    assert vehicle.offboard() == ACCEPTED
    assert vehicle.navigator.mode is FlightMode.OFFBOARD


def test_armed_without_setpoints_the_switch_is_temporarily_rejected():
    """Armed in HOLD with no offboard signal: TEMPORARILY_REJECTED (MAVSDK's CommandDenied),
    with the reason; the mode stays."""
    vehicle = OffboardVehicle()
    vehicle.hovering()
    outcome = vehicle.long(SET_MODE, CUSTOM, PX4_OFFBOARD, 0)
    assert outcome.result == TEMPORARILY_REJECTED
    assert "no offboard signal" in (outcome.text or "")
    assert vehicle.navigator.mode is FlightMode.HOLD


def test_arming_in_offboard_needs_the_signal():
    """Disarmed in OFFBOARD without a signal, arming is TEMPORARILY_REJECTED ("No offboard
    signal"); with one, ACCEPTED."""
    vehicle = OffboardVehicle()
    assert vehicle.offboard() == ACCEPTED
    outcome = vehicle.long(ARM, 1.0)
    assert outcome.result == TEMPORARILY_REJECTED
    assert not vehicle.commander.armed
    vehicle.setpoint(SetpointTarget(pos_enu_m=(0.0, 0.0, 0.0)))
    assert vehicle.long(ARM, 1.0).result == ACCEPTED


def test_on_the_ground_offboard_takes_off_when_a_setpoint_climbs_and_flies_it():
    """MAVSDK's offboard_position_ned order: a setpoint at the ground, start (switch), arm;
    the vehicle stays on the ground until a setpoint asks to climb (5 m up), then flies to it
    and holds there; the landed state goes IN_AIR."""
    vehicle = OffboardVehicle()
    vehicle.setpoint(SetpointTarget(pos_enu_m=(0.0, 0.0, 0.0), yaw_rad=0.0))
    assert vehicle.offboard() == ACCEPTED
    assert vehicle.long(ARM, 1.0).result == ACCEPTED
    vehicle.setpoint(SetpointTarget(pos_enu_m=(0.0, 0.0, 0.0), yaw_rad=0.0))
    for _ in range(50):
        assert vehicle.step().landed_state == LANDED_ON_GROUND
    target = (3.0, -2.0, 5.0)
    for _ in range(round(30.0 / 0.02)):
        vehicle.setpoint(SetpointTarget(pos_enu_m=target, yaw_rad=math.pi / 2))
        out = vehicle.step()
    assert out.mode is FlightMode.OFFBOARD
    assert out.landed_state == LANDED_IN_AIR
    assert math.dist(vehicle.nav.pos_enu_m, target) < 0.01, vehicle.nav.pos_enu_m


def test_setpoints_before_the_switch_are_not_flown_and_hold_brakes_out_of_offboard():
    """In the air in HOLD a setpoint 10 m away is only proof of life; after the switch the
    vehicle holds until the next setpoint comes, then flies it; HOLD stops it where it is."""
    vehicle = OffboardVehicle()
    start = vehicle.hovering().pos_enu_m
    vehicle.setpoint(SetpointTarget(pos_enu_m=(10.0, 0.0, 2.5)))
    assert vehicle.offboard() == ACCEPTED
    for _ in range(100):
        vehicle.step()
    assert math.dist(vehicle.nav.pos_enu_m, start) < 0.01
    for _ in range(100):  # 2 s at 2 m/s at most
        vehicle.setpoint(SetpointTarget(pos_enu_m=(10.0, 0.0, 2.5)))
        vehicle.step()
    moved = vehicle.nav.pos_enu_m[0]
    assert 0.5 < moved < 4.5, moved
    assert vehicle.long(SET_MODE, CUSTOM, PX4_AUTO, PX4_HOLD).result == ACCEPTED
    vehicle.setpoint(SetpointTarget(pos_enu_m=(10.0, 0.0, 2.5)))  # ignored out of OFFBOARD
    ref = vehicle.settle(10.0, "after HOLD")
    assert ref.pos_enu_m[0] < 8.0, ref.pos_enu_m


def test_a_setpoint_brought_to_the_ground_lands_and_disarms():
    """In the air in OFFBOARD, a setpoint at the ground (MAVSDK's offboard_position_ned ends
    at down 0) brings the vehicle down; once the landing detector agrees the navigator asks
    for the disarm once and reports ON_GROUND, as a landing does (PX4 disarms a landed
    offboard vehicle)."""
    vehicle = OffboardVehicle()
    vehicle.hovering()
    vehicle.setpoint(SetpointTarget(pos_enu_m=(0.0, 0.0, 2.5)))
    assert vehicle.offboard() == ACCEPTED
    disarm_requests = 0
    for _ in range(round(30.0 / 0.02)):
        vehicle.setpoint(SetpointTarget(pos_enu_m=(1.0, 0.0, 0.0)))
        out = vehicle.step()
        disarm_requests += out.request_disarm
        if out.request_disarm:
            vehicle.commander.disarm()
    assert disarm_requests == 1
    assert out.landed_state == LANDED_ON_GROUND
    assert not vehicle.commander.armed
    # down within the 2 cm at which the reference counts as at the ground (the rotors idle
    # there), plus the 1 cm of this module
    assert math.dist(vehicle.nav.pos_enu_m, (1.0, 0.0, 0.0)) < 0.03, vehicle.nav.pos_enu_m
