"""A hover below the odometry's 1 m floor on the estimator (``simulate --nav ekf``, in
process): nothing aids the horizontal states there, the rangefinder aids the height.

Before the rangefinder was restricted to the vertical channel (fcu.estimation.aiding,
RANGE_CORRECTS) its fusions drove the unobserved horizontal velocity through the tilt's
covariance: the estimate of a vehicle held still ran off by metres within 10 s, and flown on,
the vehicle rolled over 3-5 s into the hover on every seed tried (8 of 8). MAVSDK's goto
example met it: its reposition braked the take-off climb at 0.57 m.
"""

from __future__ import annotations

import math

import pytest

from fcu.guidance.reference import FlatReference
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sitl.cli import resolve_gust_profile
from sitl.simulation import SimulationConfig, simulate

HOVER_ALT_M = 0.6  # under SIM_VIO_MIN_ALT (1 m): no odometry fix
HOVER_S = 20.0
# Level hover in calm air needs a degree of tilt at most (measured 0.7-1.1 deg over 12 seeds);
# the broken filter tilted the vehicle past 90 deg.
TILT_MAX_DEG = 5.0
# Dead reckoning: the pre-roll leaves a velocity error of a few cm/s that nothing can correct
# below the floor; 0.1 m/s held for 20 s is 2 m (measured drift 0.18-1.03 m over 12 seeds).
DRIFT_MAX_M = 2.0
# The rangefinder (2.5 cm noise at 50 Hz) holds the height (measured within 8 mm).
HEIGHT_TOL_M = 0.05


class _Hold:
    duration_s = HOVER_S

    def reference_at(self, t_s: float) -> FlatReference:
        return FlatReference.hold((0.0, 0.0, HOVER_ALT_M), 0.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_hover_below_the_odometry_floor_stays_level_and_near_its_point(seed: int) -> None:
    worst = [0.0]
    last: list[VehicleState] = []

    def on_step(truth: VehicleState, _commands: ActuatorCommands) -> None:
        roll, pitch, _ = truth.euler_rad
        worst[0] = max(worst[0], abs(roll), abs(pitch))
        last[:] = [truth]

    config = SimulationConfig(
        controller="feso",
        trajectory=_Hold(),
        gust_profile=resolve_gust_profile("calm"),
        gust_profile_name="calm",
        duration_s=HOVER_S,
        seed=seed,
        nav="ekf",
    )
    report = simulate(config, on_step=on_step)
    assert report.steps == round(HOVER_S * config.rate_hz), f"stopped at {report.sim_time_s} s"
    tilt_deg = math.degrees(worst[0])
    assert tilt_deg < TILT_MAX_DEG, f"true tilt reached {tilt_deg:.1f} deg"
    x, y, z = last[0].pos_enu_m
    drift = math.hypot(x, y)
    assert drift < DRIFT_MAX_M, f"drifted {drift:.2f} m in {HOVER_S:g} s"
    assert abs(z - HOVER_ALT_M) < HEIGHT_TOL_M, f"height {z:.3f} m"
