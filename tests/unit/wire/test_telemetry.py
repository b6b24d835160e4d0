"""Telemetry content and stream scheduling, against known answers and through pymavlink.

Every builder's fields construct the pymavlink message, which is packed with one MAVLink
instance and parsed back by a fresh one, so field names, types, array lengths and ranges are
checked by the real codec; the decoded values are compared with hand-computed answers.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.guidance.reference import FlatReference
from fcu.mission.flight_modes import FlightMode
from fcu.telemetry.messages import (
    BUILDERS,
    SENSOR_IMU_BITS,
    SENSOR_NAV_BIT,
    SENSOR_PREARM_BIT,
    SENSORS_PRESENT,
    TYPE_MASK_IGNORE_ALL,
    OutgoingMessage,
    TelemetrySnapshot,
    build,
    build_message,
    builder,
    cyclic_pwm_us,
    heading_cdeg,
    rotor_pwm_us,
)
from fcu.telemetry.streams import (
    DEFAULT_INTERVALS_US,
    MIN_INTERVAL_US,
    StreamScheduler,
)
from sim_bridge.common.geodesy import MARS_RADIUS_M, GeoPoint, LocalTangentPlane, to_degE7
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.wire.telemetry_names import FESO_DEBUG_NAME

# Tolerances. Float fields travel as float32: 24-bit mantissa, relative error <= 6e-8, so
# 1e-6 absolute covers values up to ~10 (angles, rates, metres of the test cases).
F32_TOL = 1e-6
# Integer fields are rounded once from exact values, so they must match to the unit except
# where the sphere computation itself rounds (noted at the use).

HOME = GeoPoint(lat_deg=18.4447, lon_deg=77.4508, alt_m=-2_500.0)  # Jezero floor is below datum
LTP = LocalTangentPlane(HOME)

ID = mavlink2  # message-id constants, e.g. ID.MAVLINK_MSG_ID_ATTITUDE


def _nav(
    pos_enu_m: Vec3 = (3.0, 4.0, 5.0),
    vel_enu_mps: Vec3 = (1.0, 0.0, 0.0),
    euler_rad: Vec3 = (0.0, 0.0, 0.0),
    euler_rate_rad_s: Vec3 = (0.0, 0.0, 0.0),
) -> VehicleState:
    return VehicleState(12.5, pos_enu_m, vel_enu_mps, euler_rad, euler_rate_rad_s)


def _snapshot(**changes) -> TelemetrySnapshot:
    """A flying vehicle at ENU (3, 4, 5) m going east at 1 m/s, yaw_enu 0 (facing east)."""
    values = {
        "time_usec": 12_500_000,
        "nav": _nav(),
        "reference": None,
        "ltp": LTP,
        "armed": True,
        "mode": FlightMode.MISSION,
        "landed_state": mavlink2.MAV_LANDED_STATE_IN_AIR,
        "system_status": mavlink2.MAV_STATE_ACTIVE,
        "actuators": ActuatorCommands(0.5, 0.6, -0.25, 1.0),
        "disturbance_acc_enu_mps2": (0.1, -0.2, 0.3),
        "nav_ok": True,
        "imu_ok": True,
        "sim_link_ok": True,
        "arming_checks_ok": True,
        "stalls": 0,
    }
    values.update(changes)
    return TelemetrySnapshot(**values)


def _wire(message: OutgoingMessage):
    """Construct, pack (sysid 1, compid 1) and parse back with a fresh codec."""
    name, fields = message
    cls = getattr(mavlink2, f"MAVLink_{name.lower()}_message")
    buffer = cls(**fields).pack(mavlink2.MAVLink(None, 1, 1))
    decoded = mavlink2.MAVLink(None).parse_buffer(buffer)
    assert decoded is not None and len(decoded) == 1, f"{name}: parsed {decoded!r}"
    msg = decoded[0]
    assert msg.get_type() == name
    assert msg.get_msgId() == cls.id
    return msg


def _build_wire(message_id: int, snapshot: TelemetrySnapshot | None = None):
    return _wire(build(message_id, snapshot or _snapshot()))


def _close(actual, expected, tol: float = F32_TOL) -> None:
    assert len(actual) == len(expected)
    for a, e in zip(actual, expected):
        assert math.isclose(a, e, abs_tol=tol), f"{list(actual)} != {list(expected)} (tol {tol})"


# ---- every builder --------------------------------------------------------------------------


@pytest.mark.parametrize("message_id", sorted(BUILDERS))
@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"reference": FlatReference.hold((1.0, 2.0, 3.0), 0.5), "disturbance_acc_enu_mps2": None},
        {"armed": False, "nav_ok": False, "imu_ok": False, "sim_link_ok": False, "stalls": 10**6},
        {"time_usec": 2**40 + 123_456},  # beyond the uint32 range of time_boot_ms
    ],
    ids=["flying", "reference-no-observer", "all-failed", "late-clock"],
)
def test_every_builder_packs_and_parses(message_id, changes):
    """Given any snapshot, when any builder runs, then pymavlink packs and decodes its output
    under the builder's message id."""
    msg = _build_wire(message_id, _snapshot(**changes))
    assert msg.get_msgId() == message_id


