"""A recorded synthetic flight for the estimator's tests: the simulator core (the project's
CoaxialPlant with the IMU, rangefinder and visual odometry models, seeded) flown by the FESO
controller on the true state (sitl.onboard_navigation.fly_on_truth), so the estimator is
judged open loop against the truth. The flight is the estimator benchmark's
(sitl.bench.estimator_cost): its waypoints, pad time and IMU bias settings."""

from __future__ import annotations

import functools
from dataclasses import dataclass

from sim_bridge.common.params import with_params
from sim_bridge.sim_core import Observation, vio_params
from sim_bridge.sim_params import SimParams
from sitl.bench.estimator_cost import PAD_S, RATE_HZ, SENSOR_PARAMS, WAYPOINTS
from sitl.onboard_navigation import fly_on_truth

__all__ = ["PAD_S", "RATE_HZ", "SENSOR_PARAMS", "WAYPOINTS", "Flight", "record_flight"]


@dataclass(frozen=True, slots=True)
class Flight:
    observations: tuple[Observation, ...]
    vio_latency_s: float


@functools.lru_cache(maxsize=8)
def record_flight(seed: int = 7, flight_s: float = 30.0, *, imu_bias: bool = True) -> Flight:
    """Every step's observation: PAD_S on the pad, then the waypoint flight; with ``imu_bias``
    False the simulator's own IMU defaults (no bias model) instead of SENSOR_PARAMS."""
    sim = with_params(SimParams(), SENSOR_PARAMS) if imu_bias else SimParams()
    observations = fly_on_truth(
        WAYPOINTS, pad_s=PAD_S, flight_s=flight_s, seed=seed, sim=sim, rate_hz=RATE_HZ
    )
    return Flight(observations, vio_params(sim).latency_s)
