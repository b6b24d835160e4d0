"""The offboard reference generator against the limits it promises (fcu.guidance.setpoint_follower).

Stepped at the FCU's 400 Hz with NAV_* defaults (2 m/s, 1 m/s^2, 0.5 m/s^2 vertically as
take-offs, 0.5 rad/s). Thresholds: the acceleration limit to 0.1 % (the filter is critically
damped: its output does not overshoot its clipped command; the slack is rounding of the
integration); the speed to 3 % (the acceleration filter lags the velocity loop, which lets the
speed pass its command by about 1.5 %); overshoot of a 10 m step to 1 cm (the acceptance is
10 %, 1 m; the shaping plans its stop with half the acceleration limit, so none is expected).
"""

from __future__ import annotations

import math

import pytest

from fcu.guidance.reference import FlatReference
from fcu.guidance.setpoint_follower import (
    EXTRAPOLATE_MAX_S,
    FollowerLimits,
    SetpointFollower,
    SetpointTarget,
)

DT_S = 1.0 / 400.0
LIMITS = FollowerLimits(speed_mps=2.0, accel_xy_mps2=1.0, accel_z_mps2=0.5, yaw_rate_rad_s=0.5)
ACC_SLACK = 1.001
SPEED_SLACK = 1.03
START = FlatReference.hold((0.0, 0.0, 5.0), 0.0)


def fly(follower: SetpointFollower, duration_s: float, t0_s: float = 0.0):
    steps = round(duration_s / DT_S)
    return [follower.update(t0_s + k * DT_S) for k in range(1, steps + 1)]


def fly_streaming(follower, target, duration_s, t0_s=0.0):
    """As ``fly``, with ``target`` sent again every 50 ms (MAVSDK's stream)."""
    refs = []
    for k in range(1, round(duration_s / DT_S) + 1):
        t = t0_s + k * DT_S
        if k % 20 == 0:
            follower.set_target(t, target)
        refs.append(follower.update(t))
    return refs


def horizontal(v):
    return math.hypot(v[0], v[1])


@pytest.mark.parametrize("direction_rad", [0.0, 0.7, 2.5])
def test_a_10_m_step_is_flown_within_the_limits_without_overshoot(direction_rad):
    """Given a 10 m horizontal position step, then the reference arrives within 10 cm in
    under 10 s (5 s of cruise at 2 m/s plus the ramps), never passes the target, and keeps
    its acceleration within NAV_ACCEL and its speed within NAV_SPEED."""
    follower = SetpointFollower(0.0, START, LIMITS)
    goal = (10.0 * math.cos(direction_rad), 10.0 * math.sin(direction_rad), 5.0)
    follower.set_target(0.0, SetpointTarget(pos_enu_m=goal))
    refs = fly(follower, 15.0)
    unit = (math.cos(direction_rad), math.sin(direction_rad))
    along = [r.pos_enu_m[0] * unit[0] + r.pos_enu_m[1] * unit[1] for r in refs]
    assert max(along) - 10.0 < 0.01, max(along)
    assert max(horizontal(r.acc_enu_mps2) for r in refs) <= LIMITS.accel_xy_mps2 * ACC_SLACK
    assert max(horizontal(r.vel_enu_mps) for r in refs) <= LIMITS.speed_mps * SPEED_SLACK
    arrived = next(i for i, a in enumerate(along) if abs(a - 10.0) < 0.1) * DT_S
    assert arrived < 10.0, arrived
    assert math.dist(refs[-1].pos_enu_m, goal) < 0.01


def test_a_vertical_step_keeps_the_vertical_acceleration_limit():
    """Given 10 m up, then |a_z| within 0.5 m/s^2 and no overshoot."""
    follower = SetpointFollower(0.0, START, LIMITS)
    follower.set_target(0.0, SetpointTarget(pos_enu_m=(0.0, 0.0, 15.0)))
    refs = fly(follower, 25.0)
    assert max(abs(r.acc_enu_mps2[2]) for r in refs) <= LIMITS.accel_z_mps2 * ACC_SLACK
    assert max(r.pos_enu_m[2] for r in refs) - 15.0 < 0.01
    assert refs[-1].pos_enu_m[2] == pytest.approx(15.0, abs=1e-3)


