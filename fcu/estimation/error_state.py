"""The error-state Kalman filter: nominal state, 19-state error covariance, prediction, fusion.

Nominal state (navigation.md §2.1, PX4 EKF2's without magnetometer, wind and terrain, plus the
odometry's drift): ``q_enu_flu`` (rotates body FLU vectors into world ENU), ``vel_enu_mps``,
``pos_enu_m``, ``gyro_bias_flu_rad_s``, ``accel_bias_flu_mps2`` (both in body FLU: a measured
FLU rate or specific force minus the bias is the true one, plus noise), and the odometry
frame's offset: ``ev_pos_offset_m`` (b) and ``ev_yaw_offset_rad`` (dpsi), the odometry's
position and heading drift (:mod:`fcu.estimation.aiding` has the measurement model
m = Rz(dpsi) p + b).

Error state, 19 values in this order: attitude error dtheta (rad, a small rotation in world
ENU: q_true = exp(dtheta) * q_nominal), velocity, position, gyro bias, accelerometer bias,
odometry position offset, odometry heading offset. The filter predicts on summed IMU deltas
(EKF2_PREDICT_US, PX4's down-sampling): the delta angle da and delta velocity dv of body
FLU over dt. With R = R(q_enu_flu) at the start of the interval and dv_c = dv - ba dt,

    q <- q exp(da - bg dt),   v <- v + R dv_c - (0, 0, g) dt,   p <- p + (v_old + v) dt / 2,

and the error state's transition, to first order,

    dtheta <- dtheta - R dt dbg,   dv <- dv - [R dv_c]x dtheta - R dt dba,   dp <- dp + dt dv,

the biases and the offsets unchanged. Q is diagonal: (EKF2_GYR_NOISE dt)^2 and
(EKF2_ACC_NOISE dt)^2 (PX4's per-filter-step stds; isotropic, so R Q R^T = Q), the bias walks
(EKF2_GYR_B_NOISE dt)^2, (EKF2_ACC_B_NOISE dt)^2, and the offsets' random walks
EKF2_EV_PRW^2 dt and EKF2_EV_YRW^2 dt, the odometry's own drift.

A fusion takes the rows of one measurement (H, innovation, noise variance, gate) and gates
them together: each axis's test ratio y^2 / (gate^2 S) with S = H P H^T + R; if any exceeds 1
the whole measurement is rejected (as EKF2's aid sources are). Accepted rows are fused in one
update with S inverted in closed form (at most 3 rows: the same result as EKF2's scalar
updates one after another, the rows' noises being independent; Joseph form is not needed
with the symmetrising step), and the error is injected into the nominal state. An update
may be restricted to some of the error states (``fuse``'s ``corrects``): the rangefinder's,
while the odometry does not aid the horizontal states, corrects the vertical channel only
(:mod:`fcu.estimation.aiding` says why). The
covariance reset of the attitude injection (a Jacobian of I - [dtheta/2]x) is taken as I:
dtheta stays below the tilt gate's reach of a few milliradians per fusion.
"""

from __future__ import annotations

import math

import numpy as np

from fcu.estimation.ekf_params import EkfParams
from sim_bridge.common.frames import quat_multiply, quat_normalize
from sim_bridge.common.state import Vec3

Quat = tuple[float, float, float, float]

N_ERR = 19
ATT, VEL, POS, BG, BA, EVP, EVH = 0, 3, 6, 9, 12, 15, 18
_DIAG = np.arange(N_ERR) * (N_ERR + 1)  # flat indices of P's diagonal


def quat_from_rotation_vector(rv: Vec3) -> Quat:
    """The unit quaternion (w, x, y, z) of the rotation vector ``rv`` (axis times angle, rad)."""
    angle = math.sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2])
    if angle < 1e-9:  # second-order accurate, and no division by ~0
        return quat_normalize((1.0, 0.5 * rv[0], 0.5 * rv[1], 0.5 * rv[2]))
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), s * rv[0], s * rv[1], s * rv[2])


