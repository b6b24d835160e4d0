"""No exception leaves a control law, whatever finite (or non-finite) navigation it is given.

The flat controllers once raised ``math domain error`` from inside the law when noisy
navigation made a flight diverge: the estimates ran to infinity and a trigonometric call met
them. Here every registered controller, in every observer configuration, is fed sequences of
extreme and noisy navigation states, references and accelerometer samples (hypothesis draws
them; the profile in tests/conftest.py is derandomized, so a run is reproducible), and also a
closed loop driven to divergence by absurd navigation noise. Every step must return rotor
inputs that are finite numbers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fcu.control.control_types import ControlOutput
from fcu.control.controllers import CONTROLLERS, make_controller
from fcu.control.flat_gains import FlatGains
from fcu.control.mixer import mix
from fcu.guidance.reference import FlatReference
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.dynamics import CoaxialPlant
from sim_bridge.plant.vehicle import VehicleParams

VEHICLE = VehicleParams()
DT_S = 1.0 / 400.0
HOME = (0.0, 0.0, 3.0)
# every controller, and the flat ones with both observer sources (FLT_OBS_SRC 0 and 1)
VARIANTS = [(name, 1.0) for name in CONTROLLERS] + [("feso", 0.0), ("ladrc", 0.0)]

# finite floats up to 1e300 in size (sums of a few of them stay finite), and plain ones
huge = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False, allow_infinity=False)
plain = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False, allow_infinity=False)
anything = st.one_of(huge, plain, st.just(math.nan), st.just(math.inf), st.just(-math.inf))
vec3 = st.tuples(anything, anything, anything)


def _finite(out: ControlOutput) -> bool:
    u = out.inputs
    return all(map(math.isfinite, (u.u1_mps2, u.u2_rad_s2, u.u3_rad_s2, u.u4_rad_s2)))


def _controller(name: str, source: float):
    gains = dataclasses.replace(FlatGains(), observer_source=source)
    return make_controller(name, VEHICLE, DT_S, gains)


@settings(max_examples=60, deadline=None)
@given(
    variant=st.sampled_from(VARIANTS),
    steps=st.lists(
        st.tuples(vec3, vec3, vec3, vec3, st.one_of(st.none(), vec3), vec3),
        min_size=1,
        max_size=12,
    ),
)
def test_extreme_inputs_never_raise_and_give_finite_inputs(variant, steps) -> None:
    """Given a good first step and then any sequence of navigation states (position, velocity,
    attitude, rates), accelerometer samples and reference positions, each made of numbers up
    to 1e300, NaN or inf, every step returns finite model inputs and raises nothing."""
    controller = _controller(*variant)
    ref0 = FlatReference.hold(HOME, 0.0)
    assert _finite(controller.update(0.0, VehicleState.hover(HOME), ref0))
    for k, (pos, vel, euler, rates, accel, ref_pos) in enumerate(steps, start=1):
        nav = VehicleState(k * DT_S, pos, vel, euler, rates)
        ref = FlatReference.hold(ref_pos, 0.0)
        out = controller.update(k * DT_S, nav, ref, accel)
        assert _finite(out), (variant, k, out)


@settings(max_examples=25, deadline=None)
@given(variant=st.sampled_from(VARIANTS), sigma_m=st.sampled_from([0.05, 1.0, 100.0]))
def test_a_flight_diverging_on_absurd_noise_never_raises(variant, sigma_m) -> None:
    """Given a closed-loop hover whose measured position carries white noise of 5 cm to 100 m
    (the flight diverges: the vehicle tumbles), for 2 s, the control law raises nothing and
    every command it returns is finite. The plant is stopped once its own state is no longer a
    number (that is the simulator's business, not the law's)."""
    controller = _controller(*variant)
    plant = CoaxialPlant(VEHICLE, VehicleState.hover(HOME))
    rng = np.random.default_rng(7)
    ref = FlatReference.hold(HOME, 0.0)
    for k in range(800):
        truth = plant.state
        if not all(map(math.isfinite, truth.to_vector())):
            break
        noise = rng.standard_normal(3) * sigma_m
        nav = VehicleState(
            truth.time_s,
            tuple(p + float(n) for p, n in zip(truth.pos_enu_m, noise)),
            truth.vel_enu_mps,
            truth.euler_rad,
            truth.euler_rate_rad_s,
        )
        out = controller.update(k * DT_S, nav, ref, plant.accelerometer_frd_mps2())
        assert _finite(out), (variant, k, out)
        commands = mix(out.inputs, truth.euler_rad, truth.euler_rate_rad_s, VEHICLE).commands
        try:
            plant.step(commands, (0.0, 0.0, 0.0), DT_S)
        except (ValueError, OverflowError):
            break  # the plant's own trigonometry met a tumbling state: the flight is over


def test_a_runaway_estimate_is_counted_held_and_restarted() -> None:
    """Given an aided FESO whose disturbance estimate has run away to infinity (as in a
    flight diverging on noise), the step counts a numeric fault and returns the last good
    output instead of a non-number; the next step starts the estimators again from the fix
    and gives finite inputs."""
    controller = _controller("feso", 1.0)
    ref = FlatReference.hold(HOME, 0.0)
    good = controller.update(0.0, VehicleState.hover(HOME), ref)
    controller.estimator.dist_x.predicted = [math.inf, 0.0, 0.0]
    accel = (0.0, 0.0, -VEHICLE.gravity_mps2)  # level and unaccelerated, FRD
    held = controller.update(DT_S, VehicleState.hover(HOME), ref, accel)
    assert held is good
    assert controller.numeric_faults == 1
    after = controller.update(2 * DT_S, VehicleState.hover(HOME), ref, accel)
    assert _finite(after), after
    assert controller.numeric_faults == 1
