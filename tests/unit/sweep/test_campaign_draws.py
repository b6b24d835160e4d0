"""Campaign draws and what each transport flies them with (pure: no cluster, no process).

The draws of a campaign are pinned: a key added later (``nav_white_sigma_m``) is drawn after
the others, so a campaign without it draws exactly what it drew before. Over ``udp`` the draw's
model errors and navigation error become the simulator's parameters, and they mean what the
in-process runner flies: the same true plant, the same forming filter, the same white noise.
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
    ROWS_NAME,
    ResultsFile,
    parse_rows,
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


def campaign_doc(**ranges: object) -> dict:
    return {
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


def test_an_older_rows_file_is_read_and_resumed_in_its_own_layout(tmp_path: Path) -> None:
    """A folder written before the white-noise column: its rows read as 0.0 white noise (its
    campaign could not draw any), and the rows appended on resume keep its layout."""
    campaign = parse(campaign_doc())
    rows = [
        run_row(draw_run(campaign, i), "feso", "inprocess", {"status": "ok"}, "r") for i in (0, 1)
    ]
    with ResultsFile(tmp_path / "new", campaign) as results:
        for row in rows:
            results.append(row)
    new_text = (tmp_path / "new" / ROWS_NAME).read_text().splitlines(keepends=True)
    old = tmp_path / "old"
    old.mkdir()
    (old / "campaign.json").write_text(campaign.source)
    drop = FIELDS.index("nav_white_sigma_m")
    old_lines = [
        ",".join(c for j, c in enumerate(line.split(",")) if j != drop) for line in new_text
    ]
    (old / ROWS_NAME).write_text("".join(old_lines[:2]))  # the header and the first row
    with ResultsFile(old, campaign) as results:
        assert results.rows == rows[:1]
        results.append(rows[1])
    text = (old / ROWS_NAME).read_text()
    assert text.splitlines()[0].split(",") == list(FIELDS_BEFORE_NAV_WHITE)
    assert text == "".join(old_lines)
    assert parse_rows(text, "rows") == rows
