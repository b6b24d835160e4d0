"""Measurement models: for each aid source the rows H, innovations, noise variances and gate.

Range (slant range along the body down axis to flat ground at ``ground_alt_m``):
h = (z - ground) / c with c = R[2][2] = cos(roll) cos(pitch), the world-up component of the
body up axis b = R e3. A world-frame attitude error dtheta moves b by dtheta x b, so
dc = dtheta_x b_y - dtheta_y b_x and dh/ddtheta = -(z - ground) / c^2 (b_y, -b_x, 0).
Noise std EKF2_RNG_NOISE + EKF2_RNG_SFE x range.

Vision position and velocity: the fix rotated from the odometry frame into ENU (its known
heading), H = I on the position / velocity block; noise variance the message's, floored by
EKF2_EVP_NOISE^2 / EKF2_EVV_NOISE^2 (EKF2_EV_NOISE_MD = 0, navigation.md §2.3).

Vision yaw: psi = atan2(c_y, c_x) of the body x axis c = R e1; dpsi/ddtheta =
(-c_x c_z, -c_y c_z, c_x^2 + c_y^2) / (c_x^2 + c_y^2).
"""

from __future__ import annotations

import math

import numpy as np

from fcu.estimation.error_state import ATT, N_ERR, POS, VEL, ErrorStateFilter
from sim_bridge.common.frames import quat_rotate, wrap_pi
from sim_bridge.common.state import Vec3

MIN_COS_TILT = 0.5  # beyond 60 deg of tilt the slant range is not fused: its geometry is poor

_I3_ROWS = {}
for _first in (POS, VEL):
    _rows = np.zeros((3, N_ERR))
    _rows[0, _first] = _rows[1, _first + 1] = _rows[2, _first + 2] = 1.0
    _I3_ROWS[_first] = _rows


def range_model(
    ekf: ErrorStateFilter, distance_m: float, ground_alt_m: float, noise_m: float, scale: float
) -> tuple[np.ndarray, list[float], list[float]] | None:
    """Rows, innovation and variance of one slant range, or None when the geometry is poor."""
    b = quat_rotate(ekf.q_enu_flu, (0.0, 0.0, 1.0))
    c = b[2]
    if c < MIN_COS_TILT:
        return None
    height = ekf.pos_enu_m[2] - ground_alt_m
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
) -> tuple[np.ndarray, list[float], list[float]]:
    """Rows of a direct 3-vector measurement of the block at ``first``, on ``axes``."""
    rows = _I3_ROWS[first][list(axes)]
    innovations = [measured_enu[i] - predicted_enu[i] for i in axes]
    return rows, innovations, [variance] * len(axes)


def yaw_model(
    ekf: ErrorStateFilter, yaw_enu_rad: float, variance: float
) -> tuple[np.ndarray, list[float], list[float]] | None:
    """Rows of a heading measurement, or None near the vertical (heading undefined)."""
    cx, cy, cz = quat_rotate(ekf.q_enu_flu, (1.0, 0.0, 0.0))
    n = cx * cx + cy * cy
    if n < 0.25:  # the body x axis within 60 deg of the vertical
        return None
    rows = np.zeros((1, N_ERR))
    rows[0, ATT] = -cx * cz / n
    rows[0, ATT + 1] = -cy * cz / n
    rows[0, ATT + 2] = 1.0
    return rows, [wrap_pi(yaw_enu_rad - math.atan2(cy, cx))], [variance]