# A diverged estimate: 3,000 km up (relative_alt in mm is beyond int32), moving at 1e40 m/s
# (beyond float32), as a filter that ran away after a rollover reported before the FCU died
# packing GLOBAL_POSITION_INT.
ABSURD_NAV = _nav(pos_enu_m=(5e6, -5e6, 3e9), vel_enu_mps=(1e40, -1e40, 1e40))


@pytest.mark.parametrize("message_id", sorted(BUILDERS))
def test_an_absurd_state_is_saturated_on_the_wire_not_fatal(message_id):
    msg = build_message(message_id, _snapshot(nav=ABSURD_NAV))
    buffer = msg.pack(mavlink2.MAVLink(None, 1, 1))
    decoded = mavlink2.MAVLink(None).parse_buffer(buffer)
    assert decoded is not None and decoded[0].get_msgId() == message_id
    if message_id == ID.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        assert decoded[0].relative_alt == 2**31 - 1 and decoded[0].alt == 2**31 - 1
    if message_id == ID.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        assert decoded[0].vx == -math.inf and decoded[0].vy == math.inf  # NED: north, east


def test_the_stream_table_and_the_builders_cover_the_same_messages():
    assert set(DEFAULT_INTERVALS_US) == set(BUILDERS)


def test_unknown_message_id_has_no_builder():
    with pytest.raises(KeyError, match="message id 0"):
        builder(mavlink2.MAVLINK_MSG_ID_HEARTBEAT)


def test_time_boot_ms_is_the_fcu_clock_wrapped_to_uint32():
    assert _snapshot(time_usec=12_345_678).time_boot_ms == 12_345
    assert _snapshot(time_usec=(2**32 + 7) * 1000 + 999).time_boot_ms == 7


@pytest.mark.parametrize("bad", [{"time_usec": -1}, {"time_usec": 1.5}, {"stalls": -1}])
def test_snapshot_rejects_impossible_values(bad):
    with pytest.raises(ValueError):
        _snapshot(**bad)


# ---- attitude and local position ------------------------------------------------------------


