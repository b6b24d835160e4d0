"""Telemetry content: what the FCU tells a ground station, one builder per MAVLink message.

Every builder is a pure function of one :class:`TelemetrySnapshot` and returns an
:class:`OutgoingMessage` ``(name, fields)``: ``name`` is the MAVLink message name (as pymavlink's
``msg.get_type()`` spells it) and ``fields`` the keyword arguments of pymavlink's constructor,
so the MAVLink process builds the message with
``getattr(common, f"MAVLink_{name.lower()}_message")(**fields)``. Nothing here sends anything.

Frames: the snapshot is in the cores' frames (world ENU, body FLU, yaw from east); the messages
are NED/FRD, converted only through :mod:`sim_bridge.common.frames`. Geodetic positions are on the
Mars sphere through the snapshot's :class:`LocalTangentPlane`.

Time: ``time_boot_ms`` fields are the simulated FCU clock ``time_usec // 1000``, wrapped to
uint32 (every 49.7 days) as the field width requires; ``SERVO_OUTPUT_RAW.time_usec`` is a
uint32 as well and wraps every 71.6 minutes.

The nav state is expected to be finite; a non-finite position makes ``GLOBAL_POSITION_INT``
raise ValueError (degE7 cannot carry it) instead of sending a wrong fix.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from fcu.estimation.health import EstimatorFlags, EstimatorStatus
from fcu.guidance.reference import FlatReference
from fcu.mission.flight_modes import FlightMode
from sim_bridge.common.frames import (
    enu_to_ned,
    euler_enu_flu_to_ned_frd,
    euler_rates_to_body_rates_flu,
    quat_enu_flu_to_ned_frd,
    quat_from_euler_zyx,
    rates_flu_to_frd,
)
from sim_bridge.common.geodesy import LocalTangentPlane, to_degE7
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.sensors.imu import ImuSample
from sim_bridge.wire.telemetry_names import (
    FESO_DEBUG_ARRAY_ID,
    FESO_DEBUG_NAME,
    TYPE_MASK_ALL_VALID,
)

_UINT16_MAX = 0xFFFF
_UINT32_MASK = 0xFFFF_FFFF
_INT16_MIN, _INT16_MAX = -0x8000, 0x7FFF
_MM_PER_M = 1000
_CM_PER_M = 100
_CDEG_PER_TURN = 36000
_IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)
_ZERO3 = (0.0, 0.0, 0.0)

# PWM of SERVO_OUTPUT_RAW (µs): the usual 1000..2000 µs servo range; 0 = no valid output.
PWM_MIN_US = 1000
PWM_MAX_US = 2000
PWM_INVALID_US = 0

ACTUATOR_COUNT = 4  # upper rotor, lower rotor, cyclic roll, cyclic pitch (ARCHITECTURE.md)
_ACTUATOR_OUTPUT_SLOTS = 32  # ACTUATOR_OUTPUT_STATUS.actuator[32]

# DEBUG_FLOAT_ARRAY carrying the FESO disturbance estimate (m/s^2, NED) in data[0..2].
_DEBUG_FLOAT_SLOTS = 58  # DEBUG_FLOAT_ARRAY.data[58]; unused slots are 0 (trimmed on the wire)


@dataclass(frozen=True, slots=True)
class TelemetrySnapshot:
    """What the FCU knows at one instant of its (simulated) clock.

    ``nav`` is the state the controller flies on (world ENU, body FLU), not ground truth.
    ``reference`` is None when no trajectory is active. ``disturbance_acc_enu_mps2`` is the
    observer's lumped-disturbance estimate, None for a controller without an observer.
    ``landed_state`` is a MAV_LANDED_STATE and ``system_status`` a MAV_STATE value.
    ``nav_ok``, ``imu_ok`` and ``sim_link_ok`` say whether navigation, the inertial sensor
    stream and the lockstep link to the simulator are currently healthy; ``arming_checks_ok``
    collects every other pre-arm condition the FCU checks. ``stalls`` counts lockstep stalls
    since boot. ``comm_errors`` counts the frames the ground links refused since boot (failed
    to parse: bad CRC, truncated, garbage; or refused by policy: signing) and ``comm_received``
    the messages they accepted.
    """

    time_usec: int
    nav: VehicleState
    reference: FlatReference | None
    ltp: LocalTangentPlane
    armed: bool
    mode: FlightMode
    landed_state: int
    system_status: int
    actuators: ActuatorCommands
    disturbance_acc_enu_mps2: Vec3 | None
    nav_ok: bool
    imu_ok: bool
    sim_link_ok: bool
    arming_checks_ok: bool
    stalls: int
    comm_errors: int = 0
    comm_received: int = 0
    # the onboard estimator's health (--nav ekf); None: the simulator's solution is flown
    estimator: EstimatorStatus | None = None
    # the last IMU sample the FCU took in (body FRD), None before the first one
    imu: ImuSample | None = None
    # home, where returns go (world ENU): the launch point until a DO_SET_HOME moves it
    home_enu_m: Vec3 = _ZERO3
    # the geofence: something to check (a fence uploaded or a GF_MAX_* limit), acted on
    # (GF_ACTION not 0), and the vehicle outside it now
    geofence_present: bool = False
    geofence_enabled: bool = False
    geofence_breached: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.time_usec, bool) or not isinstance(self.time_usec, int):
            raise ValueError(f"time_usec must be an int, got {self.time_usec!r}")
        if self.time_usec < 0:
            raise ValueError(f"time_usec must be >= 0, got {self.time_usec}")
        if self.stalls < 0:
            raise ValueError(f"stalls must be >= 0, got {self.stalls}")
        if self.comm_errors < 0 or self.comm_received < 0:
            raise ValueError(
                f"comm counts must be >= 0, got {self.comm_errors} errors,"
                f" {self.comm_received} received"
            )

    @property
    def time_boot_ms(self) -> int:
        """Milliseconds of FCU clock, wrapped to uint32 like every ``time_boot_ms`` field."""
        return (self.time_usec // 1000) & _UINT32_MASK

    @property
    def armable(self) -> bool:
        """Pre-arm checks pass: the MAV_SYS_STATUS_PREARM_CHECK health bit."""
        return self.nav_ok and self.imu_ok and self.sim_link_ok and self.arming_checks_ok


class OutgoingMessage(NamedTuple):
    """One message to send: MAVLink name and the pymavlink constructor's keyword arguments."""

    name: str
    fields: dict[str, Any]


