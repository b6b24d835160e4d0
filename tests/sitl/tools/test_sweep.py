"""``mars-sitl sweep``: campaigns on a real Dask LocalCluster, real worker processes, no mocks.

One cluster of 2 worker processes serves the whole file (a module fixture); the CLI tests reach
it with ``--scheduler`` so no second cluster is started. The campaign is 3 controllers x 20
draws of 2.5 s of figure-eight at 400 Hz: about 0.1 s of CPU per flight, so the 60 flights of
one campaign take a few seconds on 2 cores and the file stays within its 60 s budget.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from sitl_harness import HOP_PLAN, mars_sitl_command
from test_sim_ground_params import flown_plant

from sim_bridge.wire.ports import free_udp_ports
from sitl import simulation
from sitl.cli import main
from sitl.sweep.campaign import SENSOR_KEYS, CampaignError, draw_run, load_campaign, run_id
from sitl.sweep.cli import SUMMARY_PLOT, write_summary
from sitl.sweep.results import ROWS_NAME, ResultsFile, RunRow, parse_rows
from sitl.sweep.runner import dask_client, fly_task, run_campaign, task_spec

pytestmark = pytest.mark.timeout(120)

WORKERS = 2
DRAWS = 20
CONTROLLERS = ["feso", "ladrc", "pid"]
RUNS = DRAWS * len(CONTROLLERS)
KILL_AFTER_ROWS = 12  # a fifth of the runs: rows exist, and most tasks are still to come
RESTART_TIMEOUT_S = 60.0  # the nanny restarts the killed worker (imports numpy/scipy again)


def campaign_doc(seed: int) -> dict:
    return {
        "format": "mars-sweep-campaign",
        "version": 1,
        "name": "test_figure8",
        "trajectory": "figure8",
        "duration_s": 2.5,
        "controllers": CONTROLLERS,
        "draws": DRAWS,
        "seed": seed,
        "ranges": {
            "wind_speed_mps": [0.0, 7.0],
            "wind_from_deg": [0.0, 360.0],
            "turbulence_sigma_mps": [0.3, 2.0],
            "gust_events": [0, 2],
            "gust_amp_mps": [2.0, 7.0],
            "gust_length_s": [0.5, 1.5],
            "mass_scale": [0.95, 1.05],
            "damping_scale": [0.7, 1.5],
            "nav_sigma_m": [0.0, 0.01],
        },
    }


def write_campaign(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture(scope="module")
def client():
    with dask_client(WORKERS, None) as c:
        yield c


def fly(campaign_file: Path, out: Path, client, **kwargs) -> tuple[ResultsFile, int]:
    campaign = load_campaign(campaign_file)
    with ResultsFile(out, campaign) as results:
        outcome = run_campaign(campaign, results, client, **kwargs)
    return results, outcome.submitted


def table_of(out: Path) -> str:
    """The summary table with the results folder's own path taken out (it names the run)."""
    campaign = load_campaign(out / "campaign.json")
    rows = parse_rows((out / ROWS_NAME).read_text(), "rows")
    return write_summary(out, campaign, rows).replace(str(out), "DIR")


def run_ids_in_file(out: Path) -> list[str]:
    return [r.run_id for r in parse_rows((out / ROWS_NAME).read_text(), "rows")]


@pytest.fixture(scope="module")
def first(tmp_path_factory, client) -> Path:
    """The campaign of seed 7, flown once on the cluster."""
    root = tmp_path_factory.mktemp("sweep")
    file = write_campaign(root / "campaign7.json", campaign_doc(7))
    out = root / "out"
    wall0 = time.perf_counter()
    _, submitted = fly(file, out, client)
    print(f"60-run campaign on {WORKERS} workers: {time.perf_counter() - wall0:.1f} s wall")
    assert submitted == RUNS
    return out


