"""Failure injection: the command's answers (PX4 semantics) and what each failure does to a
sample, with the simulator's own sample types and a minimal one of the estimator's shape.

Given/when/then with fixed seeds; the rate of INTERMITTENT drop-outs is checked against a
binomial bound (5 standard deviations), so a test fails on a wrong model, not on a draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.health.failure_injection import (
    ACCEL_FULL_SCALE_MPS2,
    DELAYED_S,
    DISABLED_TEXT,
    GYRO_FULL_SCALE_RAD_S,
    HELD_MAX,
    INTERMITTENT_DROP,
    RANGE_FULL_SCALE_M,
    SLOW_DIVISOR,
    SUPPORTED,
    VISION_GARBAGE_POS_M,
    WRONG_ACCEL_OFFSET_MPS2,
    WRONG_GYRO_OFFSET_RAD_S,
    WRONG_RANGE_OFFSET_M,
    WRONG_VISION_POS_OFFSET_M,
    WRONG_VISION_VEL_OFFSET_MPS,
    FailureInjector,
    FailureType,
    FailureUnit,
    MavResult,
    failure_rng,
)
from sim_bridge.sensors.imu import ImuSample
from sim_bridge.sensors.rangefinder import RangeSample
from sim_bridge.sensors.vio import VioSample

GYRO = FailureUnit.SENSOR_GYRO
ACCEL = FailureUnit.SENSOR_ACCEL
RANGE = FailureUnit.SENSOR_DISTANCE_SENSOR
VIO = FailureUnit.SENSOR_VIO
VIO_PERIOD_USEC = 33_333


def injector(*failures: tuple[FailureUnit, FailureType], seed: int = 0) -> FailureInjector:
    """An enabled injector with ``failures`` in force (each accepted)."""
    fi = FailureInjector(failure_rng(seed), enabled=True)
    for unit, kind in failures:
        answer = fi.command(unit, kind, 0)
        assert answer.result is MavResult.ACCEPTED, answer
    return fi


def imu(k: int) -> ImuSample:
    return ImuSample(k * 2500, (0.1 * k, 0.0, -3.711), (0.0, 0.01 * k, 0.0))


def rng_sample(k: int, distance_m: float | None = 5.0) -> RangeSample:
    d = None if distance_m is None else distance_m + 0.01 * k
    return RangeSample(k * 20_000, d, 6.25e-4, 100)


def fix(k: int) -> VioSample:
    return VioSample(
        time_usec=k * VIO_PERIOD_USEC,
        pos_enu_m=(0.1 * k, 2.0, 5.0),
        vel_enu_mps=(3.0, 0.0, 0.0),
        euler_rad=(0.0, 0.0, 0.3),
        euler_rate_rad_s=(0.0, 0.0, 0.0),
        pos_variance_m2=4e-4,
        vel_variance_m2ps2=9e-4,
        yaw_variance_rad2=1e-6,
        quality=100,
        reset_counter=0,
    )


@dataclass(frozen=True)
class BareRange:
    """The estimator's range shape and nothing else: the filter needs no more."""

    time_usec: int
    distance_m: float | None


# ---- the MAVLink numbers ------------------------------------------------------------------


def test_the_enums_are_mavlinks() -> None:
    for unit in FailureUnit:
        assert getattr(mavlink2, f"FAILURE_UNIT_{unit.name}") == unit, unit
    for kind in FailureType:
        assert getattr(mavlink2, f"FAILURE_TYPE_{kind.name}") == kind, kind
    for result in MavResult:
        assert getattr(mavlink2, f"MAV_RESULT_{result.name}") == result, result


# ---- the command --------------------------------------------------------------------------


def test_disabled_injection_is_denied_and_changes_nothing() -> None:
    """Given SYS_FAILURE_EN = 0, every command is DENIED with the reason, as PX4's."""
    fi = FailureInjector(failure_rng(0))
    for unit, kind in ((GYRO, FailureType.OFF), (VIO, FailureType.OK), (FailureUnit.SENSOR_MAG, 1)):
        answer = fi.command(unit, kind, 0)
        assert answer == (MavResult.DENIED, DISABLED_TEXT)
    assert "SYS_FAILURE_EN = 0" in DISABLED_TEXT
    assert fi.active() == ()
    assert fi.filter_imu(imu(1)) == (imu(1),)


