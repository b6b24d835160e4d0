"""Interoperability: MAVSDK-Python 4.x (its own native MAVSDK core) flies mars-sitl.

One ``mars-sitl run --speed max`` and one MAVSDK instance serve the whole module, connected the
way MAVSDK scripts connect to PX4 SITL: ``udpin://`` on the port the FCU's API link sends to
(14540 by default, a free port here). MAVSDK classifies our ``MAV_AUTOPILOT_GENERIC`` FCU as
"unknown autopilot" and therefore speaks PX4 modes to it (mavlink-protocol.md §3.2-3.5).

The tests run in file order: the ground tests first (discovery, telemetry, parameters, mission
transfers), then the flights, then the gust upload (so that the flights fly in calm air). Every
flight test starts and ends landed and disarmed, and checks that it does. Every MAVSDK call that
fails turns into an assertion carrying the result MAVSDK reported and the vehicle's recent
STATUSTEXTs; every wait polls MAVSDK's telemetry with a wall-clock limit and reports the last
value it saw.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import pytest
from mavsdk import (
    Autopilot,
    ComponentType,
    Configuration,
    ConnectionResult,
    Mavsdk,
    MavsdkError,
    System,
    Vehicle,
)
from mavsdk.plugins.action import Action
from mavsdk.plugins.failure import Failure, FailureError, FailureResult, FailureType, FailureUnit
from mavsdk.plugins.ftp import Ftp, FtpResult
from mavsdk.plugins.mission import Mission, MissionPlan
from mavsdk.plugins.mission import MissionItem as PlanItem
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw import MissionRaw
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry
from sitl_harness import Sitl, running_sitl

from gcs.fly import DEFAULT_MISSION_PATH
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane
from sim_bridge.environment.gust_profile import bundled_profile_path

BUNDLED_PLAN = DEFAULT_MISSION_PATH
GUST_EXAMPLE = bundled_profile_path("S1_light")
LTP = LocalTangentPlane()
HOME_LAT_DEG, HOME_LON_DEG = 18.4447, 77.4508  # the default home (Jezero crater)
SIM_COMPONENT_ID = 25

DISCOVERY_TIMEOUT_S = 20.0  # two Python processes and the MAVSDK core on a loaded 2-core box
TELEMETRY_TIMEOUT_S = 10.0
FLIGHT_TIMEOUT_S = 90.0  # a ~30 s simulated flight at >= 1x real time on a loaded machine
FTP_TIMEOUT_S = 30.0
POLL_S = 0.05
MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF = 16, 21, 22
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_CMD_DO_CHANGE_SPEED = 178

T = TypeVar("T")


# ---- the client session ------------------------------------------------------------------


@dataclass
class Drone:
    """A MAVSDK session on the vehicle: its plugins and every STATUSTEXT MAVSDK passed on."""

    sitl: Sitl
    mavsdk: Mavsdk
    system: System
    telemetry: Telemetry
    action: Action
    mission_raw: MissionRaw
    mission: Mission
    param: Param
    ftp: Ftp
    texts: list[str] = field(default_factory=list)
    landed_states: list[LandedState] = field(default_factory=list)  # each change, in order
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_text(self, status: Any, _user_data: Any) -> None:
        with self.lock:
            self.texts.append(status.text)

    def on_landed_state(self, state: LandedState, _user_data: Any) -> None:
        with self.lock:
            if not self.landed_states or self.landed_states[-1] != state:
                self.landed_states.append(state)

    def landed_history(self) -> list[LandedState]:
        with self.lock:
            return list(self.landed_states)

    def recent_texts(self, count: int = 6) -> list[str]:
        with self.lock:
            return self.texts[-count:]

    def call(self, what: str, fn: Callable[..., T], *args: Any) -> T:
        """``fn(*args)``; a MAVSDK error fails the test with the result MAVSDK reported."""
        try:
            return fn(*args)
        except MavsdkError as exc:
            raise AssertionError(
                f"{what}: MAVSDK reported {exc}; recent STATUSTEXT {self.recent_texts()}"
            ) from None

    def wait(
        self, what: str, read: Callable[[], T], ok: Callable[[T], bool], timeout_s: float
    ) -> T:
        """Poll ``read()`` until ``ok``; on timeout fail with the last value read."""
        start = time.monotonic()
        polls = 0
        while True:
            value = self.call(what, read)
            polls += 1
            if ok(value):
                return value
            waited = time.monotonic() - start
            if waited > timeout_s or polls > timeout_s / POLL_S * 4:
                raise AssertionError(
                    f"{what}: not within {timeout_s:g} s ({waited:.1f} s, {polls} polls); "
                    f"last value {value}; recent STATUSTEXT {self.recent_texts()}"
                )
            time.sleep(POLL_S)

    def wait_mode(self, mode: FlightMode, timeout_s: float = TELEMETRY_TIMEOUT_S) -> None:
        self.wait(
            f"flight mode {mode.name}", self.telemetry.flight_mode, lambda m: m == mode, timeout_s
        )

    def wait_armable(self, timeout_s: float = TELEMETRY_TIMEOUT_S) -> Any:
        """MAVSDK's health says armable (the FCU's estimator levelled and settled on the pad):
        a test arms after this, not after whatever test happened to run before it."""
        return self.wait(
            "health: local position ok and armable",
            self.telemetry.health,
            lambda h: h.is_local_position_ok and h.is_armable,
            timeout_s,
        )

    def wait_armed(self, armed: bool, timeout_s: float = TELEMETRY_TIMEOUT_S) -> None:
        self.wait(
            "armed" if armed else "disarmed", self.telemetry.armed, lambda a: a == armed, timeout_s
        )

    def wait_relative_altitude(self, up_m: float, tol_m: float, timeout_s: float) -> Any:
        return self.wait(
            f"relative altitude {up_m} +- {tol_m} m",
            self.telemetry.position,
            lambda p: abs(p.relative_altitude_m - up_m) < tol_m,
            timeout_s,
        )

    def wait_landed_disarmed(self, timeout_s: float = FLIGHT_TIMEOUT_S) -> None:
        self.wait(
            "landed and disarmed",
            lambda: (self.telemetry.landed_state(), self.telemetry.armed()),
            lambda s: s == (LandedState.ON_GROUND, False),
            timeout_s,
        )

    def enu(self) -> tuple[float, float, float]:
        """The reported position as ENU metres around the default home."""
        pos = self.telemetry.position()
        east, north, _ = LTP.to_enu(GeoPoint(pos.latitude_deg, pos.longitude_deg, 0.0))
        return (east, north, pos.relative_altitude_m)


def lat_lon(east_m: float, north_m: float) -> tuple[float, float]:
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return geo.lat_deg, geo.lon_deg


@pytest.fixture(scope="module")
def sitl() -> Iterator[Sitl]:
    """The module's run; unlogged (a logged run of this module writes ~60 MB, and reading it
    back costs more than all the ground tests: MAVSDK's STATUSTEXTs carry the evidence)."""
    with running_sitl(speed="max") as running:
        yield running


