"""A gust profile applied to the running simulator core (what an FTP upload triggers)."""

from __future__ import annotations

import numpy as np

from sim_bridge.environment.gust_profile import GustProfile, parse_gust_profile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SimParams

STEADY_EAST_3 = {
    "format": "mars-gust-profile",
    "version": 1,
    "frame": "ENU",
    "mean_wind": [{"t": 0, "v": [3.0, 0.0, 0.0]}],
}


def core() -> SimCore:
    return SimCore(
        VehicleParams(), SimParams(), GustProfile.calm(), 400.0, np.random.default_rng(1)
    )


def test_a_profile_applied_on_the_ground_blows_from_the_next_step() -> None:
    sim = core()
    assert sim.observe().wind.vel_enu_mps == (0.0, 0.0, 0.0)
    sim.set_gust_profile(parse_gust_profile(STEADY_EAST_3))
    sim.advance(ActuatorCommands.idle())
    wind = sim.observe().wind.vel_enu_mps
    assert abs(wind[0] - 3.0) < 1e-9 and wind[1:] == (0.0, 0.0)


def test_a_profile_applied_in_flight_starts_its_clock_at_the_upload() -> None:
    sim = core()
    hover = ActuatorCommands(0.5, 0.5, 0.0, 0.0)
    for _ in range(400):  # one second of flight: the flight clock runs
        sim.advance(hover)
    profile = dict(STEADY_EAST_3, mean_wind=[{"t": 0, "v": [0, 0, 0]}, {"t": 1, "v": [4, 0, 0]}])
    sim.set_gust_profile(parse_gust_profile(profile))
    sim.advance(hover)
    assert sim.gust_time_s(sim.step) == 0.0  # t = 0 of the new profile is the step after upload
    for _ in range(200):
        sim.advance(hover)
    # half a second in, the raw mean wind (before the rotor filter) is half way up its ramp
    assert abs(sim.gust_time_s(sim.step) - 0.5) < 1e-12
    assert abs(sim.observe().wind.raw_vel_enu_mps[0] - 2.0) < 1e-9
