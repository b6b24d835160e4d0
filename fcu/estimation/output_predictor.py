"""The output predictor: the state at the newest IMU sample, for the controller.

It integrates every IMU sample (with the delayed filter's biases) into a current quaternion,
velocity and position, and keeps what it predicted for each sample in a buffer. When the
delayed filter reaches a sample, the difference between the filter and the buffered
prediction of that time pulls the output toward the filter, as EKF2's complementary filter
does (navigation.md §2.2): attitude by a rotation of gain 0.5 dt_imu / delay, velocity and
position by gains dt_imu / EKF2_TAU_VEL and dt_imu / EKF2_TAU_POS, the velocity and
position corrections applied to the whole buffered history too. That last step is O(1): the
buffer holds predictions minus the sum of corrections made so far, and adding the current
sum back gives the corrected history. EKF2's integral term and its separate vertical channel
are not reproduced.
"""

from __future__ import annotations

from collections import deque

from fcu.estimation.error_state import Quat, quat_from_rotation_vector, rotation_vector_from_quat
from sim_bridge.common.frames import quat_conjugate, quat_multiply, quat_normalize, quat_rotate
from sim_bridge.common.state import Vec3


def _add(a: Vec3, b: Vec3, k: float = 1.0) -> Vec3:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


class OutputPredictor:
    """Current-time attitude, velocity and position, corrected toward the delayed filter."""

    def __init__(
        self, time_usec: int, q_enu_flu: Quat, vel_enu_mps: Vec3, pos_enu_m: Vec3, max_len: int
    ) -> None:
        self.time_usec = time_usec
        self.q_enu_flu = q_enu_flu
        self.vel_enu_mps = vel_enu_mps
        self.pos_enu_m = pos_enu_m
        self._sum_vel: Vec3 = (0.0, 0.0, 0.0)
        self._sum_pos: Vec3 = (0.0, 0.0, 0.0)
        # (time_usec, q, vel - sum_vel, pos - sum_pos), bounded: one entry per buffered IMU sample
        self._history: deque[tuple[int, Quat, Vec3, Vec3]] = deque(maxlen=max_len)
        self.tracking_error: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad, m/s, m

    def step(
        self,
        time_usec: int,
        accel_flu_mps2: Vec3,
        gyro_flu_rad_s: Vec3,
        dt_s: float,
        gyro_bias: Vec3,
        accel_bias: Vec3,
        gravity_mps2: float,
    ) -> None:
        """Integrate one IMU sample (body FLU) ending at ``time_usec``."""
        w = _add(gyro_flu_rad_s, gyro_bias, -1.0)
        f_enu = quat_rotate(self.q_enu_flu, _add(accel_flu_mps2, accel_bias, -1.0))
        v0 = self.vel_enu_mps
        v1 = (
            v0[0] + f_enu[0] * dt_s,
            v0[1] + f_enu[1] * dt_s,
            v0[2] + (f_enu[2] - gravity_mps2) * dt_s,
        )
        self.pos_enu_m = _add(self.pos_enu_m, _add(v0, v1), 0.5 * dt_s)  # trapezoidal
        self.vel_enu_mps = v1
        dq = quat_from_rotation_vector((w[0] * dt_s, w[1] * dt_s, w[2] * dt_s))
        self.q_enu_flu = quat_normalize(quat_multiply(self.q_enu_flu, dq))
        self.time_usec = time_usec
        self._history.append(
            (
                time_usec,
                self.q_enu_flu,
                _add(v1, self._sum_vel, -1.0),
                _add(self.pos_enu_m, self._sum_pos, -1.0),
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
        """Pull the output toward the delayed filter's state at ``time_usec``."""
        hist = self._history
        while hist and hist[0][0] < time_usec:
            hist.popleft()
        if not hist or hist[0][0] != time_usec:
            return  # no prediction of that instant (just aligned): nothing to compare
        _, q_old, v_old, p_old = hist.popleft()
        v_old = _add(v_old, self._sum_vel)
        p_old = _add(p_old, self._sum_pos)
        att_err = rotation_vector_from_quat(quat_multiply(q_enu_flu, quat_conjugate(q_old)))
        vel_err = _add(vel_enu_mps, v_old, -1.0)
        pos_err = _add(pos_enu_m, p_old, -1.0)
        self.tracking_error = (
            sum(e * e for e in att_err) ** 0.5,
            sum(e * e for e in vel_err) ** 0.5,
            sum(e * e for e in pos_err) ** 0.5,
        )
        delay_s = max((self.time_usec - time_usec) * 1e-6, dt_s)
        k_att = 0.5 * dt_s / delay_s
        dq = quat_from_rotation_vector((k_att * att_err[0], k_att * att_err[1], k_att * att_err[2]))
        self.q_enu_flu = quat_normalize(quat_multiply(dq, self.q_enu_flu))
        k_vel, k_pos = min(1.0, dt_s / tau_vel_s), min(1.0, dt_s / tau_pos_s)
        dv = (k_vel * vel_err[0], k_vel * vel_err[1], k_vel * vel_err[2])
        dp = (k_pos * pos_err[0], k_pos * pos_err[1], k_pos * pos_err[2])
        self._sum_vel = _add(self._sum_vel, dv)
        self._sum_pos = _add(self._sum_pos, dp)
        self.vel_enu_mps = _add(self.vel_enu_mps, dv)
        self.pos_enu_m = _add(self.pos_enu_m, dp)
