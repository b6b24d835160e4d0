"""Levelling on the ground: roll and pitch from gravity, yaw from a given heading.

At rest the accelerometer reads the reaction to gravity, f_FLU = R^T (0, 0, g) =
g (-sin(pitch), sin(roll) cos(pitch), cos(roll) cos(pitch)) (ZYX Euler angles), so
roll = atan2(f_y, f_z) and pitch = atan2(-f_x, sqrt(f_y^2 + f_z^2)) from the mean specific force
over EKF2_ALIGN_T. The mean gyro over the same window is the gyro bias's first estimate (the
vehicle is still, Mars's rotation, 7e-5 rad/s, is below the bias). The window restarts when
the vehicle moves: a sample whose |f| differs by more than EKF2_ALIGN_ATOL from the window's
first. It is not compared with gravity itself, which an accelerometer's turn-on bias shifts (a
BMI-160's is up to 40 mg, 0.39 m/s^2, navigation.md §1.2), but for a gross check: more than
GROSS_ACCEL_ERROR_MPS2 off gravity is a broken sensor, not a still vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.common.state import Vec3

GROSS_ACCEL_ERROR_MPS2 = 1.0  # 2.5 times the BMI-160's largest turn-on bias


@dataclass(frozen=True, slots=True)
class Levelled:
    """The alignment's result."""

    roll_rad: float
    pitch_rad: float
    gyro_bias_flu_rad_s: Vec3
    specific_force_mps2: float  # the window's mean |specific force|: gravity plus any bias


class Alignment:
    """Collects still IMU samples (body FLU) until a window of ``window_samples`` is full."""

    def __init__(self, gravity_mps2: float, window_s: float, accel_tol_mps2: float) -> None:
        self.gravity_mps2 = gravity_mps2
        self.window_s = window_s
        self.accel_tol_mps2 = accel_tol_mps2
        self._sum = [0.0] * 6
        self._start_usec: int | None = None
        self._ref_norm: float | None = None  # |f| of the window's first sample
        self._count = 0
        self.restarts = 0
        self.reason = "no IMU sample yet"

    def add(self, time_usec: int, accel_flu_mps2: Vec3, gyro_flu_rad_s: Vec3) -> Levelled | None:
        """Add one sample; the result once the window is full, else None (see ``reason``)."""
        norm = math.sqrt(sum(a * a for a in accel_flu_mps2))
        if abs(norm - self.gravity_mps2) > GROSS_ACCEL_ERROR_MPS2:
            self._restart(None)
            self.reason = (
                f"accelerometer implausible: |specific force| {norm:.3f} m/s^2, gravity"
                f" {self.gravity_mps2:.3f} +- {GROSS_ACCEL_ERROR_MPS2:g}"
            )
            return None
        if self._ref_norm is not None and abs(norm - self._ref_norm) > self.accel_tol_mps2:
            self._restart(norm)
            self.reason = (
                f"vehicle not still: |specific force| {norm:.3f} m/s^2 moved more than"
                f" {self.accel_tol_mps2:.3f} in the window"
            )
            return None
        if self._start_usec is None:
            self._start_usec = time_usec
            self._ref_norm = norm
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
            specific_force_mps2=math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]),
        )

    def _restart(self, ref_norm: float | None) -> None:
        """Start the window again (its next sample's |f| is compared with ``ref_norm``, the
        sample that moved, when given)."""
        if self._count:
            self.restarts += 1
        self._sum = [0.0] * 6
        self._count = 0
        self._start_usec = None
        self._ref_norm = ref_norm
