"""Trajectory generators: the C4 smoothstep, the §9 figure-eight, waypoint paths and their files."""

from __future__ import annotations

import copy
import json
import math
import random
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from fcu.guidance.hermite import b_basis
from fcu.guidance.reference import FlatReference
from sitl.trajectory_files import (
    SMOOTHSTEP_D1_PEAK,
    SMOOTHSTEP_D2_PEAK,
    FigureEight,
    TrajectoryError,
    Waypoint,
    WaypointTrajectory,
    bundled_trajectory_names,
    bundled_trajectory_path,
    c4_step,
    load_trajectory,
    parse_trajectory,
    resolve_trajectory,
    smoothstep_c4,
    smoothstep_c4_integral,
    trajectory_to_obj,
)

# -- helpers ---------------------------------------------------------------------------------


def _norm(v: tuple[float, ...]) -> float:
    return math.sqrt(sum(c * c for c in v))


def _diff(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(x - y for x, y in zip(a, b, strict=True))


def _unit(v: tuple[float, ...]) -> tuple[float, ...]:
    n = _norm(v)
    return tuple(c / n for c in v)


def _fields(ref: FlatReference) -> list[float]:
    """Every number of a reference, in a fixed order, for exact or near comparisons."""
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


# (a derivative, the next one, a label): each pair is checked by finite differences
_CHAIN: list[tuple[Callable[[FlatReference], tuple[float, ...]], Callable, str]] = [
    (lambda r: r.pos_enu_m, lambda r: r.vel_enu_mps, "pos->vel"),
    (lambda r: r.vel_enu_mps, lambda r: r.acc_enu_mps2, "vel->acc"),
    (lambda r: r.acc_enu_mps2, lambda r: r.jerk_enu_mps3, "acc->jerk"),
    (lambda r: r.jerk_enu_mps3, lambda r: r.snap_enu_mps4, "jerk->snap"),
    (lambda r: (r.yaw_rad,), lambda r: (r.yaw_rate_rad_s,), "yaw->rate"),
    (lambda r: (r.yaw_rate_rad_s,), lambda r: (r.yaw_acc_rad_s2,), "rate->acc"),
]

# Central differences with h = 1e-4 s. On smooth stretches the truncation error is h²/6·|f'''|,
# about (h·ω)²/6 ≈ 1e-9 of the derivative's peak for content up to ω ≈ 10 rad/s (the higher
# derivatives of the 6 s smoothstep ramps); rounding adds ε·|f|/h ≈ 1e-12. Within h of a joint
# the path is only C4: crackle jumps, and the difference of jerk errs by |Δx⁽⁵⁾|·h/4. For the
# figure-eight's ramp and climb ends that is ≈ 2e-6 of peak snap. A tolerance of 1e-5 of each
# derivative's peak covers both with margin and is still far below any real error (a 10 %
# mistake in one snap term shows up as ~1e-2).
_FD_STEP_S = 1e-4
_FD_RTOL = 1e-5


def _check_derivatives_by_finite_differences(traj, times: list[float]) -> None:
    for lower, upper, label in _CHAIN:
        scale = max(max(abs(c) for c in upper(traj.reference_at(t))) for t in times) or 1.0
        for t in times:
            before = lower(traj.reference_at(t - _FD_STEP_S))
            after = lower(traj.reference_at(t + _FD_STEP_S))
            analytic = upper(traj.reference_at(t))
            for b, a, d in zip(before, after, analytic, strict=True):
                fd = (a - b) / (2.0 * _FD_STEP_S)
                assert abs(fd - d) <= _FD_RTOL * scale, (
                    f"{label} at t={t:.4f} s: finite difference {fd:.9g} vs analytic {d:.9g}, "
                    f"limit {_FD_RTOL * scale:.3g}"
                )


# -- smoothstep ------------------------------------------------------------------------------


def test_smoothstep_goes_from_zero_to_one_and_is_clamped_outside() -> None:
    """Given the C4 smoothstep, when evaluated at and beyond its ends, then it is 0 then 1."""
    assert smoothstep_c4(0.0) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert smoothstep_c4(1.0) == (1.0, 0.0, 0.0, 0.0, 0.0)
    assert smoothstep_c4(-3.0)[0] == 0.0
    assert smoothstep_c4(7.0)[0] == 1.0
    assert smoothstep_c4(0.5)[0] == pytest.approx(0.5, abs=1e-15)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_smoothstep_derivatives_vanish_continuously_at_both_ends(k: int) -> None:
    """Given s = 126τ⁵ + ..., when τ → 0 (or 1 − τ → 0), then |s^(k)| ≤ C·τ^(5−k) with C
    twice the leading coefficient 126·5!/(5−k)!, so the k-th derivative tends to zero."""
    bound = 2.0 * 126.0 * math.perm(5, k)
    for small in (1e-2, 1e-4, 1e-6):
        assert abs(smoothstep_c4(small)[k]) <= bound * small ** (5 - k)
        assert abs(smoothstep_c4(1.0 - small)[k]) <= bound * small ** (5 - k)


def test_smoothstep_derivatives_match_finite_differences() -> None:
    """Given the analytic derivatives, when compared with central differences of the next-lower
    derivative at 97 interior points, then they agree (h = 1e-5: truncation h²/6·|s^(k+2)| is
    below 1e-5 with |s^(k+2)| ≲ 1e5 and rounding 1e-16·|s|/h ≲ 1e-8)."""
    h = 1e-5
    for j in range(1, 98):
        tau = j / 98.0
        lo, hi, mid = smoothstep_c4(tau - h), smoothstep_c4(tau + h), smoothstep_c4(tau)
        for k in range(4):
            assert (hi[k] - lo[k]) / (2 * h) == pytest.approx(mid[k + 1], abs=1e-5)


def test_smoothstep_peaks_are_the_documented_constants() -> None:
    """Given a 100 001-point grid, when taking max s' and max |s''|, then they equal 315/128
    and 2520 (3/14)³/√7 (grid spacing 1e-5 misses a peak by at most ½|s'''|Δτ² ≲ 1e-8)."""
    grid = [smoothstep_c4(j / 100_000) for j in range(100_001)]
    assert max(g[1] for g in grid) == pytest.approx(315.0 / 128.0, rel=1e-12)
    assert SMOOTHSTEP_D1_PEAK == 315.0 / 128.0
    assert max(abs(g[2]) for g in grid) == pytest.approx(SMOOTHSTEP_D2_PEAK, abs=1e-7)


def test_smoothstep_integral_matches_quadrature_and_continues_linearly() -> None:
    """Given the analytic integral, when compared with Simpson's rule on 2000 intervals (error
    ~ Δτ⁴·max|s''''|/180 < 1e-12), then they agree; past 1 it grows as τ − 1/2."""
    n = 2000
    for upper in (0.25, 0.5, 0.8, 1.0):
        dx = upper / n
        total = smoothstep_c4(0.0)[0] + smoothstep_c4(upper)[0]
        total += sum((4 if j % 2 else 2) * smoothstep_c4(j * dx)[0] for j in range(1, n))
        assert smoothstep_c4_integral(upper) == pytest.approx(total * dx / 3.0, abs=1e-12)
    assert smoothstep_c4_integral(1.0) == pytest.approx(0.5, abs=1e-15)
    assert smoothstep_c4_integral(3.0) == 2.5
    assert smoothstep_c4_integral(-1.0) == 0.0


def test_c4_step_scales_value_and_derivatives_by_the_window() -> None:
    """Given a step of 2 m over [6, 16] s, when evaluated mid-window, then the value is 4 m and
    the rate is 2 m · (315/128) / 10 s."""
    y, y1, y2, _, _ = c4_step(11.0, 6.0, 16.0, 3.0, 5.0)
    assert y == pytest.approx(4.0, abs=1e-12)
    assert y1 == pytest.approx(2.0 * SMOOTHSTEP_D1_PEAK / 10.0, rel=1e-12)
    assert y2 == pytest.approx(0.0, abs=1e-12)
    assert c4_step(5.0, 6.0, 16.0, 3.0, 5.0) == (3.0, 0.0, 0.0, 0.0, 0.0)
    assert c4_step(16.0, 6.0, 16.0, 3.0, 5.0) == (5.0, 0.0, 0.0, 0.0, 0.0)


def test_hermite_companion_basis_meets_its_end_conditions() -> None:
    """Given b(τ) = τ⁵(−56 + 196τ − 260τ² + 155τ³ − 35τ⁴), then b(0) = b(1) = 0, b'(0) = 0,
    b'(1) = 1 and its 2nd..4th derivatives vanish at both ends (integer arithmetic at τ = 0, 1:
    exact), and the derivatives match central differences (same bound as the smoothstep's)."""
    assert b_basis(0.0) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert b_basis(1.0) == (0.0, 1.0, 0.0, 0.0, 0.0)
    h = 1e-5
    for j in range(1, 98):
        tau = j / 98.0
        lo, hi, mid = b_basis(tau - h), b_basis(tau + h), b_basis(tau)
        for k in range(4):
            assert (hi[k] - lo[k]) / (2 * h) == pytest.approx(mid[k + 1], abs=1e-5)


# -- figure-eight ----------------------------------------------------------------------------


def test_figure_eight_derivatives_match_finite_differences() -> None:
    """Given the §9 figure-eight, when each derivative is compared with central differences of
    the next-lower one at 150 random times, then they agree (tolerance: see _FD_RTOL)."""
    traj = FigureEight()
    rng = random.Random(20240917)
    # Random times, extra ones in the ramp and yaw windows, and on the C4 joints; none near
    # t = duration, where the reference deliberately switches to a hold.
    times = [rng.uniform(0.01, traj.duration_s - 0.01) for _ in range(150)]
    times += [rng.uniform(0.0, 6.0) for _ in range(30)]
    times += [rng.uniform(30.0, 36.0) for _ in range(30)]
    times += [edge + offset for edge in (6.0, 16.0, 30.0, 36.0) for offset in (-5e-5, 0.0, 5e-5)]
    _check_derivatives_by_finite_differences(traj, times)


def test_figure_eight_starts_at_rest_at_the_origin() -> None:
    """Given the default figure-eight, when t = 0, then it is at (0, 0, 3) m with yaw 0 and
    every derivative zero (the phase-rate ramp starts from zero)."""
    ref = FigureEight().reference_at(0.0)
    assert ref == FlatReference.hold((0.0, 0.0, 3.0), 0.0)


def test_figure_eight_peak_speed_is_about_three_metres_per_second() -> None:
    """Given the default figure-eight, when the speed is sampled every 5 ms, then its peak lies in
    2.8–3.2 m/s (√2·A·2π/24 = 2.962 m/s at the crossing)."""
    traj = FigureEight()
    peak = max(_norm(traj.reference_at(k * 0.005).vel_enu_mps) for k in range(12_001))
    assert 2.8 <= peak <= 3.2, f"peak speed {peak:.3f} m/s outside 2.8–3.2 m/s"
    assert peak == pytest.approx(traj.peak_speed_mps, rel=1e-3)


def test_figure_eight_ends_at_five_metres_and_thirty_degrees() -> None:
    """Given the default figure-eight, when t ≥ 16 s the climb is over and after 36 s the yaw
    step is; at and after the end the reference holds still at 5 m with yaw 30°."""
    traj = FigureEight()
    assert traj.reference_at(16.0).pos_enu_m[2] == 5.0
    assert traj.reference_at(6.0).pos_enu_m[2] == 3.0
    assert traj.reference_at(30.0).yaw_rad == 0.0
    end = traj.reference_at(traj.duration_s)
    assert end.pos_enu_m[2] == 5.0
    assert end.yaw_rad == pytest.approx(math.radians(30.0), abs=1e-15)
    assert end.vel_enu_mps == (0.0, 0.0, 0.0)
    assert traj.reference_at(traj.duration_s + 100.0) == end


def test_figure_eight_lies_on_the_gerono_lemniscate() -> None:
    """Given x = A sin φ, y = (A/2) sin 2φ, when sampled, then x⁴ = A²(x² − y²), i.e.
    y² = x² − x⁴/A² (an identity; 1e-9 m² covers rounding of 8 m coordinates)."""
    traj = FigureEight()
    a = traj.amplitude_m
    for k in range(600):
        x, y, _ = traj.reference_at(k * 0.1).pos_enu_m
        assert y * y == pytest.approx(x * x - x**4 / a**2, abs=1e-9)


@pytest.mark.parametrize(
    "kwargs",
    [{"amplitude_m": 0.0}, {"period_s": -1.0}, {"climb_end_s": 6.0}, {"duration_s": math.nan}],
)
def test_figure_eight_rejects_bad_parameters(kwargs: dict[str, float]) -> None:
    """Given a non-positive, non-finite or reversed parameter, then construction fails."""
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        FigureEight(**kwargs)


# -- waypoint trajectories -------------------------------------------------------------------

SQUARE = [
    Waypoint((0.0, 0.0, 3.0), yaw_rad=0.0),
    Waypoint((8.0, 0.0, 3.5), pass_through=True),
    Waypoint((8.0, 8.0, 4.0), yaw_rad=math.radians(90.0), hold_s=3.0),
    Waypoint((0.0, 8.0, 5.0), pass_through=True),
    Waypoint((-4.0, 2.0, 4.0), pass_through=True),
    Waypoint((0.0, 0.0, 3.0), yaw_rad=math.radians(-20.0), hold_s=1.5),
]


@pytest.fixture(scope="module")
def square() -> WaypointTrajectory:
    return WaypointTrajectory(SQUARE, speed_max_mps=2.0, accel_max_mps2=1.0)


def test_waypoint_path_passes_every_waypoint_at_its_time(square: WaypointTrajectory) -> None:
    """Given a mixed path, when evaluated at each arrival time, then it is exactly there (the
    segment starts at τ = 0 where p = p0 exactly; the last one is the final hold)."""
    for wp, t in zip(SQUARE, square.arrival_times_s, strict=True):
        assert square.reference_at(t).pos_enu_m == wp.pos_enu_m


def test_waypoint_path_is_c4_across_every_joint(square: WaypointTrajectory) -> None:
    """Given the joints between holds and motion segments (and the start and end), when the
    reference just before a joint is compared with the one at it, then all 17 numbers agree to
    1e-9 (the one-ulp step before the joint moves snap by crackle × 1e-14 s, far below)."""
    for t in square.segment_times_s:
        left = square.reference_at(math.nextafter(t, -math.inf))
        right = square.reference_at(t)
        assert _fields(left) == pytest.approx(_fields(right), abs=1e-9), f"joint at t={t:.3f} s"


def test_waypoint_path_stops_at_rest_waypoints_and_flows_through_others(
    square: WaypointTrajectory,
) -> None:
    """Given rest and pass-through waypoints, when at each arrival, then rest waypoints have
    zero velocity and pass-through ones the planned nonzero speed along the corner's bisector;
    acceleration, jerk and snap are zero at all of them."""
    for i, (wp, t) in enumerate(zip(SQUARE, square.arrival_times_s, strict=True)):
        ref = square.reference_at(t)
        speed = _norm(ref.vel_enu_mps)
        if wp.pass_through:
            assert speed == pytest.approx(square.waypoint_speeds_mps[i], rel=1e-12)
            assert speed > 0.3, f"waypoint {i} crossed at only {speed:.3f} m/s"
            d_in = _unit(_diff(wp.pos_enu_m, SQUARE[i - 1].pos_enu_m))
            d_out = _unit(_diff(SQUARE[i + 1].pos_enu_m, wp.pos_enu_m))
            bisector = _unit(tuple(a + b for a, b in zip(d_in, d_out, strict=True)))
            assert _unit(ref.vel_enu_mps) == pytest.approx(bisector, abs=1e-12)
        else:
            assert ref.vel_enu_mps == (0.0, 0.0, 0.0)
        for vec in (ref.acc_enu_mps2, ref.jerk_enu_mps3, ref.snap_enu_mps4):
            assert _norm(vec) <= 1e-12


def test_waypoint_path_respects_the_limits_on_a_dense_grid(square: WaypointTrajectory) -> None:
    """Given limits of 2 m/s, 1 m/s² and 0.5 rad/s, when sampled every 2 ms, then none is
    exceeded. The planner checks 201 points per segment at 0.1 % under each limit; between its
    samples a peak is missed by ½|f''|Δτ² ≈ 1e-4 relative, so the true peak stays under."""
    n = int(square.duration_s / 0.002)
    refs = [square.reference_at(k * square.duration_s / n) for k in range(n + 1)]
    speed = max(_norm(r.vel_enu_mps) for r in refs)
    accel = max(_norm(r.acc_enu_mps2) for r in refs)
    yaw_rate = max(abs(r.yaw_rate_rad_s) for r in refs)
    assert speed <= square.speed_max_mps, f"speed {speed:.6f} > {square.speed_max_mps} m/s"
    assert accel <= square.accel_max_mps2, f"acceleration {accel:.6f} > 1 m/s²"
    assert yaw_rate <= square.yaw_rate_max_rad_s, f"yaw rate {yaw_rate:.6f} > 0.5 rad/s"


@pytest.mark.parametrize(
    ("length_m", "binding"), [(20.0, "speed"), (2.0, "acceleration")], ids=["long", "short"]
)
def test_rest_to_rest_leg_takes_the_analytic_duration(length_m: float, binding: str) -> None:
    """Given one rest-to-rest leg, when planned with 2 m/s and 1 m/s², then its duration is the
    analytic estimate, L·(315/128)/v for a long leg (speed binds: 20 m needs 24.6 s against 13.7 s
    for acceleration) and √(L·max|s''|/a) for a short one, each with the planner's 0.1 % margin;
    the binding limit is then reached to that margin."""
    traj = WaypointTrajectory([Waypoint((0.0, 0.0, 3.0)), Waypoint((0.0, length_m, 3.0))], 2.0, 1.0)
    if binding == "speed":
        expected = length_m * SMOOTHSTEP_D1_PEAK / (2.0 * (1 - 1e-3))
        peak = _norm(traj.reference_at(0.5 * traj.duration_s).vel_enu_mps)
        assert peak == pytest.approx(2.0 * (1 - 1e-3), rel=1e-12)
    else:
        expected = math.sqrt(length_m * SMOOTHSTEP_D2_PEAK / (1.0 * (1 - 1e-3)))
    assert traj.duration_s == pytest.approx(expected, rel=1e-12)


def test_waypoint_derivatives_match_finite_differences(square: WaypointTrajectory) -> None:
    """Given a waypoint path, when derivatives are compared with central differences at 150
    random times, then they agree (same step and tolerance as the figure-eight). On the joints
    themselves crackle jumps, so the difference of jerk errs by |Δx⁽⁵⁾|·h/4 there; the joints
    are covered by the left/right-limit test instead."""
    rng = random.Random(7)
    times = [rng.uniform(0.01, square.duration_s - 0.01) for _ in range(150)]
    _check_derivatives_by_finite_differences(square, times)


def test_waypoint_path_holds_for_the_hold_time(square: WaypointTrajectory) -> None:
    """Given waypoints 2 and 5 holding 3 s and 1.5 s, when sampled during the hold, then the
    reference is still at the waypoint; the final hold ends the trajectory."""
    for i in (2, 5):
        t0 = square.arrival_times_s[i]
        hold = SQUARE[i].hold_s
        for frac in (0.0, 0.3, 0.7, 0.999):
            ref = square.reference_at(t0 + frac * hold)
            assert ref.pos_enu_m == SQUARE[i].pos_enu_m
            assert ref.vel_enu_mps == (0.0, 0.0, 0.0)
            assert ref.yaw_rad == pytest.approx(SQUARE[i].yaw_rad, abs=1e-15)
    assert square.duration_s == pytest.approx(square.arrival_times_s[5] + 1.5, abs=1e-12)


def test_waypoint_path_holds_the_final_point_after_its_end(square: WaypointTrajectory) -> None:
    """Given t beyond duration_s, then the reference is the final waypoint, still."""
    final = FlatReference.hold(SQUARE[-1].pos_enu_m, math.radians(-20.0))
    for t in (square.duration_s, square.duration_s + 0.1, square.duration_s + 1e6):
        assert _fields(square.reference_at(t)) == pytest.approx(_fields(final), abs=1e-15)
    assert square.reference_at(-5.0).pos_enu_m == SQUARE[0].pos_enu_m


def test_waypoint_lookup_gives_the_same_answer_in_any_order(square: WaypointTrajectory) -> None:
    """Given the remembered-segment shortcut, when one instance is queried in random order
    (mostly bisection) and a twin in time order (mostly the shortcut), then the answers are
    identical."""
    rng = random.Random(3)
    times = [rng.uniform(-1.0, square.duration_s + 1.0) for _ in range(400)]
    times += square.segment_times_s  # exactly on the joints too
    twin = WaypointTrajectory(SQUARE, speed_max_mps=2.0, accel_max_mps2=1.0)
    shuffled = {t: square.reference_at(t) for t in times}
    for t in sorted(times):
        assert twin.reference_at(t) == shuffled[t], f"t={t:.6f} s"


def test_yaw_takes_the_short_way_round() -> None:
    """Given yaw 0° then 350°, when flown, then the heading goes to −10° (not +350°) and stays
    within the yaw-rate limit."""
    traj = WaypointTrajectory(
        [Waypoint((0.0, 0.0, 3.0), 0.0), Waypoint((1.0, 0.0, 3.0), math.radians(350.0))],
    )
    yaws = [traj.reference_at(k * traj.duration_s / 500).yaw_rad for k in range(501)]
    assert yaws[-1] == pytest.approx(math.radians(-10.0), abs=1e-12)
    assert min(yaws) >= math.radians(-10.0) - 1e-12
    assert max(yaws) <= 1e-12


def test_pure_yaw_turn_in_place_is_limited_by_the_yaw_rate() -> None:
    """Given two waypoints at one position and a 90° turn, when planned, then the turn takes
    (π/2)·(315/128)/0.5 s, the rest-to-rest duration at the yaw-rate limit (+0.1 % margin)."""
    traj = WaypointTrajectory(
        [Waypoint((0.0, 0.0, 3.0), 0.0), Waypoint((0.0, 0.0, 3.0), math.pi / 2)],
        yaw_rate_max_rad_s=0.5,
    )
    expected = (math.pi / 2) * SMOOTHSTEP_D1_PEAK / 0.5 / (1 - 1e-3)
    assert traj.duration_s == pytest.approx(expected, rel=1e-12)


def test_reversal_pass_through_waypoint_is_crossed_at_rest() -> None:
    """Given a pass-through waypoint where the path turns back on itself, then its planned
    speed is zero: no bisector exists, and any other speed would overshoot."""
    traj = WaypointTrajectory(
        [
            Waypoint((0.0, 0.0, 3.0)),
            Waypoint((6.0, 0.0, 3.0), pass_through=True),
            Waypoint((0.0, 0.0, 3.0)),
        ]
    )
    assert traj.waypoint_speeds_mps == (0.0, 0.0, 0.0)


# -- trajectory files ------------------------------------------------------------------------


def _valid_doc() -> dict:
    return {
        "format": "mars-trajectory",
        "version": 1,
        "speed_max_mps": 2.0,
        "accel_max_mps2": 1.0,
        "waypoints": [
            {"pos_enu_m": [0, 0, 3], "yaw_deg": 0, "hold_s": 0, "pass_through": False},
            {"pos_enu_m": [5, 0, 4], "pass_through": True},
            {"pos_enu_m": [5, 5, 4], "hold_s": 2.0},
            {"pos_enu_m": [0, 0, 3], "yaw_deg": 45},
        ],
    }


def _with(path: str, value: object) -> Callable[[dict], None]:
    """A mutation setting ``doc[path]`` for a dotted/indexed path like ``waypoints.2.hold_s``."""

    def mutate(doc: dict) -> None:
        *parents, last = path.split(".")
        node = doc
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return mutate


def _drop(path: str) -> Callable[[dict], None]:
    def mutate(doc: dict) -> None:
        *parents, last = path.split(".")
        node = doc
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        del node[last]

    return mutate


BAD_DOCS = [
    ("one waypoint", _with("waypoints", [{"pos_enu_m": [0, 0, 3]}]), "waypoints: need at least 2"),
    ("no waypoints list", _with("waypoints", {"a": 1}), "waypoints: must be a list"),
    (
        "NaN position",
        _with("waypoints.1.pos_enu_m", [5, math.nan, 4]),
        "waypoints[1].pos_enu_m: must be 3 finite numbers",
    ),
    (
        "infinite position",
        _with("waypoints.2.pos_enu_m", [math.inf, 0, 4]),
        "waypoints[2].pos_enu_m: must be 3 finite numbers",
    ),
    (
        "two coordinates",
        _with("waypoints.1.pos_enu_m", [5, 0]),
        "waypoints[1].pos_enu_m: must be 3 finite numbers",
    ),
    (
        "boolean coordinate",
        _with("waypoints.1.pos_enu_m", [True, 0, 4]),
        "waypoints[1].pos_enu_m: must be 3 finite numbers",
    ),
    (
        "string coordinate",
        _with("waypoints.1.pos_enu_m", ["5", 0, 4]),
        "waypoints[1].pos_enu_m: must be 3 finite numbers",
    ),
    ("missing position", _drop("waypoints.1.pos_enu_m"), "waypoints[1].pos_enu_m: missing"),
    ("waypoint not an object", _with("waypoints.1", [5, 0, 4]), "waypoints[1]: must be an object"),
    ("zero speed limit", _with("speed_max_mps", 0), "speed_max_mps: must be a positive finite"),
    ("negative accel limit", _with("accel_max_mps2", -1.0), "accel_max_mps2: must be a positive"),
    ("NaN accel limit", _with("accel_max_mps2", math.nan), "accel_max_mps2: must be a positive"),
    ("infinite yaw rate", _with("yaw_rate_max_deg_s", math.inf), "yaw_rate_max_deg_s: must be"),
    ("missing speed limit", _drop("speed_max_mps"), "speed_max_mps: missing required key"),
    ("negative hold", _with("waypoints.2.hold_s", -1.0), "waypoints[2].hold_s: must be a finite"),
    ("NaN hold", _with("waypoints.2.hold_s", math.nan), "waypoints[2].hold_s: must be a finite"),
    (
        "hold on pass-through",
        _with("waypoints.1.hold_s", 1.0),
        "waypoints[1].hold_s: a pass-through waypoint cannot hold",
    ),
    ("NaN yaw", _with("waypoints.3.yaw_deg", math.nan), "waypoints[3].yaw_deg: must be a finite"),
    ("string yaw", _with("waypoints.3.yaw_deg", "north"), "waypoints[3].yaw_deg: must be a finite"),
    (
        "pass-through flag not bool",
        _with("waypoints.1.pass_through", "yes"),
        "waypoints[1].pass_through: must be true or false",
    ),
    (
        "first waypoint pass-through",
        _with("waypoints.0.pass_through", True),
        "waypoints[0].pass_through: the first and last waypoints must be rest",
    ),
    (
        "last waypoint pass-through",
        _with("waypoints.3.pass_through", True),
        "waypoints[3].pass_through: the first and last waypoints must be rest",
    ),
    (
        "repeated position",
        _with("waypoints.1", {"pos_enu_m": [0, 0, 3]}),
        "waypoints[1].pos_enu_m: same position as waypoints[0] with no hold or yaw change",
    ),
    (
        "repeated position next to a pass-through",
        _with("waypoints.2", {"pos_enu_m": [5, 0, 4]}),
        "waypoints[2].pos_enu_m: a pass-through waypoint needs a position different",
    ),
    ("unknown top-level key", _with("colour", "red"), "colour: unknown key"),
    ("unknown waypoint key", _with("waypoints.0.speed", 1.0), "waypoints[0].speed: unknown key"),
    ("wrong format", _with("format", "mission"), "format: must be 'mars-trajectory'"),
    ("wrong version", _with("version", 2), "version: must be 1"),
    ("boolean version", _with("version", True), "version: must be 1"),
]


def _assert_one_sentence(message: str) -> None:
    assert "\n" not in message
    assert not re.search(r"[.!?]\s+[A-Z]", message), f"more than one sentence: {message!r}"


@pytest.mark.parametrize(
    ("mutate", "message"), [c[1:] for c in BAD_DOCS], ids=[c[0] for c in BAD_DOCS]
)
def test_bad_documents_are_rejected_naming_the_field(mutate, message: str) -> None:
    """Given a valid document with one defect, when parsed, then a TrajectoryError names the
    field in one sentence."""
    doc = _valid_doc()
    parse_trajectory(copy.deepcopy(doc))  # the base document is valid
    mutate(doc)
    with pytest.raises(TrajectoryError) as err:
        parse_trajectory(doc)
    assert str(err.value).startswith(message), str(err.value)
    _assert_one_sentence(str(err.value))


def test_consecutive_same_position_is_accepted_with_a_hold_or_a_yaw_change() -> None:
    """Given a repeated position, when the first of the pair holds or the second turns, then the
    document is valid (the repeat is a deliberate pause or a turn in place)."""
    for extra in ({"hold_s": 2.0}, {}):
        doc = _valid_doc()
        doc["waypoints"][0].update(extra)
        doc["waypoints"].insert(1, {"pos_enu_m": [0, 0, 3], "yaw_deg": 0 if extra else 90})
        assert parse_trajectory(doc).duration_s > 0.0


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "route.json"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "invalid JSON at line 1 column 2"),
        (
            json.dumps(_valid_doc()).replace("[5, 0, 4]", "[5, NaN, 4]"),
            "waypoints[1].pos_enu_m: must be 3 finite numbers",
        ),
        (
            json.dumps(_valid_doc()).replace('"hold_s": 2.0', '"hold_s": 2.0, "hold_s": 3.0'),
            "hold_s: duplicate key",
        ),
        ("[1, 2]", "document: must be a JSON object"),
        ("", "invalid JSON at line 1 column 1"),
    ],
    ids=["syntax error", "NaN literal", "duplicate key", "not an object", "empty file"],
)
def test_bad_files_are_rejected_naming_the_file(tmp_path: Path, text: str, message: str) -> None:
    """Given a file with bad content (Python's json reads NaN, so it is caught afterwards), when
    loaded, then the error starts with the file name and names the problem."""
    path = _write(tmp_path, text)
    with pytest.raises(TrajectoryError) as err:
        load_trajectory(path)
    assert str(err.value).startswith(f"{path}: {message}"), str(err.value)
    _assert_one_sentence(str(err.value))


