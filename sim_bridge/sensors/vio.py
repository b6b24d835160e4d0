"""Visual odometry of a downward camera, MAVeN-like: 30 Hz fixes that drift without bound.

Each fix is of the true state at its image's capture time, reaches the FCU ``latency_s``
later (whole steps; :mod:`sim_bridge.sensors.sample_schedule`) and says so: ``time_usec`` is
the capture time, earlier than the step that carries it. Inside, everything is ENU:

    pos = Rz(dpsi) p + b + w_p,   vel = Rz(dpsi) v + w_v,   yaw = psi + dpsi,

with the true position p and velocity v, white noise w_p, w_v (std ``pos_sigma_m``,
``vel_sigma_mps`` per axis and fix), and two random walks that model MAVeN's long-baseline
drift (navigation.md §1.3, "drift in position and heading"): the position drift b (density
``pos_walk``, m/sqrt(s), per axis) and the heading drift dpsi (density ``yaw_walk``,
rad/sqrt(s)). The heading drift turns the whole odometry frame about home (the ENU origin),
so a heading error grows a cross-track error with the distance from home, as for a real VIO. Roll,
pitch and the rates are the truth: an IMU-aided filter observes them through gravity.

No fix is made below ``min_agl_m`` above the ground (Ingenuity's camera starts at about 1 m).
The ground's texture (:mod:`sim_bridge.sensors.texture_profile`) at the vehicle's position,
t in [0, 1], sets the fix's ``quality`` (round(100 t), at least 1) and the chance of losing it:
a fix is lost with probability 1 - t (1 - ``drop``), so featureless ground (t = 0) gives no
fix at all and ``drop`` is the random loss of frames over good ground. When fixes resume
after one or more were lost (or below the minimum height), the filter has a new base image:
``reset_counter`` counts up (wrapping at 256, as its uint8).

Draws (only in flight, as for the IMU: :class:`sim_bridge.sim_core.SimCore` passes ``noisy``):
per camera frame one block of 10 normals (3 + 3 white, 3 + 1 walk) when any intensity is
nonzero, and one uniform from ``rng_loss`` when the loss probability is strictly between 0 and
1. The walks advance at every frame in flight, fix or no fix. On the pad the vehicle is below
the minimum height anyway, so nothing is made there.

Two scenario knobs replay Ingenuity's camera-timing incidents (navigation.md §1.4), both on
the flight clock (the grid index in flight times the step) and both off at 0:

* ``slip_t_s`` (flight 6): the first camera frame at or after it is lost without a trace (no
  fix, no ``reset_counter`` bump: the pipeline did not know), and every later fix carries
  the capture time of the frame before its own, one frame period too early.
* ``desync_t_s`` (flight 53): from then on each fix's stamp is off its capture time by
  ``desync_ms + desync_rate_ms_per_s * (t - desync_t_s)`` (> 0: stamped later than captured),
  a camera clock that lost its sync to the IMU's; a stamp never goes below 0.

Neither draws nor changes anything but the stamps (the fixes are still of the true state at
the capture time), so a flight with them off is the flight without them, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.sensors.sample_schedule import SampleSchedule
from sim_bridge.sensors.texture_profile import TextureProfile

RESET_COUNTER_MODULO = 256  # ODOMETRY.reset_counter is a uint8
QUALITY_BEST = 100  # ODOMETRY.quality: 1 worst .. 100 best (0 unknown, -1 failed)
QUALITY_WORST = 1


@dataclass(frozen=True, slots=True)
class VioParams:
    """Visual odometry settings; the defaults are the SIM_VIO_* rows' (navigation.md)."""

    rate_hz: float = 30.0
    latency_s: float = 0.05
    pos_sigma_m: float = 0.02
    vel_sigma_mps: float = 0.03
    pos_walk: float = 0.01  # m/sqrt(s)
    yaw_walk: float = 0.0011  # rad/sqrt(s)
    min_agl_m: float = 1.0
    drop: float = 0.0  # per frame over good texture
    slip_t_s: float = 0.0  # flight 6: one frame lost, later stamps one frame early (0 off)
    desync_t_s: float = 0.0  # flight 53: camera stamps off the IMU clock from then (0 off)
    desync_ms: float = 0.0  # the offset's step at desync_t_s
    desync_rate_ms_per_s: float = 0.0  # and its growth after it

    def __post_init__(self) -> None:
        for name in (
            "latency_s",
            "pos_sigma_m",
            "vel_sigma_mps",
            "pos_walk",
            "yaw_walk",
            "slip_t_s",
            "desync_t_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"visual odometry {name} must be finite and >= 0, got {value}")
        if not 0.0 <= self.drop <= 1.0:
            raise ValueError(f"visual odometry drop must be from 0 to 1, got {self.drop}")
        for name in ("desync_ms", "desync_rate_ms_per_s"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"visual odometry {name} must be finite")

    @property
    def draws_noise(self) -> bool:
        return any(
            v > 0.0 for v in (self.pos_sigma_m, self.vel_sigma_mps, self.pos_walk, self.yaw_walk)
        )


@dataclass(frozen=True, slots=True)
class VioFrame:
    """The odometry's own local frame on the wire (MAV_FRAME_LOCAL_FRD): origin at home (the
    ENU origin, about which the heading drift turns), forward axis along the vehicle's heading
    on the pad, ``heading_enu_rad`` (ENU yaw, counter-clockwise from east)."""

    heading_enu_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class VioSample:
    """One fix in ENU (drift included), stamped with its image's capture time (unless a
    timing scenario is on: :meth:`Vio.stamp_usec`)."""

    time_usec: int
    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    euler_rad: Vec3
    euler_rate_rad_s: Vec3
    pos_variance_m2: float  # per axis: white noise plus the drift grown since the first fix
    vel_variance_m2ps2: float
    yaw_variance_rad2: float
    quality: int
    reset_counter: int


class Vio:
    """Visual odometry of one vehicle, stepped once per simulator step.

    ``rng`` and ``rng_loss`` may be None when nothing would be drawn from them.
    """

    def __init__(
        self,
        params: VioParams,
        dt_s: float,
        rng: np.random.Generator | None,
        rng_loss: np.random.Generator | None,
        *,
        texture: TextureProfile,
        ground_alt_m: float,
    ) -> None:
        if params.draws_noise and rng is None:
            raise ValueError("visual odometry with nonzero noise needs a numpy Generator")
        self.params = params
        self.dt_s = float(dt_s)
        self.texture = texture
        self.ground_alt_m = float(ground_alt_m)
        self._rng = rng
        self._rng_loss = rng_loss
        self._schedule: SampleSchedule[VioSample] = SampleSchedule(
            params.rate_hz, dt_s, params.latency_s
        )
        self._scale = np.array(
            [params.pos_sigma_m] * 3
            + [params.vel_sigma_mps] * 3
            + [params.pos_walk] * 3
            + [params.yaw_walk]
        )
        self._drift_m = (0.0, 0.0, 0.0)
        self._drift_yaw_rad = 0.0
        self._last_frame_usec: int | None = None  # last camera frame in flight
        self._first_fix_usec: int | None = None
        self._tracking = False  # whether the last frame gave a fix
        self.reset_counter = 0
        self.frames = 0
        self.fixes = 0
        self.lost = 0  # frames in flight above the minimum height that gave no fix
        self.slip_usec: int | None = None  # capture time of the frame lost to the slip

    @property
    def latency_steps(self) -> int:
        return self._schedule.latency_steps

    def measure(
        self, step: int, grid_index: int, time_usec: int, state: VehicleState, *, noisy: bool
    ) -> VioSample | None:
        """The fix that arrives at ``step`` (None on steps without one); takes a camera frame
        of the true ``state`` when due."""
        if self._schedule.capture_due(step, grid_index, noisy):
            flight_t_s = grid_index * self.dt_s if noisy else None
            fix = self._frame(time_usec, state, noisy, flight_t_s)
            if fix is not None:
                self._schedule.send_later(fix)
        return self._schedule.arrived()

    def _frame(
        self, time_usec: int, state: VehicleState, noisy: bool, flight_t_s: float | None
    ) -> VioSample | None:
        p = self.params
        self.frames += 1
        previous_usec = self._last_frame_usec
        row = (0.0,) * 10
        if noisy:
            if p.draws_noise:
                assert self._rng is not None
                row = (self._rng.standard_normal(10) * self._scale).tolist()
            if self._last_frame_usec is not None:
                root_dt = math.sqrt((time_usec - self._last_frame_usec) * 1e-6)
                d = self._drift_m
                self._drift_m = (
                    d[0] + root_dt * row[6],
                    d[1] + root_dt * row[7],
                    d[2] + root_dt * row[8],
                )
                self._drift_yaw_rad += root_dt * row[9]
            self._last_frame_usec = time_usec
        slipped = (
            p.slip_t_s > 0.0
            and flight_t_s is not None
            and self.slip_usec is None
            and flight_t_s >= p.slip_t_s
        )
        if slipped:
            self.slip_usec = time_usec
        east, north, up = state.pos_enu_m
        texture = self.texture.texture_at(east, north)
        if up - self.ground_alt_m < p.min_agl_m:
            self._tracking = False
            return None
        if not self._survives(texture, noisy):
            self.lost += 1
            self._tracking = False
            return None
        if slipped:  # lost unnoticed: the odometry goes on tracking as if it had it
            self.lost += 1
            return None
        if self._first_fix_usec is None:
            self._first_fix_usec = time_usec
        elif not self._tracking:
            self.reset_counter = (self.reset_counter + 1) % RESET_COUNTER_MODULO
        self._tracking = True
        self.fixes += 1
        stamp_usec = self.stamp_usec(time_usec, previous_usec, flight_t_s)
        return self._fix(time_usec, stamp_usec, state, texture, row)

    def stamp_usec(
        self, capture_usec: int, previous_usec: int | None, flight_t_s: float | None
    ) -> int:
        """The stamp a fix captured at ``capture_usec`` carries: its capture time, but for
        the slip (the previous frame's capture time once a frame was lost to it) and the
        desynchronisation (an offset from ``desync_t_s`` of flight on)."""
        p = self.params
        stamp = capture_usec
        if self.slip_usec is not None and capture_usec > self.slip_usec:
            assert previous_usec is not None  # the slipped frame itself came before
            stamp = previous_usec
        if p.desync_t_s > 0.0 and flight_t_s is not None and flight_t_s >= p.desync_t_s:
            offset_ms = p.desync_ms + p.desync_rate_ms_per_s * (flight_t_s - p.desync_t_s)
            stamp = max(0, stamp + round(offset_ms * 1e3))
        return stamp

    def _survives(self, texture: float, noisy: bool) -> bool:
        """Whether the frame gives a fix: lost with probability 1 - t (1 - drop)."""
        keep = texture * (1.0 - self.params.drop)
        if keep >= 1.0:
            return True
        if keep <= 0.0:
            return False
        if not noisy or self._rng_loss is None:
            return True  # on the pad (never reached above 1 m) or without a loss stream
        return float(self._rng_loss.random()) < keep

    def _fix(
        self,
        time_usec: int,
        stamp_usec: int,
        state: VehicleState,
        texture: float,
        row: list[float] | tuple,
    ) -> VioSample:
        p = self.params
        c, s = math.cos(self._drift_yaw_rad), math.sin(self._drift_yaw_rad)
        x, y, z = state.pos_enu_m
        vx, vy, vz = state.vel_enu_mps
        bx, by, bz = self._drift_m
        roll, pitch, yaw = state.euler_rad
        assert self._first_fix_usec is not None
        age_s = (time_usec - self._first_fix_usec) * 1e-6
        return VioSample(
            time_usec=stamp_usec,
            pos_enu_m=(
                c * x - s * y + bx + row[0],
                s * x + c * y + by + row[1],
                z + bz + row[2],
            ),
            vel_enu_mps=(c * vx - s * vy + row[3], s * vx + c * vy + row[4], vz + row[5]),
            euler_rad=(roll, pitch, yaw + self._drift_yaw_rad),
            euler_rate_rad_s=state.euler_rate_rad_s,
            pos_variance_m2=p.pos_sigma_m**2 + p.pos_walk**2 * age_s,
            vel_variance_m2ps2=p.vel_sigma_mps**2,
            yaw_variance_rad2=p.yaw_walk**2 * age_s,
            quality=max(QUALITY_WORST, round(QUALITY_BEST * texture)),
            reset_counter=self.reset_counter,
        )
