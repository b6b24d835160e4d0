"""What the estimator reads: the shapes of its input samples, and the counts it keeps.

The samples are Protocols, so the simulator's own samples (``sim_bridge.sensors``) and the
HIL decoder's fit without a copy. Every ``time_usec`` is simulated time. For the rangefinder
and the odometry it is the capture time when the sample says so (``capture_stamped`` True, the
default: the simulator stamps both with their capture time, ODOMETRY's ``time_usec`` is the
image's), otherwise the arrival time, from which the estimator subtracts EKF2_RNG_DELAY /
EKF2_EV_DELAY (PX4's rule, navigation.md §2.2).

Frames: the IMU in body FRD (as HIL_SENSOR gives it); the odometry in its own local frame,
z up, whose heading relative to ENU is known at start (``VisionFrame``); for the simulator's
:class:`sim_bridge.sensors.vio.VioSample` that frame is ENU itself (heading 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from sim_bridge.common.state import Vec3


class ImuInput(Protocol):
    """One IMU sample: specific force and angular rate in body FRD."""

    @property
    def time_usec(self) -> int: ...
    @property
    def accel_frd_mps2(self) -> Vec3: ...
    @property
    def gyro_frd_rad_s(self) -> Vec3: ...


class RangeInput(Protocol):
    """One downward rangefinder sample (None: no return)."""

    @property
    def time_usec(self) -> int: ...
    @property
    def distance_m(self) -> float | None: ...


class VisionInput(Protocol):
    """One odometry fix in the odometry's local frame (z up), with its variances per axis.

    ``euler_rad[2]`` is the odometry's heading, in the same frame."""

    @property
    def time_usec(self) -> int: ...
    @property
    def pos_enu_m(self) -> Vec3: ...
    @property
    def vel_enu_mps(self) -> Vec3: ...
    @property
    def euler_rad(self) -> Vec3: ...
    @property
    def pos_variance_m2(self) -> float: ...
    @property
    def vel_variance_m2ps2(self) -> float: ...
    @property
    def yaw_variance_rad2(self) -> float: ...


@dataclass(frozen=True, slots=True)
class VisionFrame:
    """The odometry frame: ``heading_enu_rad`` is the ENU yaw of its x axis. It is taken as
    known at start (the odometry starts aligned with the pad's heading) and not estimated:
    the odometry's own heading drift then shows as vision yaw innovations."""

    heading_enu_rad: float = 0.0


@dataclass(slots=True)
class SensorCounts:
    """What happened to one sensor's samples (every sample lands in exactly one count)."""

    received: int = 0
    fused: int = 0
    rejected_gate: int = 0  # innovation test ratio > 1
    rejected_nonfinite: int = 0  # NaN or infinite values or stamp
    rejected_late: int = 0  # older than the fusion horizon when it arrived
    rejected_future: int = 0  # capture-stamped later than its arrival: a clock out of sync
    rejected_invalid: int = 0  # no reading (out of range), or unusable geometry
    dropped_overflow: int = 0  # buffer full: the oldest waiting sample is dropped
    not_used: int = 0  # arrived before alignment, or its aiding bit is off

    def total_rejected(self) -> int:
        return (
            self.rejected_gate + self.rejected_nonfinite + self.rejected_late + self.rejected_future
        )


@dataclass(slots=True)
class EstimatorCounts:
    """The counts per sensor, and the IMU's."""

    imu: SensorCounts = field(default_factory=SensorCounts)
    range: SensorCounts = field(default_factory=SensorCounts)
    vision: SensorCounts = field(default_factory=SensorCounts)


@dataclass(frozen=True, slots=True)
class Innovation:
    """One fused (or rejected) measurement axis: innovation, its variance and test ratio
    innovation^2 / (gate^2 * S) (> 1: rejected), at the fusion time ``time_usec``."""

    time_usec: int
    sensor: str  # "range", "vision_pos", "vision_vel", "vision_yaw", "zero_vel", "pad_pos"
    axis: int
    innovation: float
    variance: float
    test_ratio: float