def test_campaign_writes_every_row_once_with_table_and_plot(first: Path) -> None:
    ids = run_ids_in_file(first)
    want = {run_id(i, c) for i in range(DRAWS) for c in CONTROLLERS}
    assert len(ids) == RUNS and set(ids) == want, f"{len(ids)} rows, missing {want - set(ids)}"
    table = table_of(first)
    for c in CONTROLLERS:
        assert f"| {c} " in table, table
    assert "mars-sitl simulate --campaign DIR/campaign.json --run" in table
    png = (first / SUMMARY_PLOT).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000, f"{len(png)} bytes of PNG"
    rows = parse_rows((first / ROWS_NAME).read_text(), "rows")
    assert all(r.status in ("ok", "diverged") for r in rows), [r.reason for r in rows]


def test_rerun_skips_every_finished_run(first: Path, client, tmp_path: Path) -> None:
    before = (first / ROWS_NAME).read_bytes()
    file = write_campaign(tmp_path / "campaign7.json", campaign_doc(7))
    _, submitted = fly(file, first, client)
    assert submitted == 0
    assert (first / ROWS_NAME).read_bytes() == before


def test_killed_worker_loses_no_result_and_same_seed_gives_same_table(
    first: Path, client, tmp_path: Path
) -> None:
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    killed: list[int] = []

    def kill_once(row: RunRow) -> None:
        if not killed and len(run_ids_in_file(out)) >= KILL_AFTER_ROWS:
            os.kill(victim, signal.SIGKILL)
            killed.append(len(run_ids_in_file(out)))

    file = write_campaign(tmp_path / "campaign7.json", campaign_doc(7))
    out = tmp_path / "out"
    _, submitted = fly(file, out, client, on_row=kill_once)
    assert killed, "the worker was never killed: the campaign ended before its 12th row"
    ids = run_ids_in_file(out)
    assert submitted == RUNS and len(ids) == RUNS == len(set(ids)), f"{len(ids)} rows"
    # the disturbance arrived: the victim is gone and the nanny has started a new process
    client.wait_for_workers(WORKERS, timeout=RESTART_TIMEOUT_S)
    assert victim not in client.run(os.getpid).values(), f"worker {victim} still alive"
    assert table_of(out) == table_of(first)


def test_different_seed_gives_a_different_table(first: Path, client, tmp_path: Path) -> None:
    file = write_campaign(tmp_path / "campaign8.json", campaign_doc(8))
    fly(file, tmp_path / "out", client)
    assert table_of(tmp_path / "out") != table_of(first)


def test_draws_depend_only_on_seed_and_index(tmp_path: Path) -> None:
    campaign = load_campaign(write_campaign(tmp_path / "c.json", campaign_doc(7)))
    assert [draw_run(campaign, i) for i in (5, 3)] == [draw_run(campaign, i) for i in (5, 3)]
    assert draw_run(campaign, 5) != draw_run(campaign, 6)
    for i in range(DRAWS):
        d = draw_run(campaign, i)
        assert 0.95 <= d.mass_scale <= 1.05 and 0.7 <= d.damping_scale <= 1.5, d
        assert len(d.gusts) <= 2 and all(0.0 <= g.t0_s <= 2.5 for g in d.gusts), d


def test_refly_command_reproduces_the_row(first: Path, tmp_path: Path, capsys) -> None:
    rows = parse_rows((first / ROWS_NAME).read_text(), "rows")
    row = max((r for r in rows if r.status == "ok"), key=lambda r: r.rmse_m or 0.0)
    report = tmp_path / "report.json"
    argv = [*row.refly.split()[1:], "--no-log", f"--report={report}"]
    assert main(argv) == 0
    got = json.loads(report.read_text())
    assert (got["rmse_m"], got["max_error_m"]) == (row.rmse_m, row.max_error_m), row.run_id


