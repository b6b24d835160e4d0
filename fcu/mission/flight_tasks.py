"""Flight tasks: the small reference generators the navigator strings together.

Each task is built at a start time ``t0_s`` from a reference (where the previous task left the
vehicle) and answers ``reference_at(t_s)`` in absolute simulated time and ``arrived(t_s)``
(its motion is over; it then holds its final point). Every task joins the reference it starts
from in position and all four derivatives, so a chain of tasks is a C4 reference:

- :func:`goto_task`: rest-to-rest moves through
  :class:`fcu.guidance.waypoints.WaypointTrajectory`, within the speed, acceleration and
  yaw-rate limits. The flat controller has no tilt limit of its own, so every move must go
  through those limits: a rest-to-rest step of a few metres with a high acceleration diverges.
- :func:`takeoff_task`: a vertical :class:`ClimbTask` that leaves the ground promptly and
  climbs within :data:`VERTICAL_ACCEL_MPS2` (see there), so the thrust keeps the margin the tilt
  into the wind needs from the moment the skids come free.
- :class:`BrakeTask`: from a moving reference to rest, within the acceleration limit.
- :class:`LandTask`: a vertical descent at the landing speed to the ground altitude: C4 ramps
  into and out of a constant sink rate, ending at rest exactly at the ground. It is the same
  reference whether or not the plant has ground contact: with contact the skids meet the
  ground at (almost) zero sink rate, without it the vehicle stops in hover at ground altitude.
- :class:`HoldTask`: stand still.

:class:`Plan` runs a list of steps, each building its task when the previous one has arrived.
Frames: world ENU, yaw from east counter-clockwise (rad, continuous, not wrapped).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from enum import Enum
from typing import Protocol

import numpy as np

from fcu.guidance.base import smoothstep_c4, smoothstep_c4_integral
from fcu.guidance.hermite import norm, sub
from fcu.guidance.reference import FlatReference
from fcu.guidance.waypoints import Waypoint, WaypointTrajectory
from fcu.mission.nav_params import NavParams
from sim_bridge.common.state import Vec3

STILL_SPEED_MPS = 1e-6  # slower than this (and no acceleration) a reference is at rest
_STILL_ACC_MPS2 = 1e-6
_STILL_YAW_RATE_RAD_S = 1e-6
_SAME_POS_M = 1e-6  # closer than this, a move is no move
_SAME_YAW_RAD = 1e-9

VERTICAL_ACCEL_MPS2 = 0.5
"""Vertical acceleration limit (m/s^2) of take-offs, also capped by NAV_ACCEL. Near the ground
the vehicle may need its full tilt into the wind at once (it leaves the skids level), and a
vertical acceleration a_z at tilt theta needs a thrust per mass of (g_m + a_z + c_z v_z) /
cos(theta) within the TW_MAX limit of 1.3 g_m = 4.82 m/s^2. At 25 deg of tilt (a 12 m/s wind)
that leaves 4.82 cos 25 - 3.711 = 0.66 m/s^2, of which heave drag at the ~1 m/s take-off climb
takes 0.12: 0.5 m/s^2 stays inside it. NAV_ACCEL (1 m/s^2) does not: in the S2 gusts (7 m/s
at lift-off, 16 deg) a take-off at 1 m/s^2 held the thrust at its limit for 1.2 s and fell
12 cm behind its reference."""

LIFTOFF_RAMP_S = 0.25
"""Time (s) in which a take-off's vertical acceleration builds up to its limit. A take-off
starts from rest on the ground, so its reference leaves the ground only as fast as its
acceleration grows; with NAV_ACCEL's C4 velocity ramp it took 0.68 s to rise 8 mm, and a
vehicle skimming the ground at hover thrust touches it again, which levels it on its skids and
undoes the tilt it had built against the wind. This ramp has the reference 8 mm up after 0.3 s
and 4.5 cm up after 0.55 s."""


class TaskKind(Enum):
    """What a task does; the navigator derives MAV_LANDED_STATE from it."""

    HOLD = "hold"
    BRAKE = "brake"
    MOVE = "move"
    TAKEOFF = "takeoff"
    LAND = "land"


class FlightTask(Protocol):
    """A reference generator started at an absolute time; times are simulated seconds."""

    @property
    def kind(self) -> TaskKind: ...

    def reference_at(self, t_s: float) -> FlatReference: ...

    def arrived(self, t_s: float) -> bool: ...


def is_still(ref: FlatReference) -> bool:
    """True if ``ref`` is at rest: no velocity, acceleration or yaw rate to speak of."""
    return (
        norm(ref.vel_enu_mps) < STILL_SPEED_MPS
        and norm(ref.acc_enu_mps2) < _STILL_ACC_MPS2
        and abs(ref.yaw_rate_rad_s) < _STILL_YAW_RATE_RAD_S
        and abs(ref.yaw_acc_rad_s2) < _STILL_YAW_RATE_RAD_S
    )


def still(ref: FlatReference) -> FlatReference:
    """The rest reference at the position and heading of ``ref``."""
    return FlatReference.hold(ref.pos_enu_m, ref.yaw_rad)


class HoldTask:
    """Stand still at one point; arrived from the start."""

    __slots__ = ("_ref",)

    def __init__(self, ref: FlatReference) -> None:
        self._ref = still(ref)

    @property
    def kind(self) -> TaskKind:
        return TaskKind.HOLD

    def reference_at(self, t_s: float) -> FlatReference:
        return self._ref

    def arrived(self, t_s: float) -> bool:
        return True


class TrajectoryTask:
    """A :class:`WaypointTrajectory` started at ``t0_s``; arrived at its end."""

    __slots__ = ("_kind", "_t0_s", "trajectory")

    def __init__(self, kind: TaskKind, trajectory: WaypointTrajectory, t0_s: float) -> None:
        self._kind = kind
        self._t0_s = t0_s
        self.trajectory = trajectory

    @property
    def kind(self) -> TaskKind:
        return self._kind

    @property
    def end_s(self) -> float:
        """Absolute time (s) at which the move ends."""
        return self._t0_s + self.trajectory.duration_s

    def reference_at(self, t_s: float) -> FlatReference:
        return self.trajectory.reference_at(t_s - self._t0_s)

    def arrived(self, t_s: float) -> bool:
        return t_s >= self.end_s


def _move(
    kind: TaskKind,
    t0_s: float,
    start: FlatReference,
    target_enu_m: Vec3,
    yaw_rad: float | None,
    speed_mps: float,
    params: NavParams,
) -> FlightTask:
    """Rest-to-rest from the (still) ``start`` to ``target_enu_m``; ``yaw_rad`` None keeps it."""
    start_yaw = start.yaw_rad
    dyaw = 0.0 if yaw_rad is None else math.remainder(yaw_rad - start_yaw, math.tau)
    target = (float(target_enu_m[0]), float(target_enu_m[1]), float(target_enu_m[2]))
    if norm(sub(target, start.pos_enu_m)) < _SAME_POS_M and abs(dyaw) < _SAME_YAW_RAD:
        return HoldTask(start)
    trajectory = WaypointTrajectory(
        (Waypoint(start.pos_enu_m, start_yaw), Waypoint(target, start_yaw + dyaw)),
        speed_max_mps=speed_mps,
        accel_max_mps2=params.accel_mps2,
        yaw_rate_max_rad_s=params.yaw_rate_rad_s,
        cruise=True,
    )
    return TrajectoryTask(kind, trajectory, t0_s)


def _smoothstep_c4_integral2(tau: float) -> float:
    """The double integral of the C4 smoothstep from 0, continued as for the single one:
    tau^7 (3 - 7.5 tau + 7.5 tau^2 - 3.5 tau^3 + 7/11 tau^4) on [0, 1], 3/22 + tau (tau - 1) / 2
    after 1 (the integral of tau - 1/2 from 1)."""
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return 3.0 / 22.0 + 0.5 * tau * (tau - 1.0)
    return tau**7 * (3.0 + tau * (-7.5 + tau * (7.5 + tau * (-3.5 + tau * (7.0 / 11.0)))))


class ClimbTask:
    """A vertical rest-to-rest move from the still ``start`` to the ENU altitude ``alt_enu_m``.

    The vertical acceleration is a pulse A (s(u) - s(u - T1/tau)) up and the same pulse down
    Tc later, with s the C4 smoothstep and u = (t - t0) / tau: it builds up to A within
    ``tau`` = LIFTOFF_RAMP_S, so the reference leaves the ground promptly, then holds A until
    the climb rate is V = A T1, cruises at V and stops the same way, V Tc = the height. A is
    min(NAV_ACCEL, VERTICAL_ACCEL_MPS2); V is NAV_SPEED or less, so that the climb just
    reaches its top speed when the height is too short for a cruise. Position, velocity,
    acceleration, jerk and snap are closed forms (single and double integrals of s), so the
    reference is C4 and ends at rest exactly at ``alt_enu_m`` after Tc + T1 + tau.
    """

    __slots__ = ("_accel", "_end", "_offsets", "_ramp_s", "_start", "_t0_s", "duration_s")

    def __init__(
        self, t0_s: float, start: FlatReference, alt_enu_m: float, params: NavParams
    ) -> None:
        self._t0_s = t0_s
        self._start = still(start)
        x, y, z = self._start.pos_enu_m
        height = alt_enu_m - z
        accel = min(params.accel_mps2, VERTICAL_ACCEL_MPS2)
        tau = LIFTOFF_RAMP_S
        # without a cruise the height is A T1 (T1 + tau); a cruise only if that needs V > speed
        t1 = 0.5 * (-tau + math.sqrt(tau * tau + 4.0 * abs(height) / accel))
        speed = min(params.speed_mps, accel * t1)
        t1 = speed / accel
        tc = abs(height) / speed
        self._accel = math.copysign(accel, height)
        self._ramp_s = tau
        self._offsets = ((0.0, 1.0), (t1 / tau, -1.0), (tc / tau, -1.0), ((tc + t1) / tau, 1.0))
        self.duration_s = tc + t1 + tau
        self._end = FlatReference.hold((x, y, alt_enu_m), self._start.yaw_rad)

    @property
    def kind(self) -> TaskKind:
        return TaskKind.TAKEOFF

    @property
    def end_s(self) -> float:
        """Absolute time (s) at which the climb ends."""
        return self._t0_s + self.duration_s

    def reference_at(self, t_s: float) -> FlatReference:
        if t_s >= self.end_s:
            return self._end
        if t_s <= self._t0_s:
            return self._start
        tau = self._ramp_s
        u = (t_s - self._t0_s) / tau
        pos = vel = acc = jerk = snap = 0.0
        for offset, sign in self._offsets:
            v = u - offset
            if v <= 0.0:
                continue
            s = smoothstep_c4(v)
            pos += sign * _smoothstep_c4_integral2(v)
            vel += sign * smoothstep_c4_integral(v)
            acc += sign * s[0]
            jerk += sign * s[1]
            snap += sign * s[2]
        a = self._accel
        x, y, z = self._start.pos_enu_m
        return FlatReference(
            (x, y, z + a * tau * tau * pos),
            (0.0, 0.0, a * tau * vel),
            (0.0, 0.0, a * acc),
            (0.0, 0.0, a * jerk / tau),
            (0.0, 0.0, a * snap / (tau * tau)),
            self._start.yaw_rad,
            0.0,
            0.0,
        )

    def arrived(self, t_s: float) -> bool:
        return t_s >= self.end_s


def takeoff_task(
    t0_s: float,
    start: FlatReference,
    alt_enu_m: float,
    yaw_rad: float | None,
    params: NavParams,
) -> FlightTask:
    """Climb (or descend) vertically from the still ``start`` to the ENU altitude ``alt_enu_m``.

    Within VERTICAL_ACCEL_MPS2 either way: a :class:`ClimbTask`, or, when the heading changes
    too, a rest-to-rest move with that acceleration limit.
    """
    x, y, z = start.pos_enu_m
    dyaw = 0.0 if yaw_rad is None else math.remainder(yaw_rad - start.yaw_rad, math.tau)
    if abs(dyaw) >= _SAME_YAW_RAD:
        vertical = dataclasses.replace(
            params, accel_mps2=min(params.accel_mps2, VERTICAL_ACCEL_MPS2)
        )
        return _move(
            TaskKind.TAKEOFF, t0_s, start, (x, y, alt_enu_m), yaw_rad, params.speed_mps, vertical
        )
    if abs(alt_enu_m - z) < _SAME_POS_M:
        return HoldTask(start)
    return ClimbTask(t0_s, start, alt_enu_m, params)


def goto_task(
    t0_s: float,
    start: FlatReference,
    target_enu_m: Vec3,
    yaw_rad: float | None,
    speed_mps: float,
    params: NavParams,
) -> FlightTask:
    """Fly rest-to-rest from the still ``start`` to ``target_enu_m`` at most at ``speed_mps``."""
    return _move(TaskKind.MOVE, t0_s, start, target_enu_m, yaw_rad, speed_mps, params)


# -- braking -----------------------------------------------------------------------------------

_ORDER = 5  # position and four derivatives are matched at each end
_SMOOTHSTEP = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0])
# End conditions of sum c_i tau^i at tau = 1 on the upper coefficients c_5..c_9.
_END_MATRIX_INV = np.linalg.inv(
    np.array([[math.perm(5 + j, k) for j in range(_ORDER)] for k in range(_ORDER)], dtype=float)
)
_BRAKE_GRID = np.linspace(0.0, 1.0, 201)
_BRAKE_GROW = 1.05  # duration growth per step while the braking is too hard
_BRAKE_GROW_STEPS = 120  # 1.05^120 ≈ 350 times the first estimate
_BRAKE_FIRST_FACTOR = 2.0  # the smoothest stop from speed v peaks at ≈ 2.2 v/T of deceleration
# A brake starting with acceleration and jerk forward may end with a crawl backwards of the
# order of 1e-4 m/s; up to this much is accepted (well below any navigation noise).
BRAKE_BACKUP_MPS = 0.005
_BRAKE_MIN_S = 0.1
_BRAKE_MARGIN = 1e-3
# Durations up to this factor above the first feasible one are searched for a shorter stop.
_BRAKE_SEARCH_SPAN = 3.0  # first duration tried when the start is (almost) at rest
# Yaw acceleration limit of a brake, per unit of the yaw-rate limit: the yaw rate limit is
# reached or shed within about a second, as in a rest-to-rest yaw move.
_YAW_ACC_PER_RATE_PER_S = 1.0


def _poly_derivative(coeffs: np.ndarray) -> np.ndarray:
    """Coefficients (lowest power first, same length) of d/dtau of sum c_i tau^i."""
    out = np.zeros_like(coeffs)
    out[..., :-1] = coeffs[..., 1:] * np.arange(1, coeffs.shape[-1])
    return out


def _brake_polynomials(start: np.ndarray, duration_s: float) -> np.ndarray:
    """Degree-9 polynomials in tau = (t - t0)/T, one row per channel, from the derivatives
    ``start`` (channels x 5, in time units) to rest, stopping where the integral of the squared
    acceleration is least (the smoothest stop)."""
    channels = start.shape[0]
    scale = np.array([duration_s**k / math.factorial(k) for k in range(_ORDER)])
    low = start * scale  # c_0..c_4
    coeffs = np.zeros((channels, 2 * _ORDER))
    coeffs[:, :_ORDER] = low
    # the free stop: back at the start value with zero derivatives at tau = 1
    end = np.zeros((channels, _ORDER))
    derivative = coeffs.copy()
    for k in range(_ORDER):
        end[:, k] = derivative.sum(axis=1)
        derivative = _poly_derivative(derivative)
    rhs = -end
    rhs[:, 0] += low[:, 0]
    coeffs[:, _ORDER:] = rhs @ _END_MATRIX_INV.T
    # add the stop distance d * smoothstep minimising the integral of (p'' + d s'')^2
    acc_free = _poly_derivative(_poly_derivative(coeffs))
    acc_step = _poly_derivative(_poly_derivative(_SMOOTHSTEP))
    cross = np.array([_integral01(np.polynomial.polynomial.polymul(a, acc_step)) for a in acc_free])
    energy = _integral01(np.polynomial.polynomial.polymul(acc_step, acc_step))
    return coeffs - np.outer(cross / energy, _SMOOTHSTEP)


def _integral01(coeffs: np.ndarray) -> float:
    """Integral over [0, 1] of sum c_i tau^i."""
    return float(np.sum(coeffs / np.arange(1, len(coeffs) + 1)))


class BrakeTask:
    """From a moving reference to rest, C4-continuous with it, within the limits.

    Position (x, y, z) and yaw are each a degree-9 polynomial over one duration T matching the
    start reference's value and derivatives (yaw jerk and snap taken as zero, as a
    :class:`FlatReference` carries yaw to its second derivative only) and ending at rest.

    Limits: the acceleration within ``max(accel limit, |a0|)``, the yaw rate within
    ``max(yaw-rate limit, |yaw rate0|)``, the yaw acceleration within
    ``max(yaw-rate limit x 1/s, |yaw acc0|)``, and no backing up along the start velocity.
    Across the stop point starts from the one minimising the integral of the squared
    acceleration; along the start velocity it is the nearest within the limits, over durations
    on a 5 % grid: the shortest stop this family of references allows. From mid-move it stops
    at about the point the interrupted rest-to-rest move would have reached, since that move is
    itself close to the shortest smooth stop within the same acceleration limit; from a steady
    speed v it needs about 1.05 v^2 / a_max, twice a constant deceleration's distance, the
    price of a C4 reference.
    """

    __slots__ = ("_coeffs", "_duration_s", "_end", "_t0_s")

    def __init__(self, t0_s: float, start: FlatReference, params: NavParams) -> None:
        rows = np.array(
            [
                [
                    start.pos_enu_m[i],
                    start.vel_enu_mps[i],
                    start.acc_enu_mps2[i],
                    start.jerk_enu_mps3[i],
                    start.snap_enu_mps4[i],
                ]
                for i in range(3)
            ]
            + [[start.yaw_rad, start.yaw_rate_rad_s, start.yaw_acc_rad_s2, 0.0, 0.0]]
        )
        v0 = rows[:3, 1]
        acc_limit = max(params.accel_mps2, float(np.linalg.norm(rows[:3, 2])))
        yaw_rate_limit = max(params.yaw_rate_rad_s, abs(start.yaw_rate_rad_s))
        yaw_acc_limit = max(
            params.yaw_rate_rad_s * _YAW_ACC_PER_RATE_PER_S, abs(start.yaw_acc_rad_s2)
        )
        duration = max(_BRAKE_FIRST_FACTOR * float(np.linalg.norm(v0)) / acc_limit, _BRAKE_MIN_S)
        limits = (acc_limit, yaw_rate_limit, yaw_acc_limit)
        # plan 0.1 % under the limit so the peak between check points stays under it
        acc_plan = acc_limit * (1.0 - _BRAKE_MARGIN)
        speed0 = float(np.linalg.norm(v0))
        along = v0 / speed0 if speed0 > STILL_SPEED_MPS else None
        best: tuple[float, float, np.ndarray] | None = None  # (violation, duration, coeffs)
        shortest: tuple[float, float, np.ndarray] | None = None  # (stop distance, T, coeffs)
        first_feasible_s = math.inf
        for _ in range(_BRAKE_GROW_STEPS):
            if duration > _BRAKE_SEARCH_SPAN * first_feasible_s:
                break
            candidate = _brake_polynomials(rows, duration)
            shifted = False
            if along is not None and _yaw_violation(candidate, duration, limits) == 0.0:
                shift = _shortest_stop_shift(candidate, duration, along, acc_plan)
                if shift is not None:
                    shifted = True
                    candidate[:3] += np.outer(shift * along, _SMOOTHSTEP)
                    distance = float((candidate[:3].sum(axis=1) - rows[:3, 0]) @ along)
                    first_feasible_s = min(first_feasible_s, duration)
                    if shortest is None or distance < shortest[0] - 1e-9:
                        shortest = (distance, duration, candidate)
            # no shortest stop at this duration (none exists, or yaw is over its limit): keep
            # the least violating plain brake as the fallback
            if not shifted and shortest is None:
                violation = _brake_violation(candidate, duration, v0, limits)
                if best is None or violation < best[0]:
                    best = (violation, duration, candidate)
                if violation == 0.0:
                    break
            duration *= _BRAKE_GROW
        if shortest is not None:
            _, duration, coeffs = shortest
        else:
            # none within the limits (a start far outside them): the least violating one
            assert best is not None
            _, duration, coeffs = best
        self._coeffs = [coeffs]
        for _ in range(_ORDER - 1):
            self._coeffs.append(_poly_derivative(self._coeffs[-1]))
        self._t0_s = t0_s
        self._duration_s = duration
        end = coeffs.sum(axis=1)
        self._end = FlatReference.hold((float(end[0]), float(end[1]), float(end[2])), float(end[3]))

    @property
    def kind(self) -> TaskKind:
        return TaskKind.BRAKE

    @property
    def duration_s(self) -> float:
        return self._duration_s

    @property
    def stop_enu_m(self) -> Vec3:
        """Where the vehicle comes to rest (m)."""
        return self._end.pos_enu_m

    def reference_at(self, t_s: float) -> FlatReference:
        tau = (t_s - self._t0_s) / self._duration_s
        if tau >= 1.0:
            return self._end
        tau = max(tau, 0.0)
        powers = tau ** np.arange(2 * _ORDER)
        k1 = 1.0 / self._duration_s
        d = [(c @ powers) * k1**k for k, c in enumerate(self._coeffs)]
        return FlatReference(
            (float(d[0][0]), float(d[0][1]), float(d[0][2])),
            (float(d[1][0]), float(d[1][1]), float(d[1][2])),
            (float(d[2][0]), float(d[2][1]), float(d[2][2])),
            (float(d[3][0]), float(d[3][1]), float(d[3][2])),
            (float(d[4][0]), float(d[4][1]), float(d[4][2])),
            float(d[0][3]),
            float(d[1][3]),
            float(d[2][3]),
        )

    def arrived(self, t_s: float) -> bool:
        return t_s >= self._t0_s + self._duration_s


def _brake_violation(
    coeffs: np.ndarray, duration_s: float, v0: np.ndarray, limits: tuple[float, float, float]
) -> float:
    """How far (relative) the brake exceeds its limits on the check grid; 0 when within them.

    Limits: |a|, the yaw rate and the yaw acceleration within ``limits``; the velocity along
    the start velocity never below -``BRAKE_BACKUP_MPS``.
    """
    acc_limit, yaw_limit, yaw_acc_limit = limits
    vander = _BRAKE_GRID[:, None] ** np.arange(coeffs.shape[1])
    vel = vander @ _poly_derivative(coeffs).T / duration_s
    acc = vander @ _poly_derivative(_poly_derivative(coeffs)).T / duration_s**2
    speed0 = float(np.linalg.norm(v0))
    along = vel[:, :3] @ (v0 / speed0) if speed0 > 0.0 else np.zeros(len(vel))
    excess = (
        float(np.max(np.linalg.norm(acc[:, :3], axis=1))) / acc_limit - 1.0,
        float(np.max(np.abs(vel[:, 3]))) / yaw_limit - 1.0,
        float(np.max(np.abs(acc[:, 3]))) / yaw_acc_limit - 1.0,
        -float(np.min(along)) / BRAKE_BACKUP_MPS - 1.0,
    )
    worst = max(excess)
    return worst if worst > 1e-9 else 0.0  # rounding slack


def _yaw_violation(
    coeffs: np.ndarray, duration_s: float, limits: tuple[float, float, float]
) -> float:
    """How far (relative) the yaw rate or acceleration exceeds its limit; 0 within them."""
    _, yaw_limit, yaw_acc_limit = limits
    vander = _BRAKE_GRID[:, None] ** np.arange(coeffs.shape[1])
    rate = vander @ _poly_derivative(coeffs[3]) / duration_s
    acc = vander @ _poly_derivative(_poly_derivative(coeffs[3])) / duration_s**2
    worst = max(
        float(np.max(np.abs(rate))) / yaw_limit - 1.0,
        float(np.max(np.abs(acc))) / yaw_acc_limit - 1.0,
    )
    return worst if worst > 1e-9 else 0.0


def _shortest_stop_shift(
    coeffs: np.ndarray, duration_s: float, along: np.ndarray, acc_limit: float
) -> float | None:
    """The most negative shift of the stop point along the unit start direction ``along`` (m)
    that keeps |a| within ``acc_limit`` and the along-track speed above -BRAKE_BACKUP_MPS on
    the check grid; None if no shift does.

    Moving the stop point by lam adds lam * s(tau) along ``along``, so on each grid point the
    along-track acceleration becomes a_par + lam s''/T^2: the acceleration bound is an interval
    of lam per point, the backing-up bound a half-line; their intersection is the answer.
    """
    vander = _BRAKE_GRID[:, None] ** np.arange(coeffs.shape[1])
    xyz = coeffs[:3]
    vel = vander @ _poly_derivative(xyz).T / duration_s
    acc = vander @ _poly_derivative(_poly_derivative(xyz)).T / duration_s**2
    s1 = vander @ _poly_derivative(_SMOOTHSTEP) / duration_s
    s2 = vander @ _poly_derivative(_poly_derivative(_SMOOTHSTEP)) / duration_s**2
    a_par = acc @ along
    room2 = acc_limit**2 - (np.einsum("ij,ij->i", acc, acc) - a_par**2)
    if np.any(room2 < -1e-12):
        return None
    room = np.sqrt(np.maximum(room2, 0.0))
    lower, upper = -math.inf, math.inf
    moving = np.abs(s2) > 1e-12
    if np.any(np.abs(a_par[~moving]) > room[~moving] + 1e-9):
        return None
    k = s2[moving]
    bound_a = (-room[moving] - a_par[moving]) / k
    bound_b = (room[moving] - a_par[moving]) / k
    lower = max(lower, float(np.max(np.minimum(bound_a, bound_b))))
    upper = min(upper, float(np.min(np.maximum(bound_a, bound_b))))
    v_par = vel @ along
    pushing = s1 > 1e-12
    if np.any(v_par[~pushing] < -BRAKE_BACKUP_MPS):
        return None
    lower = max(lower, float(np.max((-BRAKE_BACKUP_MPS - v_par[pushing]) / s1[pushing])))
    return lower if lower <= upper else None


def hold_task(t0_s: float, start: FlatReference, params: NavParams) -> FlightTask:
    """Brake from ``start`` if it moves, then hold; a plain hold if it is already still."""
    if is_still(start):
        return HoldTask(start)
    return BrakeTask(t0_s, start, params)


# -- landing -----------------------------------------------------------------------------------


class LandTask:
    """Vertical descent from the still ``start`` to ``ground_alt_enu_m`` at the landing speed.

    The sink rate is V (s(t/Tr) - s((t - Tc)/Tr)) with s the C4 smoothstep: a ramp of
    Tr = (315/128) V / a_max to V, a cruise at V, a ramp back to rest, descending exactly
    V Tc = the height; it ends at rest at the ground at Tc + Tr. A descent shorter than a ramp
    never reaches V but keeps the same shape and bounds.
    """

    __slots__ = ("_cruise_s", "_end", "_height_m", "_ramp_s", "_speed_mps", "_start", "_t0_s")

    def __init__(
        self, t0_s: float, start: FlatReference, ground_alt_enu_m: float, params: NavParams
    ) -> None:
        self._t0_s = t0_s
        self._start = still(start)
        x, y, z = self._start.pos_enu_m
        self._height_m = z - ground_alt_enu_m
        speed = params.land_speed_mps
        self._speed_mps = math.copysign(speed, self._height_m)  # a climb if below the ground
        self._ramp_s = (315.0 / 128.0) * speed / params.accel_mps2
        self._cruise_s = abs(self._height_m) / speed
        self._end = FlatReference.hold((x, y, ground_alt_enu_m), self._start.yaw_rad)

    @property
    def kind(self) -> TaskKind:
        return TaskKind.LAND

    @property
    def duration_s(self) -> float:
        return self._cruise_s + self._ramp_s if self._height_m != 0.0 else 0.0

    def reference_at(self, t_s: float) -> FlatReference:
        if t_s >= self._t0_s + self.duration_s:
            return self._end
        t = t_s - self._t0_s
        if t <= 0.0:
            return self._start
        ramp = self._ramp_s
        k = 1.0 / ramp
        up = smoothstep_c4(t * k)
        down = smoothstep_c4((t - self._cruise_s) * k)
        travelled = ramp * (
            smoothstep_c4_integral(t * k) - smoothstep_c4_integral((t - self._cruise_s) * k)
        )
        v = -self._speed_mps
        x, y, z = self._start.pos_enu_m
        return FlatReference(
            (x, y, z + v * travelled),
            (0.0, 0.0, v * (up[0] - down[0])),
            (0.0, 0.0, v * k * (up[1] - down[1])),
            (0.0, 0.0, v * k * k * (up[2] - down[2])),
            (0.0, 0.0, v * k * k * k * (up[3] - down[3])),
            self._start.yaw_rad,
            0.0,
            0.0,
        )

    def arrived(self, t_s: float) -> bool:
        return t_s >= self._t0_s + self.duration_s


# -- plans -------------------------------------------------------------------------------------

Step = Callable[[float, FlatReference], FlightTask]
"""Builds a task at a start time from the reference the previous task ended on."""


class Plan:
    """Tasks run one after another: each step is built when the previous task has arrived.

    The first step is built at once from ``start``; a later one at the first call of
    :meth:`reference_at` at or after the previous task's arrival, from the still reference that
    task ended on, so the chain is continuous.
    """

    __slots__ = ("_index", "_steps", "task")

    def __init__(self, t0_s: float, start: FlatReference, steps: Sequence[Step]) -> None:
        if not steps:
            raise ValueError("a plan needs at least one step")
        self._steps = tuple(steps)
        self._index = 0
        self.task: FlightTask = self._steps[0](t0_s, start)

    @property
    def kind(self) -> TaskKind:
        """The kind of the task running now."""
        return self.task.kind

    @property
    def last_step(self) -> bool:
        return self._index == len(self._steps) - 1

    def reference_at(self, t_s: float) -> FlatReference:
        # at most one new task per step of the list: the loop is bounded by its length
        while self._index < len(self._steps) - 1 and self.task.arrived(t_s):
            end = still(self.task.reference_at(t_s))
            self._index += 1
            self.task = self._steps[self._index](t_s, end)
        return self.task.reference_at(t_s)

    def arrived(self, t_s: float) -> bool:
        """True once the last task has arrived (call :meth:`reference_at` first)."""
        return self.last_step and self.task.arrived(t_s)


def brake_step(params: NavParams) -> Step:
    """A step that brakes the reference to rest (a plain hold if it is still)."""
    return lambda t0_s, start: hold_task(t0_s, start, params)