@pytest.mark.parametrize(
    ("unit", "fragment"),
    [
        (FailureUnit.SENSOR_MAG, "mag unsupported: this vehicle has no magnetometer"),
        (FailureUnit.SENSOR_GPS, "gps unsupported: there is no GNSS on Mars"),
        (FailureUnit.SENSOR_BARO, "baro unsupported"),
        (FailureUnit.SYSTEM_BATTERY, "battery unsupported"),
        (FailureUnit.SYSTEM_MOTOR, "motor unsupported"),
        (55, "failure unit 55 unsupported"),
    ],
)
def test_units_this_vehicle_lacks_are_unsupported_by_name(unit: int, fragment: str) -> None:
    answer = injector().command(unit, FailureType.OFF, 0)
    assert answer.result is MavResult.UNSUPPORTED
    assert fragment in answer.text, answer.text


def test_the_capability_table() -> None:
    """Every pair in SUPPORTED is accepted, every other type of those units UNSUPPORTED with
    a reason; the IMU refuses SLOW and DELAYED because it is the step's clock."""
    for unit, kinds in SUPPORTED.items():
        for kind in FailureType:
            answer = injector().command(unit, kind, 0)
            if kind in kinds:
                assert answer.result is MavResult.ACCEPTED, (unit, kind, answer)
            else:
                assert answer.result is MavResult.UNSUPPORTED, (unit, kind, answer)
                assert "control step's clock" in answer.text, answer.text
    assert FailureType.SLOW not in SUPPORTED[GYRO] and FailureType.DELAYED not in SUPPORTED[ACCEL]
    answer = injector().command(VIO, 9, 0)
    assert answer.result is MavResult.UNSUPPORTED and "type 9" in answer.text, answer


def test_instances_zero_is_all_one_is_the_only_one_and_others_are_denied() -> None:
    fi = injector()
    assert fi.command(RANGE, FailureType.OFF, 0).text.endswith("(all instances)")
    assert fi.command(RANGE, FailureType.STUCK, 1).text.endswith("(instance 1)")
    answer = fi.command(RANGE, FailureType.OFF, 2)
    assert answer.result is MavResult.DENIED and "no instance 2" in answer.text, answer
    assert fi.mode(RANGE) is FailureType.STUCK  # the refused command changed nothing


def test_one_mode_per_unit_ok_clears_and_disabling_clears_everything() -> None:
    fi = injector((GYRO, FailureType.STUCK), (VIO, FailureType.OFF))
    answer = fi.command(GYRO, FailureType.WRONG, 0)
    assert answer.text == "failure injected: gyro wrong (a constant gross error) (all instances)"
    assert fi.active() == ((GYRO, FailureType.WRONG), (VIO, FailureType.OFF))
    assert fi.command(GYRO, FailureType.OK, 0).text == "failure cleared: gyro wrong (all instances)"
    assert fi.command(GYRO, FailureType.OK, 0).text == "no failure in force on gyro"
    cleared = fi.set_enabled(False)
    assert cleared == ("failure cleared: vio off (SYS_FAILURE_EN = 0)",)
    assert fi.active() == () and fi.filter_vision(fix(1)) == (fix(1),)
    assert fi.command(VIO, FailureType.OFF, 0).result is MavResult.DENIED


# ---- the IMU ------------------------------------------------------------------------------


def test_imu_off_drops_the_whole_sample_and_counts_it() -> None:
    for unit in (GYRO, ACCEL):
        fi = injector((unit, FailureType.OFF))
        assert [fi.filter_imu(imu(k)) for k in range(3)] == [(), (), ()]
        assert fi.counts(unit).dropped == 3


def test_gyro_stuck_keeps_the_last_good_rate_with_the_new_stamp_and_a_live_accel() -> None:
    fi = injector()
    fi.filter_imu(imu(4))
    fi.command(GYRO, FailureType.STUCK, 0)
    (out,) = fi.filter_imu(imu(9))
    assert out.time_usec == imu(9).time_usec
    assert out.gyro_frd_rad_s == imu(4).gyro_frd_rad_s
    assert out.accel_frd_mps2 == imu(9).accel_frd_mps2
    assert fi.counts(GYRO).altered == 1


