"""HIL message fields: round trips through real MAVLink 2 frames, known answers, conventions."""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.frames import (
    euler_enu_flu_to_ned_frd,
    euler_zyx_from_quat,
    quat_enu_flu_to_ned_frd,
    quat_from_euler_zyx,
    wrap_pi,
)
from sim_bridge.common.geodesy import JEZERO_HOME, LocalTangentPlane, to_degE7
from sim_bridge.common.rigid_body import (
    body_rates_flu_to_euler_rates,
    euler_rates_to_body_rates_flu,
)
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.dynamics import CoaxialPlant
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sensors.imu import ImuSample
from sim_bridge.wire import hil_codec
from sim_bridge.wire.hil_codec import (
    HilCodecError,
    actuator_controls_armed,
    actuator_controls_fields,
    actuator_controls_to_commands,
    hil_sensor_fields,
    hil_state_fields,
    odometry_fields,
    odometry_to_state,
)

VEHICLE = VehicleParams()
G = VEHICLE.gravity_mps2
LTP = LocalTangentPlane()
F32_EPS = 2.0**-24  # relative rounding of a float32 field (half an ulp)


def over_the_wire(message_class: type, fields: dict[str, Any]) -> Any:
    """``fields`` packed into one MAVLink 2 frame by the simulator (1, 25) and parsed back."""
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=25)
    frame = message_class(**fields).pack(sender)
    received = mavlink2.MAVLink(None).parse_buffer(frame)
    assert received is not None and len(received) == 1
    assert received[0].get_srcComponent() == 25
    return received[0]


def f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def random_states(seed: int, n: int) -> list[VehicleState]:
    """States within 500 m of home, 10 m/s, |roll|, |pitch| <= 1.2 rad, any yaw, 2 rad/s."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        pos = rng.uniform(-500.0, 500.0, 3)
        vel = rng.uniform(-10.0, 10.0, 3)
        euler = rng.uniform([-1.2, -1.2, -math.pi], [1.2, 1.2, math.pi])
        rates = rng.uniform(-2.0, 2.0, 3)
        states.append(
            VehicleState(
                float(rng.integers(0, 10**10)) * 1e-6,
                tuple(pos.tolist()),
                tuple(vel.tolist()),
                tuple(euler.tolist()),
                tuple(rates.tolist()),
            )
        )
    return states


def test_the_constants_are_those_of_common_xml() -> None:
    """The enum values the codec writes out equal pymavlink's, as do the array lengths."""
    m = mavlink2
    assert hil_codec.HIL_SENSOR_UPDATED_ACCEL == (
        m.HIL_SENSOR_UPDATED_XACC | m.HIL_SENSOR_UPDATED_YACC | m.HIL_SENSOR_UPDATED_ZACC
    )
    assert hil_codec.HIL_SENSOR_UPDATED_GYRO == (
        m.HIL_SENSOR_UPDATED_XGYRO | m.HIL_SENSOR_UPDATED_YGYRO | m.HIL_SENSOR_UPDATED_ZGYRO
    )
    assert hil_codec.HIL_SENSOR_UPDATED_BARO == (
        m.HIL_SENSOR_UPDATED_ABS_PRESSURE
        | m.HIL_SENSOR_UPDATED_PRESSURE_ALT
        | m.HIL_SENSOR_UPDATED_TEMPERATURE
    )
    assert hil_codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED == m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hil_codec.MAV_MODE_FLAG_SAFETY_ARMED == m.MAV_MODE_FLAG_SAFETY_ARMED
    assert hil_codec.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP == m.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    assert hil_codec.MAV_FRAME_LOCAL_NED == m.MAV_FRAME_LOCAL_NED
    assert hil_codec.MAV_FRAME_BODY_FRD == m.MAV_FRAME_BODY_FRD
    assert hil_codec.MAV_ESTIMATOR_TYPE_MOCAP == m.MAV_ESTIMATOR_TYPE_MOCAP
    controls = m.MAVLink_hil_actuator_controls_message
    assert controls.array_lengths[controls.ordered_fieldnames.index("controls")] == 16
    odometry = m.MAVLink_odometry_message
    assert odometry.array_lengths[odometry.ordered_fieldnames.index("pose_covariance")] == 21


