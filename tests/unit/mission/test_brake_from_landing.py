"""HOLD during a landing brakes the descent: found by an end-to-end run, where a brake from
some phases of the descent found no candidate at all and the FCU answered nothing."""

from __future__ import annotations

import numpy as np

from fcu.guidance.reference import FlatReference
from fcu.mission.flight_tasks import BrakeTask, LandTask
from fcu.mission.nav_params import NavParams


def test_a_brake_can_start_at_any_instant_of_a_descent() -> None:
    params = NavParams()
    land = LandTask(0.0, FlatReference.hold((0.0, 0.0, 2.0), 0.0), 0.0, params)
    for t in np.arange(0.0, 6.0, 0.01):  # the whole 2 m descent at NAV_LAND_SPD, 10 ms apart
        start = land.reference_at(float(t))
        brake = BrakeTask(float(t), start, params)
        end = brake.reference_at(float(t) + brake.duration_s + 1.0)
        assert end.vel_enu_mps == (0.0, 0.0, 0.0), (t, end)
        # C0/C1 with the descent where the brake takes over
        first = brake.reference_at(float(t))
        assert abs(first.pos_enu_m[2] - start.pos_enu_m[2]) < 1e-9
        assert abs(first.vel_enu_mps[2] - start.vel_enu_mps[2]) < 1e-9
