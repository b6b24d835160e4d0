"""The navigation estimator's cost per 400 Hz step, next to the FESO controller's, one run.

A flight is recorded first (the simulator core, its IMU, rangefinder and visual odometry
models seeded, the IMU bias model on, flown by the FESO controller on the true state: the
waypoint flight of tests/unit/estimation/synthetic_flight.py). Then, alternately so that the
load of a shared machine hits both alike, the estimator is fed the whole recording (every IMU
sample, range and fix when the FCU would receive it, and one ``estimate()`` per step, as the
controller reads it), and a fresh controller replays its updates on the same states and
references. Each figure is the best of ``repeats`` passes, in microseconds per step: a shared
machine only ever adds time. The ratio of the two is what is comparable between machines.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from fcu.control.controllers import make_controller
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.estimator import Estimator
from fcu.guidance.waypoints import Waypoint, WaypointTrajectory
from sim_bridge.common.params import with_params
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import GROUND_ALT_M, Observation
from sim_bridge.sim_params import SimParams
from sitl.onboard_navigation import fly_on_truth

RATE_HZ = 400.0
PAD_S = 3.0  # on the pad before the take-off: EKF2_ALIGN_T (1 s) and SETTLE_S (2 s)
FLIGHT_S = 30.0
SEED = 7
IDLE = ActuatorCommands(0.0, 0.0, 0.0, 0.0)
# the simulator's IMU bias model on (its defaults are 0), as the estimator's tests fly it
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
class RecordedFlight:
    observations: tuple[Observation, ...]
    pad_steps: int


@dataclass(frozen=True, slots=True)
class EstimatorCost:
    """Microseconds per step of the estimator and of the controller on the same flight."""

    steps: int
    estimator_us: float
    controller_us: float

    @property
    def ratio(self) -> float:
        return self.estimator_us / self.controller_us


def _trajectory() -> WaypointTrajectory:
    return WaypointTrajectory(
        (Waypoint((0.0, 0.0, GROUND_ALT_M)), *WAYPOINTS), speed_max_mps=1.5, accel_max_mps2=1.0
    )


def record_flight(seed: int = SEED, flight_s: float = FLIGHT_S) -> RecordedFlight:
    """Every step's observation: PAD_S on the pad, then the waypoint flight."""
    observations = fly_on_truth(
        WAYPOINTS,
        pad_s=PAD_S,
        flight_s=flight_s,
        seed=seed,
        sim=with_params(SimParams(), SENSOR_PARAMS),
        rate_hz=RATE_HZ,
    )
    return RecordedFlight(observations, round(PAD_S * RATE_HZ))


def estimator_pass_s(flight: RecordedFlight) -> float:
    """Wall time of one estimator fed the whole recording."""
    start = flight.observations[0].truth
    est = Estimator(
        EkfParams(),
        VehicleParams().gravity_mps2,
        initial_pos_enu_m=start.pos_enu_m,
        initial_yaw_rad=start.euler_rad[2],
        ground_alt_m=GROUND_ALT_M,
    )
    push_imu, push_range, push_vision, estimate = (
        est.push_imu,
        est.push_range,
        est.push_vision,
        est.estimate,
    )
    t0 = time.perf_counter()
    for obs in flight.observations:  # bounded: one pass over the recording
        push_imu(obs.imu)
        if obs.range is not None:
            push_range(obs.range)
        if obs.vio is not None:
            push_vision(obs.vio)
        estimate()
    return time.perf_counter() - t0


def controller_pass_s(flight: RecordedFlight) -> float:
    """Wall time of the FESO controller's updates over the recording's flight steps (the
    references computed beforehand: only the update is timed)."""
    dt = 1.0 / RATE_HZ
    controller = make_controller("feso", VehicleParams(), dt)
    trajectory = _trajectory()
    flown = flight.observations[flight.pad_steps :]
    refs = [trajectory.reference_at(k * dt) for k in range(len(flown))]
    update = controller.update
    t0 = time.perf_counter()
    for k, (obs, ref) in enumerate(zip(flown, refs)):  # bounded: one pass
        update(k * dt, obs.truth, ref)
    return (time.perf_counter() - t0) * len(flight.observations) / max(1, len(flown))


def measure(flight: RecordedFlight | None = None, repeats: int = 3) -> EstimatorCost:
    """Best-of-``repeats`` cost per step of each, alternately measured."""
    flight = flight if flight is not None else record_flight()
    est_s, ctl_s = [], []
    for _ in range(max(1, repeats)):  # alternately: machine noise hits both alike
        est_s.append(estimator_pass_s(flight))
        ctl_s.append(controller_pass_s(flight))
    steps = len(flight.observations)
    return EstimatorCost(steps, 1e6 * min(est_s) / steps, 1e6 * min(ctl_s) / steps)
