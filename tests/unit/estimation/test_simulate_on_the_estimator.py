"""``simulate --nav ekf``: the in-process flight on the simulator's sensors and the FCU's
estimator (sitl.onboard_navigation)."""

from __future__ import annotations

import dataclasses
import functools
import math

from sitl.cli import build_parser, simulate_config
from sitl.simulation import SimulationReport, simulate

DURATION_S = 20.0


@functools.lru_cache(maxsize=2)
def flight(nav: str) -> SimulationReport:
    args = build_parser().parse_args(
        ["simulate", "--no-log", f"--nav={nav}", f"--duration={DURATION_S:g}"]
    )
    return simulate(simulate_config(args))


def test_the_figure_eight_flies_on_the_estimator_and_its_errors_are_separated():
    report = flight("ekf")
    assert report.nav == "ekf" and not report.diverged and report.steps == 8000
    # the truth's error is the estimate's plus the control's: each at most their sum
    assert report.rmse_m <= report.nav_rmse_m + report.control_rmse_m + 1e-12
    # the estimate's error is the odometry's drift, a 1 cm/sqrt(s) random walk per axis
    # (SIM_VIO_PRW): 3 sigma of the 3-D walk after 20 s is 3 * 0.01 * sqrt(3 * 20) = 0.23 m,
    # and the RMS over the flight is below its end value
    assert report.nav_rmse_m < 3 * 0.01 * math.sqrt(3 * DURATION_S), report.nav_rmse_m
    assert report.control_rmse_m > 0.0


def test_the_ideal_path_reports_no_navigation_error():
    report = flight("ideal")
    assert report.nav == "ideal" and report.nav_rmse_m == 0.0
    # the same errors summed by another accumulator: equal to the last bits of a double
    assert math.isclose(report.control_rmse_m, report.rmse_m, rel_tol=1e-12)


def test_same_seed_same_flight_on_the_estimator():
    again = simulate(
        simulate_config(
            build_parser().parse_args(
                ["simulate", "--no-log", "--nav=ekf", f"--duration={DURATION_S:g}"]
            )
        )
    )
    first = flight("ekf")
    fields = ("rmse_m", "nav_rmse_m", "control_rmse_m", "max_error_m", "steps")
    assert [getattr(again, f) for f in fields] == [getattr(first, f) for f in fields]


def test_the_ekf_path_refuses_the_ideal_paths_error_fields():
    config = simulate_config(build_parser().parse_args(["simulate", "--no-log", "--nav=ekf"]))
    try:
        dataclasses.replace(config, nav_sigma_m=0.01)
    except ValueError as exc:
        assert "ideal" in str(exc)
    else:
        raise AssertionError("nav_sigma_m was accepted with nav ekf")
