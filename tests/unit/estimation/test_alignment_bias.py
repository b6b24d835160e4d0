"""Levelling with an accelerometer bias: stillness is the spread of the samples, not their
distance from gravity, which a BMI-160's turn-on bias (up to 40 mg, 0.39 m/s^2) shifts."""

from __future__ import annotations

import math

import pytest

from fcu.estimation.alignment import GROSS_ACCEL_ERROR_MPS2, Alignment
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.error_state import ATT, BG
from fcu.estimation.onboard import OnboardNavigation
from sim_bridge.sensors.imu import ImuSample

G = 3.7211
STEP_USEC = 2500


def level_on(bias_mps2: float, steps: int = 1400) -> OnboardNavigation:
    nav = OnboardNavigation(EkfParams(), G)
    for k in range(steps):  # bounded: 3.5 s at 400 Hz (ready after EKF2_ALIGN_T + SETTLE_S, 3 s)
        nav.imu(ImuSample(k * STEP_USEC, (0.0, 0.0, -(G + bias_mps2)), (0.001, 0.0, 0.0)))
    return nav


@pytest.mark.parametrize("bias_mps2", [0.0, 0.2, -0.39, 0.39])
def test_a_biased_accelerometer_still_levels_and_becomes_ready(bias_mps2):
    nav = level_on(bias_mps2)
    assert nav.ready, nav.reason
    assert nav.state is not None
    # the pad is level: the 1 mrad/s the gyro reads is taken as its bias at levelling, so the
    # tilt stays far under 0.1 mrad (that bias left in for a tenth of a second)
    assert max(map(abs, nav.state.euler_rad[:2])) < 1e-4


def test_a_reading_far_off_gravity_is_a_broken_sensor():
    nav = level_on(GROSS_ACCEL_ERROR_MPS2 + 0.5)
    assert not nav.ready and "implausible" in nav.reason


def test_a_moving_vehicle_restarts_the_window():
    align = Alignment(G, window_s=1.0, accel_tol_mps2=0.2)
    for k in range(300):
        align.add(k * STEP_USEC, (0.0, 0.0, G), (0.0, 0.0, 0.0))
    assert align.add(300 * STEP_USEC, (0.0, 0.0, G + 0.5), (0.0, 0.0, 0.0)) is None
    assert align.restarts == 1 and "not still" in align.reason


def test_with_a_biased_accelerometer_the_vehicle_on_the_ground_still_counts_as_at_rest():
    """After the lift-off command the rest detector (zero-velocity fusion on the ground)
    compares |f| with its value on the pad, not with nominal gravity: a 0.39 m/s^2 bias,
    larger than REST_ACCEL_MPS2, must not hide the rest."""
    nav = level_on(0.39)
    assert nav.ready, nav.reason
    nav.lift_off()
    for k in range(1200, 1400):  # 0.5 s still on the pad, twice REST_WINDOW_S
        nav.imu(ImuSample(k * STEP_USEC, (0.0, 0.0, -(G + 0.39)), (0.001, 0.0, 0.0)))
    assert nav.at_rest


def test_at_rest_the_heading_is_held_and_the_yaw_gyro_bias_settles():
    """Without a heading source on the pad, the heading at rest is fused (EKF2's
    zero-innovation heading update), so the yaw gyro bias's uncertainty falls while the
    vehicle waits: the climb to the odometry's floor starts with a heading that the
    rangefinder's noise in a tilted climb cannot pull by degrees through the covariance."""
    nav = level_on(0.0)
    ekf = nav.estimator.ekf
    assert nav.ready and ekf is not None
    bias_sd = ekf.std(BG)[2]
    yaw_sd = math.degrees(ekf.std(ATT)[2])
    # EKF2_GBIAS_INIT is 0.1 rad/s: with nothing to observe it, the uncertainty stays there
    # and the heading's grows with it (12 deg at the end of settling); held, 0.04 rad/s and
    # 3.4 deg
    assert bias_sd < 0.05, bias_sd
    assert yaw_sd < 5.0, yaw_sd
    assert abs(nav.state.euler_rad[2]) < 1e-6  # and the heading itself does not move