def test_the_reference_is_continuous_with_its_start_and_has_consistent_derivatives():
    """Given a start moving at 1.5 m/s east (a switch from a mission leg) and no setpoint,
    then the first step moves on from it (no jump of position or velocity) and the reference
    brakes to rest; its velocity is the derivative of its position (finite differences agree
    to 1 mm/s)."""
    moving = FlatReference((0.0, 0.0, 5.0), (1.5, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
                           0.0, 0.0, 0.0)  # fmt: skip
    follower = SetpointFollower(0.0, moving, LIMITS)
    refs = fly(follower, 10.0)
    assert refs[0].pos_enu_m[0] == pytest.approx(1.5 * DT_S, abs=1e-6)
    assert refs[0].vel_enu_mps[0] == pytest.approx(1.5, abs=1e-3)
    assert horizontal(refs[-1].vel_enu_mps) < 1e-3
    assert max(horizontal(r.acc_enu_mps2) for r in refs) <= LIMITS.accel_xy_mps2 * ACC_SLACK
    for a, b in zip(refs[100:-1:50], refs[101::50], strict=False):
        slope = (b.pos_enu_m[0] - a.pos_enu_m[0]) / DT_S
        assert slope == pytest.approx(0.5 * (a.vel_enu_mps[0] + b.vel_enu_mps[0]), abs=1e-3)


def test_a_velocity_setpoint_is_reached_and_clipped_to_the_speed_limit():
    """Given 1 m/s north, then the reference settles at 1 m/s; given 5 m/s, at NAV_SPEED."""
    follower = SetpointFollower(0.0, START, LIMITS)
    slow = SetpointTarget(vel_enu_mps=(0.0, 1.0, 0.0))
    follower.set_target(0.0, slow)
    refs = fly_streaming(follower, slow, 6.0)
    assert refs[-1].vel_enu_mps[1] == pytest.approx(1.0, abs=1e-3)
    assert refs[-1].pos_enu_m[2] == pytest.approx(5.0, abs=1e-9)  # z held
    fast = SetpointTarget(vel_enu_mps=(0.0, 5.0, 0.0))
    follower.set_target(6.0, fast)
    refs = fly_streaming(follower, fast, 6.0, t0_s=6.0)
    assert refs[-1].vel_enu_mps[1] == pytest.approx(LIMITS.speed_mps, abs=1e-3)


def test_an_acceleration_setpoint_stops_accelerating_at_the_speed_limit():
    """Given 3 m/s^2 east (acceleration only), then the reference accelerates at NAV_ACCEL
    (clipped) and stops accelerating at NAV_SPEED."""
    follower = SetpointFollower(0.0, START, LIMITS)
    follower.set_target(0.0, SetpointTarget(acc_enu_mps2=(3.0, None, None)))
    refs = []
    for k in range(1, 2400):  # the stream repeats it every 50 ms, as MAVSDK does
        if k % 20 == 0:
            follower.set_target(k * DT_S, SetpointTarget(acc_enu_mps2=(3.0, None, None)))
        refs.append(follower.update(k * DT_S))
    assert max(horizontal(r.acc_enu_mps2) for r in refs) <= LIMITS.accel_xy_mps2 * ACC_SLACK
    assert max(horizontal(r.vel_enu_mps) for r in refs) <= LIMITS.speed_mps * SPEED_SLACK
    assert refs[-1].vel_enu_mps[0] == pytest.approx(LIMITS.speed_mps, rel=0.03)


def test_yaw_turns_within_the_yaw_rate_limit_the_short_way():
    """Given a heading 3 rad away (shorter than the 3.28 rad the other way), then the yaw
    rate stays within NAV_YAW_RATE and the heading settles on it; then -3 rad, which is
    0.57 rad on from +3 through pi, is reached that way, not back through 0."""
    follower = SetpointFollower(0.0, START, LIMITS)
    follower.set_target(0.0, SetpointTarget(pos_enu_m=(0.0, 0.0, 5.0), yaw_rad=3.0))
    refs = fly(follower, 15.0)
    assert max(abs(r.yaw_rate_rad_s) for r in refs) <= LIMITS.yaw_rate_rad_s * ACC_SLACK
    assert refs[-1].yaw_rad == pytest.approx(3.0, abs=1e-3)
    follower.set_target(15.0, SetpointTarget(pos_enu_m=(0.0, 0.0, 5.0), yaw_rad=-3.0))
    refs = fly(follower, 15.0, t0_s=15.0)
    # -3 is 0.28 rad past +pi from +3: the short way continues upwards, to 2 pi - 3
    assert refs[-1].yaw_rad == pytest.approx(2 * math.pi - 3.0, abs=1e-3)


def circle(t_s: float, radius_m: float = 3.0, rate_rad_s: float = 0.4):
    c, s = math.cos(rate_rad_s * t_s), math.sin(rate_rad_s * t_s)
    w = rate_rad_s
    return (
        (radius_m * c, radius_m * s, 5.0),
        (-radius_m * w * s, radius_m * w * c, 0.0),
        (-radius_m * w * w * c, -radius_m * w * w * s, 0.0),
    )


def test_a_smooth_stream_within_the_limits_is_followed_with_its_feed_forward():
    """Given a p/v/a circle (3 m radius, 0.4 rad/s: 1.2 m/s, 0.48 m/s^2) streamed at 20 Hz,
    then, once the first samples have given it the stream's jerk (after 5 s), the reference
    stays within 3 mm of the stream between the samples (extrapolated with its own
    derivatives), below the vehicle's own tracking error in gusts (several cm)."""
    p, v, a = circle(0.0)
    start = FlatReference(p, v, a, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0, 0.0)
    follower = SetpointFollower(0.0, start, LIMITS)
    worst = 0.0
    for k in range(1, 400 * 30):
        t = k * DT_S
        if k % 20 == 0:
            follower.set_target(t, SetpointTarget(*circle(t)))
        ref = follower.update(t)
        if t > 5.0:
            worst = max(worst, math.dist(ref.pos_enu_m, circle(t)[0]))
    assert worst < 0.003, worst


def test_a_stale_setpoint_is_not_extrapolated_forever():
    """Given a velocity setpoint with position (p + v) that stops coming, then the target is
    carried on for EXTRAPOLATE_MAX_S only and the reference stops near where it ended."""
    follower = SetpointFollower(0.0, START, LIMITS)
    follower.set_target(0.0, SetpointTarget((0.0, 0.0, 5.0), (1.0, 0.0, 0.0)))
    refs = fly(follower, 20.0)
    assert refs[-1].pos_enu_m[0] == pytest.approx(1.0 * EXTRAPOLATE_MAX_S, abs=0.05)
    assert horizontal(refs[-1].vel_enu_mps) < 1e-3


def test_a_stale_acceleration_or_velocity_alone_is_not_flown_on():
    """Given 0.3 m/s^2 down (a held attitude's acceleration) or 1 m/s east, alone, that stop
    coming, then after EXTRAPOLATE_MAX_S the reference brakes to rest: a stream that fell
    silent does not fly the vehicle into the ground while the wall-clock failsafe waits."""
    for target in (
        SetpointTarget(acc_enu_mps2=(0.0, 0.0, -0.3)),
        SetpointTarget(vel_enu_mps=(1.0, None, None)),
    ):
        follower = SetpointFollower(0.0, START, LIMITS)
        follower.set_target(0.0, target)
        refs = fly(follower, 10.0)
        assert math.dist(refs[-1].vel_enu_mps, (0.0, 0.0, 0.0)) < 1e-3, (target, refs[-1])
        moved = math.dist(refs[-1].pos_enu_m, START.pos_enu_m)
        assert moved < 1.5, (target, moved)  # 1 s of it and the stop, well short of 5 m
