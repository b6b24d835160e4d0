"""The FCU's navigation on its estimator (fcu.estimation.onboard): ready on the pad, the same
flight however long the pad wait, at rest after a touchdown.

The flights are the simulator core's (its IMU, rangefinder and visual odometry, seeded), flown
by the FESO controller on the true state so that the estimate is judged open loop.
"""

from __future__ import annotations

import functools

import numpy as np

from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.onboard import SETTLE_S, OnboardNavigation
from fcu.guidance.waypoints import Waypoint
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import GROUND_ALT_M, Observation
from sitl.onboard_navigation import fly_on_truth

RATE_HZ = 400.0
IDLE = ActuatorCommands(0.0, 0.0, 0.0, 0.0)
READY_S = EkfParams().align_time_s + SETTLE_S  # levelled and settled on the pad
HOP = (  # up to 3 m, 2 m east, down onto the ground and rest there
    Waypoint((0.0, 0.0, 3.0), hold_s=1.0),
    Waypoint((2.0, 0.0, 3.0), hold_s=1.0),
    Waypoint((2.0, 0.0, GROUND_ALT_M - 0.05), hold_s=4.0),
)


@functools.lru_cache(maxsize=3)
def hop(pad_s: float, seed: int = 3, flight_s: float = 28.0) -> tuple[Observation, ...]:
    """Every step's observation: ``pad_s`` on the pad, then the hop."""
    return fly_on_truth(
        HOP, pad_s=pad_s, flight_s=flight_s, seed=seed, rate_hz=RATE_HZ, speed_max_mps=1.0
    )


def fly(observations: tuple[Observation, ...], pad_s: float) -> tuple[OnboardNavigation, list]:
    """The FCU's order: the step's slow sensors, then its IMU; lift-off with the first
    commanded step. Returns the navigation and (step, estimate, truth) of every flight step."""
    nav = OnboardNavigation(EkfParams(), VehicleParams().gravity_mps2)
    pad_steps = round(pad_s * RATE_HZ)
    flight = []
    for k, obs in enumerate(observations):
        if obs.range is not None:
            nav.range(obs.range)
        if obs.vio is not None:
            nav.vision(obs.vio)
        nav.imu(obs.imu)
        if k >= pad_steps:
            assert nav.state is not None
            flight.append((k - pad_steps, nav.state, obs.truth))
            nav.lift_off()
    return nav, flight


def test_ready_only_after_levelling_and_settling_with_the_reason_before():
    observations = hop(READY_S + 1.0)
    nav = OnboardNavigation(EkfParams(), VehicleParams().gravity_mps2)
    assert not nav.ready and "not aligned" in nav.reason
    ready_at = None
    for k, obs in enumerate(observations[: round((READY_S + 1.0) * RATE_HZ)]):
        nav.imu(obs.imu)
        if nav.ready and ready_at is None:
            ready_at = k / RATE_HZ
        if ready_at is None and nav.estimator.aligned:
            assert nav.reason == "estimator settling on the pad"
    # EKF2_ALIGN_T of levelling, then SETTLE_S of pad fusion (one step of slack each)
    expected = EkfParams().align_time_s + SETTLE_S
    assert ready_at is not None and abs(ready_at - expected) <= 2.5 / RATE_HZ, ready_at
    assert nav.reason == ""


def test_the_flight_is_the_same_however_long_the_vehicle_waited_on_the_pad():
    """The estimator holds once ready, so the pad wait (the wall clock decides it in a SITL
    run) changes no estimate of the flight: bit for bit, for the same seed."""
    # ready at READY_S: a hold of a step or two, shorter than the pad fusion's period and the
    # fusion horizon's lag (EKF2_DELAY_MAX 200 ms), and one far longer
    short, long_ = (fly(hop(pad), pad)[1] for pad in (READY_S + 0.0075, READY_S + 2.75))
    assert len(short) == len(long_)
    for (k, a, _), (_, b, _) in zip(short, long_, strict=True):
        assert (a.pos_enu_m, a.vel_enu_mps, a.euler_rad) == (
            b.pos_enu_m,
            b.vel_enu_mps,
            b.euler_rad,
        ), k


def test_after_the_touchdown_the_estimate_rests_with_the_vehicle():
    """On the ground below the rangefinder's minimum and the odometry's floor, the rest
    detector's zero-velocity fusion holds the estimate: it neither drifts nor runs away."""
    nav, flight = fly(hop(READY_S + 0.5), READY_S + 0.5)
    assert nav.at_rest
    last_s = [(e, t) for k, e, t in flight if k >= len(flight) - round(3.0 * RATE_HZ)]
    drift = np.array([e.pos_enu_m for e, _ in last_s])
    speed = np.array([np.linalg.norm(e.vel_enu_mps) for e, _ in last_s])
    error = np.array([np.subtract(e.pos_enu_m, t.pos_enu_m) for e, t in last_s])
    # 1 cm of drift in the last 3 s and 2 cm/s: the zero-velocity noise (EKF2_ZVEL_NOISE 5 cm/s)
    # fused at 50 Hz holds it far tighter than the landing detector's 10 cm/s and 10 cm
    assert np.ptp(drift, axis=0).max() < 0.01, np.ptp(drift, axis=0)
    assert speed.max() < 0.02, speed.max()
    # on the ground the height is the ground's within the range noise (2.5 cm)
    assert np.abs(error[:, 2]).max() < 0.05, np.abs(error[:, 2]).max()
