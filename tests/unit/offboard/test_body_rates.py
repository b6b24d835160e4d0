"""Body-rate setpoints integrated into the attitude they turn to (fcu.offboard.body_rates)."""

from __future__ import annotations

import math

from fcu.guidance.reference import FlatReference
from fcu.offboard.body_rates import (
    RESTART_S,
    RateIntegrator,
    rates_as_attitude,
    reference_attitude,
    start_attitude,
)
from fcu.offboard.setpoints import IGNORE_ATTITUDE, AttitudeSetpoint, Refusal, decode_attitude
from sim_bridge.common.frames import euler_zyx_from_quat, quat_from_euler_zyx
from sim_bridge.common.state import VehicleState

LEVEL_NORTH = (1.0, 0.0, 0.0, 0.0)
TILT_MAX = math.atan(1.0 / 3.711)  # NAV_ACCEL 1 m/s^2 on Mars: 15.1 deg
DT = 0.02  # a 50 Hz stream


def fly(integrator, rates, seconds, start=LEVEL_NORTH, t0=0.0):
    q = None
    for k in range(round(seconds / DT) + 1):
        q = integrator.attitude(t0 + k * DT, rates, start, TILT_MAX)
    return q


def test_a_held_roll_rate_rolls_the_target_by_rate_times_time():
    roll, pitch, yaw = euler_zyx_from_quat(fly(RateIntegrator(), (0.1, 0.0, 0.0), 1.0))
    assert math.isclose(roll, 0.1, abs_tol=1e-9) and abs(pitch) < 1e-9 and abs(yaw) < 1e-9


def test_a_yaw_rate_turns_the_heading_clockwise_in_frd():
    _, _, yaw = euler_zyx_from_quat(fly(RateIntegrator(), (0.0, 0.0, 0.5), 2.0))
    assert math.isclose(yaw, 1.0, abs_tol=1e-9)  # NED yaw grows clockwise from above


def test_the_tilt_is_held_within_the_limit_and_a_reversal_answers_at_once():
    integrator = RateIntegrator()
    q = fly(integrator, (0.0, 0.5, 0.0), 2.0)  # 1 rad asked, 15 deg allowed
    assert math.isclose(euler_zyx_from_quat(q)[1], TILT_MAX, abs_tol=1e-9)
    q = fly(integrator, (0.0, -0.5, 0.0), 0.2, t0=2.0 + DT)
    # 0.2 s of setpoints and the 20 ms since the last one: 0.11 rad back from the limit
    assert math.isclose(euler_zyx_from_quat(q)[1], TILT_MAX - 0.5 * (0.2 + DT), abs_tol=1e-9)


def test_a_stream_that_resumes_after_a_pause_starts_from_the_vehicle():
    integrator = RateIntegrator()
    fly(integrator, (0.1, 0.0, 0.0), 1.0)
    vehicle = quat_from_euler_zyx(0.0, 0.05, 0.3)
    q = integrator.attitude(1.0 + RESTART_S + 0.1, (0.1, 0.0, 0.0), vehicle, TILT_MAX)
    assert all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(q, vehicle))


def test_the_setpoint_keeps_its_thrust_and_a_non_finite_rate_is_refused():
    msg = AttitudeSetpoint(IGNORE_ATTITUDE, (0.0, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.55)
    out = rates_as_attitude(msg, RateIntegrator(), 0.0, LEVEL_NORTH, TILT_MAX)
    assert isinstance(out, AttitudeSetpoint)
    assert not out.type_mask & IGNORE_ATTITUDE and out.thrust == 0.55
    bad = AttitudeSetpoint(IGNORE_ATTITUDE, (1.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0), 0.5)
    refused = rates_as_attitude(bad, RateIntegrator(), 0.0, LEVEL_NORTH, TILT_MAX)
    assert isinstance(refused, Refusal) and "not a number" in refused.text
    none = rates_as_attitude(msg, RateIntegrator(), 0.0, None, TILT_MAX)
    assert isinstance(none, Refusal) and "no attitude" in none.text


def test_the_attitude_of_a_hover_is_level_and_of_an_acceleration_its_tilt():
    g = 3.711
    roll, pitch, yaw = euler_zyx_from_quat(reference_attitude((0.0, 0.0, 0.0), 0.0, g))
    assert abs(roll) < 1e-12 and abs(pitch) < 1e-12
    assert math.isclose(yaw, math.pi / 2)  # ENU east is NED yaw 90 deg
    # facing north (ENU yaw pi/2), 1 m/s^2 east: a roll to the right of atan(1 / g)
    q = reference_attitude((1.0, 0.0, 0.0), math.pi / 2, g)
    roll, pitch, yaw = euler_zyx_from_quat(q)
    assert math.isclose(roll, math.atan(1.0 / g), abs_tol=1e-12) and abs(pitch) < 1e-12
    assert abs(yaw) < 1e-12
    # and decode_attitude flies it back as that acceleration, at hover thrust
    out = decode_attitude(AttitudeSetpoint(7, q, (0.0, 0.0, 0.0), 0.5), g, 0.5)
    east, north, up = out.acc_enu_mps2
    assert math.isclose(east / (up + g), 1.0 / g, rel_tol=1e-9) and abs(north) < 1e-12


def test_a_stream_starts_from_the_acceleration_flown_not_the_lean_into_the_wind():
    """In the air the start is the attitude of the reference's acceleration (a hover: level,
    whatever the vehicle leans into a gust); on the ground the vehicle's; else none."""
    g = 3.711
    leaning = VehicleState(0.0, (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.4, 0.0, 0.0), (0.0, 0.0, 0.0))
    hover = FlatReference.hold((0.0, 0.0, 3.0), 0.0)
    roll, pitch, _ = euler_zyx_from_quat(start_attitude(hover, leaning, g))
    assert abs(roll) < 1e-12 and abs(pitch) < 1e-12
    roll, _, _ = euler_zyx_from_quat(start_attitude(None, leaning, g))
    assert math.isclose(roll, 0.4, abs_tol=1e-12)
    assert start_attitude(None, None, g) is None