def test_stuck_with_no_sample_before_latches_the_first() -> None:
    fi = injector((ACCEL, FailureType.STUCK))
    first = fi.filter_imu(imu(1))[0]
    later = fi.filter_imu(imu(2))[0]
    assert first.accel_frd_mps2 == later.accel_frd_mps2 == imu(1).accel_frd_mps2


def test_imu_wrong_adds_the_stated_offsets() -> None:
    (out,) = injector((GYRO, FailureType.WRONG), (ACCEL, FailureType.WRONG)).filter_imu(imu(3))
    want_gyro = tuple(a + b for a, b in zip(imu(3).gyro_frd_rad_s, WRONG_GYRO_OFFSET_RAD_S))
    want_accel = tuple(a + b for a, b in zip(imu(3).accel_frd_mps2, WRONG_ACCEL_OFFSET_MPS2))
    assert out.gyro_frd_rad_s == pytest.approx(want_gyro)
    assert out.accel_frd_mps2 == pytest.approx(want_accel)


def test_imu_garbage_is_seeded_and_within_full_scale() -> None:
    a = injector((GYRO, FailureType.GARBAGE), (ACCEL, FailureType.GARBAGE), seed=7)
    b = injector((GYRO, FailureType.GARBAGE), (ACCEL, FailureType.GARBAGE), seed=7)
    outs = [a.filter_imu(imu(k))[0] for k in range(200)]
    assert outs == [b.filter_imu(imu(k))[0] for k in range(200)]
    gyro = np.array([o.gyro_frd_rad_s for o in outs])
    accel = np.array([o.accel_frd_mps2 for o in outs])
    assert np.abs(gyro).max() <= GYRO_FULL_SCALE_RAD_S
    assert np.abs(accel).max() <= ACCEL_FULL_SCALE_MPS2
    # uniform over the range: the spread is a good part of it, not a little noise
    assert accel.std() > 0.4 * ACCEL_FULL_SCALE_MPS2


def test_no_draw_without_a_random_failure() -> None:
    rng = failure_rng(3)
    before = rng.bit_generator.state
    fi = FailureInjector(rng, enabled=True)
    for unit, kind in ((GYRO, FailureType.STUCK), (RANGE, FailureType.DELAYED)):
        fi.command(unit, kind, 0)
    for k in range(50):
        fi.filter_imu(imu(k))
        fi.filter_range(rng_sample(k))
        fi.filter_vision(fix(k))
    assert rng.bit_generator.state == before


# ---- the rangefinder and the visual odometry ------------------------------------------------


def test_range_stuck_and_wrong_and_no_reading() -> None:
    fi = injector()
    fi.filter_range(rng_sample(1))
    fi.command(RANGE, FailureType.STUCK, 0)
    (out,) = fi.filter_range(rng_sample(8))
    assert (out.time_usec, out.distance_m) == (rng_sample(8).time_usec, rng_sample(1).distance_m)
    fi.command(RANGE, FailureType.WRONG, 0)
    (out,) = fi.filter_range(rng_sample(9))
    assert out.distance_m == pytest.approx(rng_sample(9).distance_m + WRONG_RANGE_OFFSET_M)
    assert fi.filter_range(rng_sample(10, None)) == (rng_sample(10, None),)


def test_range_garbage_spans_the_sensor_range_on_a_bare_dataclass() -> None:
    fi = injector((RANGE, FailureType.GARBAGE), seed=11)
    outs = [fi.filter_range(BareRange(k, 5.0))[0] for k in range(300)]
    assert all(type(o) is BareRange for o in outs)
    d = np.array([o.distance_m for o in outs])
    assert d.min() >= 0.0 and d.max() <= RANGE_FULL_SCALE_M
    assert d.max() - d.min() > 0.8 * RANGE_FULL_SCALE_M


def test_vision_wrong_and_garbage_keep_the_stated_variances() -> None:
    (wrong,) = injector((VIO, FailureType.WRONG)).filter_vision(fix(2))
    assert wrong.pos_enu_m == pytest.approx(
        tuple(a + b for a, b in zip(fix(2).pos_enu_m, WRONG_VISION_POS_OFFSET_M))
    )
    assert wrong.vel_enu_mps == pytest.approx(
        tuple(a + b for a, b in zip(fix(2).vel_enu_mps, WRONG_VISION_VEL_OFFSET_MPS))
    )
    (garbage,) = injector((VIO, FailureType.GARBAGE), seed=2).filter_vision(fix(2))
    assert all(abs(x) <= VISION_GARBAGE_POS_M for x in garbage.pos_enu_m)
    assert garbage.pos_enu_m != fix(2).pos_enu_m
    for kept in ("time_usec", "pos_variance_m2", "vel_variance_m2ps2", "quality"):
        assert getattr(garbage, kept) == getattr(fix(2), kept), kept
        assert getattr(wrong, kept) == getattr(fix(2), kept), kept


