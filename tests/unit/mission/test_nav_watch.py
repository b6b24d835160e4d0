"""The navigation failsafe's watch: which estimator fault to act on, once, in the air."""

from __future__ import annotations

from fcu.mission.failsafe import NavWatch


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
