"""Tracking figures rebuilt from a log (logs.flight_report) against known answers.

The oracle is the in-process runner: the log of a ``simulate`` run must give back the figures
of its in-memory report. A real SITL flight then shows that the FCU's log joins truth and
reference correctly (finite, centimetre-level figures over the whole flown time), and a log
without the topics is refused in one sentence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, mission_item, running_sitl

from fcu.control.control_types import ControlOutput, ModelInputs
from fcu.control.loop import LoopOutput
from fcu.estimation.estimator import Estimate
from fcu.estimation.measurements import Innovation
from fcu.guidance.reference import FlatReference
from fcu.telemetry.flight_log import FlightLog
from gcs.fly import FlightOutcome
from logs.flight_report import (
    NAV_FROM_CONTROLLER_INPUT,
    NAV_FROM_ESTIMATOR,
    TOPIC_REF,
    TOPIC_XY,
    TOPIC_YAW,
    TOPIC_Z,
    flight_figures,
)
from logs.reader import LogError, open_log
from logs.recorder import Recorder
from logs.topics import TOPIC_TRUTH, log_time_ns
from sim_bridge.common.state import VehicleState
from sim_bridge.common.tracking_metrics import TrackingAccumulator, TrackingFigures
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.wire.truth_record import TruthSample
from sitl.cli import open_simulate_log
from sitl.fly_report import fly_report, format_fly_report
from sitl.simulation import SimulationConfig, simulate
from sitl.trajectory_files import FigureEight

RATE_HZ = 400.0
ORACLE_DURATION_S = 10.0
FIGURE_FIELDS = tuple(TrackingFigures.__dataclass_fields__)


def simulate_with_log(controller: str, profile_name: str, path: Path):
    """``controller`` flies 10 s of the figure-eight in-process, logged to ``path``."""
    profile = resolve_gust_profile(profile_name)
    config = SimulationConfig(
        controller=controller,
        trajectory=FigureEight(),
        gust_profile=profile,
        gust_profile_name=profile_name,
        duration_s=ORACLE_DURATION_S,
        rate_hz=RATE_HZ,
        seed=1,
    )
    flight_log = open_simulate_log(path, config, profile)
    try:
        report = simulate(config, flight_log)
    finally:
        flight_log.close()
    return report


@pytest.mark.parametrize(
    ("controller", "profile_name"),
    # the FESO has a disturbance estimate; the PX4 cascade has none and saturates under S3
    [("feso", "S2_moderate"), ("pid", "S3_severe")],
)
def test_simulate_log_gives_back_the_report_figures(
    tmp_path: Path, controller: str, profile_name: str
) -> None:
    """Given a logged in-process flight, the figures rebuilt from its log equal the report's.

    The equality is exact, not approximate: the log holds every value the runner fed its
    accumulator (true and reference position, disturbance applied and estimated, saturation
    flags, u2 and u3) as JSON written by orjson, whose float text is the shortest repr that
    reads back to the same double, and flight_report feeds the same TrackingAccumulator in
    the same step order. Any difference would mean a step joined to the wrong instant.
    """
    path = tmp_path / f"{controller}.mcap"
    report = simulate_with_log(controller, profile_name, path)
    assert not report.diverged
    got = flight_figures(path)
    for name in FIGURE_FIELDS:
        assert getattr(got.tracking, name) == getattr(report, name), name
    assert got.skipped_steps == 0
    # the in-process flight starts airborne and trimmed: there is no lift-off to measure
    assert got.liftoff_max_error_xy_m is None
    assert got.flown_time_s == pytest.approx(report.sim_time_s, abs=1e-9)
    assert got.dt_s == 1.0 / RATE_HZ and got.start_time_s == 0.0
    # the cases exercise every figure
    if controller == "pid":
        assert report.saturated_steps > 0 and report.disturbance_estimate_rel_rmse is None
    else:
        assert report.disturbance_estimate_rel_rmse is not None


def short_mission() -> list[dict[str, float]]:
    """Take off to 2 m, fly 3 m east (0.5 m acceptance), land: about 16 s of flight."""
    return [
        mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 2.0),
        mission_item(1, mavlink2.MAV_CMD_NAV_WAYPOINT, 3.0, 0.0, 2.0, param2=0.5),
        mission_item(2, mavlink2.MAV_CMD_NAV_LAND, 3.0, 0.0, 0.0),
    ]


# Measured on this mission under S2_moderate (seeds 1, 2, 3, 7): RMSE 39-63 mm, max 129-214
# mm. The error is mostly the take-off transient (the first 3 s after arming: up to 0.21 m,
# with thrust saturating) and a few cm of drift on the ground after touchdown; the cruise
# tracks within 2-7 mm. The bounds leave a factor of 2.4 over the worst seed (the seed is
# fixed, but the S2 gusts and the take-off make the figure sensitive to any change of the
# controller or the mission logic). They catch a broken flight or a reference joined to the
# wrong part of the log (metres); that each reference meets its own step's truth is shown by
# the oracle test and, here, by no step being skipped.
SITL_RMSE_BOUND_M = 0.15
SITL_MAX_ERROR_BOUND_M = 0.50


@pytest.mark.timeout(120)
def test_sitl_log_gives_finite_centimetre_figures(tmp_path: Path) -> None:
    """Given a waypoint mission flown in SITL under moderate gusts, when the figures are
    built from the FCU's log, then they are finite, track to centimetres, and cover the
    flown time step by step."""
    with running_sitl(speed="max", log_dir=tmp_path, gusts="S2_moderate", seed=3) as sitl:
        gcs = GroundStation(sitl)
        try:
            gcs.wait_heartbeat()
            gcs.wait_armable()
            assert gcs.upload_mission(short_mission()) == mavlink2.MAV_MISSION_ACCEPTED
            assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 2).result == 0
            gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout_s=90.0, what="disarmed")
        finally:
            gcs.close()
    assert sitl.process.returncode == 0, sitl.errors[-5:]
    log = open_log(sitl.log_path)
    got = flight_figures(log)
    t = got.tracking
    described = (
        f"RMSE {1e3 * t.rmse_m:.1f} mm (xy {1e3 * t.rmse_xy_m:.1f}, z {1e3 * t.rmse_z_m:.1f}), "
        f"max {1e3 * t.max_error_m:.1f} mm, {t.steps} steps, {got.flown_time_s:.3f} s flown"
    )
    for name in FIGURE_FIELDS:
        value = getattr(t, name)
        if isinstance(value, float):
            assert math.isfinite(value), f"{name} = {value}; {described}"
    assert not t.diverged, described
    assert t.rmse_m < SITL_RMSE_BOUND_M, described
    assert t.max_error_m < SITL_MAX_ERROR_BOUND_M, described
    # the FESO runs in SITL, so there is a disturbance estimate to compare
    assert t.disturbance_estimate_rel_rmse is not None
    # every reference instant found its truth: no step skipped, none missing in between
    assert got.skipped_steps == 0, described
    assert got.dt_s == 1.0 / RATE_HZ
    assert t.steps * got.dt_s == pytest.approx(got.flown_time_s, abs=0.5 * got.dt_s), described
    # only the flight counts: the log's truth starts on the pad, before the reference
    assert log.channels[TOPIC_REF].count == t.steps < log.channels[TOPIC_TRUTH].count
    assert got.flown_time_s > 10.0, described


def test_log_without_the_topics_is_refused_in_one_sentence(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    schema = {"type": "object", "title": "other"}
    with Recorder(path, metadata={"rate_hz": "400"}) as recorder:
        recorder.json("/other", {"x": 1.0}, log_time_ns(0), schema_name="other", schema=schema)
    with pytest.raises(LogError, match="has none of the topics the tracking figures need"):
        flight_figures(path)


def test_log_missing_one_topic_names_it(tmp_path: Path) -> None:
    path = tmp_path / "truth_only.mcap"
    schema = {"type": "object", "title": "truth"}
    with Recorder(path, metadata={}) as recorder:
        truth = {"pos_enu_m": [0.0, 0.0, 0.0], "disturbance_acc_enu_mps2": [0.0, 0.0, 0.0]}
        recorder.json(TOPIC_TRUTH, truth, log_time_ns(0), schema_name="truth", schema=schema)
    with pytest.raises(LogError, match=f"has no {TOPIC_REF} topic"):
        flight_figures(path)


def test_accumulator_known_answers_and_divergence() -> None:
    """Given errors of 3-4-0 m and 0-0-2 m, the RMSE is sqrt((25 + 4) / 2); a 50 m error
    ends the flight as diverged with an infinite maximum, and still counts in the RMSE."""
    acc = TrackingAccumulator()
    assert acc.add_error((3.0, 4.0, 1.0), (0.0, 0.0, 1.0))
    acc.add_controls(False, 1.0, 2.0)
    assert acc.add_error((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    acc.add_controls(True, 2.0, 0.0)  # activity (|1| + |-2|) / 2 over one difference
    f = acc.figures()
    assert f.rmse_m == math.sqrt(29.0 / 2) and f.rmse_xy_m == math.sqrt(25.0 / 2)
    assert f.max_error_m == 5.0 and f.steps == 2 and f.saturated_steps == 1
    assert f.actuator_activity_rad_s2 == 1.5 and f.disturbance_estimate_rel_rmse is None
    assert not acc.add_error((50.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    f = acc.figures()
    assert f.diverged and f.max_error_m == math.inf and f.steps == 3
    assert f.rmse_xy_m == math.sqrt((25.0 + 2500.0) / 3)


def test_a_runaway_disturbance_estimate_is_an_infinite_error_not_a_crash() -> None:
    """An observer driven unstable (by navigation noise, say) can hand over an estimate whose
    square overflows a float before the position is 50 m off: the figure is then infinite
    (null in a report) and the flight goes on to its own end or divergence."""
    acc = TrackingAccumulator()
    assert acc.add_error((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))
    acc.add_disturbance((1e200, -1e200, 1e200), (1.0, 0.0, 0.5))
    acc.add_disturbance((0.1, 0.0, 0.0), (1.0, 0.0, 0.5))
    f = acc.figures()
    assert f.disturbance_estimate_rel_rmse == math.inf
    assert f.disturbance_estimate_rel_rmse_z == math.inf


# --- the tracking error split at the estimate ------------------------------------------------
# A synthetic flight written through the real FlightLog and Recorder, with a known estimate
# error: truth a slow curve, estimate = truth + nav error, reference = estimate - control
# error, so truth - reference = -(nav error) + control error. The expected figures are computed
# here with numpy from the arrays written, independently of logs.flight_report.

SYNTH_DT_USEC = 2500  # 400 Hz, the FCU's control rate
SYNTH_STEPS = 800  # 2 s flown with a reference: 10 periods of the nav error, 4 of the control's
PAD_STEPS = 40  # truth and estimate without a reference, before the flight and after it
PAD_ESTIMATE_ERROR_M = 1.0  # on the pad the estimate is 1 m off: it must count nowhere
NAV_PERIOD, CONTROL_PERIOD = 80, 200  # steps; SYNTH_STEPS holds whole periods of both
POS_STD_M = (0.02, 0.03, 0.01)  # the accuracies the estimate reports (drawn as the ±2σ band)


@dataclass(frozen=True)
class SyntheticFlight:
    """What a synthetic log holds over its steps flown with a reference (rows = steps)."""

    path: Path
    truth: np.ndarray
    estimate: np.ndarray
    reference: np.ndarray


def write_estimated_flight(
    path: Path,
    *,
    with_estimator: bool = True,
    missing_estimates: tuple[int, ...] = (),
    diverge_at: int | None = None,
) -> SyntheticFlight:
    """A flight logged as the FCU logs it (truth, step, estimator state, innovations).

    With ``with_estimator`` the controller is given the truth as its nav (the ideal path) and
    the estimator's state is logged apart, so only ``/fcu/est/state`` holds the estimate;
    without it the controller flies on the estimate, which the loop records then hold.
    ``missing_estimates``: steps whose estimator state is not logged. ``diverge_at``: from this
    step on the truth is 60 m off the estimate and the reference (the flight is lost).
    """
    k = np.arange(SYNTH_STEPS)
    t = k * SYNTH_DT_USEC * 1e-6
    truth = np.column_stack([2.0 * np.sin(0.5 * t), np.cos(0.5 * t), 1.0 + 0.1 * t])
    w_nav, w_ctrl = 2 * np.pi * k / NAV_PERIOD, 2 * np.pi * k / CONTROL_PERIOD
    nav_error = np.column_stack([0.02 * np.sin(w_nav), 0.03 * np.cos(w_nav), -0.01 + 0 * t])
    control_error = np.column_stack([0.005 + 0 * t, 0 * t, 0.04 * np.sin(w_ctrl)])
    estimate = truth + nav_error
    reference = estimate - control_error
    if diverge_at is not None:
        truth[diverge_at:, 0] += 60.0
    run = {"recorded_by": "test", "rate_hz": "400", "dt_s": repr(SYNTH_DT_USEC * 1e-6)}
    flight_log = FlightLog(Recorder(path, metadata=run), udp_ports={})
    out = LoopOutput(
        ActuatorCommands(0.5, 0.5, 0.0, 0.0),
        ControlOutput(ModelInputs(3.7, 0.0, 0.0, 0.0), (False,) * 4, None),
        False,
    )

    def vec(row: np.ndarray) -> tuple[float, float, float]:
        return (float(row[0]), float(row[1]), float(row[2]))

    # (true position, estimated position, row of the arrays or None off the reference)
    pad, landed = truth[0], truth[-1]
    rows = [(vec(pad), vec(pad + PAD_ESTIMATE_ERROR_M), None)] * PAD_STEPS
    rows += [(vec(truth[i]), vec(estimate[i]), i) for i in range(SYNTH_STEPS)]
    rows += [(vec(landed), vec(landed + PAD_ESTIMATE_ERROR_M), None)] * PAD_STEPS
    try:
        for n, (true_pos, est_pos, i) in enumerate(rows):
            time_usec = n * SYNTH_DT_USEC
            t_s = time_usec * 1e-6
            true_state = VehicleState.hover(true_pos, time_s=t_s)
            est_state = VehicleState.hover(est_pos, time_s=t_s)
            flight_log.truth(
                time_usec,
                TruthSample(
                    n, t_s, true_state, (0.5, 0.5, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3
                ),
            )
            if i is not None:
                nav = true_state if with_estimator else est_state
                ref = FlatReference.hold(vec(reference[i]))
                flight_log.step(t_s, time_usec, nav, ref, out, "pid", None)
            if with_estimator and i not in missing_estimates:
                flight_log.estimator_state(
                    time_usec, Estimate(time_usec, est_state, POS_STD_M, (0.05,) * 3, True, "")
                )
                # a vision fix fused 40 ms behind the step: not part of any step's figures
                fused_usec = max(0, time_usec - 40_000)
                flight_log.innovations(
                    Innovation(fused_usec, "vision_pos", axis, 0.01, 4e-4, 0.03)
                    for axis in range(3)
                )
    finally:
        flight_log.close()
    return SyntheticFlight(path, truth, estimate, reference)


def rms_3d(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


# The figures are sums of squares of the logged doubles, which orjson writes as the shortest
# text that reads back to the same double: the log holds exactly the arrays written. What
# differs from numpy is the summation order (sequential vs pairwise) over 800 terms of one
# sign, a relative difference of a few 1e-16 times 800; 1e-12 is far above that and far below
# any wrong join (a step off shifts the figures by ~1e-3 relative here).
REL_TOL = 1e-12


@pytest.mark.parametrize("with_estimator", [True, False], ids=["estimator", "flown_nav"])
def test_nav_and_control_rmse_split_the_tracking_error(
    tmp_path: Path, with_estimator: bool
) -> None:
    """Given a flight with a known estimate error, the navigation figures are the RMS of
    estimate - truth and of estimate - reference over exactly the steps of rmse_m, read from
    /fcu/est/state when the log has it and from the flown nav solution otherwise."""
    flight = write_estimated_flight(tmp_path / "est.mcap", with_estimator=with_estimator)
    got = flight_figures(flight.path)
    nav = got.nav
    assert nav is not None
    assert nav.source == (NAV_FROM_ESTIMATOR if with_estimator else NAV_FROM_CONTROLLER_INPUT)
    assert nav.steps == got.tracking.steps == SYNTH_STEPS
    expected_nav = rms_3d(flight.estimate - flight.truth)
    expected_control = rms_3d(flight.estimate - flight.reference)
    assert nav.nav_rmse_m == pytest.approx(expected_nav, rel=REL_TOL)
    assert nav.control_rmse_m == pytest.approx(expected_control, rel=REL_TOL)
    assert got.tracking.rmse_m == pytest.approx(
        rms_3d(flight.truth - flight.reference), rel=REL_TOL
    )
    # and in closed form: over whole periods the mean of sin^2 is exactly 1/2
    closed_nav = math.sqrt(0.02**2 / 2 + 0.03**2 / 2 + 0.01**2)
    closed_control = math.sqrt(0.005**2 + 0.04**2 / 2)
    assert nav.nav_rmse_m == pytest.approx(closed_nav, rel=1e-9)  # sin sums: ~1e-15 residue
    assert nav.control_rmse_m == pytest.approx(closed_control, rel=1e-9)


def test_steps_without_an_estimate_count_only_in_the_tracking(tmp_path: Path) -> None:
    missing = (0, 1, 2, 399, 799)
    flight = write_estimated_flight(tmp_path / "gaps.mcap", missing_estimates=missing)
    got = flight_figures(flight.path)
    kept = np.setdiff1d(np.arange(SYNTH_STEPS), missing)
    assert got.tracking.steps == SYNTH_STEPS and got.skipped_steps == 0
    assert got.nav is not None and got.nav.steps == len(kept)
    error = (flight.estimate - flight.truth)[kept]
    assert got.nav.nav_rmse_m == pytest.approx(rms_3d(error), rel=REL_TOL)


def test_a_lost_flight_ends_both_figures_at_the_same_step(tmp_path: Path) -> None:
    """The tracking stops at the first step 50 m off (and counts it); so does the split."""
    diverge_at = 500
    flight = write_estimated_flight(tmp_path / "lost.mcap", diverge_at=diverge_at)
    got = flight_figures(flight.path)
    used = slice(0, diverge_at + 1)
    assert got.tracking.diverged and got.tracking.steps == diverge_at + 1
    assert got.nav is not None and got.nav.steps == diverge_at + 1
    nav_error = (flight.estimate - flight.truth)[used]
    assert got.nav.nav_rmse_m == pytest.approx(rms_3d(nav_error), rel=REL_TOL)
    control_error = (flight.estimate - flight.reference)[used]
    assert got.nav.control_rmse_m == pytest.approx(rms_3d(control_error), rel=REL_TOL)


def test_without_any_estimate_the_figures_are_none(tmp_path: Path) -> None:
    """Loop records without a measurement (as a hand-written or foreign log may have) and
    no estimator topic: there is no estimate, and none is made up."""
    path = tmp_path / "no_nav.mcap"
    schema = {"type": "object", "title": "any"}
    with Recorder(path, metadata={"dt_s": "0.0025"}) as recorder:
        for n in range(10):
            log_time = log_time_ns(n * SYNTH_DT_USEC)
            records = {
                TOPIC_TRUTH: {"pos_enu_m": [0.0, 0.0, 1.0], "disturbance_acc_enu_mps2": [0.0] * 3},
                TOPIC_REF: {"pos_enu_m": [0.0, 0.0, 1.1]},
                TOPIC_XY: {"u_roll_pitch_rad_s2": [0.0, 0.0], "saturated_roll_pitch": [False]},
                TOPIC_Z: {"saturated": False},
                TOPIC_YAW: {"saturated": False},
            }
            for topic, record in records.items():
                recorder.json(topic, record, log_time, schema_name="any", schema=schema)
    got = flight_figures(path)
    assert got.tracking.steps == 10 and got.tracking.rmse_m == pytest.approx(0.1, rel=1e-12)
    assert got.nav is None
    report = fly_report_of(path)
    assert report["nav_rmse_m"] is None and report["control_rmse_m"] is None
    assert report["nav_source"] is None and report["estimate_plot_path"] is None
    assert "no estimate in the log" in format_fly_report(report)


def fly_report_of(path: Path) -> dict[str, object]:
    outcome = FlightOutcome(3, 3, (0, 1, 2), True, True, 1.0, None, (), None)
    return fly_report(
        controller="pid",
        seed=0,
        gusts="calm",
        rate_hz=400.0,
        log_path=path,
        outcome=outcome,
        wall_time_s=1.0,
    )


@pytest.mark.parametrize("with_estimator", [True, False], ids=["estimator", "flown_nav"])
def test_the_fly_report_shows_the_split_next_to_rmse(tmp_path: Path, with_estimator: bool) -> None:
    flight = write_estimated_flight(tmp_path / "fly.mcap", with_estimator=with_estimator)
    report = fly_report_of(flight.path)
    assert report["rmse_m"] == pytest.approx(rms_3d(flight.truth - flight.reference), rel=REL_TOL)
    assert report["nav_rmse_m"] == pytest.approx(
        rms_3d(flight.estimate - flight.truth), rel=REL_TOL
    )
    assert report["control_rmse_m"] == pytest.approx(
        rms_3d(flight.estimate - flight.reference), rel=REL_TOL
    )
    assert report["nav_steps"] == SYNTH_STEPS
    text = format_fly_report(report)
    if with_estimator:
        assert report["nav_source"] == "estimator"
        assert "RMSE nav" in text and "(estimator vs truth)" in text
        estimate_plot = Path(str(report["estimate_plot_path"]))
        assert estimate_plot.read_bytes().startswith(b"\x89PNG")
    else:
        assert report["nav_source"] == "controller_input"
        assert "(nav solution flown vs truth)" in text
        assert report["estimate_plot_path"] is None  # no estimator state: nothing to band
