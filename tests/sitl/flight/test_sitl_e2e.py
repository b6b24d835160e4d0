"""End-to-end: ``mars-sitl run`` (two real processes, real UDP) driven by pymavlink as a GCS.

Each test starts its own SITL on free loopback ports at ``--speed max`` unless it needs wall
time to mean something. Waits are wall-clock with generous limits (a 60 s simulated mission
takes about 10 s of wall time here) and fail with what they last saw.
"""

from __future__ import annotations

import math
import socket
import subprocess
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, SitlPorts, mars_sitl_command, mission_item, running_sitl

from fcu.mission.flight_modes import FlightMode, decode
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane, from_degE7, to_degE7

LTP = LocalTangentPlane()
ACCEPT_RADIUS_M = 0.5
FLIGHT_TIMEOUT_S = 90.0  # a ~40 s simulated mission at >= 1x real time on a loaded machine


def square_mission() -> list[dict[str, float]]:
    return [
        mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0),
        mission_item(1, mavlink2.MAV_CMD_NAV_WAYPOINT, 4.0, 0.0, 3.0, param2=ACCEPT_RADIUS_M),
        mission_item(
            2, mavlink2.MAV_CMD_NAV_WAYPOINT, 4.0, 4.0, 3.0, param1=1.0, param2=ACCEPT_RADIUS_M
        ),
        mission_item(3, mavlink2.MAV_CMD_NAV_WAYPOINT, 0.0, 4.0, 4.0, param2=ACCEPT_RADIUS_M),
        mission_item(4, mavlink2.MAV_CMD_NAV_LAND, 0.0, 4.0, 0.0),
    ]


def item_enu(fields: dict[str, float]) -> tuple[float, float, float]:
    geo = GeoPoint(
        from_degE7(int(fields["x"]), kind="lat"), from_degE7(int(fields["y"]), kind="lon"), 0.0
    )
    east, north, _ = LTP.to_enu(geo)
    return (east, north, float(fields["z"]))


