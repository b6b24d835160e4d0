"""OFFBOARD end to end: a planner (pymavlink, as MAVROS or a script would) streams setpoints
to a real ``mars-sitl run``; the vehicle's true track is read from the simulator in the log.

Thresholds:
- Position steps of 10 m: overshoot within 10 % of the step (1 m, the issue's acceptance) and
  true tilt within FLT_TILT_MAX (30 deg, the largest tilt the flat law may ask for from an
  error); the reference itself plans 15 deg (NAV_ACCEL 1 m/s^2 under 3.711 m/s^2), the rest is
  the tilt into the S2 gusts (up to ~16 deg at 7 m/s).
- Loss of the stream: the fallback within COM_OF_LOSS_T + 0.5 s of wall time (the issue's
  acceptance), and not before COM_OF_LOSS_T less 0.05 s: the check runs each millisecond of
  wall time, the HEARTBEAT that shows it goes out at once, and a loopback hop is far under
  50 ms, so an earlier one would be a timeout counted in simulated time.
- A smooth p/v/a stream (a 60 s circle) in the S2 gusts is tracked at most 2 x the RMSE of a
  mission flown in the same run, the issue's acceptance.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import ARMABLE_TIMEOUT_S, GroundStation, mission_item, running_sitl
from truth_log import TruthTrack, messages

from fcu.control.flat_gains import FlatGains
from fcu.fcu_params import FcuParams
from fcu.mission.flight_modes import FlightMode, encode

PERIOD_S = 0.05  # MAVSDK's Offboard plugin: 20 Hz of wall time
MASK_POSITION = 2552  # MAVSDK set_position_ned: position and yaw
MASK_PVA = 2048 | 1024  # position, velocity and acceleration, no yaw
ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
OFFBOARD_CUSTOM_MODE = 6 << 16
PREARM = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
LOSS_T_S = FcuParams().offboard_loss_s
LOSS_SLACK_S = 0.5
TILT_LIMIT_DEG = FlatGains().tilt_max_deg
OVERSHOOT_FRACTION = 0.10
ATTITUDE_S = 3.0  # simulated seconds of a held roll
FLIGHT_WAIT_S = 60.0  # wall time for one leg of a few simulated seconds on a loaded machine

Vec3 = tuple[float, float, float]


class Planner:
    """Streams SET_POSITION_TARGET_LOCAL_NED (20 Hz of wall time unless told) and listens
    between."""

    def __init__(self, gs: GroundStation, period_s: float = PERIOD_S) -> None:
        self.gs = gs
        self.period_s = period_s
        self.sent = 0
        self.last_sent_s = 0.0
        self.worst_gap_s = 0.0  # the longest wall time between two sends (a starved planner)

    def send(
        self,
        pos_ned: Vec3 = (0.0, 0.0, 0.0),
        vel_ned: Vec3 = (0.0, 0.0, 0.0),
        acc_ned: Vec3 = (0.0, 0.0, 0.0),
        *,
        mask: int = MASK_POSITION,
        frame: int = mavlink2.MAV_FRAME_LOCAL_NED,
        yaw_rad: float = 0.0,
        time_boot_ms: int = 0,
    ) -> None:
        self.gs.mav.set_position_target_local_ned_send(
            time_boot_ms,
            self.gs.target_system,
            1,
            frame,
            mask,
            *pos_ned,
            *vel_ned,
            *acc_ned,
            yaw_rad,
            0.0,
        )
        now = time.monotonic()
        if self.sent:
            self.worst_gap_s = max(self.worst_gap_s, now - self.last_sent_s)
        self.sent += 1
        self.last_sent_s = now

    def stream(
        self,
        setpoint: Callable[[], dict],
        done: Callable[[], bool],
        *,
        timeout_s: float,
        what: str,
    ) -> None:
        """Send ``setpoint()`` every period until ``done()``; fail with the last position."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                pos = self.gs.latest.get("LOCAL_POSITION_NED")
                raise AssertionError(
                    f"{what}: not within {timeout_s:g} s of wall time; last LOCAL_POSITION_NED"
                    f" {pos}; recent STATUSTEXT {self.gs.statustexts[-5:]}; longest gap"
                    f" between two setpoints sent {self.worst_gap_s:.2f} s"
                )
            self.send(**setpoint())
            end = time.monotonic() + self.period_s
            while (left := end - time.monotonic()) > 0:
                self.gs.receive(left)

    def stream_for(self, wall_s: float, **setpoint: object) -> None:
        end = time.monotonic() + wall_s
        self.stream(lambda: setpoint, lambda: time.monotonic() > end, timeout_s=wall_s + 1, what="")


