"""The navigation failsafe's watch: which estimator fault to act on, once, in the air."""

from __future__ import annotations

import math

from fcu.mission.failsafe import AttitudeFailure, NavWatch


def check(watch: NavWatch, in_air=True, imu=False, lost=False, rejected=False):
    return watch.check(in_air=in_air, imu_lost=imu, vision_lost=lost, vision_rejected=rejected)


def test_a_fault_is_reported_once_while_it_lasts_and_again_when_it_comes_back():
    watch = NavWatch()
    assert check(watch) is None
    assert check(watch, lost=True) == "vision lost"
    assert check(watch, lost=True) is None
    assert check(watch) is None  # cleared
    assert check(watch, lost=True) == "vision lost"


def test_on_the_ground_nothing_is_acted_on_and_a_fault_seen_there_fires_after_take_off():
    watch = NavWatch()
    assert check(watch, in_air=False, lost=True) is None
    assert check(watch, in_air=True, lost=True) == "vision lost"


def test_the_imu_comes_first_then_each_other_fault_in_turn():
    watch = NavWatch()
    assert check(watch, imu=True, lost=True, rejected=True) == "imu"
    assert check(watch, imu=True, lost=True, rejected=True) == "vision lost"
    assert check(watch, imu=True, lost=True, rejected=True) == "vision rejected"
    assert check(watch, imu=True, lost=True, rejected=True) is None


# ---- the attitude failure (PX4's FD_FAIL_R / FD_FAIL_P, 60 deg for 0.3 s) ----------------------

LIMITS_DEG = (60.0, 60.0)
TIMES_S = (0.3, 0.3)


def test_a_tilt_beyond_the_limit_fails_only_once_it_has_lasted_its_time():
    detector = AttitudeFailure()
    roll = math.radians(75.0)
    assert detector.check(0.0, roll, 0.0, LIMITS_DEG, TIMES_S) is None
    assert detector.check(0.29, roll, 0.0, LIMITS_DEG, TIMES_S) is None
    assert detector.check(0.30, roll, 0.0, LIMITS_DEG, TIMES_S) == ("roll 75 deg > 60")
    assert detector.check(0.31, roll, 0.0, LIMITS_DEG, TIMES_S) is None  # said once
    detector.reset()
    assert detector.check(1.0, 0.0, math.radians(-61.0), LIMITS_DEG, TIMES_S) is None
    assert detector.check(1.3, 0.0, math.radians(-61.0), LIMITS_DEG, TIMES_S) == (
        "pitch -61 deg > 60"
    )


def test_a_brief_excursion_or_a_disabled_axis_is_no_failure():
    detector = AttitudeFailure()
    big = math.radians(80.0)
    for k in range(100):  # 1 s of 0.2 s excursions with a level step between
        t = k * 0.01
        roll = big if k % 25 < 20 else 0.0
        assert detector.check(t, roll, 0.0, LIMITS_DEG, TIMES_S) is None
    assert detector.check(2.0, big, big, (0.0, 0.0), TIMES_S) is None
    assert detector.check(3.0, big, big, (0.0, 0.0), TIMES_S) is None


def test_a_non_finite_attitude_counts_as_beyond():
    detector = AttitudeFailure()
    assert detector.check(0.0, math.nan, 0.0, LIMITS_DEG, TIMES_S) is None
    assert detector.check(0.3, math.nan, 0.0, LIMITS_DEG, TIMES_S) is not None
