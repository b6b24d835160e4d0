"""The flat controllers as a whole: hover trim, no drift, anti-windup, bad input."""

from __future__ import annotations

import math

import pytest

from fcu.control.control_types import ControlOutput
from fcu.control.flat_controller import FlatController
from fcu.control.flat_gains import FlatGains
from fcu.control.mixer import mix
from fcu.guidance.reference import FlatReference
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.dynamics import CoaxialPlant, trimmed_hover
from sim_bridge.plant.vehicle import VehicleParams

VEHICLE = VehicleParams()
DT = 1.0 / 400.0
HOME = (2.0, -1.0, 3.0)


def fly(controller: FlatController, seconds: float, wind=(0.0, 0.0, 0.0), start=None):
    state = start or VehicleState.hover(HOME, 0.4)
    plant = CoaxialPlant(VEHICLE, state)
    ref = FlatReference.hold(HOME, 0.4)
    out: ControlOutput | None = None
    for k in range(round(seconds / DT)):
        out = controller.update(k * DT, state, ref, plant.accelerometer_frd_mps2())
        state = plant.step(
            mix(out.inputs, state.euler_rad, state.euler_rate_rad_s, VEHICLE).commands, wind, DT
        )
    return state, out, plant


@pytest.mark.parametrize("kind", ["feso", "ladrc"])
def test_hover_trim_gives_u1_equal_g_and_no_drift(kind: str) -> None:
    """Given hover at the reference in calm air, the first command is u1 = g_m exactly with
    zero angular accelerations, and after 10 s the vehicle has not moved (1e-9 m: only
    round-off may act)."""
    controller = FlatController(kind, VEHICLE, FlatGains(), DT)
    first = controller.update(0.0, VehicleState.hover(HOME, 0.4), FlatReference.hold(HOME, 0.4))
    assert first.inputs.u1_mps2 == VEHICLE.gravity_mps2
    assert (first.inputs.u2_rad_s2, first.inputs.u3_rad_s2, first.inputs.u4_rad_s2) == (0, 0, 0)
    state, _, _ = fly(FlatController(kind, VEHICLE, FlatGains(), DT), 10.0)
    drift = math.dist(state.pos_enu_m, HOME)
    assert drift < 1e-9, f"drifted {drift:.3g} m"


@pytest.mark.parametrize("kind", ["feso", "ladrc"])
def test_steady_wind_is_estimated_and_rejected(kind: str) -> None:
    """Given a steady 6 m/s wind from trimmed hover, the disturbance really arrives (0.9 m/s^2
    of drag), the estimate converges to it and the position holds within 1 mm."""
    wind = (6.0, -2.0, 0.0)
    start = trimmed_hover(VEHICLE, HOME, 0.4, wind)
    controller = FlatController(kind, VEHICLE, FlatGains(), DT)
    state, out, plant = fly(controller, 10.0, wind, start)
    truth = plant.translational_disturbance_mps2(wind)
    assert math.hypot(truth[0], truth[1]) > 0.9
    assert out is not None and out.disturbance_acc_enu_mps2 is not None
    # at 10 s the observer has had 300 time constants; 1e-4 m/s^2 is round-off level
    assert out.disturbance_acc_enu_mps2[:2] == pytest.approx(truth[:2], abs=1e-4)
    assert math.dist(state.pos_enu_m, HOME) < 1e-3


def test_saturation_is_flagged_and_the_observer_sees_the_applied_input() -> None:
    """Given a 3 m position step, the roll/pitch demand saturates, is flagged, and the flight
    still converges (anti-windup: the observer is driven by the saturated input). The flat
    law has no tilt limit: steps beyond about 4 m need a smooth reference instead."""
    controller = FlatController("feso", VEHICLE, FlatGains(), DT)
    start = VehicleState.hover((HOME[0] - 3.0, HOME[1], HOME[2]), 0.4)
    first = controller.update(0.0, start, FlatReference.hold(HOME, 0.4))
    assert first.saturated[1] or first.saturated[2]
    state, _, _ = fly(FlatController("feso", VEHICLE, FlatGains(), DT), 20.0, start=start)
    # poles at -2 rad/s: after 20 s the linear part has decayed by e^-30; 1 mm is generous
    assert math.dist(state.pos_enu_m, HOME) < 1e-3


def test_non_finite_navigation_holds_the_last_command() -> None:
    """Given a NaN in the navigation solution, the controller returns the previous command,
    counts the rejection and keeps its observers finite."""
    controller = FlatController("feso", VEHICLE, FlatGains(), DT)
    ref = FlatReference.hold(HOME, 0.0)
    good = controller.update(0.0, VehicleState.hover(HOME), ref)
    bad = VehicleState(DT, (math.nan, 0.0, 3.0), (0, 0, 0), (0, 0, 0), (0, 0, 0))
    assert controller.update(DT, bad, ref) is good
    assert controller.rejected_inputs == 1
    after = controller.update(2 * DT, VehicleState.hover(HOME), ref)
    assert all(map(math.isfinite, (after.inputs.u1_mps2, after.inputs.u2_rad_s2))), after


def test_unknown_controller_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown flat controller"):
        FlatController("lqr", VEHICLE, FlatGains(), DT)