def position_ned(gs: GroundStation) -> Vec3 | None:
    msg = gs.latest.get("LOCAL_POSITION_NED")
    return None if msg is None else (msg.x, msg.y, msg.z)


def sim_time_s(gs: GroundStation) -> float:
    return gs.latest["LOCAL_POSITION_NED"].time_boot_ms * 1e-3


def at(gs: GroundStation, target_ned: Vec3, tol_m: float) -> bool:
    here = position_ned(gs)
    vel = gs.latest.get("LOCAL_POSITION_NED")
    return (
        here is not None
        and math.dist(here, target_ned) < tol_m
        and math.sqrt(vel.vx**2 + vel.vy**2 + vel.vz**2) < 0.1
    )


def wait_mode_after_stop(gs: GroundStation, mode: FlightMode, stopped_s: float) -> float:
    """Listen (sending nothing) until a HEARTBEAT shows ``mode``; the wall time since the last
    setpoint went out."""
    msg = gs.wait(
        "HEARTBEAT",
        lambda m: m.custom_mode == encode(mode),
        timeout_s=LOSS_T_S + 5.0,
        what=f"the {mode.px4_name} fallback after the stream stopped",
    )
    del msg
    return time.monotonic() - stopped_s


def take_off_in_offboard(planner: Planner, gs: GroundStation, up_m: float) -> None:
    """MAVSDK's order: a setpoint at the ground, the switch (disarmed: accepted), arm, climb."""
    gs.wait_armable(ARMABLE_TIMEOUT_S)
    planner.stream_for(0.3, pos_ned=(0.0, 0.0, 0.0))
    ack = gs.set_mode(6, 0)
    assert ack.result == ACCEPTED, ack
    planner.send(pos_ned=(0.0, 0.0, 0.0))
    ack = gs.command(ARM, 1.0)
    assert ack.result == ACCEPTED, (ack, gs.statustexts[-3:])
    top = (0.0, 0.0, -up_m)
    planner.stream(
        lambda: {"pos_ned": top},
        lambda: at(gs, top, 0.1),
        timeout_s=FLIGHT_WAIT_S,
        what=f"the climb to {up_m} m in OFFBOARD",
    )
    heartbeat = gs.latest["HEARTBEAT"]
    assert heartbeat.custom_mode == OFFBOARD_CUSTOM_MODE, heartbeat


