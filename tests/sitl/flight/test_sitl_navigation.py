"""The onboard estimator end to end: ``mars-sitl fly`` and ``run`` as a user runs them, judged
by the simulator's truth in the MCAP log (tests/truth_log.py), on simulated time.

* the default flight (bundled mission, S2 gusts, ``--nav ekf``) completes, and its report
  splits the tracking error into the navigation's and the controller's;
* a pymavlink ground station sees ESTIMATOR_STATUS at its 5 Hz, with attitude, velocity and
  position aiding flagged in flight, and is refused arming, with the reason, before the
  estimator has levelled and settled;
* Ingenuity's navigation incidents replayed through the simulator's knobs (navigation.md
  §1.4): the image-timestamp slip of flight 6, the camera/IMU desynchronisation of flight 53
  and the featureless sand of flights 71-72. Each test first checks that the fault reached
  the FCU (in the logged ODOMETRY), then judges what the vehicle truly did.

The scenario flights fly short missions in calm air (so that what moves the vehicle off its
path is the navigation fault alone) at ``--speed max``; every flight is bounded by
test_sitl_fly.FLY_TIMEOUT_S of wall time, every sim-time limit is stated with its reason.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import orjson
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, running_sitl
from test_sitl_fly import FESO_RMSE_BOUND_M, FlyRun, fly
from truth_log import TruthTrack, first_text, messages, statustexts

from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.health import EstimatorFlags
from fcu.mission.nav_params import NavParams
from logs.reader import open_log
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.sim_params import SimParams

LTP = LocalTangentPlane()
SIM = SimParams()
EKF = EkfParams()
NAV = NavParams()
MARS_G_MPS2 = 3.711
TAKEOFF, WAYPOINT, LAND, CHANGE_SPEED = 22, 16, 21, 178
VIO_PERIOD_S = 1.0 / SIM.vio_rate_hz
VIO_LATENCY_S = SIM.vio_delay_ms * 1e-3  # capture to arrival (whole steps)

# ---- limits shared by the scenarios ------------------------------------------------------------

# NAV_LAND_SPD (0.5 m/s) is the landing's descent limit; its description counts a touchdown
# above 1 m/s as hard. A dead-reckoned landing must still be a soft one.
TOUCHDOWN_DESCENT_MAX_MPS = 1.0
# Flight 72 broke its blades touching down with a high horizontal speed whose figure is not
# public (navigation.md §1.4). Skids sliding at 0.3 m/s is a walking pace: a velocity estimate
# wrong by more than that after the ~10 s of a dead-reckoned stop and descent is the flight-72
# failure this limit catches (measured: 0.1-0.2 m/s).
TOUCHDOWN_HORIZONTAL_MAX_MPS = 0.3
# Dead reckoning on the IMU and the rangefinder, from the loss of vision to touchdown (~10-15 s):
# a 0.5 deg attitude error leans the velocity by 0.03 m/s^2, 0.04 m/s of error after 12 s; with
# the velocity error held at the loss, a position error under 1 m (measured: 0.2-0.4 m).
DEAD_RECKONING_ALLOWANCE_M = 1.0


def stop_distance_m(speed_mps: float) -> float:
    """How far the FCU's brake carries the vehicle from a steady speed: about
    1.05 v^2 / NAV_ACCEL, the price of its C4 reference (fcu.mission.flight_tasks.BrakeTask)."""
    return 1.05 * speed_mps**2 / NAV.accel_mps2


# ---- missions ------------------------------------------------------------------------------------


def write_plan(
    path: Path,
    items: Sequence[tuple[float, ...]],
    *,
    yaw_deg: float | None = None,
) -> Path:
    """A QGroundControl .plan of (command, east m, north m, up m, param2[, param1]) around the
    default home, frame GLOBAL_RELATIVE_ALT (3); DO_CHANGE_SPEED's param2 is the speed, a
    waypoint's param1 its hold time (s). ``yaw_deg`` is every navigation item's param4 (compass
    degrees; None: keep the heading)."""
    out = []
    for i, (command, east, north, up, param2, *rest) in enumerate(items):
        geo = LTP.to_geo((east, north, 0.0))
        if command == CHANGE_SPEED:
            params = [1.0, param2, -1.0, 0.0, 0.0, 0.0, 0.0]
            frame = 2
        else:
            param1 = rest[0] if rest else 0.0
            params = [param1, 0.0, 0.0, yaw_deg, geo.lat_deg, geo.lon_deg, up]
            frame = 3
        out.append(
            {
                "type": "SimpleItem",
                "command": command,
                "frame": frame,
                "autoContinue": True,
                "doJumpId": i + 1,
                "params": params,
            }
        )
    plan = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "mars-sitl",
        "mission": {
            "version": 2,
            "firmwareType": 0,
            "vehicleType": 3,
            "plannedHomePosition": [18.4447, 77.4508, 0.0],
            "items": out,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }
    path.write_text(json.dumps(plan))
    return path


def fly_scenario(
    tmp: Path,
    items: Sequence[tuple[float, ...]],
    *extra: str,
    yaw_deg: float | None = None,
) -> tuple[FlyRun, TruthTrack, list[tuple[float, str]]]:
    """``mars-sitl fly PLAN --gusts calm EXTRA``: the run, the true track and the FCU's
    STATUSTEXTs (with their sim times) from its log."""
    plan = write_plan(tmp / "scenario.plan", items, yaw_deg=yaw_deg)
    run = fly(tmp, "feso", str(plan), "--gusts=calm", *extra)
    log_path = run.report.get("log_path")
    assert log_path, f"no log in the report (exit {run.returncode}):\n{run.stdout}\n{run.stderr}"
    return run, TruthTrack.read(Path(log_path)), statustexts(Path(log_path))


def odometry_ages(log_path: Path) -> list[tuple[float, float]]:
    """Each ODOMETRY the FCU received: (arrival sim time s, arrival minus its stamp s)."""
    return [(t, t - m["time_usec"] * 1e-6) for t, m in messages(log_path, "/mavlink/1/25/ODOMETRY")]


def modes(log_path: Path) -> list[tuple[float, str]]:
    return [(t, m["mode"]) for t, m in messages(log_path, "/fcu/mode")]


def assert_soft_touchdown(truth: TruthTrack, after_s: float, where: str) -> None:
    touchdown = truth.touchdown(after_s)
    assert touchdown.descent_mps < TOUCHDOWN_DESCENT_MAX_MPS, (
        f"{where}: true descent at touchdown {touchdown.descent_mps:.2f} m/s, limit "
        f"{TOUCHDOWN_DESCENT_MAX_MPS} m/s"
    )
    assert touchdown.horizontal_mps < TOUCHDOWN_HORIZONTAL_MAX_MPS, (
        f"{where}: true horizontal speed at touchdown {touchdown.horizontal_mps:.2f} m/s, "
        f"limit {TOUCHDOWN_HORIZONTAL_MAX_MPS} m/s (flight 72)"
    )


# ---- 1. the default flight ----------------------------------------------------------------------


def vio_drift_bound_m(flight_s: float, radius_m: float) -> float:
    """Three sigma of the odometry's drift at the end of a ``flight_s`` flight that went up to
    ``radius_m`` from home (sim_bridge.sensors.vio): the position walk on both horizontal
    axes, the heading walk turning the odometry frame about home, the white noise, and the
    rangefinder's noise for the height. The RMS of a random walk over a flight exceeds three
    sigma of its end only if the walk's maximum does, which a Gaussian walk does with
    probability ~0.5 %."""
    walk = 2.0 * SIM.vio_pos_walk**2 + (SIM.vio_yaw_walk * radius_m) ** 2
    horizontal = walk * flight_s
    white = 3.0 * SIM.vio_pos_sigma_m**2
    height = SIM.range_noise_m**2
    return 3.0 * math.sqrt(horizontal + white + height)


@pytest.mark.slow
def test_default_fly_on_the_estimator_completes_and_its_error_is_the_navigation(
    default_fly: Callable[[str], FlyRun],
) -> None:
    """Given ``mars-sitl fly`` with its defaults (feso, ``--nav ekf``, S2 gusts, the bundled
    survey), the mission completes and lands; the report has nav_rmse_m (estimate vs truth)
    and control_rmse_m (estimate vs reference) over the same steps as rmse_m (truth vs
    reference). Since truth - ref = (truth - est) + (est - ref) step by step, Minkowski's
    inequality bounds rmse_m by their sum and below by their difference; the navigation is
    the larger share, within the odometry's drift bound for the flight, and the controller
    tracks its estimate within the bound it meets on the ideal navigation (5 cm)."""
    run = default_fly("feso")
    assert run.returncode == 0, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}"
    r = run.report
    assert r["mission_items_reached"] == r["mission_items_total"] and r["landed"], run.stdout
    assert r["nav_source"] == "estimator", r["nav_source"]  # --nav ekf: the estimator flew
    rmse, nav, control = r["rmse_m"], r["nav_rmse_m"], r["control_rmse_m"]
    assert all(isinstance(v, float) and v > 0 for v in (rmse, nav, control)), (rmse, nav, control)
    figures = f"rmse {rmse:.4f} m, nav {nav:.4f} m, control {control:.4f} m"
    assert rmse <= nav + control + 1e-9, figures
    assert rmse >= nav - control - 1e-9, figures
    assert nav > control, f"the navigation should be the larger share: {figures}"
    assert control < FESO_RMSE_BOUND_M, f"{figures}; control limit {FESO_RMSE_BOUND_M} m"
    truth = TruthTrack.read(Path(r["log_path"]))
    radius = max(math.hypot(s.pos_enu_m[0], s.pos_enu_m[1]) for s in truth.samples)
    bound = vio_drift_bound_m(r["sim_time_s"], radius)
    assert nav < bound, (
        f"{figures}; VIO drift bound {bound:.3f} m for {r['sim_time_s']:.0f} s up to "
        f"{radius:.1f} m from home"
    )


# The consistency figures: 99 % of the range and odometry test ratios below 1, and the
# reported position accuracy covering the true error 95 % of the time, per axis, as
# |estimate - truth| <= 1.96 sigma on every step with a reference (measured: 100 % of 24 273
# ratios; 99.7 / 100.0 / 98.1 % east, north, up).
RATIOS_BELOW_1_MIN = 0.99
COVERAGE_MIN = 0.95
AIDS = ("range", "vision_pos", "vision_vel", "vision_yaw")


@pytest.mark.slow
def test_default_fly_estimator_is_consistent(default_fly: Callable[[str], FlyRun]) -> None:
    run = default_fly("feso")
    assert run.returncode == 0, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}"
    ratios: list[float] = []
    estimates: dict[int, dict] = {}  # by log time (ns): the step's estimate, truth, reference
    truths: dict[int, list[float]] = {}
    steps_with_reference: list[int] = []
    log = open_log(Path(run.report["log_path"]))
    topics = ["/fcu/est/innovations", "/fcu/est/state", "/sim/truth/state", "/fcu/ctrl/ref"]
    for m in log.iter_messages(topics):  # one pass over the log
        topic = m.topic
        if topic == "/fcu/ctrl/ref":
            steps_with_reference.append(m.log_time)
            continue
        data = orjson.loads(m.data)
        if topic == "/fcu/est/innovations":
            if data["sensor"] in AIDS:
                ratios.append(data["test_ratio"])
        elif topic == "/fcu/est/state":
            estimates[m.log_time] = data
        else:
            truths[m.log_time] = data["pos_enu_m"]
    assert ratios, "no range or odometry innovation in the log"
    below = sum(1 for r in ratios if r < 1.0) / len(ratios)
    assert below >= RATIOS_BELOW_1_MIN, f"{100 * below:.2f} % of {len(ratios)} ratios below 1"
    covered, steps = [0, 0, 0], 0
    for t in steps_with_reference:
        est, truth = estimates.get(t), truths.get(t)
        if est is None or truth is None:
            continue
        steps += 1
        for axis in range(3):
            error = abs(est["pos_enu_m"][axis] - truth[axis])
            covered[axis] += error <= 1.96 * est["pos_std_enu_m"][axis]
    assert steps > 0.9 * run.report["sim_time_s"] * 400, f"{steps} steps compared"
    coverage = [c / steps for c in covered]
    assert min(coverage) >= COVERAGE_MIN, f"coverage east/north/up {coverage} over {steps} steps"
    print(f"{100 * below:.2f} % of {len(ratios)} ratios < 1; coverage {coverage}")


# ---- 2. ESTIMATOR_STATUS and the arming check, from pymavlink ----------------------------------

ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
STATUS_RATE_HZ = 5.0  # fcu.telemetry.streams: ESTIMATOR_STATUS's default rate (wall clock)
RATE_WINDOW_S = 4.0  # 20 messages: one missed or extra message moves the rate by 5 %
IN_FLIGHT_FLAGS = (
    EstimatorFlags.ATTITUDE
    | EstimatorFlags.VELOCITY_HORIZ
    | EstimatorFlags.VELOCITY_VERT
    | EstimatorFlags.POS_HORIZ_REL
    | EstimatorFlags.POS_VERT_AGL
)
# levelling (EKF2_ALIGN_T) and settling (fcu.estimation.onboard.SETTLE_S): 3 s of sim time,
# and 2 s for the ground station's first look
READY_BY_S = 6.0


# A take-off with a heading, from the pad's east-facing start: yaw 0 (north) is QGC's default
# in a WPL file and MAVSDK's goto, a 90 deg turn in the climb, most of it below the
# odometry's floor, on the heading the estimator kept on the pad. The climb and turn need
# almost no tilt in calm air (measured: 1.7 deg on the estimator, 0.5 deg on the ideal
# navigation); 5 deg is far under the 55 deg at which the vehicle rolled over when its
# heading was 12 deg uncertain at lift-off. The leg north that follows pitches 16 deg on
# either navigation, so the limit holds until the take-off's altitude is reached.
TURN_TILT_MAX_DEG = 5.0
TURN_HEADING_TOL_DEG = 3.0  # the mission's heading, held after the climb (measured: 0.1 deg)
TURN_ALT_M = 3.0


def test_a_turn_to_north_in_the_take_off_climb_is_flown_level(tmp_path: Path) -> None:
    items = [
        (TAKEOFF, 0.0, 0.0, TURN_ALT_M, 0.0),
        (WAYPOINT, 0.0, 2.0, TURN_ALT_M, 0.0),
        (LAND, 0.0, 2.0, 0.0, 0.0),
    ]
    run, truth, _ = fly_scenario(tmp_path, items, yaw_deg=0.0)
    assert run.returncode == 0, f"exit {run.returncode}:\n{run.stdout}\n{run.stderr}"
    report = run.report
    reached = (report.get("mission_items_reached"), report.get("mission_items_total"))
    assert reached == (3, 3) and report.get("landed"), report
    lift_off = truth.lift_off_s()
    climb = []
    for s in truth.between(lift_off, truth.times[-1]):  # bounded: the logged flight
        if s.pos_enu_m[2] > TURN_ALT_M - 0.05:
            break
        climb.append(s)
    assert climb and climb[-1].pos_enu_m[2] > TURN_ALT_M - 0.1, "the climb never ended"
    tilt = math.degrees(max(max(abs(s.euler_rad[0]), abs(s.euler_rad[1])) for s in climb))
    assert tilt < TURN_TILT_MAX_DEG, f"true tilt in the climb and turn {tilt:.1f} deg"
    # ENU yaw 90 deg is north: the heading at the waypoint, the turn done
    at_waypoint = [s for s in truth.between(climb[-1].t_s, truth.times[-1]) if s.pos_enu_m[1] > 1.9]
    assert at_waypoint, "the vehicle never reached the waypoint 2 m north"
    heading_err = abs(math.degrees(at_waypoint[0].euler_rad[2]) - 90.0)
    assert heading_err < TURN_HEADING_TOL_DEG, f"heading off north by {heading_err:.1f} deg"
    assert_soft_touchdown(truth, lift_off + 1.0, "turned take-off")


# A hover below the odometry's 1 m floor (take-off to 0.6 m, a 20 s hold, land): nothing aids
# the horizontal states there. Before the rangefinder was kept to the vertical channel
# (fcu.estimation.aiding.RANGE_CORRECTS) the vehicle rolled over 3-5 s into the hold (5 of 6
# flights); MAVSDK's goto example met it in the take-off climb.
LOW_HOVER_ALT_M = 0.6
LOW_HOVER_S = 20.0
# A level hover in calm air (measured 0.7-1.1 deg, in process and here): 5 deg is far from the
# tilt of a vehicle that starts to oscillate, let alone the 90 deg it reached.
LOW_HOVER_TILT_MAX_DEG = 5.0
# Dead reckoning for 20 s on the velocity error of the climb (measured drift 0.4-0.5 m here,
# 0.2-1.0 m over 12 seeds in process): 0.1 m/s held is 2 m.
LOW_HOVER_DRIFT_MAX_M = 2.0


def test_a_hover_below_the_odometry_floor_holds_level_and_lands(tmp_path: Path) -> None:
    items = [
        (TAKEOFF, 0.0, 0.0, LOW_HOVER_ALT_M, 0.0),
        (WAYPOINT, 0.0, 0.0, LOW_HOVER_ALT_M, 0.0, LOW_HOVER_S),
        (LAND, 0.0, 0.0, 0.0, 0.0),
    ]
    run, truth, texts = fly_scenario(tmp_path, items)
    assert run.returncode == 0, f"exit {run.returncode}:\n{run.stdout}\n{run.stderr}"
    assert run.report.get("landed"), run.report
    lift_off = truth.lift_off_s()
    touchdown = truth.touchdown(lift_off + 1.0)
    # the hold, from the climb's end to the start of the descent (touchdown less the 1.2 s a
    # 0.6 m descent at NAV_LAND_SPD takes, and a margin)
    hold_end = touchdown.sample.t_s - 2.0
    assert hold_end - lift_off > LOW_HOVER_S, f"hovered {hold_end - lift_off:.1f} s"
    tilt_deg, when_s = truth.max_tilt_deg(lift_off, hold_end)
    assert tilt_deg < LOW_HOVER_TILT_MAX_DEG, f"true tilt {tilt_deg:.1f} deg at {when_s:.2f} s"
    drift = math.hypot(*touchdown.sample.pos_enu_m[:2])
    assert drift < LOW_HOVER_DRIFT_MAX_M, f"landed {drift:.2f} m from the take-off point"
    assert_soft_touchdown(truth, lift_off + 1.0, "low hover")
    assert not [x for _, x in texts if "failsafe" in x or "failure" in x], texts
    print(f"low hover: max tilt {tilt_deg:.1f} deg, drift {drift:.2f} m")


def sim_time_s(gcs: GroundStation) -> float:
    status = gcs.latest.get("ESTIMATOR_STATUS")
    return math.nan if status is None else status.time_usec * 1e-6


def test_estimator_status_at_5_hz_in_flight_and_arming_refused_until_ready() -> None:
    """Given ``mars-sitl run --speed 1`` (sim time is wall time, so the ~2 s the estimator
    needs to level and settle is longer than a ground station needs to send its first
    command), an arm request sent on the first heartbeat is DENIED with the STATUSTEXT
    "arm refused: estimator ..."; once SYS_STATUS's pre-arm bit is set the vehicle arms,
    takes off to 2 m, and in the hover ESTIMATOR_STATUS comes at 5 Hz (+-10 %) with the
    attitude, horizontal and vertical velocity, relative position and height-above-ground
    flags set and no fault flag."""
    with running_sitl(speed="1") as sitl:
        gcs = GroundStation(sitl)
        try:
            gcs.wait_heartbeat()
            ack = gcs.command(ARM, 1, when_armable=False)  # at once, as a hasty script would
            early_s = sim_time_s(gcs)
            assert ack.result == mavlink2.MAV_RESULT_DENIED, (
                f"arm at sim {early_s:.2f} s was answered {ack.result}; the estimator needs"
                f" ~2 s: {gcs.statustexts[-4:]}"
            )
            reason = gcs.wait_statustext("arm refused: estimator")
            gcs.wait_armable(timeout_s=READY_BY_S + 10.0)
            ready_s = sim_time_s(gcs)
            assert ready_s < READY_BY_S, f"pre-arm passed only at sim {ready_s:.2f} s"
            assert gcs.command(ARM, 1).result == mavlink2.MAV_RESULT_ACCEPTED, gcs.statustexts
            ack = gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 2.0)
            assert ack.result == mavlink2.MAV_RESULT_ACCEPTED, ack
            gcs.wait(
                "LOCAL_POSITION_NED",
                lambda m: abs(-m.z - 2.0) < 0.1,
                timeout_s=30.0,
                what="the hover at 2 m +- 0.1 m",
            )
            statuses: list[tuple[float, mavlink2.MAVLink_message]] = []
            gcs.listeners.append(
                lambda m: (
                    statuses.append((time.monotonic(), m))
                    if m.get_type() == "ESTIMATOR_STATUS"
                    else None
                )
            )
            gcs.poll("ESTIMATOR_STATUS", lambda m: False, timeout_s=RATE_WINDOW_S)
        finally:
            gcs.close()
    assert len(statuses) >= 2, f"{len(statuses)} ESTIMATOR_STATUS in {RATE_WINDOW_S} s"
    span_s = statuses[-1][0] - statuses[0][0]
    rate_hz = (len(statuses) - 1) / span_s
    assert abs(rate_hz - STATUS_RATE_HZ) < 0.1 * STATUS_RATE_HZ, (
        f"ESTIMATOR_STATUS at {rate_hz:.2f} Hz ({len(statuses)} in {span_s:.2f} s)"
    )
    for _, status in statuses:
        flags = EstimatorFlags(status.flags)
        assert flags & IN_FLIGHT_FLAGS == IN_FLIGHT_FLAGS, f"in flight: {flags!r}"
        assert not flags & EstimatorFlags.ACCEL_ERROR, f"in flight: {flags!r}"
    print(
        f"arm refused at sim {early_s:.2f} s ({reason!r}), ready at {ready_s:.2f} s; "
        f"ESTIMATOR_STATUS {rate_hz:.2f} Hz in flight"
    )


# ---- 3. flight 6: the timestamp slip ----------------------------------------------------------

SLIP_SPEED_MPS = 4.0  # flight 6 flew its legs at 4 m/s (navigation.md §1.4)
# One leg at 3 m: the climb and the speed-up take until ~21 s of flight (above 3.6 m/s from
# 21 to 26.5 s, measured), then the brake, 1.05 v^2/a = 17 m; the slip (on the flight clock,
# from arming) is in the middle of the cruise.
SLIP_LEG_EAST_M = 60.0
SLIP_FLIGHT_T_S = 23.5
# The tilt the FCU's references ask for at most, NAV_ACCEL = 1 m/s^2 at Mars gravity, is
# 15.1 deg; the drag at 4 m/s and the controller's transients add some (the same flight without
# the slip peaks at 15.8 deg while speeding up). Flight 6's filter "correcting phantom errors"
# rolled and pitched by more than 20 deg: 18 deg lies between the two.
MAX_TILT_DEG = math.degrees(math.atan(NAV.accel_mps2 / MARS_G_MPS2)) + 3.0
LANDING_TOLERANCE_M = 1.0  # the mission's landing point, by the truth (flight 6: within 5 m)


@pytest.mark.slow
def test_flight_6_timestamp_slip_is_ridden_through_without_oscillation(tmp_path: Path) -> None:
    """Given SIM_VIO_SLIP_T (one camera frame lost unnoticed at 4 m/s, every later image
    stamped one frame, 33 ms, early), the filter fuses the stamps it is given. The error this
    makes is speed x 33 ms = 13 cm, the size of the odometry's own drift: the right behaviour
    is to ride through it, as Ingenuity's design did, not to abandon vision. So: the slip
    arrived (one frame missing from the ODOMETRY stream, later ones a frame older on
    arrival), no navigation failsafe fires, the vehicle never tilts beyond what its
    references ask plus drag (18 deg; flight 6 exceeded 20), every item is reached and it lands,
    softly, within 1 m of the landing point by the truth."""
    run, truth, texts = fly_scenario(
        tmp_path,
        [
            (TAKEOFF, 0.0, 0.0, 3.0, 0.0),
            (CHANGE_SPEED, 0.0, 0.0, 0.0, SLIP_SPEED_MPS),
            (WAYPOINT, SLIP_LEG_EAST_M, 0.0, 3.0, 0.0),
            (LAND, SLIP_LEG_EAST_M, 0.0, 0.0, 0.0),
        ],
        f"--sim-param=SIM_VIO_SLIP_T={SLIP_FLIGHT_T_S}",
    )
    log_path = Path(run.report["log_path"])
    ages = odometry_ages(log_path)
    latency_s = VIO_LATENCY_S
    slipped = [i for i, (_, age) in enumerate(ages) if age > latency_s + 0.5 * VIO_PERIOD_S]
    assert slipped, f"no fix arrived a frame late: ages {sorted({round(a, 3) for _, a in ages})}"
    slip_s = ages[slipped[0]][0]
    gap_s = slip_s - ages[slipped[0] - 1][0]
    assert gap_s > 1.5 * VIO_PERIOD_S, f"no frame missing at the slip ({gap_s:.3f} s between)"
    late = [age for _, age in ages[slipped[0] :]]
    # frames are captured and sent on the 400 Hz step grid: a frame period is 33.3 ms to within
    # a step, and so is the latency (measured ages 80.0-82.5 ms, against 50.0 before the slip)
    step_s = 1.0 / 400.0
    off_s = max(abs(a - latency_s - VIO_PERIOD_S) for a in late)
    assert off_s <= 2 * step_s + 1e-6, (min(late), max(late))
    speed = truth.at(slip_s).horizontal_speed_mps
    assert speed > 0.9 * SLIP_SPEED_MPS, f"the slip came at {speed:.2f} m/s, not in cruise"

    failsafes = [(t, x) for t, x in texts if "failsafe" in x]
    assert not failsafes, f"a 33 ms slip tripped the navigation failsafe: {failsafes}"
    assert run.returncode == 0 and run.report["landed"], f"{run.stdout}\n{run.stderr}"
    touchdown = truth.touchdown(slip_s)
    tilt_deg, when_s = truth.max_tilt_deg(slip_s, touchdown.sample.t_s)
    assert tilt_deg <= MAX_TILT_DEG, (
        f"true tilt {tilt_deg:.1f} deg at sim {when_s:.2f} s after the slip at {slip_s:.2f} s;"
        f" limit {MAX_TILT_DEG:.1f} deg"
    )
    miss = math.dist(touchdown.sample.pos_enu_m[:2], (SLIP_LEG_EAST_M, 0.0))
    assert miss < LANDING_TOLERANCE_M, f"landed {miss:.2f} m from the landing point"
    assert_soft_touchdown(truth, slip_s, "flight 6")
    print(
        f"slip at sim {slip_s:.2f} s at {speed:.2f} m/s; max tilt {tilt_deg:.1f} deg; "
        f"landed {miss:.2f} m from the point; nav RMSE {run.report['nav_rmse_m']:.3f} m"
    )


# ---- 4. flight 53: camera and IMU out of sync -------------------------------------------------

DESYNC_FLIGHT_T_S = 22.0  # on the flight clock: the climb takes ~13 s, then the leg east
DESYNC_RATE_MS_PER_S = 50.0  # the camera clock walks off the IMU's at 5 %
# When the fixes become unusable: stamped older than the fusion horizon (EKF2_DELAY_MAX) when
# they arrive, i.e. an offset beyond the horizon minus the camera's latency; or stamped after
# their arrival by more than a filter period (EKF2_PREDICT_US): an offset above the latency
# plus that period. Then EKF2_EV_REJ_T of them in a row, plus 0.5 s for the frames in between
# and the gate, which may catch the growing timing error earlier.
LATE_OFFSET_S = EKF.delay_max_usec * 1e-6 - VIO_LATENCY_S
FUTURE_OFFSET_S = VIO_LATENCY_S + EKF.predict_us * 1e-6
DETECTION_SLACK_S = 0.5


@pytest.mark.slow
@pytest.mark.parametrize(
    ("direction", "rate_ms_per_s"),
    [("behind", -DESYNC_RATE_MS_PER_S), ("ahead", DESYNC_RATE_MS_PER_S)],
)
def test_flight_53_desync_is_detected_and_the_vehicle_lands(
    tmp_path: Path, direction: str, rate_ms_per_s: float
) -> None:
    """Given the camera's clock walking off the IMU's at 50 ms/s from SIM_VIO_DSYNC_T, in
    cruise at 2 m/s (flight 53's direction is not public: both), the offset reached the FCU
    (the logged fixes' age on arrival), the estimator rejects the fixes once they are unusable
    and says "visual odometry rejected (camera and IMU out of sync?)" within the time the
    offset takes to get there plus EKF2_EV_REJ_T, the FCU switches to LAND (Ingenuity's
    LAND_NOW), and the vehicle touches down softly, within the brake's distance plus the
    dead-reckoning allowance of where it was when the failsafe fired, and disarms."""
    east_m = 40.0
    run, truth, texts = fly_scenario(
        tmp_path,
        [
            (TAKEOFF, 0.0, 0.0, 5.0, 0.0),
            (WAYPOINT, east_m, 0.0, 5.0, 0.0),
            (LAND, east_m, 0.0, 0.0, 0.0),
        ],
        f"--sim-param=SIM_VIO_DSYNC_T={DESYNC_FLIGHT_T_S}",
        f"--sim-param=SIM_VIO_DSYNC_RT={rate_ms_per_s}",
    )
    log_path = Path(run.report["log_path"])
    ages = odometry_ages(log_path)
    nominal = VIO_LATENCY_S
    off = [(t, age) for t, age in ages if abs(age - nominal) > 0.005]
    assert off, f"the desync never reached the fixes: ages {sorted({round(a, 3) for _, a in ages})}"
    onset_s = off[0][0]
    worst = max(off, key=lambda ta: abs(ta[1] - nominal))
    print(f"desync {direction}: onset sim {onset_s:.2f} s, worst age {worst[1]:.3f} s")

    rejected_s = first_text(texts, "failsafe: visual odometry rejected (camera and IMU out of sync")
    threshold_s = LATE_OFFSET_S if rate_ms_per_s < 0 else FUTURE_OFFSET_S
    limit_s = threshold_s / (abs(rate_ms_per_s) * 1e-3) + EKF.vision_reject_s + DETECTION_SLACK_S
    assert rejected_s - onset_s < limit_s, (
        f"rejected {rejected_s - onset_s:.2f} s after the onset; limit {limit_s:.2f} s; {texts}"
    )
    first_failsafe_s = min(t for t, x in texts if x.startswith("failsafe:"))
    landing = [t for t, mode in modes(log_path) if mode == "AUTO.LAND" and t >= first_failsafe_s]
    assert landing, f"no LAND after the failsafe at {first_failsafe_s:.2f} s: {modes(log_path)}"
    first_text(texts, "landed: disarmed")
    at_failsafe = truth.at(first_failsafe_s)
    touchdown = truth.touchdown(first_failsafe_s)
    moved = math.dist(touchdown.sample.pos_enu_m[:2], at_failsafe.pos_enu_m[:2])
    allowed = stop_distance_m(at_failsafe.horizontal_speed_mps) + DEAD_RECKONING_ALLOWANCE_M
    assert moved < allowed, (
        f"touched down {moved:.2f} m from the failsafe point (speed there "
        f"{at_failsafe.horizontal_speed_mps:.2f} m/s); limit {allowed:.2f} m"
    )
    assert_soft_touchdown(truth, first_failsafe_s, f"flight 53 ({direction})")
    print(
        f"detected {rejected_s - onset_s:.2f} s after the onset; touchdown {moved:.2f} m from "
        f"the failsafe point, {touchdown.descent_mps:.2f} m/s down, "
        f"{touchdown.horizontal_mps:.2f} m/s across"
    )


# ---- 5. flights 71-72: featureless sand ---------------------------------------------------------

# sim_bridge/sensors/texture_profiles/sand_strip.json: poor texture from 25 m east, none from 30
SAND_STARTS_EAST_M = 25.0
FEATURELESS_EAST_M = 30.0


@pytest.mark.slow
def test_flights_71_72_featureless_sand_lands_near_where_vision_was_lost(tmp_path: Path) -> None:
    """Given ``--texture sand_strip`` and a leg 50 m east at 3 m and 2 m/s, the odometry's
    fixes stop over the sand (the disturbance arrived: the last fix came from above the
    strip's edge), the FCU says "visual odometry lost" within EKF2_EV_TOUT of the last fix and
    lands on dead reckoning; the true touchdown is within the distance flown before the
    timeout, the brake's distance and the dead-reckoning allowance of where the last fix was
    taken, and soft (flight 72's touchdown was not)."""
    run, truth, texts = fly_scenario(
        tmp_path,
        [
            (TAKEOFF, 0.0, 0.0, 3.0, 0.0),
            (WAYPOINT, 50.0, 0.0, 3.0, 0.0),
            (LAND, 50.0, 0.0, 0.0, 0.0),
        ],
        "--texture=sand_strip",
    )
    log_path = Path(run.report["log_path"])
    lost_s = first_text(texts, "failsafe: visual odometry lost, landing on dead reckoning")
    fixes = [t for t, _ in odometry_ages(log_path) if t <= lost_s]
    assert fixes, "no fix before the failsafe"
    last_fix_s = fixes[-1]
    last_fix = truth.at(last_fix_s)
    east = last_fix.pos_enu_m[0]
    assert SAND_STARTS_EAST_M <= east <= FEATURELESS_EAST_M + 0.5, (
        f"the last fix came from {east:.2f} m east, not the strip's edge"
    )
    # the failsafe is checked every step: the timeout, plus the camera's latency and a frame
    waited_s = lost_s - last_fix_s
    assert waited_s <= EKF.vision_timeout_s + VIO_LATENCY_S + VIO_PERIOD_S, (
        f"vision lost reported {waited_s:.3f} s after the last fix"
    )
    assert run.report["landed"], f"{run.stdout}\n{run.stderr}"
    first_text(texts, "landed: disarmed")
    touchdown = truth.touchdown(lost_s)
    speed = last_fix.horizontal_speed_mps
    moved = math.dist(touchdown.sample.pos_enu_m[:2], last_fix.pos_enu_m[:2])
    allowed = speed * waited_s + stop_distance_m(speed) + DEAD_RECKONING_ALLOWANCE_M
    assert moved < allowed, (
        f"touched down {moved:.2f} m from the last fix at {speed:.2f} m/s; limit {allowed:.2f} m"
    )
    assert_soft_touchdown(truth, lost_s, "flights 71-72")
    print(
        f"last fix at {east:.2f} m east, failsafe {waited_s:.2f} s later; touchdown "
        f"{moved:.2f} m on, {touchdown.descent_mps:.2f} m/s down, "
        f"{touchdown.horizontal_mps:.2f} m/s across"
    )
