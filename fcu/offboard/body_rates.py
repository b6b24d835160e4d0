"""Body-rate setpoints (SET_ATTITUDE_TARGET with the attitude ignored: MAVSDK's
``set_attitude_rate``) as the attitude they turn the vehicle to.

PX4 flies them with its rate controller. The coaxial vehicle's flat law flies accelerations,
so the rates are integrated into an attitude target over the simulated time between
setpoints, starting (when a rate stream starts, or resumes after ``RESTART_S`` without one)
from the attitude of the acceleration the vehicle is flying (:func:`reference_attitude`:
level in a hover), not from its measured attitude, which also leans into the wind: taken as
a setpoint, that lean would be flown as an acceleration downwind. The target and the thrust
are then flown as an attitude setpoint is (:func:`fcu.offboard.setpoints.decode_attitude`:
the acceleration they ask for, within NAV_ACCEL and NAV_SPEED), and the body yaw rate is its
yaw-rate feed-forward. The target's roll and pitch are held within the tilt NAV_ACCEL allows,
atan(a / g_m): the reference would not follow a steeper one, and a target run off beyond it
would first have to be turned back before the vehicle answered a reversed rate.

Frames: the quaternion is body FRD in NED (MAVLink's), the rates body FRD (rad/s).
"""

from __future__ import annotations

import math

from fcu.guidance.reference import FlatReference
from fcu.offboard.setpoints import (
    ATTITUDE_NAME,
    IGNORE_ATTITUDE,
    IGNORE_PITCH_RATE,
    IGNORE_ROLL_RATE,
    IGNORE_YAW_RATE_BODY,
    AttitudeSetpoint,
    Refusal,
)
from sim_bridge.common.frames import (
    euler_enu_flu_to_ned_frd,
    euler_zyx_from_quat,
    quat_from_euler_zyx,
    quat_multiply,
    quat_normalize,
)
from sim_bridge.common.state import Vec3, VehicleState

Quat = tuple[float, float, float, float]

RESTART_S = 0.5  # a rate stream silent this long (simulated) starts again


def reference_attitude(acc_enu_mps2: Vec3, yaw_enu_rad: float, gravity_mps2: float) -> Quat:
    """The attitude (body FRD in NED) whose thrust axis gives ``acc_enu_mps2`` against
    gravity, at the heading ``yaw_enu_rad``: what an attitude setpoint of that acceleration
    would be (the inverse of :func:`fcu.offboard.setpoints.decode_attitude`'s direction)."""
    ax, ay, az = acc_enu_mps2
    az += gravity_mps2
    c, s = math.cos(yaw_enu_rad), math.sin(yaw_enu_rad)
    fx, fy = c * ax + s * ay, -s * ax + c * ay  # in the heading frame (x forward, y left)
    if az <= 0.0:  # no thrust up (a free fall asked for): level is the nearest attitude
        fx = fy = 0.0
        az = 1.0
    pitch = math.atan2(fx, az)
    roll = math.atan2(-fy, math.hypot(fx, az))
    return quat_from_euler_zyx(*euler_enu_flu_to_ned_frd((roll, pitch, yaw_enu_rad)))


def start_attitude(
    reference: FlatReference | None, vehicle: VehicleState | None, gravity_mps2: float
) -> Quat | None:
    """Where a rate stream starts turning from: the attitude of the acceleration being flown
    (``reference``), on the ground the vehicle's attitude, None without either."""
    if reference is not None:
        return reference_attitude(reference.acc_enu_mps2, reference.yaw_rad, gravity_mps2)
    if vehicle is not None:
        return quat_from_euler_zyx(*euler_enu_flu_to_ned_frd(vehicle.euler_rad))
    return None


class RateIntegrator:
    """The attitude target a body-rate stream has turned to."""

    __slots__ = ("_q_ned_frd", "_t_s")

    def __init__(self) -> None:
        self._q_ned_frd: Quat | None = None
        self._t_s = -math.inf

    def attitude(
        self, t_s: float, rates_frd_rad_s: Vec3, start_q_ned_frd: Quat, tilt_max_rad: float
    ) -> Quat:
        """The target after the rates held since the last setpoint (from ``start_q_ned_frd``
        at a start), its roll and pitch within ``tilt_max_rad``."""
        q = self._q_ned_frd
        dt_s = t_s - self._t_s
        if q is None or not 0.0 <= dt_s <= RESTART_S:
            q, dt_s = start_q_ned_frd, 0.0
        wx, wy, wz = rates_frd_rad_s
        angle = math.sqrt(wx * wx + wy * wy + wz * wz) * dt_s
        if angle > 0.0:
            k = math.sin(0.5 * angle) / (angle / dt_s)
            q = quat_multiply(q, (math.cos(0.5 * angle), wx * k, wy * k, wz * k))
        roll, pitch, yaw = euler_zyx_from_quat(quat_normalize(q))
        limit = tilt_max_rad
        q = quat_from_euler_zyx(max(-limit, min(limit, roll)), max(-limit, min(limit, pitch)), yaw)
        self._q_ned_frd, self._t_s = q, t_s
        return q


def rates_as_attitude(
    msg: AttitudeSetpoint,
    integrator: RateIntegrator,
    t_s: float,
    start_q_ned_frd: Quat | None,
    tilt_max_rad: float,
) -> AttitudeSetpoint | Refusal:
    """A body-rate SET_ATTITUDE_TARGET as the attitude setpoint of its integrated target (an
    ignored rate is zero), ``start_q_ned_frd`` the attitude a (re)start turns from
    (:func:`start_attitude`); refused when a rate in use is not finite or there is no
    attitude yet to start from."""
    mask = int(msg.type_mask)
    rates = []
    for axis, bit in enumerate((IGNORE_ROLL_RATE, IGNORE_PITCH_RATE, IGNORE_YAW_RATE_BODY)):
        rate = 0.0 if mask & bit else float(msg.body_rates_frd_rad_s[axis])
        if not math.isfinite(rate):
            return Refusal("rates", f"{ATTITUDE_NAME} refused: a body rate is not a number")
        rates.append(rate)
    if start_q_ned_frd is None:
        return Refusal("rates", f"{ATTITUDE_NAME} refused: no attitude yet to turn from")
    q = integrator.attitude(t_s, (rates[0], rates[1], rates[2]), start_q_ned_frd, tilt_max_rad)
    return AttitudeSetpoint(mask & ~IGNORE_ATTITUDE, q, msg.body_rates_frd_rad_s, msg.thrust)