def test_odometry_round_trip_recovers_the_state() -> None:
    """Given 300 random states, ODOMETRY -> MAVLink 2 frame -> parse -> odometry_to_state
    gives back the state within float32 precision.

    Each float field is rounded once to float32 (relative 2^-24 = 6e-8). Positions up to
    500 m keep 500 x 2^-24 = 3e-5 m; the attitude comes through four quaternion components,
    about 1e-7 rad per angle; velocities (10 m/s) are rotated body -> world with that
    attitude, about 1e-6 m/s; Euler rates (2 rad/s) pass W^-1, whose 1/cos(theta) is at most
    2.8 at |pitch| <= 1.2 rad, about 1e-6 rad/s. The bounds are those figures with a margin
    of 2 to 5 (2,000 states gave at most 1.5e-5 m, 1.1e-6 m/s, 2e-7 rad and 7e-7 rad/s).
    """
    for state in random_states(21, 300):
        time_usec = round(state.time_s * 1e6)
        msg = over_the_wire(mavlink2.MAVLink_odometry_message, odometry_fields(state, time_usec))
        back = odometry_to_state(msg)
        assert back.time_s == time_usec * 1e-6
        assert back.pos_enu_m == pytest.approx(state.pos_enu_m, abs=6e-5)
        assert back.vel_enu_mps == pytest.approx(state.vel_enu_mps, abs=5e-6)
        angle_err = [wrap_pi(a - b) for a, b in zip(back.euler_rad, state.euler_rad)]
        assert angle_err == pytest.approx([0.0] * 3, abs=5e-7)
        assert back.euler_rate_rad_s == pytest.approx(state.euler_rate_rad_s, abs=5e-6)


def test_body_rates_to_euler_rates_inverts_w() -> None:
    """Given random attitudes away from gimbal lock, W^-1 (W eta_dot) = eta_dot to 1e-12."""
    for state in random_states(13, 300):
        omega = euler_rates_to_body_rates_flu(state.euler_rad, state.euler_rate_rad_s)
        back = body_rates_flu_to_euler_rates(state.euler_rad, omega)
        assert back == pytest.approx(state.euler_rate_rad_s, abs=1e-12)


def test_odometry_fields_follow_the_spec() -> None:
    """Pose in LOCAL_NED (m), twist in BODY_FRD, unknown covariances (NaN first element),
    reset counter 0, estimator MOCAP; a level vehicle flying north at heading north has
    body velocity (v, 0, 0)."""
    state = VehicleState(0.0, (1.0, 2.0, 3.0), (0.0, 4.0, 0.0), (0.0, 0.0, math.pi / 2), (0, 0, 0))
    msg = over_the_wire(mavlink2.MAVLink_odometry_message, odometry_fields(state, 7))
    assert (msg.frame_id, msg.child_frame_id) == (
        mavlink2.MAV_FRAME_LOCAL_NED,
        mavlink2.MAV_FRAME_BODY_FRD,
    )
    assert (msg.x, msg.y, msg.z) == (2.0, 1.0, -3.0)
    assert (msg.vx, msg.vy, msg.vz) == pytest.approx((4.0, 0.0, 0.0), abs=1e-6)
    assert math.isnan(msg.pose_covariance[0]) and math.isnan(msg.velocity_covariance[0])
    assert msg.reset_counter == 0
    assert msg.estimator_type == mavlink2.MAV_ESTIMATOR_TYPE_MOCAP


def test_odometry_in_other_frames_is_refused() -> None:
    fields = odometry_fields(VehicleState.hover((0.0, 0.0, 1.0)), 0)
    with pytest.raises(HilCodecError, match="LOCAL_NED"):
        odometry_to_state({**fields, "child_frame_id": mavlink2.MAV_FRAME_LOCAL_NED})
    with pytest.raises(HilCodecError, match="quaternion"):
        odometry_to_state({**fields, "q": [0.0, 0.0, 0.0, 0.0]})