@contextlib.contextmanager
def drone_session(sitl: Sitl) -> Iterator[Drone]:
    """MAVSDK connected to ``sitl``'s API link, its plugins, STATUSTEXT and landed-state
    subscriptions; destroyed on exit."""
    core = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        url = f"udpin://127.0.0.1:{sitl.ports.api_remote}"
        result = core.add_any_connection(url)
        assert result == ConnectionResult.SUCCESS, f"add_any_connection({url}): {result!r}"
        started = time.monotonic()
        system = core.first_autopilot(DISCOVERY_TIMEOUT_S)
        assert system is not None, (
            f"MAVSDK found no autopilot on {url} within {DISCOVERY_TIMEOUT_S:g} s "
            f"({time.monotonic() - started:.1f} s); sitl stdout {sitl.lines[-4:]}"
        )
        session = Drone(
            sitl,
            core,
            system,
            Telemetry(system),
            Action(system),
            MissionRaw(system),
            Mission(system),
            Param(system),
            Ftp(system),
        )
        session.telemetry.subscribe_status_text(session.on_text)
        session.telemetry.subscribe_landed_state(session.on_landed_state)
        # EXTENDED_SYS_STATE comes at 1 Hz wall clock by default (the rate MAVSDK's Action
        # asks for); at --speed max a 2 m landing lasts well under a second of wall time, so
        # ask for 10 Hz the MAVSDK way (SET_MESSAGE_INTERVAL), as a script at speed would
        session.call("landed-state rate 10 Hz", session.telemetry.set_rate_landed_state, 10.0)
        yield session
    finally:
        core.destroy()