def armed(hb: mavlink2.MAVLink_message) -> bool:
    return bool(hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def in_mode(mode: FlightMode):
    return lambda hb: decode(hb.custom_mode) is mode


def wait_altitude(gcs: GroundStation, up_m: float, tol_m: float, timeout_s: float) -> None:
    gcs.wait(
        "LOCAL_POSITION_NED",
        lambda m: abs(-m.z - up_m) < tol_m,
        timeout_s=timeout_s,
        what=f"altitude {up_m} m +- {tol_m} m",
    )


def wait_disarmed(gcs: GroundStation, timeout_s: float = FLIGHT_TIMEOUT_S) -> None:
    gcs.wait("HEARTBEAT", lambda hb: not armed(hb), timeout_s=timeout_s, what="disarmed")


@pytest.fixture
def sitl():
    with running_sitl() as running:
        yield running


@pytest.fixture
def gcs(sitl):
    station = GroundStation(sitl)
    station.wait_heartbeat()
    yield station
    station.close()


# ---- identity -------------------------------------------------------------------------------


def test_heartbeat_and_autopilot_version(gcs: GroundStation) -> None:
    hb = gcs.wait_heartbeat()
    assert hb.get_srcComponent() == 1 and hb.get_srcSystem() == 1
    assert hb.type == mavlink2.MAV_TYPE_COAXIAL
    assert hb.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC
    assert hb.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not armed(hb)
    assert decode(hb.custom_mode) is not None  # a PX4-layout mode MAVSDK can name

    wanted = (
        mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    )
    for command, param in (
        (mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
        (mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1),  # the legacy request
    ):
        ack = gcs.command(command, param)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        assert (ack.target_system, ack.target_component) == (255, 190)
        version = gcs.wait("AUTOPILOT_VERSION", timeout_s=3.0, what="AUTOPILOT_VERSION")
        assert version.capabilities & wanted == wanted
        assert not version.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_FTP  # not served yet


def test_unknown_command_unsupported_and_refusals_explained(gcs: GroundStation) -> None:
    ack = gcs.command(mavlink2.MAV_CMD_DO_SET_SERVO, 1, 1500)
    assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
    # take off while disarmed: refused, and a STATUSTEXT says why
    ack = gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 3.0)
    assert ack.result in (mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED)
    gcs.wait_statustext("takeoff refused: disarmed")
    ack = gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == mavlink2.MAV_RESULT_DENIED  # no mission uploaded
    ack = gcs.set_mode(4, 9)  # AUTO.PRECLAND: a PX4 mode this vehicle does not fly
    assert ack.result == mavlink2.MAV_RESULT_DENIED


# ---- missions -------------------------------------------------------------------------------


def _fields_equal(sent: dict[str, float], got: mavlink2.MAVLink_message) -> bool:
    for name, value in sent.items():
        received = getattr(got, name)
        if name == "current":
            continue
        if isinstance(value, float) and math.isnan(value):
            if not math.isnan(received):
                return False
        elif received != pytest.approx(value, rel=1e-6):
            return False
    return True


def test_mission_upload_download_clear(gcs: GroundStation) -> None:
    mission = square_mission()
    assert gcs.upload_mission(mission) == mavlink2.MAV_MISSION_ACCEPTED
    downloaded = gcs.download_mission()
    assert len(downloaded) == len(mission)
    for sent, got in zip(mission, downloaded, strict=True):
        assert _fields_equal(sent, got), f"item {sent['seq']}: sent {sent}, got {got}"
    current = gcs.wait(
        "MISSION_CURRENT", lambda m: m.total == len(mission), timeout_s=3.0, what="total"
    )
    assert current.mission_state == mavlink2.MISSION_STATE_NOT_STARTED

    gcs.mav.mission_clear_all_send(1, 1, 0)
    ack = gcs.wait("MISSION_ACK", timeout_s=3.0, what="MISSION_ACK of the clear")
    assert ack.type == mavlink2.MAV_MISSION_ACCEPTED
    assert gcs.download_mission() == []


@pytest.mark.parametrize(
    ("change", "result"),
    [
        (
            {"frame": mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT},
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        ({"command": mavlink2.MAV_CMD_DO_SET_SERVO}, mavlink2.MAV_MISSION_UNSUPPORTED),
        ({"param1": -5.0}, mavlink2.MAV_MISSION_INVALID_PARAM1),
        ({"x": 95 * 10**7}, mavlink2.MAV_MISSION_INVALID_PARAM5_X),
        ({"z": math.inf}, mavlink2.MAV_MISSION_INVALID_PARAM7),
    ],
)
def test_invalid_mission_refused_and_old_kept(
    gcs: GroundStation, change: dict[str, float], result: int
) -> None:
    old = square_mission()
    assert gcs.upload_mission(old) == mavlink2.MAV_MISSION_ACCEPTED
    bad = square_mission()[:3]
    bad[1] = {**bad[1], **change}
    assert gcs.upload_mission(bad) == result
    kept = gcs.download_mission()
    assert [m.command for m in kept] == [f["command"] for f in old]
    gcs.wait_statustext("mission rejected: item 1")


def test_mission_flown_item_by_item_lands_and_disarms(gcs: GroundStation) -> None:
    mission = square_mission()
    assert gcs.upload_mission(mission) == mavlink2.MAV_MISSION_ACCEPTED
    assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, len(mission) - 1).result == 0
    gcs.wait("HEARTBEAT", in_mode(FlightMode.MISSION), timeout_s=5.0, what="mode MISSION")
    wait_disarmed(gcs)

    assert [seq for seq, _ in gcs.reached] == list(range(len(mission)))
    for (seq, pos_ned), sent in zip(gcs.reached, mission, strict=True):
        assert pos_ned is not None
        east, north, up = pos_ned[1], pos_ned[0], -pos_ned[2]
        want = item_enu(sent)
        if sent["command"] == mavlink2.MAV_CMD_NAV_LAND:
            want = (want[0], want[1], 0.0)
        # The vehicle is reported within the item's acceptance radius (plus 5 cm: telemetry is
        # sampled at 50 Hz wall time, so the position read can be up to one sample old).
        error = math.dist((east, north, up), want)
        assert error < ACCEPT_RADIUS_M + 0.05, f"item {seq}: {error:.3f} m from {want}"
    landed = gcs.wait("EXTENDED_SYS_STATE", timeout_s=5.0, what="landed state")
    assert landed.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
    done = gcs.wait("MISSION_CURRENT", timeout_s=3.0, what="mission state")
    assert done.mission_state == mavlink2.MISSION_STATE_COMPLETE


def test_hold_then_rtl(gcs: GroundStation) -> None:
    long_leg = [
        mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0),
        mission_item(1, mavlink2.MAV_CMD_NAV_WAYPOINT, 20.0, 0.0, 3.0, param2=ACCEPT_RADIUS_M),
        mission_item(2, mavlink2.MAV_CMD_NAV_LAND, 20.0, 0.0, 0.0),
    ]
    assert gcs.upload_mission(long_leg) == mavlink2.MAV_MISSION_ACCEPTED
    assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 2).result == 0  # arms too (PX4)
    gcs.wait("MISSION_CURRENT", lambda m: m.seq == 1, timeout_s=30.0, what="the leg to item 1")
    gcs.wait("LOCAL_POSITION_NED", lambda m: m.y > 3.0, timeout_s=30.0, what="east 3 m")

    assert gcs.set_mode(4, 3).result == mavlink2.MAV_RESULT_ACCEPTED  # AUTO.LOITER
    gcs.wait("HEARTBEAT", in_mode(FlightMode.HOLD), timeout_s=5.0, what="mode HOLD")
    # brakes to a stop well short of the waypoint, and stays there
    still = gcs.wait(
        "LOCAL_POSITION_NED",
        lambda m: math.hypot(m.vx, m.vy) < 0.05,
        timeout_s=20.0,
        what="horizontal speed below 5 cm/s",
    )
    assert still.y < 15.0
    later = gcs.wait(
        "LOCAL_POSITION_NED",
        lambda m: m.time_boot_ms > still.time_boot_ms + 3000,
        timeout_s=20.0,
        what="3 simulated seconds of hold",
    )
    drift = math.hypot(later.x - still.x, later.y - still.y)
    assert drift < 0.05, f"drifted {drift:.3f} m while holding"

    assert gcs.set_mode(4, 5).result == mavlink2.MAV_RESULT_ACCEPTED  # AUTO.RTL
    gcs.wait("HEARTBEAT", in_mode(FlightMode.RTL), timeout_s=5.0, what="mode RTL")
    wait_disarmed(gcs)
    home = gcs.latest["LOCAL_POSITION_NED"]
    assert math.hypot(home.x, home.y) < ACCEPT_RADIUS_M, f"landed at {home}"
    assert -home.z < 0.05


