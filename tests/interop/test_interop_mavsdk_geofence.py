"""Interoperability: MAVSDK-Python 4.x's Geofence plugin and MissionRaw's rally points against
a real ``mars-sitl run``, the breach's failsafe judged by the simulator's truth in the log.

The calls are those of MAVSDK's own geofence and mission_import examples: upload_geofence
with an inclusion polygon and an exclusion circle, upload_rally_points; then the flight
PX4 users script to see a fence work: GF_ACTION set to Return, take off, go to a point
beyond the fence. The FCU must say the breach, return, and land at the nearest of home and
the rally points, which here is the rally point.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavsdk import MavsdkError
from mavsdk.plugins.geofence import (
    Circle,
    FenceType,
    Geofence,
    GeofenceData,
    GeofenceError,
    Point,
    Polygon,
)
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.telemetry import FlightMode
from sitl_harness import Sitl, running_sitl
from test_interop_mavsdk import FLIGHT_TIMEOUT_S, TELEMETRY_TIMEOUT_S, Drone, drone_session, lat_lon
from truth_log import TruthTrack, first_text, statustexts

PLAN = Path(__file__).resolve().parents[2] / "gcs" / "missions" / "px4_multicopter_items.plan"
FENCE_HALF_M = 10.0  # an inclusion square of ±10 m about home
RALLY_EN_M = (8.0, 2.0)  # 2.8 m from where the breach happens, home is 10 m from it
TARGET_EN_M = (16.0, 0.0)  # the go-to beyond the fence's east edge
HOVER_M = 3.0
MAV_CMD_NAV_RALLY_POINT = 5100
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_MISSION_TYPE_RALLY = 2
# The breach is declared on the first step beyond the edge: at 2 m/s and 400 Hz a step is
# 5 mm, and telemetry lag does not enter (the FCU checks its own position); 0.1 m allows the
# navigation's noise on the edge.
BREACH_TOL_M = 0.1
# The landing point: in the calm the touchdown is within centimetres of the destination;
# 0.3 m catches a return to home (10 m away) or a landing where the breach was (3 m away).
TOUCHDOWN_TOL_M = 0.3


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sitl]:
    with running_sitl(speed="max", log_dir=tmp_path_factory.mktemp("mavsdk_fence")) as sitl:
        yield sitl


@pytest.fixture(scope="module")
def drone(logged: Sitl) -> Iterator[Drone]:
    with drone_session(logged) as session:
        yield session


def point(east_m: float, north_m: float) -> Point:
    return Point(*lat_lon(east_m, north_m))


def square_fence() -> GeofenceData:
    h = FENCE_HALF_M
    corners = [point(-h, -h), point(h, -h), point(h, h), point(-h, h)]
    return GeofenceData(
        polygons=[Polygon(corners, FenceType.INCLUSION)],
        circles=[Circle(point(-5.0, -5.0), 2.0, FenceType.EXCLUSION)],
    )


def rally_item(seq: int, east_m: float, north_m: float) -> RawItem:
    lat, lon = lat_lon(east_m, north_m)
    return RawItem(
        seq, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_CMD_NAV_RALLY_POINT, 0, 1,
        0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), HOVER_M, MAV_MISSION_TYPE_RALLY,
    )  # fmt: skip


def test_geofence_and_rally_points_upload_and_read_back(drone: Drone) -> None:
    """Given MAVSDK's Geofence plugin, upload_geofence succeeds and MissionRaw reads back the
    4 vertices and the circle; upload_rally_points succeeds and reads back one point; a
    self-crossing polygon is refused with a reason, the fence in force kept."""
    geofence = Geofence(drone.system)
    drone.call("upload_geofence", geofence.upload_geofence, square_fence())
    items = drone.call("download_geofence", drone.mission_raw.download_geofence)
    assert [round(i.param1) for i in items] == [4, 4, 4, 4, 2], items
    drone.call(
        "upload_rally_points", drone.mission_raw.upload_rally_points, [rally_item(0, *RALLY_EN_M)]
    )
    rally = drone.call("download_rallypoints", drone.mission_raw.download_rallypoints)
    assert len(rally) == 1 and rally[0].command == MAV_CMD_NAV_RALLY_POINT, rally
    # a figure of eight: MAVSDK sends it (it checks only the vertex count), the FCU refuses
    bow_tie = [point(0, 0), point(5, 5), point(5, 0), point(0, 5)]
    with pytest.raises(GeofenceError) as refused:
        geofence.upload_geofence(GeofenceData(polygons=[Polygon(bow_tie, FenceType.INCLUSION)]))
    # MAV_MISSION_INVALID, as MAVSDK reports it
    assert "INVALID_ARGUMENT" in str(refused.value), refused.value
    drone.wait(
        "STATUSTEXT 'fence rejected'",
        lambda: list(drone.texts),
        lambda texts: any(
            "fence rejected: item 0: inclusion polygon (items 0-3) crosses itself" in t
            for t in texts
        ),
        TELEMETRY_TIMEOUT_S,
    )
    assert len(drone.call("download_geofence", drone.mission_raw.download_geofence)) == 5


def test_mission_import_uploads_the_plans_mission_fence_and_rally_points(
    drone: Drone, tmp_path: Path
) -> None:
    """Given gcs/missions/px4_multicopter_items.plan with a fence and a rally point added as
    QGroundControl writes them, MissionRaw.import_qgroundcontrol_mission yields all three
    parts, and upload_mission, upload_geofence and upload_rally_points (the calls of MAVSDK's
    mission_import example, with the fence added) all succeed; they read back whole."""
    plan = json.loads(PLAN.read_text())
    h = FENCE_HALF_M
    plan["geoFence"]["polygons"] = [
        {
            "inclusion": True,
            "version": 1,
            "polygon": [list(lat_lon(e, n)) for e, n in ((-h, -h), (h, -h), (h, h), (-h, h))],
        }
    ]
    plan["rallyPoints"]["points"] = [[*lat_lon(*RALLY_EN_M), HOVER_M]]
    path = tmp_path / "with_fence.plan"
    path.write_text(json.dumps(plan))
    imported = drone.call(
        "import_qgroundcontrol_mission",
        drone.mission_raw.import_qgroundcontrol_mission,
        str(path),
    )
    assert len(imported.mission_items) == len(plan["mission"]["items"])
    assert len(imported.geofence_items) == 4 and len(imported.rally_items) == 1, imported
    drone.call("upload_geofence", drone.mission_raw.upload_geofence, imported.geofence_items)
    drone.call("upload_mission", drone.mission_raw.upload_mission, imported.mission_items)
    drone.call("upload_rally_points", drone.mission_raw.upload_rally_points, imported.rally_items)
    assert len(drone.call("download", drone.mission_raw.download_mission)) == len(
        imported.mission_items
    )
    assert len(drone.call("download_geofence", drone.mission_raw.download_geofence)) == 4
    assert len(drone.call("download_rallypoints", drone.mission_raw.download_rallypoints)) == 1


def test_a_breach_returns_to_the_nearest_rally_point(drone: Drone, logged: Sitl) -> None:
    """Given the ±10 m fence, the rally point at (8, 2) and GF_ACTION 3 (Return), a go-to
    16 m east is stopped by the breach at the fence's edge (x = 10 m by the truth, when the
    FCU said it), the vehicle returns and lands at the rally point, not at home."""
    drone.call("upload_geofence", Geofence(drone.system).upload_geofence, square_fence())
    drone.call(
        "upload_rally_points", drone.mission_raw.upload_rally_points, [rally_item(0, *RALLY_EN_M)]
    )
    drone.call("clear the imported mission", drone.mission_raw.clear_mission)
    drone.call("set GF_ACTION 3", drone.param.set_param_int, "GF_ACTION", 3)
    drone.call("set takeoff altitude", drone.action.set_takeoff_altitude, HOVER_M)
    drone.wait_armable()
    try:
        drone.action.arm()
    except MavsdkError as exc:
        time.sleep(0.5)  # the FCU's STATUSTEXT with the reason follows its COMMAND_ACK
        raise AssertionError(f"arm: {exc}; STATUSTEXT {drone.recent_texts()}") from None
    drone.wait_armed(True)
    drone.call("takeoff", drone.action.takeoff)
    drone.wait_relative_altitude(HOVER_M, 0.2, FLIGHT_TIMEOUT_S)
    drone.wait_mode(FlightMode.HOLD, FLIGHT_TIMEOUT_S)
    home_abs_m = drone.telemetry.home().absolute_altitude_m
    lat, lon = lat_lon(*TARGET_EN_M)
    drone.call(
        "goto beyond the fence", drone.action.goto_location, lat, lon, home_abs_m + HOVER_M, 90
    )
    drone.wait(
        "STATUSTEXT 'geofence breached'",
        lambda: list(drone.texts),
        lambda texts: any("geofence breached" in t for t in texts),
        FLIGHT_TIMEOUT_S,
    )
    drone.wait_mode(FlightMode.RETURN_TO_LAUNCH)
    drone.wait_landed_disarmed()
    time.sleep(0.5)  # a few more simulated seconds on the pad in the log
    logged.stop()  # the log is complete once the FCU has closed it

    log_path: Path = logged.log_path
    texts = statustexts(log_path)
    breach_s = first_text(texts, "geofence breached")
    truth = TruthTrack.read(log_path)
    at_breach = truth.at(breach_s)
    east = at_breach.pos_enu_m[0]
    assert FENCE_HALF_M - BREACH_TOL_M < east < FENCE_HALF_M + BREACH_TOL_M, (
        f"breach said at {east:.3f} m east; the fence is at {FENCE_HALF_M} m"
    )
    farthest = max(s.pos_enu_m[0] for s in truth.between(breach_s, breach_s + 30.0))
    assert farthest < TARGET_EN_M[0] - 2.0, f"went on to {farthest:.2f} m east after the breach"
    touchdown = truth.touchdown(breach_s)
    miss = math.dist(touchdown.sample.pos_enu_m[:2], RALLY_EN_M)
    assert miss < TOUCHDOWN_TOL_M, (
        f"touched down at {touchdown.sample.pos_enu_m[:2]}, {miss:.2f} m from the rally point"
    )
    print(f"breach at {east:.3f} m east; touchdown {miss:.3f} m from the rally point")