@pytest.fixture(scope="module")
def drone(sitl: Sitl) -> Iterator[Drone]:
    with drone_session(sitl) as session:
        yield session


@pytest.fixture
def landed(drone: Drone) -> Drone:
    """A flight test starts on the ground, disarmed. A previous test that failed in the air
    is landed first, so that its failure is not repeated by every test after it."""
    if drone.telemetry.armed():
        try:
            drone.action.land()
        except MavsdkError as exc:
            print(f"landing what a failed test left in the air: {exc}")
    drone.wait_landed_disarmed()
    return drone


# ---- discovery and telemetry ---------------------------------------------------------------


def test_mavsdk_discovers_a_generic_multicopter_autopilot(drone: Drone) -> None:
    """Given the FCU's heartbeat, MAVSDK sees an autopilot (compid 1) of the GENERIC kind, of
    vehicle type multicopter (MAV_TYPE_COAXIAL), and the simulator component behind it."""
    system = drone.system
    # MAVSDK creates the system on the first message from it, which need not be a HEARTBEAT
    # (1 Hz); the vehicle type and the connected state come with the first heartbeat
    kind = drone.wait(
        "connected, vehicle type from the FCU heartbeat",
        lambda: (system.is_connected(), system.vehicle_type()),
        lambda s: s == (True, Vehicle.MULTICOPTER),
        TELEMETRY_TIMEOUT_S,
    )
    assert kind == (True, Vehicle.MULTICOPTER), kind
    assert system.has_autopilot()
    assert system.get_system_id() == drone.sitl.sysid
    assert system.autopilot_type() == Autopilot.GENERIC, system.autopilot_type()
    ids = drone.wait(
        "the simulator component (25) seen through the FCU",
        system.component_ids,
        lambda ids: 1 in ids and SIM_COMPONENT_ID in ids,
        TELEMETRY_TIMEOUT_S,
    )
    assert ids.count(1) == 1, ids


def test_mavsdk_reads_position_attitude_mode_armed_landed_and_home(drone: Drone) -> None:
    """Given the vehicle on its pad at the default home, MAVSDK's telemetry says so."""
    pos = drone.wait(
        "a position at the default home",
        drone.telemetry.position,
        lambda p: (
            abs(p.latitude_deg - HOME_LAT_DEG) < 1e-4 and abs(p.longitude_deg - HOME_LON_DEG) < 1e-4
        ),
        TELEMETRY_TIMEOUT_S,
    )
    assert abs(pos.relative_altitude_m) < 0.3, pos
    home = drone.wait(
        "HOME_POSITION at the default home",
        drone.telemetry.home,
        lambda h: (
            abs(h.latitude_deg - HOME_LAT_DEG) < 1e-4 and abs(h.longitude_deg - HOME_LON_DEG) < 1e-4
        ),
        TELEMETRY_TIMEOUT_S,
    )
    assert math.isfinite(home.absolute_altitude_m), home
    att = drone.wait(
        "an attitude",
        drone.telemetry.attitude_euler,
        lambda a: math.isfinite(a.roll_deg) and a.timestamp_us > 0,
        TELEMETRY_TIMEOUT_S,
    )
    assert abs(att.roll_deg) < 5 and abs(att.pitch_deg) < 5, att
    assert -180 <= att.yaw_deg <= 360, att
    mode = drone.wait(
        "a PX4-decoded flight mode",
        drone.telemetry.flight_mode,
        lambda m: m not in (FlightMode.UNKNOWN,),
        TELEMETRY_TIMEOUT_S,
    )
    assert mode in (FlightMode.HOLD, FlightMode.READY, FlightMode.POSCTL), mode
    drone.wait("disarmed", drone.telemetry.armed, lambda a: a is False, TELEMETRY_TIMEOUT_S)
    drone.wait(
        "landed state ON_GROUND",
        drone.telemetry.landed_state,
        lambda s: s == LandedState.ON_GROUND,
        TELEMETRY_TIMEOUT_S,
    )
    assert drone.telemetry.in_air() is False


# ---- parameters ----------------------------------------------------------------------------


