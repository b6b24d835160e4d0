"""Fences, rally points and the PX4 multicopter items on a real ``mars-sitl run``, driven by
pymavlink as a ground station and judged by the simulator's truth in the MCAP log.

One logged run at ``--speed max``: a fence and rally points are uploaded, read back and
cleared by the mission protocol's FENCE and RALLY types; a mission leaving the fence is
refused naming its item; then ``gcs/missions/px4_multicopter_items.plan`` (the item kinds of
QGroundControl's PX4 multicopter test plan, plus the other PX4 multicopter items, on short
legs at Jezero) is uploaded whole inside the fence and flown to its landing.
"""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, mission_item, running_sitl
from truth_log import TruthTrack, messages

from gcs.mission_files import load_mission_file
from sim_bridge.common.geodesy import LocalTangentPlane, to_degE7

PLAN = Path(__file__).resolve().parents[3] / "gcs" / "missions" / "px4_multicopter_items.plan"
LTP = LocalTangentPlane()
FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
# The plan flies 62 s of simulated time; at --speed max on a loaded 2-core machine that is
# well under a minute of wall time, and 120 s is the wait of a stuck mission, not a slow one.
FLIGHT_TIMEOUT_S = 120.0
# Headings: in the calm the heading settles to a tenth of a degree (the unit flights); 3 deg
# allows for the real processes' small differences and still catches a vehicle that does
# not face the ROI (the bearings of the two ROI waypoints, 23.2 and 16.7 deg, differ by 67
# and 73 deg from the east heading held before the ROI).
YAW_TOL_DEG = 3.0
# The landing point: the plan lands at the home DO_SET_HOME put 2 m north; in the calm the
# touchdown is within centimetres, 0.3 m catches a landing at the launch point (2 m away).
TOUCHDOWN_TOL_M = 0.3
ROI_EN_M = (0.0, 10.0)  # item 4 of the plan
LOITER_CENTRE_EN_M, LOITER_RADIUS_M = (-1.5, 0.0), 1.5  # item 10 of the plan: 1 turn
LOITER_ENTRY_EN_M = (0.0, 0.0)  # the circle's entry, east of its centre
# On the circle the reference is exact and FESO tracks it in the calm to millimetres; 0.1 m
# catches a wrong radius (or polygon corners cut), a turn the wrong way is off by 2 pi.
CIRCLE_TOL_M = 0.1


def typed_upload(gcs: GroundStation, items: list[dict], mission_type: int) -> int:
    """Upload ``items`` as ``mission_type``; the final MISSION_ACK's result."""
    gcs.mav.mission_count_send(gcs.target_system, gcs.target_component, len(items), mission_type)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        msg = gcs.receive(deadline - time.monotonic())
        if msg is None:
            continue
        if msg.get_type() == "MISSION_REQUEST_INT" and msg.mission_type == mission_type:
            gcs.mav.mission_item_int_send(gcs.target_system, gcs.target_component, **items[msg.seq])
        elif msg.get_type() == "MISSION_ACK":
            assert msg.mission_type == mission_type, msg
            return msg.type
    raise AssertionError(f"no MISSION_ACK for the {len(items)} items of type {mission_type}")


def typed_download(gcs: GroundStation, mission_type: int) -> list:
    gcs.mav.mission_request_list_send(gcs.target_system, gcs.target_component, mission_type)
    count = gcs.wait(
        "MISSION_COUNT", lambda m: m.mission_type == mission_type, timeout_s=5.0, what="count"
    ).count
    items = []
    for seq in range(count):
        gcs.mav.mission_request_int_send(gcs.target_system, gcs.target_component, seq, mission_type)
        items.append(
            gcs.wait(
                "MISSION_ITEM_INT",
                lambda m, s=seq: m.seq == s and m.mission_type == mission_type,
                timeout_s=5.0,
                what=f"item {seq} of type {mission_type}",
            )
        )
    gcs.mav.mission_ack_send(gcs.target_system, gcs.target_component, 0, mission_type)
    return items


