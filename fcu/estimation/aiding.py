"""Measurement models: for each aid source the rows H, innovations and noise variances.

Each model predicts the measurement at its own time ``t_fuse``, which the fusion step passes
up to one EKF2_PREDICT_US behind the filter: position and height are moved back along the
velocity by ``lag_s``, and the velocity along the last prediction step's acceleration (at
1 m/s^2, a 15 degree bank, 10 ms are 1 cm/s: a third of the odometry's noise, along the
acceleration, where the filter would read it as tilt); the rest changes by far less than its
noise in 10 ms.

Range (slant range along the body down axis to flat ground at ``ground_alt_m``):
h = (z - ground) / c with c = R[2][2] = cos(roll) cos(pitch), the world-up component of the
body up axis b = R e3. A world-frame attitude error dtheta moves b by dtheta x b, so
dc = dtheta_x b_y - dtheta_y b_x and dh/ddtheta = -(z - ground) / c^2 (b_y, -b_x, 0).
Noise std EKF2_RNG_NOISE + EKF2_RNG_SFE x range.

While the odometry does not aid the horizontal states (below its 1 m floor, or lost), the
range corrects the vertical channel only (``RANGE_CORRECTS``: vertical velocity and position,
the body-z accelerometer bias and the odometry's height offset), in an update that keeps the
covariance consistent with that gain (``ErrorStateFilter.fuse``); the attitude rows stay in
H, so the tilt's uncertainty is in the innovation's variance. With the full gain there, the
2.5 cm range drove the unobserved horizontal states: the tilt is 3 deg uncertain after the
pad (EKF2_ABIAS_INIT 0.2 m/s^2 over Mars gravity cannot be told from tilt at rest), and that
uncertainty times the horizontal velocity's, over the range's small variance, made gains of
1-10 m/s per metre of range innovation into the horizontal velocity. The estimate of a
vehicle held still at 0.6 m ran off by metres within 10 s, and flown on, the vehicle rolled
over 3-5 s into such a hover. Aided, the full gain is kept: there the slant range's tilt
information helps tell the tilt from the accelerometer bias (kept from the aided flight as
well, a campaign run with a 0.33 m/s^2 bias reached 0.7 m of error instead of 0.35 m).

Vision position and velocity, after the fix is turned from the odometry frame into ENU by its
known heading (VisionFrame): the odometry drifts, so it measures the truth through its frame's
offset, the position offset b and the heading offset dpsi (turning about home, the ENU
origin, as :mod:`sim_bridge.sensors.vio` and MAVeN's long-baseline drift do),

    pos = Rz(dpsi) p + b,   vel = Rz(dpsi) v,   yaw = psi + dpsi,

so dpos/dp = Rz(dpsi), dpos/db = I, dpos/ddpsi = Rz'(dpsi) p = (-s p_x - c p_y, c p_x - s p_y, 0)
(c, s = cos, sin dpsi), and the same for the velocity without b. Noise: EKF2_EVP_NOISE^2 /
EKF2_EVV_NOISE^2 / EKF2_EVA_NOISE^2, or with EKF2_EV_NOISE_MD 0 the message's variance floored
by them.

Vision yaw: psi = atan2(c_y, c_x) of the body x axis c = R e1; dpsi/ddtheta =
(-c_x c_z, -c_y c_z, c_x^2 + c_y^2) / (c_x^2 + c_y^2), and 1 on the heading offset.
"""

from __future__ import annotations

import math

import numpy as np

from fcu.estimation.error_state import ATT, BA, EVH, EVP, N_ERR, POS, VEL, ErrorStateFilter
from sim_bridge.common.frames import quat_rotate, wrap_pi
from sim_bridge.common.state import Vec3

MIN_COS_TILT = 0.5  # beyond 60 deg of tilt the slant range is not fused: its geometry is poor

RANGE_CORRECTS = np.zeros(N_ERR)
RANGE_CORRECTS[[VEL + 2, POS + 2, BA + 2, EVP + 2]] = 1.0

Model = tuple[np.ndarray, list[float], list[float]]

_I3_ROWS = {}
for _first in (POS, VEL):
    _rows = np.zeros((3, N_ERR))
    _rows[0, _first] = _rows[1, _first + 1] = _rows[2, _first + 2] = 1.0
    _I3_ROWS[_first] = _rows


