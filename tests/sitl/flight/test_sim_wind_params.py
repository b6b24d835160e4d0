"""The simple wind settings and the seed as simulator parameters (SIM_WIND_*, SIM_SEED).

Unit: the steady profile built from SIM_WIND_SPD / _DIR / _TURB (meteorological direction,
ENU vectors). Core: SIM_SEED set on the ground gives the flight of a core built with that seed,
and is refused in flight. End to end: the parameters set through the FCU's routing (component
25) reach the plant, which the MCAP log's ``/sim/env/gust`` shows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, running_sitl

from logs.reader import decode_json, open_log
from sim_bridge.common.params import param_specs
from sim_bridge.environment.gust_profile import (
    GustProfile,
    GustProfileError,
    mil_low_altitude_scale_lengths,
    parse_gust_profile_json,
    resolve_gust_profile,
    steady_wind_profile,
)
from sim_bridge.environment.gusts import GustModel
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import SEED_IN_FLIGHT, SimCore
from sim_bridge.sim_params import SEED_MAX, SimParams
from sim_bridge.wire.param_server import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParameterServer,
    SetOutcome,
    decode_bytewise,
    encode_bytewise,
)

SIM_COMPONENT = 25
HOVER = ActuatorCommands(0.5, 0.5, 0.0, 0.0)
S = 4.0  # m/s
HALF_SQRT2 = math.sqrt(0.5)


# ---- the profile of the wind settings ----------------------------------------------------


@pytest.mark.parametrize(
    ("from_deg", "expected_enu_mps"),
    [
        # from north: the air moves south, -y: (-4 sin 0, -4 cos 0) = (0, -4)
        (0.0, (0.0, -S, 0.0)),
        # from east: the air moves west, -x: (-4 sin 90, -4 cos 90) = (-4, 0)
        (90.0, (-S, 0.0, 0.0)),
        # from south: the air moves north, +y: (-4 sin 180, -4 cos 180) = (0, 4)
        (180.0, (0.0, S, 0.0)),
        # from west: the air moves east, +x: (-4 sin 270, -4 cos 270) = (4, 0)
        (270.0, (S, 0.0, 0.0)),
        # from north-east: toward south-west, (-4 sin 45, -4 cos 45) = (-2.83, -2.83)
        (45.0, (-S * HALF_SQRT2, -S * HALF_SQRT2, 0.0)),
        # 360 deg is north again
        (360.0, (0.0, -S, 0.0)),
    ],
)
def test_mean_wind_blows_from_the_meteorological_direction(
    from_deg: float, expected_enu_mps: tuple[float, float, float]
) -> None:
    profile = steady_wind_profile(S, from_deg, 0.0)
    (point,) = profile.mean_wind
    assert point.t_s == 0.0
    assert point.vel_enu_mps == pytest.approx(expected_enu_mps, abs=1e-12)
    assert profile.events == () and profile.turbulence is None


def test_no_turbulence_gives_a_steady_wind() -> None:
    """TURB 0: every step of the gust model, raw and as the rotor sees it, is the mean wind."""
    model = GustModel(steady_wind_profile(5.0, 90.0, 0.0), 1 / 400, np.random.default_rng(0))
    samples = [model.wind_at(k / 400, (0.0, 0.0, 0.0)) for k in range(2000)]
    for sample in samples:
        assert sample.raw_vel_enu_mps == pytest.approx((-5.0, 0.0, 0.0), abs=1e-12)
        assert sample.vel_enu_mps == pytest.approx((-5.0, 0.0, 0.0), abs=1e-9)
        assert sample.acc_enu_mps2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_turbulence_maps_sigma_onto_the_dryden_axes() -> None:
    """TURB sigma: sigma_u = sigma_v = sigma, sigma_w = sigma / 2, MIL scale lengths at 5 m
    (36.6, 36.6, 5 m), V_ref the mean speed, or 1 m/s in calm air."""
    turb = steady_wind_profile(3.0, 0.0, 1.2).turbulence
    assert turb is not None and turb.model == "dryden"
    assert turb.sigma_uvw_mps == pytest.approx((1.2, 1.2, 0.6))
    assert turb.scale_length_uvw_m == pytest.approx(mil_low_altitude_scale_lengths(5.0))
    assert turb.scale_length_uvw_m == pytest.approx((36.6, 36.6, 5.0), abs=0.05)
    assert turb.v_ref_mps == 3.0
    calm = steady_wind_profile(0.0, 0.0, 0.5).turbulence
    assert calm is not None and calm.v_ref_mps == 1.0


def test_turbulent_wind_has_the_stated_horizontal_std() -> None:
    """The raw wind's along-wind std is sigma (200 s at 400 Hz, 3 m/s mean: T_u = 12 s, so
    about 8 correlation times: a loose bound)."""
    rate = 400
    model = GustModel(steady_wind_profile(3.0, 90.0, 1.0), 1 / rate, np.random.default_rng(4))
    raw = np.array([model.wind_at(k / rate, (0.0, 0.0, 0.0)).raw_vel_enu_mps for k in range(80000)])
    std_u = raw[:, 0].std()
    assert 0.6 < std_u < 1.4, f"std of the along-wind component {std_u:.3f} m/s, sigma 1 m/s"


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        ((-1.0, 0.0, 0.0), "wind speed: must be a non-negative number"),
        ((math.nan, 0.0, 0.0), "wind speed: must be finite"),
        ((1.0, math.inf, 0.0), "wind direction: must be finite"),
        ((1.0, 0.0, -0.5), "turbulence.sigma_uvw[0]: must be a non-negative number"),
        ((1.0, 0.0, math.nan), "turbulence.sigma_uvw[0]: must be finite"),
    ],
)
def test_bad_settings_are_refused_by_the_validator(
    args: tuple[float, float, float], fragment: str
) -> None:
    with pytest.raises(GustProfileError) as excinfo:
        steady_wind_profile(*args)
    assert fragment in str(excinfo.value)


def test_the_profile_round_trips_as_a_document() -> None:
    profile = steady_wind_profile(4.0, 90.0, 1.0)
    assert parse_gust_profile_json(profile.to_json()) == profile
    assert "4 m/s from 90 deg, turbulence 1 m/s" in profile.description


# ---- the parameter table -------------------------------------------------------------------


def test_the_table_declares_the_wind_and_seed_rows() -> None:
    rows = {s.name: s for s in param_specs(SimParams)}
    expected = {
        "SIM_WIND_SPD": (0.0, 0.0, 50.0, "m/s", False),
        "SIM_WIND_DIR": (0.0, 0.0, 360.0, "deg", False),
        "SIM_WIND_TURB": (0.0, 0.0, 20.0, "m/s", False),
        "SIM_SEED": (0.0, 0.0, float(SEED_MAX), "1", True),
    }
    for name, (default, lo, hi, unit, integer) in expected.items():
        row = rows[name]
        assert (row.default, row.minimum, row.maximum, row.unit, row.integer) == (
            default,
            lo,
            hi,
            unit,
            integer,
        ), row
    assert SEED_MAX == 2147483647


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("SIM_WIND_SPD", math.nan, "finite"),
        ("SIM_WIND_SPD", math.inf, "finite"),
        ("SIM_WIND_SPD", 50.5, "outside"),
        ("SIM_WIND_DIR", -1.0, "outside"),
        ("SIM_WIND_DIR", 361.0, "outside"),
        ("SIM_WIND_TURB", 20.5, "outside"),
        ("SIM_WIND_TURB", -0.1, "outside"),
    ],
)
def test_bad_values_are_refused_and_the_echo_keeps_the_old_value(
    name: str, value: float, words: str
) -> None:
    server = ParameterServer([SimParams()])
    outcome = server.set(name, value, MAV_PARAM_TYPE_REAL32)
    assert outcome.refusal is not None and words in outcome.refusal, outcome.refusal
    assert outcome.echo is not None and outcome.echo.wire_value == 0.0


def set_seed(server: ParameterServer, seed: int) -> SetOutcome:
    """PARAM_SET of SIM_SEED as it arrives: INT32, bytewise in the float field."""
    return server.set("SIM_SEED", encode_bytewise(seed, MAV_PARAM_TYPE_INT32), MAV_PARAM_TYPE_INT32)


def test_seed_out_of_range_is_refused() -> None:
    server = ParameterServer([SimParams()])
    outcome = set_seed(server, -1)
    assert outcome.refusal is not None and "outside" in outcome.refusal, outcome.refusal
    top = set_seed(server, SEED_MAX)
    assert top.refusal is None and server.table(SimParams).seed == SEED_MAX


# ---- SIM_SEED on the simulator core --------------------------------------------------------

NOISY = SimParams(nav_sigma_m=0.01, nav_white_m=0.001)


def make_core(seed: int, profile: GustProfile | None = None) -> SimCore:
    profile = profile or resolve_gust_profile("S1_light")  # turbulent: the seed matters
    return SimCore(VehicleParams(), NOISY, profile, 400.0, np.random.default_rng(seed))


def fly_record(core: SimCore, ground_steps: int, flight_steps: int) -> list[tuple]:
    """Observe ``ground_steps`` idle steps, then ``flight_steps`` hover steps."""
    out = []
    for k in range(ground_steps + flight_steps):
        obs = core.observe()
        nav_err = tuple(n - t for n, t in zip(obs.nav.pos_enu_m, obs.truth.pos_enu_m, strict=True))
        out.append((obs.wind, nav_err, obs.imu.accel_frd_mps2, obs.imu.gyro_frd_rad_s))
        core.advance(HOVER if k >= ground_steps else ActuatorCommands.idle())
    return out


def test_seed_set_on_the_ground_gives_the_flight_of_a_core_built_with_it() -> None:
    """Given a core started with seed 1 that waits 50 steps on the pad, when SIM_SEED = 7 is
    set, then the gusts, navigation error and IMU noise from the next step on are those of a
    core started with seed 7, through 2 s of flight."""
    reseeded = make_core(1)
    for _ in range(50):
        reseeded.observe()
        reseeded.advance(ActuatorCommands.idle())
    reseeded.reseed(7)
    after = fly_record(reseeded, 30, 800)
    fresh = fly_record(make_core(7), 30, 800)
    assert after == fresh
    other = fly_record(make_core(1), 30, 800)
    assert [w for w, *_ in other] != [w for w, *_ in fresh]  # the seed really matters
    gusts = [w.raw_vel_enu_mps for w, *_ in after]
    assert len(set(gusts[30:])) > 700, "the profile is turbulent in flight"


def test_seed_after_an_uploaded_profile_is_that_profile_from_a_fresh_start() -> None:
    """Reseeding keeps the profile in force: as a run launched with the seed and that profile."""
    core = make_core(1, GustProfile.calm())
    core.observe()
    core.set_gust_profile(steady_wind_profile(3.0, 270.0, 1.0))
    core.advance(ActuatorCommands.idle())
    core.reseed(5)
    assert fly_record(core, 0, 400) == fly_record(make_core(5, core.gust_profile), 0, 400)


def test_seed_is_refused_in_flight() -> None:
    core = make_core(3)
    server = ParameterServer([NOISY], guard=core.param_refusal)
    assert set_seed(server, 4).refusal is None
    core.reseed(4)
    for _ in range(10):
        core.advance(HOVER)  # lift-off: the flight clock runs
    outcome = set_seed(server, 9)
    assert outcome.refusal == SEED_IN_FLIGHT == "SIM_SEED can only change before lift-off"
    assert outcome.echo is not None
    assert decode_bytewise(outcome.echo.wire_value, outcome.echo.param_type) == 4.0
    assert server.table(SimParams).seed == 4
    # the wind may still change in flight
    assert server.set("SIM_WIND_SPD", 3.0, MAV_PARAM_TYPE_REAL32).refusal is None
    with pytest.raises(ValueError, match="before lift-off"):
        core.reseed(9)


# ---- end to end through the FCU's routing --------------------------------------------------


def sim_param_set(gcs: GroundStation, name: str, value: float, ptype: int) -> float:
    """PARAM_SET to the simulator (component 25) via the FCU; the value its echo carries."""
    gcs.mav.param_set_send(
        gcs.target_system, SIM_COMPONENT, name.encode(), encode_bytewise(value, ptype), ptype
    )
    echo = gcs.wait(
        "PARAM_VALUE",
        lambda m: m.param_id == name,
        timeout_s=5.0,
        what=f"the simulator's PARAM_VALUE echo of {name}",
        from_component=SIM_COMPONENT,
    )
    assert echo.param_type == ptype, echo
    return decode_bytewise(echo.param_value, echo.param_type)


def test_wind_and_seed_set_through_the_fcu_reach_the_plant(tmp_path) -> None:
    with running_sitl(speed="max", seed=5, log_dir=tmp_path) as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        gcs.wait("HEARTBEAT", timeout_s=5.0, what="the simulator's heartbeat", from_component=25)
        # SIM_SEED starts at --seed
        gcs.mav.param_request_read_send(gcs.target_system, SIM_COMPONENT, b"SIM_SEED", -1)
        start = gcs.wait(
            "PARAM_VALUE",
            lambda m: m.param_id == "SIM_SEED",
            timeout_s=5.0,
            what="the simulator's SIM_SEED",
            from_component=SIM_COMPONENT,
        )
        assert decode_bytewise(start.param_value, start.param_type) == 5.0, start

        # the direction first (still calm), then the speed: the first wind is the final one
        assert sim_param_set(gcs, "SIM_WIND_DIR", 90.0, MAV_PARAM_TYPE_REAL32) == 90.0
        gcs.wait_statustext("SIM_WIND: 0 m/s from 90 deg, turb 0 m/s")
        assert sim_param_set(gcs, "SIM_WIND_SPD", 4.0, MAV_PARAM_TYPE_REAL32) == 4.0
        gcs.wait_statustext("SIM_WIND: 4 m/s from 90 deg, turb 0 m/s")
        assert sim_param_set(gcs, "SIM_SEED", 9, MAV_PARAM_TYPE_INT32) == 9.0  # on the ground
        gcs.wait_statustext("seed 9, generators restarted")

        assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 1.5).result == 0
        gcs.wait(
            "LOCAL_POSITION_NED",
            lambda m: -m.z > 1.0,
            timeout_s=20.0,
            what="above 1 m after takeoff",
        )
        assert sim_param_set(gcs, "SIM_SEED", 11, MAV_PARAM_TYPE_INT32) == 9.0  # in flight
        gcs.wait_statustext("sim: SIM_SEED can only change before lift-off")
        gcs.close()
    assert sitl.process.returncode == 0, sitl.errors

    log = open_log(sitl.log_path)
    winds = [
        tuple(decode_json(m.data)["wind_enu_mps"])
        for m in log.iter_messages(topics=["/sim/env/gust"])
    ]
    assert winds, "no /sim/env/gust records"
    assert winds[0] == pytest.approx((0.0, 0.0, 0.0)), f"first wind {winds[0]}: calm at start"
    first_wind = next((i for i, w in enumerate(winds) if any(w)), None)
    assert first_wind is not None, f"the wind never changed: last {winds[-1]}"
    after = np.array(winds[first_wind:])
    worst = np.abs(after - (-4.0, 0.0, 0.0)).max(axis=0)
    # 4 m/s from the east (steady, no rotor-filter transient): ENU east -4 from the first step
    assert (worst < 1e-6).all(), f"after the change the wind strays {worst} from (-4, 0, 0)"
    assert len(after) > 400, f"only {len(after)} steps logged after the change"
