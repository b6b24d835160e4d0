"""Levelling on the ground: roll and pitch from gravity, yaw from a given heading.

At rest the accelerometer reads the reaction to gravity, f_FLU = R^T (0, 0, g) =
g (-sin(pitch), sin(roll) cos(pitch), cos(roll) cos(pitch)) (ZYX Euler angles), so
roll = atan2(f_y, f_z) and pitch = atan2(-f_x, sqrt(f_y^2 + f_z^2)) from the mean specific force
over EKF2_ALIGN_T. The mean gyro over the same window is the gyro bias's first estimate (the
vehicle is still, Mars's rotation, 7e-5 rad/s, is below the bias). The window restarts when
the vehicle moves: a sample whose |f| differs from g by more than EKF2_ALIGN_ATOL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.common.state import Vec3


@dataclass(frozen=True, slots=True)
class Levelled:
    """The alignment's result."""

    roll_rad: float
    pitch_rad: float
    gyro_bias_flu_rad_s: Vec3


class Alignment:
    """Collects still IMU samples (body FLU) until a window of ``window_samples`` is full."""

    def __init__(self, gravity_mps2: float, window_s: float, accel_tol_mps2: float) -> None:
        self.gravity_mps2 = gravity_mps2
        self.window_s = window_s
        self.accel_tol_mps2 = accel_tol_mps2
        self._sum = [0.0] * 6
        self._start_usec: int | None = None
        self._count = 0
        self.restarts = 0
        self.reason = "no IMU sample yet"

    def add(self, time_usec: int, accel_flu_mps2: Vec3, gyro_flu_rad_s: Vec3) -> Levelled | None:
        """Add one sample; the result once the window is full, else None (see ``reason``)."""
        norm = math.sqrt(sum(a * a for a in accel_flu_mps2))
        if abs(norm - self.gravity_mps2) > self.accel_tol_mps2:
            if self._count:
                self.restarts += 1
            self._sum = [0.0] * 6
            self._count = 0
            self._start_usec = None
            self.reason = (
                f"vehicle not still: |specific force| {norm:.3f} m/s^2, gravity"
                f" {self.gravity_mps2:.3f} +- {self.accel_tol_mps2:.3f}"
            )
            return None
        if self._start_usec is None:
            self._start_usec = time_usec
        for i in range(3):
            self._sum[i] += accel_flu_mps2[i]
            self._sum[3 + i] += gyro_flu_rad_s[i]
        self._count += 1
        elapsed_s = (time_usec - self._start_usec) * 1e-6
        if elapsed_s < self.window_s:
            self.reason = f"levelling: {elapsed_s:.2f} of {self.window_s:.2f} s still"
            return None
        m = [s / self._count for s in self._sum]
        self.reason = ""
        return Levelled(
            roll_rad=math.atan2(m[1], m[2]),
            pitch_rad=math.atan2(-m[0], math.hypot(m[1], m[2])),
            gyro_bias_flu_rad_s=(m[3], m[4], m[5]),
        )