Builder = Callable[[TelemetrySnapshot], OutgoingMessage]


# ---- helpers ------------------------------------------------------------------------------


def _int_clamped(value: float, low: int, high: int) -> int:
    """``value`` rounded to the nearest int and limited to the field's range [low, high]."""
    return max(low, min(high, round(value)))


def _attitude_ned_frd(nav: VehicleState) -> tuple[Vec3, Vec3]:
    """(roll, pitch, yaw) of body FRD in NED (rad) and the FRD body rates (rad/s)."""
    euler_ned = euler_enu_flu_to_ned_frd(nav.euler_rad)
    rates_flu = euler_rates_to_body_rates_flu(nav.euler_rad, nav.euler_rate_rad_s)
    return euler_ned, rates_flu_to_frd(rates_flu)


def heading_cdeg(yaw_ned_rad: float) -> int:
    """Heading in centidegrees 0..35999 (clockwise from north) of a NED yaw (rad)."""
    return round(math.degrees(yaw_ned_rad) * 100) % _CDEG_PER_TURN


def rotor_pwm_us(command: float) -> int:
    """Rotor command 0..1 to PWM 1000..2000 µs (saturated); non-finite gives 0, "no output"."""
    if not math.isfinite(command):
        return PWM_INVALID_US
    fraction = min(1.0, max(0.0, command))
    return round(PWM_MIN_US + fraction * (PWM_MAX_US - PWM_MIN_US))


