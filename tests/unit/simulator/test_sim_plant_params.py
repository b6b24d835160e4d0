"""The true plant's model errors and the navigation error as simulator parameters.

``SIM_MASS_SCL`` and ``SIM_DAMP_SCL`` scale the true plant's mass and rotational damping (the
FCU keeps the nominal model), exactly as the in-process runner's model-error plant does;
``SIM_NAV_*`` set the navigation error. All are ground settings: set before lift-off they give
the flight of a core built with them (the generators restart from SIM_SEED), in flight they are
refused with a sentence naming the parameter.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import pytest

from sim_bridge import app as sim_app
from sim_bridge import arg_types
from sim_bridge.common.params import param_specs, with_params
from sim_bridge.environment.gust_profile import (
    GustProfile,
    resolve_gust_profile,
    steady_wind_profile,
)
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams, model_error_plant
from sim_bridge.sim_core import SimCore, ground_changes
from sim_bridge.sim_params import GROUND_ONLY_PARAMS, SENSOR_PARAMS, SimParams, start_values
from sim_bridge.wire.param_server import MAV_PARAM_TYPE_REAL32, ParameterServer
from sitl import simulation

RATE_HZ = 400.0
# u1 = 1.09 g on the nominal plant (the rotor model is linear: u1 = 5.78 m/s^2 per unit)
CLIMB = ActuatorCommands(0.7, 0.7, 0.0, 0.0)
NOMINAL = VehicleParams()


def make_core(sim: SimParams, seed: int, profile: GustProfile | None = None) -> SimCore:
    """A core as app.py builds it: SIM_SEED is the seed of its generator."""
    sim = with_params(sim, {"SIM_SEED": seed})
    profile = profile or resolve_gust_profile("S1_light")  # turbulent: the seed matters
    return SimCore(NOMINAL, sim, profile, RATE_HZ, np.random.default_rng(seed))


def lift_off(core: SimCore, steps: int = 10) -> None:
    for _ in range(steps):
        core.observe()
        core.advance(CLIMB)
    assert core.liftoff_step is not None


def fly_record(core: SimCore, ground_steps: int, flight_steps: int) -> list[tuple]:
    """Per step: true position and velocity, navigation error, IMU and wind."""
    out = []
    for k in range(ground_steps + flight_steps):
        obs = core.observe()
        truth = obs.truth
        nav_err = tuple(n - t for n, t in zip(obs.nav.pos_enu_m, truth.pos_enu_m, strict=True))
        imu = (obs.imu.accel_frd_mps2, obs.imu.gyro_frd_rad_s)
        out.append((truth.pos_enu_m, truth.vel_enu_mps, nav_err, imu, obs.wind))
        core.advance(CLIMB if k >= ground_steps else ActuatorCommands.idle())
    return out


# ---- the table ------------------------------------------------------------------------------


def test_the_table_declares_the_model_error_rows_with_neutral_defaults() -> None:
    rows = {s.name: s for s in param_specs(SimParams)}
    assert (rows["SIM_MASS_SCL"].default, rows["SIM_MASS_SCL"].minimum) == (1.0, 0.5)
    assert (rows["SIM_MASS_SCL"].maximum, rows["SIM_MASS_SCL"].unit) == (1.5, "1")
    assert (rows["SIM_DAMP_SCL"].default, rows["SIM_DAMP_SCL"].minimum) == (1.0, 0.0)
    assert (rows["SIM_DAMP_SCL"].maximum, rows["SIM_DAMP_SCL"].unit) == (5.0, "1")
    assert not rows["SIM_MASS_SCL"].integer and not rows["SIM_DAMP_SCL"].integer
    assert set(GROUND_ONLY_PARAMS) == {
        "SIM_SEED",
        "SIM_MASS_SCL",
        "SIM_DAMP_SCL",
        "SIM_NAV_SIGMA",
        "SIM_NAV_BW",
        "SIM_NAV_WHITE",
        *SENSOR_PARAMS,  # the bias, rangefinder and visual odometry models (test_sensors.py)
    }


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("SIM_MASS_SCL", 0.49, "outside [0.5, 1.5]"),
        ("SIM_MASS_SCL", 1.51, "outside [0.5, 1.5]"),
        ("SIM_MASS_SCL", math.nan, "must be finite"),
        ("SIM_DAMP_SCL", -0.1, "outside [0, 5]"),
        ("SIM_DAMP_SCL", math.inf, "must be finite"),
    ],
)
def test_bad_model_errors_are_refused_and_keep_the_old_value(
    name: str, value: float, words: str
) -> None:
    server = ParameterServer([SimParams()])
    outcome = server.set(name, value, MAV_PARAM_TYPE_REAL32)
    assert outcome.refusal is not None and name in outcome.refusal, outcome.refusal
    assert words in outcome.refusal, outcome.refusal
    assert outcome.echo is not None and outcome.echo.wire_value == 1.0


# ---- the true plant -------------------------------------------------------------------------


@pytest.mark.parametrize(("mass", "damping"), [(1.0, 1.0), (0.9, 1.0), (1.0, 1.5), (1.05, 0.7)])
def test_the_model_error_plant_scales_mass_and_rate_damping_only(
    mass: float, damping: float
) -> None:
    true = model_error_plant(NOMINAL, mass, damping)
    assert true.mass_kg == NOMINAL.mass_kg * mass
    assert true.damping_roll_per_s == NOMINAL.damping_roll_per_s * damping
    assert true.damping_pitch_per_s == NOMINAL.damping_pitch_per_s * damping
    assert true.damping_yaw_per_s == NOMINAL.damping_yaw_per_s * damping
    scaled = {"mass_kg", "damping_roll_per_s", "damping_pitch_per_s", "damping_yaw_per_s"}
    for f in dataclasses.fields(VehicleParams):
        if f.name not in scaled:
            assert getattr(true, f.name) == getattr(NOMINAL, f.name), f.name
    # the in-process runner builds its true plant with this same function
    assert simulation.model_error_plant is model_error_plant


def test_the_defaults_fly_the_nominal_plant_itself() -> None:
    core = make_core(SimParams(), 0)
    assert core.plant.params is NOMINAL and core.true_vehicle is NOMINAL


def test_a_heavier_true_plant_gets_less_acceleration_from_the_same_commands() -> None:
    """Given the same rotor commands, the thrust is the same and the true u1 = T / m is the
    nominal one over the mass scale (so the nominal hover command no longer hovers it); the
    FCU's nominal model is left as it was."""
    nominal, heavy = make_core(SimParams(), 0), make_core(SimParams(mass_scale=1.25), 0)
    for core in (nominal, heavy):
        core.observe()
        core.advance(CLIMB)
    a, b = nominal.plant.last_applied, heavy.plant.last_applied
    assert a is not None and b is not None
    assert b.thrust_n == a.thrust_n
    assert b.u1_mps2 == pytest.approx(a.u1_mps2 / 1.25, rel=1e-12)
    assert heavy.vehicle is NOMINAL and heavy.plant.params.mass_kg == 1.25 * NOMINAL.mass_kg


