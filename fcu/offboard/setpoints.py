"""Offboard setpoint messages: decoded, validated and put in the flight frame (pure).

SET_ATTITUDE_TARGET with an attitude and a thrust becomes the acceleration it asks for
(:func:`decode_attitude`); body-rate setpoints become an attitude first
(:mod:`fcu.offboard.body_rates`).

SET_POSITION_TARGET_LOCAL_NED (frames LOCAL_NED 1 and BODY_NED 8) and
SET_POSITION_TARGET_GLOBAL_INT (frames GLOBAL_INT 5, GLOBAL_RELATIVE_ALT_INT 6,
GLOBAL_TERRAIN_ALT_INT 11) become a :class:`fcu.guidance.setpoint_follower.SetpointTarget` in
ENU, or a :class:`Refusal` saying why, with PX4's semantics (offboard.md §1.2, §1.3):

- ``type_mask`` bits are "ignore this field"; in LOCAL_NED each axis is taken on its own.
- BODY_NED: the position is always discarded; the velocity is taken whole or not at all (any
  of its ignore bits drops it) and turned from the body to NED by the heading only, vz staying
  NED-down; the acceleration likewise whole, turned by the full attitude.
- GLOBAL_INT: the position whole or not at all; velocity and acceleration are NED.
- Yaw is an absolute NED heading in every frame (rad); the yaw rate is NED (rad/s).
- Refused: an acceleration with FORCE_SET (a force is not supported), a message that sets none
  of position, velocity and acceleration (yaw alone flies nothing), an unsupported frame, and,
  stricter than PX4, any field it uses that is not a finite number (PX4 would fly on NaN as
  "unset"; a NaN here is a malformed message) or a position latitude/longitude off the sphere.

A refused message is not proof of life; the caller counts and reports it.
The terrain frame (11) takes the ground as the landing site's plane (``ground_alt_enu_m``):
the vehicle has no terrain database, and the site is flat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from fcu.guidance.setpoint_follower import OptVec3, SetpointTarget
from sim_bridge.common.frames import (
    euler_zyx_from_quat,
    frd_to_flu,
    quat_from_euler_zyx,
    quat_ned_frd_to_enu_flu,
    quat_normalize,
    quat_rotate,
)
from sim_bridge.common.geodesy import DEGE7_PER_DEG, GeoPoint, LocalTangentPlane
from sim_bridge.common.state import Vec3

FRAME_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED  # 1
FRAME_BODY_NED = mavlink2.MAV_FRAME_BODY_NED  # 8
FRAME_GLOBAL_INT = mavlink2.MAV_FRAME_GLOBAL_INT  # 5
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # 6
FRAME_GLOBAL_TERRAIN_ALT_INT = mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT  # 11
LOCAL_FRAMES = frozenset({FRAME_LOCAL_NED, FRAME_BODY_NED})
GLOBAL_FRAMES = frozenset(
    {FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT_INT}
)

IGNORE_POS = (1, 2, 4)  # POSITION_TARGET_TYPEMASK_X/Y/Z_IGNORE
IGNORE_VEL = (8, 16, 32)
IGNORE_ACC = (64, 128, 256)
FORCE_SET = 512
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048

LOCAL_NAME = "SET_POSITION_TARGET_LOCAL_NED"
GLOBAL_NAME = "SET_POSITION_TARGET_GLOBAL_INT"


@dataclass(frozen=True, slots=True)
class Refusal:
    """Why a setpoint message is not flown: ``kind`` names the rule (for counting), ``text``
    is the STATUSTEXT sentence."""

    kind: str
    text: str


@dataclass(frozen=True, slots=True)
class LocalNedSetpoint:
    """The fields of SET_POSITION_TARGET_LOCAL_NED (NED / body FRD-heading, SI units)."""

    frame: int
    type_mask: int
    pos_ned_m: Vec3
    vel_ned_mps: Vec3
    acc_ned_mps2: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class GlobalIntSetpoint:
    """The fields of SET_POSITION_TARGET_GLOBAL_INT (lat/lon degE7, alt m, NED rates)."""

    frame: int
    type_mask: int
    lat_int: int
    lon_int: int
    alt_m: float
    vel_ned_mps: Vec3
    acc_ned_mps2: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float


def _ignored(mask: int, bit: int) -> bool:
    return bool(mask & bit)


def _per_axis(values: Vec3, bits: tuple[int, int, int], mask: int) -> OptVec3 | None:
    """The axes whose ignore bit is clear (None where set); None when every axis is ignored."""
    axes = tuple(
        None if _ignored(mask, bit) else float(v) for v, bit in zip(values, bits, strict=True)
    )
    if all(a is None for a in axes):
        return None
    return (axes[0], axes[1], axes[2])


def _whole(values: Vec3, bits: tuple[int, int, int], mask: int) -> Vec3 | None:
    """The vector if none of its ignore bits is set, else None (PX4's all-or-nothing)."""
    if any(_ignored(mask, bit) for bit in bits):
        return None
    return (float(values[0]), float(values[1]), float(values[2]))


def _ned_to_enu_axes(v: OptVec3 | None) -> OptVec3 | None:
    if v is None:
        return None
    return (v[1], v[0], None if v[2] is None else -v[2])


def _not_finite(name: str, fields: dict[str, OptVec3 | float | None]) -> Refusal | None:
    for field, value in fields.items():
        values = value if isinstance(value, tuple) else (value,)
        if any(v is not None and not math.isfinite(v) for v in values):
            return Refusal("not finite", f"{name} refused: {field} is not a finite number")
    return None


def _finish(
    name: str,
    mask: int,
    pos_enu: OptVec3 | None,
    vel_enu: OptVec3 | None,
    acc_enu: OptVec3 | None,
    yaw_rad: float,
    yaw_rate_rad_s: float,
) -> SetpointTarget | Refusal:
    """The checks every setpoint passes, then the target."""
    raw_yaw = None if _ignored(mask, IGNORE_YAW) else float(yaw_rad)
    raw_rate = None if _ignored(mask, IGNORE_YAW_RATE) else float(yaw_rate_rad_s)
    bad = _not_finite(
        name,
        {
            "position": pos_enu,
            "velocity": vel_enu,
            "acceleration": acc_enu,
            "yaw": raw_yaw,
            "yaw rate": raw_rate,
        },
    )
    if bad is not None:
        return bad
    if acc_enu is not None and _ignored(mask, FORCE_SET):
        return Refusal("force", f"{name} refused: force setpoints are not supported (mask bit 512)")
    if pos_enu is None and vel_enu is None and acc_enu is None:
        return Refusal(
            "nothing set",
            f"{name} invalid: no position, velocity or acceleration set (type_mask {mask})",
        )
    return SetpointTarget(
        pos_enu_m=pos_enu,
        vel_enu_mps=vel_enu,
        acc_enu_mps2=acc_enu,
        yaw_rad=None if raw_yaw is None else math.pi / 2.0 - raw_yaw,
        yaw_rate_rad_s=None if raw_rate is None else -raw_rate,
    )


def decode_local_ned(msg: LocalNedSetpoint, euler_enu_rad: Vec3) -> SetpointTarget | Refusal:
    """SET_POSITION_TARGET_LOCAL_NED as a target; ``euler_enu_rad`` is the vehicle's attitude
    (ZYX, ENU/FLU), which BODY_NED velocities and accelerations are turned by."""
    mask = int(msg.type_mask)
    if msg.frame not in LOCAL_FRAMES:
        return Refusal(
            "frame", f"{LOCAL_NAME} coordinate frame {msg.frame} unsupported (only 1 and 8)"
        )
    if msg.frame == FRAME_LOCAL_NED:
        pos = _ned_to_enu_axes(_per_axis(msg.pos_ned_m, IGNORE_POS, mask))
        vel = _ned_to_enu_axes(_per_axis(msg.vel_ned_mps, IGNORE_VEL, mask))
        acc = _ned_to_enu_axes(_per_axis(msg.acc_ned_mps2, IGNORE_ACC, mask))
        return _finish(LOCAL_NAME, mask, pos, vel, acc, msg.yaw_rad, msg.yaw_rate_rad_s)
    # BODY_NED: no position; velocity turned by the heading, acceleration by the attitude
    vel_body = _whole(msg.vel_ned_mps, IGNORE_VEL, mask)
    acc_body = _whole(msg.acc_ned_mps2, IGNORE_ACC, mask)
    vel: OptVec3 | None = None
    acc: OptVec3 | None = None
    heading_enu = euler_enu_rad[2]
    if vel_body is not None and all(map(math.isfinite, vel_body)):
        forward, right, down = vel_body
        # body x forward, y right; in ENU forward is (cos psi, sin psi), right (sin psi, -cos psi)
        c, s = math.cos(heading_enu), math.sin(heading_enu)
        vel = (forward * c + right * s, forward * s - right * c, -down)
    elif vel_body is not None:
        vel = vel_body  # not finite: refused below
    if acc_body is not None and all(map(math.isfinite, acc_body)):
        q_enu_flu = quat_from_euler_zyx(*euler_enu_rad)
        acc = quat_rotate(q_enu_flu, frd_to_flu(acc_body))
    elif acc_body is not None:
        acc = acc_body
    return _finish(LOCAL_NAME, mask, None, vel, acc, msg.yaw_rad, msg.yaw_rate_rad_s)


def decode_global_int(
    msg: GlobalIntSetpoint, ltp: LocalTangentPlane, ground_alt_enu_m: float = 0.0
) -> SetpointTarget | Refusal:
    """SET_POSITION_TARGET_GLOBAL_INT as a target in the local ENU frame around ``ltp``'s home."""
    mask = int(msg.type_mask)
    pos: OptVec3 | None = None
    if _whole((0.0, 0.0, 0.0), IGNORE_POS, mask) is not None:
        if msg.frame not in GLOBAL_FRAMES:
            return Refusal(
                "frame", f"{GLOBAL_NAME} invalid coordinate frame {msg.frame} (only 5, 6 and 11)"
            )
        if not math.isfinite(msg.alt_m):
            return Refusal("not finite", f"{GLOBAL_NAME} refused: altitude is not a finite number")
        lat, lon = msg.lat_int / DEGE7_PER_DEG, msg.lon_int / DEGE7_PER_DEG
        try:
            east, north, _ = ltp.to_enu(GeoPoint(lat, lon, ltp.home.alt_m))
        except ValueError as exc:
            return Refusal("position", f"{GLOBAL_NAME} refused: {exc}")
        if msg.frame == FRAME_GLOBAL_INT:
            up = msg.alt_m - ltp.home.alt_m
        elif msg.frame == FRAME_GLOBAL_RELATIVE_ALT_INT:
            up = msg.alt_m
        else:
            up = ground_alt_enu_m + msg.alt_m
        pos = (east, north, up)
    vel = _ned_to_enu_axes(_per_axis(msg.vel_ned_mps, IGNORE_VEL, mask))
    acc = _ned_to_enu_axes(_per_axis(msg.acc_ned_mps2, IGNORE_ACC, mask))
    return _finish(GLOBAL_NAME, mask, pos, vel, acc, msg.yaw_rad, msg.yaw_rate_rad_s)


# SET_ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK)
IGNORE_ROLL_RATE = 1
IGNORE_PITCH_RATE = 2
IGNORE_YAW_RATE_BODY = 4
THRUST_BODY_SET = 32
IGNORE_THROTTLE = 64
IGNORE_ATTITUDE = 128
ATTITUDE_NAME = "SET_ATTITUDE_TARGET"
MIN_QUATERNION_NORM = 1e-3  # PX4's documented check: a zero quaternion is no attitude


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """The fields of SET_ATTITUDE_TARGET: q (w, x, y, z) of body FRD in NED, FRD body rates
    (rad/s) and the normalised collective thrust (0..1)."""

    type_mask: int
    q_ned_frd: tuple[float, float, float, float]
    body_rates_frd_rad_s: Vec3
    thrust: float


def decode_attitude(
    msg: AttitudeSetpoint, gravity_mps2: float, hover_thrust: float
) -> SetpointTarget | Refusal:
    """SET_ATTITUDE_TARGET with an attitude and a thrust, as the acceleration they ask for.

    The coaxial vehicle's flat law flies accelerations, not attitudes: the thrust along the
    attitude's body up axis, thrust / ``hover_thrust`` times g_m (PX4's raw collective thrust
    with MPC_THR_HOVER at hover), less gravity, is an acceleration setpoint in ENU, and the
    attitude's heading its yaw. The reference generator then keeps it within NAV_ACCEL (so the
    tilt within its limit) and NAV_SPEED: a held attitude accelerates the vehicle up to the
    speed limit and no further, as a pilot's stick would not. Refused: body-rate setpoints
    (attitude ignored: :mod:`fcu.offboard.body_rates` turns them into an attitude first), a
    thrust vector (THRUST_BODY_SET), no thrust, a thrust outside 0..1, a quaternion that is not
    finite or (almost) zero.
    """
    mask = int(msg.type_mask)
    if mask & IGNORE_ATTITUDE:
        return Refusal("rates", f"{ATTITUDE_NAME} refused: body rates without their attitude")
    if mask & THRUST_BODY_SET:
        return Refusal("thrust", f"{ATTITUDE_NAME} refused: a thrust vector is not supported")
    if mask & IGNORE_THROTTLE:
        return Refusal("thrust", f"{ATTITUDE_NAME} refused: no thrust (throttle ignored)")
    q = tuple(float(c) for c in msg.q_ned_frd)
    if not all(map(math.isfinite, q)) or math.sqrt(sum(c * c for c in q)) < MIN_QUATERNION_NORM:
        return Refusal("not finite", f"{ATTITUDE_NAME} refused: the quaternion is not an attitude")
    thrust = float(msg.thrust)
    if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        return Refusal("thrust", f"{ATTITUDE_NAME} refused: thrust {thrust!r} is not in 0..1")
    yaw_rate = None
    if not mask & IGNORE_YAW_RATE_BODY:
        rate = float(msg.body_rates_frd_rad_s[2])
        if not math.isfinite(rate):
            return Refusal("not finite", f"{ATTITUDE_NAME} refused: yaw rate is not a number")
        yaw_rate = -rate  # FRD z is down: a positive FRD yaw rate turns clockwise from above
    q_enu_flu = quat_normalize(quat_ned_frd_to_enu_flu((q[0], q[1], q[2], q[3])))
    up_enu = quat_rotate(q_enu_flu, (0.0, 0.0, 1.0))
    specific = thrust / hover_thrust * gravity_mps2
    acc = (specific * up_enu[0], specific * up_enu[1], specific * up_enu[2] - gravity_mps2)
    heading = euler_zyx_from_quat(q_enu_flu)[2]
    return SetpointTarget(acc_enu_mps2=acc, yaw_rad=heading, yaw_rate_rad_s=yaw_rate)
