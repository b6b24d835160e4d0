"""Estimator.status: ESTIMATOR_STATUS's flags, ratios and accuracies, and the failsafe's
booleans, on the synthetic flight with faults injected into what the estimator receives."""

from __future__ import annotations

import dataclasses
import math

import pytest
from pymavlink import mavutil
from synthetic_flight import PAD_S, RATE_HZ, record_flight

from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.error_state import POS
from fcu.estimation.estimator import Estimator
from fcu.estimation.health import EstimatorFlags, EstimatorStatus
from sim_bridge.plant.vehicle import VehicleParams

GRAVITY = VehicleParams().gravity_mps2
PARAMS = EkfParams()
FAULT_STEP = round((PAD_S + 10.0) * RATE_HZ)  # 10 s into the flight: cruising, vision fused
FRAME_USEC = round(1e6 / 30.0)  # SIM_VIO_RATE 30 Hz
F = EstimatorFlags
AIDED = (
    F.ATTITUDE
    | F.VELOCITY_HORIZ
    | F.VELOCITY_VERT
    | F.POS_HORIZ_REL
    | F.POS_VERT_AGL
    | F.PRED_POS_HORIZ_REL
)


def fly(*, vision=None, imu=None, stop_step=None):
    """Feed the flight (``vision(step, fix)`` / ``imu(step, sample)`` may change or drop
    a sample: None drops it); the estimator and its status at every step by step."""
    flight = record_flight()
    est = Estimator(
        PARAMS, GRAVITY, initial_pos_enu_m=(0.0, 0.0, 0.0), initial_yaw_rad=0.0, ground_alt_m=0.0
    )
    statuses: dict[int, EstimatorStatus] = {}
    for obs in flight.observations:  # bounded: one pass over the recording
        if stop_step is not None and obs.step >= stop_step:
            break
        sample = obs.imu if imu is None else imu(obs.step, obs.imu)
        if sample is not None:
            est.push_imu(sample)
        if obs.range is not None:
            est.push_range(obs.range)
        fix = obs.vio
        if fix is not None and vision is not None:
            fix = vision(obs.step, fix)
        if fix is not None:
            est.push_vision(fix)
        statuses[obs.step] = est.status(obs.time_usec)
    return est, statuses, flight


def first_step(statuses, predicate, after=0):
    return next((k for k, s in sorted(statuses.items()) if k >= after and predicate(s)), None)


def test_the_flags_are_mavlinks_estimator_status_flags():
    for flag in EstimatorFlags:
        assert getattr(mavutil.mavlink, f"ESTIMATOR_{flag.name}") == flag.value, flag


def test_on_the_pad_constant_position_mode_and_nothing_lost():
    _, statuses, _ = fly(stop_step=round(PAD_S * RATE_HZ))
    s = statuses[round(PAD_S * RATE_HZ) - 1]
    assert s.flags == F.ATTITUDE | F.CONST_POS_MODE | F.PRED_POS_HORIZ_REL, repr(s.flags)
    assert not (s.vision_lost or s.vision_rejected or s.imu_lost or s.dead_reckoning), s
    before_alignment = statuses[10]
    assert before_alignment.flags == F(0)


def test_in_the_air_with_vision_every_aid_is_flagged_and_the_ratios_are_the_latest():
    est, statuses, _ = fly(stop_step=FAULT_STEP)
    s = statuses[FAULT_STEP - 1]
    assert s.flags == AIDED, repr(s.flags)
    assert not (s.vision_lost or s.vision_rejected or s.imu_lost or s.dead_reckoning), s
    latest = {}
    for inn in est.innovations:  # the newest of each sensor and axis wins
        latest[(inn.sensor, inn.axis)] = inn.test_ratio
    assert s.hagl_ratio == latest[("range", 0)]
    assert s.mag_ratio == latest[("vision_yaw", 0)]
    assert s.pos_horiz_ratio == max(latest[("vision_pos", 0)], latest[("vision_pos", 1)])
    # height from the rangefinder (EKF2_EV_CTRL without the vision height bit)
    assert s.pos_vert_ratio == latest.get(("vision_pos", 2), latest[("range", 0)])
    assert s.vel_ratio == max(latest[("vision_vel", i)] for i in range(3))
    assert s.tas_ratio == 0.0
    for r in (s.vel_ratio, s.pos_horiz_ratio, s.pos_vert_ratio, s.hagl_ratio, s.mag_ratio):
        assert 0.0 <= r < 1.0
    var = est.ekf.P.diagonal()
    assert s.pos_horiz_accuracy == pytest.approx(math.sqrt(var[POS] + var[POS + 1]))
    assert s.pos_vert_accuracy == pytest.approx(math.sqrt(var[POS + 2]))
    assert 0.0 < s.pos_vert_accuracy < s.pos_horiz_accuracy < 0.2


