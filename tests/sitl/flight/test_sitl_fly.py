"""``mars-sitl fly``, the main job, as a user runs it: a real process, real SITL children, the
ground station over real UDP, the report, the MCAP log and its plot.

Each controller flies the bundled default mission (the Jezero survey) under the bundled
moderate gust profile once per module, the same way (same seed, same mission, same profile
uploaded over MAVLink FTP); the tests read what those runs printed and wrote.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import orjson
import pytest
from sitl_harness import SitlPorts
from test_sitl_logging import read_all

from gcs.fly import DEFAULT_MISSION_PATH, flown_items
from gcs.mission_files import load_mission_file
from sitl.simulation import SimulationReport

FLY_TIMEOUT_S = 240.0  # the ~75 s mission runs at ~5x real time; 4x margin for a loaded CI box
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# The default mission's waypoint legs in S2 track to about a centimetre with FESO (the
# figure-eight gives 2.8 mm RMSE); take-off and landing transients add more. 5 cm is a bound
# that only a broken controller or a reference/truth mismatch in time would exceed. On the
# onboard estimator (the default) it bounds the control error (estimate against reference):
# the truth's error adds the estimator's, the visual odometry's drift (test_sitl_navigation).
FESO_RMSE_BOUND_M = 0.05


@dataclass(frozen=True)
class FlyRun:
    returncode: int
    stdout: str
    stderr: str
    report: dict
    log_dir: Path


def fly(tmp: Path, controller: str, *extra: str) -> FlyRun:
    ports = SitlPorts.free()
    report_path = tmp / f"{controller}.json"
    cmd = [
        sys.executable,
        "-m",
        "sitl.cli",
        "fly",
        *extra,
        f"--controller={controller}",
        f"--log-dir={tmp / controller}",
        f"--report={report_path}",
        f"--sim-port={ports.sim}",
        f"--gcs-bind-port={ports.gcs_bind}",
        f"--api-bind-port={ports.api_bind}",
        f"--gcs-port={ports.gcs_remote}",
        f"--api-port={ports.api_remote}",
    ]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=FLY_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(
            f"mars-sitl fly --controller {controller} did not finish in {FLY_TIMEOUT_S:g} s; "
            f"it printed {exc.stdout!r}"
        ) from None
    report = json.loads(report_path.read_text()) if report_path.exists() else {}
    return FlyRun(done.returncode, done.stdout, done.stderr, report, tmp / controller)


@pytest.fixture(scope="module")
def runs(default_fly) -> dict[str, FlyRun]:
    """The session's default flights (conftest.default_fly), shared with other modules."""
    return {controller: default_fly(controller) for controller in ("feso", "ladrc", "pid")}


@pytest.mark.slow
def test_fly_with_no_arguments_flies_the_default_mission_and_lands(
    runs: dict[str, FlyRun],
) -> None:
    run = runs["feso"]
    assert run.returncode == 0, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}"
    report = run.report
    expected_items = len(flown_items(load_mission_file(DEFAULT_MISSION_PATH)))
    assert expected_items >= 6  # take-off, waypoints, a loiter and a landing
    assert report["mission_items_total"] == expected_items
    assert report["mission_items_reached"] == expected_items, run.stdout
    assert report["landed"] is True
    simulate_keys = {f.name for f in dataclasses.fields(SimulationReport)}
    extra = {"mission_items_total", "mission_items_reached", "landed", "log_path", "plot_path"}
    assert simulate_keys | extra <= report.keys(), sorted(simulate_keys | extra - report.keys())
    assert report["gust_profile"] == "S2_moderate"
    assert report["diverged"] is False
    assert report["nav"] == "ekf" and report["nav_source"] == "estimator"
    assert 0 < report["control_rmse_m"] < FESO_RMSE_BOUND_M, report["control_rmse_m"]
    assert report["rmse_m"] <= report["nav_rmse_m"] + report["control_rmse_m"]
    assert report["max_error_m"] >= report["rmse_m"]
    # the figures cover the flight: the FCU flew a reference for (nearly) the whole mission
    assert report["sim_time_s"] > 40.0, report["sim_time_s"]
    assert report["steps"] == round(report["sim_time_s"] * report["rate_hz"])
    log_path, plot_path = Path(report["log_path"]), Path(report["plot_path"])
    assert log_path.parent == run.log_dir and log_path.suffix == ".mcap"
    assert plot_path.read_bytes()[:8] == PNG_MAGIC
    # what the operator sees: the report, with the same numbers
    assert "mars-sitl fly: feso on gusts 'S2_moderate'" in run.stdout
    assert f"{expected_items}/{expected_items} items reached, landed" in run.stdout
    assert f"{1e3 * report['rmse_m']:9.2f} mm" in run.stdout