def test_offboard_10_m_steps_in_gusts_then_the_stream_stops_at_speed_5(tmp_path: Path) -> None:
    """Given OFFBOARD at 5 m in the S2 gusts at --speed 5, when the planner steps the position
    10 m east and then 10 m north, then the true track overshoots neither step by more than
    10 % and never tilts beyond FLT_TILT_MAX, POSITION_TARGET_LOCAL_NED echoes the reference
    arriving at the setpoint; SET_ATTITUDE_TARGET rolled 20 deg right facing north accelerates
    the vehicle east within the tilt limit, and body rates rolling it back left slow it; when
    the planner then falls silent, it falls back to Return (COM_OBL_RC_ACT 0 without manual
    control: NAV_RCL_ACT 2) within COM_OF_LOSS_T + 0.5 s of wall time, however fast simulated
    time runs."""
    steps = [(0.0, 10.0, -5.0), (10.0, 10.0, -5.0)]
    windows: list[tuple[float, float]] = []
    with (
        running_sitl(speed="5", gusts="S2_moderate", log_dir=tmp_path) as sitl,
        GroundStation(sitl) as gs,
    ):
        gs.wait_heartbeat()
        planner = Planner(gs)
        take_off_in_offboard(planner, gs, 5.0)
        for target in steps:
            start_s = sim_time_s(gs)
            planner.stream(
                lambda target=target: {"pos_ned": target},
                lambda target=target: at(gs, target, 0.1),
                timeout_s=FLIGHT_WAIT_S,
                what=f"the 10 m step to {target}",
            )
            planner.stream_for(0.4, pos_ned=target)  # 2 s of simulated time settling
            # the reference being flown has come to the setpoint (its last 10 cm close in
            # about 2 s); the echo comes at 50 Hz of wall time, 10 simulated ms old at most
            echo = gs.latest["POSITION_TARGET_LOCAL_NED"]
            assert math.dist((echo.x, echo.y, echo.z), target) < 0.05, echo
            windows.append((start_s, sim_time_s(gs)))
        # attitude + thrust (MAVSDK's set_attitude, type_mask 7): level at hover thrust, then
        # 20 deg to the right facing north, which asks for 1.35 m/s^2 east (NAV_ACCEL clips it)
        level = (1.0, 0.0, 0.0, 0.0)
        right = (math.cos(math.radians(10.0)), math.sin(math.radians(10.0)), 0.0, 0.0)
        attitude_from_s = 0.0
        for q, sim_s in ((level, 1.0), (right, ATTITUDE_S)):
            start_s = sim_time_s(gs)
            deadline = time.monotonic() + FLIGHT_WAIT_S
            while sim_time_s(gs) - start_s < sim_s:
                assert time.monotonic() < deadline, "the attitude setpoints: sim time stalled"
                gs.mav.set_attitude_target_send(0, gs.target_system, 1, 7, q, 0.0, 0.0, 0.0, 0.5)
                planner.last_sent_s = time.monotonic()
                gs.receive(PERIOD_S)
            attitude_from_s = start_s
        attitude_to_s = sim_time_s(gs)
        # body rates + thrust (MAVSDK's set_attitude_rate, type_mask 128): 20 deg/s to the
        # left for 1 s from the held right roll, then none for 1 s: the vehicle rolls through
        # level to the left and sheds the speed east it had gained
        for roll_rate, sim_s in ((-math.radians(20.0), 1.0), (0.0, 1.0)):
            start_s = sim_time_s(gs)
            deadline = time.monotonic() + FLIGHT_WAIT_S
            while sim_time_s(gs) - start_s < sim_s:
                assert time.monotonic() < deadline, "the rate setpoints: sim time stalled"
                gs.mav.set_attitude_target_send(
                    0, gs.target_system, 1, 128, level, roll_rate, 0.0, 0.0, 0.5
                )
                planner.last_sent_s = time.monotonic()
                gs.receive(PERIOD_S)
        rates_to_s = sim_time_s(gs)
        stopped = planner.last_sent_s
        silence_s = wait_mode_after_stop(gs, FlightMode.RTL, stopped)
        gs.wait_statustext("offboard signal lost")
    print(f"speed 5: fallback {silence_s:.3f} s after the last setpoint")
    assert LOSS_T_S - 0.05 <= silence_s <= LOSS_T_S + LOSS_SLACK_S, silence_s
    truth = TruthTrack.read(sitl.log_path)
    rolled = truth.between(attitude_from_s, attitude_to_s)
    east_mps = rolled[-1].vel_enu_mps[0] - rolled[0].vel_enu_mps[0]
    tilt_deg, _ = truth.max_tilt_deg(attitude_from_s, attitude_to_s)
    print(f"attitude: +{east_mps:.2f} m/s east in {rolled[-1].t_s - rolled[0].t_s:.1f} s,"
          f" max tilt {tilt_deg:.1f} deg")  # fmt: skip
    # ATTITUDE_S of simulated time at NAV_ACCEL (1 m/s^2, the ramp in ~0.5 s): over 1 m/s east
    assert east_mps > 1.0, east_mps
    assert tilt_deg <= TILT_LIMIT_DEG, tilt_deg
    turned = truth.between(attitude_to_s, rates_to_s)
    slowed_mps = turned[-1].vel_enu_mps[0] - turned[0].vel_enu_mps[0]
    rolled_deg = math.degrees(turned[-1].euler_rad[0] - turned[0].euler_rad[0])
    tilt_deg, _ = truth.max_tilt_deg(attitude_to_s, rates_to_s)
    print(f"rates: {slowed_mps:+.2f} m/s east, rolled {rolled_deg:+.1f} deg")
    # 20 deg to the left asked (from the held roll's 15 deg, NAV_ACCEL's tilt, to 5 deg left):
    # at least half of it flown (the wind's lean is in both ends and cancels), and the speed
    # east falling; the rates were flown as setpoints, not as a lost signal: the fallback came
    # COM_OF_LOSS_T after the last of them (asserted above)
    assert rolled_deg < -10.0 and slowed_mps < 0.0, (rolled_deg, slowed_mps)
    assert tilt_deg <= TILT_LIMIT_DEG, tilt_deg
    starts = [(0.0, 0.0), (0.0, 10.0)]  # (north, east) where each step starts
    for (north0, east0), target, (t0, t1) in zip(starts, steps, windows, strict=True):
        direction = (target[0] - north0, target[1] - east0)
        length = math.hypot(*direction)
        along = [
            ((s.pos_enu_m[1] - north0) * direction[0] + (s.pos_enu_m[0] - east0) * direction[1])
            / length
            for s in truth.between(t0, t1)
        ]
        overshoot = max(along) - length
        tilt_deg, when = truth.max_tilt_deg(t0, t1)
        print(f"step to {target}: overshoot {overshoot:.3f} m, max tilt {tilt_deg:.1f} deg")
        assert overshoot <= OVERSHOOT_FRACTION * length, (target, overshoot)
        assert tilt_deg <= TILT_LIMIT_DEG, (target, tilt_deg, when)