def cyclic_pwm_us(command: float) -> int:
    """Cyclic command -1..1 to PWM 1000..2000 µs, 1500 centred (saturated); non-finite gives 0."""
    if not math.isfinite(command):
        return PWM_INVALID_US
    return rotor_pwm_us((min(1.0, max(-1.0, command)) + 1.0) / 2.0)


# ---- builders -----------------------------------------------------------------------------


def build_attitude(s: TelemetrySnapshot) -> OutgoingMessage:
    """ATTITUDE (30): ZYX angles of body FRD in NED (rad) and FRD body rates (rad/s)."""
    (roll, pitch, yaw), (p, q, r) = _attitude_ned_frd(s.nav)
    return OutgoingMessage(
        "ATTITUDE",
        {
            "time_boot_ms": s.time_boot_ms,
            "roll": roll,
            "pitch": pitch,
            "yaw": yaw,
            "rollspeed": p,
            "pitchspeed": q,
            "yawspeed": r,
        },
    )


def build_attitude_quaternion(s: TelemetrySnapshot) -> OutgoingMessage:
    """ATTITUDE_QUATERNION (31): q_NED_FRD (w, x, y, z), w >= 0, and FRD body rates (rad/s)."""
    _, (p, q, r) = _attitude_ned_frd(s.nav)
    q_ned_frd = quat_enu_flu_to_ned_frd(quat_from_euler_zyx(*s.nav.euler_rad))
    if q_ned_frd[0] < 0.0:  # q and -q are the same attitude; show the conventional one
        q_ned_frd = (-q_ned_frd[0], -q_ned_frd[1], -q_ned_frd[2], -q_ned_frd[3])
    return OutgoingMessage(
        "ATTITUDE_QUATERNION",
        {
            "time_boot_ms": s.time_boot_ms,
            "q1": q_ned_frd[0],
            "q2": q_ned_frd[1],
            "q3": q_ned_frd[2],
            "q4": q_ned_frd[3],
            "rollspeed": p,
            "pitchspeed": q,
            "yawspeed": r,
            # identity = no display offset (the field is for tailsitters changing reference)
            "repr_offset_q": _IDENTITY_QUAT,
        },
    )


def build_local_position_ned(s: TelemetrySnapshot) -> OutgoingMessage:
    """LOCAL_POSITION_NED (32): position (m) and velocity (m/s) in NED about home."""
    x, y, z = enu_to_ned(s.nav.pos_enu_m)
    vx, vy, vz = enu_to_ned(s.nav.vel_enu_mps)
    return OutgoingMessage(
        "LOCAL_POSITION_NED",
        {"time_boot_ms": s.time_boot_ms, "x": x, "y": y, "z": z, "vx": vx, "vy": vy, "vz": vz},
    )


def build_global_position_int(s: TelemetrySnapshot) -> OutgoingMessage:
    """GLOBAL_POSITION_INT (33) on the Mars sphere.

    lat/lon degE7; ``alt`` mm above the sphere (the Mars "MSL"); ``relative_alt`` mm above
    home's altitude, measured along the sphere's vertical, as the GLOBAL_RELATIVE_ALT mission
    frames are (it exceeds the local up coordinate by d^2 / 2R at horizontal distance d: 0.15 m
    at 1 km); vx/vy/vz cm/s NED (int16, saturated); ``hdg`` cdeg 0..35999 from north.
    """
    geo = s.ltp.to_geo(s.nav.pos_enu_m)
    vel_ned = enu_to_ned(s.nav.vel_enu_mps)
    yaw_ned = euler_enu_flu_to_ned_frd(s.nav.euler_rad)[2]
    vx, vy, vz = (_int_clamped(v * _CM_PER_M, _INT16_MIN, _INT16_MAX) for v in vel_ned)
    return OutgoingMessage(
        "GLOBAL_POSITION_INT",
        {
            "time_boot_ms": s.time_boot_ms,
            "lat": to_degE7(geo.lat_deg, kind="lat"),
            "lon": to_degE7(geo.lon_deg, kind="lon"),
            "alt": round(geo.alt_m * _MM_PER_M),
            "relative_alt": round((geo.alt_m - s.ltp.home.alt_m) * _MM_PER_M),
            "vx": vx,
            "vy": vy,
            "vz": vz,
            "hdg": heading_cdeg(yaw_ned),
        },
    )


