"""HIL message fields: our frozen records to and from the keyword fields of pymavlink messages.

Each ``*_fields`` function returns the keyword arguments of one message constructor of
``pymavlink.dialects.v20.common`` (``MAVLink_<name>_message(**fields)`` or
``mav.<name>_send(**fields)``); each ``*_to_*`` function reads a decoded message (or such a
mapping) back. Array fields are tuples (pymavlink only indexes them), so the shared constant
ones cannot be changed by a caller. The module imports no pymavlink: the field names and enum
values it needs are the ones of common.xml, written out below, and the tests pin them against
pymavlink.

Frames: the records are in the cores' ENU/FLU frames; the wire is NED/FRD. Every conversion
goes through :mod:`sim_bridge.common.frames`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from sim_bridge.common.frames import (
    enu_to_ned,
    euler_zyx_from_quat,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_conjugate,
    quat_enu_flu_to_ned_frd,
    quat_from_euler_zyx,
    quat_multiply,
    quat_ned_frd_to_enu_flu,
    quat_normalize,
    quat_rotate,
    rates_flu_to_frd,
    rates_frd_to_flu,
    rotate_about_z,
    specific_force_frd_mps2,
)
from sim_bridge.common.geodesy import LocalTangentPlane, to_degE7
from sim_bridge.common.rigid_body import (
    body_rates_flu_to_euler_rates,
    euler_rates_to_body_rates_flu,
)
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.sensors.imu import ImuSample
from sim_bridge.sensors.rangefinder import RangeSample
from sim_bridge.sensors.vio import VioFrame, VioSample

# --- common.xml constants --------------------------------------------------------------------

# HIL_SENSOR_UPDATED_FLAGS
HIL_SENSOR_UPDATED_ACCEL = 0b111  # XACC | YACC | ZACC
HIL_SENSOR_UPDATED_GYRO = 0b111000  # XGYRO | YGYRO | ZGYRO
HIL_SENSOR_UPDATED_BARO = 0b1101000000000  # ABS_PRESSURE | PRESSURE_ALT | TEMPERATURE
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP = 1
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
# The navigation solution the simulator sends is the truth plus a smooth centimetre-level
# error from an external system, which is what a motion-capture system delivers.
MAV_ESTIMATOR_TYPE_MOCAP = 6
# The visual odometry stream: PX4 routes VIO (and VISION) ODOMETRY to its visual-odometry
# input, in MAV_FRAME_LOCAL_FRD as its external-vision docs ask (navigation.md §2.6).
MAV_ESTIMATOR_TYPE_VIO = 3
MAV_FRAME_LOCAL_FRD = 20
# DISTANCE_SENSOR: a downward laser (MAV_SENSOR_ROTATION_PITCH_270, MAV_DISTANCE_SENSOR_LASER)
MAV_SENSOR_ROTATION_PITCH_270 = 25
MAV_DISTANCE_SENSOR_LASER = 0
DISTANCE_SENSOR_COVARIANCE_UNKNOWN = 255  # UINT8_MAX
CM_PER_M = 100.0

HIL_CONTROLS_LEN = 16  # HIL_ACTUATOR_CONTROLS.controls is float[16]
ODOMETRY_COVARIANCE_LEN = 21  # upper triangle of a 6x6 matrix
_YAW_COVARIANCE_INDEX = 20  # the last diagonal element of that upper triangle

# HIL_STATE_QUATERNION.xacc..zacc are in mG: thousandths of the standard Earth gravity
# (common.xml), whatever planet the vehicle is on.
STANDARD_GRAVITY_MPS2 = 9.80665
MG_PER_MPS2 = 1000.0 / STANDARD_GRAVITY_MPS2

# Indicated airspeed is the equivalent airspeed of a pitot calibrated to the ISA sea-level
# density: IAS = TAS sqrt(rho / rho_0). On Mars it is about an eighth of the true airspeed.
ISA_SEA_LEVEL_DENSITY_KGPM3 = 1.225

# Barometer: an isothermal exponential atmosphere p = p0 exp(-h / H) over the reference
# altitude h = 0. p0 is 610.5 Pa, the mean surface pressure that defined the Mars zero-altitude
# datum before MOLA; H and the temperature are the NASA Mars fact sheet's scale height and
# mean surface temperature (210 K).
MARS_DATUM_PRESSURE_HPA = 6.105
MARS_SCALE_HEIGHT_M = 11_100.0
MARS_SURFACE_TEMPERATURE_DEGC = -63.0

_INT16_MAX = 32767
_UINT16_MAX = 65535
_UNKNOWN_COVARIANCE = (math.nan,) * ODOMETRY_COVARIANCE_LEN  # NaN first element = unknown
_IDLE_CONTROLS = (0.0,) * HIL_CONTROLS_LEN
_CONTROLS_PADDING = (0.0,) * (HIL_CONTROLS_LEN - 4)
_ARMED_MODE = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED


class HilCodecError(ValueError):
    """A HIL message cannot be read into our records; the message says which field and why."""


# --- simulator -> FCU ------------------------------------------------------------------------


def hil_sensor_fields(imu: ImuSample, *, alt_m: float | None = None) -> dict[str, Any]:
    """HIL_SENSOR fields of ``imu`` (sensor id 0, which drives the FCU clock).

    Accelerometer and gyro are always set. With ``alt_m`` (altitude above the datum, m), the
    barometer fields are set too, from the exponential atmosphere above; without it they are 0
    and their bits clear. Mars has no global magnetic field to give a heading, so the
    magnetometer fields are 0 and their bits clear.
    """
    ax, ay, az = imu.accel_frd_mps2
    gx, gy, gz = imu.gyro_frd_rad_s
    updated = HIL_SENSOR_UPDATED_ACCEL | HIL_SENSOR_UPDATED_GYRO
    pressure_hpa = pressure_alt_m = temperature_degc = 0.0
    if alt_m is not None:
        updated |= HIL_SENSOR_UPDATED_BARO
        pressure_hpa = MARS_DATUM_PRESSURE_HPA * math.exp(-alt_m / MARS_SCALE_HEIGHT_M)
        pressure_alt_m = alt_m
        temperature_degc = MARS_SURFACE_TEMPERATURE_DEGC
    return {
        "time_usec": imu.time_usec,
        "xacc": ax,
        "yacc": ay,
        "zacc": az,
        "xgyro": gx,
        "ygyro": gy,
        "zgyro": gz,
        "xmag": 0.0,
        "ymag": 0.0,
        "zmag": 0.0,
        "abs_pressure": pressure_hpa,
        "diff_pressure": 0.0,
        "pressure_alt": pressure_alt_m,
        "temperature": temperature_degc,
        "fields_updated": updated,
        "id": 0,
    }


def hil_state_fields(
    state: VehicleState,
    acc_enu_mps2: Vec3,
    ltp: LocalTangentPlane,
    time_usec: int,
    *,
    gravity_mps2: float,
    wind_enu_mps: Vec3 = (0.0, 0.0, 0.0),
    air_density_kgpm3: float | None = None,
) -> dict[str, Any]:
    """HIL_STATE_QUATERNION fields (ground truth) of ``state``.

    Attitude q_NED_FRD (w, x, y, z), body rates FRD, lat/lon degE7 and altitude (mm) on Mars
    from ``ltp``, NED ground velocity in cm/s, true airspeed |v - wind| and indicated airspeed
    (equal to it when ``air_density_kgpm3`` is None) in cm/s, and acceleration in mG as an
    ideal accelerometer reads it: the specific force R^T (a - g_vec) in body FRD (common.xml
    names no frame; PX4's Gazebo plugin also sends a body-frame value). Integer fields
    saturate at their type's range instead of failing to pack.
    """
    euler = state.euler_rad
    q_enu_flu = quat_from_euler_zyx(euler[0], euler[1], euler[2])
    q_ned_frd = quat_enu_flu_to_ned_frd(q_enu_flu)
    p, q, r = rates_flu_to_frd(euler_rates_to_body_rates_flu(euler, state.euler_rate_rad_s))
    geo = ltp.to_geo(state.pos_enu_m)
    ve, vn, vu = state.vel_enu_mps
    fx, fy, fz = specific_force_frd_mps2(euler, acc_enu_mps2, gravity_mps2)
    tas_mps = math.sqrt(
        (ve - wind_enu_mps[0]) ** 2 + (vn - wind_enu_mps[1]) ** 2 + (vu - wind_enu_mps[2]) ** 2
    )
    ias_mps = tas_mps
    if air_density_kgpm3 is not None:
        ias_mps = tas_mps * math.sqrt(air_density_kgpm3 / ISA_SEA_LEVEL_DENSITY_KGPM3)
    return {
        "time_usec": time_usec,
        "attitude_quaternion": q_ned_frd,
        "rollspeed": p,
        "pitchspeed": q,
        "yawspeed": r,
        "lat": to_degE7(geo.lat_deg, kind="lat"),
        "lon": to_degE7(geo.lon_deg, kind="lon"),
        "alt": round(geo.alt_m * 1000.0),
        "vx": _int16(vn * 100.0),
        "vy": _int16(ve * 100.0),
        "vz": _int16(-vu * 100.0),
        "ind_airspeed": _uint16(ias_mps * 100.0),
        "true_airspeed": _uint16(tas_mps * 100.0),
        "xacc": _int16(fx * MG_PER_MPS2),
        "yacc": _int16(fy * MG_PER_MPS2),
        "zacc": _int16(fz * MG_PER_MPS2),
    }


def odometry_fields(nav: VehicleState, time_usec: int) -> dict[str, Any]:
    """ODOMETRY fields of the navigation solution ``nav``: pose in MAV_FRAME_LOCAL_NED (m,
    q_NED_FRD), twist in MAV_FRAME_BODY_FRD (m/s, rad/s), covariances unknown."""
    euler = nav.euler_rad
    q_enu_flu = quat_from_euler_zyx(euler[0], euler[1], euler[2])
    x_n, y_e, z_d = enu_to_ned(nav.pos_enu_m)
    u, v, w = flu_to_frd(quat_rotate(quat_conjugate(q_enu_flu), nav.vel_enu_mps))
    p, q, r = rates_flu_to_frd(euler_rates_to_body_rates_flu(euler, nav.euler_rate_rad_s))
    return {
        "time_usec": time_usec,
        "frame_id": MAV_FRAME_LOCAL_NED,
        "child_frame_id": MAV_FRAME_BODY_FRD,
        "x": x_n,
        "y": y_e,
        "z": z_d,
        "q": quat_enu_flu_to_ned_frd(q_enu_flu),
        "vx": u,
        "vy": v,
        "vz": w,
        "rollspeed": p,
        "pitchspeed": q,
        "yawspeed": r,
        "pose_covariance": _UNKNOWN_COVARIANCE,
        "velocity_covariance": _UNKNOWN_COVARIANCE,
        "reset_counter": 0,
        "estimator_type": MAV_ESTIMATOR_TYPE_MOCAP,
        "quality": 0,  # 0 = quality unknown / unset
    }


def distance_sensor_fields(
    sample: RangeSample, *, min_range_m: float, max_range_m: float, sensor_id: int = 0
) -> dict[str, Any]:
    """DISTANCE_SENSOR fields of a downward laser ``sample``: distances in cm, variance in
    cm^2, ``time_boot_ms`` = the capture time (the simulator's clock is the FCU's boot clock).

    A sample without a reading carries ``max_distance`` + 1 cm, beyond the range the message
    states, and signal quality 1 (invalid), so no reader can take it for a range.
    """
    max_cm = _uint16(max_range_m * CM_PER_M)
    if sample.distance_m is None:
        current_cm = min(max_cm + 1, _UINT16_MAX)
    else:
        current_cm = _uint16(sample.distance_m * CM_PER_M)
    variance_cm2 = sample.variance_m2 * CM_PER_M**2
    covariance = (
        min(DISTANCE_SENSOR_COVARIANCE_UNKNOWN - 1, round(variance_cm2))
        if math.isfinite(variance_cm2)
        else DISTANCE_SENSOR_COVARIANCE_UNKNOWN
    )
    return {
        "time_boot_ms": sample.time_usec // 1000,
        "min_distance": _uint16(min_range_m * CM_PER_M),
        "max_distance": max_cm,
        "current_distance": current_cm,
        "type": MAV_DISTANCE_SENSOR_LASER,
        "id": sensor_id,
        "orientation": MAV_SENSOR_ROTATION_PITCH_270,
        "covariance": covariance,
        "horizontal_fov": 0.0,
        "vertical_fov": 0.0,
        "quaternion": (0.0, 0.0, 0.0, 0.0),  # zero: the orientation field says where it looks
        "signal_quality": sample.signal_quality,
    }


def distance_sensor_to_m(msg: Any) -> float | None:
    """The range (m) of a DISTANCE_SENSOR message, None when it reads outside its stated
    range or its signal is invalid."""
    f = msg.__getitem__ if isinstance(msg, Mapping) else msg.__getattribute__
    current = f("current_distance")
    if f("signal_quality") == 1 or not f("min_distance") <= current <= f("max_distance"):
        return None
    return current / CM_PER_M


def _upper_triangle_6x6(diagonal: tuple[float, ...]) -> tuple[float, ...]:
    """The 21-element row-major upper triangle of the diagonal 6x6 matrix ``diagonal``."""
    out = []
    for row in range(6):
        out.extend(diagonal[row] if col == row else 0.0 for col in range(row, 6))
    return tuple(out)


def _frd_heading_ned_rad(frame: VioFrame) -> float:
    """The NED yaw of the odometry frame's forward axis."""
    return math.pi / 2.0 - frame.heading_enu_rad


def vio_odometry_fields(sample: VioSample, frame: VioFrame) -> dict[str, Any]:
    """ODOMETRY fields of a visual odometry fix: pose in MAV_FRAME_LOCAL_FRD (the odometry's
    frame: origin home, forward axis along ``frame``'s heading, z down), twist in
    MAV_FRAME_BODY_FRD, the diagonal covariances the fix states (roll, pitch and the rates
    0: taken from the IMU, not modelled), ``time_usec`` = the image capture time."""
    euler = sample.euler_rad
    q_enu_flu = quat_from_euler_zyx(euler[0], euler[1], euler[2])
    heading_ned = _frd_heading_ned_rad(frame)
    # a vector in NED is turned by -heading to read it in the frame whose forward is heading
    x_f, y_r, z_d = rotate_about_z(enu_to_ned(sample.pos_enu_m), -heading_ned)
    half = -heading_ned / 2.0
    q_frame_ned = (math.cos(half), 0.0, 0.0, math.sin(half))
    q_frame_frd = quat_multiply(q_frame_ned, quat_enu_flu_to_ned_frd(q_enu_flu))
    u, v, w = flu_to_frd(quat_rotate(quat_conjugate(q_enu_flu), sample.vel_enu_mps))
    p, q, r = rates_flu_to_frd(euler_rates_to_body_rates_flu(euler, sample.euler_rate_rad_s))
    pv, vv = sample.pos_variance_m2, sample.vel_variance_m2ps2
    return {
        "time_usec": sample.time_usec,
        "frame_id": MAV_FRAME_LOCAL_FRD,
        "child_frame_id": MAV_FRAME_BODY_FRD,
        "x": x_f,
        "y": y_r,
        "z": z_d,
        "q": q_frame_frd,
        "vx": u,
        "vy": v,
        "vz": w,
        "rollspeed": p,
        "pitchspeed": q,
        "yawspeed": r,
        "pose_covariance": _upper_triangle_6x6((pv, pv, pv, 0.0, 0.0, sample.yaw_variance_rad2)),
        "velocity_covariance": _upper_triangle_6x6((vv, vv, vv, 0.0, 0.0, 0.0)),
        "reset_counter": sample.reset_counter,
        "estimator_type": MAV_ESTIMATOR_TYPE_VIO,
        "quality": sample.quality,
    }


def vio_odometry_to_enu(msg: Any, frame: VioFrame) -> tuple[Vec3, Vec3, Vec3]:
    """(position ENU m, velocity ENU m/s, ZYX Euler angles ENU/FLU rad) of a VIO ODOMETRY
    message in the odometry frame ``frame`` (the inverse of :func:`vio_odometry_fields`)."""
    f = msg.__getitem__ if isinstance(msg, Mapping) else msg.__getattribute__
    if f("frame_id") != MAV_FRAME_LOCAL_FRD or f("child_frame_id") != MAV_FRAME_BODY_FRD:
        raise HilCodecError(
            f"VIO ODOMETRY frames {f('frame_id')}/{f('child_frame_id')} are not"
            f" LOCAL_FRD/BODY_FRD ({MAV_FRAME_LOCAL_FRD}/{MAV_FRAME_BODY_FRD})"
        )
    heading_ned = _frd_heading_ned_rad(frame)
    pos_enu = ned_to_enu(rotate_about_z((f("x"), f("y"), f("z")), heading_ned))
    half = heading_ned / 2.0
    q_ned_frd = quat_multiply((math.cos(half), 0.0, 0.0, math.sin(half)), tuple(f("q")))
    try:
        q_enu_flu = quat_normalize(quat_ned_frd_to_enu_flu(q_ned_frd))
        euler = euler_zyx_from_quat(q_enu_flu)
    except ValueError as exc:
        raise HilCodecError(f"VIO ODOMETRY quaternion is unusable: {exc}") from None
    vel_enu = quat_rotate(q_enu_flu, frd_to_flu((f("vx"), f("vy"), f("vz"))))
    return pos_enu, vel_enu, euler


def is_vio_odometry(msg: Any) -> bool:
    """Whether an ODOMETRY message is the visual odometry stream (not the navigation one)."""
    kind = msg["estimator_type"] if isinstance(msg, Mapping) else msg.estimator_type
    return kind == MAV_ESTIMATOR_TYPE_VIO


# --- FCU side: reading the simulator's messages ----------------------------------------------


def odometry_to_state(msg: Any) -> VehicleState:
    """The ENU/FLU state of an ODOMETRY message (a decoded message or a field mapping).

    Raises :class:`HilCodecError` unless the pose is in MAV_FRAME_LOCAL_NED and the twist in
    MAV_FRAME_BODY_FRD, or if the quaternion is zero or not finite.
    """
    f = msg.__getitem__ if isinstance(msg, Mapping) else msg.__getattribute__
    if f("frame_id") != MAV_FRAME_LOCAL_NED or f("child_frame_id") != MAV_FRAME_BODY_FRD:
        raise HilCodecError(
            f"ODOMETRY frames {f('frame_id')}/{f('child_frame_id')} are not LOCAL_NED/BODY_FRD"
            f" ({MAV_FRAME_LOCAL_NED}/{MAV_FRAME_BODY_FRD})"
        )
    qw, qx, qy, qz = f("q")
    try:
        q_enu_flu = quat_ned_frd_to_enu_flu((qw, qx, qy, qz))
        euler = euler_zyx_from_quat(q_enu_flu)
    except ValueError as exc:
        raise HilCodecError(f"ODOMETRY quaternion is unusable: {exc}") from None
    # float32 components are not exactly unit: rotate with the normalised quaternion, as
    # euler_zyx_from_quat does
    q_unit = quat_normalize(q_enu_flu)
    vel_flu = frd_to_flu((f("vx"), f("vy"), f("vz")))
    omega_flu = rates_frd_to_flu((f("rollspeed"), f("pitchspeed"), f("yawspeed")))
    return VehicleState(
        f("time_usec") * 1e-6,
        ned_to_enu((f("x"), f("y"), f("z"))),
        quat_rotate(q_unit, vel_flu),
        euler,
        body_rates_flu_to_euler_rates(euler, omega_flu),
    )


def hil_sensor_accel(msg: Any) -> Vec3 | None:
    """The accelerometer's specific force (body FRD, m/s^2) of a HIL_SENSOR message, or None
    when its accelerometer bits are not all set or a value is not finite."""
    if msg.fields_updated & HIL_SENSOR_UPDATED_ACCEL != HIL_SENSOR_UPDATED_ACCEL:
        return None
    accel = (float(msg.xacc), float(msg.yacc), float(msg.zacc))
    return accel if all(map(math.isfinite, accel)) else None


def hil_sensor_to_imu(msg: Any) -> ImuSample | None:
    """The IMU sample (body FRD) of a HIL_SENSOR message, stamped ``time_usec``, or None unless
    both its accelerometer and gyro bits are set (PX4's rule: only updated fields are read).
    Values are not checked here: the estimator counts a non-finite sample."""
    needed = HIL_SENSOR_UPDATED_ACCEL | HIL_SENSOR_UPDATED_GYRO
    if msg.fields_updated & needed != needed:
        return None
    return ImuSample(
        int(msg.time_usec),
        (float(msg.xacc), float(msg.yacc), float(msg.zacc)),
        (float(msg.xgyro), float(msg.ygyro), float(msg.zgyro)),
    )


def distance_sensor_to_sample(msg: Any) -> RangeSample:
    """The rangefinder sample of a DISTANCE_SENSOR message: the range of
    :func:`distance_sensor_to_m` (None outside its stated range), stamped ``time_boot_ms``
    (the capture time, to the millisecond the message carries), the variance it states (cm^2,
    255 unknown: NaN)."""
    covariance = msg.covariance
    variance_m2 = (
        math.nan if covariance >= DISTANCE_SENSOR_COVARIANCE_UNKNOWN else covariance / CM_PER_M**2
    )
    return RangeSample(
        int(msg.time_boot_ms) * 1000, distance_sensor_to_m(msg), variance_m2, msg.signal_quality
    )


def vio_odometry_to_sample(msg: Any, frame: VioFrame) -> VioSample:
    """The visual odometry fix of a VIO ODOMETRY message, in the odometry frame ``frame`` read
    as ENU (:func:`vio_odometry_to_enu`), with the diagonal variances it states (position x,
    velocity x, yaw) and its capture stamp. Raises :class:`HilCodecError` as that function."""
    pos, vel, euler = vio_odometry_to_enu(msg, frame)
    omega_flu = rates_frd_to_flu((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
    pose_cov, vel_cov = msg.pose_covariance, msg.velocity_covariance
    return VioSample(
        int(msg.time_usec),
        pos,
        vel,
        euler,
        body_rates_flu_to_euler_rates(euler, omega_flu),
        float(pose_cov[0]),
        float(vel_cov[0]),
        float(pose_cov[_YAW_COVARIANCE_INDEX]),
        int(msg.quality),
        int(msg.reset_counter),
    )


def actuator_controls_fields(
    commands: ActuatorCommands, time_usec: int, armed: bool, lockstep: bool = True
) -> dict[str, Any]:
    """HIL_ACTUATOR_CONTROLS fields: controls [0] upper rotor, [1] lower rotor, [2] cyclic
    roll FRD, [3] cyclic pitch FRD, the rest 0; all 0 when disarmed (as PX4 sends them)."""
    if armed:
        controls = (
            commands.upper_rotor,
            commands.lower_rotor,
            commands.cyclic_roll_frd,
            commands.cyclic_pitch_frd,
            *_CONTROLS_PADDING,
        )
        mode = _ARMED_MODE
    else:
        controls = _IDLE_CONTROLS
        mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return {
        "time_usec": time_usec,
        "controls": controls,
        "mode": mode,
        "flags": HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP if lockstep else 0,
    }


def actuator_controls_to_commands(msg: Any) -> ActuatorCommands:
    """The commands in controls[0..3] of a HIL_ACTUATOR_CONTROLS message (decoded or a field
    mapping). Non-finite values pass through unchanged: the plant holds its last valid
    command and counts the rejection."""
    c = msg["controls"] if isinstance(msg, Mapping) else msg.controls
    return ActuatorCommands(c[0], c[1], c[2], c[3])


def actuator_controls_armed(msg: Any) -> bool:
    """Whether a HIL_ACTUATOR_CONTROLS message says the FCU is armed (its mode flags)."""
    mode = msg["mode"] if isinstance(msg, Mapping) else msg.mode
    return bool(mode & MAV_MODE_FLAG_SAFETY_ARMED)


# --- helpers ---------------------------------------------------------------------------------


def _int16(value: float) -> int:
    """``value`` rounded into the symmetric int16 range (raises ValueError for NaN)."""
    return max(-_INT16_MAX, min(_INT16_MAX, round(value)))


def _uint16(value: float) -> int:
    return max(0, min(_UINT16_MAX, round(value)))
