"""MAVSDK-Python's examples, as the suite's own scripts: the same plugin calls in the same
order and the same health waits as ``takeoff_and_land``, ``telemetry``, ``firmware_version``,
``highres_imu`` and ``mission_raw`` of mavlink/MAVSDK-Python ``examples/`` (written for the
3.x gRPC API; these use MAVSDK-Python 4.x, the project's test dependency), each with a time
limit, against ``mars-sitl run --home 47.397742,8.545594,488`` (PX4 SITL's home, where those
examples fly). What the vehicle truly did is judged from the simulator's truth in the log.

Each script is one SITL run at ``--speed max`` (the flight ones logged, read back once the run
has stopped and its log is complete).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import pytest
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk, MavsdkError, System
from mavsdk.plugins.action import Action
from mavsdk.plugins.info import Info
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw import MissionRaw, MissionRawResult
from mavsdk.plugins.telemetry import Telemetry
from sitl_harness import Sitl, running_sitl
from truth_log import GROUND_HEIGHT_M, TruthTrack

from fcu.services.commands import FLIGHT_SW_VERSION
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane, surface_distance_m
from sim_bridge.plant.vehicle import VehicleParams

ZURICH = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's home (SIH_LOC_LAT0/LON0)
HOME_ARG = "--home=47.397742,8.545594,488"
ZURICH_LTP = LocalTangentPlane(ZURICH)
DISCOVERY_TIMEOUT_S = 20.0  # two Python processes and the MAVSDK core on a loaded 2-core box
TELEMETRY_TIMEOUT_S = 10.0
# a 2.5 m take-off and landing is ~15 s of simulated time, at --speed max >= 1x real time
FLIGHT_TIMEOUT_S = 60.0
POLL_S = 0.05
T = TypeVar("T")


class Session:
    """A MAVSDK 4.x connection to a SITL's API link (the examples' udpin 14540) and the
    STATUSTEXTs it passed on."""

    def __init__(self, sitl: Sitl, system: System) -> None:
        self.sitl = sitl
        self.system = system
        self.telemetry = Telemetry(system)
        self.texts: list[str] = []
        self.lock = threading.Lock()
        self.telemetry.subscribe_status_text(self._on_text)

    def _on_text(self, status: Any, _user_data: Any) -> None:
        with self.lock:
            self.texts.append(status.text)

    def call(self, what: str, fn: Callable[..., T], *args: Any) -> T:
        try:
            return fn(*args)
        except MavsdkError as exc:
            with self.lock:
                recent = self.texts[-5:]
            raise AssertionError(f"{what}: MAVSDK reported {exc}; STATUSTEXT {recent}") from None

    def wait(
        self, what: str, read: Callable[[], T], ok: Callable[[T], bool], timeout_s: float
    ) -> T:
        start = time.monotonic()
        while True:
            value = self.call(what, read)
            if ok(value):
                return value
            if time.monotonic() - start > timeout_s:
                raise AssertionError(f"{what}: not within {timeout_s:g} s; last value {value}")
            time.sleep(POLL_S)

    def take_off(self, action: Action, above_m: float) -> None:
        """arm, then takeoff, as the examples do, until the relative altitude passes
        ``above_m``. MAVSDK's armed flag follows the HEARTBEAT (1 Hz): seen armed before the
        take-off, so that a later "disarmed" is the landing's and not the pad's cached state."""
        self.call("arm", action.arm)
        self.wait("armed", self.telemetry.armed, lambda armed: armed, TELEMETRY_TIMEOUT_S)
        self.call("takeoff", action.takeoff)
        self.wait(
            f"above {above_m:g} m",
            lambda: self.telemetry.position().relative_altitude_m,
            lambda alt: alt > above_m,
            FLIGHT_TIMEOUT_S,
        )

    def wait_health(self) -> None:
        """The examples' wait: is_global_position_ok and is_home_position_ok."""
        self.wait(
            "health: global position and home",
            self.telemetry.health,
            lambda h: h.is_global_position_ok and h.is_home_position_ok,
            TELEMETRY_TIMEOUT_S,
        )