def test_mavsdk_gets_and_sets_float_and_int_parameters(drone: Drone) -> None:
    """Given NAV_SPEED (REAL32), CTRL_TYPE and FS_GCS_ACTION (INT32, bytewise encoding), MAVSDK
    reads them one by one and in the full list, writes new values, reads the new values back,
    and puts the old ones back."""
    param = drone.param
    speed = drone.call("get NAV_SPEED", param.get_param_float, "NAV_SPEED")
    assert 0 < speed < 20, speed
    drone.call("set NAV_SPEED", param.set_param_float, "NAV_SPEED", speed + 0.25)
    try:
        again = drone.call("get NAV_SPEED back", param.get_param_float, "NAV_SPEED")
        assert again == pytest.approx(speed + 0.25, abs=1e-5), (speed, again)
    finally:
        drone.call("restore NAV_SPEED", param.set_param_float, "NAV_SPEED", speed)
    everything = drone.call("get all parameters", param.get_all_params)
    ints = {p.name: p.value for p in everything.int_params}
    floats = {p.name: p.value for p in everything.float_params}
    assert "NAV_SPEED" in floats and "CTRL_TYPE" in ints, (sorted(ints), sorted(floats))
    assert floats["NAV_SPEED"] == pytest.approx(speed, abs=1e-6), floats["NAV_SPEED"]
    ctrl = drone.call("get CTRL_TYPE", param.get_param_int, "CTRL_TYPE")
    assert ctrl == ints["CTRL_TYPE"], (ctrl, ints["CTRL_TYPE"])
    # an INT32 written and read back: the GCS-loss action (2 RTL -> 1 hold), put back at once
    action = drone.call("get FS_GCS_ACTION", param.get_param_int, "FS_GCS_ACTION")
    other = 1 if action != 1 else 2
    drone.call("set FS_GCS_ACTION", param.set_param_int, "FS_GCS_ACTION", other)
    try:
        back = drone.call("get FS_GCS_ACTION back", param.get_param_int, "FS_GCS_ACTION")
        assert back == other, (action, other, back)
    finally:
        drone.call("restore FS_GCS_ACTION", param.set_param_int, "FS_GCS_ACTION", action)


# ---- failure injection ---------------------------------------------------------------------


def test_failure_plugin_denied_until_sys_failure_en_then_injects(drone: Drone) -> None:
    """Given SYS_FAILURE_EN 0 (the default), MAVSDK's Failure plugin gets DENIED: MAVSDK 4.x
    reads SYS_FAILURE_EN itself only from a PX4 autopilot (failure_impl.cpp) and sends the
    command to any other, so the refusal is the FCU's own, with its reason by STATUSTEXT.
    Once MAVSDK set SYS_FAILURE_EN to 1, inject(VIO, OFF, 0) succeeds and the FCU says so, a
    unit the vehicle lacks (GPS) is UNSUPPORTED, and OK clears it; SYS_FAILURE_EN is put back
    to 0 whatever happens, so the flights below fly without failures."""
    failure = Failure(drone.system)

    def inject(unit: FailureUnit, kind: FailureType) -> FailureResult:
        try:
            return failure.inject(unit, kind, 0)
        except FailureError as exc:
            return exc.result

    param = drone.param
    assert drone.call("get SYS_FAILURE_EN", param.get_param_int, "SYS_FAILURE_EN") == 0
    refused = inject(FailureUnit.SENSOR_VIO, FailureType.OFF)
    assert refused == FailureResult.DENIED, refused
    drone.wait(
        "STATUSTEXT 'failure injection disabled (SYS_FAILURE_EN = 0)'",
        lambda: list(drone.texts),
        lambda texts: "failure injection disabled (SYS_FAILURE_EN = 0)" in texts,
        TELEMETRY_TIMEOUT_S,
    )
    drone.call("set SYS_FAILURE_EN 1", param.set_param_int, "SYS_FAILURE_EN", 1)
    try:
        injected = inject(FailureUnit.SENSOR_VIO, FailureType.OFF)
        assert injected == FailureResult.SUCCESS, injected
        drone.wait(
            "STATUSTEXT 'failure injected: vio off'",
            lambda: list(drone.texts),
            lambda texts: any("failure injected: vio off" in t for t in texts),
            TELEMETRY_TIMEOUT_S,
        )
        gps = inject(FailureUnit.SENSOR_GPS, FailureType.OFF)
        assert gps == FailureResult.UNSUPPORTED, gps
        cleared = inject(FailureUnit.SENSOR_VIO, FailureType.OK)
        assert cleared == FailureResult.SUCCESS, cleared
    finally:
        drone.call("set SYS_FAILURE_EN 0", param.set_param_int, "SYS_FAILURE_EN", 0)


