"""Take-off and touchdown in a steady side wind, flown in process: ControlLoop, plant on its skids.

The vehicle leaves the ground level (the skids hold it) while the wind's drag already acts, so
every controller must tilt into the wind after lift-off exactly as it would if the same wind
hit it in hover: that drift belongs to the airborne controller, and the take-off must add
nothing to it. What a take-off can add, and did before: a climb whose acceleration leaves no
thrust for the tilt (the thrust sits at its limit and the vehicle falls behind its reference,
and the PID, which gives its thrust to the climb first, drifts twice as far as in hover), and a
reference that creeps in the first centimetres so the vehicle touches the ground again and is
levelled. At touchdown the vehicle must stay where it landed: resting on its skids with the
rotors carrying its weight it bounced, was levelled in the wind and drifted downwind.

Wind: 7.3 m/s, the S2 profile's wind at its start (drag 1.1 m/s^2, 16 deg of tilt to hold).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import pytest

from fcu.control.flat_gains import FlatGains
from fcu.control.loop import ControlLoop
from fcu.guidance.reference import FlatReference
from fcu.mission.flight_tasks import LandTask, takeoff_task
from fcu.mission.nav_params import NavParams
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.dynamics import CoaxialPlant, trimmed_hover
from sim_bridge.plant.vehicle import VehicleParams
from sitl.simulation import wind_step_in_hover as hover_drift

DT_S = 1.0 / 400.0
VEHICLE = VehicleParams()
WIND_ENU_MPS = (7.1, -1.6, 0.0)
TAKEOFF_ALT_M = 3.0
FLOWN_S = 6.0  # the horizontal transient of every controller is over by then (peaks < 2.5 s)
CONTROLLERS = ("feso", "ladrc", "pid", "pid_tuned")


def horizontal(p: tuple[float, float, float]) -> float:
    return math.hypot(p[0], p[1])


@dataclass(frozen=True)
class Takeoff:
    max_xy_error_m: float
    max_z_error_m: float
    thrust_limited_steps: int  # steps whose thrust (u1) demand was clipped
    touchdowns: int  # contacts with the ground after lift-off


@functools.cache
def take_off(controller: str) -> Takeoff:
    """Take off from the ground to 3 m in the side wind and fly FLOWN_S seconds."""
    loop = ControlLoop(VEHICLE, FlatGains(), controller, DT_S)
    plant = CoaxialPlant(VEHICLE, VehicleState.hover((0.0, 0.0, 0.0)), ground_alt_m=0.0)
    task = takeoff_task(
        0.0, FlatReference.hold((0.0, 0.0, 0.0), 0.0), TAKEOFF_ALT_M, None, NavParams()
    )
    max_xy = max_z = 0.0
    limited = 0
    for k in range(round(FLOWN_S / DT_S)):
        t = k * DT_S
        truth = plant.state
        ref = task.reference_at(t)
        out = loop.step(t, truth, ref, True, plant.accelerometer_frd_mps2())
        if out.control is not None:
            limited += out.control.saturated[0]
        max_xy = max(max_xy, horizontal(truth.pos_enu_m))
        max_z = max(max_z, abs(truth.pos_enu_m[2] - ref.pos_enu_m[2]))
        plant.step(out.commands, WIND_ENU_MPS, DT_S)
    return Takeoff(max_xy, max_z, limited, plant.touchdowns)


@functools.cache
def wind_step_in_hover(controller: str) -> float:
    """The horizontal drift (m) when the same wind hits the vehicle hovering level at 3 m."""
    return hover_drift(controller, FlatGains(), WIND_ENU_MPS, FLOWN_S)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_takeoff_drift_is_that_of_the_same_wind_hitting_a_hover(controller: str) -> None:
    """Given the vehicle on the ground in a 7.3 m/s side wind, when it takes off to 3 m, then
    its horizontal drift is at most 10 % more than when the same wind hits it hovering level
    (the margin covers the climb's thrust changes and the lift-off instant). The PID (PX4
    defaults) drifted 0.95 m against 0.50 m in hover while its thrust was held at the limit."""
    flown = take_off(controller)
    in_hover = wind_step_in_hover(controller)
    assert flown.max_xy_error_m <= 1.1 * in_hover, (
        f"{controller}: take-off drift {flown.max_xy_error_m:.3f} m, the same wind in hover "
        f"{in_hover:.3f} m (limit {1.1 * in_hover:.3f} m)"
    )


def test_feso_takes_off_in_the_side_wind_with_less_drift_than_the_tuned_pid() -> None:
    """Given the same take-off, the FESO (aided observers: the accelerometer shows the drag the
    moment the skids unload) drifts less than the re-tuned PID. Measured: 49 mm against 79 mm;
    before the aided observers and the bandwidth design the FESO drifted 274 mm."""
    feso, pid = take_off("feso"), take_off("pid_tuned")
    assert feso.max_xy_error_m < pid.max_xy_error_m, (
        f"feso {feso.max_xy_error_m:.3f} m, pid_tuned {pid.max_xy_error_m:.3f} m"
    )


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_takeoff_climbs_with_thrust_to_spare_for_the_tilt(controller: str) -> None:
    """Given the same take-off, the vehicle follows the climb within 2 cm, never needs more
    thrust than TW_MAX and never touches the ground again. The 16 deg of tilt costs 4 % of the
    thrust; a climb at NAV_ACCEL = 1 m/s^2 asked (3.711 + 1) / cos 16 deg = 4.90 m/s^2, over
    the 4.82 limit, and fell 10 cm behind. The PID's z channel, the laxest, lags a climb within
    the limits by 1.7 cm."""
    flown = take_off(controller)
    assert flown.max_z_error_m <= 0.02, f"{controller}: {flown.max_z_error_m:.3f} m behind"
    assert flown.thrust_limited_steps == 0, f"{controller}: {flown.thrust_limited_steps} steps"
    assert flown.touchdowns == 0, f"{controller}: touched the ground {flown.touchdowns} times"


@dataclass(frozen=True)
class Touchdown:
    touchdowns: int
    drift_after_touchdown_m: float
    saturated_after_touchdown: int
    touchdown_mps: float


@functools.cache
def land(controller: str) -> Touchdown:
    """From a trimmed hover at 1 m in the side wind: hold 4 s, land, stay 2 s on the ground."""
    start = (0.0, 0.0, 1.0)
    loop = ControlLoop(VEHICLE, FlatGains(), controller, DT_S)
    plant = CoaxialPlant(
        VEHICLE, trimmed_hover(VEHICLE, start, 0.0, WIND_ENU_MPS), ground_alt_m=0.0
    )
    hold = FlatReference.hold(start, 0.0)
    hold_s = 4.0
    task = LandTask(hold_s, hold, 0.0, NavParams())
    end_s = hold_s + task.duration_s + 2.0
    touchdown_at = None
    saturated = 0
    for k in range(round(end_s / DT_S)):
        t = k * DT_S
        ref = hold if t < hold_s else task.reference_at(t)
        out = loop.step(t, plant.state, ref, True, plant.accelerometer_frd_mps2())
        if touchdown_at is not None:
            saturated += out.saturated
        plant.step(out.commands, WIND_ENU_MPS, DT_S)
        if touchdown_at is None and plant.touchdowns:
            touchdown_at = plant.state.pos_enu_m
    assert touchdown_at is not None, f"{controller}: never touched down"
    drift = math.dist(plant.state.pos_enu_m[:2], touchdown_at[:2])
    return Touchdown(plant.touchdowns, drift, saturated, plant.last_touchdown_mps)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_touchdown_in_a_side_wind_stays_down_where_it_landed(controller: str) -> None:
    """Given a landing in the side wind, the skids meet the ground once, softly (below half the
    landing speed), and the vehicle then stays within 5 mm of where it touched, with no
    saturated step: it rests on its skids with the rotors idle. Before, the rotors went on
    carrying its weight: it bounced, was levelled in the wind, drifted 7 cm downwind with the
    cyclic saturated, and bounced again."""
    landed = land(controller)
    assert landed.touchdowns == 1, f"{controller}: {landed.touchdowns} touchdowns"
    assert landed.touchdown_mps < 0.5 * NavParams().land_speed_mps
    assert landed.drift_after_touchdown_m <= 0.005, (
        f"{controller}: drifted {landed.drift_after_touchdown_m:.4f} m after touchdown"
    )
    assert landed.saturated_after_touchdown == 0, (
        f"{controller}: {landed.saturated_after_touchdown} saturated steps on the ground"
    )
