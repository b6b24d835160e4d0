"""Home anywhere on the Mars sphere: ``--home LAT,LON,ALT`` and PX4 SITL's ``PX4_HOME_*``
(sim_bridge.common.home), and how ``mars-sitl run`` hands it to both children."""

from __future__ import annotations

import pytest

from sim_bridge.common.geodesy import JEZERO_HOME, GeoPoint
from sim_bridge.common.home import (
    home_from_environment,
    home_text,
    parse_home,
    resolve_home,
)
from sitl.cli import build_parser, launch_plan, main

ZURICH = GeoPoint(47.397742, 8.545594, 488.0)
ZURICH_ENV = {"PX4_HOME_LAT": "47.397742", "PX4_HOME_LON": "8.545594", "PX4_HOME_ALT": "488"}


def test_parse_home_reads_lat_lon_alt_and_round_trips_exactly() -> None:
    assert parse_home("47.397742,8.545594,488") == ZURICH
    assert parse_home(" -4.5 , 137.4 , -4500 ") == GeoPoint(-4.5, 137.4, -4500.0)  # Gale
    odd = GeoPoint(0.1 + 0.2, -179.99999999999997, 1e-9)
    assert parse_home(home_text(odd)) == odd  # the children get the same floats, bit for bit


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("47.4,8.5", "LAT,LON,ALT (three numbers)"),
        ("47.4,8.5,488,1", "LAT,LON,ALT (three numbers)"),
        ("north,8.5,488", "latitude must be a number, got 'north'"),
        ("47.4,nan,488", "longitude must be finite"),
        ("95,8.5,488", "lat 95.0 deg is outside [-90, 90] deg"),
        ("47.4,181,488", "lon 181.0 deg is outside [-180, 180] deg"),
        ("47.4,8.5,488000", "altitude 488000 m is outside Mars's surface"),
    ],
)
def test_bad_homes_are_refused_with_one_sentence_naming_the_value(text: str, reason: str) -> None:
    with pytest.raises(ValueError) as exc:
        parse_home(text)
    assert reason in str(exc.value), exc.value


def test_the_environment_sets_each_component_as_px4_sitl_reads_them() -> None:
    assert home_from_environment({}) == JEZERO_HOME
    assert home_from_environment(ZURICH_ENV) == ZURICH
    # one variable replaces its own component only; an empty one is unset
    only_alt = home_from_environment({"PX4_HOME_ALT": "-2550", "PX4_HOME_LAT": " "})
    assert only_alt == GeoPoint(JEZERO_HOME.lat_deg, JEZERO_HOME.lon_deg, -2550.0)
    with pytest.raises(ValueError, match="PX4_HOME_LON must be a number, got 'x'"):
        home_from_environment({"PX4_HOME_LON": "x"})


def test_the_flag_wins_over_the_environment() -> None:
    assert resolve_home("-4.5,137.4,-4500", ZURICH_ENV) == GeoPoint(-4.5, 137.4, -4500.0)
    assert resolve_home(None, ZURICH_ENV) == ZURICH
    assert resolve_home(None, {}) == JEZERO_HOME


def test_run_gives_both_children_the_same_home_and_shows_it(monkeypatch) -> None:
    monkeypatch.delenv("PX4_HOME_LAT", raising=False)
    plan = launch_plan(build_parser().parse_args(["run", "--home=47.397742,8.545594,488"]))
    assert plan.home == ZURICH
    assert "--home=47.397742,8.545594,488.0" in plan.sim_args
    assert "--home=47.397742,8.545594,488.0" in plan.fcu_args
    assert "  home      47.397742,8.545594,488.0\n" in plan.banner
    default = launch_plan(build_parser().parse_args(["run"]))
    assert default.home == JEZERO_HOME and "home " not in default.banner
    for name, value in ZURICH_ENV.items():
        monkeypatch.setenv(name, value)
    assert launch_plan(build_parser().parse_args(["fly"])).home == ZURICH


@pytest.mark.parametrize(
    ("args", "env", "sentence"),
    [
        (["--home=1,2"], {}, "mars-sitl: --home: home must be LAT,LON,ALT (three numbers)"),
        ([], {"PX4_HOME_LAT": "91"}, "mars-sitl: PX4_HOME_LAT/LON/ALT lat 91.0 deg is outside"),
    ],
)
def test_a_bad_home_is_a_cli_error_before_anything_starts(
    args: list[str], env: dict[str, str], sentence: str, monkeypatch, capsys
) -> None:
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    assert main(["run", "--no-log", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(sentence) and err.count("\n") == 1, err
