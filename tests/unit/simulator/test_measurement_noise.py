"""The measurement noise of the fix: white statistics, sample and hold, latency, defaults, seeds."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import struct

import numpy as np
import pytest

from sim_bridge.common.state import VehicleState
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.sensors.measurement_noise import (
    MeasurementNoise,
    MeasurementNoiseParams,
    fix_index,
    latency_steps,
)
from sitl.simulation import SimulationConfig, simulate
from sitl.trajectory_files import FigureEight

DT = 1.0 / 400.0
EULER = (0.05, -0.02, 0.7)
RATES = (0.1, 0.2, 0.3)


def ramp(k: int) -> VehicleState:
    """A state whose position and velocity name its step: x = k, vx = -k."""
    return VehicleState(k * DT, (float(k), 1.0, 2.0), (-float(k), 0.0, 0.0), EULER, RATES)


def measured(noise: MeasurementNoise, steps: int) -> list[VehicleState]:
    return [noise.measure(ramp(k)) for k in range(steps)]


def test_white_noise_has_its_std_and_is_white() -> None:
    """Given 1 mm and 5 cm/s at a fix every step, when 40 000 steps of a fixed state are
    measured, then each axis has the stated std and no step-to-step correlation."""
    params = MeasurementNoiseParams(pos_sigma_m=1e-3, vel_sigma_mps=0.05)
    noise = MeasurementNoise(params, DT, np.random.default_rng(3))
    truth = ramp(0)
    out = [noise.measure(truth) for _ in range(40_000)]
    pos = np.array([m.pos_enu_m for m in out]) - np.array(truth.pos_enu_m)
    vel = np.array([m.vel_enu_mps for m in out]) - np.array(truth.vel_enu_mps)
    # n = 40 000 independent samples: the relative sd of a sample std is 1/sqrt(2 n) = 0.35 %,
    # so 2 % is more than 5 of them; a lag-1 correlation has sd 1/sqrt(n) = 0.005 (0.03 is 6)
    assert pos.std(axis=0) / 1e-3 == pytest.approx([1.0, 1.0, 1.0], rel=0.02)
    assert vel.std(axis=0) / 0.05 == pytest.approx([1.0, 1.0, 1.0], rel=0.02)
    assert np.abs(pos.mean(axis=0)).max() < 5.0 * 1e-3 / math.sqrt(40_000)  # 5 sd of a mean
    for axis in range(3):
        assert abs(np.corrcoef(pos[1:, axis], pos[:-1, axis])[0, 1]) < 0.03
        assert abs(np.corrcoef(pos[:, axis], vel[:, axis])[0, 1]) < 0.03


def test_fixes_at_30_hz_are_sampled_and_held() -> None:
    """Given 30 Hz at a 400 Hz loop and no noise, then over 1 s there are exactly 30 fixes,
    fix j at the first step k with k/400 >= j/30, each holding that step's state."""
    noise = MeasurementNoise(MeasurementNoiseParams(update_rate_hz=30.0), DT, None)
    xs = [m.pos_enu_m[0] for m in measured(noise, 400)]
    expected_fix_steps = [math.ceil(j * 400 / 30) for j in range(30)]  # 0, 14, 27, 40, ...
    assert sorted(set(xs)) == [float(k) for k in expected_fix_steps]
    for k, x in enumerate(xs):
        assert x == float(max(m for m in expected_fix_steps if m <= k))
    assert fix_index(400, 30.0, DT) == 30  # 400 steps are exactly 30 fix periods


def test_a_rate_at_or_above_the_loop_rate_fixes_every_step() -> None:
    noise = MeasurementNoise(MeasurementNoiseParams(update_rate_hz=1000.0), DT, None)
    assert [m.pos_enu_m[0] for m in measured(noise, 50)] == [float(k) for k in range(50)]


