"""Frame conventions and the conversions between them.

The cores use the paper's z-up frames (world ENU, body FLU); MAVLink uses NED / FRD. Every
conversion between the two lives here and nowhere else.

Conventions:

- Vectors are ``Vec3`` tuples; world ENU is (east, north, up), world NED is (north, east, down),
  body FLU is (forward, left, up), body FRD is (forward, right, down).
- Quaternions are ``Quat`` tuples (w, x, y, z), Hamilton product, as MAVLink carries them
  (``HIL_STATE_QUATERNION.attitude_quaternion``). An attitude quaternion ``q_world_body``
  rotates body-frame components into world-frame components: v_world = q v_body q*.
- Euler angles are ZYX (roll phi, pitch theta, yaw psi) in rad: R_world_body =
  Rz(psi) Ry(theta) Rx(phi). In ENU/FLU, yaw is measured from east counter-clockwise and
  positive pitch puts the nose down; in NED/FRD, yaw is measured from north clockwise and
  positive pitch puts the nose up.
"""

from __future__ import annotations

import math

from sim_bridge.common.rigid_body import euler_rates_to_body_rates_flu
from sim_bridge.common.state import Vec3

Quat = tuple[float, float, float, float]

__all__ = [
    "Q_ENU_TO_NED",
    "Q_FLU_TO_FRD",
    "Quat",
    "enu_to_ned",
    "euler_enu_flu_to_ned_frd",
    "euler_ned_frd_to_enu_flu",
    "euler_rates_to_body_rates_flu",
    "euler_zyx_from_quat",
    "flu_to_frd",
    "frd_to_flu",
    "ned_to_enu",
    "quat_conjugate",
    "quat_enu_flu_to_ned_frd",
    "quat_from_euler_zyx",
    "quat_multiply",
    "quat_ned_frd_to_enu_flu",
    "quat_normalize",
    "quat_rotate",
    "rates_flu_to_frd",
    "rates_frd_to_flu",
    "wrap_pi",
]

_SQRT_HALF = math.sqrt(0.5)

# The two fixed frame changes, each a 180 deg rotation. Q_ENU_TO_NED turns ENU components into
# NED components (axis (1, 1, 0)/sqrt 2 swaps east and north and flips up); Q_FLU_TO_FRD turns
# FLU components into FRD components (about the forward axis). Both maps are their own inverse
# as rotations; their quaternion conjugates are the negated quaternions, the same rotation.
Q_ENU_TO_NED: Quat = (0.0, _SQRT_HALF, _SQRT_HALF, 0.0)
Q_FLU_TO_FRD: Quat = (0.0, 1.0, 0.0, 0.0)


# --- vectors -------------------------------------------------------------------------------


def flu_to_frd(v_flu: Vec3) -> Vec3:
    """Body vector FLU (forward, left, up) to FRD (forward, right, down)."""
    return (v_flu[0], -v_flu[1], -v_flu[2])


def frd_to_flu(v_frd: Vec3) -> Vec3:
    """Body vector FRD to FLU (the map is its own inverse)."""
    return (v_frd[0], -v_frd[1], -v_frd[2])


def enu_to_ned(v_enu: Vec3) -> Vec3:
    """World vector ENU (east, north, up) to NED (north, east, down)."""
    return (v_enu[1], v_enu[0], -v_enu[2])


def ned_to_enu(v_ned: Vec3) -> Vec3:
    """World vector NED to ENU (the map is its own inverse)."""
    return (v_ned[1], v_ned[0], -v_ned[2])


def rates_flu_to_frd(omega_flu_rad_s: Vec3) -> Vec3:
    """Body angular rate FLU (rad/s) to FRD (rad/s): an axial vector maps like any vector
    under a proper rotation, so this is ``flu_to_frd``."""
    return flu_to_frd(omega_flu_rad_s)


def rates_frd_to_flu(omega_frd_rad_s: Vec3) -> Vec3:
    """Body angular rate FRD (rad/s) to FLU (rad/s), e.g. a HIL_SENSOR gyro sample."""
    return frd_to_flu(omega_frd_rad_s)


# --- angles --------------------------------------------------------------------------------


def rotate_about_z(v: Vec3, angle_rad: float) -> Vec3:
    """``v`` turned by ``angle_rad`` about the frame's third axis (counter-clockwise seen from
    +z; in NED that is clockwise from above, i.e. a turn of the heading by +angle)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped to (-pi, pi] (rad). Raises ValueError for an infinite angle."""
    # math.remainder is exact and lands in [-pi, pi]; the closed end is moved to +pi.
    wrapped = math.remainder(angle_rad, math.tau)
    return math.pi if wrapped <= -math.pi else wrapped


def euler_enu_flu_to_ned_frd(euler_rad: Vec3) -> Vec3:
    """ZYX Euler angles of body FLU in world ENU to those of body FRD in world NED (rad).

    Roll unchanged, pitch negated, yaw_NED = pi/2 - yaw_ENU wrapped to (-pi, pi].
    """
    roll, pitch, yaw = euler_rad
    return (roll, -pitch, wrap_pi(math.pi / 2 - yaw))


def euler_ned_frd_to_enu_flu(euler_rad: Vec3) -> Vec3:
    """ZYX Euler angles of body FRD in world NED to those of body FLU in world ENU (rad).

    The same rule as ``euler_enu_flu_to_ned_frd``, which is its own inverse.
    """
    roll, pitch, yaw = euler_rad
    return (roll, -pitch, wrap_pi(math.pi / 2 - yaw))


