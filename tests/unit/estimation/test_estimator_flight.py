"""The estimator on a synthetic flight of the project's plant and sensor models (seeded).

Given 2 s on the pad and a 30 s waypoint flight at up to 1.5 m/s and 4 m, with IMU white noise
(SIM_ACC_RND, SIM_GYR_RND defaults), IMU turn-on biases and walks (or the simulator's own
IMU defaults, no bias), the rangefinder (5 ms) and the visual odometry (30 Hz, 50 ms capture
latency, position and heading drift), the estimator is fed exactly what the FCU would
receive, when it would receive it.

The filter carries the odometry's drift as states (frame position and heading offset, random
walks EKF2_EV_PRW / EKF2_EV_YRW equal to SIM_VIO_PRW / SIM_VIO_YRW), so the reported accuracy
grows as the drift does. Measured on seeds 7, 11 (IMU biases) and 7 (no bias), with
PX4's noise defaults: 100 % of the range and vision test ratios below 1 (with the sensors' own
figures a few fixes in a thousand fall beyond the 3-SD velocity gate, as a Gaussian's do);
100 % of the per-axis errors within 1.96 sigma
(87-100 % within 1 sigma horizontally, the drift's one realisation; 83-100 % vertically,
EKF2_RNG_NOISE being the simulated LIDAR's 2.5 cm);
position error at most 5.5 / 7.5 / 2.9 cm (E / N / U).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from synthetic_flight import PAD_S, RATE_HZ, record_flight

from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.estimator import Estimator
from sim_bridge.plant.vehicle import VehicleParams

GRAVITY = VehicleParams().gravity_mps2
FLIGHT_SEEDS = ((7, True), (11, True), (7, False))  # (seed, IMU bias model on)
COVERAGE_MIN = 0.95  # per axis, |error| <= 1.96 sigma: a Gaussian's 95 %
# What the odometry's drift model lets the error be. Horizontally the filter cannot tell the
# vehicle's position from the odometry frame's offset (no absolute position): its error is
# the drift itself, the position walk b (SIM_VIO_PRW 0.01 m/sqrt(s), 1-sigma 0.01 sqrt(T) per
# axis after T = 32 s) plus the heading walk (SIM_VIO_YRW 0.0011 rad/sqrt(s)) turning the
# frame about home, r |dpsi| at r = 7.8 m from home (waypoint (6, 5)): 1-sigma
# sqrt(PRW^2 T + YRW^2 T r^2) = 0.075 m per axis. Three of those, plus 0.05 m for the white
# noise and the output predictor's lag. Vertically the rangefinder observes the height, so
# the same bound is loose there.
DRIFT_T_S, DRIFT_R_M = 32.0, 7.8
POS_ERROR_BOUND_M = (
    3.0 * math.sqrt(0.01**2 * DRIFT_T_S + 0.0011**2 * DRIFT_T_S * DRIFT_R_M**2) + 0.05
)


def run(flight, params=None, *, capture_stamped=True, corrupt=None):
    est = Estimator(
        params or EkfParams(),
        GRAVITY,
        initial_pos_enu_m=flight.observations[0].truth.pos_enu_m,
        initial_yaw_rad=0.0,
        ground_alt_m=0.0,
    )
    errors, stds, estimates = [], [], []
    for obs in flight.observations:  # bounded: one pass over the recording
        est.push_imu(obs.imu)
        if obs.range is not None:
            est.push_range(obs.range)
        if obs.vio is not None:
            vio = obs.vio
            if not capture_stamped:  # stamped on arrival, as PX4 SITL does
                vio = dataclasses.replace(vio, time_usec=obs.time_usec)
            if corrupt is not None:
                vio = corrupt(obs.step, vio)
            est.push_vision(vio, capture_stamped=True)
        e = est.estimate()
        if e is not None:
            estimates.append((e.state.pos_enu_m, e.state.vel_enu_mps, e.state.euler_rad))
            if obs.step > PAD_S * RATE_HZ:
                errors.append(np.subtract(e.state.pos_enu_m, obs.truth.pos_enu_m))
                stds.append(e.pos_std_enu_m)
    return est, np.array(errors), np.array(stds), estimates


def flight_ratios(est):
    return np.array(
        [i.test_ratio for i in est.innovations if i.sensor.startswith(("range", "vision"))]
    )


def test_aligns_on_the_pad_and_levels_to_the_truth():
    flight = record_flight()
    est = Estimator(
        EkfParams(),
        GRAVITY,
        initial_pos_enu_m=(0.0, 0.0, 0.0),
        initial_yaw_rad=0.0,
        ground_alt_m=0.0,
    )
    assert not est.aligned and est.reason
    pad = flight.observations[: round(PAD_S * RATE_HZ)]
    for obs in pad:
        est.push_imu(obs.imu)
    assert est.aligned and est.reason == ""
    e = est.estimate()
    truth = pad[-1].truth
    # on the pad the accelerometer bias (SIM_ACC_BIAS 0.05 m/s^2) tilts the levelled gravity:
    # 0.05 / 3.711 = 13 mrad at most per axis, 3 sigma of the offset's draw being 40 mrad
    for i in (0, 1):
        assert abs(e.state.euler_rad[i] - truth.euler_rad[i]) < 0.04
    assert abs(e.state.euler_rad[2]) < 1e-6


@pytest.mark.parametrize(("seed", "imu_bias"), FLIGHT_SEEDS)
def test_flight_error_is_within_the_drift_bound_and_innovations_pass_their_gates(seed, imu_bias):
    est, errors, _stds, _ = run(record_flight(seed, imu_bias=imu_bias))
    worst = np.abs(errors).max(axis=0)
    assert np.all(worst < POS_ERROR_BOUND_M), (
        f"max |error| E/N/U {worst.round(3)} m, drift bound {POS_ERROR_BOUND_M:.3f} m"
    )
    ratios = flight_ratios(est)
    # EKF2's spec guidance: ratios normally below 1; the issue asks 99 % of them
    share = float((ratios < 1.0).mean())
    assert share >= 0.99, f"{share:.2%} of {ratios.size} test ratios below 1, want 99 %"
    assert est.counts.vision.fused > 700 and est.counts.range.fused > 1000
    # EKF2_EVV_NOISE is the odometry's true 3 cm/s, so its 3-SD gate (EKF2_EVV_GATE) turns away
    # a good fix whenever one of its three Gaussian axes falls beyond 3 sigma: 3 x 0.27 % =
    # 0.8 % of the fixes; 2 % is that with room for one seed's spread (7 of 829 expected, up
    # to 17 allowed), and far below what a wrong model would reject
    rejected = est.counts.vision.rejected_gate / est.counts.vision.received
    assert rejected <= 0.02, f"{rejected:.2%} of the fixes gated out, want <= 2 %"


@pytest.mark.parametrize(("seed", "imu_bias"), FLIGHT_SEEDS)
def test_the_reported_accuracy_covers_the_true_error_95_percent_of_the_time(seed, imu_bias):
    # given the flight, when the estimate is compared with the truth at every step in the
    # air, then per axis |error| <= 1.96 x the reported 1-sigma in at least 95 % of the steps
    _, errors, stds, _ = run(record_flight(seed, imu_bias=imu_bias))
    covered = (np.abs(errors) <= 1.96 * stds).mean(axis=0)
    within_1sd = (np.abs(errors) <= stds).mean(axis=0)
    assert np.all(covered >= COVERAGE_MIN), (
        f"E/N/U within 1.96 sigma {covered.round(3)}, want >= {COVERAGE_MIN};"
        f" within 1 sigma {within_1sd.round(3)}"
    )
    # and the accuracy is useful: the reported sigma stays within the drift model's own
    horizontal_sd_end = stds[-1][:2]
    assert np.all(horizontal_sd_end < POS_ERROR_BOUND_M / 3.0), horizontal_sd_end


def test_the_latency_aware_filter_beats_the_one_that_stamps_on_arrival():
    flight = record_flight()
    _, aware, _, _ = run(flight)
    _, naive, _, _ = run(flight, capture_stamped=False)
    rms_aware = float(np.sqrt((aware[:, :2] ** 2).mean()))
    rms_naive = float(np.sqrt((naive[:, :2] ** 2).mean()))
    # 50 ms at up to 1.5 m/s is 7.5 cm of lag in the naive one's horizontal fixes
    assert rms_aware < 0.8 * rms_naive, (rms_aware, rms_naive)


def test_a_gross_vision_outlier_is_rejected_and_counted():
    flight = record_flight()
    outlier_steps = {o.step for o in flight.observations if o.vio is not None}
    target = sorted(outlier_steps)[400]

    def corrupt(step, vio):
        if step != target:
            return vio
        x, y, z = vio.pos_enu_m
        return dataclasses.replace(vio, pos_enu_m=(x + 5.0, y, z))

    est, errors, _, _ = run(flight, corrupt=corrupt)
    clean, clean_errors, _, _ = run(flight)
    assert est.counts.vision.rejected_gate == clean.counts.vision.rejected_gate + 1
    assert np.abs(errors - clean_errors).max() < 0.05  # the 5 m jump does not reach the estimate


def test_same_seed_same_estimates_bit_for_bit():
    flight = record_flight()
    _, _, _, first = run(flight)
    _, _, _, second = run(flight)
    assert first == second