@pytest.mark.parametrize("kind", ["missing", "directory", "not utf-8"])
def test_unreadable_files_are_rejected_naming_the_file(tmp_path: Path, kind: str) -> None:
    """Given a missing file, a directory or a non-UTF-8 file, when loaded, then the error names
    the file and says it cannot be read."""
    path = {"missing": tmp_path / "absent.json", "directory": tmp_path}.get(kind)
    if path is None:
        path = tmp_path / "latin1.json"
        path.write_bytes(b'{"format": "caf\xe9"}')
    with pytest.raises(TrajectoryError, match=re.escape(str(path))) as err:
        load_trajectory(path)
    assert "trajectory file" in str(err.value)
    _assert_one_sentence(str(err.value))


def test_documents_round_trip_through_json(square: WaypointTrajectory) -> None:
    """Given a waypoint trajectory, when written to JSON text and parsed back, then the same
    waypoints and the same plan come out (degrees↔radians costs at most an ulp of yaw)."""
    back = parse_trajectory(json.loads(json.dumps(trajectory_to_obj(square))))
    assert back.duration_s == pytest.approx(square.duration_s, rel=1e-12)
    for a, b in zip(back.waypoints, square.waypoints, strict=True):
        assert (a.pos_enu_m, a.hold_s, a.pass_through) == (b.pos_enu_m, b.hold_s, b.pass_through)
        assert (a.yaw_rad is None) == (b.yaw_rad is None)
        if a.yaw_rad is not None:
            assert a.yaw_rad == pytest.approx(b.yaw_rad, abs=1e-15)
    assert back.yaw_rate_max_rad_s == pytest.approx(square.yaw_rate_max_rad_s, rel=1e-15)