@pytest.mark.parametrize(
    ("yaw_enu", "q_expected"),
    [
        (math.pi / 2, (1.0, 0.0, 0.0, 0.0)),  # nose north: NED yaw 0, the null rotation
        (0.0, (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))),  # nose east: NED yaw +90 deg
        (math.pi, (math.sqrt(0.5), 0.0, 0.0, -math.sqrt(0.5))),  # nose west: NED yaw -90 deg
    ],
)
def test_level_hover_quaternion_known_answers(yaw_enu: float, q_expected: tuple) -> None:
    """Given level hover with ENU yaw psi, HIL_STATE_QUATERNION carries q_NED_FRD of NED yaw
    pi/2 - psi, with the sign frames.py gives (w >= 0 here)."""
    state = VehicleState.hover((0.0, 0.0, 10.0), yaw_enu)
    fields = hil_state_fields(state, (0.0, 0.0, 0.0), LTP, 0, gravity_mps2=G)
    assert fields["attitude_quaternion"] == pytest.approx(q_expected, abs=1e-12)
    msg = over_the_wire(mavlink2.MAVLink_hil_state_quaternion_message, fields)
    assert msg.attitude_quaternion == pytest.approx(list(q_expected), abs=1e-7)


def test_quaternion_sign_and_angles_match_frames() -> None:
    """Given random attitudes, the wire quaternion is frames.quat_enu_flu_to_ned_frd of the
    ENU/FLU quaternion component for component (no sign flip) and decodes to the NED/FRD
    Euler angles of frames.euler_enu_flu_to_ned_frd."""
    for state in random_states(8, 100):
        fields = hil_state_fields(state, (0.0, 0.0, 0.0), LTP, 0, gravity_mps2=G)
        q_wire = fields["attitude_quaternion"]
        expected = quat_enu_flu_to_ned_frd(quat_from_euler_zyx(*state.euler_rad))
        assert q_wire == expected
        assert odometry_fields(state, 0)["q"] == q_wire
        angles = euler_zyx_from_quat(q_wire)
        ned = euler_enu_flu_to_ned_frd(state.euler_rad)
        assert [wrap_pi(a - b) for a, b in zip(angles, ned)] == pytest.approx([0] * 3, abs=1e-9)


def test_hil_state_known_answers() -> None:
    """Given a level vehicle at home moving (1, 2, -0.5) m/s ENU at rest in acceleration, in a
    1 m/s east wind, HIL_STATE_QUATERNION reads: home lat/lon, alt 0, NED velocity (200, 100,
    50) cm/s, true airspeed |(0, 2, -0.5)| = 206 cm/s, indicated airspeed TAS sqrt(rho/1.225),
    and the accelerometer's -g_m in mG of Earth gravity (-378 mG)."""
    state = VehicleState(0.0, (0.0, 0.0, 0.0), (1.0, 2.0, -0.5), (0.0, 0.0, 0.3), (0, 0, 0.2))
    fields = hil_state_fields(
        state,
        (0.0, 0.0, 0.0),
        LTP,
        1_000_000,
        gravity_mps2=G,
        wind_enu_mps=(1.0, 0.0, 0.0),
        air_density_kgpm3=VEHICLE.air_density_kgpm3,
    )
    msg = over_the_wire(mavlink2.MAVLink_hil_state_quaternion_message, fields)
    assert msg.time_usec == 1_000_000
    assert msg.lat == to_degE7(JEZERO_HOME.lat_deg, kind="lat")
    assert msg.lon == to_degE7(JEZERO_HOME.lon_deg, kind="lon")
    assert msg.alt == 0
    assert (msg.vx, msg.vy, msg.vz) == (200, 100, 50)
    tas = math.hypot(2.0, 0.5)
    assert msg.true_airspeed == round(100 * tas)
    assert msg.ind_airspeed == round(100 * tas * math.sqrt(VEHICLE.air_density_kgpm3 / 1.225))
    assert (msg.xacc, msg.yacc, msg.zacc) == (0, 0, round(-G / 9.80665 * 1000))
    assert msg.zacc == -378
    # yaw rate 0.2 rad/s counter-clockwise seen from above is -0.2 rad/s about FRD z (down)
    assert (msg.rollspeed, msg.pitchspeed, msg.yawspeed) == pytest.approx((0, 0, -0.2))


def test_hil_state_saturates_integer_fields_instead_of_failing() -> None:
    """Given a touchdown spike of 500 m/s^2 (51,000 mG), the acceleration field saturates at
    the int16 limit and the message still packs."""
    state = VehicleState.hover((0.0, 0.0, 0.0))
    fields = hil_state_fields(state, (0.0, 0.0, 500.0), LTP, 0, gravity_mps2=G)
    assert fields["zacc"] == -32767
    assert over_the_wire(mavlink2.MAVLink_hil_state_quaternion_message, fields).zacc == -32767