# Every position/velocity/acceleration/yaw "ignore" bit: nothing in the message is a target.
TYPE_MASK_IGNORE_ALL = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


def build_position_target_local_ned(s: TelemetrySnapshot) -> OutgoingMessage:
    """POSITION_TARGET_LOCAL_NED (85): the active reference in NED.

    With no reference, the current position with every field marked ignored.
    """
    ref = s.reference
    if ref is None:
        pos_ned = enu_to_ned(s.nav.pos_enu_m)
        vel_ned = acc_ned = (0.0, 0.0, 0.0)
        yaw_ned = yaw_rate_ned = 0.0
        type_mask = TYPE_MASK_IGNORE_ALL
    else:
        pos_ned = enu_to_ned(ref.pos_enu_m)
        vel_ned = enu_to_ned(ref.vel_enu_mps)
        acc_ned = enu_to_ned(ref.acc_enu_mps2)
        yaw_ned = euler_enu_flu_to_ned_frd((0.0, 0.0, ref.yaw_rad))[2]
        # the yaw rate is the vertical component of the world angular velocity: up -> down
        yaw_rate_ned = enu_to_ned((0.0, 0.0, ref.yaw_rate_rad_s))[2]
        type_mask = TYPE_MASK_ALL_VALID
    return OutgoingMessage(
        "POSITION_TARGET_LOCAL_NED",
        {
            "time_boot_ms": s.time_boot_ms,
            "coordinate_frame": mavlink2.MAV_FRAME_LOCAL_NED,
            "type_mask": type_mask,
            "x": pos_ned[0],
            "y": pos_ned[1],
            "z": pos_ned[2],
            "vx": vel_ned[0],
            "vy": vel_ned[1],
            "vz": vel_ned[2],
            "afx": acc_ned[0],
            "afy": acc_ned[1],
            "afz": acc_ned[2],
            "yaw": yaw_ned,
            "yaw_rate": yaw_rate_ned,
        },
    )


def build_home_position(s: TelemetrySnapshot) -> OutgoingMessage:
    """HOME_POSITION (242): home lat/lon degE7, alt mm above the sphere, and x/y/z its
    position in the local frame (NED, m), whose origin stays the launch point: 0 until a
    DO_SET_HOME moves home (as PX4 publishes the new home and keeps its EKF origin); identity
    orientation and no approach vector."""
    home = s.ltp.to_geo(s.home_enu_m)
    x, y, z = enu_to_ned(s.home_enu_m)
    return OutgoingMessage(
        "HOME_POSITION",
        {
            "latitude": to_degE7(home.lat_deg, kind="lat"),
            "longitude": to_degE7(home.lon_deg, kind="lon"),
            "altitude": round(home.alt_m * _MM_PER_M),
            "x": x,
            "y": y,
            "z": z,
            "q": _IDENTITY_QUAT,
            "approach_x": 0.0,
            "approach_y": 0.0,
            "approach_z": 0.0,
            "time_usec": s.time_usec,
        },
    )


def build_extended_sys_state(s: TelemetrySnapshot) -> OutgoingMessage:
    """EXTENDED_SYS_STATE (245): not a VTOL; the landed state MAVSDK reads for in_air."""
    return OutgoingMessage(
        "EXTENDED_SYS_STATE",
        {"vtol_state": mavlink2.MAV_VTOL_STATE_UNDEFINED, "landed_state": s.landed_state},
    )


# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR). MAVSDK's health_all_ok needs gyro, accel and
# mag present and healthy, and "GPS" present, enabled and healthy for its global and local
# position checks (mavlink-protocol.md §2.8): the GPS bit stands for our navigation source.
SENSOR_IMU_BITS = (
    mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
)
SENSOR_NAV_BIT = mavlink2.MAV_SYS_STATUS_SENSOR_GPS
# with the onboard estimator: its aids, healthy while the estimator fuses them (MAVSDK's
# is_local_position_ok also takes VISION_POSITION present and healthy, offboard.md §4.1)
SENSOR_VISION_BIT = mavlink2.MAV_SYS_STATUS_SENSOR_VISION_POSITION
SENSOR_LASER_BIT = mavlink2.MAV_SYS_STATUS_SENSOR_LASER_POSITION
SENSOR_ATTITUDE_CONTROL_BITS = (
    mavlink2.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
)
SENSOR_POSITION_CONTROL_BITS = (
    mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
)
SENSOR_MOTOR_BIT = mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
SENSOR_PREARM_BIT = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
SENSOR_GEOFENCE_BIT = mavlink2.MAV_SYS_STATUS_GEOFENCE  # as PX4 reports its geofence
SENSORS_PRESENT = (
    SENSOR_IMU_BITS
    | SENSOR_NAV_BIT
    | SENSOR_ATTITUDE_CONTROL_BITS
    | SENSOR_POSITION_CONTROL_BITS
    | SENSOR_MOTOR_BIT
    | SENSOR_PREARM_BIT
)

# "Not available" values of SYS_STATUS: there is no battery model.
BATTERY_VOLTAGE_UNKNOWN_MV = _UINT16_MAX
BATTERY_CURRENT_UNKNOWN_CA = -1
BATTERY_REMAINING_UNKNOWN_PCT = -1


def sys_status_bits(s: TelemetrySnapshot) -> tuple[int, int, int]:
    """(present, enabled, health) bitmaps of SYS_STATUS.

    Sensors, navigation and the pre-arm check are always enabled; controllers and motor
    outputs only while armed. Health: IMU bits per ``imu_ok``, navigation per ``nav_ok``,
    attitude control needs the IMU, position control needs navigation, motor outputs need the
    simulator link, and the pre-arm bit is ``armable``. The geofence bit is present with
    something to check, enabled when a breach is acted on, healthy while the vehicle is
    inside.
    """
    enabled = SENSOR_IMU_BITS | SENSOR_NAV_BIT | SENSOR_PREARM_BIT
    if s.armed:
        enabled |= SENSOR_ATTITUDE_CONTROL_BITS | SENSOR_POSITION_CONTROL_BITS | SENSOR_MOTOR_BIT
    health = 0
    if s.imu_ok:
        health |= SENSOR_IMU_BITS | SENSOR_ATTITUDE_CONTROL_BITS
    if s.nav_ok:
        health |= SENSOR_NAV_BIT | SENSOR_POSITION_CONTROL_BITS
    if s.sim_link_ok:
        health |= SENSOR_MOTOR_BIT
    if s.armable:
        health |= SENSOR_PREARM_BIT
    present = SENSORS_PRESENT
    est = s.estimator
    if est is not None:
        present |= SENSOR_VISION_BIT | SENSOR_LASER_BIT
        enabled |= SENSOR_VISION_BIT | SENSOR_LASER_BIT
        # on the pad neither aid is fused (the pad position is): healthy while it holds
        pad = bool(est.flags & EstimatorFlags.CONST_POS_MODE)
        if s.nav_ok and (pad or est.flags & EstimatorFlags.POS_HORIZ_REL):
            health |= SENSOR_VISION_BIT
        if s.nav_ok and (pad or est.flags & EstimatorFlags.POS_VERT_AGL):
            health |= SENSOR_LASER_BIT
        if est.imu_lost:
            health &= ~(SENSOR_IMU_BITS | SENSOR_ATTITUDE_CONTROL_BITS)
    if s.geofence_present:
        present |= SENSOR_GEOFENCE_BIT
        if s.geofence_enabled:
            enabled |= SENSOR_GEOFENCE_BIT
        if not s.geofence_breached:
            health |= SENSOR_GEOFENCE_BIT
    return present, enabled, health


def comm_drop_rate_cpct(errors: int, received: int) -> int:
    """``drop_rate_comm`` in c% (0..10000, common.xml's unit): refused frames over all
    frames received on the ground links since boot (common.xml: "dropped packets on all
    links (packets that were corrupted on reception on the MAV)")."""
    total = errors + received
    return 0 if total == 0 else min(10_000, round(10_000 * errors / total))


