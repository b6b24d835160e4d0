"""Interoperability: MAVSDK-Python 4.x sees the onboard estimator's health and drives its
failure injection, judged by the simulator's truth in the MCAP log.

One logged ``mars-sitl run --speed max`` and one MAVSDK session serve the module, connected
as test_interop_mavsdk connects (``udpin://`` on the API link's port; its :class:`Drone` and
waits). The tests run in file order: the health on the pad first, then the flight that
injects vision OFF, which ends by stopping the run so that its log is complete to be read.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest
from mavsdk.plugins.failure import Failure, FailureType, FailureUnit
from mavsdk.plugins.telemetry import FlightMode
from sitl_harness import Sitl, running_sitl
from test_interop_mavsdk import FLIGHT_TIMEOUT_S, TELEMETRY_TIMEOUT_S, Drone, drone_session
from truth_log import TruthTrack, first_text, statustexts

from fcu.estimation.ekf_params import EkfParams

HOVER_M = 4.0  # "a few metres": above the odometry's 1 m floor and the failsafe's 1.5 m
# Hovering when vision goes, nothing moves the vehicle but the dead-reckoning error from the
# loss to touchdown: EKF2_EV_TOUT to notice, then 4 m at NAV_LAND_SPD 0.5 m/s (~9 s). A 0.05
# m/s velocity error held over 9.5 s is 0.5 m; 1 m allows for twice that.
TOUCHDOWN_RADIUS_M = 1.0
TOUCHDOWN_DESCENT_MAX_MPS = 1.0  # NAV_LAND_SPD's description: above 1 m/s is a hard touchdown
TOUCHDOWN_HORIZONTAL_MAX_MPS = 0.3  # as test_sitl_navigation: skids at walking pace at most
EKF = EkfParams()


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sitl]:
    with running_sitl(speed="max", log_dir=tmp_path_factory.mktemp("mavsdk_nav")) as sitl:
        yield sitl


@pytest.fixture(scope="module")
def drone(logged: Sitl) -> Iterator[Drone]:
    with drone_session(logged) as session:
        yield session


def test_health_reports_local_position_ok_once_the_estimator_is_ready(drone: Drone) -> None:
    """Given the vehicle on its pad, MAVSDK's health says is_local_position_ok (and armable)
    once the estimator has levelled and settled, within the telemetry timeout; the FCU's own
    pre-arm check agrees (an arm request is accepted), and the vehicle is disarmed again."""
    health = drone.wait_armable()
    assert health.is_local_position_ok is True, health
    drone.call("arm", drone.action.arm)
    drone.wait_armed(True)
    drone.call("disarm", drone.action.disarm)
    drone.wait_armed(False)


def test_failure_plugin_vision_off_in_a_hover_lands_where_vision_was_lost(
    drone: Drone, logged: Sitl
) -> None:
    """Given SYS_FAILURE_EN 1 set by MAVSDK, a take-off to 4 m and a hover, Failure.inject(
    VIO, OFF) is accepted; the FCU says "visual odometry lost", lands (LAND, landed state,
    disarm); by the truth in the log the touchdown is within 1 m of where the vehicle was
    when the failure went in, at under 1 m/s down and 0.3 m/s across."""
    failure = Failure(drone.system)
    drone.call("set SYS_FAILURE_EN 1", drone.param.set_param_int, "SYS_FAILURE_EN", 1)
    drone.call("set takeoff altitude", drone.action.set_takeoff_altitude, HOVER_M)
    drone.wait_armable()
    drone.call("arm", drone.action.arm)
    drone.wait_armed(True)
    drone.call("takeoff", drone.action.takeoff)
    drone.wait_relative_altitude(HOVER_M, 0.2, FLIGHT_TIMEOUT_S)
    drone.wait_mode(FlightMode.HOLD, FLIGHT_TIMEOUT_S)
    drone.wait(
        "the hover settled (horizontal speed < 0.05 m/s)",
        drone.telemetry.velocity_ned,
        lambda v: math.hypot(v.north_m_s, v.east_m_s) < 0.05,
        FLIGHT_TIMEOUT_S,
    )
    drone.call("inject VIO OFF", failure.inject, FailureUnit.SENSOR_VIO, FailureType.OFF, 0)
    drone.wait(
        "STATUSTEXT 'failsafe: visual odometry lost'",
        lambda: list(drone.texts),
        lambda texts: any("failsafe: visual odometry lost" in t for t in texts),
        TELEMETRY_TIMEOUT_S,
    )
    drone.wait_mode(FlightMode.LAND)
    drone.wait_landed_disarmed()
    time.sleep(0.5)  # a few more simulated seconds on the pad in the log
    logged.stop()  # the log is complete once the FCU has closed it

    log_path = logged.log_path
    texts = statustexts(log_path)
    injected_s = first_text(texts, "failure injected: vio off")
    lost_s = first_text(texts, "failsafe: visual odometry lost")
    # EKF2_EV_TOUT after the last fix, which was taken up to a frame and the latency before
    assert 0.0 < lost_s - injected_s <= EKF.vision_timeout_s + 0.1, (injected_s, lost_s)
    truth = TruthTrack.read(log_path)
    at_loss = truth.at(injected_s)
    assert at_loss.pos_enu_m[2] > HOVER_M - 0.3, f"not hovering at the injection: {at_loss}"
    touchdown = truth.touchdown(injected_s)
    moved = math.dist(touchdown.sample.pos_enu_m[:2], at_loss.pos_enu_m[:2])
    assert moved < TOUCHDOWN_RADIUS_M, (
        f"touched down {moved:.2f} m from where vision was lost; limit {TOUCHDOWN_RADIUS_M} m"
    )
    assert touchdown.descent_mps < TOUCHDOWN_DESCENT_MAX_MPS, touchdown
    assert touchdown.horizontal_mps < TOUCHDOWN_HORIZONTAL_MAX_MPS, touchdown
    print(
        f"vision off at sim {injected_s:.2f} s, failsafe {lost_s - injected_s:.2f} s later; "
        f"touchdown {moved:.2f} m away, {touchdown.descent_mps:.2f} m/s down, "
        f"{touchdown.horizontal_mps:.2f} m/s across"
    )
