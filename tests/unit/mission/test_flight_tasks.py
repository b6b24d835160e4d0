"""Flight tasks and the landed detector against known answers: ends, limits, continuity."""

from __future__ import annotations

import itertools
import math

import pytest

from fcu.guidance.reference import FlatReference
from fcu.mission.flight_tasks import (
    BRAKE_BACKUP_MPS,
    BrakeTask,
    HoldTask,
    LandTask,
    Plan,
    TaskKind,
    brake_step,
    goto_task,
    hold_task,
    is_still,
    takeoff_task,
)
from fcu.mission.landing_detector import ALT_MARGIN_M, SPEED_MAX_MPS, LandingDetector
from fcu.mission.nav_params import NavParams
from sim_bridge.common.params import param_specs
from sim_bridge.common.state import VehicleState

PARAMS = NavParams()
DT_S = 0.005  # sampling step of the checks below (s)
SLACK = 1e-6  # rounding slack on the limits


def norm(v: tuple[float, float, float]) -> float:
    return math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)


def samples(task, t0_s: float, t1_s: float) -> list[tuple[float, FlatReference]]:
    n = round((t1_s - t0_s) / DT_S)
    return [(t0_s + k * DT_S, task.reference_at(t0_s + k * DT_S)) for k in range(n + 1)]


def reference_values(ref: FlatReference) -> list[float]:
    return [
        *ref.pos_enu_m,
        *ref.vel_enu_mps,
        *ref.acc_enu_mps2,
        *ref.jerk_enu_mps3,
        *ref.snap_enu_mps4,
        ref.yaw_rad,
        ref.yaw_rate_rad_s,
        ref.yaw_acc_rad_s2,
    ]


def test_parameter_table_names_fit_mavlink_and_defaults_are_the_documented_ones() -> None:
    """Given the navigator's table, every name fits PARAM_VALUE.param_id and the defaults match
    the documented set-points."""
    specs = {spec.name: spec for spec in param_specs(NavParams)}
    assert all(len(name) <= 16 for name in specs)
    expected = {
        "NAV_SPEED": 2.0,
        "NAV_ACCEL": 1.0,
        "NAV_YAW_RATE": 0.5,
        "NAV_ACC_RAD": 0.5,
        "MIS_DIST_1WP": 900.0,  # PX4's default
        "NAV_REPOS_DIST": 900.0,  # the same limit for DO_REPOSITION
        "NAV_TKO_ALT": 2.5,
        "NAV_LAND_SPD": 0.5,
        "NAV_RTL_ALT": 5.0,
        "NAV_LAND_T": 1.0,
    }
    assert {name: spec.default for name, spec in specs.items()} == expected


def test_takeoff_climbs_vertically_rest_to_rest_within_the_limits() -> None:
    """Given a still start on the ground, when a takeoff to 2.5 m is built at t0 = 3 s, then it
    starts there, climbs straight up within the speed and acceleration limits and ends at rest
    at 2.5 m, arriving at the trajectory's end."""
    start = FlatReference.hold((1.0, -2.0, 0.0), 0.4)
    task = takeoff_task(3.0, start, 2.5, None, PARAMS)
    assert task.kind is TaskKind.TAKEOFF
    end_s = task.end_s  # type: ignore[attr-defined]
    assert task.reference_at(3.0) == start
    for t, ref in samples(task, 3.0, end_s + 0.5):
        assert ref.pos_enu_m[:2] == pytest.approx((1.0, -2.0), abs=1e-12)
        assert norm(ref.vel_enu_mps) <= PARAMS.speed_mps + SLACK
        assert norm(ref.acc_enu_mps2) <= PARAMS.accel_mps2 + SLACK
        assert ref.yaw_rad == pytest.approx(0.4)
        assert task.arrived(t) == (t >= end_s)
    final = task.reference_at(end_s + 1.0)
    assert final == FlatReference.hold((1.0, -2.0, 2.5), 0.4)


def test_goto_to_the_same_point_and_heading_is_a_hold() -> None:
    """Given a target equal to the start, when a goto is built, then it is a hold that has
    arrived already (a zero-length trajectory cannot be built)."""
    start = FlatReference.hold((1.0, 2.0, 3.0), 0.1)
    task = goto_task(0.0, start, (1.0, 2.0, 3.0), 0.1, 2.0, PARAMS)
    assert isinstance(task, HoldTask)
    assert task.arrived(0.0)
    assert task.reference_at(10.0) == start