def test_cli_resumes_a_torn_folder_and_reprints_the_summary(
    first: Path, client, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "campaign.json").write_text((first / "campaign.json").read_text())
    # the rows as this folder had written them: their re-fly commands name its campaign.json
    lines = (first / ROWS_NAME).read_text().replace(str(first), str(out))
    lines = lines.splitlines(keepends=True)
    keep = 1 + RUNS - 10  # the header and 50 rows, then half of a row: a killed campaign
    (out / ROWS_NAME).write_text("".join(lines[:keep]) + lines[keep][: len(lines[keep]) // 2])
    file = write_campaign(tmp_path / "campaign7.json", campaign_doc(7))
    address = client.scheduler.address
    assert main(["sweep", str(file), "--scheduler", address, "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "60/60 runs done (10 flown now, 50 resumed)" in printed.err, printed.err
    ids = run_ids_in_file(out)
    assert len(ids) == RUNS == len(set(ids))
    assert table_of(out) == table_of(first)

    assert main(["sweep", "--summary", str(out)]) == 0
    assert "| feso " in capsys.readouterr().out


INVALID = {
    "missing_key": ({"seed": None}, "seed: missing"),
    "bad_range": ({"ranges": {"mass_scale": [1.1, 0.9]}}, "ranges.mass_scale: low 1.1"),
    "nan": ("NaN", "seed: must be finite, got nan"),
    "unknown_controller": ({"controllers": ["feso", "mpc"]}, "controllers[1]: unknown"),
    "out_of_bounds": ({"ranges": {"wind_speed_mps": [-1, 3]}}, "ranges.wind_speed_mps"),
}


@pytest.mark.parametrize("case", INVALID, ids=list(INVALID))
def test_invalid_campaign_is_refused_with_a_sentence(case: str, tmp_path: Path, capsys) -> None:
    change, expect = INVALID[case]
    doc = campaign_doc(7)
    if change == "NaN":
        text = json.dumps(doc).replace('"seed": 7', '"seed": NaN')
    else:
        doc.update(change)
        text = json.dumps({k: v for k, v in doc.items() if v is not None})
    file = tmp_path / "bad.json"
    file.write_text(text)
    assert main(["sweep", str(file), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(file) in err and expect in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    with pytest.raises(CampaignError):
        load_campaign(file)


def test_unreadable_campaign_and_bad_out_are_refused(tmp_path: Path, capsys) -> None:
    assert main(["sweep", str(tmp_path / "absent.json")]) == 2
    err = capsys.readouterr().err
    assert "absent.json: cannot be read" in err, err
    file = write_campaign(tmp_path / "c.json", campaign_doc(7))
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert main(["sweep", str(file), "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "a_file" in err and "Traceback" not in err, err
    other = tmp_path / "other"
    write_campaign(tmp_path / "c8.json", campaign_doc(8))
    ResultsFile(other, load_campaign(tmp_path / "c8.json")).close()
    assert main(["sweep", str(file), "--out", str(other)]) == 2
    assert "holds the results of another campaign" in capsys.readouterr().err
    assert main(["sweep", str(file), "--scheduler", "no:such:address"]) == 2
    assert "--scheduler no:such:address: invalid address" in capsys.readouterr().err


UDP_FLIGHT_BUDGET_S = 45.0  # one hop of ~20 s simulated at --speed max: ~12 s wall when idle
UDP_MASS_SCALE = 0.9  # fixed, so the log can show it: 10 % off the nominal hover thrust
UDP_WHITE_M = 5e-5  # the robustness case's white navigation error (FESO stands it)


def test_udp_transport_flies_the_draw_as_real_sitl_with_its_model_errors(
    client, tmp_path: Path
) -> None:
    """Given a draw with a lighter true plant, scaled damping and smooth and white navigation
    error, when it is flown over udp, then the row notes nothing left out, and the re-fly
    command flies the same flight, whose log shows the simulator flew that plant and noise."""
    plan = tmp_path / "hop.plan"
    plan.write_text(json.dumps(HOP_PLAN))
    doc = {**campaign_doc(3), "controllers": ["feso"], "draws": 1, "udp_mission": str(plan)}
    doc["ranges"] = {
        **doc["ranges"],
        "wind_speed_mps": [0.0, 2.0],
        "gust_events": 0,
        "mass_scale": UDP_MASS_SCALE,
        "nav_white_sigma_m": UDP_WHITE_M,
    }
    file = write_campaign(tmp_path / "udp.json", doc)
    wall0 = time.perf_counter()
    results, submitted = fly(
        file, tmp_path / "out", client, transport="udp", timeout_s=UDP_FLIGHT_BUDGET_S
    )
    wall = time.perf_counter() - wall0
    (row,) = results.rows
    assert submitted == 1 and row.transport == "udp"
    assert row.status == "ok", f"{row.status}: {row.reason} after {wall:.1f} s"
    assert row.reason == "", row.reason  # every drawn value was applied
    assert (row.mass_scale, row.nav_white_sigma_m) == (UDP_MASS_SCALE, UDP_WHITE_M)
    assert 0.7 <= row.damping_scale <= 1.5 and 0.0 < row.nav_sigma_m <= 0.01, row
    # the figures come from the flight's MCAP log (truth against the FCU's reference): a hop
    # of 5 m in at most 2 m/s of wind with 1 cm of navigation error, flown within centimetres
    assert row.rmse_m is not None and 0.0 < row.rmse_m < 0.2, (row.rmse_m, row.reason)
    assert row.max_error_m is not None and row.rmse_m <= row.max_error_m < 1.0, row
    assert row.refly.startswith(f"mars-sitl fly {plan} --gusts="), row.refly
    assert Path(row.refly.split("--gusts=")[1].split()[0]).is_file()
    for param in (
        f"SIM_MASS_SCL={UDP_MASS_SCALE!r}",
        f"SIM_DAMP_SCL={row.damping_scale!r}",
        f"SIM_NAV_SIGMA={row.nav_sigma_m!r}",
        "SIM_NAV_BW=2.0",
        f"SIM_NAV_WHITE={UDP_WHITE_M!r}",
    ):
        assert f"--sim-param={param}" in row.refly.split(), (param, row.refly)

    # the re-fly, with its log kept: the same flight, and the simulator flew the draw's plant
    report = tmp_path / "refly.json"
    ports = free_udp_ports(5)
    names = ("--sim-port", "--gcs-bind-port", "--gcs-port", "--api-bind-port", "--api-port")
    command = mars_sitl_command(
        *row.refly.split()[1:],
        f"--report={report}",
        f"--log-dir={tmp_path / 'refly'}",
        *(f"{name}={port}" for name, port in zip(names, ports, strict=True)),
    )
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=UDP_FLIGHT_BUDGET_S, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    again = json.loads(report.read_text())
    assert (again["rmse_m"], again["max_error_m"]) == (row.rmse_m, row.max_error_m)
    assert again["sim_params"]["SIM_MASS_SCL"] == UDP_MASS_SCALE, again["sim_params"]
    flown = flown_plant(Path(again["log_path"]), hover_window_s=None)
    assert f"SIM_MASS_SCL={UDP_MASS_SCALE!r}" in flown.sim_params, flown
    # the FCU's nominal model commands u1 = g_m x mass scale to carry the lighter vehicle
    assert flown.hover_u1_over_g == pytest.approx(UDP_MASS_SCALE, rel=0.03), flown
    assert flown.white_nav_sigma_m == pytest.approx(UDP_WHITE_M, rel=0.15), flown


EKF_DRAWS = 3
# estimator campaign: the sensor models' rows drawn wide around their defaults
SENSOR_RANGES = {
    "vio_pos_sigma_m": [0.01, 0.03],
    "vio_vel_sigma_mps": [0.01, 0.05],
    "vio_pos_walk": [0.005, 0.02],
    "vio_yaw_walk": [0.0005, 0.002],
    "range_noise_m": [0.01, 0.04],
    "accel_noise_mps2": [0.025, 0.06],
    "gyro_noise_rad_s": [0.002, 0.007],
    "accel_bias_mps2": [0.0, 0.05],
    "accel_bias_walk": [0.0, 4e-4],
    "gyro_bias_rad_s": [0.0, 0.052],
    "gyro_bias_walk": [0.0, 2e-5],
}


def test_sensor_keys_are_drawn_flown_on_the_estimator_and_recorded(
    client, tmp_path: Path, monkeypatch
) -> None:
    """Given an estimator campaign drawing every sensor row, when it runs on the cluster, then
    each row records the draw's sensor values (within their ranges, different per draw) and
    the split figures, and re-flying a row in this process builds the sensors from exactly
    those values and flies the row's figures bit for bit: the worker flew them too."""
    doc = {**campaign_doc(4), "controllers": ["feso"], "draws": EKF_DRAWS, "nav": "ekf"}
    doc["ranges"] = {**doc["ranges"], "nav_sigma_m": 0.0, **SENSOR_RANGES}
    file = write_campaign(tmp_path / "ekf.json", doc)
    fly(file, tmp_path / "out", client)
    rows = parse_rows((tmp_path / "out" / ROWS_NAME).read_text(), "rows")
    assert len(rows) == EKF_DRAWS and all(r.status == "ok" for r in rows), rows
    campaign = load_campaign(file)
    for row in rows:
        assert row.nav == "ekf", row
        drawn = draw_run(campaign, row.index).sensor_values
        assert {key: getattr(row, key) for key in SENSOR_KEYS} == drawn, row.run_id
        for key, (low, high) in SENSOR_RANGES.items():
            assert low <= getattr(row, key) <= high, (row.run_id, key)
        # on the estimator the navigation error is the estimator's: not zero, and it splits
        # the tracking error (the controller follows the estimate, not the truth)
        assert row.nav_rmse_m is not None and 0.0 < row.nav_rmse_m < 0.5, row
        assert row.control_rmse_m is not None and 0.0 < row.control_rmse_m < 0.5, row
    assert len({tuple(getattr(r, k) for k in SENSOR_KEYS) for r in rows}) == EKF_DRAWS
    table = table_of(tmp_path / "out")
    assert "navigation ekf" in table and "nav RMSE median mm" in table, table

    built = []
    real = simulation.InProcessNavigation

    def recording(sim, *args, **kwargs):
        built.append(sim)
        return real(sim, *args, **kwargs)

    monkeypatch.setattr(simulation, "InProcessNavigation", recording)
    row = rows[-1]
    report = tmp_path / "refly.json"
    assert main([*row.refly.split()[1:], "--no-log", f"--report={report}"]) == 0
    (sim,) = built
    assert {key: getattr(sim, key) for key in SENSOR_KEYS} == {
        key: getattr(row, key) for key in SENSOR_KEYS
    }
    got = json.loads(report.read_text())
    assert got["nav"] == "ekf"
    assert (got["rmse_m"], got["nav_rmse_m"], got["control_rmse_m"]) == (
        row.rmse_m,
        row.nav_rmse_m,
        row.control_rmse_m,
    ), row.run_id


def test_diverged_and_crashed_flights_are_rows_with_their_reason(client, tmp_path: Path) -> None:
    # 40 m/s of wind is beyond any controller here: PID is 50 m off the figure-eight in ~5 s
    doc = {**campaign_doc(5), "controllers": ["pid"], "draws": 1, "duration_s": 10.0}
    doc["ranges"] = {"wind_speed_mps": 40.0, "turbulence_sigma_mps": 5.0}
    file = write_campaign(tmp_path / "storm.json", doc)
    fly(file, tmp_path / "out", client)
    (row,) = parse_rows((tmp_path / "out" / ROWS_NAME).read_text(), "rows")
    assert row.status == "diverged" and "divergence bound" in row.reason, row
    assert table_of(tmp_path / "out").count("| 1    | 0  | 1        | 0      |") == 1
    # a flight that raises is a failed outcome with the error's sentence, not a lost task
    campaign = load_campaign(file)
    broken = dataclasses.replace(draw_run(campaign, 0), mass_scale=-1.0)
    outcome = fly_task(task_spec(campaign, broken, "feso", "inprocess"))
    assert outcome["status"] == "failed" and "mass_scale" in outcome["reason"], outcome


def test_the_local_cluster_listens_on_loopback_only_and_on_no_fixed_port(client) -> None:
    """The network rule (127.0.0.1 only) holds for every socket the cluster opens, and none is
    the dashboard's fixed 8787: two campaigns at once (parallel test workers, a user's two
    terminals) must not meet on a port."""
    info = client.scheduler_info()
    addresses = [info["address"], *info["workers"].keys()]
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses
    link = client.dashboard_link
    assert link.startswith("http://127.0.0.1:") and ":8787/" not in link, link