# ---- mission transfers ---------------------------------------------------------------------


def raw_fields(item: RawItem) -> tuple[Any, ...]:
    """What a round trip must keep of a MISSION_ITEM_INT (NaN compared as 'unset')."""
    params = tuple(
        None if math.isnan(p) else round(p, 4)
        for p in (item.param1, item.param2, item.param3, item.param4)
    )
    return (
        item.seq,
        item.frame,
        item.command,
        item.autocontinue,
        *params,
        item.x,
        item.y,
        round(item.z, 3),
        item.mission_type,
    )


def test_mission_raw_imports_uploads_downloads_and_clears_the_bundled_plan(drone: Drone) -> None:
    """Given gcs/missions/jezero_survey.plan, MAVSDK's QGC importer yields one MISSION_ITEM_INT
    per SimpleItem (no home item for a non-ArduPilot autopilot); the FCU accepts the upload,
    hands the same items back on download, and after MISSION_CLEAR_ALL holds none."""
    plan = json.loads(BUNDLED_PLAN.read_text())["mission"]["items"]
    imported = drone.call(
        "import the bundled .plan",
        drone.mission_raw.import_qgroundcontrol_mission,
        str(BUNDLED_PLAN),
    ).mission_items
    assert [i.command for i in imported] == [p["command"] for p in plan], imported
    for item, entry in zip(imported, plan):
        lat, lon, alt = entry["params"][4:7]
        assert (item.frame, item.x, item.y) == (
            entry["frame"],
            round(lat * 1e7),
            round(lon * 1e7),
        ), (item, entry)
        assert item.z == pytest.approx(alt), (item, entry)
    drone.call("upload the imported plan", drone.mission_raw.upload_mission, imported)
    downloaded = drone.call("download it back", drone.mission_raw.download_mission)
    assert [raw_fields(i) for i in downloaded] == [raw_fields(i) for i in imported], [
        str(i) for i in downloaded
    ]
    drone.call("clear the mission", drone.mission_raw.clear_mission)
    after = drone.call("download after the clear", drone.mission_raw.download_mission)
    assert after == [], [str(i) for i in after]


def plan_items(legs: list[tuple[float, float, float]]) -> list[PlanItem]:
    """Mission-plugin items at ENU (east, north, up) legs: take off on the first, land on the
    last, stop at each (not fly-through) within 0.5 m, at 1 m/s."""
    items = []
    for index, (east, north, up) in enumerate(legs):
        lat, lon = lat_lon(east, north)
        action = PlanItem.VehicleAction.NONE
        if index == 0:
            action = PlanItem.VehicleAction.TAKEOFF
        elif index == len(legs) - 1:
            action = PlanItem.VehicleAction.LAND
        items.append(
            PlanItem(
                latitude_deg=lat,
                longitude_deg=lon,
                relative_altitude_m=up,
                speed_m_s=1.0,
                is_fly_through=False,
                acceptance_radius_m=0.5,
                vehicle_action=action,
            )
        )
    return items


MISSION_LEGS = [(0.0, 0.0, 3.0), (0.0, 4.0, 3.0), (0.0, 0.0, 3.0)]


