"""The error-state Kalman filter: nominal state, 15-state error covariance, prediction, fusion.

Nominal state (navigation.md §2.1, PX4 EKF2's without magnetometer, wind and terrain):
``q_enu_flu`` (rotates body FLU vectors into world ENU), ``vel_enu_mps``, ``pos_enu_m``,
``gyro_bias_flu_rad_s``, ``accel_bias_flu_mps2`` (both in body FLU: a measured FLU rate or
specific force minus the bias is the true one, plus noise).

Error state, 15 values in this order: attitude error dtheta (rad, a small rotation in world
ENU: q_true = exp(dtheta) * q_nominal), velocity, position, gyro bias, accelerometer bias.
Its linearised dynamics, with R = R(q_enu_flu) and f the bias-corrected specific force (FLU):

    dtheta' = -R dbg,   dv' = -[R f]x dtheta - R dba,   dp' = dv,   dbg' = w_bg,  dba' = w_ba,

discretised to first order, F = I + A dt, P <- F P F^T + Q. Q is diagonal: the EKF2_GYR_NOISE
and EKF2_ACC_NOISE stds per sample integrated over dt (they are isotropic, so R Q R^T = Q) and
the bias walks EKF2_GYR_B_NOISE dt, EKF2_ACC_B_NOISE dt.

A fusion takes the rows of one measurement (H, innovation, noise variance, gate) and gates
them together: each axis's test ratio y^2 / (gate^2 S) with S = H P H^T + R; if any exceeds 1
the whole measurement is rejected (as EKF2's aid sources are). Accepted axes are fused one
after another (scalar updates, Joseph form is not needed with the symmetrising step) and the
accumulated error is injected into the nominal state at the end. The covariance reset of the
attitude injection (a Jacobian of I - [dtheta/2]x) is taken as I: dtheta stays below the
tilt gate's reach of a few milliradians per fusion.
"""

from __future__ import annotations

import math

import numpy as np

from fcu.estimation.ekf_params import EkfParams
from sim_bridge.common.frames import quat_multiply, quat_normalize, quat_rotate
from sim_bridge.common.state import Vec3

Quat = tuple[float, float, float, float]

N_ERR = 15
ATT, VEL, POS, BG, BA = 0, 3, 6, 9, 12


def quat_from_rotation_vector(rv: Vec3) -> Quat:
    """The unit quaternion (w, x, y, z) of the rotation vector ``rv`` (axis times angle, rad)."""
    angle = math.sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2])
    if angle < 1e-9:  # second-order accurate, and no division by ~0
        return quat_normalize((1.0, 0.5 * rv[0], 0.5 * rv[1], 0.5 * rv[2]))
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), s * rv[0], s * rv[1], s * rv[2])


def rotation_matrix(q_enu_flu: Quat) -> np.ndarray:
    """R with R @ v_flu = v_enu, its columns the body axes rotated by ``quat_rotate``."""
    cols = (
        quat_rotate(q_enu_flu, (1.0, 0.0, 0.0)),
        quat_rotate(q_enu_flu, (0.0, 1.0, 0.0)),
        quat_rotate(q_enu_flu, (0.0, 0.0, 1.0)),
    )
    return np.array(cols).T


def _skew(v: Vec3) -> list[list[float]]:
    return [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]


