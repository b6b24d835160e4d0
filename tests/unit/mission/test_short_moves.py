"""A tiny rest-to-rest move must not ask the controller for an enormous snap.

Found in a flight log: a NAV_LAND item 3.5 µm from the waypoint before it (degE7 rounding)
became a 5 ms trajectory with 10^6 m/s^4 of snap, which the flat controller fed forward and
slammed the cyclic from stop to stop for two steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from fcu.guidance.base import SMOOTHSTEP_D4_PEAK, smoothstep_c4
from fcu.guidance.hermite import SNAP_MAX_MPS4
from fcu.guidance.waypoints import Waypoint, WaypointTrajectory


def test_the_smoothstep_snap_peak_constant() -> None:
    taus = np.linspace(0.0, 1.0, 200_001)
    peak = max(abs(smoothstep_c4(float(t))[4]) for t in taus[::10])
    assert peak == pytest.approx(SMOOTHSTEP_D4_PEAK, rel=1e-4)


@pytest.mark.parametrize("length_m", [3.5e-6, 3e-3, 0.05, 0.5, 4.0])
def test_rest_to_rest_snap_stays_within_the_limit(length_m: float) -> None:
    trajectory = WaypointTrajectory(
        [Waypoint((0.0, 0.0, 3.0)), Waypoint((length_m, 0.0, 3.0))],
        speed_max_mps=2.0,
        accel_max_mps2=1.0,
    )
    times = np.linspace(0.0, trajectory.duration_s, 2001)
    snap = max(abs(trajectory.reference_at(float(t)).snap_enu_mps4[0]) for t in times)
    # the rest-to-rest segment is the smoothstep, whose snap peak the duration floor bounds
    # (1 % for sampling and the floor's rounding)
    assert snap <= SNAP_MAX_MPS4 * 1.01, (length_m, snap, trajectory.duration_s)
