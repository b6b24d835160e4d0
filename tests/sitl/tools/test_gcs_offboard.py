"""``mars-gcs offboard FILE.csv`` as an operator runs it against a running SITL.

The trajectory is a file in MAVSDK's offboard_from_csv layout (t, px..pz, vx..vz, ax..az in
NED, the example's extra ``mode`` column): a smooth climb to 2.5 m in 5 s, then 1.5 s of
hover.
Thresholds: the reported RMS tracking error under 0.15 m (the vehicle is compared with the
trajectory at the wall-clock moment each position arrives, so the climb's lag behind a
setpoint stream sampled at 20 Hz counts; measured 0.03-0.05 m in calm air), and the vehicle
ends in Hold at the file's last position within 0.2 m.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

from sitl_harness import GroundStation, running_sitl
from test_gcs_cli import gcs, ok

from fcu.mission.flight_modes import FlightMode, encode
from gcs.offboard import TrajectoryFileError, load_trajectory_csv, sample

CLIMB_S, HOVER_S, TOP_M = 5.0, 1.5, 2.5
RMS_LIMIT_M = 0.15


def write_climb(path: Path) -> None:
    rows = ["t,px,py,pz,vx,vy,vz,ax,ay,az,mode"]
    steps = round((CLIMB_S + HOVER_S) / 0.1)
    for k in range(steps + 1):
        t = 0.1 * k
        u = min(t / CLIMB_S, 1.0)
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / CLIMB_S
        dds = (60 * u - 180 * u**2 + 120 * u**3) / CLIMB_S**2
        rows.append(f"{t:.1f},0,0,{-TOP_M * s:.6f},0,0,{-TOP_M * ds:.6f},0,0,{-TOP_M * dds:.6f},10")
    path.write_text("\n".join(rows) + "\n")


def test_offboard_streams_the_csv_holds_and_reports_the_tracking_error(tmp_path: Path) -> None:
    trajectory = tmp_path / "active.csv"
    write_climb(trajectory)
    with running_sitl(speed="1") as sitl:
        out = ok(gcs(sitl, "offboard", str(trajectory)))
        with GroundStation(sitl) as gs:
            heartbeat = gs.wait_heartbeat()
            position = gs.wait("LOCAL_POSITION_NED", timeout_s=5.0, what="the position")
    assert "switching to OFFBOARD" in out and "holding" in out, out
    summary = out.strip().splitlines()[-1]
    assert summary.startswith("offboard: streamed"), summary
    rms_m = float(summary.split("RMS ")[1].split(" m")[0])
    assert rms_m < RMS_LIMIT_M, summary
    assert heartbeat.custom_mode == encode(FlightMode.HOLD), heartbeat
    end = (position.x, position.y, position.z)
    assert math.dist(end, (0.0, 0.0, -TOP_M)) < 0.2, end


def test_a_bad_trajectory_file_is_refused_before_anything_is_sent(tmp_path: Path) -> None:
    """No vehicle at all: the file is checked first, exit 2 with the row and column named."""
    bad = tmp_path / "bad.csv"
    bad.write_text("t,px,py,pz,vx,vy,vz,ax,ay,az\n0,0,0,0,0,0,0,0,0,0\n1,0,0,nan,0,0,0,0,0,0\n")
    done = gcs_without_vehicle(bad)
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "row 3, pz is not a number" in done.stderr, done.stderr


def gcs_without_vehicle(path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs", "--connect=udpin:127.0.0.1:9", "--timeout=1",
         "offboard", str(path)],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip


def test_the_loader_reads_the_mavsdk_layout_and_refuses_what_cannot_be_flown(tmp_path):
    good = tmp_path / "active.csv"
    good.write_text("idx,t,px,py,pz,vx,vy,vz,ax,ay,az,yaw,mode\n"
                    "0,0,0,0,0,0,0,0,0,0,0,0,0\n1,2,2,0,-2,1,0,-1,0,0,0,90,10\n")  # fmt: skip
    rows = load_trajectory_csv(good)
    assert [r.t_s for r in rows] == [0.0, 2.0]
    mid = sample(rows, 1.0)
    assert mid.pos_ned_m == (1.0, 0.0, -1.0) and mid.yaw_deg == 45.0
    for text, why in [
        ("t,px\n0,0\n", "no column py"),
        ("t,px,py,pz,vx,vy,vz,ax,ay,az\n1,0,0,0,0,0,0,0,0,0\n0,0,0,0,0,0,0,0,0,0\n", "increase"),
        ("t,px,py,pz,vx,vy,vz,ax,ay,az\n", "no rows"),
    ]:
        path = tmp_path / "x.csv"
        path.write_text(text)
        try:
            load_trajectory_csv(path)
        except TrajectoryFileError as exc:
            assert why in str(exc), exc
        else:
            raise AssertionError(f"{text!r} was accepted")
