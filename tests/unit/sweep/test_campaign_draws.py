"""Campaign draws and what each transport flies them with (pure: no cluster, no process).

The draws of a campaign are pinned: a key added later (``nav_white_sigma_m``, the sensor keys)
is drawn after the others, so a campaign without it draws exactly what it drew before. Over
``udp`` the draw's model errors, navigation error and sensor models become the simulator's
parameters, and they mean what the in-process runner flies: the same true plant, the same
forming filter, the same white noise, the same sensor rows.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.common.params import param_specs, with_params
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.plant.vehicle import VehicleParams, model_error_plant
from sim_bridge.sensors.navigation import ROBUST_BANDWIDTH_RAD_S
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SimParams
from sitl import simulation
from sitl.cli import build_parser
from sitl.sweep.campaign import (
    RANGE_KEYS,
    SENSOR_KEYS,
    SENSOR_SPECS,
    CampaignError,
    GustDraw,
    RunDraw,
    draw_run,
    flight_config,
    load_campaign,
    parse_campaign,
)
from sitl.sweep.results import (
    FIELDS,
    FIELDS_BEFORE_NAV_WHITE,
    FIELDS_BEFORE_SENSORS,
    ROWS_NAME,
    ResultsFile,
    header_line,
    parse_rows,
    row_line,
    run_row,
)
from sitl.sweep.runner import UDP_SIM_PARAMS, udp_fly_args, udp_sim_params

# draw 7 of the bundled campaign as it was drawn before nav_white_sigma_m existed
BUNDLED_DRAW_7 = RunDraw(
    index=7,
    seed=926762729,
    wind_speed_mps=6.068410386950436,
    wind_from_deg=2.123585690800298,
    turbulence_sigma_mps=1.7304652548660633,
    mass_scale=1.006687860974235,
    damping_scale=0.791768004920467,
    nav_sigma_m=0.0043841735316007885,
    gusts=(
        GustDraw(
            t0_s=16.752802000885435,
            amp_mps=6.0142227041989,
            toward_deg=269.8949672292154,
            length_s=2.951949692983188,
        ),
    ),
)


def campaign_doc(nav: str | None = None, **ranges: object) -> dict:
    doc = {
        "format": "mars-sweep-campaign",
        "version": 1,
        "name": "unit",
        "trajectory": "figure8",
        "duration_s": 2.0,
        "controllers": ["feso"],
        "draws": 10,
        "seed": 11,
        "ranges": {
            "wind_speed_mps": [0.0, 5.0],
            "turbulence_sigma_mps": [0.3, 1.0],
            "gust_events": [0, 2],
            "mass_scale": [0.95, 1.05],
            "damping_scale": [0.7, 1.5],
            "nav_sigma_m": [0.0, 0.01],
            **ranges,
        },
    }
    if nav is not None:
        doc["nav"] = nav
    return doc


# the sensor ranges of an estimator campaign: each row's default within them
SENSOR_RANGES = {
    "vio_pos_sigma_m": [0.01, 0.03],
    "vio_vel_sigma_mps": [0.01, 0.05],
    "vio_pos_walk": [0.005, 0.02],
    "vio_yaw_walk": [0.0005, 0.002],
    "range_noise_m": [0.01, 0.04],
    "accel_noise_mps2": [0.025, 0.06],
    "gyro_noise_rad_s": [0.002, 0.007],
    "accel_bias_mps2": [0.0, 0.39],
    "accel_bias_walk": [0.0, 4e-4],
    "gyro_bias_rad_s": [0.0, 0.052],
    "gyro_bias_walk": [0.0, 2e-5],
}


def ekf_doc(**ranges: object) -> dict:
    return campaign_doc("ekf", **{"nav_sigma_m": 0.0, **SENSOR_RANGES, **ranges})


def parse(doc: dict):
    return parse_campaign(json.dumps(doc), "unit.json")


# ---- draws ----------------------------------------------------------------------------------


def test_the_bundled_campaign_draws_what_it_always_drew() -> None:
    """The bundled campaign gained a white-noise range: its draw comes after every other key,
    so every value drawn before is the same (numpy's Generator draws the same doubles on any
    machine) and the new one lies in its range."""
    drawn = draw_run(load_campaign("controllers_default_mission"), 7)
    assert dataclasses.replace(drawn, nav_white_sigma_m=0.0) == BUNDLED_DRAW_7
    assert BUNDLED_DRAW_7.nav_white_sigma_m == 0.0
    assert 0.0 <= drawn.nav_white_sigma_m <= 0.005


def test_the_white_noise_key_is_drawn_after_the_others_and_changes_nothing_else() -> None:
    without, with_white = parse(campaign_doc()), parse(campaign_doc(nav_white_sigma_m=[0, 0.005]))
    whites = []
    for i in range(10):
        old, new = draw_run(without, i), draw_run(with_white, i)
        assert dataclasses.replace(new, nav_white_sigma_m=0.0) == old, i
        assert 0.0 <= new.nav_white_sigma_m <= 0.005
        whites.append(new.nav_white_sigma_m)
    assert len(set(whites)) == 10, whites
    fixed = draw_run(parse(campaign_doc(nav_white_sigma_m=0.002)), 3)
    assert fixed.nav_white_sigma_m == 0.002
    assert RunDraw.from_dict(fixed.to_dict()) == fixed


@pytest.mark.parametrize(
    ("value", "words"),
    [
        ([-0.1, 0.01], "ranges.nav_white_sigma_m: must be in [0, 1], got -0.1"),
        ([0.02, 0.01], "ranges.nav_white_sigma_m: low 0.02 is above high 0.01"),
        (1.5, "ranges.nav_white_sigma_m: must be in [0, 1], got 1.5"),
        ("x", "ranges.nav_white_sigma_m: must be a number"),
    ],
)
def test_a_bad_white_noise_range_is_refused_naming_the_key(value: object, words: str) -> None:
    with pytest.raises(CampaignError) as excinfo:
        parse(campaign_doc(nav_white_sigma_m=value))
    assert "unit.json" in str(excinfo.value) and words in str(excinfo.value), excinfo.value


# ---- what each transport flies --------------------------------------------------------------

DRAW = dataclasses.replace(
    BUNDLED_DRAW_7, mass_scale=0.9, damping_scale=1.4, nav_sigma_m=0.01, nav_white_sigma_m=0.002
)


def test_in_process_flies_the_white_noise_as_fix_noise_on_every_step() -> None:
    config = flight_config(parse(campaign_doc()), DRAW, "feso")
    assert (config.mass_scale, config.damping_scale) == (0.9, 1.4)
    assert config.nav_sigma_m == 0.01
    noise = config.measurement_noise()
    assert noise.pos_sigma_m == 0.002 and noise.vel_sigma_mps == 0.0
    assert noise.update_rate_hz is None and noise.latency_s == 0.0  # a fix every step


def test_udp_hands_the_draw_to_the_simulator_as_the_in_process_experiment() -> None:
    """The simulator built from the udp parameters has the in-process true plant, the
    in-process forming filter (its corner, its sigma) and the in-process white noise."""
    values = udp_sim_params(DRAW)
    assert values == {
        "SIM_MASS_SCL": 0.9,
        "SIM_DAMP_SCL": 1.4,
        "SIM_NAV_SIGMA": 0.01,
        "SIM_NAV_WHITE": 0.002,
        "SIM_NAV_BW": ROBUST_BANDWIDTH_RAD_S,
    }
    sim = with_params(SimParams(), values)
    core = SimCore(VehicleParams(), sim, GustProfile.calm(), 400.0, np.random.default_rng(0))
    assert core.plant.params == model_error_plant(VehicleParams(), 0.9, 1.4)
    config = flight_config(parse(campaign_doc()), DRAW, "feso")
    in_process = simulation._navigation(config, 1 / 400, np.random.default_rng(0))
    nav = core.navigation
    assert (nav.sigma_m, nav.bandwidth_rad_s) == (in_process.sigma_m, in_process.bandwidth_rad_s)
    assert nav.white_sigma_m == config.nav_pos_noise_sigma_m == 0.002


def test_a_nominal_draw_starts_the_simulator_as_before() -> None:
    nominal = dataclasses.replace(
        DRAW, mass_scale=1.0, damping_scale=1.0, nav_sigma_m=0.0, nav_white_sigma_m=0.0
    )
    assert udp_sim_params(nominal) == {}
    campaign = parse(campaign_doc())
    args = udp_fly_args(campaign, nominal, "pid", Path("/g.json"))
    assert args == [
        "fly",
        "--gusts=/g.json",
        "--controller=pid",
        "--nav=ideal",  # fly's own default is the estimator
        f"--seed={DRAW.seed}",
        "--rate=400",
    ]


def test_the_udp_command_line_is_exact_and_accepted_by_mars_sitl_fly() -> None:
    campaign = parse(campaign_doc())
    draw = dataclasses.replace(DRAW, mass_scale=BUNDLED_DRAW_7.mass_scale)
    args = udp_fly_args(campaign, draw, "feso", Path("/g.json"))
    assert f"--sim-param=SIM_MASS_SCL={BUNDLED_DRAW_7.mass_scale!r}" in args
    parsed = build_parser().parse_args(args)
    assert dict(parsed.sim_param)["SIM_MASS_SCL"] == BUNDLED_DRAW_7.mass_scale  # bit for bit
    assert dict(parsed.sim_param)["SIM_NAV_BW"] == ROBUST_BANDWIDTH_RAD_S


def test_every_campaign_range_the_simulator_takes_fits_its_parameter() -> None:
    rows = {spec.name: spec for spec in param_specs(SimParams)}
    for field, name in UDP_SIM_PARAMS:
        _, low, high, _ = RANGE_KEYS[field]
        assert rows[name].minimum <= low and high <= rows[name].maximum, (field, name)


# ---- results --------------------------------------------------------------------------------


def test_rows_carry_the_white_noise_and_read_back_bit_for_bit(tmp_path: Path) -> None:
    campaign = parse(campaign_doc(nav_white_sigma_m=[0, 0.005]))
    draw = draw_run(campaign, 4)
    row = run_row(draw, "feso", "udp", {"status": "ok", "rmse_m": 0.01}, "refly")
    with ResultsFile(tmp_path, campaign) as results:
        results.append(row)
    text = (tmp_path / ROWS_NAME).read_text()
    assert text.splitlines()[0].split(",") == list(FIELDS)
    assert parse_rows(text, "rows") == [row]
    assert row.nav_white_sigma_m == draw.nav_white_sigma_m > 0.0


@pytest.mark.parametrize(
    "layout",
    [FIELDS_BEFORE_SENSORS, FIELDS_BEFORE_NAV_WHITE],
    ids=["before_sensors", "before_nav_white"],
)
def test_an_older_rows_file_is_read_and_resumed_in_its_own_layout(
    layout: tuple[str, ...], tmp_path: Path
) -> None:
    """A folder written before some columns existed: its rows read as what its campaign could
    draw (no white noise, ideal navigation, the sensor rows' defaults) and no split figures,
    and the rows appended on resume keep its layout."""
    campaign = parse(campaign_doc())
    rows = [
        run_row(draw_run(campaign, i), "feso", "inprocess", {"status": "ok"}, "r") for i in (0, 1)
    ]
    old_text = header_line(layout) + "".join(row_line(row, layout) for row in rows)
    (tmp_path / "campaign.json").write_text(campaign.source)
    (tmp_path / ROWS_NAME).write_text("".join(old_text.splitlines(keepends=True)[:2]))
    with ResultsFile(tmp_path, campaign) as results:
        assert results.rows == rows[:1]
        results.append(rows[1])
    text = (tmp_path / ROWS_NAME).read_text()
    assert text.splitlines()[0].split(",") == list(layout)
    assert text == old_text
    assert parse_rows(text, "rows") == rows


def test_an_older_layout_refuses_a_row_it_cannot_hold_and_leaves_out_the_split_figures() -> None:
    campaign = parse(ekf_doc())
    row = run_row(
        draw_run(campaign, 0), "feso", "inprocess", {"status": "ok", "nav_rmse_m": 0.01}, "r"
    )
    with pytest.raises(ValueError, match="no column vio_pos_sigma_m"):
        row_line(row, FIELDS_BEFORE_SENSORS)
    ideal = run_row(
        draw_run(parse(campaign_doc()), 0),
        "feso",
        "inprocess",
        {"status": "ok", "nav_rmse_m": 0.01},
        "r",
    )
    assert "0.01" not in row_line(ideal, FIELDS_BEFORE_SENSORS)


# ---- the sensor models of an estimator campaign ---------------------------------------------


def test_the_sensor_keys_are_drawn_after_the_others_within_their_ranges() -> None:
    """An estimator campaign draws the sensor rows last: every other value is what the same
    campaign draws without them, each sensor value lies in its range, and draws differ."""
    plain, drawn = parse(campaign_doc("ekf", nav_sigma_m=0.0)), parse(ekf_doc())
    seen = []
    for i in range(10):
        old, new = draw_run(plain, i), draw_run(drawn, i)
        assert old.sensors == tuple((key, SENSOR_SPECS[key].default) for key in SENSOR_KEYS)
        assert dataclasses.replace(new, sensors=old.sensors) == old, i
        for key, value in new.sensors:
            low, high = SENSOR_RANGES[key]
            assert low <= value <= high, (i, key, value)
        seen.append(new.sensors)
        assert RunDraw.from_dict(new.to_dict()) == new
    assert len(set(seen)) == 10


def test_the_sensor_keys_fly_as_the_estimators_sensors_in_process_and_over_udp() -> None:
    campaign = parse(ekf_doc())
    draw = draw_run(campaign, 2)
    config = flight_config(campaign, draw, "ladrc")
    assert config.nav == "ekf" and config.sensors == draw.sensor_params()
    assert config.sensors is not None
    for key, value in draw.sensors:
        assert getattr(config.sensors, key) == value, key
    assert config.nav_sigma_m == 0.0 and config.nav_pos_noise_sigma_m == 0.0
    values = udp_sim_params(draw)
    names = {SENSOR_SPECS[key].name for key in SENSOR_KEYS}
    assert names <= set(values)
    sensors = {name: value for name, value in values.items() if name in names}
    assert with_params(SimParams(), sensors) == config.sensors  # the SIM_* rows, bit for bit
    args = udp_fly_args(campaign, draw, "ladrc", Path("/g.json"))
    assert "--nav=ekf" in args
    parsed = build_parser().parse_args(args)
    assert parsed.nav == "ekf" and dict(parsed.sim_param) == values


def test_every_sensor_key_is_a_simulator_row_with_its_bounds() -> None:
    rows = {spec.field: spec for spec in param_specs(SimParams)}
    for key in SENSOR_KEYS:
        default, low, high, _ = RANGE_KEYS[key]
        assert (default, low, high) == (rows[key].default, rows[key].minimum, rows[key].maximum)


@pytest.mark.parametrize(
    ("doc", "words"),
    [
        (ekf_doc(nav_sigma_m=[0.0, 0.01]), "ranges.nav_sigma_m: is the ideal navigation's error"),
        (ekf_doc(nav_white_sigma_m=0.001), "ranges.nav_white_sigma_m: is the ideal navigation"),
        (campaign_doc(range_noise_m=[0.01, 0.04]), "ranges.range_noise_m: draws a sensor model"),
        (campaign_doc("kalman"), "nav: must be one of ekf, ideal"),
        (ekf_doc(gyro_bias_rad_s=[0.0, 0.3]), "ranges.gyro_bias_rad_s: must be in [0, 0.2]"),
    ],
    ids=["nav_sigma_with_ekf", "white_with_ekf", "sensor_without_ekf", "bad_nav", "out_of_row"],
)
def test_a_campaign_mixing_the_navigation_paths_is_refused(doc: dict, words: str) -> None:
    with pytest.raises(CampaignError) as excinfo:
        parse(doc)
    assert "unit.json" in str(excinfo.value) and words in str(excinfo.value), excinfo.value
