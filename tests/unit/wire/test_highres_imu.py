"""HIGHRES_IMU on request: MAV_CMD_SET_MESSAGE_INTERVAL for message 105 (MAVSDK's
Telemetry.set_rate_imu) streams the IMU samples the FCU takes in, as PX4 does."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink2
from test_telemetry import _snapshot, _wire

from fcu.telemetry.messages import HIGHRES_IMU_ACCEL_GYRO_BITS, build
from fcu.telemetry.streams import StreamScheduler
from sim_bridge.sensors.imu import ImuSample

HIGHRES_IMU = mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU
SAMPLE = ImuSample(1_234_500, (0.25, -0.5, -3.711), (0.01, -0.02, 0.03))


def test_highres_imu_is_off_until_asked_for_then_streams_at_the_asked_rate() -> None:
    """Given the default streams, HIGHRES_IMU is never due; after SET_MESSAGE_INTERVAL 5000 us
    (MAVSDK's 200 Hz) it is due once per 5 ms, and -1 stops it again."""
    scheduler = StreamScheduler()
    due = [HIGHRES_IMU in scheduler.due(k * 0.001) for k in range(50)]
    assert not any(due)
    assert scheduler.set_interval(float(HIGHRES_IMU), 5000.0) == mavlink2.MAV_RESULT_ACCEPTED
    assert scheduler.interval_us(HIGHRES_IMU) == 5000
    due = [HIGHRES_IMU in scheduler.due(0.05 + k * 0.001) for k in range(100)]
    assert sum(due) == 20  # 100 ms at 200 Hz
    assert scheduler.set_interval(float(HIGHRES_IMU), -1.0) == mavlink2.MAV_RESULT_ACCEPTED
    assert not any(HIGHRES_IMU in scheduler.due(0.2 + k * 0.001) for k in range(50))


def test_highres_imu_carries_the_sample_in_body_frd_with_its_own_stamp() -> None:
    msg = _wire(build(HIGHRES_IMU, _snapshot(imu=SAMPLE, time_usec=2_000_000)))
    assert msg.time_usec == SAMPLE.time_usec  # the sample's time, not the snapshot's
    assert (msg.xacc, msg.yacc, msg.zacc) == tuple(map(_f32, SAMPLE.accel_frd_mps2))
    assert (msg.xgyro, msg.ygyro, msg.zgyro) == tuple(map(_f32, SAMPLE.gyro_frd_rad_s))
    assert msg.fields_updated == HIGHRES_IMU_ACCEL_GYRO_BITS == 0b111111  # no mag, no baro
    assert (msg.xmag, msg.abs_pressure, msg.id) == (0.0, 0.0, 0)


def test_highres_imu_before_the_first_sample_claims_nothing() -> None:
    msg = _wire(build(HIGHRES_IMU, _snapshot(imu=None, time_usec=7_000)))
    assert msg.fields_updated == 0 and msg.time_usec == 7_000
    assert (msg.xacc, msg.yacc, msg.zacc, msg.xgyro) == (0.0, 0.0, 0.0, 0.0)


def _f32(value: float) -> float:
    """``value`` as the float32 the wire carries."""
    return struct.unpack("<f", struct.pack("<f", value))[0]
