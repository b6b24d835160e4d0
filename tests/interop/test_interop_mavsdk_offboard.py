"""Interoperability: MAVSDK-Python 4.x's Offboard plugin flies mars-sitl in OFFBOARD.

The plugin calls of MAVSDK's ``offboard_position_ned`` example, in its order (arm, an initial
setpoint at the ground, ``start()``, four position setpoints with headings, ``stop()``), each
wait with a wall-clock limit; instead of the example's fixed sleeps the script waits for MAVSDK
to report each position reached. The vehicle's true track is then read from the simulator in
the log: each setpoint is reached within 0.2 m (the issue's acceptance for this example) and
held there for a second of simulated time, in order, with the heading asked for.
"""

from __future__ import annotations

import math
from pathlib import Path

from mavsdk.plugins.offboard import Offboard, PositionNedYaw
from mavsdk.plugins.telemetry import FlightMode, LandedState
from sitl_harness import running_sitl
from test_interop_mavsdk import FLIGHT_TIMEOUT_S, TELEMETRY_TIMEOUT_S, Drone, drone_session
from truth_log import TruthTrack

REACHED_M = 0.2  # the acceptance for offboard_position_ned's positions
DWELL_S = 1.0  # simulated time the vehicle must stay within REACHED_M of a setpoint
HEADING_TOL_DEG = 2.0  # MAVSDK's heading was within 1 deg; the yaw loop tracks to 0.3 deg
# (north, east, down, yaw deg): the example's setpoints after the initial (0, 0, 0, 0)
SETPOINTS = [(0.0, 0.0, -5.0, 0.0), (5.0, 0.0, -5.0, 90.0), (5.0, 10.0, -5.0, 90.0),
             (0.0, 10.0, 0.0, 180.0)]  # fmt: skip


def ned(drone: Drone) -> tuple[float, float, float]:
    p = drone.telemetry.position_velocity_ned().position
    return (p.north_m, p.east_m, p.down_m)


def test_offboard_position_ned_flies_its_setpoints_on_the_true_track(tmp_path: Path) -> None:
    with running_sitl(speed="max", log_dir=tmp_path) as sitl, drone_session(sitl) as drone:
        offboard = Offboard(drone.system)
        drone.wait(
            "global position and home ok",
            drone.telemetry.health,
            lambda h: h.is_global_position_ok and h.is_home_position_ok,
            TELEMETRY_TIMEOUT_S * 2,
        )
        drone.call("arm", drone.action.arm)
        drone.wait_armed(True)
        drone.call("initial setpoint", offboard.set_position_ned, PositionNedYaw(0, 0, 0, 0))
        drone.call("offboard start", offboard.start)
        drone.wait_mode(FlightMode.OFFBOARD)
        for north, east, down, yaw in SETPOINTS[:-1]:
            drone.call(
                f"setpoint {north, east, down}",
                offboard.set_position_ned,
                PositionNedYaw(north, east, down, yaw),
            )
            drone.wait(
                f"position {north, east, down} and heading {yaw} deg reached",
                lambda: (ned(drone), drone.telemetry.heading().heading_deg),
                lambda got, target=(north, east, down), yaw=yaw: (
                    math.dist(got[0], target) < 0.1
                    and abs(math.remainder(got[1] - yaw, 360.0)) < 1.0
                ),
                FLIGHT_TIMEOUT_S,
            )
        north, east, down, yaw = SETPOINTS[-1]
        drone.call("setpoint to the ground", offboard.set_position_ned,
                   PositionNedYaw(north, east, down, yaw))  # fmt: skip
        drone.wait_landed_disarmed()
        assert drone.telemetry.landed_state() == LandedState.ON_GROUND
        drone.call("offboard stop", offboard.stop)
        drone.wait_mode(FlightMode.HOLD)
        texts = drone.recent_texts(20)
    assert not any("refused" in t for t in texts), texts
    truth = TruthTrack.read(sitl.log_path)
    after_s = truth.lift_off_s()
    for north, east, down, yaw in SETPOINTS:
        target_enu = (east, north, -down)
        # the first stretch of DWELL_S at the setpoint, after the previous one's
        inside = [
            s for s in truth.between(after_s, math.inf)
            if math.dist(s.pos_enu_m, target_enu) < REACHED_M
        ]  # fmt: skip
        assert inside, (
            f"the true track never came within {REACHED_M} m of {target_enu}; closest"
            f" {min(math.dist(s.pos_enu_m, target_enu) for s in truth.samples):.3f} m"
        )
        start = inside[0].t_s
        stay = truth.between(start, start + DWELL_S)
        worst = max(math.dist(s.pos_enu_m, target_enu) for s in stay)
        if down < 0.0:  # in the air: held there; on the ground it rests on its skids
            assert worst < REACHED_M, (target_enu, worst)
            # the heading while it holds there (it turns at NAV_YAW_RATE, 0.5 rad/s; the
            # script waits for MAVSDK to report it before the next setpoint, whose own turn
            # begins before the vehicle has left this one)
            heading_enu = math.radians(90.0 - yaw)
            errors_deg = []
            for s in truth.between(start, math.inf):
                if math.dist(s.pos_enu_m, target_enu) >= REACHED_M:
                    break
                errors_deg.append(
                    math.degrees(abs(math.remainder(s.euler_rad[2] - heading_enu, math.tau)))
                )
            assert min(errors_deg) < HEADING_TOL_DEG, (target_enu, min(errors_deg))
        closest = min(math.dist(s.pos_enu_m, target_enu) for s in stay)
        print(f"setpoint {target_enu}: reached at {start:.2f} s, closest {closest:.3f} m")
        after_s = start
