"""A crash ends the flight in the simulator, not the simulator: a vehicle rolled over or
tumbling is put at rest on the ground, said once, and every later step's sensors and
navigation solution are finite numbers that pack into MAVLink. Before, the plant's Euler
angles, singular at 90 deg of pitch, grew to 1e50 rad within 0.2 s of a flip and the
simulator died packing ODOMETRY (OverflowError)."""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.state import VehicleState
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import GROUND_ALT_M, SimCore, crash_reason
from sim_bridge.sim_params import SimParams
from sim_bridge.wire import hil_codec

RATE_HZ = 400.0
FLIP = ActuatorCommands(1.0, 1.0, 1.0, 0.3)  # full collective and full cyclic roll: it flips


def test_a_flip_is_a_crash_and_the_wreck_rests_on_the_ground() -> None:
    core = SimCore(VehicleParams(), SimParams(), GustProfile(), RATE_HZ, np.random.default_rng(5))
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=25)
    crashed_at = None
    for k in range(round(20.0 * RATE_HZ)):  # bounded: 20 s of flight
        core.advance(FLIP)
        if core.crash is not None and crashed_at is None:
            crashed_at = k / RATE_HZ
        obs = core.observe()
        # every step's truth and navigation frames pack (no overflow, no NaN)
        fields = hil_codec.odometry_fields(obs.truth, obs.time_usec)
        mav.odometry_encode(**fields).pack(mav)
    assert crashed_at is not None, "20 s of full cyclic and no crash declared"
    # the roll-over takes about a second of full cyclic from the pad
    assert crashed_at < 5.0, crashed_at
    assert "crashed" in core.crash and ("rolled over" in core.crash or "tumbling" in core.crash)
    rest = core.observe().truth
    assert rest.pos_enu_m[2] == GROUND_ALT_M
    assert rest.vel_enu_mps == (0.0, 0.0, 0.0) and rest.euler_rad[:2] == (0.0, 0.0)
    assert crash_reason(rest) is None


def test_flight_attitudes_are_no_crash() -> None:
    """The limits are far from flight: 60 deg of bank and 3 rad/s are not a crash."""
    banked = VehicleState(
        0.0, (0.0, 0.0, 3.0), (1.0, 0.0, 0.0), (1.05, -0.5, 2.0), (3.0, -3.0, 1.0)
    )
    assert crash_reason(banked) is None
    upside_down = VehicleState(
        0.0, (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (math.pi, 0.0, 0.0), (0.0,) * 3
    )
    assert "rolled over" in crash_reason(upside_down)
    spinning = VehicleState(
        0.0, (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 40.0)
    )
    assert "tumbling" in crash_reason(spinning)