def test_hil_sensor_round_trip_and_flags() -> None:
    """Given an IMU sample, HIL_SENSOR carries it in FRD (float32), sensor id 0, accel and
    gyro bits set, magnetometer bits clear; with an altitude, the barometer bits are set and
    the pressure follows p0 exp(-h / H): at h = H it is p0 / e."""
    sample = ImuSample(2500, (0.1, -0.2, -3.7), (0.01, 0.02, -0.03))
    msg = over_the_wire(mavlink2.MAVLink_hil_sensor_message, hil_sensor_fields(sample))
    assert msg.time_usec == 2500 and msg.id == 0
    assert (msg.xacc, msg.yacc, msg.zacc) == tuple(f32(v) for v in sample.accel_frd_mps2)
    assert (msg.xgyro, msg.ygyro, msg.zgyro) == tuple(f32(v) for v in sample.gyro_frd_rad_s)
    assert msg.fields_updated == 0b111111
    assert msg.abs_pressure == 0.0
    h = hil_codec.MARS_SCALE_HEIGHT_M
    baro = over_the_wire(mavlink2.MAVLink_hil_sensor_message, hil_sensor_fields(sample, alt_m=h))
    assert baro.fields_updated == 0b111111 | 0b1101000000000
    assert baro.abs_pressure == pytest.approx(hil_codec.MARS_DATUM_PRESSURE_HPA / math.e)
    assert baro.pressure_alt == pytest.approx(h)
    at_datum = hil_sensor_fields(sample, alt_m=0.0)
    assert at_datum["abs_pressure"] == pytest.approx(6.105)


def test_actuator_controls_round_trip() -> None:
    """Given random float32-representable commands, HIL_ACTUATOR_CONTROLS carries them in
    controls[0..3] and they come back exactly; armed mode 129 and the lockstep flag."""
    rng = np.random.default_rng(2)
    for k in range(200):
        values = rng.uniform([0.0, 0.0, -1.0, -1.0], [1.0, 1.0, 1.0, 1.0]).astype(np.float32)
        commands = ActuatorCommands(*(float(v) for v in values))
        fields = actuator_controls_fields(commands, k * 2500, armed=True)
        msg = over_the_wire(mavlink2.MAVLink_hil_actuator_controls_message, fields)
        assert actuator_controls_to_commands(msg) == commands
        assert msg.controls[4:] == [0.0] * 12
        assert msg.time_usec == k * 2500
        assert msg.mode == 129 and actuator_controls_armed(msg)
        assert msg.flags == mavlink2.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    assert actuator_controls_to_commands(fields) == commands


def test_disarmed_controls_are_all_zero() -> None:
    """Given any commands while disarmed, all 16 controls are 0 and only CUSTOM_MODE_ENABLED
    is set (as PX4 sends them); without lockstep the flags are 0."""
    fields = actuator_controls_fields(ActuatorCommands(0.6, 0.6, 0.2, -0.1), 0, armed=False)
    msg = over_the_wire(mavlink2.MAVLink_hil_actuator_controls_message, fields)
    assert msg.controls == [0.0] * 16
    assert msg.mode == mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not actuator_controls_armed(msg)
    unlocked = actuator_controls_fields(ActuatorCommands.idle(), 0, armed=True, lockstep=False)
    assert unlocked["flags"] == 0


def test_non_finite_controls_pass_through_to_the_plant_which_counts_them() -> None:
    """Given a NaN and an infinity on the wire, the decoded commands keep them, and the plant
    rejects the step (holds the last valid command) and counts it."""
    bad = ActuatorCommands(math.nan, 0.5, math.inf, 0.0)
    msg = over_the_wire(
        mavlink2.MAVLink_hil_actuator_controls_message,
        actuator_controls_fields(bad, 0, armed=True),
    )
    decoded = actuator_controls_to_commands(msg)
    assert math.isnan(decoded.upper_rotor) and decoded.cyclic_roll_frd == math.inf
    plant = CoaxialPlant(VEHICLE, VehicleState.hover((0.0, 0.0, 2.0)))
    state = plant.step(decoded, (0.0, 0.0, 0.0), 1.0 / 400.0)
    assert plant.rejected_commands == 1
    assert all(math.isfinite(v) for v in state.to_vector())