def test_mission_plugin_uploads_downloads_and_clears_a_plan(drone: Drone) -> None:
    """Given a three-item high-level plan (takeoff, waypoint with speed, land), MAVSDK's
    Mission plugin uploads it (as NAV and DO_CHANGE_SPEED items), downloads the same plan
    back, and clears it."""
    items = plan_items(MISSION_LEGS)
    drone.call("Mission upload", drone.mission.upload_mission, MissionPlan(items))
    raw = drone.call("MissionRaw download of it", drone.mission_raw.download_mission)
    commands = [i.command for i in raw]
    assert commands[0] == MAV_CMD_NAV_TAKEOFF and commands[-1] == MAV_CMD_NAV_LAND, commands
    assert MAV_CMD_DO_CHANGE_SPEED in commands, commands
    back = drone.call("Mission download", drone.mission.download_mission).mission_items
    assert len(back) == len(items), [str(i) for i in back]
    for sent, got in zip(items, back):
        assert got.latitude_deg == pytest.approx(sent.latitude_deg, abs=1e-7), (sent, got)
        assert got.longitude_deg == pytest.approx(sent.longitude_deg, abs=1e-7), (sent, got)
        assert got.relative_altitude_m == pytest.approx(sent.relative_altitude_m), (sent, got)
        assert got.speed_m_s == pytest.approx(1.0), (sent, got)
        assert got.vehicle_action == sent.vehicle_action, (sent, got)
    drone.call("Mission clear", drone.mission.clear_mission)
    after = drone.call("Mission download after the clear", drone.mission.download_mission)
    assert after.mission_items == [], [str(i) for i in after.mission_items]


# ---- flights -------------------------------------------------------------------------------


def write_plan(path: Path, legs: list[tuple[float, float, float]]) -> Path:
    """A QGC .plan: NAV_TAKEOFF at the first leg, NAV_WAYPOINTs, NAV_LAND at the last."""
    items = []
    for index, (east, north, up) in enumerate(legs):
        lat, lon = lat_lon(east, north)
        command = MAV_CMD_NAV_WAYPOINT
        if index == 0:
            command = MAV_CMD_NAV_TAKEOFF
        elif index == len(legs) - 1:
            command, up = MAV_CMD_NAV_LAND, 0.0
        items.append(
            {
                "type": "SimpleItem",
                "command": command,
                "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                "params": [
                    0.0,
                    0.5 if command == MAV_CMD_NAV_WAYPOINT else 0.0,
                    0.0,
                    None,
                    lat,
                    lon,
                    up,
                ],
                "autoContinue": True,
                "doJumpId": index + 1,
            }
        )
    plan = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "test_interop_mavsdk",
        "mission": {
            "version": 2,
            "firmwareType": 0,
            "vehicleType": 3,
            "items": items,
            "plannedHomePosition": [HOME_LAT_DEG, HOME_LON_DEG, 0.0],
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }
    path.write_text(json.dumps(plan))
    return path


def horizontal_from_home_m(drone: Drone) -> float:
    east, north, _ = drone.enu()
    return math.hypot(east, north)


def test_mission_raw_flies_an_imported_plan_with_hold_and_resume(
    landed: Drone, tmp_path: Path
) -> None:
    """Given a short .plan (takeoff 3 m, 6 m east and back, land) imported and uploaded by
    MissionRaw, MAVSDK's start_mission (DO_SET_MODE AUTO.MISSION) flies it; hold() in the
    first leg stops the vehicle in HOLD without advancing the mission; start_mission resumes
    it to touchdown, and the vehicle disarms on the ground near home."""
    drone = landed
    plan = write_plan(tmp_path / "short.plan", [(0, 0, 3), (6, 0, 3), (0, 0, 3), (0, 0, 0)])
    items = drone.call(
        "import short.plan", drone.mission_raw.import_qgroundcontrol_mission, str(plan)
    ).mission_items
    assert [i.command for i in items] == [22, 16, 16, 21], [str(i) for i in items]
    drone.call("upload short.plan", drone.mission_raw.upload_mission, items)
    drone.wait_armable()
    drone.call("arm", drone.action.arm)
    drone.wait_armed(True)
    drone.call("start the mission", drone.mission_raw.start_mission)
    drone.wait_mode(FlightMode.MISSION)
    drone.wait(
        "the first waypoint leg (mission item 1 current, 1 m east)",
        lambda: (drone.mission_raw.mission_progress().current, drone.enu()),
        lambda s: s[0] >= 1 and s[1][0] > 1.0,
        FLIGHT_TIMEOUT_S,
    )
    drone.call("hold", drone.action.hold)
    drone.wait_mode(FlightMode.HOLD)
    drone.wait(
        "the vehicle stopped in HOLD (horizontal speed < 0.1 m/s)",
        drone.telemetry.velocity_ned,
        lambda v: math.hypot(v.north_m_s, v.east_m_s) < 0.1,
        FLIGHT_TIMEOUT_S,
    )
    held_at = drone.enu()
    held_item = drone.mission_raw.mission_progress().current
    time.sleep(1.0)  # several simulated seconds at --speed max
    drifted = math.dist(held_at[:2], drone.enu()[:2])
    assert drifted < 0.3, f"drifted {drifted:.2f} m in HOLD from {held_at}"
    assert drone.mission_raw.mission_progress().current == held_item, held_item
    assert drone.telemetry.flight_mode() == FlightMode.HOLD
    drone.call("resume the mission", drone.mission_raw.start_mission)
    drone.wait_mode(FlightMode.MISSION)
    drone.wait(
        "MissionRaw reports the mission finished",
        drone.mission_raw.is_mission_finished,
        bool,
        FLIGHT_TIMEOUT_S,
    )
    drone.wait_landed_disarmed()
    assert horizontal_from_home_m(drone) < 1.0, drone.enu()