def build_sys_status(s: TelemetrySnapshot) -> OutgoingMessage:
    """SYS_STATUS (1): sensor bitmaps, no battery, lockstep stalls in ``errors_count1``
    (uint16, saturated), the ground links' refused frames in ``errors_comm`` (uint16,
    saturated) and their share in ``drop_rate_comm`` (c%)."""
    present, enabled, health = sys_status_bits(s)
    return OutgoingMessage(
        "SYS_STATUS",
        {
            "onboard_control_sensors_present": present,
            "onboard_control_sensors_enabled": enabled,
            "onboard_control_sensors_health": health,
            "load": 0,
            "voltage_battery": BATTERY_VOLTAGE_UNKNOWN_MV,
            "current_battery": BATTERY_CURRENT_UNKNOWN_CA,
            "battery_remaining": BATTERY_REMAINING_UNKNOWN_PCT,
            "drop_rate_comm": comm_drop_rate_cpct(s.comm_errors, s.comm_received),
            "errors_comm": min(s.comm_errors, _UINT16_MAX),
            "errors_count1": min(s.stalls, _UINT16_MAX),
            "errors_count2": 0,
            "errors_count3": 0,
            "errors_count4": 0,
        },
    )


def _actuator_values(a: ActuatorCommands) -> tuple[float, float, float, float]:
    return (a.upper_rotor, a.lower_rotor, a.cyclic_roll_frd, a.cyclic_pitch_frd)


def build_servo_output_raw(s: TelemetrySnapshot) -> OutgoingMessage:
    """SERVO_OUTPUT_RAW (36): servo1..4 = upper rotor, lower rotor, cyclic roll, cyclic pitch
    as PWM µs (rotors 0..1 and cyclic -1..1 onto 1000..2000); servo5..8 unused (0)."""
    a = s.actuators
    return OutgoingMessage(
        "SERVO_OUTPUT_RAW",
        {
            "time_usec": s.time_usec & _UINT32_MASK,
            "port": 0,
            "servo1_raw": rotor_pwm_us(a.upper_rotor),
            "servo2_raw": rotor_pwm_us(a.lower_rotor),
            "servo3_raw": cyclic_pwm_us(a.cyclic_roll_frd),
            "servo4_raw": cyclic_pwm_us(a.cyclic_pitch_frd),
            "servo5_raw": 0,
            "servo6_raw": 0,
            "servo7_raw": 0,
            "servo8_raw": 0,
        },
    )


def build_actuator_output_status(s: TelemetrySnapshot) -> OutgoingMessage:
    """ACTUATOR_OUTPUT_STATUS (375): the four normalised commands in actuator[0..3]."""
    values = _actuator_values(s.actuators)
    padding = (0.0,) * (_ACTUATOR_OUTPUT_SLOTS - ACTUATOR_COUNT)
    return OutgoingMessage(
        "ACTUATOR_OUTPUT_STATUS",
        {
            "time_usec": s.time_usec,
            "active": (1 << ACTUATOR_COUNT) - 1,
            "actuator": (*values, *padding),
        },
    )


def build_debug_float_array(s: TelemetrySnapshot) -> OutgoingMessage:
    """DEBUG_FLOAT_ARRAY (350) "FESO_DIST": data[0..2] = disturbance estimate, NED m/s^2
    (NaN without an observer); the other slots 0."""
    d = s.disturbance_acc_enu_mps2
    d_ned = (math.nan, math.nan, math.nan) if d is None else enu_to_ned(d)
    padding = (0.0,) * (_DEBUG_FLOAT_SLOTS - 3)
    return OutgoingMessage(
        "DEBUG_FLOAT_ARRAY",
        {
            "time_usec": s.time_usec,
            "name": FESO_DEBUG_NAME.encode("ascii"),  # pymavlink wants bytes for char[10]
            "array_id": FESO_DEBUG_ARRAY_ID,
            "data": (*d_ned, *padding),
        },
    )


