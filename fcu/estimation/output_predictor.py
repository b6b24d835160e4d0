"""The output predictor: the state at the newest IMU sample, for the controller.

It integrates every IMU sample (with the delayed filter's biases) into a current quaternion,
velocity and position, and keeps what it predicted for each sample in a buffer. At each
filter step (EKF2_PREDICT_US) the difference between the filter and the buffered prediction
of that time pulls the output toward the filter, as EKF2's complementary filter does
(navigation.md §2.2): attitude by a rotation of gain 0.5 dt_ekf / delay, velocity and
position by gains dt_ekf / EKF2_TAU_VEL and dt_ekf / EKF2_TAU_POS, the velocity and position
corrections applied to the whole buffered history too. That last step is O(1): the buffer
holds predictions minus the sum of corrections made so far, and adding the current sum back
gives the corrected history. EKF2's integral term and its separate vertical channel are not
reproduced.

The velocity the output reports is the inertial velocity plus the rate at which the last
correction moves the position (``pos_correction_mps``, the position correction over its
filter step): the derivative of the position it reports. Without it the controller reads a
position that moves by the correction and a velocity that does not, and, holding the two
apart, makes the disagreement a tracking error: on the default S2 mission 5.4 mm of control
error after the lift-off, against 3.1 mm with it (2.0 mm on the simulator's exact state).

The per-sample step is plain float arithmetic (no numpy, no helper calls): it runs 400 times
a second. The quaternion step is first order, q (1, w dt / 2) normalised: its error is
|w dt|^3 / 48, 3e-10 rad per sample at 1 rad/s and 400 Hz.
"""

from __future__ import annotations

import math
from collections import deque

from fcu.estimation.error_state import Quat
from sim_bridge.common.state import Vec3


