"""Tracking figures rebuilt from a log (logs.flight_report) against known answers.

The oracle is the in-process runner: the log of a ``simulate`` run must give back the figures
of its in-memory report. A real SITL flight then shows that the FCU's log joins truth and
reference correctly (finite, centimetre-level figures over the whole flown time), and a log
without the topics is refused in one sentence.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, mission_item, running_sitl

from logs.flight_report import TOPIC_REF, flight_figures
from logs.reader import LogError, open_log
from logs.recorder import Recorder
from logs.topics import TOPIC_TRUTH, log_time_ns
from sim_bridge.common.tracking_metrics import TrackingAccumulator, TrackingFigures
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sitl.cli import open_simulate_log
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