def test_local_position_ned_swaps_east_north_and_flips_up():
    """Given ENU (3, 4, 5) m moving east at 1 m/s, then NED x=4, y=3, z=-5 and vy=1."""
    msg = _build_wire(ID.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    _close((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz), (4.0, 3.0, -5.0, 0.0, 1.0, 0.0))
    assert msg.time_boot_ms == 12_500


def test_attitude_facing_east_has_ned_yaw_of_a_quarter_turn():
    msg = _build_wire(ID.MAVLINK_MSG_ID_ATTITUDE)
    _close((msg.roll, msg.pitch, msg.yaw), (0.0, 0.0, math.pi / 2))


def test_attitude_negates_pitch_and_maps_the_body_rates_to_frd():
    """Given nose down 0.1 rad (ENU/FLU positive pitch) and a pure yaw rate of 0.3 rad/s
    counter-clockwise at zero roll, then NED pitch = -0.1 and the FRD rates are
    (-sin(theta) psi_dot, 0, -cos(theta) psi_dot): down-axis rate negative for CCW."""
    theta, psi_dot = 0.1, 0.3
    nav = _nav(euler_rad=(0.0, theta, 0.2), euler_rate_rad_s=(0.0, 0.0, psi_dot))
    msg = _build_wire(ID.MAVLINK_MSG_ID_ATTITUDE, _snapshot(nav=nav))
    _close((msg.roll, msg.pitch, msg.yaw), (0.0, -theta, math.pi / 2 - 0.2))
    expected_rates = (-math.sin(theta) * psi_dot, 0.0, -math.cos(theta) * psi_dot)
    _close((msg.rollspeed, msg.pitchspeed, msg.yawspeed), expected_rates)


@pytest.mark.parametrize(
    "euler_rad",
    [(0.0, 0.0, 0.0), (0.2, -0.3, 2.5), (-0.4, 0.1, -3.0), (0.0, 0.0, math.pi / 2)],
)
def test_attitude_quaternion_matches_the_euler_angles_of_attitude(euler_rad):
    """Given any attitude, then ATTITUDE_QUATERNION is the rotation ATTITUDE's NED angles
    describe (built here independently from those angles), with w >= 0 and unit norm."""
    snapshot = _snapshot(nav=_nav(euler_rad=euler_rad, euler_rate_rad_s=(0.1, 0.2, 0.3)))
    att = _build_wire(ID.MAVLINK_MSG_ID_ATTITUDE, snapshot)
    quat = _build_wire(ID.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, snapshot)
    cr, sr = math.cos(att.roll / 2), math.sin(att.roll / 2)
    cp, sp = math.cos(att.pitch / 2), math.sin(att.pitch / 2)
    cy, sy = math.cos(att.yaw / 2), math.sin(att.yaw / 2)
    expected = [
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ]
    if expected[0] < 0:
        expected = [-c for c in expected]
    _close((quat.q1, quat.q2, quat.q3, quat.q4), expected)
    assert quat.q1 >= 0.0
    rates = (quat.rollspeed, quat.pitchspeed, quat.yawspeed)
    _close(rates, (att.rollspeed, att.pitchspeed, att.yawspeed))
    _close(quat.repr_offset_q, (1.0, 0.0, 0.0, 0.0))


def test_level_attitude_facing_north_is_the_identity_quaternion():
    snapshot = _snapshot(nav=_nav(euler_rad=(0.0, 0.0, math.pi / 2)))
    quat = _build_wire(ID.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, snapshot)
    _close((quat.q1, quat.q2, quat.q3, quat.q4), (1.0, 0.0, 0.0, 0.0))


# ---- global position and home ---------------------------------------------------------------


def test_global_position_at_home_is_home():
    nav = _nav(pos_enu_m=(0.0, 0.0, 0.0), vel_enu_mps=(0.0, 0.0, 0.0))
    msg = _build_wire(ID.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _snapshot(nav=nav))
    assert msg.lat == to_degE7(HOME.lat_deg, kind="lat") == 184_447_000
    assert msg.lon == to_degE7(HOME.lon_deg, kind="lon") == 774_508_000
    assert msg.alt == -2_500_000
    assert msg.relative_alt == 0


def test_global_position_above_home_and_heading_east():
    """Given 5 m above home moving east at 1 m/s facing east, then relative_alt 5000 mm,
    alt = home alt + 5000 mm, vx/vy/vz = (0, 100, 0) cm/s and hdg 9000 cdeg."""
    msg = _build_wire(
        ID.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _snapshot(nav=_nav(pos_enu_m=(0.0, 0.0, 5.0)))
    )
    assert (msg.lat, msg.lon) == (184_447_000, 774_508_000)
    assert msg.relative_alt == 5_000
    assert msg.alt == -2_500_000 + 5_000
    assert (msg.vx, msg.vy, msg.vz) == (0, 100, 0)
    assert msg.hdg == 9_000


def test_global_position_one_kilometre_north_on_the_sphere():
    """Given 1000 m north along the tangent plane, then the point is atan(1000 / r) further
    north on the sphere (r = home radius) and sqrt(r^2 + 1000^2) - r higher: the curvature
    drop of 0.1475 m shows in alt and relative_alt; longitude is unchanged."""
    r = MARS_RADIUS_M + HOME.alt_m
    nav = _nav(pos_enu_m=(0.0, 1000.0, 0.0), vel_enu_mps=(0.0, -2.0, -0.5))
    msg = _build_wire(ID.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _snapshot(nav=nav))
    expected_lat = HOME.lat_deg + math.degrees(math.atan2(1000.0, r))
    # one degE7 step is 5.9 mm on Mars; the ENU->geodetic path is exact to ~1e-9 m, so the
    # rounded value can only differ from ours by the final rounding: 1 unit
    assert abs(msg.lat - expected_lat * 1e7) <= 1
    assert msg.lon == 774_508_000
    rise_mm = (math.hypot(r, 1000.0) - r) * 1000
    assert abs(msg.relative_alt - rise_mm) <= 1
    assert msg.relative_alt == 148  # 147.5 mm, the d^2 / 2r drop of the sphere below the plane
    assert (msg.vx, msg.vy, msg.vz) == (-200, 0, 50)


@pytest.mark.parametrize(
    ("yaw_ned_rad", "cdeg"),
    [(0.0, 0), (math.pi / 2, 9000), (math.pi, 18000), (-math.pi / 2, 27000), (-1e-7, 0)],
)
def test_heading_is_centidegrees_from_north_in_0_to_35999(yaw_ned_rad, cdeg):
    assert heading_cdeg(yaw_ned_rad) == cdeg


def test_velocity_beyond_int16_cm_s_saturates():
    nav = _nav(vel_enu_mps=(400.0, -400.0, 0.0))
    msg = _build_wire(ID.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _snapshot(nav=nav))
    assert (msg.vx, msg.vy) == (-32_768, 32_767)


def test_home_position_is_home_with_a_zero_local_origin():
    msg = _build_wire(ID.MAVLINK_MSG_ID_HOME_POSITION)
    assert (msg.latitude, msg.longitude, msg.altitude) == (184_447_000, 774_508_000, -2_500_000)
    _close((msg.x, msg.y, msg.z), (0.0, 0.0, 0.0))
    _close(msg.q, (1.0, 0.0, 0.0, 0.0))
    _close((msg.approach_x, msg.approach_y, msg.approach_z), (0.0, 0.0, 0.0))
    assert msg.time_usec == 12_500_000


# ---- target -------------------------------------------------------------------------------


def test_home_position_follows_a_moved_home_in_the_launch_frame():
    """After DO_SET_HOME 10 m east, 20 m north (home is where returns go): HOME_POSITION
    gives the new home's lat/lon/alt and its place in the local frame, whose origin stays
    the launch point (NED x north 20, y east 10), as PX4 keeps its EKF origin."""
    moved = (10.0, 20.0, 0.0)
    msg = _build_wire(ID.MAVLINK_MSG_ID_HOME_POSITION, _snapshot(home_enu_m=moved))
    geo = LTP.to_geo(moved)
    assert (msg.latitude, msg.longitude) == (
        to_degE7(geo.lat_deg, kind="lat"),
        to_degE7(geo.lon_deg, kind="lon"),
    )
    assert msg.altitude == round(geo.alt_m * 1000)
    _close((msg.x, msg.y, msg.z), (20.0, 10.0, 0.0))


def test_position_target_from_the_reference_in_ned():
    ref = FlatReference(
        pos_enu_m=(1.0, 2.0, 3.0),
        vel_enu_mps=(0.5, -0.5, 0.25),
        acc_enu_mps2=(0.1, 0.2, -0.3),
        jerk_enu_mps3=(0.0, 0.0, 0.0),
        snap_enu_mps4=(0.0, 0.0, 0.0),
        yaw_rad=0.0,
        yaw_rate_rad_s=0.2,
        yaw_acc_rad_s2=0.0,
    )
    msg = _build_wire(ID.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, _snapshot(reference=ref))
    assert msg.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert msg.type_mask == 0
    _close((msg.x, msg.y, msg.z), (2.0, 1.0, -3.0))
    _close((msg.vx, msg.vy, msg.vz), (-0.5, 0.5, -0.25))
    _close((msg.afx, msg.afy, msg.afz), (0.2, 0.1, 0.3))
    # yaw_enu 0 (east) is 90 deg clockwise from north; CCW 0.2 rad/s is -0.2 rad/s clockwise
    _close((msg.yaw, msg.yaw_rate), (math.pi / 2, -0.2))


def test_position_target_without_reference_ignores_every_field():
    msg = _build_wire(ID.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)
    assert msg.type_mask == TYPE_MASK_IGNORE_ALL == 0b1101_1111_1111
    _close((msg.x, msg.y, msg.z), (4.0, 3.0, -5.0))


# ---- status ---------------------------------------------------------------------------------


def test_extended_sys_state_carries_the_landed_state():
    msg = _build_wire(ID.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
    assert msg.vtol_state == mavlink2.MAV_VTOL_STATE_UNDEFINED
    assert msg.landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR


def _mavsdk_health(msg) -> dict[str, bool]:
    """What MAVSDK derives from SYS_STATUS (mavlink-protocol.md §2.8)."""

    def present_enabled_healthy(bit: int) -> bool:
        return bool(
            msg.onboard_control_sensors_present
            & msg.onboard_control_sensors_enabled
            & msg.onboard_control_sensors_health
            & bit
        )

    return {
        "gyro": present_enabled_healthy(mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO),
        "accel": present_enabled_healthy(mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL),
        "mag": present_enabled_healthy(mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG),
        "position": present_enabled_healthy(mavlink2.MAV_SYS_STATUS_SENSOR_GPS),
        "armable": bool(msg.onboard_control_sensors_health & SENSOR_PREARM_BIT),
    }


def test_healthy_disarmed_vehicle_reports_all_ok_and_armable():
    msg = _build_wire(ID.MAVLINK_MSG_ID_SYS_STATUS, _snapshot(armed=False))
    assert all(_mavsdk_health(msg).values()), _mavsdk_health(msg)
    assert msg.onboard_control_sensors_present == SENSORS_PRESENT
    assert msg.onboard_control_sensors_health == SENSORS_PRESENT
    # controllers and motors are enabled only when armed
    assert msg.onboard_control_sensors_enabled == SENSOR_IMU_BITS | SENSOR_NAV_BIT | (
        SENSOR_PREARM_BIT
    )
    assert (msg.load, msg.voltage_battery, msg.current_battery) == (0, 65_535, -1)
    assert msg.battery_remaining == -1


def test_armed_vehicle_enables_every_present_bit():
    msg = _build_wire(ID.MAVLINK_MSG_ID_SYS_STATUS)
    assert msg.onboard_control_sensors_enabled == SENSORS_PRESENT


@pytest.mark.parametrize(
    ("failure", "unhealthy"),
    [
        ({"nav_ok": False}, {"position", "armable"}),
        ({"imu_ok": False}, {"gyro", "accel", "mag", "armable"}),
        ({"sim_link_ok": False}, {"armable"}),
        ({"arming_checks_ok": False}, {"armable"}),
    ],
)
def test_each_failure_clears_exactly_its_health_bits(failure, unhealthy):
    msg = _build_wire(ID.MAVLINK_MSG_ID_SYS_STATUS, _snapshot(armed=False, **failure))
    health = _mavsdk_health(msg)
    assert {name for name, ok in health.items() if not ok} == unhealthy


GEOFENCE_BIT = mavlink2.MAV_SYS_STATUS_GEOFENCE


def test_the_geofence_bit_is_present_with_a_fence_enabled_when_acted_on_healthy_inside():
    def bits(**fence):
        msg = _build_wire(ID.MAVLINK_MSG_ID_SYS_STATUS, _snapshot(**fence))
        return tuple(
            bool(field & GEOFENCE_BIT)
            for field in (
                msg.onboard_control_sensors_present,
                msg.onboard_control_sensors_enabled,
                msg.onboard_control_sensors_health,
            )
        )

    assert bits() == (False, False, False)  # no fence, no GF_MAX_* limit
    assert bits(geofence_present=True, geofence_enabled=True) == (True, True, True)
    inside_warn_only = bits(geofence_present=True)  # GF_ACTION 0
    assert inside_warn_only == (True, False, True)
    breached = bits(geofence_present=True, geofence_enabled=True, geofence_breached=True)
    assert breached == (True, True, False)


def test_lockstep_stalls_are_errors_count1_saturated_at_uint16():
    assert _build_wire(ID.MAVLINK_MSG_ID_SYS_STATUS, _snapshot(stalls=7)).errors_count1 == 7
    saturated = _build_wire(ID.MAVLINK_MSG_ID_SYS_STATUS, _snapshot(stalls=70_000))
    assert saturated.errors_count1 == 65_535


def test_system_time_has_no_unix_time_and_the_boot_time():
    msg = _build_wire(ID.MAVLINK_MSG_ID_SYSTEM_TIME)
    assert (msg.time_unix_usec, msg.time_boot_ms) == (0, 12_500)


# ---- actuators and observer -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "rotor", "cyclic"),
    [
        (-2.0, 1000, 1000),
        (-1.0, 1000, 1000),
        (0.0, 1000, 1500),
        (0.5, 1500, 1750),
        (1.0, 2000, 2000),
        (3.0, 2000, 2000),
        (math.nan, 0, 0),
    ],
)
def test_pwm_mapping(command, rotor, cyclic):
    assert rotor_pwm_us(command) == rotor
    assert cyclic_pwm_us(command) == cyclic


def test_servo_output_raw_maps_the_four_channels():
    msg = _build_wire(ID.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, _snapshot(time_usec=2**32 + 5))
    raw = (msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw)
    assert raw == (1500, 1600, 1375, 2000)
    assert (msg.servo5_raw, msg.servo8_raw, msg.port) == (0, 0, 0)
    assert msg.time_usec == 5  # uint32 µs wraps


def test_actuator_output_status_carries_the_normalised_commands():
    msg = _build_wire(ID.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS)
    assert msg.active == 0b1111
    _close(msg.actuator[:4], (0.5, 0.6, -0.25, 1.0))
    assert msg.time_usec == 12_500_000


def test_feso_estimate_is_sent_in_ned():
    msg = _build_wire(ID.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY)
    assert (msg.name, msg.array_id) == (FESO_DEBUG_NAME, 1) == ("FESO_DIST", 1)
    _close(msg.data[:3], (-0.2, 0.1, -0.3))
    assert msg.time_usec == 12_500_000


def test_missing_feso_estimate_is_nan():
    msg = _build_wire(ID.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, _snapshot(disturbance_acc_enu_mps2=None))
    assert all(math.isnan(v) for v in msg.data[:3])


# ---- scheduler ------------------------------------------------------------------------------

HZ_50_US = 20_000


def test_default_rates_follow_the_px4_gcs_link():
    """§1.2's 50 Hz extra streams, and the stated PX4-like rates for the rest."""
    expected_hz = {
        ID.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50,
        ID.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50,
        ID.MAVLINK_MSG_ID_ATTITUDE: 50,
        ID.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50,
        ID.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 50,
        ID.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 50,
        ID.MAVLINK_MSG_ID_SYS_STATUS: 1,
        ID.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1,
        ID.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        ID.MAVLINK_MSG_ID_SYSTEM_TIME: 1,
        ID.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY: 10,
        ID.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 10,
        ID.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 5,  # the estimator's health on the ground links
    }
    scheduler = StreamScheduler()
    assert {m: scheduler.interval_us(m) for m in expected_hz} == {
        m: round(1e6 / hz) for m, hz in expected_hz.items()
    }
    # HIGHRES_IMU is there on request only (SET_MESSAGE_INTERVAL), off until then
    assert scheduler.interval_us(ID.MAVLINK_MSG_ID_HIGHRES_IMU) == -1
    assert set(scheduler.message_ids) == set(expected_hz) | {ID.MAVLINK_MSG_ID_HIGHRES_IMU}


def test_unknown_message_is_unsupported_and_not_available():
    scheduler = StreamScheduler()
    heartbeat = ID.MAVLINK_MSG_ID_HEARTBEAT
    assert scheduler.set_interval(heartbeat, 1e6) == mavlink2.MAV_RESULT_UNSUPPORTED
    assert scheduler.set_interval(9999, 1e6) == mavlink2.MAV_RESULT_UNSUPPORTED
    assert scheduler.interval_us(heartbeat) == 0


def test_set_disable_and_restore_default():
    scheduler = StreamScheduler()
    msg = float(ID.MAVLINK_MSG_ID_ATTITUDE)  # COMMAND_LONG carries the id as a float
    assert scheduler.set_interval(msg, 100_000.0) == mavlink2.MAV_RESULT_ACCEPTED
    assert scheduler.interval_us(ID.MAVLINK_MSG_ID_ATTITUDE) == 100_000
    assert scheduler.set_interval(msg, -1.0) == mavlink2.MAV_RESULT_ACCEPTED
    assert scheduler.interval_us(ID.MAVLINK_MSG_ID_ATTITUDE) == -1
    assert ID.MAVLINK_MSG_ID_ATTITUDE not in scheduler.due(0.0)
    assert scheduler.set_interval(msg, 0.0) == mavlink2.MAV_RESULT_ACCEPTED
    assert scheduler.interval_us(ID.MAVLINK_MSG_ID_ATTITUDE) == HZ_50_US


@pytest.mark.parametrize("interval", [math.nan, math.inf, -math.inf, -2.0, -0.5, 2.0**31])
def test_invalid_intervals_are_denied_and_change_nothing(interval):
    scheduler = StreamScheduler()
    result = scheduler.set_interval(ID.MAVLINK_MSG_ID_ATTITUDE, interval)
    assert result == mavlink2.MAV_RESULT_DENIED
    assert scheduler.interval_us(ID.MAVLINK_MSG_ID_ATTITUDE) == HZ_50_US


@pytest.mark.parametrize("message_id", [math.nan, 30.5, -math.inf])
def test_non_integral_message_ids_are_denied(message_id):
    assert StreamScheduler().set_interval(message_id, 1e6) == mavlink2.MAV_RESULT_DENIED


@pytest.mark.parametrize(("requested", "used"), [(1.0, 2_500), (2_499.0, 2_500), (2_600.4, 2_600)])
def test_rates_above_400_hz_are_clamped(requested, used):
    scheduler = StreamScheduler()
    result = scheduler.set_interval(ID.MAVLINK_MSG_ID_ATTITUDE, requested)
    assert result == mavlink2.MAV_RESULT_ACCEPTED
    assert scheduler.interval_us(ID.MAVLINK_MSG_ID_ATTITUDE) == used >= MIN_INTERVAL_US


def _only(scheduler: StreamScheduler, keep: int) -> StreamScheduler:
    for message_id in scheduler.message_ids:
        if message_id != keep:
            scheduler.set_interval(message_id, -1)
    return scheduler


def test_everything_is_due_at_the_first_call():
    scheduler = StreamScheduler()
    enabled = tuple(m for m in scheduler.message_ids if scheduler.interval_us(m) > 0)
    assert scheduler.due(100.0) == enabled  # the on-request HIGHRES_IMU is not


def test_due_follows_the_interval_with_explicit_times():
    """Given 1 Hz SYS_STATUS alone, then it is due at 10.0, 11.0, 12.0 and not between."""
    scheduler = _only(StreamScheduler(), ID.MAVLINK_MSG_ID_SYS_STATUS)
    sys_status = (ID.MAVLINK_MSG_ID_SYS_STATUS,)
    assert scheduler.due(10.0) == sys_status
    assert scheduler.due(10.5) == ()
    assert scheduler.due(10.999_999) == ()
    assert scheduler.due(11.0) == sys_status
    # a late call keeps the phase: the next slot is still 12.0, not 12.3
    assert scheduler.due(11.3) == ()
    assert scheduler.due(12.0) == sys_status


def test_late_calls_keep_the_phase_so_the_average_rate_is_exact():
    """Given 50 Hz ATTITUDE polled every 7 ms for 10 s, then exactly 500 messages go out:
    schedule arithmetic is in integer µs, so no tolerance is needed."""
    scheduler = _only(StreamScheduler(), ID.MAVLINK_MSG_ID_ATTITUDE)
    sent = sum(len(scheduler.due(k * 0.007)) for k in range(round(10.0 / 0.007)))
    assert sent == 500


def test_no_burst_after_a_pause():
    """Given a 50 Hz stream and a 5 s pause (250 missed slots), then one message is due at
    the end of the pause and the next one a full interval later."""
    scheduler = _only(StreamScheduler(), ID.MAVLINK_MSG_ID_ATTITUDE)
    attitude = (ID.MAVLINK_MSG_ID_ATTITUDE,)
    assert scheduler.due(0.0) == attitude
    assert scheduler.due(5.0) == attitude
    assert scheduler.due(5.0) == ()
    assert scheduler.due(5.019) == ()
    assert scheduler.due(5.020) == attitude


def test_a_new_interval_takes_effect_at_the_next_call():
    scheduler = _only(StreamScheduler(), ID.MAVLINK_MSG_ID_HOME_POSITION)
    home = (ID.MAVLINK_MSG_ID_HOME_POSITION,)
    assert scheduler.due(0.0) == home
    assert scheduler.due(0.1) == ()
    scheduler.set_interval(ID.MAVLINK_MSG_ID_HOME_POSITION, 100_000)
    assert scheduler.due(0.1) == home
    assert scheduler.due(0.2) == home


@pytest.mark.parametrize("now_s", [math.nan, math.inf])
def test_due_rejects_a_non_finite_clock(now_s):
    with pytest.raises(ValueError, match="finite"):
        StreamScheduler().due(now_s)


def test_due_rejects_a_clock_going_backwards():
    scheduler = StreamScheduler()
    scheduler.due(5.0)
    with pytest.raises(ValueError, match="backwards"):
        scheduler.due(4.0)


def test_bad_default_table_is_refused():
    with pytest.raises(ValueError, match="default interval"):
        StreamScheduler({ID.MAVLINK_MSG_ID_ATTITUDE: 100})