@contextlib.contextmanager
def example_session(log_dir: Path | None = None) -> Iterator[Session]:
    """``mars-sitl run --speed max --home 47.397742,8.545594,488`` and MAVSDK connected to it
    (the examples' "waiting for drone to connect": the first autopilot)."""
    with running_sitl(speed="max", extra=[HOME_ARG], log_dir=log_dir) as sitl:
        core = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            url = f"udpin://127.0.0.1:{sitl.ports.api_remote}"
            assert core.add_any_connection(url) == ConnectionResult.SUCCESS, url
            system = core.first_autopilot(DISCOVERY_TIMEOUT_S)
            assert system is not None, f"no autopilot on {url} in {DISCOVERY_TIMEOUT_S:g} s"
            yield Session(sitl, system)
        finally:
            core.destroy()


def test_firmware_version_reads_autopilot_version() -> None:
    """firmware_version: connect, then Info.get_version (AUTOPILOT_VERSION)."""
    with example_session() as s:
        version = s.call("get_version", Info(s.system).get_version)
        got = (version.flight_sw_major, version.flight_sw_minor, version.flight_sw_patch)
        assert got == FLIGHT_SW_VERSION, version


def test_telemetry_streams_in_air_and_position_at_the_px4_home() -> None:
    """telemetry: subscribe battery, gps_info, in_air and position (it prints them forever).
    in_air, position and battery (from SYS_STATUS, values unknown: no battery model) come,
    the position at Zurich on the pad; gps_info never does: there is no GPS on Mars, and no
    GPS_RAW_INT (the example's gps_info task waits, it does not fail)."""
    got: dict[str, list[Any]] = {"battery": [], "gps_info": [], "in_air": [], "position": []}
    lock = threading.Lock()

    def keep(name: str) -> Callable[[Any, Any], None]:
        def callback(value: Any, _user_data: Any) -> None:
            with lock:
                got[name].append(value)

        return callback

    with example_session() as s:
        t = s.telemetry
        t.subscribe_battery(keep("battery"))
        t.subscribe_gps_info(keep("gps_info"))
        t.subscribe_in_air(keep("in_air"))
        t.subscribe_position(keep("position"))

        def seen() -> tuple[int, int, int]:
            with lock:
                return len(got["in_air"]), len(got["position"]), len(got["battery"])

        # in_air and battery come at 1 Hz (EXTENDED_SYS_STATE, SYS_STATUS): two of each
        s.wait("in_air, position, battery", seen, lambda n: min(n) >= 2, TELEMETRY_TIMEOUT_S)
        with lock:
            position, in_air = got["position"][-1], got["in_air"][-1]
    assert in_air is False
    here = GeoPoint(position.latitude_deg, position.longitude_deg, 0.0)
    # on the pad the estimate is at home to centimetres; 0.5 m is far inside Jezero's 3,689 km
    assert surface_distance_m(here, ZURICH) < 0.5, position
    assert abs(position.absolute_altitude_m - ZURICH.alt_m) < 0.5, position


def test_highres_imu_streams_at_the_rate_set_rate_imu_asks() -> None:
    """highres_imu: connect, Telemetry.set_rate_imu(200) (SET_MESSAGE_INTERVAL for
    HIGHRES_IMU, ACCEPTED), then the imu stream: about 200 Hz at --speed max (the stream is
    on the wall clock), the pad's specific force along FRD down."""
    samples: list[Any] = []
    lock = threading.Lock()

    def on_imu(imu: Any, _user_data: Any) -> None:
        with lock:
            samples.append(imu)

    with example_session() as s:
        s.call("set_rate_imu(200)", s.telemetry.set_rate_imu, 200.0)
        s.telemetry.subscribe_imu(on_imu)
        s.wait("the first imu sample", lambda: len(samples), lambda n: n > 0, TELEMETRY_TIMEOUT_S)
        with lock:
            first = len(samples)
        time.sleep(2.0)
        with lock:
            window = samples[first:]
    rate_hz = len(window) / 2.0
    # the FCU's telemetry is at most 1 ms late and never bursts; MAVSDK's own queue, the
    # machine's load, can drop a few: 150 Hz is "the rate was set", 60 Hz would not be
    assert 150.0 <= rate_hz <= 205.0, f"imu at {rate_hz:.1f} Hz"
    g_m = VehicleParams().gravity_mps2
    worst = max(abs(imu.acceleration_frd.down_m_s2 + g_m) for imu in window)
    assert worst < 0.2, f"down specific force off -g_m by {worst:.3f} m/s^2"  # BMI-160 noise


