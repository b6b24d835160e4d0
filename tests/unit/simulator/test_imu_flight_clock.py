"""The simulator's IMU noise runs on the flight clock, so the same seed gives the same flight.

How many steps the vehicle sits on the pad before its mission starts depends on the wall clock
(when the ground station's MISSION_START arrives). Noise drawn on the pad would shift every
later draw, and the FCU's aided observers, which read the accelerometer from the lift-off on,
would fly a different flight each run: `test_sitl_lockstep.py::test_same_seed_same_flight`
caught exactly that.
"""

from __future__ import annotations

import numpy as np

from sim_bridge.common.frames import specific_force_frd_mps2
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SimParams

VEHICLE = VehicleParams()
LIFT = ActuatorCommands(0.9, 0.9, 0.0, 0.0)  # enough thrust to leave the pad


def flight_imu(pad_steps: int, flight_steps: int = 50) -> list[tuple[float, ...]]:
    """IMU samples (accel and gyro) of the first ``flight_steps`` steps after lift-off, after
    ``pad_steps`` idle steps on the pad; the simulator's default IMU noise, seed 3."""
    core = SimCore(VEHICLE, SimParams(), GustProfile(), 400.0, np.random.default_rng(3))
    for _ in range(pad_steps):
        obs = core.observe()
        truth = specific_force_frd_mps2(obs.truth.euler_rad, obs.acc_enu_mps2, VEHICLE.gravity_mps2)
        assert obs.imu.accel_frd_mps2 == truth  # on the pad: the truth, nothing drawn
        core.advance(ActuatorCommands.idle())
    samples = []
    for _ in range(flight_steps):
        obs = core.observe()
        samples.append((*obs.imu.accel_frd_mps2, *obs.imu.gyro_frd_rad_s))
        core.advance(LIFT)
    return samples


def test_the_noise_after_lift_off_does_not_depend_on_the_time_on_the_pad() -> None:
    """Given two runs of one seed that sit 3 and 250 steps on the pad, the IMU samples from the
    lift-off on are the same, bit for bit, and they are noisy (not the truth)."""
    short, long = flight_imu(3), flight_imu(250)
    assert short == long
    # the default accelerometer noise is 0.05 m/s^2 per sample: 50 samples all within 1e-9
    # of the mean would mean no noise at all
    x = np.array([s[0] for s in short[1:]])
    assert np.std(np.diff(x)) > 0.01, np.std(np.diff(x))
