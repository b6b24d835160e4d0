"""The navigation the FCU flies on when it runs its own estimator (``--nav ekf``).

One object per vehicle, fed the decoded sensor samples in the order they arrive, asked for
the current state once per control step. It is the same code in the FCU process and in the
in-process runner (``sitl.simulation``), so the two fly the same estimator.

On the pad: the estimator levels (EKF2_ALIGN_T), then fuses zero velocity and the pad
position for ``SETTLE_S`` so that its gyro bias and covariance settle; from then on it is
*ready* (the pre-arm check passes) and it holds: it fuses nothing more until the rotors are
commanded for the first time. Holding makes the flight independent of how long the vehicle
waited on the pad (the wall clock decides that), so the same seed gives the same flight, and
it loses nothing: the simulator's samples on the pad are the resting truth, the same every
step (``sim_bridge.sim_core``). The rangefinder and the odometry are fused from the lift-off
on; before, the pad fusion is the aiding (a rangefinder reading on the pad says nothing the
pad position does not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.estimator import Estimate, Estimator
from fcu.estimation.measurements import ImuInput, RangeInput, VisionFrame, VisionInput
from sim_bridge.common.state import Vec3, VehicleState

# What the controller flies on: this estimator on the raw sensors, or the simulator's
# navigation solution (truth plus its error model, for controller-only studies).
NAV_SOURCES = ("ekf", "ideal")
# Pad fusion after levelling before the estimate counts as ready. The gyro's biases
# (EKF2_GBIAS_INIT: 0.1 rad/s unknown at switch-on) are learnt here: x and y through the tilt
# that the zero velocity sees, z through the heading held at rest. The climb to the
# odometry's 1 m floor is then dead-reckoned on settled biases. After 1 s they were not: the
# horizontal error reached 12 cm before the first fix, and the fix's correction became the
# controller's largest error (control error of the default S2 flight 6.6 mm; 4.8 mm after
# 2 s, 4.7 mm after 3 s).
SETTLE_S = 2.0
# At rest on the ground (PX4's vehicle_at_rest, from the IMU): for REST_WINDOW_S every gyro
# sample under REST_GYRO_RAD_S and every |specific force| within REST_ACCEL_MPS2 of its value
# at rest on the pad (gravity and the accelerometer's bias),
# near the ground: the estimate within REST_NEAR_GROUND_M of it, or the rangefinder's last
# reading below REST_NEAR_GROUND_M or none since one below RANGE_LOST_LOW_M (it reads nothing
# under its 5 cm minimum, so on the ground it is silent). The limits are ten times the
# simulated BMI-160's 1-sigma noise at 400 Hz (1.7 mrad/s and 0.025 m/s^2, navigation.md §1)
# and far below what hovering in the lightest gust shows (attitude corrections of 0.1 rad/s);
# the height limit keeps a still hover from counting.
REST_WINDOW_S = 0.25
REST_GYRO_RAD_S = 0.02
REST_ACCEL_MPS2 = 0.25
REST_NEAR_GROUND_M = 0.3
RANGE_LOST_LOW_M = 1.0
# the controller's accelerometer is corrected by the estimator's bias once the odometry has
# aided the filter this long (it separates bias from tilt within a few seconds of fixes)
BIAS_TRUSTED_AFTER_USEC = 2_000_000
GROUND_RANGE_M = 0.0


@dataclass(frozen=True, slots=True)
class _GroundRange:
    time_usec: int
    distance_m: float


class OnboardNavigation:
    """The estimator of one vehicle with the pad rules above."""

    def __init__(
        self,
        params: EkfParams,
        gravity_mps2: float,
        *,
        pad_enu_m: Vec3 = (0.0, 0.0, 0.0),
        pad_yaw_rad: float = 0.0,
        ground_alt_m: float = 0.0,
        vision_frame: VisionFrame | None = None,
    ) -> None:
        self.params = params
        self.ground_alt_m = ground_alt_m
        self._still_since_usec: int | None = None
        self._low_range = False  # the rangefinder's last reading says: near the ground
        self._last_range_m = math.inf
        self.at_rest = False
        self.estimator = Estimator(
            params,
            gravity_mps2,
            initial_pos_enu_m=pad_enu_m,
            initial_yaw_rad=pad_yaw_rad,
            ground_alt_m=ground_alt_m,
            vision_frame=vision_frame,
        )
        self._settled_usec: int | None = None  # the stamp from which the estimate is ready
        self.flying = False  # the rotors have been commanded: every sample is fused
        self._resume = False  # the next IMU sample restarts the estimator's clock
        self._holding = False
        self._aided_since_usec: int | None = None  # the odometry's first fused fix
        self._estimate: Estimate | None = None

    # ---- state ----

    @property
    def ready(self) -> bool:
        """Levelled and settled (the pre-arm check), or already flying."""
        return self._estimate is not None and (
            self.flying
            or (self._settled_usec is not None and self._estimate.time_usec >= self._settled_usec)
        )

    @property
    def reason(self) -> str:
        """Why not ready ("" when ready)."""
        if self.ready:
            return ""
        if not self.estimator.aligned:
            return f"estimator not aligned: {self.estimator.reason}"
        return "estimator settling on the pad"

    @property
    def estimate(self) -> Estimate | None:
        """The current estimate (None before levelling)."""
        return self._estimate

    @property
    def state(self) -> VehicleState | None:
        return None if self._estimate is None else self._estimate.state

    def corrected_accel_frd_mps2(self, accel_frd_mps2: Vec3) -> Vec3:
        """An accelerometer sample (body FRD) less the estimator's accelerometer bias: what
        the controller's observers read, so that a turn-on bias (a BMI-160's is up to 0.39
        m/s^2) is not taken for a disturbance. The sample itself before levelling."""
        ekf = self.estimator.ekf
        aided, since = self.estimator.health.pos_fused_usec, self._aided_since_usec
        if ekf is None or aided is None or since is None:
            return accel_frd_mps2
        if aided - since < BIAS_TRUSTED_AFTER_USEC:
            # before the odometry has aided the filter for a while its horizontal bias is
            # its tilt error (they are one unknown on the pad and in the dead-reckoned
            # climb): taken as the sensor's, it steps the observers' disturbance at lift-off
            return accel_frd_mps2
        bx, by, bz = ekf.accel_bias_flu_mps2  # body FLU: FRD's y and z change sign
        ax, ay, az = accel_frd_mps2
        return (ax - bx, ay + by, az + bz)

    def lift_off(self) -> None:
        """The rotors are commanded from now on: fuse every sensor from the next sample."""
        if not self.flying:
            self.flying = True
            self._resume = True

    # ---- samples ----

    def imu(self, sample: ImuInput) -> None:
        est = self.estimator
        if not self.flying and self.ready:
            # holding on the pad: nothing is fused, but the IMU is alive (its health timeout)
            if not self._holding:
                self._holding = True
                est.catch_up()  # the hold's length then changes nothing
            est.health.last_imu_usec = int(sample.time_usec)
            return
        if self._resume:
            self._resume = False
            est.restart_clock()
            est.leave_pad()
        if self.flying:
            self._detect_rest(sample)
        est.push_imu(sample)
        if self._aided_since_usec is None:
            self._aided_since_usec = est.health.pos_fused_usec
        if self._settled_usec is None and est.aligned:
            self._settled_usec = int(sample.time_usec) + round(SETTLE_S * 1e6)
        self._estimate = est.estimate()

    def range(self, sample: RangeInput) -> None:
        d = sample.distance_m
        if d is not None:
            self._low_range = d < REST_NEAR_GROUND_M
            self._last_range_m = d
        else:
            if self._last_range_m < RANGE_LOST_LOW_M:
                self._low_range = True  # went silent on the way down: under its minimum
            if self._low_range:
                # silent under its minimum near the ground: the vehicle is below it, so it
                # reads the ground clearance at rest (PX4's EKF2_MIN_RNG; the body origin is
                # at the skids)
                sample = _GroundRange(sample.time_usec, GROUND_RANGE_M)
        if self.flying:
            self.estimator.push_range(sample)

    def vision(self, sample: VisionInput) -> None:
        if self.flying:
            self.estimator.push_vision(sample)

    def _detect_rest(self, sample: ImuInput) -> None:
        ax, ay, az = sample.accel_frd_mps2
        gx, gy, gz = sample.gyro_frd_rad_s
        f = (ax * ax + ay * ay + az * az) ** 0.5
        still = (
            max(abs(gx), abs(gy), abs(gz)) < REST_GYRO_RAD_S
            # against this vehicle's |f| on the pad, not nominal gravity: an accelerometer
            # bias (up to 0.39 m/s^2) would otherwise keep it from ever being at rest
            and abs(f - self.estimator.still_specific_force_mps2) < REST_ACCEL_MPS2
        )
        est = self._estimate
        near = self._low_range or (
            est is not None and est.state.pos_enu_m[2] - self.ground_alt_m < REST_NEAR_GROUND_M
        )
        t = int(sample.time_usec)
        if not (still and near):
            self._still_since_usec = None
        elif self._still_since_usec is None:
            self._still_since_usec = t
        at_rest = self._still_since_usec is not None and t - self._still_since_usec >= round(
            REST_WINDOW_S * 1e6
        )
        if at_rest != self.at_rest:
            self.at_rest = at_rest
            self.estimator.set_at_rest(at_rest)