def range_model(
    ekf: ErrorStateFilter,
    distance_m: float,
    ground_alt_m: float,
    noise_m: float,
    scale: float,
    lag_s: float = 0.0,
) -> Model | None:
    """Rows, innovation and variance of one slant range, or None when the geometry is poor."""
    b = quat_rotate(ekf.q_enu_flu, (0.0, 0.0, 1.0))
    c = b[2]
    if c < MIN_COS_TILT:
        return None
    height = ekf.pos_enu_m[2] - ekf.vel_enu_mps[2] * lag_s - ground_alt_m
    predicted = height / c
    rows = np.zeros((1, N_ERR))
    rows[0, POS + 2] = 1.0 / c
    k = -height / (c * c)
    rows[0, ATT] = k * b[1]
    rows[0, ATT + 1] = -k * b[0]
    sigma = noise_m + scale * max(0.0, distance_m)
    return rows, [distance_m - predicted], [sigma * sigma]


def vector_model(
    first: int, measured_enu: Vec3, predicted_enu: Vec3, variance: float, axes: tuple[int, ...]
) -> Model:
    """Rows of a direct 3-vector measurement of the block at ``first``, on ``axes``."""
    rows = _I3_ROWS[first][list(axes)]
    innovations = [measured_enu[i] - predicted_enu[i] for i in axes]
    return rows, innovations, [variance] * len(axes)


def vision_pos_model(
    ekf: ErrorStateFilter, pos_enu_m: Vec3, variance: float, axes: tuple[int, ...], lag_s: float
) -> Model:
    """Rows of an odometry position fix (turned into ENU) on ``axes``."""
    v = ekf.vel_enu_mps
    p = ekf.pos_enu_m
    px, py, pz = p[0] - v[0] * lag_s, p[1] - v[1] * lag_s, p[2] - v[2] * lag_s
    c, s = math.cos(ekf.ev_yaw_offset_rad), math.sin(ekf.ev_yaw_offset_rad)
    b = ekf.ev_pos_offset_m
    predicted = (c * px - s * py + b[0], s * px + c * py + b[1], pz + b[2])
    full = np.zeros((3, N_ERR))
    full[0, POS], full[0, POS + 1], full[0, EVP], full[0, EVH] = c, -s, 1.0, -s * px - c * py
    full[1, POS], full[1, POS + 1], full[1, EVP + 1], full[1, EVH] = s, c, 1.0, c * px - s * py
    full[2, POS + 2] = full[2, EVP + 2] = 1.0
    rows = full if len(axes) == 3 else full[list(axes)]
    return rows, [pos_enu_m[i] - predicted[i] for i in axes], [variance] * len(axes)


def vision_vel_model(
    ekf: ErrorStateFilter, vel_enu_mps: Vec3, variance: float, lag_s: float = 0.0
) -> Model:
    """Rows of an odometry velocity (turned into ENU), of ``lag_s`` before the filter."""
    v, a = ekf.vel_enu_mps, ekf.acc_enu_mps2
    vx, vy, vz = v[0] - a[0] * lag_s, v[1] - a[1] * lag_s, v[2] - a[2] * lag_s
    c, s = math.cos(ekf.ev_yaw_offset_rad), math.sin(ekf.ev_yaw_offset_rad)
    predicted = (c * vx - s * vy, s * vx + c * vy, vz)
    rows = np.zeros((3, N_ERR))
    rows[0, VEL], rows[0, VEL + 1], rows[0, EVH] = c, -s, -s * vx - c * vy
    rows[1, VEL], rows[1, VEL + 1], rows[1, EVH] = s, c, c * vx - s * vy
    rows[2, VEL + 2] = 1.0
    return rows, [vel_enu_mps[i] - predicted[i] for i in range(3)], [variance] * 3


def yaw_model(
    ekf: ErrorStateFilter, yaw_enu_rad: float, variance: float, *, through_frame: bool = True
) -> Model | None:
    """Rows of a heading (in ENU), or None near the vertical (heading undefined): the
    odometry's, seen through its frame's heading offset, or with ``through_frame`` False the
    vehicle's own (the heading held at rest)."""
    cx, cy, cz = quat_rotate(ekf.q_enu_flu, (1.0, 0.0, 0.0))
    n = cx * cx + cy * cy
    if n < 0.25:  # the body x axis within 60 deg of the vertical
        return None
    rows = np.zeros((1, N_ERR))
    rows[0, ATT] = -cx * cz / n
    rows[0, ATT + 1] = -cy * cz / n
    rows[0, ATT + 2] = 1.0
    predicted = math.atan2(cy, cx)
    if through_frame:
        rows[0, EVH] = 1.0
        predicted += ekf.ev_yaw_offset_rad
    return rows, [wrap_pi(yaw_enu_rad - predicted)], [variance]