# -- bundled files and resolution ------------------------------------------------------------


def test_bundled_survey_loads_and_is_a_small_survey() -> None:
    """Given the bundled jezero_survey, when loaded, then it starts at the take-off point, stays
    within ±20 m at 3–6 m, mixes rest and pass-through waypoints, holds once and turns once."""
    assert "jezero_survey" in bundled_trajectory_names()
    traj = load_trajectory(bundled_trajectory_path("jezero_survey"))
    wps = traj.waypoints
    assert wps[0].pos_enu_m == (0.0, 0.0, 3.0)
    assert 5 <= len(wps) <= 7
    assert all(abs(p) <= 20.0 for wp in wps for p in wp.pos_enu_m[:2])
    assert all(3.0 <= wp.pos_enu_m[2] <= 6.0 for wp in wps)
    assert any(wp.pass_through for wp in wps) and any(not wp.pass_through for wp in wps[1:-1])
    assert sum(wp.hold_s > 0 for wp in wps) == 1
    assert len({round(traj.reference_at(t).yaw_rad, 9) for t in traj.arrival_times_s}) == 2
    assert (traj.speed_max_mps, traj.accel_max_mps2) == (2.0, 1.0)


def test_resolve_accepts_figure8_a_bundled_name_or_a_path(tmp_path: Path) -> None:
    """Given the three kinds of argument, when resolved, then each gives its trajectory."""
    assert resolve_trajectory("figure8") == FigureEight()
    survey = resolve_trajectory("jezero_survey")
    assert isinstance(survey, WaypointTrajectory)
    path = _write(tmp_path, json.dumps(_valid_doc()))
    from_file = resolve_trajectory(str(path))
    assert isinstance(from_file, WaypointTrajectory)
    assert from_file.waypoints[1].pos_enu_m == (5.0, 0.0, 4.0)


@pytest.mark.parametrize("arg", ["figure9", "no/such/route.json", "../jezero_survey"])
def test_resolve_rejects_unknown_names_and_missing_paths(arg: str) -> None:
    """Given neither a known name nor an existing file, then the error names the argument and
    lists the accepted names."""
    with pytest.raises(TrajectoryError) as err:
        resolve_trajectory(arg)
    assert str(err.value).startswith(f"{arg}: not a trajectory name (figure8, jezero_survey")
    _assert_one_sentence(str(err.value))


def test_unknown_bundled_name_lists_the_available_ones() -> None:
    """Given a name that is not bundled (or tries to leave the folder), then the error lists the
    bundled names."""
    for name in ("nope", "../reference"):
        with pytest.raises(TrajectoryError, match="available: jezero_survey"):
            bundled_trajectory_path(name)