# ---- parameters -----------------------------------------------------------------------------


def fetch_all_params(gcs: GroundStation) -> dict[str, mavlink2.MAVLink_message]:
    gcs.mav.param_request_list_send(1, 1)
    params: dict[str, mavlink2.MAVLink_message] = {}
    first = gcs.wait("PARAM_VALUE", timeout_s=5.0, what="the first PARAM_VALUE")
    params[first.param_id] = first
    deadline = time.monotonic() + 10.0
    while len(params) < first.param_count and time.monotonic() < deadline:
        msg = gcs.receive(0.5)
        if msg is not None and msg.get_type() == "PARAM_VALUE" and msg.get_srcComponent() == 1:
            params[msg.param_id] = msg
    assert len(params) == first.param_count, f"got {len(params)} of {first.param_count}"
    return params


def test_parameters_list_get_set_refuse(gcs: GroundStation) -> None:
    params = fetch_all_params(gcs)
    assert {"CTRL_TYPE", "FS_GCS_TIMEOUT", "FS_GCS_ACTION", "NAV_SPEED", "VEH_MASS"} <= set(params)
    assert sorted(p.param_index for p in params.values()) == list(range(len(params)))

    gcs.mav.param_request_read_send(1, 1, b"NAV_SPEED", -1)
    read = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "NAV_SPEED", timeout_s=3.0, what="read")
    assert read.param_value == params["NAV_SPEED"].param_value

    echo = gcs.param_set("NAV_SPEED", 1.5, mavlink2.MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == pytest.approx(1.5)
    # out of range and NaN: refused, echoed with the value in force, and explained
    for bad in (1e6, math.nan):
        echo = gcs.param_set("NAV_SPEED", bad, mavlink2.MAV_PARAM_TYPE_REAL32)
        assert echo.param_value == pytest.approx(1.5)
    gcs.wait_statustext("NAV_SPEED")
    # an INT32 travels bytewise (what MAVSDK sends for PX4-like autopilots)
    echo = gcs.param_set("CTRL_TYPE", 1, mavlink2.MAV_PARAM_TYPE_INT32)
    assert echo.param_type == mavlink2.MAV_PARAM_TYPE_INT32
    assert int.from_bytes(__import__("struct").pack("<f", echo.param_value), "little") == 1


def test_in_flight_telemetry_and_ctrl_type_refused(gcs: GroundStation) -> None:
    assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 2.0).result == 0
    wait_altitude(gcs, 2.0, 0.1, timeout_s=30.0)
    # in flight the FESO estimate is streamed, and the health MAVSDK checks is reported
    estimate = gcs.wait(
        "DEBUG_FLOAT_ARRAY",
        lambda m: m.name == "FESO_DIST",
        timeout_s=3.0,
        what="the FESO disturbance estimate",
    )
    assert all(math.isfinite(v) for v in estimate.data[:3]), estimate.data[:3]
    status = gcs.wait("SYS_STATUS", timeout_s=3.0, what="SYS_STATUS")
    needed = (
        mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    )
    assert status.onboard_control_sensors_health & needed == needed
    echo = gcs.param_set("CTRL_TYPE", 2, mavlink2.MAV_PARAM_TYPE_INT32)
    assert int.from_bytes(__import__("struct").pack("<f", echo.param_value), "little") == 0
    gcs.wait("STATUSTEXT", lambda m: "on the ground" in m.text, timeout_s=3.0, what="refusal text")


