"""Inertial measurement unit: what the accelerometer and gyro of the vehicle read.

The accelerometer measures the specific force f = a - g_vec (ENU, g_vec = (0, 0, -g_m)) in the
body frame, so at rest and level it reads (0, 0, -g_m) in FRD: the ground pushing up. The gyro
measures the body angular rate. Both are reported in FRD, as HIL_SENSOR carries them, with
additive white Gaussian noise of the stds SIM_ACC_RND and SIM_GYR_RND.

Noise is drawn from the injected generator in blocks of ``NOISE_BLOCK_SAMPLES`` samples: one
numpy call per block instead of one per sample, and the same seed gives the same samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.frames import rates_flu_to_frd, specific_force_frd_mps2
from sim_bridge.common.rigid_body import euler_rates_to_body_rates_flu
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.sim_params import SimParams

NOISE_BLOCK_SAMPLES = 4096  # 10 s at 400 Hz per numpy draw; 200 KB per block

_ZERO_ROW = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@fast_init
@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU sample in body FRD, stamped with the simulated time it belongs to."""

    time_usec: int
    accel_frd_mps2: Vec3  # specific force
    gyro_frd_rad_s: Vec3  # body angular rate


class Imu:
    """Accelerometer and gyro with white noise from ``rng``.

    ``rng`` may be None only when both noise stds are zero: then nothing is drawn and the
    samples are the truth.
    """

    def __init__(
        self,
        params: SimParams,
        rng: np.random.Generator | None,
        *,
        gravity_mps2: float,
    ) -> None:
        if not math.isfinite(gravity_mps2):
            raise ValueError(f"gravity must be finite, got {gravity_mps2}")
        self.gravity_mps2 = float(gravity_mps2)
        self.accel_noise_mps2 = float(params.accel_noise_mps2)
        self.gyro_noise_rad_s = float(params.gyro_noise_rad_s)
        for name, std in (("accel", self.accel_noise_mps2), ("gyro", self.gyro_noise_rad_s)):
            if not (math.isfinite(std) and std >= 0.0):
                raise ValueError(f"{name} noise std must be finite and >= 0, got {std}")
        self._noisy = self.accel_noise_mps2 > 0.0 or self.gyro_noise_rad_s > 0.0
        if self._noisy and rng is None:
            raise ValueError("an IMU with nonzero noise needs a numpy Generator")
        self._rng = rng
        self._scale = np.array([self.accel_noise_mps2] * 3 + [self.gyro_noise_rad_s] * 3)
        self._block: list[list[float]] = []
        self._next = 0
        self.samples = 0

    def measure(
        self, state: VehicleState, acc_enu_mps2: Vec3, time_usec: int, *, noisy: bool = True
    ) -> ImuSample:
        """The sample of the true ``state`` with ENU acceleration ``acc_enu_mps2``; with
        ``noisy`` False the truth, and nothing is drawn."""
        euler = state.euler_rad
        fx, fy, fz = specific_force_frd_mps2(euler, acc_enu_mps2, self.gravity_mps2)
        wx, wy, wz = rates_flu_to_frd(euler_rates_to_body_rates_flu(euler, state.euler_rate_rad_s))
        n = self._noise_row() if self._noisy and noisy else _ZERO_ROW
        self.samples += 1
        return ImuSample(
            time_usec, (fx + n[0], fy + n[1], fz + n[2]), (wx + n[3], wy + n[4], wz + n[5])
        )

    def _noise_row(self) -> list[float] | tuple[float, ...]:
        if self._next >= len(self._block):
            assert self._rng is not None  # checked in __init__
            draw = self._rng.standard_normal((NOISE_BLOCK_SAMPLES, 6)) * self._scale
            self._block = draw.tolist()
            self._next = 0
        row = self._block[self._next]
        self._next += 1
        return row