def test_mission_plugin_flies_its_plan(landed: Drone) -> None:
    """Given the high-level plan (takeoff, 4 m north at 1 m/s, back, land) uploaded by the
    Mission plugin, arm + start_mission fly it; the progress reaches the last item and the
    vehicle lands and disarms at home."""
    drone = landed
    items = plan_items(MISSION_LEGS)
    drone.call("Mission upload", drone.mission.upload_mission, MissionPlan(items))
    drone.wait_armable()
    drone.call("arm", drone.action.arm)
    drone.wait_armed(True)
    drone.call("Mission start", drone.mission.start_mission)
    drone.wait_mode(FlightMode.MISSION)
    drone.wait(
        "the vehicle 4 m north (second item)",
        drone.enu,
        lambda p: p[1] > 3.5 and abs(p[2] - 3.0) < 0.5,
        FLIGHT_TIMEOUT_S,
    )
    progress = drone.wait(
        "Mission reports the plan finished",
        lambda: (drone.mission.is_mission_finished(), drone.mission.mission_progress()),
        lambda s: s[0],
        FLIGHT_TIMEOUT_S,
    )[1]
    assert progress.current == progress.total == len(items), progress
    drone.wait_landed_disarmed()
    assert horizontal_from_home_m(drone) < 1.0, drone.enu()


def test_action_takeoff_hold_goto_and_return_to_launch(landed: Drone) -> None:
    """Given arm + takeoff(3 m), MAVSDK's hold, goto_location (5 m east) and
    return_to_launch: the vehicle climbs to 3 m, holds, flies east, flies home in
    RETURN_TO_LAUNCH and lands there, disarmed."""
    drone = landed
    drone.call("set takeoff altitude", drone.action.set_takeoff_altitude, 3.0)
    drone.wait_armable()
    drone.call("arm", drone.action.arm)
    drone.wait_armed(True)
    drone.call("takeoff", drone.action.takeoff)
    drone.wait_relative_altitude(3.0, 0.3, FLIGHT_TIMEOUT_S)
    drone.wait(
        "landed state IN_AIR once the takeoff is done",
        drone.telemetry.landed_state,
        lambda s: s == LandedState.IN_AIR,
        FLIGHT_TIMEOUT_S,
    )
    assert drone.telemetry.in_air() is True
    drone.call("hold", drone.action.hold)
    drone.wait_mode(FlightMode.HOLD)
    home = drone.telemetry.home()
    lat, lon = lat_lon(5.0, 0.0)
    drone.call(
        "goto 5 m east",
        drone.action.goto_location,
        lat,
        lon,
        home.absolute_altitude_m + 3.0,
        math.nan,
    )
    drone.wait(
        "the vehicle at 5 m east, 3 m up",
        drone.enu,
        lambda p: math.dist(p, (5.0, 0.0, 3.0)) < 0.5,
        FLIGHT_TIMEOUT_S,
    )
    drone.call("return to launch", drone.action.return_to_launch)
    drone.wait_mode(FlightMode.RETURN_TO_LAUNCH)
    drone.wait_landed_disarmed()
    assert horizontal_from_home_m(drone) < 0.5, drone.enu()