def test_simulator_parameters_reached_through_the_fcu(gcs: GroundStation) -> None:
    # the simulator is component 25 behind the FCU's HIL link; routing forwards both ways.
    # As a GCS does, discover the component (its forwarded heartbeat) before addressing it:
    # a message for a component nobody has seen yet is dropped (MAVLink routing).
    gcs.wait(
        "HEARTBEAT", timeout_s=5.0, what="the simulator's forwarded heartbeat", from_component=25
    )
    gcs.mav.param_request_read_send(1, 25, b"SIM_ACC_RND", -1)
    value = gcs.wait(
        "PARAM_VALUE",
        lambda m: m.param_id == "SIM_ACC_RND",
        timeout_s=5.0,
        what="the simulator's SIM_ACC_RND",
        from_component=25,
    )
    assert value.param_value == pytest.approx(0.05)


# ---- failsafe -------------------------------------------------------------------------------


def test_gcs_loss_triggers_rtl_after_timeout() -> None:
    with running_sitl(speed="1") as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        timeout_s = 2.0  # the smallest FS_GCS_TIMEOUT, to keep the test short
        gcs.param_set("FS_GCS_TIMEOUT", timeout_s, mavlink2.MAV_PARAM_TYPE_REAL32)
        loiter = [
            mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 2.0),
            mission_item(1, mavlink2.MAV_CMD_NAV_LOITER_TIME, 0.0, 0.0, 2.0, param1=120.0),
        ]
        assert gcs.upload_mission(loiter) == mavlink2.MAV_MISSION_ACCEPTED
        assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 1).result == 0
        wait_altitude(gcs, 2.0, 0.2, timeout_s=30.0)
        gcs.heartbeats = False
        silent_since = time.monotonic()
        gcs.wait("HEARTBEAT", in_mode(FlightMode.RTL), timeout_s=10.0, what="failsafe RTL")
        fired_after = time.monotonic() - silent_since
        # not before the timeout (our last heartbeat may be up to 1 s older than the
        # silence: -1 s), and within the FCU's 1 Hz heartbeat plus scheduling slack (+1.5 s)
        assert timeout_s - 1.0 <= fired_after <= timeout_s + 1.5, f"fired after {fired_after}"
        assert any("GCS link lost" in text for text in gcs.statustexts)
        gcs.close()


# ---- several vehicles, start/stop -----------------------------------------------------------


def test_two_instances_side_by_side() -> None:
    with running_sitl(sysid=1) as first, running_sitl(sysid=2) as second:
        for sitl in (first, second):
            gcs = GroundStation(sitl)
            hb = gcs.wait_heartbeat()
            assert hb.get_srcSystem() == sitl.sysid
            gcs.wait_armable()  # the pre-arm health bit: this vehicle's simulator data came
            assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
            gcs.wait("HEARTBEAT", armed, timeout_s=5.0, what=f"vehicle {sitl.sysid} armed")
            gcs.close()