def test_takeoff_and_land_flies_up_and_back_down_on_the_pad(tmp_path: Path) -> None:
    """takeoff_and_land: status_text subscription, wait connected, wait global position and
    home, arm, takeoff, (10 s), land. The truth: up to the take-off altitude (MAVSDK 4.x
    sends its own, 2 m by default, in NAV_TAKEOFF's param7; 3.x sends NaN and the vehicle
    takes NAV_TKO_ALT), then down on the pad where it took off."""
    with example_session(tmp_path) as s:
        action = Action(s.system)
        takeoff_alt_m = s.call("get_takeoff_altitude", action.get_takeoff_altitude)
        s.wait_health()
        # the example sleeps 10 s of wall time, a long hover at --speed max; wait for the
        # take-off to end instead (its altitude reached), then land
        s.take_off(action, takeoff_alt_m - 0.2)
        s.call("land", action.land)
        s.wait("landed, disarmed", s.telemetry.armed, lambda armed: not armed, FLIGHT_TIMEOUT_S)
    track = TruthTrack.read(s.sitl.log_path)
    top = track.top_m()
    # the estimator's height error is centimetres
    assert abs(top - takeoff_alt_m) < 0.3, f"true top {top:.2f} m for {takeoff_alt_m} m"
    down = track.touchdown(track.lift_off_s()).sample
    assert down.pos_enu_m[2] < GROUND_HEIGHT_M
    drift_m = math.hypot(*down.pos_enu_m[:2])
    assert drift_m < 0.5, f"touched down {drift_m:.2f} m from the pad"  # NAV_ACC_RAD


# goto's target (its goto_location), 20 m above home: on the Mars sphere 102 m west and 8 m
# south of PX4 SITL's home (191 m on Earth's), yaw 0, north
GOTO_LAT_DEG, GOTO_LON_DEG, GOTO_UP_M = 47.397606, 8.543060, 20.0
# the example sends it 1 s of wall time after the take-off: in PX4 SITL mid-climb; here
# (--speed max) it is sent once the climb has begun, below the odometry's 1 m floor, where
# the reposition brakes the climb and starts from a hover the estimator does not see aided
GOTO_SENT_ABOVE_M = 0.3
# the move is ~65 s of simulated time (102 m at NAV_SPEED 2 m/s with its ramps), the climb and
# the brake before it a few more; at --speed max that is well under 120 s of wall time
GOTO_TIMEOUT_S = 120.0
GOTO_ARRIVED_M = 1.0  # NAV_ACC_RAD is 0.5 m; the odometry's drift over 70 s is 0.1-0.2 m
# the reference asks NAV_ACCEL, 15 deg of tilt; drag and transients add a few (measured 6 deg)
GOTO_TILT_MAX_DEG = 20.0


