"""``mars-gcs`` as an operator runs it: each command a real process on the port where a running
SITL's GCS link sends, one after the other (each binds that port while it runs).

The protocol clients behind the commands have their own tests (test_gcs_mission_client,
test_gcs_params, test_gcs_ftp); these check the command line: arguments, output, exit codes,
files written, and that bad input is refused before anything is sent.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import Sitl, free_udp_ports, mission_item, running_sitl

from fcu.mission.items import MissionItem
from gcs.fly import DEFAULT_MISSION_PATH
from gcs.mission_files import MissionFile, load_mission_file, to_plan
from gcs.params_file import load_params_file
from sim_bridge.common.geodesy import JEZERO_HOME

CLI_TIMEOUT_S = 60.0  # one command: interpreter start (~1 s), connect, a short exchange


@pytest.fixture(scope="module")
def sitl() -> Iterator[Sitl]:
    with running_sitl(speed="1") as sitl:  # on the ground throughout; real time is plenty
        yield sitl


def gcs(sitl: Sitl, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [
        sys.executable,
        "-m",
        "gcs",
        f"--connect=udpin:127.0.0.1:{sitl.ports.gcs_remote}",
        "--timeout=20",
        *args,
    ]
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=CLI_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(
            f"mars-gcs {' '.join(args)} ran over {CLI_TIMEOUT_S:g} s: {exc}"
        ) from None


def ok(done: subprocess.CompletedProcess[str]) -> str:
    assert done.returncode == 0, f"exit {done.returncode}: {done.stdout}\n{done.stderr}"
    return done.stdout


def comparable(path: Path) -> list[tuple]:
    """Items as the vehicle stores them (``current`` marks its current item on download)."""
    return [
        (i.seq, i.frame, i.command, i.param1, i.param2, i.param3, i.x, i.y, i.z)
        for i in load_mission_file(path).items
    ]


def test_mission_upload_then_download_to_both_formats(sitl: Sitl, tmp_path: Path) -> None:
    out = ok(gcs(sitl, "mission", "upload", str(DEFAULT_MISSION_PATH)))
    assert "uploaded 8 items" in out, out
    plan, wpl = tmp_path / "back.plan", tmp_path / "back.waypoints"
    assert "downloaded 8 items" in ok(gcs(sitl, "mission", "download", str(plan)))
    ok(gcs(sitl, "mission", "download", str(wpl)))
    assert wpl.read_text().startswith("QGC WPL 110")
    assert comparable(plan) == comparable(DEFAULT_MISSION_PATH)
    assert comparable(wpl) == comparable(DEFAULT_MISSION_PATH)


def test_an_invalid_mission_is_refused_before_sending(sitl: Sitl, tmp_path: Path) -> None:
    ok(gcs(sitl, "mission", "upload", str(DEFAULT_MISSION_PATH)))
    bad = tmp_path / "bad.plan"
    text = DEFAULT_MISSION_PATH.read_text().replace('"command": 16', '"command": 99999', 1)
    bad.write_text(text)
    done = gcs(sitl, "mission", "upload", str(bad))
    assert done.returncode == 2, done
    assert "bad.plan" in done.stderr and "item" in done.stderr, done.stderr
    back = tmp_path / "still.plan"
    ok(gcs(sitl, "mission", "download", str(back)))
    assert comparable(back) == comparable(DEFAULT_MISSION_PATH)  # the vehicle kept its mission


def test_params_set_get_save_and_load(sitl: Sitl, tmp_path: Path) -> None:
    saved = tmp_path / "vehicle.params"
    ok(gcs(sitl, "params", "set", "NAV_SPEED", "1.5"))
    assert "NAV_SPEED = 1.5" in ok(gcs(sitl, "params", "get", "NAV_SPEED"))
    assert "saved" in ok(gcs(sitl, "params", "--component=all", "save", str(saved)))
    rows = {(r.component_id, r.name): r.value for r in load_params_file(saved)}
    assert rows[(1, "NAV_SPEED")] == 1.5
    assert (25, "SIM_ACC_RND") in rows  # the simulator's table is in the same file
    ok(gcs(sitl, "params", "set", "NAV_SPEED", "0.8"))
    ok(gcs(sitl, "params", "load", str(saved)))
    assert "NAV_SPEED = 1.5" in ok(gcs(sitl, "params", "get", "NAV_SPEED"))


def test_a_refused_parameter_exits_1_with_the_vehicles_reason(sitl: Sitl) -> None:
    done = gcs(sitl, "params", "set", "CTRL_TYPE", "99")
    assert done.returncode == 1, done
    assert "CTRL_TYPE" in done.stderr, done.stderr


def test_mode_names_are_checked_before_connecting(sitl: Sitl) -> None:
    done = gcs(sitl, "mode", "acro")
    assert done.returncode == 2 and "unknown mode 'acro'" in done.stderr, done


def test_a_command_the_vehicle_refuses_says_why(sitl: Sitl) -> None:
    done = gcs(sitl, "mode", "position")  # no manual input in SITL: refused
    assert done.returncode == 1, done
    # the refusal names its MAV_RESULT (DENIED here) and quotes the FCU's reason
    assert "refused (MAV_RESULT_DENIED)" in done.stderr, done.stderr


def test_monitor_shows_the_vehicle(sitl: Sitl) -> None:
    out = ok(gcs(sitl, "monitor", "--duration=1.5"))
    assert "vehicle 1: disarmed, mode" in out, out
    assert "position NED" in out and "link" in out, out


def test_no_vehicle_is_a_sentence_not_a_traceback(tmp_path: Path) -> None:
    (port,) = free_udp_ports(1)
    done = subprocess.run(
        [sys.executable, "-m", "gcs", f"--connect=udpin:127.0.0.1:{port}", "--timeout=1", "arm"],
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
    )
    assert done.returncode == 1, done
    assert "no heartbeat" in done.stderr and "Traceback" not in done.stderr, done.stderr


def short_plan(tmp_path: Path) -> Path:
    """Take-off to 2 m, 3 m east, land there: ~15 s of flight."""
    m = mavlink2
    fields = [mission_item(0, m.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 2.0)]
    fields.append(mission_item(1, m.MAV_CMD_NAV_WAYPOINT, 3.0, 0.0, 2.0))
    fields.append(mission_item(2, m.MAV_CMD_NAV_LAND, 3.0, 0.0, 0.0))
    items = tuple(MissionItem.from_fields(**f) for f in fields)
    path = tmp_path / "short.plan"
    path.write_text(to_plan(MissionFile(items=items, home=JEZERO_HOME, source_format="plan")))
    return path


def test_fly_records_the_link_and_reports(tmp_path: Path) -> None:
    record, report_path = tmp_path / "gcs.mcap", tmp_path / "report.json"
    with running_sitl(speed="max") as fast:
        out = ok(
            gcs(
                fast,
                "fly",
                str(short_plan(tmp_path)),
                f"--record={record}",
                f"--report={report_path}",
            )
        )
    assert "mission 3/3 items reached, landed" in out, out
    report = json.loads(report_path.read_text())
    assert report["mission_items_reached"] == report["mission_items_total"] == 3
    assert report["landed"] is True
    # the ground's own view of tracking: navigation position against the FCU's reference of the
    # same step, at 50 Hz; a short calm flight tracks to millimetres, take-off adds a few cm
    assert 0 < report["tracking_rmse_telemetry_m"] < 0.05, report
    with record.open("rb") as stream:
        reader = make_reader(stream)
        seen = [(channel.topic, message.log_time) for _, channel, message in reader.iter_messages()]
    topics = Counter(topic for topic, _ in seen)
    # the FCU's streams are paced by the wall clock (six at 50 Hz, others slower: about 250
    # frames a second measured), and log_time here is the ground station's wall clock, so the
    # rate holds on a faster or slower machine where a count over the flight would not
    times = [t for topic, t in seen if topic == "/mavlink/raw/fcu_to_gcs"]
    rate_hz = (len(times) - 1) / ((times[-1] - times[0]) / 1e9)
    assert rate_hz > 100, f"{len(times)} frames from the FCU at {rate_hz:.0f} per second"
    assert topics["/mavlink/raw/gcs_to_fcu"] >= 5, topics  # mission upload, start, heartbeats
    assert topics["/mavlink/1/1/MISSION_ITEM_REACHED"] == 3, topics