def rotation_rows(q: Quat) -> tuple[float, float, float, float, float, float, float, float, float]:
    """R(q) row by row (r11, r12, r13, r21, ..., r33), R @ v_flu = v_enu, for a unit q."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return (
        1.0 - 2.0 * (yy + zz),
        2.0 * (xy - wz),
        2.0 * (xz + wy),
        2.0 * (xy + wz),
        1.0 - 2.0 * (xx + zz),
        2.0 * (yz - wx),
        2.0 * (xz - wy),
        2.0 * (yz + wx),
        1.0 - 2.0 * (xx + yy),
    )


def rotation_matrix(q_enu_flu: Quat) -> np.ndarray:
    """R with R @ v_flu = v_enu."""
    return np.array(rotation_rows(q_enu_flu)).reshape(3, 3)


def _block_indices() -> np.ndarray:
    """Flat indices of F's time-varying entries, in the order ``predict`` writes them:
    the dtheta/dbg block, the dv/dtheta block, the dv/dba block, the dp/dv diagonal."""
    idx = []
    for r0, c0 in ((ATT, BG), (VEL, ATT), (VEL, BA)):
        idx += [(r0 + i) * N_ERR + c0 + j for i in range(3) for j in range(3)]
    idx += [(POS + i) * N_ERR + VEL + i for i in range(3)]
    return np.array(idx)


_F_INDEX = _block_indices()
_SMALL_DIAG = np.arange(3)


def _clamp(x: float, limit: float) -> float:
    return limit if x > limit else -limit if x < -limit else x


def _inverse(S: np.ndarray) -> np.ndarray | None:
    """S^-1 of a 1x1, 2x2 or 3x3 innovation covariance in floats (numpy's inv costs more than
    the arithmetic at this size), numpy's beyond; None when S is not positive definite."""
    n = S.shape[0]
    if n > 3:
        try:
            return np.linalg.inv(S)
        except np.linalg.LinAlgError:
            return None
    m = S.tolist()
    if n == 1:
        s = m[0][0]
        return np.array([[1.0 / s]]) if s > 0.0 and math.isfinite(s) else None
    if n == 2:
        (a, b), (c, d) = m
        det = a * d - b * c
        if not (a > 0.0 and det > 0.0 and math.isfinite(det)):
            return None
        return np.array([[d, -b], [-c, a]]) / det
    (a, b, c), (d, e, f), (g, h, i) = m
    c00, c01, c02 = e * i - f * h, c * h - b * i, b * f - c * e
    det = a * c00 + d * c01 + g * c02
    if not (a > 0.0 and det > 0.0 and math.isfinite(det)):
        return None
    return (
        np.array(
            [
                [c00, c01, c02],
                [f * g - d * i, a * i - c * g, c * d - a * f],
                [d * h - e * g, b * g - a * h, a * e - b * d],
            ]
        )
        / det
    )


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
        self.ev_pos_offset_m: Vec3 = (0.0, 0.0, 0.0)
        self.ev_yaw_offset_rad = 0.0
        # the world acceleration of the last prediction step, (v_new - v_old) / dt: what a
        # measurement of a moment within that step is moved back along (aiding's lag_s)
        self.acc_enu_mps2: Vec3 = (0.0, 0.0, 0.0)
        tilt = params.tilt_init_rad if tilt_sigma_rad is None else tilt_sigma_rad
        p0 = [tilt**2, tilt**2, yaw_sigma_rad**2]
        p0 += [0.01] * 3 + [0.01] * 3  # at rest on the pad, where it is placed: 0.1 m(/s) 1-sigma
        p0 += [params.gyro_bias_init_rad_s**2] * 3 + [params.accel_bias_init_mps2**2] * 3
        # the odometry starts at home, aligned with the pad's heading (VisionFrame): its offset
        # is what it drifts, grown by the walks from here on
        p0 += [1e-8] * 4
        self.P = np.diag(p0)
        self._F = np.eye(N_ERR)
        self._gated: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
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
                + [p.vision_pos_walk**2 * dt_s] * 3
                + [p.vision_yaw_walk**2 * dt_s]
            )
            self._q_cache_dt = dt_s
        return self._Q

    def predict(
        self, delta_angle_flu_rad: Vec3, delta_vel_flu_mps: Vec3, dt_s: float, time_usec: int
    ) -> None:
        """Propagate over ``dt_s`` with the summed IMU deltas (body FLU, biases not removed)
        of the interval ending at ``time_usec``."""
        bg, ba = self.gyro_bias_flu_rad_s, self.accel_bias_flu_mps2
        da, dv = delta_angle_flu_rad, delta_vel_flu_mps
        ax, ay, az = da[0] - bg[0] * dt_s, da[1] - bg[1] * dt_s, da[2] - bg[2] * dt_s
        fx, fy, fz = dv[0] - ba[0] * dt_s, dv[1] - ba[1] * dt_s, dv[2] - ba[2] * dt_s
        r = rotation_rows(self.q_enu_flu)
        ex = r[0] * fx + r[1] * fy + r[2] * fz  # R dv_c: world delta velocity
        ey = r[3] * fx + r[4] * fy + r[5] * fz
        ez = r[6] * fx + r[7] * fy + r[8] * fz
        v0, p0 = self.vel_enu_mps, self.pos_enu_m
        v1 = (v0[0] + ex, v0[1] + ey, v0[2] + ez - self.gravity_mps2 * dt_s)
        h = 0.5 * dt_s
        self.pos_enu_m = (
            p0[0] + (v0[0] + v1[0]) * h,
            p0[1] + (v0[1] + v1[1]) * h,
            p0[2] + (v0[2] + v1[2]) * h,
        )
        self.vel_enu_mps = v1
        if dt_s > 0.0:
            self.acc_enu_mps2 = (ex / dt_s, ey / dt_s, ez / dt_s - self.gravity_mps2)
        dq = quat_from_rotation_vector((ax, ay, az))
        self.q_enu_flu = quat_normalize(quat_multiply(self.q_enu_flu, dq))
        self.time_usec = int(time_usec)

        m = -dt_s
        F = self._F
        F.flat[_F_INDEX] = (
            r[0] * m, r[1] * m, r[2] * m, r[3] * m, r[4] * m, r[5] * m, r[6] * m, r[7] * m,
            r[8] * m,
            0.0, ez, -ey, -ez, 0.0, ex, ey, -ex, 0.0,  # -[R dv_c]x
            r[0] * m, r[1] * m, r[2] * m, r[3] * m, r[4] * m, r[5] * m, r[6] * m, r[7] * m,
            r[8] * m,
            dt_s, dt_s, dt_s,
        )  # fmt: skip
        P = F @ self.P @ F.T
        P.flat[_DIAG] += self._process_noise(dt_s)
        self.P = P

    # ---- fusion ----

    def test_ratios(
        self, rows: np.ndarray, innovations: list[float], variances: list[float], gate_sd: float
    ) -> tuple[list[float], list[float]]:
        """Innovation variances S and test ratios y^2 / (gate^2 S) of the rows, on the
        current covariance. Keeps P H^T and S for a ``fuse`` of the same rows that follows."""
        pht = self.P @ rows.T
        S = rows @ pht
        S[_SMALL_DIAG[: len(variances)], _SMALL_DIAG[: len(variances)]] += variances
        self._gated = (rows, pht, S)
        s_list = S.diagonal().tolist()
        g2 = gate_sd * gate_sd
        ratios = [y * y / (g2 * s) if s > 0.0 else math.inf for y, s in zip(innovations, s_list)]
        return s_list, ratios

    def fuse(
        self,
        rows: np.ndarray,
        innovations: list[float],
        variances: list[float],
        corrects: np.ndarray | None = None,
    ) -> None:
        """One update with the rows together, K = P H^T S^-1 (the same as scalar updates one
        after another, as the noise of the rows is independent), then one injection.

        ``corrects`` (N_ERR values, 1 or 0) restricts the update to the error states marked 1:
        the others' rows of K are zero (a Schmidt, or consider, update) and the covariance is
        updated for that gain, P - K (P H^T)^T - (P H^T) K^T + K S K^T (the Joseph form written
        for any gain: P stays the covariance of the error the filter is left with)."""
        gated = self._gated
        self._gated = None
        if gated is not None and gated[0] is rows:
            pht, S = gated[1], gated[2]
        else:
            pht = self.P @ rows.T
            S = rows @ pht
            n = len(variances)
            S[_SMALL_DIAG[:n], _SMALL_DIAG[:n]] += variances
        s_inv = _inverse(S)
        if s_inv is None:
            return
        K = pht @ s_inv
        if corrects is None:
            P = self.P - K @ pht.T
        else:
            K = K * corrects[:, None]
            kpht = K @ pht.T
            P = self.P - kpht - kpht.T + K @ S @ K.T
        self.P = 0.5 * (P + P.T)
        self._inject((K @ np.asarray(innovations)).tolist())

    def _inject(self, dx: list[float]) -> None:
        dq = quat_from_rotation_vector((dx[0], dx[1], dx[2]))
        self.q_enu_flu = quat_normalize(quat_multiply(dq, self.q_enu_flu))
        v, p = self.vel_enu_mps, self.pos_enu_m
        self.vel_enu_mps = (v[0] + dx[3], v[1] + dx[4], v[2] + dx[5])
        self.pos_enu_m = (p[0] + dx[6], p[1] + dx[7], p[2] + dx[8])
        lim_g, lim_a = self.params.gyro_bias_limit_rad_s, self.params.accel_bias_limit_mps2
        bg, ba = self.gyro_bias_flu_rad_s, self.accel_bias_flu_mps2
        self.gyro_bias_flu_rad_s = (
            _clamp(bg[0] + dx[9], lim_g),
            _clamp(bg[1] + dx[10], lim_g),
            _clamp(bg[2] + dx[11], lim_g),
        )
        self.accel_bias_flu_mps2 = (
            _clamp(ba[0] + dx[12], lim_a),
            _clamp(ba[1] + dx[13], lim_a),
            _clamp(ba[2] + dx[14], lim_a),
        )
        b = self.ev_pos_offset_m
        self.ev_pos_offset_m = (b[0] + dx[15], b[1] + dx[16], b[2] + dx[17])
        self.ev_yaw_offset_rad += dx[18]

    def std(self, first: int) -> Vec3:
        """1-sigma of the three error states from index ``first`` (ATT, VEL, POS, BG, BA, EVP)."""
        d = self.P.diagonal()
        return (
            math.sqrt(max(float(d[first]), 0.0)),
            math.sqrt(max(float(d[first + 1]), 0.0)),
            math.sqrt(max(float(d[first + 2]), 0.0)),
        )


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