# ---- ground settings ------------------------------------------------------------------------

GROUND_SETTINGS = SimParams(
    mass_scale=0.9, damping_scale=1.4, nav_sigma_m=0.01, nav_bandwidth_rad_s=3.0, nav_white_m=0.002
)


def test_ground_settings_set_on_the_pad_give_the_flight_of_a_core_built_with_them() -> None:
    """Given a nominal core with seed 5 that waits 50 steps on the pad, when the true plant and
    the navigation error are set, then truth, navigation error, IMU and gusts from the next step
    on are those of a core started with them and seed 5, through 2 s of flight."""
    core = make_core(SimParams(), 5)
    for _ in range(50):
        core.observe()
        core.advance(ActuatorCommands.idle())
    core.set_params(with_params(GROUND_SETTINGS, {"SIM_SEED": 5}))
    core.advance(ActuatorCommands.idle())  # this step's observation was already out
    after = fly_record(core, 30, 800)
    fresh = make_core(GROUND_SETTINGS, 5)
    fresh.observe()
    fresh.advance(ActuatorCommands.idle())
    assert after == fly_record(fresh, 30, 800)
    # and the settings really changed the flight: the nominal plant climbs another way
    nominal = make_core(SimParams(), 5)
    nominal.observe()
    nominal.advance(ActuatorCommands.idle())
    other = fly_record(nominal, 30, 800)
    assert [r[0] for r in other] != [r[0] for r in after], "the true plant made no difference"
    assert all(r[2] == (0.0, 0.0, 0.0) for r in other), "the nominal run has no nav error"
    assert all(r[2] != (0.0, 0.0, 0.0) for r in after), "the nav error did not arrive"


def test_a_navigation_change_alone_restarts_the_generators_from_the_seed() -> None:
    core = make_core(SimParams(), 8)
    core.observe()  # this step's observation is out: the new generators draw from the next
    core.set_params(with_params(SimParams(nav_white_m=0.003), {"SIM_SEED": 8}))
    core.advance(ActuatorCommands.idle())
    fresh = make_core(SimParams(nav_white_m=0.003), 8)
    assert fly_record(core, 0, 400) == fly_record(fresh, 0, 400)


def test_sensor_noise_alone_keeps_the_generators_running() -> None:
    core = make_core(SimParams(), 2)
    gusts, nav = core.gusts, core.navigation
    core.set_params(dataclasses.replace(core.sim, accel_noise_mps2=0.1))
    assert (core.gusts, core.navigation) == (gusts, nav)
    assert ground_changes(SimParams(), SimParams(accel_noise_mps2=0.1)) == ()