def fence_point(seq: int, command: int, east_m: float, north_m: float, param1: float) -> dict:
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return {
        "seq": seq,
        "frame": mavlink2.MAV_FRAME_GLOBAL_INT,
        "command": command,
        "current": 0,
        "autocontinue": 1,
        "param1": param1,
        "param2": 0.0,
        "param3": 0.0,
        "param4": 0.0,
        "x": to_degE7(geo.lat_deg, kind="lat"),
        "y": to_degE7(geo.lon_deg, kind="lon"),
        "z": 0.0,
        "mission_type": FENCE if command != mavlink2.MAV_CMD_NAV_RALLY_POINT else RALLY,
    }


def airfield_fence() -> list[dict]:
    """An inclusion square of ±12 m about home and an exclusion circle of 2 m at (9, -9)."""
    corners = ((-12.0, -12.0), (12.0, -12.0), (12.0, 12.0), (-12.0, 12.0))
    vertex = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    items = [fence_point(i, vertex, e, n, 4.0) for i, (e, n) in enumerate(corners)]
    items.append(fence_point(4, mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 9.0, -9.0, 2.0))
    return items


GEOFENCE_BIT = mavlink2.MAV_SYS_STATUS_GEOFENCE


def test_fence_rally_and_the_px4_plan_flown_whole(tmp_path: Path) -> None:
    with running_sitl(speed="max", log_dir=tmp_path) as sitl:
        gcs = GroundStation(sitl)
        try:
            gcs.wait_heartbeat()
            # a fence and a rally point: accepted with their type, read back as sent
            fence = airfield_fence()
            assert typed_upload(gcs, fence, FENCE) == mavlink2.MAV_MISSION_ACCEPTED
            got = typed_download(gcs, FENCE)
            assert [(m.command, m.x, m.y, m.param1) for m in got] == [
                (f["command"], f["x"], f["y"], f["param1"]) for f in fence
            ]
            # SYS_STATUS's geofence bit, as PX4 reports it: present (a fence to check),
            # enabled (GF_ACTION 2, hold), healthy (the vehicle is inside)
            status = gcs.wait(
                "SYS_STATUS",
                lambda m: m.onboard_control_sensors_present & GEOFENCE_BIT,
                timeout_s=5.0,
                what="SYS_STATUS with the geofence present",
            )
            assert status.onboard_control_sensors_enabled & GEOFENCE_BIT, status
            assert status.onboard_control_sensors_health & GEOFENCE_BIT, status
            rally = [fence_point(0, mavlink2.MAV_CMD_NAV_RALLY_POINT, 5.0, 5.0, 0.0)]
            assert typed_upload(gcs, rally, RALLY) == mavlink2.MAV_MISSION_ACCEPTED
            assert len(typed_download(gcs, RALLY)) == 1
            # a polygon of 4 vertices cut to 3 is refused: INVALID_PARAM1, and said why
            assert typed_upload(gcs, fence[:3], FENCE) == mavlink2.MAV_MISSION_INVALID_PARAM1
            gcs.wait_statustext("fence rejected: item 0: inclusion polygon of 4 vertices")
            assert len(typed_download(gcs, FENCE)) == 5  # the fence in force is kept
            # the rally points cleared alone; the fence stays
            gcs.mav.mission_clear_all_send(gcs.target_system, gcs.target_component, RALLY)
            gcs.wait("MISSION_ACK", lambda m: m.mission_type == RALLY, timeout_s=5.0, what="ack")
            assert typed_download(gcs, RALLY) == []
            # a mission whose second waypoint is outside the fence is refused naming it
            leaving = [
                mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0),
                mission_item(1, mavlink2.MAV_CMD_NAV_WAYPOINT, 20.0, 0.0, 3.0),
            ]
            assert gcs.upload_mission(leaving) == mavlink2.MAV_MISSION_ERROR
            gcs.wait_statustext("mission rejected: item 1: path leaves the geofence")
            # the PX4-style plan, inside the fence: accepted whole and flown to its landing
            plan = [item.to_fields() for item in load_mission_file(PLAN).items]
            assert gcs.upload_mission(plan) == mavlink2.MAV_MISSION_ACCEPTED
            assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
            assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, len(plan) - 1).result == 0
            gcs.wait_statustext("mission complete", timeout_s=FLIGHT_TIMEOUT_S)
            gcs.wait(
                "HEARTBEAT",
                lambda hb: not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED,
                timeout_s=10.0,
                what="disarmed after the landing",
            )
            reached = [seq for seq, _ in gcs.reached]
            # HOME_POSITION follows the plan's DO_SET_HOME, 2 m north, in the launch frame
            gcs.wait(
                "HOME_POSITION",
                lambda m: abs(m.x - 2.0) < 0.01 and abs(m.y) < 0.01,
                timeout_s=5.0,
                what="HOME_POSITION at the home DO_SET_HOME moved 2 m north",
            )
        finally:
            gcs.close()
        sitl.stop()
        log = sitl.log_path

    # every navigation item reached in order (the DO items are done on the way, unreported)
    assert reached == [0, 1, 3, 5, 6, 8, 9, 10, 12], reached
    truth = TruthTrack.read(log)
    reached_at = {
        m["seq"]: t for t, m in messages(log, f"/mavlink/{sitl.sysid}/1/MISSION_ITEM_REACHED")
    }
    # the ROI: at waypoint 5 and during loiter 6 the true heading faces (0, 14)
    for seq in (5, 6):
        sample = truth.at(reached_at[seq] + 0.5)  # inside the item's 1 s hold
        east, north, _ = sample.pos_enu_m
        want = math.degrees(math.atan2(ROI_EN_M[0] - east, ROI_EN_M[1] - north)) % 360.0
        heading = math.degrees(math.pi / 2.0 - sample.euler_rad[2]) % 360.0
        error = abs((heading - want + 180.0) % 360.0 - 180.0)
        assert error < YAW_TOL_DEG, f"item {seq}: heading {heading:.1f}, ROI bearing {want:.1f}"
    # item 5 has no altitude (QGC's null): flown level with item 3, at 3 m; in the calm the
    # altitude settles to millimetres, 0.1 m catches a climb or descent to any other altitude
    level = truth.at(reached_at[5] + 0.5).pos_enu_m[2]
    assert abs(level - 3.0) < 0.1, f"item 5 flown at {level:.2f} m, item 3 at 3 m"
    # CONDITION_YAW 0 deg: facing north after item 8
    heading = math.degrees(math.pi / 2.0 - truth.at(reached_at[8] + 0.5).euler_rad[2]) % 360.0
    assert min(heading, 360.0 - heading) < YAW_TOL_DEG, f"heading {heading:.1f} after yaw to 0"
    # NAV_LOITER_TURNS: one clockwise circle of 1.5 m about (-1.5, 0), from its entry at
    # (0, 0) to the item's end
    after_delay = truth.between(reached_at[9], reached_at[10])
    entry = next(
        i for i, s in enumerate(after_delay) if math.dist(s.pos_enu_m[:2], LOITER_ENTRY_EN_M) < 0.05
    )
    circle = after_delay[entry:]
    worst = max(
        abs(math.dist(s.pos_enu_m[:2], LOITER_CENTRE_EN_M) - LOITER_RADIUS_M) for s in circle
    )
    assert worst < CIRCLE_TOL_M, f"the orbit strays {worst:.3f} m off its circle"
    angles = [
        math.atan2(s.pos_enu_m[1] - LOITER_CENTRE_EN_M[1], s.pos_enu_m[0] - LOITER_CENTRE_EN_M[0])
        for s in circle
    ]
    swept = sum(math.remainder(b - a, math.tau) for a, b in itertools.pairwise(angles))
    assert abs(swept + math.tau) < 0.2, f"swept {math.degrees(swept):.0f} deg, want -360"
    # landed at the home DO_SET_HOME moved 2 m north (item 12 lands there)
    touchdown = truth.touchdown(reached_at[10])
    miss = math.dist(touchdown.sample.pos_enu_m[:2], (0.0, 2.0))
    assert miss < TOUCHDOWN_TOL_M, f"touched down {miss:.2f} m from (0, 2)"
