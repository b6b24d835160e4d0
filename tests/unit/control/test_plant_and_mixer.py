"""Plant model (1) and the two sides of the coaxial mixer (CONTROL.md §1, §2)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fcu.control.control_types import ModelInputs
from fcu.control.mixer import mix
from sim_bridge.common.params import ParamError, param_specs, param_values, with_params
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands, unmix
from sim_bridge.plant.dynamics import CoaxialPlant, derivatives, rk4_step
from sim_bridge.plant.vehicle import VehicleParams

VEHICLE = VehicleParams()
DT = 1.0 / 400.0


def test_hover_trim_is_an_equilibrium() -> None:
    """Given level attitude, no wind and u1 = g_m, every derivative of model (1) is zero."""
    x = VehicleState.hover((1.0, 2.0, 3.0), yaw_rad=0.7).to_vector()
    xdot = derivatives(0.0, x, (VEHICLE.gravity_mps2, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), VEHICLE)
    assert xdot == [0.0] * 12


def test_drag_opposes_airspeed_and_carries_the_vehicle_with_the_wind() -> None:
    """Given hover thrust in a steady 5 m/s east wind, the vehicle accelerates downwind and its
    ground speed tends to the wind speed (damping sign of CONTROL.md §1: -c (v - v_w))."""
    x = VehicleState.hover((0.0, 0.0, 3.0)).to_vector()
    u = (VEHICLE.gravity_mps2, 0.0, 0.0, 0.0)
    xdot = derivatives(0.0, x, u, (5.0, 0.0, 0.0), VEHICLE)
    assert xdot[3] == pytest.approx(VEHICLE.drag_xy_per_s * 5.0)
    for _ in range(int(60 / DT)):
        x = rk4_step(x, u, (5.0, 0.0, 0.0), DT, VEHICLE)
    # first-order approach with time constant 1/c = 6.7 s: after 60 s, 5 exp(-9) = 6e-4 m/s left
    assert x[3] == pytest.approx(5.0 - 5.0 * math.exp(-VEHICLE.drag_xy_per_s * 60.0), abs=1e-6)


def test_rk4_matches_the_exact_rate_decay() -> None:
    """Given a roll rate and no input, RK4 at 400 Hz follows exp(-c t) to 1e-10."""
    x = VehicleState(0.0, (0, 0, 3), (0, 0, 0), (0, 0, 0), (1.0, 0.0, 0.0)).to_vector()
    u = (VEHICLE.gravity_mps2, 0.0, 0.0, 0.0)
    for _ in range(400):
        x = rk4_step(x, u, (0.0, 0.0, 0.0), DT, VEHICLE)
    # RK4's local error is (c dt)^5 / 120 per step, ~1e-17 here
    assert x[9] == pytest.approx(math.exp(-VEHICLE.damping_roll_per_s), abs=1e-10)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_mixer_round_trip(rng: np.random.Generator) -> None:
    """Given random attitudes, rates and inputs inside the limits, when the FCU mixes and the
    simulator unmixes with the same parameters, then u1..u4 come back to 1e-9."""
    for _ in range(300):
        euler = tuple(rng.uniform([-0.5, -0.5, -3.0], [0.5, 0.5, 3.0]))
        rates = tuple(rng.uniform(-1.0, 1.0, 3))
        inputs = ModelInputs(
            float(rng.uniform(0.8, 1.2) * VEHICLE.gravity_mps2),
            *(float(v) for v in rng.uniform(-4.0, 4.0, 2)),
            float(rng.uniform(-1.5, 1.5)),
        )
        out = mix(inputs, euler, rates, VEHICLE)
        assert not any(out.saturated)
        applied = unmix(out.commands, euler, rates, VEHICLE)
        assert applied.u1_mps2 == pytest.approx(inputs.u1_mps2, abs=1e-9)
        expected = (inputs.u2_rad_s2, inputs.u3_rad_s2, inputs.u4_rad_s2)
        assert applied.euler_acc_rad_s2 == pytest.approx(expected, abs=1e-9)
        assert not applied.clipped


def test_hover_commands_split_thrust_between_the_rotors() -> None:
    """Given hover, each rotor carries half the weight and the cyclic is centred."""
    out = mix(ModelInputs(VEHICLE.gravity_mps2, 0.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), VEHICLE)
    half = 0.5 * VEHICLE.weight_n / VEHICLE.rotor_thrust_max_n
    assert out.commands == ActuatorCommands(half, half, 0.0, 0.0)


def test_mixer_saturates_and_reports() -> None:
    """Given a roll demand beyond the disc-tilt limit, the cyclic is clamped and flagged."""
    out = mix(ModelInputs(VEHICLE.gravity_mps2, 50.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), VEHICLE)
    assert out.commands.cyclic_roll_frd == 1.0
    assert out.saturated == (False, False, True, False)


def test_simulator_clamps_non_numbers_and_out_of_range_commands() -> None:
    """Given out-of-range rotor commands, the plant applies clamped values and counts the step;
    given a non-number, it holds the last valid command and counts the rejection."""
    plant = CoaxialPlant(VEHICLE, VehicleState.hover((0.0, 0.0, 3.0)))
    plant.step(ActuatorCommands(7.0, 7.0, -3.0, 0.2), (0.0, 0.0, 0.0), DT)
    assert plant.clipped_steps == 1
    assert plant.last_applied is not None
    assert plant.last_applied.thrust_n == 2 * VEHICLE.rotor_thrust_max_n
    held = plant.last_applied
    state = plant.step(ActuatorCommands(math.nan, 0.5, 0.0, math.inf), (0.0, 0.0, 0.0), DT)
    assert plant.rejected_commands == 1
    assert plant.last_applied.thrust_n == held.thrust_n
    assert all(math.isfinite(v) for v in state.to_vector())


def test_actuator_lag_delays_the_angular_acceleration() -> None:
    """Given a 20 ms lag and a 1 rad/s^2 roll step, after 20 ms the roll rate is the integral
    of 1 - exp(-t / tau) over one tau, tau e^-1 = 7.4 mrad/s (without lag: 20 mrad/s)."""
    lagged = dataclasses.replace(VEHICLE, actuator_lag_s=0.02, damping_roll_per_s=0.0)
    plant = CoaxialPlant(lagged, VehicleState.hover((0.0, 0.0, 3.0)))
    cmd = mix(
        ModelInputs(VEHICLE.gravity_mps2, 0.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), lagged
    ).commands
    plant.step(cmd, (0.0, 0.0, 0.0), DT)  # settle the lag state at zero
    step = mix(
        ModelInputs(VEHICLE.gravity_mps2, 1.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), lagged
    ).commands
    rate = 0.0
    for _ in range(8):  # 20 ms
        rate = plant.step(step, (0.0, 0.0, 0.0), DT).euler_rate_rad_s[0]
    # the lag is discretised per 2.5 ms step, which shifts the figure by a fraction of a step
    assert rate == pytest.approx(0.02 * math.exp(-1.0), rel=0.15)


def test_parameter_table_declares_every_row_properly() -> None:
    """Every vehicle parameter has a MAVLink-sized name, a unit, and a default in range."""
    specs = param_specs(VehicleParams)
    assert len({s.name for s in specs}) == len(specs)
    for s in specs:
        assert len(s.name) <= 16 and s.unit and s.description
        assert s.minimum <= s.default <= s.maximum


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("VEH_MASS", math.nan, "finite"),
        ("VEH_MASS", 99.0, "outside"),
        ("NOPE", 1.0, "unknown"),
        ("VEH_MASS", True, "number"),
    ],
)
def test_parameter_table_refuses_bad_values(name: str, value: float, words: str) -> None:
    """Given a NaN, out-of-range, unknown or non-numeric value, with_params refuses it in one
    sentence, and the table is unchanged."""
    with pytest.raises(ParamError, match=words):
        with_params(VEHICLE, {name: value})
    assert param_values(VEHICLE)["VEH_MASS"] == 1.8


def test_parameter_table_sets_values_by_name() -> None:
    heavier = with_params(VEHICLE, {"VEH_MASS": 2.0, "ENV_GRAVITY": 3.72})
    assert (heavier.mass_kg, heavier.gravity_mps2) == (2.0, 3.72)