def test_vision_slow_delivers_one_fix_in_the_divisor() -> None:
    fi = injector((VIO, FailureType.SLOW))
    delivered = [k for k in range(30) if fi.filter_vision(fix(k))]
    assert delivered == list(range(0, 30, SLOW_DIVISOR))
    assert fi.counts(VIO).dropped == 30 - len(delivered)


def test_vision_delayed_keeps_the_capture_stamp_and_releases_in_order() -> None:
    """Given DELAYED, a fix comes out with the first call at least DELAYED_S after its own
    arrival, unchanged (its stamp is still the capture time), and in order."""
    fi = injector((VIO, FailureType.DELAYED))
    delay_usec = round(DELAYED_S * 1e6)
    released: list[tuple[int, VioSample]] = []
    for k in range(30):
        arrival = k * VIO_PERIOD_USEC + 50_000  # 50 ms after capture
        for out in fi.filter_vision(fix(k), now_usec=arrival):
            released.append((arrival, out))
    assert [s for _, s in released] == [fix(k) for k in range(len(released))]
    for now, sample in released:
        late = now - (sample.time_usec + 50_000)
        assert delay_usec <= late < delay_usec + VIO_PERIOD_USEC, late
    assert len(released) == 30 - math.ceil(delay_usec / VIO_PERIOD_USEC)
    counts = fi.counts(VIO)
    assert (counts.held, counts.released) == (30, len(released))


def test_delayed_cleared_releases_what_it_held_and_changed_discards_it() -> None:
    fi = injector((VIO, FailureType.DELAYED))
    for k in range(2):
        assert fi.filter_vision(fix(k)) == ()
    fi.command(VIO, FailureType.OK, 0)
    assert fi.filter_vision(fix(2)) == (fix(0), fix(1), fix(2))
    fi.command(VIO, FailureType.DELAYED, 0)
    fi.filter_vision(fix(3))
    fi.command(VIO, FailureType.OFF, 0)
    assert fi.filter_vision(fix(4)) == ()
    assert fi.counts(VIO).discarded == 1


def test_delayed_queue_is_bounded() -> None:
    """A stream whose clock stands still (now_usec fixed) never releases: the queue keeps the
    newest HELD_MAX samples and counts the rest as discarded."""
    fi = injector((RANGE, FailureType.DELAYED))
    for k in range(HELD_MAX + 10):
        assert fi.filter_range(rng_sample(k), now_usec=0) == ()
    assert fi.counts(RANGE).discarded == 10
    fi.command(RANGE, FailureType.OK, 0)
    out = fi.filter_range(rng_sample(999))
    assert out[0] == rng_sample(10) and len(out) == HELD_MAX + 1


def test_intermittent_drops_at_the_stated_rate_reproducibly() -> None:
    n = 4000
    runs = []
    for _ in range(2):
        fi = injector((RANGE, FailureType.INTERMITTENT), seed=5)
        runs.append([bool(fi.filter_range(rng_sample(k))) for k in range(n)])
    assert runs[0] == runs[1]
    lost = n - sum(runs[0])
    sd = math.sqrt(n * INTERMITTENT_DROP * (1 - INTERMITTENT_DROP))
    assert abs(lost - n * INTERMITTENT_DROP) < 5 * sd, lost
    assert 0 < lost < n


def test_imu_intermittent_drops_whole_samples() -> None:
    fi = injector((ACCEL, FailureType.INTERMITTENT), seed=1)
    outs = [fi.filter_imu(imu(k)) for k in range(400)]
    kept = [o[0] for o in outs if o]
    assert 100 < len(kept) < 300
    assert all(o == imu(o.time_usec // 2500) for o in kept)  # a kept sample is untouched
    assert fi.counts(ACCEL).dropped == 400 - len(kept)