def test_port_taken_is_one_sentence() -> None:
    ports = SitlPorts.free()
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", ports.sim))
    try:
        done = subprocess.run(
            mars_sitl_command(
                "run",
                f"--sim-port={ports.sim}",
                f"--gcs-bind-port={ports.gcs_bind}",
                f"--api-bind-port={ports.api_bind}",
            ),
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        blocker.close()
    assert done.returncode != 0
    assert "Traceback" not in done.stderr
    assert f"{ports.sim} is already in use" in done.stderr
    assert done.stderr.strip().count("\n") == 0, done.stderr


# ---- commands, rates, routing, bad input ----------------------------------------------------


def count_messages(gcs: GroundStation, kind: str, seconds: float) -> int:
    end = time.monotonic() + seconds
    count = 0
    while time.monotonic() < end:
        msg = gcs.receive(end - time.monotonic())
        if msg is not None and msg.get_type() == kind and msg.get_srcComponent() == 1:
            count += 1
    return count


def test_message_interval_and_requested_messages(gcs: GroundStation) -> None:
    attitude = mavlink2.MAVLINK_MSG_ID_ATTITUDE
    default = count_messages(gcs, "ATTITUDE", 2.0)
    assert 70 <= default <= 110, default  # PX4 SITL's 50 Hz on the GCS link, +-30 % slack
    ack = gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, attitude, 200_000)  # 5 Hz
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    slow = count_messages(gcs, "ATTITUDE", 2.0)
    assert 7 <= slow <= 13, slow  # 10 expected; one late or early message either side
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 244, attitude).result == 0
    interval = gcs.wait("MESSAGE_INTERVAL", timeout_s=3.0, what="MESSAGE_INTERVAL")
    assert (interval.message_id, interval.interval_us) == (attitude, 200_000)
    assert gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, attitude, -1).result == 0
    count_messages(gcs, "ATTITUDE", 0.2)  # messages already in flight
    assert count_messages(gcs, "ATTITUDE", 1.0) == 0
    ack = gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000)
    assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED

    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 242).result == 0
    home = gcs.wait("HOME_POSITION", timeout_s=3.0, what="HOME_POSITION")
    assert (home.latitude, home.longitude) == (
        to_degE7(LTP.home.lat_deg, kind="lat"),
        to_degE7(LTP.home.lon_deg, kind="lon"),
    )


def test_takeoff_reposition_and_forced_disarm(gcs: GroundStation) -> None:
    assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    ack = gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 3.0)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    wait_altitude(gcs, 3.0, 0.05, timeout_s=30.0)
    gcs.wait("HEARTBEAT", in_mode(FlightMode.HOLD), timeout_s=10.0, what="HOLD after takeoff")

    target = LTP.to_geo((3.0, 2.0, 0.0))  # 3 m east, 2 m north, then 4 m above home
    gcs.mav.command_int_send(
        1,
        1,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_CMD_DO_REPOSITION,
        0,
        0,
        -1.0,
        0.0,
        0.0,
        math.nan,
        to_degE7(target.lat_deg, kind="lat"),
        to_degE7(target.lon_deg, kind="lon"),
        4.0,
    )
    ack = gcs.wait("COMMAND_ACK", lambda m: m.command == 192, timeout_s=5.0, what="reposition ACK")
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    gcs.wait(
        "LOCAL_POSITION_NED",
        lambda m: (
            math.dist((m.y, m.x, -m.z), (3.0, 2.0, 4.0)) < 0.05 and math.hypot(m.vx, m.vy) < 0.02
        ),
        timeout_s=40.0,
        what="at rest at the reposition target within 5 cm",
    )
    # PX4's reposition ends holding at the target
    gcs.wait("HEARTBEAT", in_mode(FlightMode.HOLD), timeout_s=5.0, what="HOLD at the target")

    ack = gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == mavlink2.MAV_RESULT_DENIED
    gcs.wait_statustext("disarm refused: in air")
    ack = gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # kill switch
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    wait_disarmed(gcs, timeout_s=5.0)