class ErrorStateFilter:
    """Nominal state and error covariance at ``time_usec`` (the fusion horizon)."""

    def __init__(
        self,
        params: EkfParams,
        gravity_mps2: float,
        *,
        time_usec: int,
        q_enu_flu: Quat,
        pos_enu_m: Vec3,
        gyro_bias_flu_rad_s: Vec3 = (0.0, 0.0, 0.0),
        tilt_sigma_rad: float | None = None,
        yaw_sigma_rad: float = 0.05,
    ) -> None:
        if not (math.isfinite(gravity_mps2) and gravity_mps2 > 0.0):
            raise ValueError(f"gravity must be finite and > 0, got {gravity_mps2}")
        self.params = params
        self.gravity_mps2 = float(gravity_mps2)
        self.time_usec = int(time_usec)
        self.q_enu_flu: Quat = quat_normalize(q_enu_flu)
        self.vel_enu_mps: Vec3 = (0.0, 0.0, 0.0)
        self.pos_enu_m: Vec3 = tuple(float(x) for x in pos_enu_m)  # type: ignore[assignment]
        self.gyro_bias_flu_rad_s: Vec3 = gyro_bias_flu_rad_s
        self.accel_bias_flu_mps2: Vec3 = (0.0, 0.0, 0.0)
        tilt = params.tilt_init_rad if tilt_sigma_rad is None else tilt_sigma_rad
        p0 = [tilt**2, tilt**2, yaw_sigma_rad**2]
        p0 += [0.01] * 3 + [0.01] * 3  # at rest on the pad, where it is placed: 0.1 m(/s) 1-sigma
        p0 += [params.gyro_bias_init_rad_s**2] * 3 + [params.accel_bias_init_mps2**2] * 3
        self.P = np.diag(p0)
        self._F = np.eye(N_ERR)
        self._q_cache_dt = -1.0
        self._Q = np.zeros(N_ERR)

    # ---- prediction ----

    def _process_noise(self, dt_s: float) -> np.ndarray:
        if dt_s != self._q_cache_dt:
            p = self.params
            self._Q = np.array(
                [(p.gyro_noise_rad_s * dt_s) ** 2] * 3
                + [(p.accel_noise_mps2 * dt_s) ** 2] * 3
                + [0.0] * 3
                + [(p.gyro_bias_noise * dt_s) ** 2] * 3
                + [(p.accel_bias_noise * dt_s) ** 2] * 3
            )
            self._q_cache_dt = dt_s
        return self._Q

    def predict(
        self, accel_flu_mps2: Vec3, gyro_flu_rad_s: Vec3, dt_s: float, time_usec: int
    ) -> None:
        """Propagate over ``dt_s`` with one IMU sample (body FLU) ending at ``time_usec``."""
        bg, ba = self.gyro_bias_flu_rad_s, self.accel_bias_flu_mps2
        w = (gyro_flu_rad_s[0] - bg[0], gyro_flu_rad_s[1] - bg[1], gyro_flu_rad_s[2] - bg[2])
        f_flu = (
            accel_flu_mps2[0] - ba[0],
            accel_flu_mps2[1] - ba[1],
            accel_flu_mps2[2] - ba[2],
        )
        R = rotation_matrix(self.q_enu_flu)
        f_enu = quat_rotate(self.q_enu_flu, f_flu)
        acc = (f_enu[0], f_enu[1], f_enu[2] - self.gravity_mps2)
        v0, p0 = self.vel_enu_mps, self.pos_enu_m
        v1 = (v0[0] + acc[0] * dt_s, v0[1] + acc[1] * dt_s, v0[2] + acc[2] * dt_s)
        self.pos_enu_m = (
            p0[0] + 0.5 * (v0[0] + v1[0]) * dt_s,
            p0[1] + 0.5 * (v0[1] + v1[1]) * dt_s,
            p0[2] + 0.5 * (v0[2] + v1[2]) * dt_s,
        )
        self.vel_enu_mps = v1
        dq = quat_from_rotation_vector((w[0] * dt_s, w[1] * dt_s, w[2] * dt_s))
        self.q_enu_flu = quat_normalize(quat_multiply(self.q_enu_flu, dq))
        self.time_usec = int(time_usec)

        F = self._F
        Rdt = R * (-dt_s)
        F[ATT : ATT + 3, BG : BG + 3] = Rdt
        F[VEL : VEL + 3, ATT : ATT + 3] = np.array(_skew(f_enu)) * (-dt_s)
        F[VEL : VEL + 3, BA : BA + 3] = Rdt
        F[POS, VEL] = F[POS + 1, VEL + 1] = F[POS + 2, VEL + 2] = dt_s
        P = F @ self.P @ F.T
        P[np.diag_indices(N_ERR)] += self._process_noise(dt_s)
        self.P = P

    # ---- fusion ----

    def test_ratios(
        self, rows: np.ndarray, innovations: list[float], variances: list[float], gate_sd: float
    ) -> tuple[list[float], list[float]]:
        """Innovation variances S and test ratios y^2 / (gate^2 S) of the rows, on the
        current covariance."""
        PHt = self.P @ rows.T
        s_diag = np.einsum("ij,ji->i", rows, PHt) + np.asarray(variances)
        s_list = s_diag.tolist()
        ratios = [y * y / (gate_sd * gate_sd * s) for y, s in zip(innovations, s_list, strict=True)]
        return s_list, ratios

    def fuse(self, rows: np.ndarray, innovations: list[float], variances: list[float]) -> None:
        """Scalar updates of the rows (innovations against the state before this call), then
        one injection of the accumulated error."""
        dx = np.zeros(N_ERR)
        P = self.P
        for i in range(rows.shape[0]):
            h = rows[i]
            ph = P @ h
            s = float(h @ ph) + variances[i]
            if not (s > 0.0 and math.isfinite(s)):
                continue
            k = ph / s
            y = innovations[i] - float(h @ dx)
            dx += k * y
            P = P - np.outer(k, ph)
        self.P = 0.5 * (P + P.T)
        self._inject(dx.tolist())

    def _inject(self, dx: list[float]) -> None:
        dq = quat_from_rotation_vector((dx[0], dx[1], dx[2]))
        self.q_enu_flu = quat_normalize(quat_multiply(dq, self.q_enu_flu))
        v, p = self.vel_enu_mps, self.pos_enu_m
        self.vel_enu_mps = (v[0] + dx[3], v[1] + dx[4], v[2] + dx[5])
        self.pos_enu_m = (p[0] + dx[6], p[1] + dx[7], p[2] + dx[8])
        lim_g, lim_a = self.params.gyro_bias_limit_rad_s, self.params.accel_bias_limit_mps2
        bg, ba = self.gyro_bias_flu_rad_s, self.accel_bias_flu_mps2
        self.gyro_bias_flu_rad_s = tuple(  # type: ignore[assignment]
            min(lim_g, max(-lim_g, bg[i] + dx[9 + i])) for i in range(3)
        )
        self.accel_bias_flu_mps2 = tuple(  # type: ignore[assignment]
            min(lim_a, max(-lim_a, ba[i] + dx[12 + i])) for i in range(3)
        )

    def std(self, first: int) -> Vec3:
        """1-sigma of the three error states from index ``first`` (ATT, VEL, POS, BG, BA)."""
        d = np.sqrt(np.maximum(np.diagonal(self.P)[first : first + 3], 0.0)).tolist()
        return (d[0], d[1], d[2])


def rotation_vector_from_quat(q: Quat) -> Vec3:
    """The rotation vector (rad) of the unit quaternion ``q``, taking the short way round."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-9:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(s, w) / s
    return (k * x, k * y, k * z)
