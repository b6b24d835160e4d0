"""The estimator's health: what ESTIMATOR_STATUS carries and what the failsafes read.

:class:`HealthMonitor` is told what happens to each sample (the estimator calls it) and keeps
the last times and the latest test ratios; :meth:`HealthMonitor.status` turns them into an
:class:`EstimatorStatus` at a given time. Its judgements:

- ``imu_lost``: no valid IMU sample (finite, stamp advancing) for EKF2_IMU_TOUT before
  ``now_usec``, or in the air the same sample repeated for that long (a stuck sensor: a noisy
  MEMS part never repeats a sample; on the pad the simulator's samples are the noise-free
  truth, so the check waits for the air).
- ``vision_lost``: the newest fix that was fused, or that waits in the buffer for the fusion
  horizon, was captured more than EKF2_EV_TOUT before ``now_usec``; False before the first fix
  (on the pad and below the camera's minimum height there is none to lose).
- ``vision_rejected``: fixes rejected one after another (innovation gate, older than the
  fusion horizon when they arrived, or stamped after their arrival: the stamps of a camera
  out of sync with the IMU), their
  arrivals spanning at least EKF2_EV_REJ_T, until a fix that arrived after the first of them
  is fused.
- ``dead_reckoning``: in the air (the filter more than ``IN_AIR_HEIGHT_M`` above the pad)
  without vision aiding (none fused or waiting within EKF2_EV_TOUT): position from the IMU
  and the rangefinder only.

The flags are MAVLink's ESTIMATOR_STATUS_FLAGS (values in :class:`EstimatorFlags`, checked
against pymavlink's in the tests), set as PX4's ekf2 sets them: an aid source counts as
active when it was fused within EKF2_EV_TOUT of the fusion horizon (PX4 compares its
timeouts on the delayed horizon too). The ratios are the latest per sensor, PX4's
innovation^2 / (gate^2 S): vel_ratio the vision velocity's (largest axis), pos_horiz_ratio
and pos_vert_ratio the vision position's (the rangefinder's when the vision height is not
fused), hagl_ratio the rangefinder's, mag_ratio the vision
yaw's (no magnetometer: the odometry's heading takes its place), tas_ratio 0 (no airspeed).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from fcu.estimation.ekf_params import EkfParams

IN_AIR_HEIGHT_M = 0.3  # above the pad estimate's noise (cm), below the camera's 1 m minimum


class EstimatorFlags(enum.IntFlag):
    """MAVLink ESTIMATOR_STATUS_FLAGS (common.xml); the values are the wire's."""

    ATTITUDE = 1
    VELOCITY_HORIZ = 2
    VELOCITY_VERT = 4
    POS_HORIZ_REL = 8
    POS_HORIZ_ABS = 16
    POS_VERT_ABS = 32
    POS_VERT_AGL = 64
    CONST_POS_MODE = 128
    PRED_POS_HORIZ_REL = 256
    PRED_POS_HORIZ_ABS = 512
    GPS_GLITCH = 1024
    ACCEL_ERROR = 2048


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """One ESTIMATOR_STATUS's content (MAVLink's field names) plus the failsafe's booleans.

    Ratios are innovation^2 / (gate^2 S), dimensionless (> 1: the last sample was rejected);
    the accuracies are 1-sigma in metres, horizontal sqrt(var_E + var_N) (the radial RMS),
    vertical sqrt(var_U), of the delayed filter."""

    time_usec: int
    flags: EstimatorFlags
    vel_ratio: float
    pos_horiz_ratio: float
    pos_vert_ratio: float
    hagl_ratio: float
    mag_ratio: float
    tas_ratio: float
    pos_horiz_accuracy: float  # m
    pos_vert_accuracy: float  # m
    vision_lost: bool
    vision_rejected: bool
    imu_lost: bool
    dead_reckoning: bool