def test_mission_in_mixed_frames_from_a_set_current_item(gcs: GroundStation) -> None:
    home_alt_m = LTP.home.alt_m
    local_ned = {  # LOCAL_NED: x north, y east in metres x 1e4, z down in metres
        **mission_item(2, mavlink2.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, param2=0.3),
        "frame": mavlink2.MAV_FRAME_LOCAL_NED,
        "x": 3 * 10_000,
        "y": 2 * 10_000,
        "z": -2.5,
    }
    global_abs = mission_item(4, mavlink2.MAV_CMD_NAV_WAYPOINT, -2.0, 1.0, 0.0, param2=0.3)
    global_abs.update(frame=mavlink2.MAV_FRAME_GLOBAL_INT, z=home_alt_m + 3.5)
    speed = {
        **mission_item(3, mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0.0, 0.0, 0.0),
        "frame": mavlink2.MAV_FRAME_MISSION,
        "param1": 1.0,
        "param2": 1.0,
        "param3": -1.0,
        "x": 0,
        "y": 0,
    }
    mission = [
        mission_item(0, mavlink2.MAV_CMD_NAV_WAYPOINT, 9.0, 9.0, 3.0),  # skipped by set current
        mission_item(1, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 2.5),
        local_ned,
        speed,
        global_abs,
        {**mission_item(5, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0), "x": 0, "y": 0},
    ]
    assert gcs.upload_mission(mission) == mavlink2.MAV_MISSION_ACCEPTED
    gcs.mav.mission_set_current_send(1, 1, 1)
    gcs.wait("MISSION_CURRENT", lambda m: m.seq == 1, timeout_s=3.0, what="current item 1")
    assert gcs.command(mavlink2.MAV_CMD_MISSION_START).result == 0  # NaN first: the current
    wait_disarmed(gcs)
    # DO items are done, not reached: PX4 reports MISSION_ITEM_REACHED for NAV items only
    assert [seq for seq, _ in gcs.reached] == [1, 2, 4, 5]
    expected_enu = {2: (2.0, 3.0, 2.5), 4: (-2.0, 1.0, 3.5)}
    for seq, pos_ned in gcs.reached:
        if seq in expected_enu:
            assert pos_ned is not None
            got = (pos_ned[1], pos_ned[0], -pos_ned[2])
            error = math.dist(got, expected_enu[seq])
            assert error < 0.3 + 0.05, f"item {seq} reached {error:.3f} m away"  # radius + lag
    home = gcs.latest["LOCAL_POSITION_NED"]
    assert math.hypot(home.x, home.y) < ACCEPT_RADIUS_M  # RTL landed at home


def test_hil_traffic_stays_off_the_gcs_link(gcs: GroundStation) -> None:
    end = time.monotonic() + 2.5
    kinds: set[tuple[str, int]] = set()
    while time.monotonic() < end:
        msg = gcs.receive(end - time.monotonic())
        if msg is not None:
            kinds.add((msg.get_type(), msg.get_srcComponent()))
    hil = {"HIL_SENSOR", "HIL_STATE_QUATERNION", "ODOMETRY", "HIL_ACTUATOR_CONTROLS"}
    assert not {kind for kind, _ in kinds} & hil
    assert ("HEARTBEAT", 25) in kinds  # the simulator's own heartbeat is forwarded


def test_malformed_input_is_counted_not_fatal(sitl, gcs: GroundStation) -> None:
    rng = __import__("random").Random(3)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for size in (0, 1, 7, 64, 280, 1500):  # empty, tiny, garbage, longer than any frame
            raw.sendto(
                bytes(rng.randrange(256) for _ in range(size)), ("127.0.0.1", sitl.ports.gcs_bind)
            )
        good = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(
            mavlink2.MAVLink(None, 200, 1)
        )
        raw.sendto(good[:-3], ("127.0.0.1", sitl.ports.gcs_bind))  # truncated
        raw.sendto(good[:-1] + bytes([good[-1] ^ 0xFF]), ("127.0.0.1", sitl.ports.gcs_bind))  # CRC
        raw.sendto(b"garbage", ("127.0.0.1", sitl.ports.sim))  # a stranger on the HIL port
    # commands full of NaN and nonsense are answered, not fatal
    for command in (
        mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
        mavlink2.MAV_CMD_DO_SET_MODE,
        mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT,
        mavlink2.MAV_CMD_DO_REPOSITION,
        mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
        mavlink2.MAV_CMD_REQUEST_MESSAGE,
        mavlink2.MAV_CMD_MISSION_START,
    ):
        ack = gcs.command(command, *([math.nan] * 7))
        assert ack.result != mavlink2.MAV_RESULT_ACCEPTED or command in (
            mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT,  # NaN = keep the current item
        ), (command, ack.result)
    gcs.param_set("NAV_SPEED", math.inf, mavlink2.MAV_PARAM_TYPE_REAL32)
    gcs.mav.param_set_send(1, 1, b"A_NAME_OF_16_CHR", 1.0, mavlink2.MAV_PARAM_TYPE_REAL32)
    gcs.wait_statustext("unknown parameter")
    # still flying its services and its lockstep
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148).result == 0
    gcs.wait("AUTOPILOT_VERSION", timeout_s=3.0, what="AUTOPILOT_VERSION after bad input")
    t0 = gcs.wait("SYSTEM_TIME", timeout_s=3.0, what="FCU time").time_boot_ms
    t1 = gcs.wait("SYSTEM_TIME", lambda m: m.time_boot_ms > t0, timeout_s=3.0, what="time on")
    assert t1.time_boot_ms > t0
    assert sitl.process.poll() is None
