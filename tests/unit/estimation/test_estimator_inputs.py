"""The estimator's input checks: bad samples are counted, never raise."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.estimator import Estimator

G = 3.711
DT_USEC = 2500


@dataclass(frozen=True)
class Imu:
    time_usec: int
    accel_frd_mps2: tuple
    gyro_frd_rad_s: tuple


@dataclass(frozen=True)
class Rng:
    time_usec: int
    distance_m: float | None


@dataclass(frozen=True)
class Vis:
    time_usec: int
    pos_enu_m: tuple = (0.0, 0.0, 0.0)
    vel_enu_mps: tuple = (0.0, 0.0, 0.0)
    euler_rad: tuple = (0.0, 0.0, 0.0)
    pos_variance_m2: float = 1e-4
    vel_variance_m2ps2: float = 1e-4
    yaw_variance_rad2: float = 1e-4


def still(k):
    return Imu(k * DT_USEC, (0.0, 0.0, -G), (0.0, 0.0, 0.0))


def aligned_estimator():
    est = Estimator(
        EkfParams(), G, initial_pos_enu_m=(0.0, 0.0, 0.0), initial_yaw_rad=0.3, ground_alt_m=0.0
    )
    for k in range(600):  # 1.5 s > EKF2_ALIGN_T
        est.push_imu(still(k))
    assert est.aligned
    return est


def test_level_alignment_takes_the_given_heading():
    est = aligned_estimator()
    e = est.estimate()
    assert abs(e.state.euler_rad[2] - 0.3) < 1e-9
    assert max(abs(a) for a in e.state.euler_rad[:2]) < 1e-9


def test_motion_restarts_the_levelling_and_says_why():
    est = Estimator(
        EkfParams(), G, initial_pos_enu_m=(0.0, 0.0, 0.0), initial_yaw_rad=0.0, ground_alt_m=0.0
    )
    for k in range(600):
        accel = (0.0, 0.0, -G - (1.0 if k % 100 == 0 else 0.0))
        est.push_imu(Imu(k * DT_USEC, accel, (0.0, 0.0, 0.0)))
    assert not est.aligned
    assert "levelling" in est.reason or "still" in est.reason


def test_non_finite_samples_are_rejected_and_counted():
    est = aligned_estimator()
    nan = math.nan
    assert not est.push_imu(Imu(601 * DT_USEC, (nan, 0.0, -G), (0.0, 0.0, 0.0)))
    assert not est.push_imu(Imu(601 * DT_USEC, (0.0, 0.0, -G), (0.0, math.inf, 0.0)))
    assert not est.push_range(Rng(601 * DT_USEC, nan))
    assert not est.push_vision(Vis(601 * DT_USEC, pos_enu_m=(nan, 0.0, 0.0)))
    assert not est.push_vision(Vis(601 * DT_USEC, yaw_variance_rad2=math.inf))
    assert est.counts.imu.rejected_nonfinite == 2
    assert est.counts.range.rejected_nonfinite == 1
    assert est.counts.vision.rejected_nonfinite == 2
    for k in range(601, 800):  # the filter goes on as if nothing came
        assert est.push_imu(still(k))
    assert all(math.isfinite(v) for v in est.estimate().state.pos_enu_m)


def test_a_stamp_that_does_not_advance_and_a_late_fix_are_counted():
    est = aligned_estimator()
    assert not est.push_imu(still(10))
    assert est.counts.imu.rejected_invalid == 1
    # older than the 200 ms horizon when it arrives: cannot be fused any more
    assert not est.push_vision(Vis(599 * DT_USEC - 300_000))
    assert est.counts.vision.rejected_late == 1


def test_a_fix_is_fused_when_the_horizon_reaches_its_capture_time():
    est = aligned_estimator()
    t_capture = 600 * DT_USEC
    assert est.push_vision(Vis(t_capture))
    k = 600
    while est.counts.vision.fused == 0 and k < 800:  # bounded: 0.5 s of IMU
        est.push_imu(still(k))
        k += 1
    # fused at the first filter step (every EKF2_PREDICT_US = 10 ms) once the horizon
    # (EKF2_DELAY_MAX = 200 ms behind) has passed the capture time
    assert est.counts.vision.fused == 1
    assert (k - 1) * DT_USEC - 200_000 >= t_capture
    assert (k - 1) * DT_USEC - 200_000 - 10_000 < t_capture


@pytest.mark.filterwarnings(
    "ignore:overflow encountered:RuntimeWarning"
)  # the overflow is the case
def test_a_state_driven_to_overflow_restarts_the_filter_from_levelling():
    """Finite samples so large that the filter overflows (a wreck's tumble, a broken part):
    the estimator never raises, drops its state (no estimate to fly on), counts the reset,
    says why, and levels again from still samples, as at switch-on."""
    est = aligned_estimator()
    est.leave_pad()
    k = 600
    for _ in range(400):  # bounded: 1 s of samples
        k += 1
        est.push_imu(Imu(k * DT_USEC, (1e300, -1e300, -G), (0.0, 0.0, 0.0)))
        if est.resets:
            break
    assert est.resets == 1 and est.estimate() is None
    assert est.reason.startswith("reset after a numerical fault: "), est.reason
    for _ in range(600):  # 1.5 s > EKF2_ALIGN_T
        k += 1
        est.push_imu(still(k))
    assert est.aligned and est.reason == ""
    state = est.estimate().state
    assert all(math.isfinite(v) for v in (*state.pos_enu_m, *state.vel_enu_mps, *state.euler_rad))