def test_vision_dropped_is_lost_within_the_timeout_and_the_vehicle_dead_reckons():
    # given the odometry stops at FAULT_STEP
    _, statuses, flight = fly(vision=lambda k, fix: None if k >= FAULT_STEP else fix)
    t_fault = flight.observations[FAULT_STEP].time_usec
    lost = first_step(statuses, lambda s: s.vision_lost)
    assert lost is not None and lost >= FAULT_STEP
    late_s = (flight.observations[lost].time_usec - t_fault) * 1e-6
    # the newest fix was captured at most one latency and one frame before the fault
    assert late_s <= PARAMS.vision_timeout_s + 1e-3, f"vision lost {late_s:.3f} s after the drop"
    assert late_s >= PARAMS.vision_timeout_s - flight.vio_latency_s - FRAME_USEC * 1e-6 - 1e-3
    assert all(not s.vision_lost for k, s in statuses.items() if k < FAULT_STEP)
    s = statuses[lost]
    assert s.dead_reckoning and not s.vision_rejected and not s.imu_lost
    # the aiding flags go once the horizon has passed the last fix by the timeout
    end = statuses[max(statuses)]
    assert not end.flags & (F.POS_HORIZ_REL | F.VELOCITY_HORIZ), repr(end.flags)
    assert end.flags & F.POS_VERT_AGL  # the rangefinder still holds the height
    assert end.pos_horiz_accuracy > statuses[FAULT_STEP].pos_horiz_accuracy


def test_vision_stamps_200_ms_early_are_rejected_as_out_of_sync():
    # given from FAULT_STEP the fixes stamped 200 ms before their capture (camera and IMU
    # clocks apart): every one is older than the fusion horizon when it arrives
    def shift(k, fix):
        if k < FAULT_STEP:
            return fix
        return dataclasses.replace(fix, time_usec=fix.time_usec - 200_000)

    est, statuses, flight = fly(vision=shift)
    t_fault = flight.observations[FAULT_STEP].time_usec
    rejected = first_step(statuses, lambda s: s.vision_rejected)
    assert rejected is not None and rejected >= FAULT_STEP
    late_s = (flight.observations[rejected].time_usec - t_fault) * 1e-6
    # the first shifted fix arrives within a frame of the fault, and the run of rejected
    # arrivals spans EKF2_EV_REJ_T at the latest one frame (on the 400 Hz grid) after that
    limit_s = PARAMS.vision_reject_s + 2 * FRAME_USEC * 1e-6 + 2.0 / RATE_HZ
    assert late_s <= limit_s, f"vision rejected {late_s:.3f} s after the shift, limit {limit_s}"
    assert all(not s.vision_rejected for k, s in statuses.items() if k < FAULT_STEP)
    assert est.counts.vision.rejected_late > 500
    assert statuses[max(statuses)].vision_lost  # and nothing fused: lost too


def test_a_vision_jump_rejected_by_the_gate_is_flagged_and_clears_when_it_ends():
    # given the fixes 2 m off for 1 s from FAULT_STEP (a base-image reset gone wrong)
    end_step = FAULT_STEP + round(RATE_HZ)

    def jump(k, fix):
        if not FAULT_STEP <= k < end_step:
            return fix
        x, y, z = fix.pos_enu_m
        return dataclasses.replace(fix, pos_enu_m=(x + 2.0, y, z))

    est, statuses, _ = fly(vision=jump, stop_step=end_step + round(RATE_HZ))
    assert first_step(statuses, lambda s: s.vision_rejected, after=FAULT_STEP) is not None
    assert statuses[end_step - 1].vision_rejected and statuses[end_step - 1].pos_horiz_ratio > 1
    assert est.counts.vision.rejected_gate >= 25
    assert not statuses[max(statuses)].vision_rejected  # fused again after the jump


def test_an_imu_that_stops_is_lost_after_its_timeout():
    est, _, flight = fly(stop_step=FAULT_STEP)
    t_last = flight.observations[FAULT_STEP - 1].time_usec
    timeout_usec = round(PARAMS.imu_timeout_s * 1e6)
    assert not est.status(t_last + timeout_usec).imu_lost
    s = est.status(t_last + timeout_usec + 2500)
    assert s.imu_lost and s.flags & F.ACCEL_ERROR and not s.flags & F.ATTITUDE, repr(s.flags)


@pytest.mark.parametrize("fault", ["stuck", "nan"])
def test_a_stuck_or_non_finite_imu_in_the_air_is_lost(fault):
    frozen = {}

    def broken(k, sample):
        if k < FAULT_STEP:
            return sample
        if fault == "nan":
            return dataclasses.replace(sample, gyro_frd_rad_s=(math.nan, 0.0, 0.0))
        frozen.setdefault("sample", sample)
        first = frozen["sample"]
        return dataclasses.replace(first, time_usec=sample.time_usec)  # same values, new stamp

    _, statuses, flight = fly(imu=broken, stop_step=FAULT_STEP + round(0.2 * RATE_HZ))
    lost = first_step(statuses, lambda s: s.imu_lost)
    assert lost is not None and lost >= FAULT_STEP
    late_s = (
        flight.observations[lost].time_usec - flight.observations[FAULT_STEP].time_usec
    ) * 1e-6
    assert late_s <= PARAMS.imu_timeout_s + 2.0 / RATE_HZ, f"IMU lost {late_s:.4f} s after {fault}"
    assert statuses[lost].flags & F.ACCEL_ERROR
