"""The estimator: alignment, the delayed fusion horizon and the output predictor.

Every IMU sample goes to the output predictor at once and into a buffer; the error-state
filter runs EKF2_DELAY_MAX behind, on the buffered samples. Range and vision samples wait in
per-sensor buffers, ordered by their fusion time (the capture time: ``time_usec`` when the
sample is capture-stamped, else ``time_usec`` minus EKF2_RNG_DELAY / EKF2_EV_DELAY), and are
fused in time order once the horizon has reached it (within one IMU step). A sample that
arrives older than the horizon cannot be fused any more: it is counted late. Before the first
range or vision sample the vehicle is on the pad: the filter fuses zero velocity and the pad
position (EKF2_ZVEL_NOISE), so the biases settle before lift-off.

Every input is checked: a non-finite value or stamp, a stamp that does not advance, never
raises, it is counted (:class:`fcu.estimation.measurements.EstimatorCounts`).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

from fcu.estimation.aiding import range_model, vector_model, yaw_model
from fcu.estimation.alignment import Alignment
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.error_state import POS, VEL, ErrorStateFilter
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
from sim_bridge.common.frames import (
    euler_zyx_from_quat,
    frd_to_flu,
    quat_from_euler_zyx,
    rates_frd_to_flu,
    rotate_about_z,
)
from sim_bridge.common.rigid_body import body_rates_flu_to_euler_rates
from sim_bridge.common.state import Vec3, VehicleState

MAX_IMU_DT_S = 0.1  # a larger gap is a lost IMU, not a step: the sample only restarts the clock
ZERO_VEL_EVERY = 8  # pad fusion at 50 Hz of a 400 Hz IMU: enough to hold the biases
INNOVATION_LOG = 1024  # recent innovations kept for the caller (bounded)
ZERO_VEL_GATE_SD = 5.0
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
        self._alignment = Alignment(gravity_mps2, params.align_time_s, params.align_accel_tol_mps2)
        self.ekf: ErrorStateFilter | None = None
        self.output: OutputPredictor | None = None
        self._last_imu_usec: int | None = None
        self._last_gyro_flu: Vec3 = (0.0, 0.0, 0.0)
        self._imu_buffer: deque[tuple[int, Vec3, Vec3, float]] = deque()
        self._waiting: dict[str, list[tuple[int, int, object]]] = {"range": [], "vision": []}
        self._seq = 0
        self._on_pad = True
        self._rest_pos_enu_m: Vec3 | None = None  # at rest on the ground: held here
        self._steps = 0
        self._ev_ctrl = int(params.vision_control)

    @property
    def aligned(self) -> bool:
        return self.ekf is not None

    @property
    def reason(self) -> str:
        return "" if self.aligned else self._alignment.reason

    # ---- inputs ----

    def push_imu(self, sample: ImuInput) -> bool:
        """One IMU sample (FRD); False when it is rejected (counted)."""
        c = self.counts.imu
        c.received += 1
        a, g, t = sample.accel_frd_mps2, sample.gyro_frd_rad_s, sample.time_usec
        if not (_finite(*a, *g, float(t))):
            c.rejected_nonfinite += 1
            return False
        t = int(t)
        last = self._last_imu_usec
        if last is not None and t <= last:
            c.rejected_invalid += 1
            return False
        self._last_imu_usec = t
        dt_s = 0.0 if last is None else (t - last) * 1e-6
        if dt_s <= 0.0 or dt_s > MAX_IMU_DT_S:
            c.not_used += 1  # restarts the clock
            return True
        accel_flu, gyro_flu = frd_to_flu(a), rates_frd_to_flu(g)
        self._last_gyro_flu = gyro_flu
        c.fused += 1
        if self.ekf is None:
            self._align(t, accel_flu, gyro_flu)
            return True
        ekf, out = self.ekf, self.output
        assert out is not None
        out.step(
            t,
            accel_flu,
            gyro_flu,
            dt_s,
            ekf.gyro_bias_flu_rad_s,
            ekf.accel_bias_flu_mps2,
            self.gravity_mps2,
        )
        self._imu_buffer.append((t, accel_flu, gyro_flu, dt_s))
        horizon = t - self.params.delay_max_usec
        while self._imu_buffer and self._imu_buffer[0][0] <= horizon:
            tk, ak, gk, dtk = self._imu_buffer.popleft()
            ekf.predict(ak, gk, dtk, tk)
            self._fuse_due(tk)
            out.correct(
                tk,
                ekf.q_enu_flu,
                ekf.vel_enu_mps,
                ekf.pos_enu_m,
                dtk,
                self.params.tau_vel_s,
                self.params.tau_pos_s,
            )
        return True

    def restart_clock(self) -> None:
        """The next IMU sample only restarts the clock (after a pause the caller chose, e.g.
        a hold on the pad): the time since the last one is not integrated."""
        self._last_imu_usec = None

    def leave_pad(self) -> None:
        """The vehicle is leaving the pad: the zero-velocity and pad-position fusion stops
        (it also stops at the first range or vision sample kept for fusion)."""
        self._on_pad = False

    def set_at_rest(self, at_rest: bool) -> None:
        """The caller's rest detector: while at rest on the ground (after a landing, or
        spooling up on the pad) zero velocity and the position where the rest began are
        fused, as on the pad (PX4's zero-velocity update); without aiding near the ground
        (no odometry below its floor, the rangefinder below its minimum) that is what keeps
        the estimate from drifting."""
        if not at_rest:
            self._rest_pos_enu_m = None
        elif self._rest_pos_enu_m is None and self.ekf is not None:
            self._rest_pos_enu_m = self.ekf.pos_enu_m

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
        if t_fuse < self.ekf.time_usec:
            c.rejected_late += 1
            return False
        self._on_pad = False
        queue = self._waiting[sensor]
        if len(queue) >= int(self.params.buffer_len):
            queue.pop(0)
            c.dropped_overflow += 1
        self._seq += 1
        bisect.insort(queue, (t_fuse, self._seq, sample), key=lambda e: (e[0], e[1]))
        return True

    # ---- alignment ----

    def _align(self, t: int, accel_flu: Vec3, gyro_flu: Vec3) -> None:
        lev = self._alignment.add(t, accel_flu, gyro_flu)
        if lev is None:
            return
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

    # ---- fusion on the horizon ----

    def _fuse_due(self, t_horizon: int) -> None:
        self._steps += 1
        resting = self._on_pad or self._rest_pos_enu_m is not None
        if resting and self._steps % ZERO_VEL_EVERY == 0:
            self._fuse_pad(t_horizon)
        waiting = self._waiting
        for _ in range(2 * int(self.params.buffer_len)):  # bounded: each pass removes one
            head = None
            for sensor in ("range", "vision"):
                q = waiting[sensor]
                if q and q[0][0] <= t_horizon and (head is None or q[0][0] < waiting[head][0][0]):
                    head = sensor
            if head is None:
                return
            t_fuse, _, sample = waiting[head].pop(0)
            if head == "range":
                self._fuse_range(t_fuse, sample)  # type: ignore[arg-type]
            else:
                self._fuse_vision(t_fuse, sample)  # type: ignore[arg-type]

    def _apply(self, t: int, name: str, model, gate_sd: float, counts: SensorCounts | None) -> bool:
        ekf = self.ekf
        assert ekf is not None
        rows, innov, var = model
        s, ratios = ekf.test_ratios(rows, innov, var, gate_sd)
        for axis, (y, si, r) in enumerate(zip(innov, s, ratios, strict=True)):
            self.innovations.append(Innovation(t, name, axis, y, si, r))
        if max(ratios) > 1.0:
            if counts is not None:
                counts.rejected_gate += 1
            return False
        ekf.fuse(rows, innov, var)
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
        self._apply(
            t,
            "pad_pos",
            vector_model(
                POS, self._rest_pos_enu_m or self.initial_pos_enu_m, ekf.pos_enu_m, var, (0, 1, 2)
            ),
            ZERO_VEL_GATE_SD,
            None,
        )

    def _fuse_range(self, t: int, sample: RangeInput) -> None:
        p, c = self.params, self.counts.range
        assert self.ekf is not None and sample.distance_m is not None
        model = range_model(
            self.ekf, sample.distance_m, self.ground_alt_m, p.range_noise_m, p.range_noise_scale
        )
        if model is None:
            c.rejected_invalid += 1
            return
        if self._apply(t, "range", model, p.range_gate_sd, c):
            c.fused += 1

    def _fuse_vision(self, t: int, sample: VisionInput) -> None:
        p, c, ekf = self.params, self.counts.vision, self.ekf
        assert ekf is not None
        heading = self.vision_frame.heading_enu_rad
        ok = True
        axes = tuple(
            i for i, bit in ((0, EV_HPOS), (1, EV_HPOS), (2, EV_VPOS)) if self._ev_ctrl & bit
        )
        if axes:
            var = max(sample.pos_variance_m2, p.vision_pos_noise_m**2)
            pos = rotate_about_z(sample.pos_enu_m, heading)
            ok &= self._apply(
                t,
                "vision_pos",
                vector_model(POS, pos, ekf.pos_enu_m, var, axes),
                p.vision_pos_gate_sd,
                c,
            )
        if self._ev_ctrl & EV_VEL:
            var = max(sample.vel_variance_m2ps2, p.vision_vel_noise_mps**2)
            vel = rotate_about_z(sample.vel_enu_mps, heading)
            ok &= self._apply(
                t,
                "vision_vel",
                vector_model(VEL, vel, ekf.vel_enu_mps, var, (0, 1, 2)),
                p.vision_vel_gate_sd,
                c,
            )
        if self._ev_ctrl & EV_YAW:
            var = max(sample.yaw_variance_rad2, p.vision_yaw_noise_rad**2)
            model = yaw_model(ekf, sample.euler_rad[2] + heading, var)
            if model is not None:
                ok &= self._apply(t, "vision_yaw", model, p.heading_gate_sd, c)
        if ok:
            c.fused += 1

    # ---- output ----

    def estimate(self) -> Estimate | None:
        """The current state (None before alignment)."""
        if self.ekf is None or self.output is None:
            return None
        out = self.output
        euler = euler_zyx_from_quat(out.q_enu_flu)
        bg = self.ekf.gyro_bias_flu_rad_s
        w = self._last_gyro_flu
        omega = (w[0] - bg[0], w[1] - bg[1], w[2] - bg[2])
        state = VehicleState(
            out.time_usec * 1e-6,
            out.pos_enu_m,
            out.vel_enu_mps,
            euler,
            body_rates_flu_to_euler_rates(euler, omega),
        )
        return Estimate(out.time_usec, state, self.ekf.std(POS), self.ekf.std(VEL), True, "")