def test_goto_respects_a_lower_speed_and_turns_the_short_way() -> None:
    """Given a 3 m leg at 0.5 m/s and a target heading 350 deg away (= -10 deg), the speed
    stays within 0.5 m/s and reaches it, and the yaw turns by -10 deg, not +350 deg."""
    start = FlatReference.hold((0.0, 0.0, 2.0), 0.0)
    target_yaw = math.radians(350.0)
    task = goto_task(0.0, start, (3.0, 0.0, 2.0), target_yaw, 0.5, PARAMS)
    refs = samples(task, 0.0, task.end_s + 0.1)  # type: ignore[attr-defined]
    top = max(norm(ref.vel_enu_mps) for _, ref in refs)
    assert 0.49 <= top <= 0.5 + SLACK
    assert refs[-1][1].yaw_rad == pytest.approx(math.radians(-10.0))


# A long goto at NAV_SPEED: MAVSDK's goto example flies 190 m west from PX4 SITL's home. As one
# rest-to-rest segment it took 237 s (a degree-9 segment averages 1/2.46 of its peak speed)
# and moved 1 mm in its first 8 s, a hover where it started. It cruises now: L / v plus the
# ramps' 2 x 2 v / a, 103 s; the first 2 m within 6 s (5.1 s, the ramp's C4 start; 36 s as
# one segment).
LONG_LEG_M = (-190.0, -15.0, 19.4)


def test_a_long_goto_cruises_at_the_speed_limit_and_turns_on_the_way() -> None:
    start = FlatReference.hold((0.0, 0.0, 0.6), 0.0)
    task = goto_task(0.0, start, LONG_LEG_M, math.pi / 2, PARAMS.speed_mps, PARAMS)
    length = norm(LONG_LEG_M)
    v, a = PARAMS.speed_mps, PARAMS.accel_mps2
    expected_s = length / v + 4.0 * v / a
    assert task.end_s == pytest.approx(expected_s, rel=0.01)  # type: ignore[attr-defined]
    refs = samples(task, 0.0, task.end_s + 0.1)  # type: ignore[attr-defined]
    speeds = [norm(ref.vel_enu_mps) for _, ref in refs]
    assert max(speeds) <= v + SLACK and max(speeds) > 0.99 * v
    assert max(norm(ref.acc_enu_mps2) for _, ref in refs) <= a + SLACK
    first_2m = next(t for t, ref in refs if norm(ref.pos_enu_m) > norm(start.pos_enu_m) + 2.0)
    assert first_2m < 6.0, first_2m
    end = refs[-1][1]
    assert end.pos_enu_m == pytest.approx(LONG_LEG_M, abs=1e-9) and is_still(end)
    assert end.yaw_rad == pytest.approx(math.pi / 2)
    assert max(abs(ref.yaw_rate_rad_s) for _, ref in refs) <= PARAMS.yaw_rate_rad_s + SLACK
    # C4: no jump in any derivative between samples (the pieces join at the ramp ends)
    for (_, r0), (_, r1) in itertools.pairwise(refs):
        assert norm(tuple(x - y for x, y in zip(r1.acc_enu_mps2, r0.acc_enu_mps2))) < 0.01


@pytest.mark.parametrize(
    ("vel", "acc"),
    [
        ((1.3, 0.0, 0.0), (0.0, 0.0, 0.0)),
        ((1.0, -0.5, 0.2), (0.9, 0.1, 0.0)),
        ((0.195, 0.0, 0.0), (0.6, 0.0, 0.0)),
    ],
    ids=["cruise", "accelerating", "starting"],
)
def test_brake_joins_the_moving_reference_and_stops_within_the_limits(vel, acc) -> None:
    """Given a moving reference (cruising, or still accelerating), when a brake starts from it,
    then the brake equals it at the start in every derivative (C4), never decelerates harder
    than max(NAV_ACCEL, |a0|), never backs up along the start velocity (beyond the tolerated
    crawl of BRAKE_BACKUP_MPS), and ends at rest."""
    start = FlatReference(
        (1.0, 2.0, 3.0), vel, acc, (0.1, 0.0, 0.0), (-0.2, 0.0, 0.0), 0.5, 0.2, 0.0
    )
    task = BrakeTask(10.0, start, PARAMS)
    assert reference_values(task.reference_at(10.0)) == pytest.approx(reference_values(start))
    limit = max(PARAMS.accel_mps2, norm(acc))
    for _, ref in samples(task, 10.0, 10.0 + task.duration_s):
        assert norm(ref.acc_enu_mps2) <= limit * (1 + 1e-6)
        along = sum(v * v0 for v, v0 in zip(ref.vel_enu_mps, vel, strict=True)) / norm(vel)
        assert along >= -BRAKE_BACKUP_MPS
    end = task.reference_at(10.0 + task.duration_s + 1.0)
    assert is_still(end)
    assert task.arrived(10.0 + task.duration_s)
    assert end.pos_enu_m == task.stop_enu_m
    # it stops ahead of the start along the velocity
    travel = [e - s for e, s in zip(task.stop_enu_m, start.pos_enu_m, strict=True)]
    assert sum(d * v for d, v in zip(travel, vel, strict=True)) > 0.0


