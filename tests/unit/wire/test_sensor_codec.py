"""DISTANCE_SENSOR and the VIO's ODOMETRY: our fields through pymavlink's packer and back."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.sensors.rangefinder import RangeSample
from sim_bridge.sensors.vio import VioFrame, VioSample
from sim_bridge.wire import hil_codec


def through_pymavlink(msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=25)
    frame = msg.pack(mav)
    return mavlink2.MAVLink(None).parse_char(frame)


def test_the_constants_are_common_xmls() -> None:
    assert hil_codec.MAV_SENSOR_ROTATION_PITCH_270 == mavlink2.MAV_SENSOR_ROTATION_PITCH_270
    assert hil_codec.MAV_DISTANCE_SENSOR_LASER == mavlink2.MAV_DISTANCE_SENSOR_LASER
    assert hil_codec.MAV_ESTIMATOR_TYPE_VIO == mavlink2.MAV_ESTIMATOR_TYPE_VIO
    assert hil_codec.MAV_FRAME_LOCAL_FRD == mavlink2.MAV_FRAME_LOCAL_FRD


@pytest.mark.parametrize("distance", [12.34, None])
def test_distance_sensor_round_trip(distance: float | None) -> None:
    sample = RangeSample(1_234_567, distance, 0.025**2, 100 if distance else 1)
    fields = hil_codec.distance_sensor_fields(sample, min_range_m=0.05, max_range_m=40.0)
    msg = through_pymavlink(mavlink2.MAVLink_distance_sensor_message(**fields))
    assert msg.time_boot_ms == 1234 and msg.orientation == 25 and msg.type == 0
    assert (msg.min_distance, msg.max_distance) == (5, 4000)
    assert msg.covariance == 6  # 6.25 cm^2 rounded
    if distance is None:
        assert msg.current_distance == 4001 and msg.signal_quality == 1
        assert hil_codec.distance_sensor_to_m(msg) is None
    else:
        assert msg.current_distance == 1234 and msg.signal_quality == 100
        assert hil_codec.distance_sensor_to_m(msg) == pytest.approx(12.34)


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5])
def test_vio_odometry_round_trip(heading: float) -> None:
    """Position, velocity and attitude come back within float32 rounding (1e-5 relative)."""
    sample = VioSample(
        time_usec=5_000_000,
        pos_enu_m=(3.0, -4.0, 10.0),
        vel_enu_mps=(1.0, 2.0, -0.5),
        euler_rad=(0.1, -0.2, 2.0),
        euler_rate_rad_s=(0.0, 0.0, 0.0),
        pos_variance_m2=0.01,
        vel_variance_m2ps2=0.0009,
        yaw_variance_rad2=1e-4,
        quality=80,
        reset_counter=3,
    )
    frame = VioFrame(heading)
    fields = hil_codec.vio_odometry_fields(sample, frame)
    msg = through_pymavlink(mavlink2.MAVLink_odometry_message(**fields))
    assert hil_codec.is_vio_odometry(msg)
    assert (msg.frame_id, msg.child_frame_id) == (20, 12)
    assert (msg.time_usec, msg.quality, msg.reset_counter) == (5_000_000, 80, 3)
    assert msg.pose_covariance[0] == msg.pose_covariance[6] == msg.pose_covariance[11]
    assert msg.pose_covariance[0] == pytest.approx(0.01)
    assert msg.pose_covariance[20] == pytest.approx(1e-4)
    assert msg.velocity_covariance[0] == pytest.approx(0.0009)
    pos, vel, euler = hil_codec.vio_odometry_to_enu(msg, frame)
    assert pos == pytest.approx(sample.pos_enu_m, rel=1e-5, abs=1e-5)
    assert vel == pytest.approx(sample.vel_enu_mps, rel=1e-5, abs=1e-5)
    assert euler == pytest.approx(sample.euler_rad, abs=1e-5)
    # the frame's forward axis is the heading on the pad: a point ahead of it reads x > 0
    ahead = (10.0 * math.cos(heading), 10.0 * math.sin(heading), 0.0)
    f = hil_codec.vio_odometry_fields(
        VioSample(0, ahead, (0.0,) * 3, (0.0, 0.0, heading), (0.0,) * 3, 0, 0, 0, 100, 0), frame
    )
    assert (f["x"], f["y"]) == pytest.approx((10.0, 0.0), abs=1e-9)
    assert f["q"] == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-9)


def test_the_navigation_odometry_is_not_vio() -> None:
    from sim_bridge.common.state import VehicleState

    fields = hil_codec.odometry_fields(VehicleState.hover((0.0, 0.0, 1.0), 0.0), 0)
    assert not hil_codec.is_vio_odometry(fields)