@pytest.mark.slow
def test_the_uploaded_gust_profile_is_the_wind_the_simulator_blew(
    runs: dict[str, FlyRun],
) -> None:
    """The profile travels over MAVLink FTP; the log shows it applied before lift-off and
    the simulator's wind is non-zero only from then on (the simulator started calm)."""
    report = runs["feso"].report
    by_topic, _, _, _ = read_all(Path(report["log_path"]))
    texts = [orjson.loads(d)["message"] for _, d in by_topic["/log"]]
    applied = [t for t in texts if "gust profile S2_moderate.json applied" in t]
    assert applied, texts
    winds = [orjson.loads(d)["wind_raw_enu_mps"] for _, d in by_topic["/sim/env/gust"]]
    assert winds[0] == [0.0, 0.0, 0.0], winds[0]  # calm until the upload
    strongest = max(sum(c * c for c in w) ** 0.5 for w in winds)
    # S2_moderate blows a mean of several m/s: a calm flight would stay at 0
    assert strongest > 2.0, strongest


@pytest.mark.slow
def test_feso_tracks_the_default_mission_better_than_ladrc_and_pid(
    runs: dict[str, FlyRun],
) -> None:
    # the control error: what the controllers do with the same estimate (the same seed gives
    # the same sensor draws); the truth's error is dominated by the odometry's drift
    rmse = {name: run.report.get("control_rmse_m") for name, run in runs.items()}
    for name, run in runs.items():
        assert run.report.get("mission_items_reached") == run.report.get("mission_items_total"), (
            f"{name}: {run.stdout}\n{run.stderr}"
        )
    assert rmse["feso"] < rmse["ladrc"], rmse
    assert rmse["feso"] < rmse["pid"], rmse


@pytest.mark.slow
def test_the_report_measures_the_lift_off_in_the_side_wind(runs: dict[str, FlyRun]) -> None:
    """The default mission lifts off from its pad into the S2 side wind: the report's lift-off
    figure is the horizontal error of the first 5 s after lift-off. The wind moves every
    vehicle off its reference there (more than a millimetre), and the figure, a part of the
    flight, is never above the flight's own maximum error."""
    for name, run in runs.items():
        liftoff, worst = run.report.get("liftoff_max_error_m"), run.report.get("max_error_m")
        assert isinstance(liftoff, float) and isinstance(worst, float), (name, run.report)
        assert 0.001 < liftoff <= worst, f"{name}: lift-off {liftoff} m, max error {worst} m"
        assert "lift-off error" in run.stdout, run.stdout[-800:]


def test_an_invalid_mission_is_refused_before_anything_starts(tmp_path: Path) -> None:
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t18.4\t77.4\t0\t1\n1\t0\t3\t16\t0\n")
    done = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "fly", str(bad), f"--log-dir={tmp_path}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done
    assert "bad.waypoints" in done.stderr and "line 3" in done.stderr, done.stderr
    assert "mars-sitl: vehicle" not in done.stdout  # nothing was started
    assert not list(tmp_path.glob("*.mcap"))
