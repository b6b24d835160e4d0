"""The estimator on a synthetic flight of the project's plant and sensor models (seeded).

Given 2 s on the pad and a 30 s waypoint flight at up to 1.5 m/s and 4 m, with IMU white noise
(SIM_ACC_RND, SIM_GYR_RND defaults), IMU turn-on biases and walks, the rangefinder (5 ms) and
the visual odometry (30 Hz, 50 ms capture latency, position and heading drift), the estimator
is fed exactly what the FCU would receive, when it would receive it.

Measured on seed 7: position error rms 3.3 / 2.6 / 5.5 cm (E / N / U), max 5.5 / 4.7 / 8.4 cm;
100 % of the range and vision test ratios below 1; but only 56 / 80 / 22 % of the per-axis
errors within 2 sigma of the reported std: the error is mostly the odometry's drift, which
the filter takes for white noise (no drift state yet), so its std is too small. Not asserted
until the filter models the drift."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from synthetic_flight import PAD_S, RATE_HZ, record_flight

from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.estimator import Estimator
from sim_bridge.plant.vehicle import VehicleParams

GRAVITY = VehicleParams().gravity_mps2
# the VIO's drift, unobservable to the filter, bounds the error: SIM_VIO_PRW 0.01 m/sqrt(s)
# over 32 s is 0.057 m 1-sigma per axis, SIM_VIO_YRW 0.0011 rad/sqrt(s) turns 8 m from home
# by 0.05 m; 3 sigma of the first plus the second, plus 0.05 m of white noise and lag
POS_ERROR_BOUND_M = 3 * 0.01 * math.sqrt(32.0) + 0.0011 * math.sqrt(32.0) * 8.0 + 0.05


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


def test_flight_error_is_within_the_drift_bound_and_innovations_pass_their_gates():
    est, errors, _stds, _ = run(record_flight())
    assert np.all(np.abs(errors) < POS_ERROR_BOUND_M), np.abs(errors).max(axis=0)
    ratios = flight_ratios(est)
    # EKF2's spec guidance: ratios normally below 1; the issue asks 99 % of them
    assert (ratios < 1.0).mean() >= 0.99
    assert est.counts.vision.fused > 700 and est.counts.range.fused > 1000
    assert est.counts.vision.rejected_gate == 0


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
