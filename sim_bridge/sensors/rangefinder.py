"""Downward laser rangefinder (Garmin LIDAR-Lite v3 class) over a flat ground plane.

The beam points along the body's down axis. Over flat ground at height h (ENU z minus the
ground altitude) it meets the ground after the slant range

    r = h / (cos(roll) cos(pitch)),

since the body down axis makes the angle acos(cos(roll) cos(pitch)) with the vertical (ZYX
Euler angles; yaw plays no part). There is no reading (``distance_m`` None) when the beam
points at or above the horizon, or when r lies outside [minimum, maximum] range (40 m for the
LIDAR-Lite v3): the sensor then reports nothing it measured, with signal quality 1 ("invalid",
as common.xml's DISTANCE_SENSOR defines it).

A reading carries white Gaussian noise of std ``noise_m`` (the +-2.5 cm accuracy of the part,
taken as one sigma), is captured at ``rate_hz`` on the step grid and reaches the FCU
``latency_s`` later (whole steps; :mod:`sim_bridge.sensors.sample_schedule`). ``time_usec`` of
a sample is its capture time. The model has no return-strength model: a reading in range has
signal quality 100.

Noise is drawn only in flight, one normal per capture whether or not the beam meets the
ground, so the draws do not depend on the geometry; on the pad a reading is the true range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.common.state import VehicleState
from sim_bridge.sensors.sample_schedule import SampleSchedule

SIGNAL_QUALITY_PERFECT = 100  # common.xml DISTANCE_SENSOR.signal_quality: 100 = perfect
SIGNAL_QUALITY_INVALID = 1  # 1 = invalid signal (0 means unknown)


@dataclass(frozen=True, slots=True)
class RangefinderParams:
    """The rangefinder's settings; the defaults are the LIDAR-Lite v3's figures."""

    noise_m: float = 0.025
    min_range_m: float = 0.05
    max_range_m: float = 40.0
    rate_hz: float = 50.0
    latency_s: float = 0.005

    def __post_init__(self) -> None:
        for name in ("noise_m", "min_range_m", "latency_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"rangefinder {name} must be finite and >= 0, got {value}")
        if not (math.isfinite(self.max_range_m) and self.max_range_m > self.min_range_m):
            raise ValueError(
                f"rangefinder max_range_m must exceed min_range_m, got {self.max_range_m}"
            )


@dataclass(frozen=True, slots=True)
class RangeSample:
    """One rangefinder sample, stamped with its capture time."""

    time_usec: int
    distance_m: float | None  # None: no return within range
    variance_m2: float  # the noise variance the sensor states
    signal_quality: int  # 1 invalid .. 100 perfect (common.xml)


def slant_range_m(height_m: float, roll_rad: float, pitch_rad: float) -> float | None:
    """Range along the body down axis to a flat ground ``height_m`` below, or None when
    the axis does not point below the horizon."""
    cos_tilt = math.cos(roll_rad) * math.cos(pitch_rad)
    if cos_tilt <= 0.0:
        return None
    return height_m / cos_tilt


class Rangefinder:
    """The rangefinder of one vehicle, stepped once per simulator step.

    ``rng`` may be None only when ``noise_m`` is 0: nothing is drawn then.
    """

    def __init__(
        self,
        params: RangefinderParams,
        dt_s: float,
        rng: np.random.Generator | None,
        *,
        ground_alt_m: float,
    ) -> None:
        if params.noise_m > 0.0 and rng is None:
            raise ValueError("a rangefinder with nonzero noise needs a numpy Generator")
        self.params = params
        self.ground_alt_m = float(ground_alt_m)
        self._rng = rng
        self._schedule: SampleSchedule[RangeSample] = SampleSchedule(
            params.rate_hz, dt_s, params.latency_s
        )
        self.captures = 0

    @property
    def latency_steps(self) -> int:
        return self._schedule.latency_steps

    def measure(
        self, step: int, grid_index: int, time_usec: int, state: VehicleState, *, noisy: bool
    ) -> RangeSample | None:
        """The sample that arrives at ``step`` (None on steps without one); captures one of
        the true ``state`` when due (``grid_index`` and ``noisy``: see
        :class:`sim_bridge.sensors.sample_schedule.SampleSchedule`)."""
        if self._schedule.capture_due(step, grid_index, noisy):
            self._schedule.send_later(self._capture(time_usec, state, noisy))
        return self._schedule.arrived()

    def _capture(self, time_usec: int, state: VehicleState, noisy: bool) -> RangeSample:
        p = self.params
        self.captures += 1
        noise_m = 0.0
        if noisy and p.noise_m > 0.0:
            assert self._rng is not None  # checked in __init__
            noise_m = p.noise_m * float(self._rng.standard_normal())
        roll, pitch, _ = state.euler_rad
        true_m = slant_range_m(state.pos_enu_m[2] - self.ground_alt_m, roll, pitch)
        variance = p.noise_m**2
        if true_m is None or not (p.min_range_m <= true_m <= p.max_range_m):
            return RangeSample(time_usec, None, variance, SIGNAL_QUALITY_INVALID)
        # a reading cannot be negative: the noise at a 5 cm range is clipped at 0
        return RangeSample(time_usec, max(0.0, true_m + noise_m), variance, SIGNAL_QUALITY_PERFECT)