class HealthMonitor:
    """Last times and latest ratios of the estimator's inputs, for :meth:`status`."""

    def __init__(self, params: EkfParams) -> None:
        self.imu_timeout_usec = round(params.imu_timeout_s * 1e6)
        self.vision_timeout_usec = round(params.vision_timeout_s * 1e6)
        self.reject_usec = round(params.vision_reject_s * 1e6)
        # set by the estimator at every valid IMU sample (no call: it runs at 400 Hz)
        self.last_imu_usec: int | None = None  # last valid sample
        self.imu_same_since_usec: int | None = None  # first of the run of identical samples
        self.vision_good_usec: int | None = None  # capture time of the newest fused or queued
        self.vision_fused_usec: int | None = None  # fusion times (the horizon's clock)
        self.pos_fused_usec: int | None = None
        self.vel_fused_usec: int | None = None
        self.range_fused_usec: int | None = None
        self.reject_first_usec: int | None = None  # arrival times of the rejected run
        self.reject_last_usec: int | None = None
        self.ratios: dict[str, dict[int, float]] = {}  # latest per sensor, by axis

    def vision_queued(self, capture_usec: int) -> None:
        if self.vision_good_usec is None or capture_usec > self.vision_good_usec:
            self.vision_good_usec = capture_usec

    def vision_result(self, arrival_usec: int, fused: bool) -> None:
        """A fix judged: rejected (late on arrival, or by the gate at the horizon) or fused.
        Runs are timed by arrival, so a good fix still waiting for the horizon when the bad
        ones start arriving does not end their run: only one that arrived after does."""
        first = self.reject_first_usec
        if fused:
            if first is None or arrival_usec > first:
                self.reject_first_usec = self.reject_last_usec = None
            return
        if first is None:
            self.reject_first_usec = arrival_usec
        self.reject_last_usec = max(arrival_usec, self.reject_last_usec or arrival_usec)

    def status(
        self,
        now_usec: int,
        *,
        aligned: bool,
        on_pad: bool,
        horizon_usec: int,
        height_above_pad_m: float,
        pos_var_enu_m2: tuple[float, float, float],
    ) -> EstimatorStatus:
        """The status at ``now_usec`` (the IMU's clock) from the filter's state."""
        imu_quiet = (
            self.last_imu_usec is None or now_usec - self.last_imu_usec > self.imu_timeout_usec
        )
        in_air = aligned and not on_pad and height_above_pad_m > IN_AIR_HEIGHT_M
        same = self.imu_same_since_usec
        stuck = (
            in_air
            and same is not None
            and (self.last_imu_usec or 0) - same >= self.imu_timeout_usec
        )
        imu_lost = aligned and (imu_quiet or stuck)
        good = self.vision_good_usec
        vision_fresh = good is not None and now_usec - good <= self.vision_timeout_usec
        vision_lost = good is not None and not vision_fresh
        first, last = self.reject_first_usec, self.reject_last_usec
        rejected = first is not None and last is not None and last - first >= self.reject_usec

        def active(t: int | None) -> bool:
            return aligned and t is not None and horizon_usec - t <= self.vision_timeout_usec

        flags = EstimatorFlags(0)
        if aligned and not imu_lost:
            flags |= EstimatorFlags.ATTITUDE
            hpos, hvel = active(self.pos_fused_usec), active(self.vel_fused_usec)
            if hvel or hpos:
                flags |= EstimatorFlags.VELOCITY_HORIZ
            if hvel or hpos or active(self.range_fused_usec):
                flags |= EstimatorFlags.VELOCITY_VERT
            if hpos:
                flags |= EstimatorFlags.POS_HORIZ_REL
            if active(self.range_fused_usec):
                flags |= EstimatorFlags.POS_VERT_AGL
            if on_pad:
                flags |= EstimatorFlags.CONST_POS_MODE
            if hpos or on_pad:  # on the pad: relative position good once aiding starts
                flags |= EstimatorFlags.PRED_POS_HORIZ_REL
        if imu_lost:
            flags |= EstimatorFlags.ACCEL_ERROR
        r = self.ratios
        none: dict[int, float] = {}
        pos = r.get("vision_pos", none)
        vx, vy, vz = pos_var_enu_m2
        return EstimatorStatus(
            time_usec=int(now_usec),
            flags=flags,
            vel_ratio=max(r.get("vision_vel", none).values(), default=0.0),
            pos_horiz_ratio=max(pos.get(0, 0.0), pos.get(1, 0.0)),
            # the height source's: the vision height when fused (EKF2_EV_CTRL bit 1), else the
            # rangefinder (PX4 reports its active height reference here)
            pos_vert_ratio=pos[2] if 2 in pos else max(r.get("range", none).values(), default=0.0),
            hagl_ratio=max(r.get("range", none).values(), default=0.0),
            mag_ratio=max(r.get("vision_yaw", none).values(), default=0.0),
            tas_ratio=0.0,
            pos_horiz_accuracy=math.sqrt(max(vx + vy, 0.0)),
            pos_vert_accuracy=math.sqrt(max(vz, 0.0)),
            vision_lost=vision_lost,
            vision_rejected=rejected,
            imu_lost=imu_lost,
            dead_reckoning=in_air and not vision_fresh,
        )