# ESTIMATOR_STATUS of the ideal path (the simulator's solution): attitude, velocity and
# position all good, nothing tested, no stated error
_IDEAL_FLAGS = (
    EstimatorFlags.ATTITUDE
    | EstimatorFlags.VELOCITY_HORIZ
    | EstimatorFlags.VELOCITY_VERT
    | EstimatorFlags.POS_HORIZ_REL
    | EstimatorFlags.POS_VERT_AGL
    | EstimatorFlags.PRED_POS_HORIZ_REL
)


def build_estimator_status(s: TelemetrySnapshot) -> OutgoingMessage:
    """ESTIMATOR_STATUS (230): the onboard estimator's flags, latest test ratios and 1-sigma
    accuracies (navigation.md §2.5); on the ideal path every solution flag and no error."""
    est = s.estimator
    if est is None:
        fields = dict.fromkeys(
            (
                "vel_ratio",
                "pos_horiz_ratio",
                "pos_vert_ratio",
                "mag_ratio",
                "hagl_ratio",
                "tas_ratio",
                "pos_horiz_accuracy",
                "pos_vert_accuracy",
            ),
            0.0,
        )
        return OutgoingMessage(
            "ESTIMATOR_STATUS", {"time_usec": s.time_usec, "flags": int(_IDEAL_FLAGS), **fields}
        )
    return OutgoingMessage(
        "ESTIMATOR_STATUS",
        {
            "time_usec": s.time_usec,
            "flags": int(est.flags),
            "vel_ratio": est.vel_ratio,
            "pos_horiz_ratio": est.pos_horiz_ratio,
            "pos_vert_ratio": est.pos_vert_ratio,
            "mag_ratio": est.mag_ratio,
            "hagl_ratio": est.hagl_ratio,
            "tas_ratio": est.tas_ratio,
            "pos_horiz_accuracy": est.pos_horiz_accuracy,
            "pos_vert_accuracy": est.pos_vert_accuracy,
        },
    )


# HIGHRES_IMU.fields_updated: the accelerometer and gyro axes (HIGHRES_IMU_UPDATED_* bits
# 0..5); there is no magnetometer on Mars and no barometer or temperature in the IMU sample
HIGHRES_IMU_ACCEL_GYRO_BITS = (
    mavlink2.HIGHRES_IMU_UPDATED_XACC
    | mavlink2.HIGHRES_IMU_UPDATED_YACC
    | mavlink2.HIGHRES_IMU_UPDATED_ZACC
    | mavlink2.HIGHRES_IMU_UPDATED_XGYRO
    | mavlink2.HIGHRES_IMU_UPDATED_YGYRO
    | mavlink2.HIGHRES_IMU_UPDATED_ZGYRO
)


def build_highres_imu(s: TelemetrySnapshot) -> OutgoingMessage:
    """HIGHRES_IMU (105): the last IMU sample, specific force (m/s^2) and rates (rad/s) in
    body FRD, stamped with the sample's own time (a frozen stamp: no new sample); before the
    first sample every field 0 and no bit in ``fields_updated``."""
    imu = s.imu
    if imu is None:
        time_usec, (ax, ay, az), (gx, gy, gz), updated = s.time_usec, _ZERO3, _ZERO3, 0
    else:
        time_usec, updated = imu.time_usec, HIGHRES_IMU_ACCEL_GYRO_BITS
        (ax, ay, az), (gx, gy, gz) = imu.accel_frd_mps2, imu.gyro_frd_rad_s
    return OutgoingMessage(
        "HIGHRES_IMU",
        {
            "time_usec": time_usec,
            "xacc": ax,
            "yacc": ay,
            "zacc": az,
            "xgyro": gx,
            "ygyro": gy,
            "zgyro": gz,
            "xmag": 0.0,
            "ymag": 0.0,
            "zmag": 0.0,
            "abs_pressure": 0.0,
            "diff_pressure": 0.0,
            "pressure_alt": 0.0,
            "temperature": 0.0,
            "fields_updated": updated,
            "id": 0,
        },
    )