@pytest.mark.parametrize(("latency_s", "steps"), [(0.030, 12), (0.060, 24), (DT, 1)])
def test_latency_shifts_the_fix_by_exactly_its_steps(latency_s: float, steps: int) -> None:
    """Given a latency, then the fix at step k is the state of step k - latency/dt (the state
    at t = 0 before that exists), in position and velocity; attitude and rates are of now."""
    assert latency_steps(latency_s, DT) == steps
    noise = MeasurementNoise(MeasurementNoiseParams(latency_s=latency_s), DT, None)
    out = measured(noise, 200)
    for k, m in enumerate(out):
        assert m.pos_enu_m[0] == float(max(k - steps, 0))
        assert m.vel_enu_mps[0] == -float(max(k - steps, 0))
        assert m.time_s == k * DT
        assert (m.euler_rad, m.euler_rate_rad_s) == (EULER, RATES)


def test_latency_and_hold_combine_as_delay_then_sample() -> None:
    """Given 30 Hz and 30 ms, then the fix seen at step k is the one taken at k - 12."""
    params = MeasurementNoiseParams(update_rate_hz=30.0, latency_s=0.030)
    delayed = [m.pos_enu_m[0] for m in measured(MeasurementNoise(params, DT, None), 400)]
    held = [
        m.pos_enu_m[0]
        for m in measured(
            MeasurementNoise(MeasurementNoiseParams(update_rate_hz=30.0), DT, None), 400
        )
    ]
    assert delayed[12:] == held[:-12]
    assert delayed[:12] == [0.0] * 12


def test_defaults_are_the_identity_and_draw_nothing() -> None:
    params = MeasurementNoiseParams()
    assert params.is_identity
    noise = MeasurementNoise(params, DT, None)  # no generator is needed
    state = ramp(7)
    assert noise.measure(state) is state


@pytest.mark.parametrize(
    "kwargs",
    [
        {"pos_sigma_m": -1e-3},
        {"vel_sigma_mps": math.nan},
        {"latency_s": math.inf},
        {"update_rate_hz": 0.0},
        {"update_rate_hz": -30.0},
        {"update_rate_hz": math.inf},
    ],
)
def test_invalid_settings_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        MeasurementNoiseParams(**kwargs)


def test_noise_needs_a_generator_and_latency_whole_steps() -> None:
    with pytest.raises(ValueError, match="Generator"):
        MeasurementNoise(MeasurementNoiseParams(pos_sigma_m=1e-3), DT, None)
    with pytest.raises(ValueError, match="whole number"):
        latency_steps(0.0301, DT)


# -- in the runner ----------------------------------------------------------------------------

FLIGHT_S = 2.0  # 800 steps: enough for the noise to reach the commands and move the truth


def flight_hash(config: SimulationConfig) -> str:
    """Hash of every float of every step's true state and commands."""
    h = hashlib.sha256()

    def on_step(truth: VehicleState, commands: ActuatorCommands) -> None:
        values = (
            *truth.pos_enu_m,
            *truth.vel_enu_mps,
            *truth.euler_rad,
            *dataclasses.astuple(commands),
        )
        h.update(struct.pack(f"{len(values)}d", *values))

    simulate(config, on_step=on_step)
    return h.hexdigest()


def config(**kwargs: object) -> SimulationConfig:
    profile = resolve_gust_profile("S2_moderate")
    return SimulationConfig(
        "feso", FigureEight(), profile, "S2_moderate", duration_s=FLIGHT_S, seed=5, **kwargs
    )


def test_default_fields_leave_the_flight_bit_identical() -> None:
    explicit = config(
        nav_pos_noise_sigma_m=0.0,
        nav_vel_noise_sigma_mps=0.0,
        nav_fix_rate_hz=None,
        nav_latency_s=0.0,
    )
    assert flight_hash(explicit) == flight_hash(config())


def test_same_seed_same_noisy_flight_and_the_noise_is_felt() -> None:
    noisy = {"nav_pos_noise_sigma_m": 1e-3, "nav_fix_rate_hz": 30.0, "nav_latency_s": 0.030}
    first = flight_hash(config(**noisy))
    assert flight_hash(config(**noisy)) == first
    assert first != flight_hash(config())
    assert first != flight_hash(dataclasses.replace(config(**noisy), seed=6))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"nav_pos_noise_sigma_m": -1.0},
        {"nav_vel_noise_sigma_mps": math.nan},
        {"nav_fix_rate_hz": 0.0},
        {"nav_latency_s": -0.01},
        {"nav_latency_s": 0.001},  # 0.4 steps at 400 Hz
    ],
)
def test_simulation_config_validates_the_noise_fields(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        config(**kwargs)
