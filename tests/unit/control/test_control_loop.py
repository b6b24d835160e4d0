"""One FCU control step (fcu.control.loop): controller life cycle and the hover answer.

Known answer: at a trimmed hover (level, still, at the reference) the rotors carry the weight
and nothing else, so each of the two rotors gives m * g_m / 2 and its normalised command is
m * g_m / (2 * ROT_THR_MAX), whatever the controller. Every controller here computes that
trim exactly in the first step (no error to correct, observers start at zero disturbance),
so the tolerance is rounding: 1e-9.
"""

from __future__ import annotations

import pytest

from fcu.control.controllers import CONTROLLERS
from fcu.control.flat_gains import FlatGains
from fcu.control.loop import IDLE, ControlLoop
from fcu.guidance.reference import FlatReference
from sim_bridge.common.params import with_params
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.vehicle import VehicleParams

DT_S = 1.0 / 400.0  # the FCU's default control rate
VEHICLE = VehicleParams()
HOVER_AT = (1.0, -2.0, 3.0)
HOVER_NAV = VehicleState.hover(HOVER_AT, yaw_rad=0.3)
HOVER_REF = FlatReference.hold(HOVER_AT, 0.3)
TRIM_TOL = 1e-9  # see the module docstring


def hover_fraction(vehicle: VehicleParams) -> float:
    return vehicle.mass_kg * vehicle.gravity_mps2 / (2.0 * vehicle.rotor_thrust_max_n)


def new_loop(name: str = "feso", vehicle: VehicleParams = VEHICLE) -> ControlLoop:
    return ControlLoop(vehicle, FlatGains(), name, DT_S)


@pytest.mark.parametrize(("reference", "armed"), [(HOVER_REF, False), (None, True), (None, False)])
def test_disarmed_or_without_a_reference_the_rotors_idle(
    reference: FlatReference | None, armed: bool
) -> None:
    """Given a loop, when disarmed or the navigator gives no reference (on the ground), then
    the rotors are commanded idle, no control is reported and no controller exists."""
    loop = new_loop()
    out = loop.step(0.0, HOVER_NAV, reference, armed)
    assert out.commands == IDLE
    assert out.control is None
    assert not out.saturated
    assert loop.controller is None


def test_the_controller_is_built_at_the_first_reference_and_reused() -> None:
    """Given a loop without a controller, when a reference comes, then one controller of the
    selected type is built and the same object serves every later step."""
    loop = new_loop("feso")
    loop.step(0.0, HOVER_NAV, HOVER_REF, True)
    first = loop.controller
    assert first is not None and first.name == "feso"
    for k in range(1, 20):
        loop.step(k * DT_S, HOVER_NAV, HOVER_REF, True)
        assert loop.controller is first


@pytest.mark.parametrize("name", CONTROLLERS)
def test_hover_at_trim_commands_the_hover_thrust_fraction(name: str) -> None:
    """Given a trimmed hover at the reference, then both rotors get m g_m / (2 T_max), the
    cyclic is zero and nothing saturates, for every controller."""
    loop = new_loop(name)
    expected = hover_fraction(VEHICLE)
    assert 0.0 < expected < 1.0
    for k in range(10):
        out = loop.step(k * DT_S, HOVER_NAV, HOVER_REF, True)
        assert out.commands.upper_rotor == pytest.approx(expected, abs=TRIM_TOL)
        assert out.commands.lower_rotor == pytest.approx(expected, abs=TRIM_TOL)
        assert out.commands.cyclic_roll_frd == pytest.approx(0.0, abs=TRIM_TOL)
        assert out.commands.cyclic_pitch_frd == pytest.approx(0.0, abs=TRIM_TOL)
        assert not out.saturated
    assert loop.saturated_steps == 0


def test_a_heavier_vehicle_needs_proportionally_more_thrust() -> None:
    """The hover command follows the vehicle table the loop holds: 20 % more mass, 20 % more
    command (the answer is linear in m)."""
    heavy = with_params(VEHICLE, {"VEH_MASS": VEHICLE.mass_kg * 1.2})
    out = new_loop(vehicle=heavy).step(0.0, HOVER_NAV, HOVER_REF, True)
    assert out.commands.upper_rotor == pytest.approx(1.2 * hover_fraction(VEHICLE), abs=TRIM_TOL)


def test_losing_the_reference_drops_the_controller() -> None:
    """Given a running controller, when the reference goes (landed, disarmed), then the
    controller is dropped and the next reference gets a fresh one (so an observer never
    carries the ground reaction into the next flight)."""
    loop = new_loop()
    loop.step(0.0, HOVER_NAV, HOVER_REF, True)
    first = loop.controller
    loop.step(DT_S, HOVER_NAV, None, True)
    assert loop.controller is None
    loop.step(2 * DT_S, HOVER_NAV, HOVER_REF, True)
    assert loop.controller is not None and loop.controller is not first


def test_a_new_controller_type_takes_effect_at_the_next_build() -> None:
    """Given a flight with "feso", when CTRL_TYPE selects "pid" in flight, then the flight
    keeps "feso"; once the reference has gone, the next flight runs "pid"."""
    loop = new_loop("feso")
    loop.step(0.0, HOVER_NAV, HOVER_REF, True)
    loop.controller_name = "pid"
    loop.step(DT_S, HOVER_NAV, HOVER_REF, True)
    assert loop.controller is not None and loop.controller.name == "feso"

    loop.step(2 * DT_S, HOVER_NAV, HOVER_REF, False)
    loop.step(3 * DT_S, HOVER_NAV, HOVER_REF, True)
    assert loop.controller is not None and loop.controller.name == "pid"


@pytest.mark.parametrize("name", CONTROLLERS)
def test_a_climb_demand_beyond_the_thrust_limit_is_reported_as_saturation(name: str) -> None:
    """Given a vehicle held 30 m below its reference for 1 s (the reference does not ramp),
    then the thrust demand exceeds the TW_MAX limit: the rotors sit at the limit fraction
    u1_max m / (2 T_max), and a step that clamps its demand says so and is counted (STYLE.md
    7: a saturated actuator is a counted, named event)."""
    low = VehicleState.hover((HOVER_AT[0], HOVER_AT[1], HOVER_AT[2] - 30.0), yaw_rad=0.3)
    loop = new_loop(name)
    steps = round(1.0 / DT_S)
    for k in range(steps):
        out = loop.step(k * DT_S, low, HOVER_REF, True)
    limit = VEHICLE.u1_max_mps2 * VEHICLE.mass_kg / (2.0 * VEHICLE.rotor_thrust_max_n)
    assert out.commands.upper_rotor == pytest.approx(limit, abs=TRIM_TOL)
    assert out.saturated, f"{name}: thrust held at its limit but the step is not saturated"
    assert loop.saturated_steps > 0
