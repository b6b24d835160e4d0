"""Measurement models of a moment inside the last prediction step (aiding's ``lag_s``).

A fix is fused at the first filter step at or past its capture time, up to one
EKF2_PREDICT_US (10 ms) late. Accelerating at 1 m/s^2 (a 15 degree bank on Mars, the
figure eight's), the velocity changes by 1 cm/s in those 10 ms: a third of the odometry's
3 cm/s noise, and not white but along the acceleration, which the filter would read as tilt.
The models move the prediction back to the capture time, so a fix of the truth at that
moment has no innovation.
"""

from __future__ import annotations

import pytest

from fcu.estimation.aiding import vision_pos_model, vision_vel_model
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.error_state import ErrorStateFilter

GRAVITY = 3.711
DT_S = 0.01
ACC_ENU = (1.0, -0.5, 0.2)  # m/s^2


def accelerating_filter() -> ErrorStateFilter:
    """Level, at rest, then one 10 ms step at ACC_ENU (the accelerometer's delta velocity
    of that acceleration plus the ground's reaction to gravity, body FLU = ENU)."""
    ekf = ErrorStateFilter(
        EkfParams(), GRAVITY, time_usec=0, q_enu_flu=(1.0, 0.0, 0.0, 0.0), pos_enu_m=(0, 0, 4)
    )
    dv = (ACC_ENU[0] * DT_S, ACC_ENU[1] * DT_S, (ACC_ENU[2] + GRAVITY) * DT_S)
    ekf.predict((0.0, 0.0, 0.0), dv, DT_S, round(DT_S * 1e6))
    return ekf


def test_the_filter_keeps_the_world_acceleration_of_its_last_step():
    ekf = accelerating_filter()
    assert ekf.acc_enu_mps2 == pytest.approx(ACC_ENU, abs=1e-12)


@pytest.mark.parametrize("lag_s", [0.0, 0.004, 0.0099])
def test_a_velocity_fix_of_the_capture_moment_has_no_innovation(lag_s):
    ekf = accelerating_filter()
    t_fix = DT_S - lag_s
    truth = tuple(a * t_fix for a in ACC_ENU)  # from rest
    _, innovations, _ = vision_vel_model(ekf, truth, 0.03**2, lag_s)
    assert innovations == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_without_the_lag_the_innovation_is_the_velocity_change_since_the_capture():
    ekf = accelerating_filter()
    lag_s = 0.008
    truth = tuple(a * (DT_S - lag_s) for a in ACC_ENU)
    _, innovations, _ = vision_vel_model(ekf, truth, 0.03**2)
    assert innovations == pytest.approx([-a * lag_s for a in ACC_ENU], abs=1e-12)


def test_the_position_model_moves_back_along_the_velocity():
    ekf = accelerating_filter()
    lag_s = 0.005
    # second order: the position model moves back along the velocity only, so a fix of
    # the truth leaves a * lag^2 / 2 (1e-5 m here, far below the 2 cm noise)
    p_then = tuple(p0 + 0.5 * a * (DT_S - lag_s) ** 2 for p0, a in zip((0.0, 0.0, 4.0), ACC_ENU))
    _, innovations, _ = vision_pos_model(ekf, p_then, 0.02**2, (0, 1, 2), lag_s)
    assert max(abs(y) for y in innovations) < 0.5 * max(abs(a) for a in ACC_ENU) * lag_s**2 * 1.01
