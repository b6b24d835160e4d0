"""Home anywhere on the Mars sphere and the distance limits, end to end: real processes, real
UDP, the ground station of the suite (pymavlink) and ``mars-sitl fly``.

The acceptance case of issue 21: a QGC WPL mission at PX4 SITL's home (Zurich, 47.397742 N
8.545594 E, the coordinates of MAVSDK's examples) is refused on the default Jezero home, 3,689
km away along the sphere, and flown with ``--home 47.397742,8.545594,488``.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, running_sitl
from test_sitl_fly import fly
from truth_log import TruthTrack, messages

from gcs.mission_files import load_mission_file
from logs.reader import open_log
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane, to_degE7

ZURICH = GeoPoint(47.397742, 8.545594, 488.0)
ZURICH_LTP = LocalTangentPlane(ZURICH)
# 10 m east of the Zurich home (the pad's heading: the vehicle faces east on the pad)
WAYPOINT = ZURICH_LTP.to_geo((10.0, 0.0, 0.0))
# QGC WPL 110 as QGroundControl writes it: line 0 the planned home (absolute altitude), then
# take-off to 3 m, a waypoint 10 m east at 4 m and a landing back at home, frame 3 (altitude
# above home), yaw 90 deg (east) on every item
ZURICH_WPL = (
    "QGC WPL 110\n"
    f"0\t1\t0\t16\t0\t0\t0\t0\t{ZURICH.lat_deg}\t{ZURICH.lon_deg}\t{ZURICH.alt_m}\t1\n"
    f"1\t0\t3\t22\t0\t0\t0\t90\t{ZURICH.lat_deg}\t{ZURICH.lon_deg}\t3.0\t1\n"
    f"2\t0\t3\t16\t0\t0\t0\t90\t{WAYPOINT.lat_deg:.8f}\t{WAYPOINT.lon_deg:.8f}\t4.0\t1\n"
    f"3\t0\t3\t21\t0\t0\t0\t90\t{ZURICH.lat_deg}\t{ZURICH.lon_deg}\t0.0\t1\n"
)
HOME_ARG = "--home=47.397742,8.545594,488"
# NAV_ACC_RAD: the waypoint counts as reached within 0.5 m; the truth's track passes closer
WAYPOINT_TOL_M = 0.5
# the estimator's landing error on the default mission is a few centimetres; 0.5 m would be a
# landing in the wrong place, which on the Mars sphere means a wrong home in a conversion
LANDING_TOL_M = 0.5


@pytest.fixture
def zurich_wpl(tmp_path: Path) -> Path:
    path = tmp_path / "zurich.waypoints"
    path.write_text(ZURICH_WPL)
    return path


def test_the_zurich_mission_and_goto_are_refused_on_the_jezero_home(zurich_wpl: Path) -> None:
    """Given SITL on its default home (Jezero), when the Zurich mission is uploaded, then the
    final MISSION_ACK is MAV_MISSION_INVALID_PARAM5_X, a STATUSTEXT names item 0 and its
    distance, and the vehicle has no mission; when the armed vehicle is sent to Zurich by
    DO_REPOSITION (COMMAND_INT, as MAVSDK's goto_location), it is DENIED naming the distance,
    and nothing flies."""
    items = [item.to_fields() for item in load_mission_file(zurich_wpl).items]
    with running_sitl() as sitl, GroundStation(sitl) as gs:
        gs.wait_heartbeat()
        home = gs.wait("HOME_POSITION", timeout_s=10.0, what="HOME_POSITION")
        assert (home.latitude, home.longitude) == (184_447_000, 774_508_000)
        assert gs.upload_mission(items) == mavlink2.MAV_MISSION_INVALID_PARAM5_X
        # the text comes in 50-character chunks: waiting for all of it is the check
        gs.wait_statustext(
            "mission rejected: first waypoint too far away: item 0 is 3,689 km from the"
            " vehicle, MIS_DIST_1WP is 900 m"
        )
        assert gs.download_mission() == []
        assert gs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        gs.mav.command_int_send(
            sitl.sysid,
            1,
            mavlink2.MAV_FRAME_GLOBAL_INT,
            mavlink2.MAV_CMD_DO_REPOSITION,
            0,
            0,
            math.nan,
            1.0,  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, as MAVSDK sends it
            math.nan,
            0.0,
            to_degE7(ZURICH.lat_deg, kind="lat"),
            to_degE7(ZURICH.lon_deg, kind="lon"),
            ZURICH.alt_m + 20.0,
        )
        ack = gs.wait(
            "COMMAND_ACK",
            lambda m: m.command == mavlink2.MAV_CMD_DO_REPOSITION,
            timeout_s=5.0,
            what="the DO_REPOSITION ACK",
        )
        assert ack.result == mavlink2.MAV_RESULT_DENIED, ack
        gs.wait_statustext(
            "reposition refused: target too far away, 3,689 km from the vehicle,"
            " NAV_REPOS_DIST is 900 m"
        )
        landed = gs.latest["EXTENDED_SYS_STATE"].landed_state
        assert landed == mavlink2.MAV_LANDED_STATE_ON_GROUND, landed


def test_the_zurich_mission_flies_with_px4_sitls_home(zurich_wpl: Path, tmp_path: Path) -> None:
    """Given ``mars-sitl fly MISSION --home 47.397742,8.545594,488``, then the mission is
    flown to touchdown; the log's metadata names the home, HOME_POSITION and
    GLOBAL_POSITION_INT are Zurich's, and the simulator's true track passes the waypoint 10 m
    east of home (the one conversion of both processes) and lands back on the pad."""
    done = fly(tmp_path, "feso", str(zurich_wpl), HOME_ARG, "--gusts=calm")
    log_dir = done.log_dir
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    assert "3/3 items reached, landed" in done.stdout, done.stdout
    assert "  home      47.397742,8.545594,488.0" in done.stdout, done.stdout
    (log_path,) = log_dir.glob("*.mcap")
    assert open_log(log_path).metadata["run"]["home"] == "47.397742,8.545594,488.0"
    homes = messages(log_path, "/mavlink/1/1/HOME_POSITION")
    assert homes, "no HOME_POSITION in the log"
    assert {(m["latitude"], m["longitude"], m["altitude"]) for _, m in homes} == {
        (473_977_420, 85_455_940, 488_000)
    }
    positions = messages(log_path, "/mavlink/1/1/GLOBAL_POSITION_INT")
    top = max(positions, key=lambda tm: tm[1]["relative_alt"])[1]
    # the estimate's height error is centimetres: 4 m above home is 492 m above the sphere
    assert abs(top["alt"] - 492_000) < 300 and abs(top["relative_alt"] - 4_000) < 300, top
    # every position in the air is on the mission's 10 m leg east of the Zurich pad, within
    # the estimate's centimetres and a metre of tracking, not 3,689 km away at Jezero
    for _, m in positions:
        if m["relative_alt"] < 1_000:
            continue
        geo = GeoPoint(m["lat"] * 1e-7, m["lon"] * 1e-7, m["alt"] * 1e-3)
        east, north, _ = ZURICH_LTP.to_enu(geo)
        assert -1.0 < east < 11.0 and abs(north) < 1.0, (east, north, m)
    track = TruthTrack.read(log_path)
    nearest_m = min(math.dist(s.pos_enu_m, (10.0, 0.0, 4.0)) for s in track.samples)
    assert nearest_m < WAYPOINT_TOL_M, f"the true track passed the waypoint at {nearest_m} m"
    touchdown = track.touchdown(track.lift_off_s() + 5.0).sample
    off_pad_m = math.hypot(*touchdown.pos_enu_m[:2])
    assert off_pad_m < LANDING_TOL_M, f"landed {off_pad_m:.2f} m from the pad"


def test_px4_home_environment_sets_the_home_of_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """Given PX4_HOME_LAT/LON/ALT in the environment of ``mars-sitl run`` (as PX4 SITL reads
    them) and no --home, then HOME_POSITION and the vehicle's GLOBAL_POSITION_INT on the pad
    are that home."""
    monkeypatch.setenv("PX4_HOME_LAT", str(ZURICH.lat_deg))
    monkeypatch.setenv("PX4_HOME_LON", str(ZURICH.lon_deg))
    monkeypatch.setenv("PX4_HOME_ALT", str(ZURICH.alt_m))
    with running_sitl() as sitl, GroundStation(sitl) as gs:
        gs.wait_heartbeat()
        home = gs.wait("HOME_POSITION", timeout_s=10.0, what="HOME_POSITION")
        assert (home.latitude, home.longitude, home.altitude) == (473_977_420, 85_455_940, 488_000)
        pad = gs.wait("GLOBAL_POSITION_INT", timeout_s=10.0, what="GLOBAL_POSITION_INT")
        # on the pad the estimate is at home to millimetres: 1e-6 deg (6 cm) and 10 cm
        assert abs(pad.lat - home.latitude) < 10 and abs(pad.lon - home.longitude) < 10, pad
        assert abs(pad.alt - 488_000) < 100, pad