class OutputPredictor:
    """Current-time attitude, velocity and position, corrected toward the delayed filter."""

    def __init__(
        self, time_usec: int, q_enu_flu: Quat, vel_enu_mps: Vec3, pos_enu_m: Vec3, max_len: int
    ) -> None:
        self.time_usec = time_usec
        self.q_enu_flu = q_enu_flu
        self.vel_enu_mps = vel_enu_mps
        self.pos_enu_m = pos_enu_m
        self.gyro_bias: Vec3 = (0.0, 0.0, 0.0)  # FLU, the filter's, set at each correction
        self.accel_bias: Vec3 = (0.0, 0.0, 0.0)
        self._sum_vel: Vec3 = (0.0, 0.0, 0.0)
        self._sum_pos: Vec3 = (0.0, 0.0, 0.0)
        # (time_usec, q, vel - sum_vel, pos - sum_pos), bounded: one entry per buffered IMU sample
        self._history: deque[tuple[int, Quat, Vec3, Vec3]] = deque(maxlen=max_len)
        self.tracking_error: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad, m/s, m
        self.pos_correction_mps: Vec3 = (0.0, 0.0, 0.0)  # ENU: the last correction / its step

    def step(
        self,
        time_usec: int,
        ax: float,
        ay: float,
        az: float,
        wx: float,
        wy: float,
        wz: float,
        dt_s: float,
        gravity_mps2: float,
    ) -> None:
        """Integrate one IMU sample (specific force and rate, body FLU) ending at ``time_usec``."""
        bg, ba = self.gyro_bias, self.accel_bias
        fx, fy, fz = ax - ba[0], ay - ba[1], az - ba[2]
        qw, qx, qy, qz = self.q_enu_flu
        # f_enu = R(q) f: the rotation matrix's rows, written out
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz, sx, sy, sz = qx * qy, qx * qz, qy * qz, qw * qx, qw * qy, qw * qz
        ex = (1.0 - 2.0 * (yy + zz)) * fx + 2.0 * (xy - sz) * fy + 2.0 * (xz + sy) * fz
        ey = 2.0 * (xy + sz) * fx + (1.0 - 2.0 * (xx + zz)) * fy + 2.0 * (yz - sx) * fz
        ez = 2.0 * (xz - sy) * fx + 2.0 * (yz + sx) * fy + (1.0 - 2.0 * (xx + yy)) * fz
        v0x, v0y, v0z = self.vel_enu_mps
        v1x, v1y, v1z = v0x + ex * dt_s, v0y + ey * dt_s, v0z + (ez - gravity_mps2) * dt_s
        h = 0.5 * dt_s
        p = self.pos_enu_m
        px, py, pz = p[0] + (v0x + v1x) * h, p[1] + (v0y + v1y) * h, p[2] + (v0z + v1z) * h
        hx, hy, hz = (wx - bg[0]) * h, (wy - bg[1]) * h, (wz - bg[2]) * h
        nw = qw - qx * hx - qy * hy - qz * hz  # q * (1, h)
        nx = qx + qw * hx + qy * hz - qz * hy
        ny = qy + qw * hy + qz * hx - qx * hz
        nz = qz + qw * hz + qx * hy - qy * hx
        n2 = nw * nw + nx * nx + ny * ny + nz * nz
        k = 1.0 / math.sqrt(n2) if n2 > 0.0 else math.nan  # 0: lost (the filter resets)
        q = (nw * k, nx * k, ny * k, nz * k)
        self.q_enu_flu = q
        self.vel_enu_mps = (v1x, v1y, v1z)
        self.pos_enu_m = (px, py, pz)
        self.time_usec = time_usec
        sv, sp = self._sum_vel, self._sum_pos
        self._history.append(
            (
                time_usec,
                q,
                (v1x - sv[0], v1y - sv[1], v1z - sv[2]),
                (px - sp[0], py - sp[1], pz - sp[2]),
            )
        )

    def correct(
        self,
        time_usec: int,
        q_enu_flu: Quat,
        vel_enu_mps: Vec3,
        pos_enu_m: Vec3,
        dt_s: float,
        tau_vel_s: float,
        tau_pos_s: float,
    ) -> None:
        """Pull the output toward the delayed filter's state at ``time_usec`` (one filter
        step of ``dt_s`` after the last correction)."""
        hist = self._history
        while hist and hist[0][0] < time_usec:
            hist.popleft()
        if not hist or hist[0][0] != time_usec:
            return  # no prediction of that instant (just aligned): nothing to compare
        _, q_old, v_old, p_old = hist.popleft()
        sv, sp = self._sum_vel, self._sum_pos
        # attitude error: the rotation vector of q_filter q_old^-1, 2 atan2(|u|, w) u / |u|
        aw, ax, ay, az = q_enu_flu
        bw, bx, by, bz = q_old
        ew = aw * bw + ax * bx + ay * by + az * bz
        ex = -aw * bx + ax * bw - ay * bz + az * by
        ey = -aw * by + ay * bw - az * bx + ax * bz
        ez = -aw * bz + az * bw - ax * by + ay * bx
        if ew < 0.0:  # the short way round
            ew, ex, ey, ez = -ew, -ex, -ey, -ez
        u = math.sqrt(ex * ex + ey * ey + ez * ez)
        g = 2.0 * math.atan2(u, ew) / u if u > 1e-9 else 2.0
        att_x, att_y, att_z = g * ex, g * ey, g * ez
        vel_err = (
            vel_enu_mps[0] - v_old[0] - sv[0],
            vel_enu_mps[1] - v_old[1] - sv[1],
            vel_enu_mps[2] - v_old[2] - sv[2],
        )
        pos_err = (
            pos_enu_m[0] - p_old[0] - sp[0],
            pos_enu_m[1] - p_old[1] - sp[1],
            pos_enu_m[2] - p_old[2] - sp[2],
        )
        self.tracking_error = (
            math.sqrt(att_x * att_x + att_y * att_y + att_z * att_z),
            math.sqrt(vel_err[0] ** 2 + vel_err[1] ** 2 + vel_err[2] ** 2),
            math.sqrt(pos_err[0] ** 2 + pos_err[1] ** 2 + pos_err[2] ** 2),
        )
        delay_s = max((self.time_usec - time_usec) * 1e-6, dt_s)
        # rotate the output by k_att of the error: (1, k e / 2) q, normalised (k e < 0.01 rad)
        h = 0.25 * dt_s / delay_s  # k_att / 2, k_att = 0.5 dt / delay
        hx, hy, hz = h * att_x, h * att_y, h * att_z
        qw, qx, qy, qz = self.q_enu_flu
        nw = qw - hx * qx - hy * qy - hz * qz
        nx = qx + hx * qw + hy * qz - hz * qy
        ny = qy + hy * qw + hz * qx - hx * qz
        nz = qz + hz * qw + hx * qy - hy * qx
        n2 = nw * nw + nx * nx + ny * ny + nz * nz
        n = 1.0 / math.sqrt(n2) if n2 > 0.0 else math.nan
        self.q_enu_flu = (nw * n, nx * n, ny * n, nz * n)
        k_vel, k_pos = min(1.0, dt_s / tau_vel_s), min(1.0, dt_s / tau_pos_s)
        dv = (k_vel * vel_err[0], k_vel * vel_err[1], k_vel * vel_err[2])
        dp = (k_pos * pos_err[0], k_pos * pos_err[1], k_pos * pos_err[2])
        self.pos_correction_mps = (dp[0] / dt_s, dp[1] / dt_s, dp[2] / dt_s)
        self._sum_vel = (sv[0] + dv[0], sv[1] + dv[1], sv[2] + dv[2])
        self._sum_pos = (sp[0] + dp[0], sp[1] + dp[1], sp[2] + dp[2])
        v, p = self.vel_enu_mps, self.pos_enu_m
        self.vel_enu_mps = (v[0] + dv[0], v[1] + dv[1], v[2] + dv[2])
        self.pos_enu_m = (p[0] + dp[0], p[1] + dp[1], p[2] + dp[2])
