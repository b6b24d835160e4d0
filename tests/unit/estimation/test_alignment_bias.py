"""Levelling with an accelerometer bias: stillness is the spread of the samples, not their
distance from gravity, which a BMI-160's turn-on bias (up to 40 mg, 0.39 m/s^2) shifts."""

from __future__ import annotations

import pytest

from fcu.estimation.alignment import GROSS_ACCEL_ERROR_MPS2, Alignment
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.onboard import OnboardNavigation
from sim_bridge.sensors.imu import ImuSample

G = 3.7211
STEP_USEC = 2500


def level_on(bias_mps2: float, steps: int = 1200) -> OnboardNavigation:
    nav = OnboardNavigation(EkfParams(), G)
    for k in range(steps):  # bounded: 3 s at 400 Hz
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