# --- quaternions ---------------------------------------------------------------------------


def quat_multiply(p: Quat, q: Quat) -> Quat:
    """Hamilton product p q of (w, x, y, z) quaternions (apply q first, then p)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def quat_conjugate(q: Quat) -> Quat:
    """Conjugate (w, -x, -y, -z): the inverse rotation of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Quat) -> Quat:
    """Unit quaternion along ``q``. Raises ValueError for a zero or non-finite quaternion."""
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not (math.isfinite(norm) and norm > 0.0):
        raise ValueError(f"cannot normalise quaternion {q!r} (norm {norm})")
    return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


def quat_from_euler_zyx(roll: float, pitch: float, yaw: float) -> Quat:
    """Unit quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (angles in rad).

    The frames are those the angles are given in: ENU/FLU angles give q_ENU_FLU, NED/FRD
    angles give q_NED_FRD.
    """
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    # expanded product qz(yaw) qy(pitch) qx(roll)
    return (
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    )


def euler_zyx_from_quat(q: Quat) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) in rad of the attitude quaternion ``q``.

    ``q`` is normalised first; q and -q give the same angles. Roll and yaw are in (-pi, pi],
    pitch in [-pi/2, pi/2]; at pitch = +-pi/2 (gimbal lock) roll and yaw are not unique.
    """
    w, x, y, z = quat_normalize(q)
    # rotation-matrix entries R31, R32, R33 and R11, R21
    r31 = 2 * (x * z - w * y)
    r32 = 2 * (y * z + w * x)
    r33 = 1 - 2 * (x * x + y * y)
    r21 = 2 * (x * y + w * z)
    r11 = 1 - 2 * (y * y + z * z)
    roll = math.atan2(r32, r33)
    # atan2 against cos(pitch) = |(R32, R33)| keeps full precision near +-90 deg, where asin
    # of R31 would lose digits.
    pitch = math.atan2(-r31, math.hypot(r32, r33))
    yaw = math.atan2(r21, r11)
    return (roll, pitch, yaw)


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """The vector q v q* for a unit quaternion q: body components to world components of an
    attitude quaternion q_world_body."""
    w, qx, qy, qz = q
    vx, vy, vz = v
    # v + w t + q_vec x t with t = 2 q_vec x v: two cross products instead of two Hamilton
    # products
    tx = 2 * (qy * vz - qz * vy)
    ty = 2 * (qz * vx - qx * vz)
    tz = 2 * (qx * vy - qy * vx)
    return (
        vx + w * tx + (qy * tz - qz * ty),
        vy + w * ty + (qz * tx - qx * tz),
        vz + w * tz + (qx * ty - qy * tx),
    )


def quat_enu_flu_to_ned_frd(q_enu_flu: Quat) -> Quat:
    """Attitude q_ENU_FLU (body FLU in world ENU) to q_NED_FRD (body FRD in world NED).

    q_NED_FRD = Q_ENU_TO_NED q_ENU_FLU Q_FRD_TO_FLU, where Q_FRD_TO_FLU is the conjugate of
    Q_FLU_TO_FRD; the result is the rotation ``euler_enu_flu_to_ned_frd`` describes. The sign
    is not canonicalised (q and -q are the same attitude), so the inverse is exact.
    """
    return quat_multiply(quat_multiply(Q_ENU_TO_NED, q_enu_flu), quat_conjugate(Q_FLU_TO_FRD))


def quat_ned_frd_to_enu_flu(q_ned_frd: Quat) -> Quat:
    """Attitude q_NED_FRD (body FRD in world NED) to q_ENU_FLU (body FLU in world ENU).

    q_ENU_FLU = Q_NED_TO_ENU q_NED_FRD Q_FLU_TO_FRD, the inverse of ``quat_enu_flu_to_ned_frd``.
    """
    return quat_multiply(quat_multiply(quat_conjugate(Q_ENU_TO_NED), q_ned_frd), Q_FLU_TO_FRD)


def specific_force_frd_mps2(euler_rad: Vec3, acc_enu_mps2: Vec3, gravity_mps2: float) -> Vec3:
    """Specific force R^T (a - g_vec) in body FRD (m/s^2) for ENU/FLU Euler angles
    ``euler_rad``, ENU acceleration ``acc_enu_mps2`` and gravity ``gravity_mps2``."""
    q_enu_flu = quat_from_euler_zyx(euler_rad[0], euler_rad[1], euler_rad[2])
    f_enu = (acc_enu_mps2[0], acc_enu_mps2[1], acc_enu_mps2[2] + gravity_mps2)
    return flu_to_frd(quat_rotate(quat_conjugate(q_enu_flu), f_enu))


def enu_acceleration_mps2(euler_rad: Vec3, accel_frd_mps2: Vec3, gravity_mps2: float) -> Vec3:
    """The inverse of :func:`specific_force_frd_mps2`: the ENU acceleration R f_FLU + g_vec
    from an accelerometer's specific force in body FRD and the attitude ``euler_rad``."""
    q_enu_flu = quat_from_euler_zyx(euler_rad[0], euler_rad[1], euler_rad[2])
    fx, fy, fz = quat_rotate(q_enu_flu, frd_to_flu(accel_frd_mps2))
    return fx, fy, fz - gravity_mps2
