"""Inertial measurement unit: what the accelerometer and gyro of the vehicle read.

The accelerometer measures the specific force f = a - g_vec (ENU, g_vec = (0, 0, -g_m)) in the
body frame, so at rest and level it reads (0, 0, -g_m) in FRD: the ground pushing up. The gyro
measures the body angular rate. Both are reported in FRD, as HIL_SENSOR carries them, with
additive white Gaussian noise of the stds SIM_ACC_RND and SIM_GYR_RND, and a bias per axis:

    b = b0 + walk,   b0 ~ N(0, SIM_ACC_BIAS^2) (gyro: SIM_GYR_BIAS), drawn once,
    walk_{k+1} = walk_k + SIM_ACC_BRW sqrt(dt) n_k (gyro: SIM_GYR_BRW), n_k ~ N(0, 1),

the turn-on offset and the bias instability of a MEMS part (BMI-160 class, navigation.md
§1.2). The bias comes from its own generator (``rng_bias``), so the white noise's stream is the
same with or without it; with both bias settings 0 of a sensor nothing is drawn for it, and
the samples are those of an IMU without a bias model, bit for bit.

The turn-on offset is there from the first sample, on the pad too (it costs one draw at
construction, whatever the pad time); the white noise and the walk run only in flight
(``noisy``), because their draws per step would otherwise depend on how many steps the vehicle
sat on the pad.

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
    samples are the truth (plus ``bias``, when one is given).
    """

    def __init__(
        self,
        params: SimParams,
        rng: np.random.Generator | None,
        *,
        gravity_mps2: float,
        bias: ImuBias | None = None,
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
        self.bias = bias if bias is not None else ImuBias.none()

    def measure(
        self, state: VehicleState, acc_enu_mps2: Vec3, time_usec: int, *, noisy: bool = True
    ) -> ImuSample:
        """The sample of the true ``state`` with ENU acceleration ``acc_enu_mps2``; with
        ``noisy`` False the truth, and nothing is drawn."""
        euler = state.euler_rad
        fx, fy, fz = specific_force_frd_mps2(euler, acc_enu_mps2, self.gravity_mps2)
        wx, wy, wz = rates_flu_to_frd(euler_rates_to_body_rates_flu(euler, state.euler_rate_rad_s))
        n = self._noise_row() if self._noisy and noisy else _ZERO_ROW
        if self.bias.active:
            b = self.bias.next(noisy=noisy)
            n = [n[i] + b[i] for i in range(6)]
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


class ImuBias:
    """The accelerometer and gyro biases: a turn-on offset plus a random walk, per axis.

    Its own object, so that an IMU rebuilt for a new white-noise setting in flight keeps the
    bias it had (the bias settings themselves are ground parameters).
    """

    def __init__(self, params: SimParams, dt_s: float, rng: np.random.Generator | None) -> None:
        stds = (params.accel_bias_mps2, params.gyro_bias_rad_s)
        walks = (params.accel_bias_walk, params.gyro_bias_walk)
        for value in (*stds, *walks):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"IMU bias settings must be finite and >= 0, got {value}")
        self.active = any(v > 0.0 for v in (*stds, *walks))
        self._bias = [0.0] * 6
        self._walk_scale = None
        self._block: list[list[float]] = []
        self._next = 0
        if not self.active:
            return
        if rng is None:
            raise ValueError("an IMU with a nonzero bias model needs a numpy Generator")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"the IMU's step must be > 0 s, got {dt_s}")
        self._rng = rng
        if any(v > 0.0 for v in stds):
            offset = rng.standard_normal(6) * np.repeat(stds, 3)
            self._bias = offset.tolist()
        if any(v > 0.0 for v in walks):
            self._walk_scale = np.repeat(walks, 3) * math.sqrt(dt_s)

    @classmethod
    def none(cls) -> ImuBias:
        """No bias: nothing is drawn, the samples are unchanged."""
        return cls(SimParams(), 1.0, None)

    @property
    def offset(self) -> tuple[float, ...]:
        """The current bias: accelerometer x y z (m/s^2), gyro x y z (rad/s), FRD."""
        return tuple(self._bias)

    def next(self, *, noisy: bool) -> list[float]:
        """The bias of this sample; in flight the walk then takes its step."""
        bias = list(self._bias)
        if noisy and self._walk_scale is not None:
            if self._next >= len(self._block):
                draw = self._rng.standard_normal((NOISE_BLOCK_SAMPLES, 6)) * self._walk_scale
                self._block = draw.tolist()
                self._next = 0
            step = self._block[self._next]
            self._next += 1
            self._bias = [b + s for b, s in zip(self._bias, step, strict=True)]
        return bias
