"""The estimator: alignment, the delayed fusion horizon and the output predictor.

Every IMU sample goes to the output predictor at once and is summed into delta angles and
velocities over EKF2_PREDICT_US (PX4's down-sampling; the rotation within the 10 ms interval
is taken to first order, dv += f dt + (da x f dt) / 2, a 1e-5 relative error at 1 rad/s); each
sum goes into a buffer, and the error-state filter predicts on it once the fusion horizon,
EKF2_DELAY_MAX behind the newest sample, has reached its end. Range and vision samples wait in
per-sensor buffers, ordered by their fusion time (the capture time: ``time_usec`` when the
sample is capture-stamped, else ``time_usec`` minus EKF2_RNG_DELAY / EKF2_EV_DELAY), and are
fused in time order at the first filter step at or past it (within one EKF2_PREDICT_US, the
models moving the position back along the velocity by the difference). A sample that
arrives older than the horizon cannot be fused any more: it is counted late; one
capture-stamped more than a filter period after its arrival (the IMU's newest sample) cannot
be true and is counted as from the future (a sensor clock out of sync). Until the first
range or vision sample, or until the specific force at the horizon leaves gravity by more
than EKF2_ALIGN_ATOL (lift-off), the vehicle is on the pad: the filter fuses zero velocity and
the pad position (EKF2_ZVEL_NOISE) at 50 Hz, so the biases settle before lift-off.

Every input is checked: a non-finite value or stamp, a stamp that does not advance, never
raises, it is counted (:class:`fcu.estimation.measurements.EstimatorCounts`). The health that
ESTIMATOR_STATUS and the failsafes read is :meth:`Estimator.status` (:mod:`fcu.estimation.health`).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from fcu.estimation.aiding import (
    RANGE_CORRECTS,
    range_model,
    vector_model,
    vision_pos_model,
    vision_vel_model,
    yaw_model,
)
from fcu.estimation.alignment import Alignment
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.error_state import POS, VEL, ErrorStateFilter
from fcu.estimation.health import EstimatorStatus, HealthMonitor
from fcu.estimation.measurements import (
    EstimatorCounts,
    ImuInput,
    Innovation,
    RangeInput,
    SensorCounts,
    VisionFrame,
    VisionInput,
)
from fcu.estimation.output_predictor import OutputPredictor
from sim_bridge.common.frames import euler_zyx_from_quat, quat_from_euler_zyx, rotate_about_z
from sim_bridge.common.rigid_body import body_rates_flu_to_euler_rates
from sim_bridge.common.state import Vec3, VehicleState

MAX_IMU_DT_S = 0.1  # a larger gap is a lost IMU, not a step: the sample only restarts the clock
PAD_FUSION_USEC = 20_000  # pad fusion at 50 Hz: enough to hold the biases
INNOVATION_LOG = 1024  # recent innovations kept for the caller (bounded)
ZERO_VEL_GATE_SD = 5.0
# At rest without a heading source (the odometry's), the heading recorded when the rest began
# is fused every 200 ms with a variance of 0.01 rad^2, as EKF2's zero-innovation heading
# update at rest does: the yaw gyro bias (EKF2_GBIAS_INIT 0.1 rad/s) is learnt on the pad.
# Without it the heading left the pad 13 deg uncertain after the 2 s climb to the odometry's
# floor, the rangefinder's noise in the tilted climb pulled it 4 deg off through the
# covariance, and the first fix pushed that back through the horizontal velocity.
STATIC_YAW_USEC = 200_000
STATIC_YAW_VAR_RAD2 = 0.01
EV_HPOS, EV_VPOS, EV_VEL, EV_YAW = 1, 2, 4, 8  # EKF2_EV_CTRL bits


@dataclass(frozen=True, slots=True)
class Estimate:
    """What the controller reads: the current state and its 1-sigma accuracies."""

    time_usec: int
    state: VehicleState
    pos_std_enu_m: Vec3  # of the delayed filter
    vel_std_enu_mps: Vec3
    aligned: bool
    reason: str  # why not aligned ("" once it is)


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class Estimator:
    """The navigation estimator of one vehicle, fed sample by sample."""

    def __init__(
        self,
        params: EkfParams,
        gravity_mps2: float,
        *,
        initial_pos_enu_m: Vec3,
        initial_yaw_rad: float,
        ground_alt_m: float,
        vision_frame: VisionFrame | None = None,
    ) -> None:
        self.params = params
        self.gravity_mps2 = float(gravity_mps2)
        self.initial_pos_enu_m = initial_pos_enu_m
        self.initial_yaw_rad = initial_yaw_rad
        self.ground_alt_m = ground_alt_m
        self.vision_frame = vision_frame if vision_frame is not None else VisionFrame()
        self.counts = EstimatorCounts()
        self.innovations: deque[Innovation] = deque(maxlen=INNOVATION_LOG)
        self.health = HealthMonitor(params)
        self._alignment = Alignment(gravity_mps2, params.align_time_s, params.align_accel_tol_mps2)
        self.ekf: ErrorStateFilter | None = None
        self.output: OutputPredictor | None = None
        self._last_imu_usec: int | None = None
        self._last_accel: Vec3 | None = None  # the last valid raw sample (FRD)
        self._last_gyro: Vec3 | None = None
        self._pos_std: Vec3 = (0.0, 0.0, 0.0)  # of the filter, after its last step
        self._vel_std: Vec3 = (0.0, 0.0, 0.0)
        self._last_gyro_flu: Vec3 = (0.0, 0.0, 0.0)
        # the down-sampler's sums over the current EKF2_PREDICT_US interval (body FLU)
        self._predict_usec = int(params.predict_us)
        self._acc_dt_s = 0.0
        self._acc_da = [0.0, 0.0, 0.0]
        self._acc_dv = [0.0, 0.0, 0.0]
        self._delta_buffer: deque[tuple[int, Vec3, Vec3, float]] = deque()
        # per sensor: (fusion time, arrival order, arrival time on the IMU clock, sample)
        self._waiting: dict[str, list[tuple[int, int, int, object]]] = {"range": [], "vision": []}
        self._seq = 0
        self._on_pad = True
        self._at_rest = False  # the caller's rest detector: zero velocity is fused
        self._next_pad_usec = 0
        self._static_yaw_rad: float | None = None  # the heading held while at rest
        self._next_static_yaw_usec = 0
        self._pad_force_mps2 = self.gravity_mps2
        self._ev_ctrl = int(params.vision_control)
        self.resets = 0  # filter restarts after a numerical fault (``_reset``)
        self.reset_reason = ""

    @property
    def aligned(self) -> bool:
        return self.ekf is not None

    @property
    def reason(self) -> str:
        if self.aligned:
            return ""
        if self.resets:
            return f"reset after a {self.reset_reason}: {self._alignment.reason}"
        return self._alignment.reason

    # ---- inputs ----

    def push_imu(self, sample: ImuInput) -> bool:
        """One IMU sample (FRD); False when it is rejected (counted)."""
        c = self.counts.imu
        c.received += 1
        a, g, t = sample.accel_frd_mps2, sample.gyro_frd_rad_s, sample.time_usec
        # one test for all six: a sum is finite only if every term is (a finite sample so
        # large that the sum overflows is garbage too)
        if not (math.isfinite(a[0] + a[1] + a[2] + g[0] + g[1] + g[2]) and math.isfinite(t)):
            c.rejected_nonfinite += 1
            return False
        t = int(t)
        last = self._last_imu_usec
        if last is not None and t <= last:
            c.rejected_invalid += 1
            return False
        self._last_imu_usec = t
        health = self.health
        health.last_imu_usec = t
        if a != self._last_accel or g != self._last_gyro:
            health.imu_same_since_usec = t
            self._last_accel, self._last_gyro = a, g
        dt_s = 0.0 if last is None else (t - last) * 1e-6
        if dt_s <= 0.0 or dt_s > MAX_IMU_DT_S:
            c.not_used += 1  # restarts the clock
            return True
        # body FRD to FLU: y and z change sign
        ax, ay, az = a[0], -a[1], -a[2]
        wx, wy, wz = g[0], -g[1], -g[2]
        self._last_gyro_flu = (wx, wy, wz)
        c.fused += 1
        out = self.output
        if out is None:
            self._align(t, (ax, ay, az), (wx, wy, wz))
            return True
        out.step(t, ax, ay, az, wx, wy, wz, dt_s, self.gravity_mps2)
        # down-sampling: dv += f dt + (da x f dt) / 2 with da the angle summed so far
        da, dv = self._acc_da, self._acc_dv
        fx, fy, fz = ax * dt_s, ay * dt_s, az * dt_s
        dv[0] += fx + 0.5 * (da[1] * fz - da[2] * fy)
        dv[1] += fy + 0.5 * (da[2] * fx - da[0] * fz)
        dv[2] += fz + 0.5 * (da[0] * fy - da[1] * fx)
        da[0] += wx * dt_s
        da[1] += wy * dt_s
        da[2] += wz * dt_s
        self._acc_dt_s += dt_s
        # the interval ends at the first sample within half a sample of EKF2_PREDICT_US
        if self._acc_dt_s * 1e6 + 0.5 * dt_s * 1e6 >= self._predict_usec:
            self._delta_buffer.append((t, tuple(da), tuple(dv), self._acc_dt_s))  # type: ignore[arg-type]
            self._acc_da, self._acc_dv, self._acc_dt_s = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0
            self._run_horizon(t - self.params.delay_max_usec)
        return True

    def _run_horizon(self, horizon: int) -> None:
        ekf, out, buf, p = self.ekf, self.output, self._delta_buffer, self.params
        assert ekf is not None and out is not None
        if not buf or buf[0][0] > horizon:
            return
        try:
            while buf and buf[0][0] <= horizon:
                tk, dak, dvk, dtk = buf.popleft()
                ekf.predict(dak, dvk, dtk, tk)
                if self._on_pad and dtk > 0.0:
                    # lifting off: the specific force leaves its value on the pad (the
                    # alignment's stillness test, on the 10 ms mean), so zero velocity is no
                    # longer true
                    f = math.sqrt(dvk[0] ** 2 + dvk[1] ** 2 + dvk[2] ** 2) / dtk
                    if abs(f - self._pad_force_mps2) > p.align_accel_tol_mps2:
                        self._on_pad = False
                self._fuse_due(tk)
                out.gyro_bias, out.accel_bias = ekf.gyro_bias_flu_rad_s, ekf.accel_bias_flu_mps2
                out.correct(
                    tk, ekf.q_enu_flu, ekf.vel_enu_mps, ekf.pos_enu_m, dtk, p.tau_vel_s, p.tau_pos_s
                )
            state = (*ekf.q_enu_flu, *ekf.vel_enu_mps, *ekf.pos_enu_m, *out.q_enu_flu)
            lost = not _finite(*state, *out.vel_enu_mps, *out.pos_enu_m, float(ekf.P.trace()))
        except (ValueError, ZeroDivisionError, OverflowError):  # a quaternion of 0 or NaN
            lost = True
        if lost:
            self._reset("numerical fault")
            return
        self._pos_std, self._vel_std = ekf.std(POS), ekf.std(VEL)

    def _reset(self, why: str) -> None:
        """The filter's state is lost (non-finite, e.g. fed a wreck's tumble): start again
        from levelling, as at switch-on (EKF2 resets on a numerical error too). Counted in
        ``resets``, with ``why`` as the reason until it has levelled again."""
        self.resets += 1
        self.reset_reason = why
        self.ekf = None
        self.output = None
        self._alignment = Alignment(
            self.gravity_mps2, self.params.align_time_s, self.params.align_accel_tol_mps2
        )
        self._delta_buffer.clear()
        self._acc_da, self._acc_dv, self._acc_dt_s = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0
        for queue in self._waiting.values():
            queue.clear()
        self._on_pad = True
        self._static_yaw_rad = None

    def restart_clock(self) -> None:
        """The next IMU sample only restarts the clock (after a pause the caller chose, e.g.
        a hold on the pad): the time since the last one is not integrated."""
        self._last_imu_usec = None
        self._acc_da, self._acc_dv, self._acc_dt_s = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0
        self._next_pad_usec = 0  # the rest fusion's phase restarts with the clock

    @property
    def still_specific_force_mps2(self) -> float:
        """|specific force| of this vehicle at rest: the levelled window's mean (gravity plus
        the accelerometer's bias along it), nominal gravity before levelling."""
        return self._pad_force_mps2

    def catch_up(self) -> None:
        """Run the delayed filter up to the last IMU sample (before a hold: a hold of any
        length then resumes from the same filter state, and the horizon lags again from the
        resume on)."""
        if self.ekf is not None and self._last_imu_usec is not None:
            self._run_horizon(self._last_imu_usec)

    def leave_pad(self) -> None:
        """The vehicle is leaving the pad: the zero-velocity and pad-position fusion stops
        (it also stops at the first range or vision sample kept for fusion)."""
        self._on_pad = False

    def set_at_rest(self, at_rest: bool) -> None:
        """The caller's rest detector: while at rest on the ground (after a landing, or
        spooling up on the pad) zero velocity is fused (PX4's zero-velocity update); without
        aiding near the ground (no odometry below its floor, the rangefinder below its
        minimum) that is what keeps the estimate from drifting."""
        self._at_rest = bool(at_rest)

    def push_range(self, sample: RangeInput, *, capture_stamped: bool = True) -> bool:
        """One rangefinder sample; False when it is not kept for fusion (counted)."""
        d = sample.distance_m
        if d is None:
            self.counts.range.received += 1
            self.counts.range.rejected_invalid += 1
            return False
        return self._enqueue(
            "range", sample, (float(d),), capture_stamped, self.params.range_delay_ms
        )

    def push_vision(self, sample: VisionInput, *, capture_stamped: bool = True) -> bool:
        """One odometry fix; False when it is not kept for fusion (counted)."""
        values = (
            *sample.pos_enu_m,
            *sample.vel_enu_mps,
            sample.euler_rad[2],
            sample.pos_variance_m2,
            sample.vel_variance_m2ps2,
            sample.yaw_variance_rad2,
        )
        return self._enqueue("vision", sample, values, capture_stamped, self.params.vision_delay_ms)

    def _enqueue(
        self,
        sensor: str,
        sample: object,
        values: tuple[float, ...],
        capture_stamped: bool,
        delay_ms: float,
    ) -> bool:
        c: SensorCounts = getattr(self.counts, sensor)
        c.received += 1
        t = sample.time_usec  # type: ignore[attr-defined]
        if not _finite(*values, float(t)):
            c.rejected_nonfinite += 1
            return False
        if self.ekf is None:
            c.not_used += 1
            return False
        t_fuse = int(t) - (0 if capture_stamped else round(delay_ms * 1000.0))
        arrival = self._last_imu_usec or 0
        if t_fuse < self.ekf.time_usec:
            c.rejected_late += 1
            if sensor == "vision":
                self.health.vision_result(arrival, fused=False)
            return False
        if capture_stamped and t_fuse > arrival + self._predict_usec:
            # captured after it arrived: impossible, so the sensor's clock has left the IMU's
            # (Ingenuity's flight 53). Queued, it would wait for the horizon and be fused as
            # the state of a later instant, a position error of the speed times the offset
            # that the gate lets through while the filter's variance is large. Within one
            # filter period of the arrival it is the same instant to the filter.
            c.rejected_future += 1
            if sensor == "vision":
                self.health.vision_result(arrival, fused=False)
            return False
        self._on_pad = False
        queue = self._waiting[sensor]
        if len(queue) >= int(self.params.buffer_len):
            queue.pop(0)
            c.dropped_overflow += 1
        self._seq += 1
        bisect.insort(queue, (t_fuse, self._seq, arrival, sample), key=lambda e: (e[0], e[1]))
        if sensor == "vision":
            self.health.vision_queued(t_fuse)
        return True

    # ---- alignment ----

    def _align(self, t: int, accel_flu: Vec3, gyro_flu: Vec3) -> None:
        lev = self._alignment.add(t, accel_flu, gyro_flu)
        if lev is None:
            return
        self._pad_force_mps2 = lev.specific_force_mps2  # what "still" reads on this pad
        q = quat_from_euler_zyx(lev.roll_rad, lev.pitch_rad, self.initial_yaw_rad)
        self.ekf = ErrorStateFilter(
            self.params,
            self.gravity_mps2,
            time_usec=t,
            q_enu_flu=q,
            pos_enu_m=self.initial_pos_enu_m,
            gyro_bias_flu_rad_s=lev.gyro_bias_flu_rad_s,
        )
        max_len = self.params.delay_max_usec // 1000 + 16  # >= samples in the horizon at 1 kHz
        self.output = OutputPredictor(
            t, q, (0.0, 0.0, 0.0), self.initial_pos_enu_m, max(64, 4 * max_len)
        )
        self.output.gyro_bias = lev.gyro_bias_flu_rad_s
        self._pos_std, self._vel_std = self.ekf.std(POS), self.ekf.std(VEL)
        self._next_pad_usec = t

    # ---- fusion on the horizon ----

    def _fuse_due(self, t_horizon: int) -> None:
        resting = self._on_pad or self._at_rest
        if resting and t_horizon >= self._next_pad_usec:
            self._next_pad_usec = t_horizon + PAD_FUSION_USEC
            self._fuse_pad(t_horizon)
        if not resting:
            self._static_yaw_rad = None
        elif t_horizon >= self._next_static_yaw_usec:
            self._next_static_yaw_usec = t_horizon + STATIC_YAW_USEC
            self._hold_static_yaw(t_horizon)
        waiting = self._waiting
        for _ in range(2 * int(self.params.buffer_len)):  # bounded: each pass removes one
            head = None
            for sensor in ("range", "vision"):
                q = waiting[sensor]
                if q and q[0][0] <= t_horizon and (head is None or q[0][0] < waiting[head][0][0]):
                    head = sensor
            if head is None:
                return
            t_fuse, _, arrival, sample = waiting[head].pop(0)
            lag_s = (t_horizon - t_fuse) * 1e-6
            if head == "range":
                self._fuse_range(t_fuse, sample, lag_s)  # type: ignore[arg-type]
            else:
                self._fuse_vision(t_fuse, arrival, sample, lag_s)  # type: ignore[arg-type]

    def _apply(
        self,
        t: int,
        name: str,
        model,
        gate_sd: float,
        counts: SensorCounts | None,
        axes: tuple[int, ...] = (0, 1, 2),
        corrects: np.ndarray | None = None,
    ) -> bool:
        ekf = self.ekf
        assert ekf is not None
        rows, innov, var = model
        s, ratios = ekf.test_ratios(rows, innov, var, gate_sd)
        latest = self.health.ratios.setdefault(name, {})
        for axis, y, si, r in zip(axes, innov, s, ratios):
            self.innovations.append(Innovation(t, name, axis, y, si, r))
            latest[axis] = r
        if max(ratios) > 1.0:
            if counts is not None:
                counts.rejected_gate += 1
            return False
        ekf.fuse(rows, innov, var, corrects)
        return True

    def _fuse_pad(self, t: int) -> None:
        ekf = self.ekf
        assert ekf is not None
        var = self.params.zero_vel_noise_mps**2
        self._apply(
            t,
            "zero_vel",
            vector_model(VEL, (0.0, 0.0, 0.0), ekf.vel_enu_mps, var, (0, 1, 2)),
            ZERO_VEL_GATE_SD,
            None,
        )
        if not self._on_pad:
            # at rest away from the pad (after a landing) only the velocity is known: the
            # position is where dead reckoning left it, and fusing it as a measurement would
            # shrink its accuracy below the error it has (PX4's zero-velocity update does not
            # touch the position either)
            return
        self._apply(
            t,
            "pad_pos",
            vector_model(POS, self.initial_pos_enu_m, ekf.pos_enu_m, var, (0, 1, 2)),
            ZERO_VEL_GATE_SD,
            None,
        )

    def _hold_static_yaw(self, t: int) -> None:
        ekf = self.ekf
        assert ekf is not None
        vision_yaw = self._ev_ctrl & EV_YAW and self.health.vision_fused_usec is not None
        if vision_yaw and t - self.health.vision_fused_usec <= self.health.vision_timeout_usec:
            return  # the odometry's heading is fused
        yaw = euler_zyx_from_quat(ekf.q_enu_flu)[2]
        if self._static_yaw_rad is None:
            self._static_yaw_rad = yaw
            return
        model = yaw_model(ekf, self._static_yaw_rad, STATIC_YAW_VAR_RAD2, through_frame=False)
        if model is not None:
            self._apply(t, "static_yaw", model, ZERO_VEL_GATE_SD, None, (0,))

    def _fuse_range(self, t: int, sample: RangeInput, lag_s: float) -> None:
        p, c = self.params, self.counts.range
        assert self.ekf is not None and sample.distance_m is not None
        model = range_model(
            self.ekf,
            sample.distance_m,
            self.ground_alt_m,
            p.range_noise_m,
            p.range_noise_scale,
            lag_s,
        )
        if model is None:
            c.rejected_invalid += 1
            return
        corrects = None if self._horizontally_aided(t) else RANGE_CORRECTS
        if self._apply(t, "range", model, p.range_gate_sd, c, (0,), corrects):
            c.fused += 1
            self.health.range_fused_usec = t

    def _horizontally_aided(self, t: int) -> bool:
        """The odometry's position or velocity fused within EKF2_EV_TOUT of ``t``."""
        h = self.health
        timeout = h.vision_timeout_usec
        return any(
            fused is not None and t - fused <= timeout
            for fused in (h.pos_fused_usec, h.vel_fused_usec)
        )

    def _fuse_vision(self, t: int, arrival: int, sample: VisionInput, lag_s: float) -> None:
        p, c, ekf, health = self.params, self.counts.vision, self.ekf, self.health
        assert ekf is not None
        heading = self.vision_frame.heading_enu_rad
        from_message = int(p.vision_noise_mode) == 0
        ok = True
        axes = tuple(
            i for i, bit in ((0, EV_HPOS), (1, EV_HPOS), (2, EV_VPOS)) if self._ev_ctrl & bit
        )
        if axes:
            var = p.vision_pos_noise_m**2
            if from_message:
                var = max(sample.pos_variance_m2, var)
            pos = rotate_about_z(sample.pos_enu_m, heading)
            model = vision_pos_model(ekf, pos, var, axes, lag_s)
            if self._apply(t, "vision_pos", model, p.vision_pos_gate_sd, c, axes):
                health.pos_fused_usec = t
            else:
                ok = False
        if self._ev_ctrl & EV_VEL:
            var = p.vision_vel_noise_mps**2
            if from_message:
                var = max(sample.vel_variance_m2ps2, var)
            vel = rotate_about_z(sample.vel_enu_mps, heading)
            model = vision_vel_model(ekf, vel, var, lag_s)
            if self._apply(t, "vision_vel", model, p.vision_vel_gate_sd, c):
                health.vel_fused_usec = t
            else:
                ok = False
        if self._ev_ctrl & EV_YAW:
            var = p.vision_yaw_noise_rad**2
            if from_message:
                var = max(sample.yaw_variance_rad2, var)
            model = yaw_model(ekf, sample.euler_rad[2] + heading, var)
            if model is not None:
                ok &= self._apply(t, "vision_yaw", model, p.heading_gate_sd, c, (0,))
        if ok:
            c.fused += 1
            health.vision_fused_usec = t
        health.vision_result(arrival, fused=ok)

    # ---- output ----

    def estimate(self) -> Estimate | None:
        """The current state (None before alignment)."""
        ekf, out = self.ekf, self.output
        if ekf is None or out is None:
            return None
        # ZYX Euler angles of the output's unit quaternion, and the Euler rates of the
        # bias-corrected gyro (sim_bridge.common.frames / rigid_body, written out: 400 Hz)
        qw, qx, qy, qz = out.q_enu_flu
        r32, r33 = 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
        roll = math.atan2(r32, r33)
        pitch = math.atan2(-2.0 * (qx * qz - qw * qy), math.hypot(r32, r33))
        yaw = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
        bg = ekf.gyro_bias_flu_rad_s
        w = self._last_gyro_flu
        wx, wy, wz = w[0] - bg[0], w[1] - bg[1], w[2] - bg[2]
        sr, cr = math.sin(roll), math.cos(roll)
        cp = math.cos(pitch)
        if abs(cp) < 1e-9:  # gimbal lock: leave it to the general formula
            rates = body_rates_flu_to_euler_rates((roll, pitch, yaw), (wx, wy, wz))
        else:
            tp = math.sin(pitch) / cp
            rates = (wx + sr * tp * wy + cr * tp * wz, cr * wy - sr * wz, (sr * wy + cr * wz) / cp)
        # the velocity of the reported position: inertial, plus the correction's rate
        v, c = out.vel_enu_mps, out.pos_correction_mps
        state = VehicleState(
            out.time_usec * 1e-6,
            out.pos_enu_m,
            (v[0] + c[0], v[1] + c[1], v[2] + c[2]),
            (roll, pitch, yaw),
            rates,
        )
        return Estimate(out.time_usec, state, self._pos_std, self._vel_std, True, "")

    def status(self, now_usec: int) -> EstimatorStatus:
        """Health at ``now_usec`` (the IMU's clock): ESTIMATOR_STATUS's flags, ratios and
        accuracies, and the failsafe's booleans (:mod:`fcu.estimation.health`)."""
        ekf = self.ekf
        if ekf is None:
            var, horizon, height = (0.0, 0.0, 0.0), 0, 0.0
        else:
            d = ekf.P.diagonal()
            var = (float(d[POS]), float(d[POS + 1]), float(d[POS + 2]))
            horizon = ekf.time_usec
            height = ekf.pos_enu_m[2] - self.initial_pos_enu_m[2]
        return self.health.status(
            now_usec,
            aligned=ekf is not None,
            on_pad=self._on_pad,
            horizon_usec=horizon,
            height_above_pad_m=height,
            pos_var_enu_m2=var,
        )