def test_offboard_refusals_acks_and_the_loss_fallback_at_speed_1() -> None:
    """Given a vehicle on the pad at --speed 1: invalid setpoints (FORCE_SET with an
    acceleration, frame LOCAL_OFFSET_NED, NaN position, yaw alone, a global position 3,689 km
    away, and SET_ATTITUDE_TARGET with a NaN body rate) are each refused by STATUSTEXT and
    are no proof of life: OFFBOARD is
    accepted disarmed (PX4's table) but arming in it is TEMPORARILY_REJECTED, one ACK per
    command; armed in Hold, OFFBOARD without a stream is TEMPORARILY_REJECTED too. With a
    stream it is accepted and the vehicle takes off; when the stream stops, Return comes
    within COM_OF_LOSS_T + 0.5 s of wall time."""
    with running_sitl(speed="1") as sitl, GroundStation(sitl) as gs:
        gs.wait_heartbeat()
        gs.wait_armable(ARMABLE_TIMEOUT_S)
        planner = Planner(gs)
        invalid = [
            ({"mask": 2048 | 512}, "force setpoints are not supported"),
            ({"frame": mavlink2.MAV_FRAME_LOCAL_OFFSET_NED}, "coordinate frame 7 unsupported"),
            ({"pos_ned": (math.nan, 0.0, -2.0)}, "position is not a finite number"),
            ({"mask": 511 | 2048}, "SET_POSITION_TARGET_LOCAL_NED invalid"),
        ]
        for fields, text in invalid:
            planner.stream_for(0.2, **fields)
            gs.wait_statustext(text)
        # a global position at PX4 SITL's Zurich home, 3,689 km from Jezero on the Mars sphere:
        # beyond NAV_REPOS_DIST (900 m), as a DO_REPOSITION there would be
        position_only = 0b1101_1111_1000  # velocity, acceleration, yaw and yaw rate ignored
        gs.mav.set_position_target_global_int_send(
            0, gs.target_system, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, position_only,
            473977420, 85455940, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
        gs.wait_statustext("SET_POSITION_TARGET_GLOBAL_INT refused: target too far away, 3,6")
        # body rates + thrust (MAVSDK's set_attitude_rate: type_mask 128, attitude ignored)
        gs.mav.set_attitude_target_send(0, gs.target_system, 1, 128, [1.0, 0.0, 0.0, 0.0],
                                        math.nan, 0.0, 0.0, 0.6)  # fmt: skip
        gs.wait_statustext("a body rate is not a number")
        ack = gs.set_mode(6, 0)
        assert ack.result == ACCEPTED, ack  # disarmed: always accepted
        extra = gs.poll("COMMAND_ACK", lambda m: m.command == SET_MODE, timeout_s=0.5)
        assert extra is None, f"a second COMMAND_ACK for one DO_SET_MODE: {extra}"
        gs.wait("HEARTBEAT", lambda m: m.custom_mode == OFFBOARD_CUSTOM_MODE, timeout_s=3.0,
                what="HEARTBEAT custom_mode 6 << 16")  # fmt: skip
        # the pre-arm bit of SYS_STATUS is OFFBOARD's now, clear without the signal (PX4):
        # a ground station that waits for it would not send the arm at all
        gs.wait(
            "SYS_STATUS",
            lambda m: not m.onboard_control_sensors_health & PREARM,
            timeout_s=3.0,
            what="SYS_STATUS with the pre-arm bit clear in OFFBOARD",
        )
        ack = gs.command(ARM, 1.0, when_armable=False)
        assert ack.result == TEMPORARILY_REJECTED, ack
        gs.wait_statustext("no offboard signal")
        assert gs.set_mode(4, 3).result == ACCEPTED  # Hold
        assert gs.command(ARM, 1.0).result == ACCEPTED
        ack = gs.set_mode(6, 0)
        assert ack.result == TEMPORARILY_REJECTED, ack  # armed, no signal
        planner.stream_for(0.3, pos_ned=(0.0, 0.0, 0.0))
        assert gs.set_mode(6, 0).result == ACCEPTED
        top = (0.0, 0.0, -1.5)
        planner.stream(
            lambda: {"pos_ned": top},
            lambda: at(gs, top, 0.15),
            timeout_s=FLIGHT_WAIT_S,
            what="the climb to 1.5 m in OFFBOARD",
        )
        silence_s = wait_mode_after_stop(gs, FlightMode.RTL, planner.last_sent_s)
    print(f"speed 1: fallback {silence_s:.3f} s after the last setpoint")
    assert LOSS_T_S - 0.05 <= silence_s <= LOSS_T_S + LOSS_SLACK_S, silence_s


# ---- a smooth stream against a mission in the same gusts -------------------------------------

CIRCLE_RADIUS_M = 3.0
CIRCLE_RATE_RAD_S = 0.4  # 1.2 m/s, 0.48 m/s^2: within NAV_SPEED and NAV_ACCEL
RAMP_S = 5.0  # the angular rate ramps in (and out) smoothly: the stream starts at rest
STREAM_S = 60.0
STREAM_SPEED = 8  # 60 s of stream in 7.5 s of wall time; the planner still sends at 6 Hz of it
FOLLOW_RMSE_M = 0.02
LATE_S = 0.05  # 6 ms of wall time at 8x, a third of a telemetry period: a descheduled planner
LATE_FRACTION = 0.2
ALT_M = 5.0


def _quintic(u: float) -> tuple[float, float, float]:
    u = min(max(u, 0.0), 1.0)
    return (
        10 * u**3 - 15 * u**4 + 6 * u**5,
        30 * u**2 - 60 * u**3 + 30 * u**4,
        (60 * u - 180 * u**2 + 120 * u**3),
    )


def circle_ned(t_s: float, centre_ned: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """p/v/a (NED) ``t_s`` into a level circle about ``centre_ned`` that starts at
    rest at its southern point and runs up to CIRCLE_RATE_RAD_S in RAMP_S (a smooth ramp of
    the angular rate, whose integral is the phase)."""
    w_max = CIRCLE_RATE_RAD_S
    if t_s < RAMP_S:
        s, ds, _ = _quintic(t_s / RAMP_S)
        u = t_s / RAMP_S
        phase = w_max * RAMP_S * (2.5 * u**4 - 3 * u**5 + u**6)
        w, dw = w_max * s, w_max * ds / RAMP_S
    else:
        phase = w_max * RAMP_S * 0.5 + w_max * (t_s - RAMP_S)
        w, dw = w_max, 0.0
    r = CIRCLE_RADIUS_M
    c, s_ = math.cos(phase), math.sin(phase)
    north, east = centre_ned[0] - r * c, centre_ned[1] + r * s_
    vn, ve = r * s_ * w, r * c * w
    an = r * c * w * w + r * s_ * dw
    ae = -r * s_ * w * w + r * c * dw
    return (north, east, centre_ned[2]), (vn, ve, 0.0), (an, ae, 0.0)


def test_a_smooth_stream_is_tracked_within_twice_the_mission_rmse(tmp_path: Path) -> None:
    """Given the S2 gusts at --speed 8 on the ideal navigation (the simulator's solution: the
    visual odometry's drift, which grows with the flight's length and reached 14 cm here after
    100 s, would otherwise be most of both errors and favour whichever is flown first): a
    mission (take-off to 5 m, a 6 m triangle) flown by FESO gives the true RMSE against its
    reference; then a 60 s p/v/a circle streamed in
    OFFBOARD (on the vehicle's own clock, as a planner on simulated time is) is tracked
    by FESO, truth against the reference the setpoints were turned into, within twice that,
    and that reference follows the stream as it arrived within FOLLOW_RMSE_M."""
    triangle = [(0.0, 0.0), (6.0, 0.0), (6.0, 6.0), (0.0, 0.0)]  # (east, north)
    items = [mission_item(i, mavlink2.MAV_CMD_NAV_WAYPOINT, e, n, ALT_M) for i, (e, n) in
             enumerate(triangle)]  # fmt: skip
    with (
        running_sitl(
            speed=str(STREAM_SPEED), gusts="S2_moderate", log_dir=tmp_path, extra=("--nav=ideal",)
        ) as sitl,
        GroundStation(sitl) as gs,
    ):
        gs.wait_heartbeat()
        assert gs.upload_mission(items) == mavlink2.MAV_MISSION_ACCEPTED
        assert gs.command(mavlink2.MAV_CMD_MISSION_START, 0, 0).result == ACCEPTED
        gs.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 1, timeout_s=FLIGHT_WAIT_S,
                what="the first leg of the triangle")  # fmt: skip
        mission_from_s = sim_time_s(gs)
        gs.wait("MISSION_ITEM_REACHED", lambda m: m.seq == len(items) - 1,
                timeout_s=FLIGHT_WAIT_S, what="the end of the triangle")  # fmt: skip
        mission_to_s = sim_time_s(gs)
        # the mission lands at its end: Hold instead, and start the circle where it holds
        assert gs.set_mode(4, 3).result == ACCEPTED
        gs.wait("LOCAL_POSITION_NED", lambda m: math.sqrt(m.vx**2 + m.vy**2 + m.vz**2) < 0.02,
                timeout_s=FLIGHT_WAIT_S, what="the hold after the triangle")  # fmt: skip
        planner = Planner(gs)
        here = position_ned(gs)
        assert here is not None
        centre = (here[0] + CIRCLE_RADIUS_M, here[1], here[2])
        start = {"pos_ned": circle_ned(0.0, centre)[0], "mask": MASK_PVA}
        planner.stream_for(0.3, **start)
        assert gs.set_mode(6, 0).result == ACCEPTED
        t0_s = sim_time_s(gs) + 1.0  # the circle starts a second of simulated time later
        # a planner on the vehicle's clock: one setpoint for each LOCAL_POSITION_NED (50 Hz of
        # wall time, 6 Hz of simulated time at 8x), for the simulated time it is stamped with
        deadline = time.monotonic() + STREAM_S * 2.0  # 60 s at 8x, and no slower than 1/2
        last = None
        while (now_s := sim_time_s(gs)) <= t0_s + STREAM_S:
            assert time.monotonic() < deadline, f"the circle: at {now_s - t0_s:.1f} s of 60"
            msg = gs.latest["LOCAL_POSITION_NED"]
            if msg is not last:
                last = msg
                p, v, a = circle_ned(max(now_s - t0_s, 0.0), centre)
                # the stamp it is for, in time_boot_ms (which PX4 and this FCU do not read)
                planner.send(p, v, a, mask=MASK_PVA, time_boot_ms=msg.time_boot_ms)
            gs.receive(0.005)
        assert gs.set_mode(4, 3).result == ACCEPTED
    truth = TruthTrack.read(sitl.log_path)
    refs = messages(sitl.log_path, "/fcu/ctrl/ref")

    def rmse(errors: list[float]) -> float:
        return math.sqrt(sum(e * e for e in errors) / len(errors))

    def tracking(start_s: float, end_s: float) -> list[float]:
        return [
            math.dist(truth.at(t).pos_enu_m, r["pos_enu_m"])
            for t, r in refs
            if start_s <= t <= end_s
        ]

    mission_errors = tracking(mission_from_s, mission_to_s)
    offboard_errors = tracking(t0_s, t0_s + STREAM_S)
    # the stream as the vehicle received it: each setpoint from its arrival (the log's
    # simulated time) carried on with its own velocity and acceleration until the next one
    received = [
        (t, m)
        for t, m in messages(sitl.log_path, "/mavlink/255/190/SET_POSITION_TARGET_LOCAL_NED")
        if t0_s <= t <= t0_s + STREAM_S
    ]
    ref_times = [t for t, _ in refs]
    follow_errors, stream_errors = [], []
    late = 0
    for (t_a, m), (t_b, _) in zip(received, [*received[1:], (t0_s + STREAM_S, None)], strict=True):
        if t_a - m["time_boot_ms"] * 1e-3 > LATE_S:
            late += 1  # the planner was descheduled: its setpoint is for a moment long past
            continue
        lo, hi = bisect.bisect_left(ref_times, t_a), bisect.bisect_right(ref_times, t_b)
        for t, r in refs[lo:hi]:
            tau = t - t_a
            north = m["x"] + m["vx"] * tau + 0.5 * m["afx"] * tau * tau
            east = m["y"] + m["vy"] * tau + 0.5 * m["afy"] * tau * tau
            down = m["z"] + m["vz"] * tau + 0.5 * m["afz"] * tau * tau
            follow_errors.append(math.dist(r["pos_enu_m"], (east, north, -down)))
            stream_errors.append(math.dist(truth.at(t).pos_enu_m, (east, north, -down)))
    print(
        f"FESO tracking RMSE: mission {1e3 * rmse(mission_errors):.1f} mm over"
        f" {len(mission_errors)} steps, offboard {1e3 * rmse(offboard_errors):.1f} mm over"
        f" {len(offboard_errors)} steps; reference vs stream RMSE"
        f" {1e3 * rmse(follow_errors):.1f} mm; truth vs stream RMSE"
        f" {1e3 * rmse(stream_errors):.1f} mm, max {1e3 * max(stream_errors):.1f} mm;"
        f" {len(received)} setpoints, {late} late"
    )
    assert len(offboard_errors) > 0.9 * STREAM_S * 400, len(offboard_errors)
    assert rmse(offboard_errors) <= 2.0 * rmse(mission_errors), (
        rmse(offboard_errors),
        rmse(mission_errors),
    )
    # the reference follows the stream: 1.3 mm worst between setpoints 0.05 s apart and 5 mm
    # 0.25 s apart in the unit tests (10 Hz of simulated time here), plus the jitter of the
    # telemetry stamps the planner paces itself by (3-10 mm RMS measured, the more the busier
    # the machine: fewer setpoints per simulated second). Setpoints that
    # arrive more than LATE_S after the moment they are for (the planner shares two busy
    # cores with the simulation) are the planner's error, not the vehicle's: left out, and
    # there must be few of them for the run to say anything
    assert late <= LATE_FRACTION * len(received), (late, len(received))
    assert rmse(follow_errors) <= FOLLOW_RMSE_M, rmse(follow_errors)
