"""A reference generator for streamed setpoints (OFFBOARD): limits in, a C2 flat reference out.

An external planner streams position, velocity and acceleration setpoints at some tens of hertz,
each axis possibly missing, and may jump: a 10 m position step, a velocity switched on at once.
The flat controller must never see such a setpoint raw: it has no tilt limit of its own and
diverges on a step of a few metres. :class:`SetpointFollower` turns the stream into a reference
the flat law can follow, within the vehicle's speed, acceleration (hence tilt) and yaw-rate
limits, with the derivatives the law feeds forward:

- Between two messages the setpoint is extrapolated from the step it arrived at with its own
  velocity, acceleration and the jerk of two successive accelerations (a cubic), for at most
  :data:`EXTRAPOLATE_MAX_S`: a smooth stream sampled at 20 Hz gives a smooth target, not a
  staircase.
- A cascade turns the target into an acceleration command: the position error into a velocity
  (k_p e, shaped by sqrt(2 a_b |e|) so that a step brakes in time to stop on the target),
  plus the velocity feed-forward, clipped to the speed limit; the velocity error into an
  acceleration (k_v e) plus the acceleration feed-forward, clipped to the acceleration limits.
  Horizontal and vertical are limited separately, each as a vector.
- The reference's acceleration follows that command through a critically damped second-order
  filter at :data:`ACCEL_FILTER_RAD_S` with the stream's jerk fed forward, which gives jerk
  and snap; position and velocity are its exact integrals. A critically damped filter does not
  overshoot a step, so the reference's acceleration stays within the limit its command does.

A stream within the limits is followed with its feed-forward: the errors stay zero and the
reference is the stream (to its jerk's extrapolation). Outside them the limits win.
Frames: world ENU, yaw from east counter-clockwise (rad, continuous). Time is simulated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcu.guidance.reference import FlatReference
from sim_bridge.common.fast_init import fast_init

OptVec3 = tuple[float | None, float | None, float | None]
"""A vector whose axes may each be absent (the setpoint does not constrain that axis)."""

POSITION_GAIN_PER_S = 0.8
"""k_p (1/s). With k_v = 2 /s and the 8 rad/s filter the linear loop's slowest poles are
-1.5 +- 1.7j and -1.7 /s: the last metres of a step close in about 2 s, and the shaping's stop
(see BRAKE_FRACTION) comes in without overshoot (a unit test checks)."""

VELOCITY_GAIN_PER_S = 2.0
"""k_v (1/s): a velocity step settles in about 2 s, a quarter of the acceleration filter's
bandwidth, so that the filter's lag does not erode the velocity loop's damping."""

ACCEL_FILTER_RAD_S = 8.0
"""Bandwidth (rad/s) of the acceleration filter: the reference's jerk and snap come from it.
Its snap peaks at omega^2 times an acceleration step (64 m/s^4 for NAV_ACCEL's 1 m/s^2), which
the flat law turns into an angular acceleration of about snap / g_m; faster would spend the
cyclic's authority on the reference itself."""

BRAKE_FRACTION = 0.5
"""a_b, the deceleration the position shaping plans with, as a fraction of the acceleration
limit: the other half is the margin the filter's lag takes, so a step stops without
overshooting its target."""

YAW_GAIN_PER_S = 1.0
"""Heading error to yaw-rate command (1/s)."""

YAW_FILTER_RAD_S = 4.0
"""Bandwidth (rad/s) of the yaw-rate filter that gives the yaw acceleration."""

EXTRAPOLATE_MAX_S = 1.0
"""Longest extrapolation (s, simulated) of a setpoint: COM_OF_LOSS_T's default, twenty periods
of MAVSDK's 20 Hz stream. A planner on a loaded machine misses its period now and then (gaps
of 0.7 s were seen at --speed 1 on two busy cores): the stream's own derivatives bridge them.
A stream that stops is caught by the offboard-loss failsafe (wall clock, so up to 5 s of
simulated time at --speed 5); until then a position target is held where the extrapolation
ended and a velocity or acceleration alone is no longer flown: the reference brakes to rest."""

JERK_WINDOW_MAX_S = 0.5
"""Two accelerations further apart than this (s) are not differenced into a jerk."""


@fast_init
@dataclass(frozen=True, slots=True)
class SetpointTarget:
    """One setpoint in ENU: each field, or each axis of it, may be absent (None)."""

    pos_enu_m: OptVec3 | None = None
    vel_enu_mps: OptVec3 | None = None
    acc_enu_mps2: OptVec3 | None = None
    yaw_rad: float | None = None  # absolute heading; None holds the reference's
    yaw_rate_rad_s: float | None = None  # None is no yaw rate (PX4: NaN rate is 0)

    def wants_climb(self, pos_enu_m: tuple[float, float, float], margin_m: float) -> bool:
        """PX4's take-off wish: a position more than ``margin_m`` above ``pos_enu_m`` (a
        setpoint at the ground is no wish, whatever the navigation noise), or an upward
        velocity or acceleration."""
        pos, vel, acc = self.pos_enu_m, self.vel_enu_mps, self.acc_enu_mps2
        up = pos[2] if pos is not None else None
        vz = vel[2] if vel is not None else None
        az = acc[2] if acc is not None else None
        return (
            (up is not None and up > pos_enu_m[2] + margin_m)
            or (vz is not None and vz > 0.0)
            or (az is not None and az > 0.0)
        )


@dataclass(frozen=True, slots=True)
class FollowerLimits:
    """The vehicle's limits the reference keeps to."""

    speed_mps: float  # horizontal speed, and vertical speed, each as a vector norm
    accel_xy_mps2: float  # horizontal acceleration (bounds the tilt: atan(a / g_m))
    accel_z_mps2: float  # vertical acceleration (the thrust margin)
    yaw_rate_rad_s: float


def _axes(value: OptVec3 | None) -> OptVec3:
    return (None, None, None) if value is None else value


def _clip_norm(values: list[float], indices: tuple[int, ...], limit: float) -> bool:
    """Scale ``values[indices]`` so that their norm is within ``limit``; True if it was cut."""
    size = math.sqrt(sum(values[i] * values[i] for i in indices))
    if size <= limit:
        return False
    k = limit / size
    for i in indices:
        values[i] *= k
    return True


_XY = (0, 1)
_Z = (2,)


class SetpointFollower:
    """The reference generator: :meth:`update` with the latest setpoint, one call per step."""

    __slots__ = (
        "_acc",
        "_jerk",
        "_jerk_ff",
        "_pos",
        "_received_t_s",
        "_snap",
        "_t_s",
        "_target",
        "_vel",
        "_yaw",
        "_yaw_acc",
        "_yaw_rate",
        "limits",
    )

    def __init__(self, t0_s: float, start: FlatReference, limits: FollowerLimits) -> None:
        self.limits = limits
        self._t_s = t0_s
        self._pos = list(start.pos_enu_m)
        self._vel = list(start.vel_enu_mps)
        self._acc = list(start.acc_enu_mps2)
        self._jerk = list(start.jerk_enu_mps3)
        self._snap = list(start.snap_enu_mps4)
        self._yaw = start.yaw_rad
        self._yaw_rate = start.yaw_rate_rad_s
        self._yaw_acc = start.yaw_acc_rad_s2
        self._target: SetpointTarget | None = None
        self._received_t_s = t0_s
        self._jerk_ff: list[float] = [0.0, 0.0, 0.0]

    @property
    def target(self) -> SetpointTarget | None:
        return self._target

    def set_target(self, t_s: float, target: SetpointTarget) -> None:
        """A new setpoint, received at simulated time ``t_s``."""
        previous, previous_t_s = self._target, self._received_t_s
        jerk = [0.0, 0.0, 0.0]
        dt = t_s - previous_t_s
        if previous is not None and 0.0 < dt <= JERK_WINDOW_MAX_S:
            old, new = _axes(previous.acc_enu_mps2), _axes(target.acc_enu_mps2)
            for i in range(3):
                a0, a1 = old[i], new[i]
                if a0 is not None and a1 is not None:
                    jerk[i] = (a1 - a0) / dt
        self._target = target
        self._received_t_s = t_s
        self._jerk_ff = jerk

    def reference(self) -> FlatReference:
        """The reference at the last step."""
        return FlatReference(
            (self._pos[0], self._pos[1], self._pos[2]),
            (self._vel[0], self._vel[1], self._vel[2]),
            (self._acc[0], self._acc[1], self._acc[2]),
            (self._jerk[0], self._jerk[1], self._jerk[2]),
            (self._snap[0], self._snap[1], self._snap[2]),
            self._yaw,
            self._yaw_rate,
            self._yaw_acc,
        )

    def update(self, t_s: float) -> FlatReference:
        """Step the reference to simulated time ``t_s`` (a repeated time returns it as is)."""
        dt = t_s - self._t_s
        if dt <= 0.0:
            return self.reference()
        # the command from the state and the target at the state's own time, integrated over
        # the step: evaluated at the step's end it would lag the target by one step (3 mm at
        # 1.2 m/s and 400 Hz)
        acc_cmd, jerk_cmd = self._acceleration_command(self._t_s)
        self._t_s = t_s
        self._integrate(dt, acc_cmd, jerk_cmd)
        self._integrate_yaw(dt)
        return self.reference()

    # -- the cascade ---------------------------------------------------------------------------

    def _feed_forward(self, t_s: float) -> tuple[OptVec3, OptVec3, OptVec3, list[float]]:
        """The target extrapolated to ``t_s``: position, velocity, acceleration, jerk."""
        target = self._target
        if target is None:  # nothing yet: stop and hold (PX4's first cycle after the switch)
            return (None, None, None), (0.0, 0.0, 0.0), (None, None, None), [0.0, 0.0, 0.0]
        # a setpoint received during the step being integrated is taken back to its start
        tau = min(max(t_s - self._received_t_s, -EXTRAPOLATE_MAX_S), EXTRAPOLATE_MAX_S)
        pos, vel, acc = (
            _axes(target.pos_enu_m),
            _axes(target.vel_enu_mps),
            _axes(target.acc_enu_mps2),
        )
        stale = tau >= EXTRAPOLATE_MAX_S
        jerk = [0.0, 0.0, 0.0] if stale else self._jerk_ff
        p_out: list[float | None] = [None, None, None]
        v_out: list[float | None] = [None, None, None]
        a_out: list[float | None] = [None, None, None]
        for i in range(3):
            j = jerk[i]
            a = acc[i]
            v = vel[i]
            if stale:
                # a stale target stops: a position is held where its extrapolation ended, a
                # velocity or an acceleration alone is no longer flown (the axis brakes and
                # holds where it comes to rest), whatever the wall clock's failsafe says yet
                if pos[i] is not None:
                    p_out[i] = pos[i] + (v or 0.0) * tau + 0.5 * (a or 0.0) * tau * tau
                v_out[i] = 0.0
                continue
            if a is not None:
                a_out[i] = a + j * tau
            if v is not None:
                v_out[i] = v + (0.0 if a is None else a * tau + 0.5 * j * tau * tau)
            p = pos[i]
            if p is not None:
                if v is not None:
                    p += v * tau
                if a is not None:
                    p += 0.5 * a * tau * tau + j * tau**3 / 6.0
                p_out[i] = p
        return (
            (p_out[0], p_out[1], p_out[2]),
            (v_out[0], v_out[1], v_out[2]),
            (a_out[0], a_out[1], a_out[2]),
            jerk,
        )

    def _acceleration_command(self, t_s: float) -> tuple[list[float], list[float]]:
        limits = self.limits
        pos_ff, vel_ff, acc_ff, jerk_ff = self._feed_forward(t_s)
        # velocity command: feed-forward plus the shaped position correction, per group
        vel_cmd: list[float | None] = [None, None, None]
        for group, accel in ((_XY, limits.accel_xy_mps2), (_Z, limits.accel_z_mps2)):
            error = [(pos_ff[i] - self._pos[i]) if pos_ff[i] is not None else 0.0 for i in group]
            size = math.sqrt(sum(e * e for e in error))
            shaped = min(POSITION_GAIN_PER_S * size, math.sqrt(2.0 * BRAKE_FRACTION * accel * size))
            scale = shaped / size if size > 0.0 else 0.0
            for k, i in enumerate(group):
                if pos_ff[i] is not None or vel_ff[i] is not None:
                    vel_cmd[i] = (vel_ff[i] or 0.0) + scale * error[k]
                elif acc_ff[i] is None:
                    vel_cmd[i] = 0.0  # an axis the setpoint leaves free: stop and hold it
        # acceleration command: velocity loop (where there is a velocity) or the acceleration
        acc_cmd = [0.0, 0.0, 0.0]
        jerk_cmd = [0.0, 0.0, 0.0]
        for group, accel in ((_XY, limits.accel_xy_mps2), (_Z, limits.accel_z_mps2)):
            commanded = [vel_cmd[i] if vel_cmd[i] is not None else self._vel[i] for i in range(3)]
            _clip_norm(commanded, group, limits.speed_mps)
            for i in group:
                a = acc_ff[i] or 0.0
                if vel_cmd[i] is not None:
                    a += VELOCITY_GAIN_PER_S * (commanded[i] - self._vel[i])
                acc_cmd[i] = a
                jerk_cmd[i] = jerk_ff[i]
            free = [i for i in group if vel_cmd[i] is None]
            speed = math.sqrt(sum(self._vel[i] ** 2 for i in group))
            if free and speed > 0.0:
                # acceleration-only axes: the outward acceleration fades out as the speed
                # nears its limit, as a velocity loop at the limit would have it
                allowed = VELOCITY_GAIN_PER_S * (limits.speed_mps - speed)
                outward = sum(acc_cmd[i] * self._vel[i] for i in free) / speed
                if outward > allowed:
                    for i in free:
                        acc_cmd[i] -= (outward - allowed) * self._vel[i] / speed
                        jerk_cmd[i] = 0.0
            if _clip_norm(acc_cmd, group, accel):
                for i in group:
                    jerk_cmd[i] = 0.0
        return acc_cmd, jerk_cmd

    def _integrate(self, dt: float, acc_cmd: list[float], jerk_cmd: list[float]) -> None:
        w = ACCEL_FILTER_RAD_S
        dt2 = dt * dt
        for i in range(3):
            snap = w * w * (acc_cmd[i] - self._acc[i]) + 2.0 * w * (jerk_cmd[i] - self._jerk[i])
            j, a, v = self._jerk[i], self._acc[i], self._vel[i]
            self._pos[i] += v * dt + 0.5 * a * dt2 + j * dt2 * dt / 6.0 + snap * dt2 * dt2 / 24.0
            self._vel[i] = v + a * dt + 0.5 * j * dt2 + snap * dt2 * dt / 6.0
            self._acc[i] = a + j * dt + 0.5 * snap * dt2
            self._jerk[i] = j + snap * dt
            self._snap[i] = snap

    def _integrate_yaw(self, dt: float) -> None:
        target = self._target
        limit = self.limits.yaw_rate_rad_s
        rate_cmd = 0.0
        if target is not None:
            if target.yaw_rate_rad_s is not None:
                rate_cmd += target.yaw_rate_rad_s
            if target.yaw_rad is not None:
                rate_cmd += YAW_GAIN_PER_S * math.remainder(target.yaw_rad - self._yaw, math.tau)
        rate_cmd = min(max(rate_cmd, -limit), limit)
        w = YAW_FILTER_RAD_S
        yaw_jerk = w * w * (rate_cmd - self._yaw_rate) - 2.0 * w * self._yaw_acc
        dt2 = dt * dt
        self._yaw += self._yaw_rate * dt + 0.5 * self._yaw_acc * dt2 + yaw_jerk * dt2 * dt / 6.0
        self._yaw_rate += self._yaw_acc * dt + 0.5 * yaw_jerk * dt2
        self._yaw_acc += yaw_jerk * dt