def test_goto_flies_to_the_target_from_a_reposition_sent_in_the_climb(tmp_path: Path) -> None:
    """goto: wait connected, global position ok, read home's altitude, arm, takeoff, then
    goto_location(47.397606, 8.543060, home + 20 m, yaw 0) during the climb. The truth: the
    vehicle flies there and holds, level within its references' tilt (the reposition used to
    stop the climb at 0.57 m and the estimator's unaided hover there rolled it over)."""
    target = ZURICH_LTP.to_enu(GeoPoint(GOTO_LAT_DEG, GOTO_LON_DEG, ZURICH.alt_m + GOTO_UP_M))
    with example_session(tmp_path) as s:
        action = Action(s.system)
        s.wait_health()
        home_alt_m = s.call("home", s.telemetry.home).absolute_altitude_m
        s.take_off(action, GOTO_SENT_ABOVE_M)
        s.call(
            "goto_location",
            action.goto_location,
            GOTO_LAT_DEG,
            GOTO_LON_DEG,
            home_alt_m + GOTO_UP_M,
            0.0,
        )

        def miss_m() -> float:
            p = s.telemetry.position()
            here = ZURICH_LTP.to_enu(
                GeoPoint(p.latitude_deg, p.longitude_deg, p.absolute_altitude_m)
            )
            return math.dist(here, target)

        s.wait("at the goto target", miss_m, lambda m: m < GOTO_ARRIVED_M, GOTO_TIMEOUT_S)
    track = TruthTrack.read(s.sitl.log_path)
    end = track.samples[-1]
    miss = math.dist(end.pos_enu_m, target)
    assert miss < GOTO_ARRIVED_M, f"truly {miss:.2f} m from the target at the end"
    tilt_deg, when_s = track.max_tilt_deg(track.lift_off_s(), end.t_s)
    assert tilt_deg < GOTO_TILT_MAX_DEG, f"true tilt {tilt_deg:.1f} deg at sim {when_s:.2f} s"


def mission_raw_items() -> list[RawItem]:
    """The example's two NAV_WAYPOINTs (frame 6, 30 m above home, acceptance radius 10 m,
    yaw NaN) near PX4 SITL's home: 315 m and 335 m from it on the Mars sphere."""
    return [
        RawItem(seq, 6, 16, int(seq == 0), 1, 0.0, 10.0, 0.0, math.nan, lat, lon, 30.0, 0)
        for seq, (lat, lon) in enumerate([(474027175, 85428502), (474027175, 85436189)])
    ]


def test_mission_raw_uploads_the_two_zurich_waypoints(tmp_path: Path) -> None:
    """mission_raw: connect, MissionRaw.upload_mission of two waypoints. Within MIS_DIST_1WP
    of the Zurich pad it is accepted and downloads back the same; the vehicle stays on the
    pad (the example only uploads)."""
    items = mission_raw_items()
    with example_session(tmp_path) as s:
        mission_raw = MissionRaw(s.system)
        s.call("upload_mission", mission_raw.upload_mission, items)
        back = s.call("download_mission", mission_raw.download_mission)
    assert [(i.seq, i.x, i.y, i.z) for i in back] == [(i.seq, i.x, i.y, i.z) for i in items]
    track = TruthTrack.read(s.sitl.log_path)
    assert track.top_m() < GROUND_HEIGHT_M, f"the vehicle rose to {track.top_m():.2f} m"


def test_mission_raw_is_refused_on_the_jezero_home() -> None:
    """The same upload on the default home: MIS_DIST_1WP refuses it (3,689 km), MAVSDK's
    upload_mission fails, and the vehicle says why."""
    with running_sitl(speed="max") as sitl:
        core = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            assert core.add_any_connection(f"udpin://127.0.0.1:{sitl.ports.api_remote}") == (
                ConnectionResult.SUCCESS
            )
            system = core.first_autopilot(DISCOVERY_TIMEOUT_S)
            assert system is not None
            s = Session(sitl, system)
            with pytest.raises(MavsdkError) as refused:
                MissionRaw(system).upload_mission(mission_raw_items())
            s.wait(
                "the refusal's STATUSTEXT",
                lambda: " ".join(s.texts),
                lambda text: "first waypoint too far away: item 0 is 3,6" in text,
                TELEMETRY_TIMEOUT_S,
            )
        finally:
            core.destroy()
    # MAVSDK maps MAV_MISSION_INVALID_PARAM5_X (the item's position) to INVALID_ARGUMENT
    assert refused.value.result is MissionRawResult.INVALID_ARGUMENT, refused.value