@pytest.mark.parametrize(
    ("name", "on_pad", "in_flight"),
    [
        ("SIM_MASS_SCL", 1.1, 1.0),
        ("SIM_DAMP_SCL", 0.8, 1.0),
        ("SIM_NAV_SIGMA", 0.02, 0.0),
        ("SIM_NAV_BW", 4.0, 2.0),
        ("SIM_NAV_WHITE", 0.001, 0.0),
    ],
)
def test_ground_settings_are_refused_in_flight_with_a_reason(
    name: str, on_pad: float, in_flight: float
) -> None:
    core = make_core(SimParams(), 3)
    server = ParameterServer([core.sim], guard=core.param_refusal)
    assert server.set(name, on_pad, MAV_PARAM_TYPE_REAL32).refusal is None
    core.set_params(server.table(SimParams))
    lift_off(core)
    before = server.table(SimParams)
    outcome = server.set(name, in_flight, MAV_PARAM_TYPE_REAL32)
    assert outcome.refusal == f"{name} can only change before lift-off"
    assert outcome.echo is not None and outcome.echo.wire_value == pytest.approx(on_pad)
    assert server.table(SimParams) == before
    with pytest.raises(ValueError, match=f"{name} can only change before lift-off"):
        core.set_params(with_params(before, {name: in_flight}))
    assert core.sim == before
    # sensor noise and the wind may still change in flight
    assert server.set("SIM_ACC_RND", 0.1, MAV_PARAM_TYPE_REAL32).refusal is None
    assert server.set("SIM_WIND_SPD", 2.0, MAV_PARAM_TYPE_REAL32).refusal is None


# ---- the simulator's --param ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("SIM_FOO=1", "unknown simulator parameter 'SIM_FOO' (known: SIM_ACC_RND"),
        ("SIM_MASS_SCL=2", "parameter SIM_MASS_SCL = 2 is outside [0.5, 1.5]"),
        ("SIM_MASS_SCL=nan", "parameter SIM_MASS_SCL must be finite"),
        ("SIM_DAMP_SCL=x", "parameter SIM_DAMP_SCL must be a number, got 'x'"),
        ("SIM_STALL_MS=10.5", "parameter SIM_STALL_MS takes whole numbers"),
        ("SIM_SEED=4", "SIM_SEED is set by --seed"),
        ("SIM_MASS_SCL", "expected NAME=VALUE"),
    ],
)
def test_a_bad_assignment_is_refused_naming_the_parameter(text: str, words: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError) as excinfo:
        arg_types.sim_param(text)
    assert words in str(excinfo.value), excinfo.value


def test_start_values_refuse_a_repeat_and_a_wind_against_a_profile() -> None:
    assert start_values([("SIM_MASS_SCL", 0.9)], calm_start=False) == {"SIM_MASS_SCL": 0.9}
    with pytest.raises(ValueError, match="SIM_MASS_SCL is given twice"):
        start_values([("SIM_MASS_SCL", 0.9), ("SIM_MASS_SCL", 1.1)], calm_start=True)
    with pytest.raises(ValueError, match="SIM_WIND_SPD replaces the gust profile"):
        start_values([("SIM_WIND_SPD", 3.0)], calm_start=False)
    assert start_values([("SIM_WIND_SPD", 3.0)], calm_start=True) == {"SIM_WIND_SPD": 3.0}


def test_the_simulator_refuses_a_bad_param_before_it_starts(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        sim_app.main(["--port=1", "--param", "SIM_NAV_WHITE=1.5"])
    assert exc.value.code == 2
    assert "parameter SIM_NAV_WHITE = 1.5 is outside [0, 1]" in capsys.readouterr().err
    args = sim_app.build_parser().parse_args(["--gusts=S1_light", "--param=SIM_WIND_DIR=90"])
    with pytest.raises(ValueError, match="SIM_WIND_DIR replaces the gust profile"):
        sim_app.start_settings(args)


def test_the_simulator_starts_with_its_params_and_seed() -> None:
    argv = ["--seed=7", "--param=SIM_MASS_SCL=0.9", "--param=SIM_NAV_SIGMA=0.01"]
    sim, profile = sim_app.start_settings(sim_app.build_parser().parse_args(argv))
    assert sim == SimParams(mass_scale=0.9, nav_sigma_m=0.01, seed=7)
    assert profile == GustProfile.calm()
    # a steady wind set at start is the wind from the first step, as if set on the pad
    argv = ["--param=SIM_WIND_SPD=4", "--param=SIM_WIND_DIR=90"]
    sim, profile = sim_app.start_settings(sim_app.build_parser().parse_args(argv))
    assert (sim.wind_speed_mps, sim.wind_from_deg) == (4.0, 90.0)
    assert profile == steady_wind_profile(4.0, 90.0, 0.0)
