"""`mars-sitl simulate` as a user runs it: a real process, its output and its exit code."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from importlib.metadata import entry_points
from pathlib import Path

import pytest
from mcap.reader import make_reader

REPORT_KEYS = {
    "controller",
    "rmse_m",
    "rmse_xy_m",
    "rmse_z_m",
    "max_error_m",
    "disturbance_estimate_rel_rmse",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
    "controller_us_per_step",
    "seed",
    "gust_profile",
}
# a short flight keeps the suite fast; 2 s is enough to exercise every channel
RUN_TIMEOUT_S = 120


# Runs start in a scratch directory, so their default runs/ logs never land in the checkout.
SCRATCH = Path(tempfile.mkdtemp(prefix="mars-sitl-cli-"))


def mars_sitl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sitl.cli", *args],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
        cwd=SCRATCH,
    )


def test_console_script_is_declared() -> None:
    """The installed distribution exposes `mars-sitl` bound to the CLI's main()."""
    scripts = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    assert scripts.get("mars-sitl") == "sitl.cli:main"


@pytest.mark.parametrize("controller", ["feso", "ladrc", "pid", "pid_tuned"])
def test_simulate_writes_the_report(tmp_path: Path, controller: str) -> None:
    """Given a controller and a report path, the run exits 0, prints the one-screen report
    and writes JSON with every key the issue lists."""
    report_path = tmp_path / "report.json"
    result = mars_sitl(
        "simulate", "--controller", controller, "--duration", "2", "--report", str(report_path)
    )
    assert result.returncode == 0, result.stderr
    assert "RMSE 3D" in result.stdout and "real time" in result.stdout
    report = json.loads(report_path.read_text())
    assert report.keys() >= REPORT_KEYS
    assert report["controller"] == controller
    assert report["sim_time_s"] == pytest.approx(2.0)
    assert report["seed"] == 22  # the moderate profile's own seed is the default
    assert (report["disturbance_estimate_rel_rmse"] is None) == controller.startswith("pid")


def test_simulate_flies_a_waypoint_file_with_a_seed(tmp_path: Path) -> None:
    """Given the bundled survey trajectory, a gust file path and a seed, the run flies it."""
    profile = (
        Path(__file__).parents[3] / "sim_bridge" / "environment" / "gust_profiles" / "S1_light.json"
    )
    result = mars_sitl(
        "simulate",
        "--trajectory",
        "jezero_survey",
        "--gusts",
        str(profile),
        "--seed",
        "5",
        "--duration",
        "3",
        "--robust",
        "--report",
        str(tmp_path / "r.json"),
    )
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["seed"] == 5 and report["robust"] is True


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--gusts", "/nonexistent/gusts.json"], "gusts.json"),
        (["--trajectory", "/nonexistent/path.json"], "path.json"),
        (["--gusts", "{bad}"], "{bad}"),
    ],
)
def test_bad_input_gets_one_sentence_and_exit_2(args: list[str], words: str) -> None:
    """Given an unreadable gust or trajectory file, the CLI says so in one line on stderr,
    with no traceback, and exits 2."""
    result = mars_sitl("simulate", "--duration", "1", *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and words in lines[0], result.stderr


def test_invalid_gust_profile_names_the_field(tmp_path: Path) -> None:
    """Given a gust profile with a NaN, the message names the field."""
    bad = tmp_path / "nan.json"
    bad.write_text(
        '{"format": "mars-gust-profile", "version": 1, "frame": "ENU",'
        ' "mean_wind": [{"t": 0, "v": [NaN, 0, 0]}]}'
    )
    result = mars_sitl("simulate", "--duration", "1", "--gusts", str(bad))
    assert result.returncode == 2
    assert "mean_wind[0].v" in result.stderr, result.stderr


@pytest.mark.parametrize("args", [["--duration", "-1"], ["--seed", "x"], ["--controller", "x"]])
def test_bad_options_are_refused_by_the_parser(args: list[str]) -> None:
    result = mars_sitl("simulate", *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr


def test_simulate_writes_an_mcap_log_and_prints_its_path(tmp_path: Path) -> None:
    result = mars_sitl("simulate", "--duration", "1", "--log-dir", str(tmp_path))
    assert result.returncode == 0, result.stderr
    line = next(x for x in result.stdout.splitlines() if x.strip().startswith("log"))
    path = Path(line.split()[-1])
    assert path.parent == tmp_path and path.suffix == ".mcap"
    with path.open("rb") as stream:
        reader = make_reader(stream)
        counts: dict[str, int] = {}
        for _schema, channel, _message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    # 1 s at 400 Hz: one truth, gust, reference and loop record per step
    for topic in ("/sim/truth/state", "/sim/env/gust", "/fcu/ctrl/ref", "/fcu/ctrl/xy"):
        assert counts.get(topic) == 400, (topic, counts.get(topic))
    assert metadata["run"]["recorded_by"] == "simulate"
    assert metadata["run"]["seed"] == "22"  # S2_moderate's own seed


def test_simulate_no_log_writes_nothing(tmp_path: Path) -> None:
    result = mars_sitl("simulate", "--duration", "1", "--log-dir", str(tmp_path), "--no-log")
    assert result.returncode == 0, result.stderr
    assert list(tmp_path.iterdir()) == []