def test_action_takeoff_and_land(landed: Drone) -> None:
    """Given arm + takeoff (2 m), MAVSDK's land() switches to LAND, and the vehicle reports
    LANDING while it descends, touches down, and disarms."""
    drone = landed
    drone.call("set takeoff altitude", drone.action.set_takeoff_altitude, 2.0)
    assert drone.call("get takeoff altitude", drone.action.get_takeoff_altitude) == 2.0
    drone.wait_armable()
    drone.call("arm", drone.action.arm)
    drone.wait_armed(True)
    drone.call("takeoff", drone.action.takeoff)
    drone.wait_relative_altitude(2.0, 0.3, FLIGHT_TIMEOUT_S)
    drone.wait(
        "landed state IN_AIR once the takeoff is done",
        drone.telemetry.landed_state,
        lambda s: s == LandedState.IN_AIR,
        FLIGHT_TIMEOUT_S,
    )
    before = len(drone.landed_history())
    drone.call("land", drone.action.land)
    drone.wait_mode(FlightMode.LAND)
    drone.wait_landed_disarmed()
    during = drone.landed_history()[before - 1 :]
    assert during == [LandedState.IN_AIR, LandedState.LANDING, LandedState.ON_GROUND], during
    assert abs(drone.telemetry.position().relative_altitude_m) < 0.3


# ---- gust profile over MAVLink FTP ---------------------------------------------------------


def ftp_upload(
    drone: Drone, local: Path, remote_dir: str
) -> tuple[FtpResult, list[tuple[int, int]]]:
    """Ftp.upload_async to the simulator component: the final result and the progress
    (bytes transferred, total bytes) reported before it."""
    done = threading.Event()
    progress: list[tuple[int, int]] = []
    final: list[FtpResult] = []

    def on_progress(result: FtpResult, data: Any, _user: Any) -> None:
        if result == FtpResult.NEXT:
            progress.append((data.bytes_transferred, data.total_bytes))
        else:
            final.append(result)
            done.set()

    drone.ftp.upload_async(str(local), remote_dir, on_progress)
    assert done.wait(FTP_TIMEOUT_S), (
        f"Ftp upload of {local.name} ({local.stat().st_size} B) to {remote_dir}: no result "
        f"within {FTP_TIMEOUT_S:g} s; progress {progress}; recent STATUSTEXT "
        f"{drone.recent_texts()}"
    )
    return final[0], progress


def test_ftp_uploads_a_gust_profile_that_the_simulator_applies(
    drone: Drone, tmp_path: Path
) -> None:
    """Given S1_light.json uploaded by MAVSDK's Ftp plugin to the simulator (compid 25,
    reached through the FCU's routing) as /gust/mavsdk_light.json, the upload succeeds, the
    simulator says "gust profile mavsdk_light.json applied", and the folder lists the file; a
    profile that is not valid is reported as failed and refused by name."""
    drone.call("target the simulator", drone.ftp.set_target_compid, SIM_COMPONENT_ID)
    local = tmp_path / "mavsdk_light.json"
    shutil.copyfile(GUST_EXAMPLE, local)
    size = local.stat().st_size
    result, progress = ftp_upload(drone, local, "/gust")
    assert result == FtpResult.SUCCESS, f"upload of {size} B: {result!r}; progress {progress}"
    sent = [done for done, _total in progress]
    assert sent == sorted(sent) and sent[-1] == size, (progress, size)
    assert {total for _done, total in progress} == {size}, (progress, size)
    drone.wait(
        "STATUSTEXT 'gust profile mavsdk_light.json applied'",
        lambda: list(drone.texts),
        lambda texts: any("gust profile mavsdk_light.json applied" in t for t in texts),
        TELEMETRY_TIMEOUT_S,
    )
    listing = drone.call("list /gust", drone.ftp.list_directory, "/gust")
    names = [e.name for e in listing.entries]
    assert "mavsdk_light.json" in names, names

    bad = tmp_path / "mavsdk_bad.json"
    bad.write_text(json.dumps({"mean_wind": "strong"}))
    result, progress = ftp_upload(drone, bad, "/gust")
    # the simulator NAKs the TerminateSession (Fail); MAVSDK 4.1 reports PROTOCOL_ERROR
    assert result != FtpResult.SUCCESS, f"a refused profile was reported {result!r}"
    drone.wait(
        "STATUSTEXT 'gusts refused: gust profile mavsdk_bad.json ...'",
        lambda: list(drone.texts),
        lambda texts: any("gusts refused" in t and "mavsdk_bad.json" in t for t in texts),
        TELEMETRY_TIMEOUT_S,
    )
