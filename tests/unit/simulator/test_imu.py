"""IMU model and the simulator parameter table: known answers, noise statistics, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.common.params import ParamError, param_specs, with_params
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.dynamics import CoaxialPlant
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sensors.imu import NOISE_BLOCK_SAMPLES, Imu
from sim_bridge.sim_params import SimParams

VEHICLE = VehicleParams()
G = VEHICLE.gravity_mps2
DT = 1.0 / 400.0
NOISELESS = SimParams(accel_noise_mps2=0.0, gyro_noise_rad_s=0.0)
TOL = 1e-12


def ideal_imu() -> Imu:
    return Imu(NOISELESS, None, gravity_mps2=G)


@pytest.mark.parametrize("yaw_rad", [0.0, 1.0, -2.5, math.pi])
def test_at_rest_level_the_accelerometer_reads_minus_g_down(yaw_rad: float) -> None:
    """Given the vehicle level and at rest at any heading, the accelerometer reads (0, 0, -g_m)
    in FRD (the support pushing up) and the gyro reads zero."""
    sample = ideal_imu().measure(VehicleState.hover((1.0, 2.0, 0.0), yaw_rad), (0, 0, 0), 123)
    assert sample.time_usec == 123
    assert sample.accel_frd_mps2 == pytest.approx((0.0, 0.0, -G), abs=TOL)
    assert sample.gyro_frd_rad_s == pytest.approx((0.0, 0.0, 0.0), abs=TOL)


@pytest.mark.parametrize(("roll", "pitch_enu"), [(0.3, 0.0), (0.0, 0.2), (-0.4, -0.25)])
def test_at_rest_tilted_gravity_projects_as_on_a_real_accelerometer(
    roll: float, pitch_enu: float
) -> None:
    """Given a tilted vehicle at rest, the reading is g_m (sin theta, -sin phi cos theta,
    -cos phi cos theta) in FRD with the NED pitch theta = -pitch_ENU (nose up positive)."""
    state = VehicleState(0.0, (0, 0, 0), (0, 0, 0), (roll, pitch_enu, 0.4), (0, 0, 0))
    sample = ideal_imu().measure(state, (0.0, 0.0, 0.0), 0)
    theta = -pitch_enu
    expected = (
        G * math.sin(theta),
        -G * math.sin(roll) * math.cos(theta),
        -G * math.cos(roll) * math.cos(theta),
    )
    assert sample.accel_frd_mps2 == pytest.approx(expected, abs=TOL)


def test_in_a_steady_climb_the_plant_and_imu_read_one_g() -> None:
    """Given a steady 1 m/s climb (thrust g_m + c_z v_z against the heave drag), the plant's
    step acceleration is zero and the accelerometer reads (0, 0, -g_m): thrust and drag
    together carry exactly the weight."""
    start = VehicleState(0.0, (0.0, 0.0, 2.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.3), (0, 0, 0))
    plant = CoaxialPlant(VEHICLE, start, ground_alt_m=0.0)
    each = (G + VEHICLE.drag_z_per_s * 1.0) * VEHICLE.mass_kg / (2 * VEHICLE.rotor_thrust_max_n)
    imu = ideal_imu()
    for k in range(400):
        state = plant.step(ActuatorCommands(each, each, 0.0, 0.0), (0, 0, 0), DT)
        sample = imu.measure(state, plant.last_acc_enu_mps2, (k + 1) * 2500)
    assert state.vel_enu_mps[2] == pytest.approx(1.0, abs=1e-9)
    assert plant.last_acc_enu_mps2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert sample.accel_frd_mps2 == pytest.approx((0.0, 0.0, -G), abs=1e-9)


def test_an_accelerating_climb_adds_to_the_reading() -> None:
    """Given level attitude and 0.5 m/s^2 upward acceleration, the reading is -(g_m + 0.5)."""
    sample = ideal_imu().measure(VehicleState.hover((0, 0, 5)), (0.0, 0.0, 0.5), 0)
    assert sample.accel_frd_mps2 == pytest.approx((0.0, 0.0, -(G + 0.5)), abs=TOL)


def test_gyro_reads_body_rates_in_frd() -> None:
    """Given level attitude and Euler rates (0.2, 0.1, 0.3) in ENU/FLU, the gyro reads
    (0.2, -0.1, -0.3) in FRD: the pitch and yaw senses flip with the y and z axes."""
    state = VehicleState(0.0, (0, 0, 0), (0, 0, 0), (0.0, 0.0, 1.0), (0.2, 0.1, 0.3))
    sample = ideal_imu().measure(state, (0.0, 0.0, 0.0), 0)
    assert sample.gyro_frd_rad_s == pytest.approx((0.2, -0.1, -0.3), abs=TOL)


def noise_of(imu: Imu, n: int) -> np.ndarray:
    """The noise of ``n`` samples at rest (reading minus truth), one row per sample."""
    state = VehicleState.hover((0.0, 0.0, 0.0))
    rows = []
    for k in range(n):
        s = imu.measure(state, (0.0, 0.0, 0.0), k)
        rows.append((*s.accel_frd_mps2, *s.gyro_frd_rad_s))
    return np.array(rows) - np.array([0.0, 0.0, -G, 0.0, 0.0, 0.0])


def test_noise_has_the_configured_std() -> None:
    """Given the default stds, 40,000 samples (100 s at 400 Hz) have per-axis std within 2 %
    of SIM_ACC_RND / SIM_GYR_RND, mean within 5 standard errors of 0, and uncorrelated axes.

    For Gaussian samples the sample std has a relative standard error 1/sqrt(2 N) = 0.35 %, so
    2 % is more than 5 standard errors; the mean has standard error std/sqrt(N) and a sample
    correlation 1/sqrt(N) = 0.005, bounded here at 5 of them.
    """
    params = SimParams()
    n = 40_000
    noise = noise_of(Imu(params, np.random.default_rng(11), gravity_mps2=G), n)
    stds = np.array([params.accel_noise_mps2] * 3 + [params.gyro_noise_rad_s] * 3)
    assert noise.std(axis=0) == pytest.approx(stds, rel=0.02)
    assert np.all(np.abs(noise.mean(axis=0)) < 5 * stds / math.sqrt(n))
    corr = np.corrcoef(noise.T) - np.eye(6)
    assert np.abs(corr).max() < 5 / math.sqrt(n)


def test_same_seed_gives_the_same_samples_across_blocks() -> None:
    """Given two IMUs with the same seed, their samples agree bit for bit, also past the end of
    the first noise block; the noise is the generator's normal draws in block order."""
    n = NOISE_BLOCK_SAMPLES + 100
    a = noise_of(Imu(SimParams(), np.random.default_rng(5), gravity_mps2=G), n)
    b = noise_of(Imu(SimParams(), np.random.default_rng(5), gravity_mps2=G), n)
    c = noise_of(Imu(SimParams(), np.random.default_rng(6), gravity_mps2=G), n)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    rng = np.random.default_rng(5)
    draws = np.vstack([rng.standard_normal((NOISE_BLOCK_SAMPLES, 6)) for _ in range(2)])[:n]
    scale = np.array([0.05] * 3 + [0.005] * 3)
    # the subtraction of the truth above leaves rounding at the 1e-15 level
    assert np.allclose(a, draws * scale, rtol=0.0, atol=1e-14)


def test_noise_needs_a_generator() -> None:
    with pytest.raises(ValueError, match="Generator"):
        Imu(SimParams(), None, gravity_mps2=G)
    assert ideal_imu().samples == 0


def test_simulator_parameter_table_is_well_formed() -> None:
    """Every simulator parameter has a MAVLink-sized name not used by the vehicle table, a
    unit, a description and a default in its range; values are set by name and checked."""
    specs = param_specs(SimParams)
    names = {s.name for s in specs}
    assert len(names) == len(specs)
    assert names.isdisjoint(s.name for s in param_specs(VehicleParams))
    for s in specs:
        assert len(s.name) <= 16 and s.unit and s.description
        assert s.minimum <= s.default <= s.maximum
    assert SimParams().stall_timeout_ms == 1000.0
    changed = with_params(SimParams(), {"SIM_ACC_RND": 0.1, "SIM_STALL_MS": 250})
    assert (changed.accel_noise_mps2, changed.stall_timeout_ms) == (0.1, 250.0)
    with pytest.raises(ParamError, match="whole numbers"):
        with_params(SimParams(), {"SIM_STALL_MS": 250.5})
