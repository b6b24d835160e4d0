"""A recorded synthetic flight for the estimator's tests: the simulator core (the project's
CoaxialPlant with the IMU, rangefinder and visual odometry models, seeded) flown by the FESO
controller on the true state, so the estimator is judged open loop against the truth."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from fcu.control.controllers import make_controller
from fcu.control.mixer import mix
from fcu.guidance.waypoints import Waypoint, WaypointTrajectory
from sim_bridge.common.params import with_params
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import GROUND_ALT_M, Observation, SimCore
from sim_bridge.sim_params import SimParams

RATE_HZ = 400.0
IDLE = ActuatorCommands(0.0, 0.0, 0.0, 0.0)
PAD_S = 2.0  # on the pad before the take-off: the estimator levels in EKF2_ALIGN_T = 1 s
# the simulator's IMU bias model switched on (its defaults are 0): 0.05 m/s^2 and 3 mrad/s
# turn-on offsets, i.e. a BMI-160's order (navigation.md §1.2), with small walks
SENSOR_PARAMS = {
    "SIM_ACC_BIAS": 0.05,
    "SIM_ACC_BRW": 0.001,
    "SIM_GYR_BIAS": 0.003,
    "SIM_GYR_BRW": 0.0001,
}
WAYPOINTS = (
    Waypoint((0.0, 0.0, 3.0)),
    Waypoint((6.0, 0.0, 3.0), hold_s=1.0),
    Waypoint((6.0, 5.0, 4.0), hold_s=1.0),
    Waypoint((0.0, 0.0, 3.0), hold_s=1.0),
)


@dataclass(frozen=True, slots=True)
class Flight:
    observations: tuple[Observation, ...]
    vio_latency_s: float


@functools.lru_cache(maxsize=8)
def record_flight(seed: int = 7, flight_s: float = 30.0, *, imu_bias: bool = True) -> Flight:
    """Every step's observation: PAD_S on the pad, then the waypoint flight; with ``imu_bias``
    False the simulator's own IMU defaults (no bias model) instead of SENSOR_PARAMS."""
    vehicle = VehicleParams()
    sim = with_params(SimParams(), SENSOR_PARAMS) if imu_bias else SimParams()
    core = SimCore(vehicle, sim, GustProfile(), RATE_HZ, np.random.default_rng(seed))
    dt = 1.0 / RATE_HZ
    controller = make_controller("feso", vehicle, dt)
    trajectory = WaypointTrajectory(
        (Waypoint((0.0, 0.0, GROUND_ALT_M)), *WAYPOINTS), speed_max_mps=1.5, accel_max_mps2=1.0
    )
    pad_steps, flight_steps = round(PAD_S * RATE_HZ), round(flight_s * RATE_HZ)
    observations = []
    for k in range(pad_steps + flight_steps):  # bounded: one step per iteration
        obs = core.observe()
        observations.append(obs)
        if k < pad_steps:
            core.advance(IDLE)
            continue
        t = (k - pad_steps) * dt
        out = controller.update(t, obs.truth, trajectory.reference_at(t))
        core.advance(
            mix(out.inputs, obs.truth.euler_rad, obs.truth.euler_rate_rad_s, vehicle).commands
        )
    return Flight(tuple(observations), core.vio.params.latency_s)