def test_hold_of_a_still_reference_is_a_plain_hold() -> None:
    """Given a still reference, the hold task is the constant hold of it."""
    ref = FlatReference.hold((0.0, 1.0, 2.0), -0.3)
    task = hold_task(5.0, ref, PARAMS)
    assert isinstance(task, HoldTask)
    assert task.reference_at(100.0) == ref


@pytest.mark.parametrize("height_m", [2.5, 0.3], ids=["cruise", "short"])
def test_land_descends_at_the_landing_speed_and_ends_at_rest_on_the_ground(height_m) -> None:
    """Given a hover at ``height_m``, the descent never sinks faster than NAV_LAND_SPD (and
    reaches it when the height allows a cruise), keeps its acceleration within NAV_ACCEL,
    integrates to its own velocity (C1 checked numerically), and ends at rest at the ground."""
    start = FlatReference.hold((1.0, 2.0, height_m), 0.7)
    task = LandTask(4.0, start, 0.0, PARAMS)
    refs = samples(task, 4.0, 4.0 + task.duration_s + 0.5)
    sink = [-ref.vel_enu_mps[2] for _, ref in refs]
    assert max(sink) <= PARAMS.land_speed_mps + SLACK
    if height_m > 2.0:
        assert max(sink) == pytest.approx(PARAMS.land_speed_mps, abs=1e-9)
    assert min(sink) >= -SLACK
    assert max(abs(ref.acc_enu_mps2[2]) for _, ref in refs) <= PARAMS.accel_mps2 + SLACK
    for (_, a), (_, b) in itertools.pairwise(refs):
        mid_vel = 0.5 * (a.vel_enu_mps[2] + b.vel_enu_mps[2])
        assert (b.pos_enu_m[2] - a.pos_enu_m[2]) / DT_S == pytest.approx(mid_vel, abs=1e-4)
    assert refs[-1][1] == FlatReference.hold((1.0, 2.0, 0.0), 0.7)
    assert task.arrived(4.0 + task.duration_s)
    assert not task.arrived(4.0 + 0.5 * task.duration_s)


def test_plan_runs_its_steps_in_order_and_the_joins_are_continuous() -> None:
    """Given brake, goto and land steps from a moving start, when the plan is sampled, then it
    passes through them in order, and the position never jumps at a join (less than the
    distance the top speed covers in one sample)."""
    moving = FlatReference(
        (0.0, 0.0, 2.0), (1.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0, 0.0
    )
    plan = Plan(
        0.0,
        moving,
        [
            brake_step(PARAMS),
            lambda t0, ref: goto_task(t0, ref, (0.0, 1.0, 2.0), None, 2.0, PARAMS),
            lambda t0, ref: LandTask(t0, ref, 0.0, PARAMS),
        ],
    )
    kinds = []
    last = plan.reference_at(0.0)
    for k in range(1, round(40.0 / DT_S)):
        ref = plan.reference_at(k * DT_S)
        if not kinds or kinds[-1] is not plan.kind:
            kinds.append(plan.kind)
        assert math.dist(ref.pos_enu_m, last.pos_enu_m) <= PARAMS.speed_mps * DT_S
        last = ref
        if plan.arrived(k * DT_S):
            break
    assert kinds == [TaskKind.BRAKE, TaskKind.MOVE, TaskKind.LAND]
    assert plan.arrived(k * DT_S)
    assert last.pos_enu_m == pytest.approx((0.0, 1.0, 0.0))


def nav_at(t_s: float, z_m: float, vz_mps: float = 0.0) -> VehicleState:
    return VehicleState(t_s, (0.0, 0.0, z_m), (0.0, 0.0, vz_mps), (0.0, 0.0, 0.0), (0.0,) * 3)


def test_landed_detector_needs_the_hold_time_near_the_ground_and_still() -> None:
    """Given the ground at 0, the detector says landed only after NAV_LAND_T of simulated time
    within the margin and below the speed threshold; any break restarts the count."""
    detector = LandingDetector(0.0, hold_s=1.0)
    assert not detector.update(0.0, nav_at(0.0, 0.02))
    assert not detector.update(0.99, nav_at(0.99, 0.02))
    assert not detector.update(1.0, nav_at(1.0, 0.02, vz_mps=-2 * SPEED_MAX_MPS))  # moving
    assert not detector.update(1.5, nav_at(1.5, 0.0))
    assert not detector.update(2.4, nav_at(2.4, ALT_MARGIN_M + 0.01))  # too high
    assert not detector.update(2.5, nav_at(2.5, 0.01))
    assert detector.update(3.5, nav_at(3.5, 0.01))
    detector.reset()
    assert not detector.update(3.6, nav_at(3.6, 0.01))