def build_system_time(s: TelemetrySnapshot) -> OutgoingMessage:
    """SYSTEM_TIME (2): no Unix time on Mars SITL (0 = unknown), boot time of the FCU clock."""
    return OutgoingMessage("SYSTEM_TIME", {"time_unix_usec": 0, "time_boot_ms": s.time_boot_ms})


# ---- lookup by message id -----------------------------------------------------------------

BUILDERS: Mapping[int, Builder] = MappingProxyType(
    {
        mavlink2.MAVLINK_MSG_ID_SYS_STATUS: build_sys_status,
        mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: build_system_time,
        mavlink2.MAVLINK_MSG_ID_ATTITUDE: build_attitude,
        mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: build_attitude_quaternion,
        mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: build_local_position_ned,
        mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: build_global_position_int,
        mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: build_servo_output_raw,
        mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: build_position_target_local_ned,
        mavlink2.MAVLINK_MSG_ID_HOME_POSITION: build_home_position,
        mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: build_extended_sys_state,
        mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY: build_debug_float_array,
        mavlink2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: build_actuator_output_status,
        mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS: build_estimator_status,
        mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU: build_highres_imu,
    }
)


def builder(message_id: int) -> Builder:
    """The builder of ``message_id``. Raises KeyError for a message we do not build."""
    try:
        return BUILDERS[message_id]
    except KeyError:
        raise KeyError(f"no telemetry builder for message id {message_id}") from None


def build(message_id: int, snapshot: TelemetrySnapshot) -> OutgoingMessage:
    """``(name, fields)`` of message ``message_id`` for ``snapshot`` (KeyError if unknown)."""
    return builder(message_id)(snapshot)


# The range of each numeric wire type: integers at their width, floats at float32's.
_FLOAT32_MAX = 3.4028234663852886e38
_WIRE_RANGES: dict[str, tuple[float, float]] = {
    f"{sign}int{bits}_t": ((0, 2**bits - 1) if sign else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1))
    for sign in ("", "u")
    for bits in (8, 16, 32, 64)
}
_WIRE_RANGES["float"] = (-_FLOAT32_MAX, _FLOAT32_MAX)
_WIRE_RANGES["double"] = (-math.inf, math.inf)
_RANGES_OF: dict[type, dict[str, tuple[float, float] | None]] = {}  # by message class


def _saturate(value: Any, low: float, high: float) -> Any:
    """``value`` at the nearer limit: an int clamped, a float beyond float32 made +-inf."""
    if isinstance(value, int):
        return max(int(low), min(int(high), value))
    return math.copysign(math.inf, value)


def _fit(cls: type, fields: dict[str, Any]) -> dict[str, Any]:
    """``fields`` with every number within its wire type (pymavlink's pack raises beyond
    it); NaN and text pass as they are. Two comparisons per number when all fit."""
    ranges = _RANGES_OF.get(cls)
    if ranges is None:
        ranges = _RANGES_OF[cls] = {
            name: _WIRE_RANGES.get(kind) for name, kind in zip(cls.fieldnames, cls.fieldtypes)
        }
    for key, value in fields.items():
        limits = ranges[key]
        if limits is None:
            continue
        low, high = limits
        if isinstance(value, (list, tuple)):  # an array field: rebuilt only when one is out
            if any(v < low or v > high for v in value):
                fields[key] = [_saturate(v, low, high) if v < low or v > high else v for v in value]
        elif value < low or value > high:
            fields[key] = _saturate(value, low, high)
    return fields


def build_message(message_id: int, snapshot: TelemetrySnapshot) -> mavlink2.MAVLink_message:
    """The pymavlink message :func:`build` describes, ready to send. A value outside its
    field's wire type is saturated, not left to fail the pack: the FCU reports an absurd state
    (a diverged estimate, a wreck) instead of dying on it."""
    name, fields = build(message_id, snapshot)
    cls = getattr(mavlink2, f"MAVLink_{name.lower()}_message")
    return cls(**_fit(cls, fields))
