"""Ground contact of the plant: landed on skids, lift-off, touchdown, hard landings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands, unmix
from sim_bridge.plant.dynamics import HARD_LANDING_MPS, CoaxialPlant, rk4_step
from sim_bridge.plant.vehicle import VehicleParams

VEHICLE = VehicleParams()
DT = 1.0 / 400.0
CALM = (0.0, 0.0, 0.0)
GROUND_M = 0.0


def collective(u1_mps2: float, yaw_split: float = 0.0) -> ActuatorCommands:
    """Equal rotor commands giving thrust per mass ``u1_mps2``, the lower rotor ``yaw_split``
    above the upper one (a yaw torque), cyclic centred."""
    each = u1_mps2 * VEHICLE.mass_kg / (2.0 * VEHICLE.rotor_thrust_max_n)
    return ActuatorCommands(each - yaw_split / 2, each + yaw_split / 2, 0.0, 0.0)


def landed(yaw_rad: float = 0.7) -> CoaxialPlant:
    return CoaxialPlant(
        VEHICLE, VehicleState.hover((3.0, -2.0, GROUND_M), yaw_rad), ground_alt_m=GROUND_M
    )


def test_idle_on_the_ground_stays_put_for_ten_seconds() -> None:
    """Given the vehicle landed, when idle commands are applied for 10 s in a 5 m/s wind with a
    yaw torque, then it does not move at all, stays on the ground and counts no touchdown."""
    plant = landed()
    start = plant.state
    assert plant.on_ground
    idle_with_torque = ActuatorCommands(0.0, 0.3, 0.0, 0.0)
    for _ in range(round(10.0 / DT)):
        state = plant.step(idle_with_torque, (5.0, 0.0, 0.0), DT)
        assert plant.on_ground
    assert state.pos_enu_m == start.pos_enu_m
    assert state.vel_enu_mps == (0.0, 0.0, 0.0)
    assert state.euler_rad == start.euler_rad
    assert state.euler_rate_rad_s == (0.0, 0.0, 0.0)
    assert plant.last_acc_enu_mps2 == (0.0, 0.0, 0.0)
    assert (plant.touchdowns, plant.hard_landings) == (0, 0)


def test_full_thrust_lifts_off() -> None:
    """Given the vehicle landed, full thrust (T/W = 2 x 5.2 N / 6.7 N = 1.56) lifts it: after
    1 s it is airborne and climbing, about (T/W - 1) g_m t^2 / 2 = 1 m up."""
    plant = landed()
    for _ in range(round(1.0 / DT)):
        state = plant.step(ActuatorCommands(1.0, 1.0, 0.0, 0.0), CALM, DT)
    assert not plant.on_ground
    assert state.vel_enu_mps[2] > 0.0
    excess_mps2 = 2 * VEHICLE.rotor_thrust_max_n / VEHICLE.mass_kg - VEHICLE.gravity_mps2
    # heave drag c_z v slows the climb a little below the drag-free figure
    assert state.pos_enu_m[2] == pytest.approx(0.5 * excess_mps2, rel=0.05)


@pytest.mark.parametrize("thrust_over_weight", [0.0, 0.5, 0.99, 1.0])
def test_thrust_up_to_the_weight_does_not_lift_off(thrust_over_weight: float) -> None:
    """Given the vehicle landed, thrust at or below its weight leaves it on the ground."""
    plant = landed()
    command = collective(thrust_over_weight * VEHICLE.gravity_mps2)
    for _ in range(400):
        state = plant.step(command, CALM, DT)
    assert plant.on_ground
    assert state.pos_enu_m[2] == GROUND_M


def test_thrust_just_above_the_weight_lifts_off() -> None:
    plant = landed()
    command = collective(1.01 * VEHICLE.gravity_mps2)
    plant.step(command, CALM, DT)
    assert not plant.on_ground
    assert plant.state.pos_enu_m[2] > GROUND_M


def test_slow_descent_touches_down_and_stays() -> None:
    """Given a steady 0.5 m/s descent from 1 m (thrust g_m + c_z v_z balances the heave drag),
    the vehicle touches down after 2 s, softly, and stays down with the thrust unchanged."""
    start = VehicleState(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, -0.5), (0.0, 0.0, 1.2), CALM)
    plant = CoaxialPlant(VEHICLE, start, ground_alt_m=GROUND_M)
    command = collective(VEHICLE.gravity_mps2 + VEHICLE.drag_z_per_s * -0.5)
    touchdown_s = None
    for k in range(round(3.0 / DT)):
        state = plant.step(command, CALM, DT)
        if plant.on_ground and touchdown_s is None:
            touchdown_s = (k + 1) * DT
    assert touchdown_s == pytest.approx(2.0, abs=DT)
    assert plant.on_ground
    assert state.pos_enu_m == (0.0, 0.0, GROUND_M)
    assert state.euler_rad == (0.0, 0.0, 1.2)
    assert plant.touchdowns == 1
    assert plant.last_touchdown_mps == pytest.approx(0.5, abs=1e-6)
    assert plant.hard_landings == 0


def test_a_fall_counts_as_a_hard_landing() -> None:
    """Given idle rotors 2 m up, the vehicle falls and hits at about sqrt(2 g_m h) = 3.9 m/s,
    above the hard-landing limit."""
    plant = CoaxialPlant(VEHICLE, VehicleState.hover((0.0, 0.0, 2.0)), ground_alt_m=GROUND_M)
    for _ in range(round(3.0 / DT)):
        plant.step(ActuatorCommands.idle(), CALM, DT)
    assert plant.on_ground
    assert plant.touchdowns == 1
    assert plant.hard_landings == 1
    impact_mps = math.sqrt(2 * VEHICLE.gravity_mps2 * 2.0)
    assert plant.last_touchdown_mps > HARD_LANDING_MPS
    assert plant.last_touchdown_mps == pytest.approx(impact_mps, rel=0.05)


def test_start_below_the_ground_is_refused() -> None:
    with pytest.raises(ValueError, match="below the ground"):
        CoaxialPlant(VEHICLE, VehicleState.hover((0.0, 0.0, -0.1)), ground_alt_m=GROUND_M)


def random_flight(seed: int) -> tuple[VehicleState, list[ActuatorCommands], list[tuple]]:
    rng = np.random.default_rng(seed)
    start = VehicleState(
        0.0, (0.0, 0.0, 5.0), (0.3, -0.2, 0.1), (0.05, -0.04, 0.9), (0.1, -0.1, 0.05)
    )
    commands = [
        ActuatorCommands(*(float(v) for v in rng.uniform([0.2, 0.2, -1, -1], [0.8, 0.8, 1, 1])))
        for _ in range(400)
    ]
    winds = [tuple(float(v) for v in rng.normal(0.0, 2.0, 3)) for _ in range(400)]
    return start, commands, winds


def test_without_ground_the_plant_is_bit_identical_to_rk4() -> None:
    """Given no ground (the default), when 400 random commands and winds are applied, every
    state equals, bit for bit, unmix followed by rk4_step (the plant without the feature), and
    last_acc_enu_mps2 is the step's velocity change over dt."""
    start, commands, winds = random_flight(3)
    plant = CoaxialPlant(VEHICLE, start)
    x = start.to_vector()
    for command, wind in zip(commands, winds):
        applied = unmix(command, (x[6], x[7], x[8]), (x[9], x[10], x[11]), VEHICLE)
        u = (applied.u1_mps2, *applied.euler_acc_rad_s2)
        x_next = rk4_step(x, u, wind, DT, VEHICLE)
        assert plant.step(command, wind, DT).to_vector() == x_next
        assert plant.last_acc_enu_mps2 == tuple((x_next[i] - x[i]) / DT for i in (3, 4, 5))
        x = x_next
    assert not plant.on_ground


def test_a_ground_far_below_changes_nothing() -> None:
    """Given a ground never reached, the states are those of the plant without a ground."""
    start, commands, winds = random_flight(4)
    free = CoaxialPlant(VEHICLE, start)
    grounded = CoaxialPlant(VEHICLE, start, ground_alt_m=-1000.0)
    for command, wind in zip(commands, winds):
        assert free.step(command, wind, DT) == grounded.step(command, wind, DT)
    assert grounded.touchdowns == 0
