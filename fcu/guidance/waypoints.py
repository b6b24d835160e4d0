"""A C4 reference through a list of waypoints, within speed, acceleration and yaw-rate limits.

Each motion segment is a degree-9 polynomial per axis with Hermite conditions on position,
velocity, acceleration, jerk and snap at both ends (see :mod:`fcu.guidance.hermite`), so the
whole path is C4. Acceleration, jerk and snap are zero at every waypoint.

Rest waypoints have zero velocity. Pass-through waypoints get a velocity along the bisector of
the incoming and outgoing directions; its size is min(speed_max, √(accel_max·L/2)) for the
shorter neighbouring leg L, times cos(θ/2) for a turn of θ, so it vanishes for a reversal.
Each segment's duration is the one that :func:`fcu.guidance.hermite.segment_duration`
finds within the speed, acceleration and yaw-rate limits. If none works, the pass-through speeds
at that segment's ends shrink and the plan is redone; rest-to-rest always works.

Yaw moves rest-to-rest by the smoothstep over each motion segment, the short way round; the
reference yaw is continuous (unwrapped), not folded into (−π, π].

With ``cruise``, a long rest-to-rest leg cruises: a single degree-9 segment averages 1/2.46 of
its peak speed (SMOOTHSTEP_D1_PEAK), so 190 m at a 2 m/s limit took 237 s and crawled its
first metres (1 mm in the first 8 s). Such a leg gets two pass-through waypoints on its line,
``cruise_ramp_m`` = 2 v^2 / a from either end, crossed at the limit speed: a ramp up, a
constant-speed segment that carries the leg's heading change, a ramp down; 237 s become 103 s.
It is used when the ramps leave at least a third of the leg to cruise, the heading change
fits the cruise segment at the yaw-rate limit and the ramp is feasible (below ~1 m/s the snap
floor of short moves, SNAP_MAX_MPS4, outlasts it); other legs are flown as one segment, as
without ``cruise``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

from fcu.guidance.base import SMOOTHSTEP_D1_PEAK, TrajectoryError, smoothstep_c4
from fcu.guidance.hermite import (
    add,
    b_basis,
    bisector_speed,
    norm,
    planned_limit,
    scale,
    segment_duration,
    sub,
)
from fcu.guidance.reference import FlatReference
from sim_bridge.common.state import Vec3

_BACKOFF = 0.7  # pass-through speed factor after a segment found no feasible duration
_ROUNDS = 25  # after this many back-offs every waypoint becomes a rest waypoint
_SAME_POS_M = 1e-9  # closer than this, two waypoints are at the same position


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One waypoint in world ENU.

    ``yaw_rad`` None keeps the previous heading (0 for the first waypoint). ``hold_s`` is the
    time spent still at the waypoint (only at rest waypoints). A ``pass_through`` waypoint is
    flown through without stopping.
    """

    pos_enu_m: Vec3
    yaw_rad: float | None = None
    hold_s: float = 0.0
    pass_through: bool = False


@dataclass(frozen=True, slots=True)
class _Segment:
    """One piece of the plan on [t0_s, t1_s): a still hold or a motion polynomial."""

    t0_s: float
    t1_s: float
    k1: float  # 1/T (1/s): d/dt = k1 d/dτ
    p0: Vec3  # m
    vt0: Vec3  # v0·T (m)
    d: Vec3  # coefficient of s (m)
    e: Vec3  # coefficient of b (m)
    yaw0_rad: float
    dyaw_rad: float
    still: FlatReference | None  # the constant reference of a hold segment


def _is_vec3(value: Sequence[float]) -> bool:
    try:
        return len(value) == 3 and all(math.isfinite(c) for c in value)
    except TypeError:
        return False


def _check_inputs(
    waypoints: Sequence[Waypoint], speed_max_mps: float, accel_max_mps2: float, yaw_max: float
) -> None:
    for name, value in (
        ("speed_max_mps", speed_max_mps),
        ("accel_max_mps2", accel_max_mps2),
        ("yaw_rate_max_rad_s", yaw_max),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise TrajectoryError(f"{name}: must be a positive finite number, got {value!r}")
    if len(waypoints) < 2:
        raise TrajectoryError(f"waypoints: need at least 2 waypoints, got {len(waypoints)}")
    last = len(waypoints) - 1
    for i, wp in enumerate(waypoints):
        where = f"waypoints[{i}]"
        if not _is_vec3(wp.pos_enu_m):
            raise TrajectoryError(f"{where}.pos_enu_m: must be 3 finite numbers")
        if wp.yaw_rad is not None and not math.isfinite(wp.yaw_rad):
            raise TrajectoryError(f"{where}.yaw_rad: must be a finite number")
        if not (math.isfinite(wp.hold_s) and wp.hold_s >= 0.0):
            raise TrajectoryError(f"{where}.hold_s: must be a finite number of seconds >= 0")
        if wp.pass_through and i in (0, last):
            raise TrajectoryError(
                f"{where}.pass_through: the first and last waypoints must be rest waypoints"
            )
        if wp.pass_through and wp.hold_s > 0.0:
            raise TrajectoryError(f"{where}.hold_s: a pass-through waypoint cannot hold")


def cruise_ramp_m(speed_mps: float, accel_mps2: float) -> float:
    """Length (m) of a cruise leg's ramp from rest to ``speed_mps``: 2 v^2 / a, over which a
    C4 blend peaks at about 0.6 of the acceleration limit (so the ramp never needs longer)."""
    return 2.0 * speed_mps * speed_mps / accel_mps2


def _with_cruise(
    wps: tuple[Waypoint, ...], yaws: list[float], vmax: float, amax: float, ymax: float
) -> tuple[tuple[Waypoint, ...], list[float], dict[int, tuple[Vec3, float]]]:
    """The waypoints with the two ramp ends inserted into every long rest-to-rest leg, their
    headings, and the forced crossing (unit direction, speed) of each inserted one by index."""
    ramp = cruise_ramp_m(vmax, amax)
    speed = planned_limit(vmax)
    # a short ramp (a slow cruise) can fall under the snap floor of a short move, which the
    # ramp's end speed cannot wait out: then no leg cruises
    if (
        segment_duration(
            (ramp, 0.0, 0.0), (0.0, 0.0, 0.0), (speed, 0.0, 0.0), 0.0, vmax, amax, ymax
        )
        is None
    ):
        return wps, yaws, {}
    out: list[Waypoint] = [wps[0]]
    out_yaws = [yaws[0]]
    forced: dict[int, tuple[Vec3, float]] = {}
    for i in range(1, len(wps)):
        a, b = wps[i - 1], wps[i]
        leg = sub(b.pos_enu_m, a.pos_enu_m)
        length = norm(leg)
        dyaw = yaws[i] - yaws[i - 1]
        cruise_s = (length - 2.0 * ramp) / speed
        if (
            not a.pass_through
            and not b.pass_through
            and length >= 3.0 * ramp
            and abs(dyaw) * SMOOTHSTEP_D1_PEAK <= planned_limit(ymax) * cruise_s
        ):
            unit = scale(leg, 1.0 / length)
            for distance, yaw in ((ramp, yaws[i - 1]), (length - ramp, yaws[i])):
                forced[len(out)] = (unit, speed)
                out.append(Waypoint(add(a.pos_enu_m, scale(unit, distance)), yaw, 0.0, True))
                out_yaws.append(yaw)
        out.append(b)
        out_yaws.append(yaws[i])
    return tuple(out), out_yaws, forced


def _unwrapped_yaws(waypoints: Sequence[Waypoint]) -> list[float]:
    """Heading at each waypoint (rad), each reached from the previous one the short way."""
    yaws = [waypoints[0].yaw_rad or 0.0]
    for wp in waypoints[1:]:
        prev = yaws[-1]
        yaws.append(
            prev if wp.yaw_rad is None else prev + math.remainder(wp.yaw_rad - prev, math.tau)
        )
    return yaws


class WaypointTrajectory:
    """C4 reference through waypoints (implements :class:`fcu.guidance.reference.Trajectory`).

    The plan is fixed at construction; the only mutable state is a hint of the last segment
    used, which makes the sequential calls of a flight loop O(1). Raises :class:`TrajectoryError`
    naming the offending field.
    """

    __slots__ = (
        "_arrivals",
        "_duration",
        "_end",
        "_hint",
        "_limits",
        "_segments",
        "_speeds",
        "_start",
        "_t0s",
        "_waypoints",
    )

    def __init__(
        self,
        waypoints: Sequence[Waypoint],
        speed_max_mps: float = 2.0,
        accel_max_mps2: float = 1.0,
        yaw_rate_max_rad_s: float = 0.5,
        *,
        cruise: bool = False,
    ) -> None:
        _check_inputs(waypoints, speed_max_mps, accel_max_mps2, yaw_rate_max_rad_s)
        # Own float tuples, so that the references handed out never alias a caller's list.
        wps = tuple(
            Waypoint(
                (float(wp.pos_enu_m[0]), float(wp.pos_enu_m[1]), float(wp.pos_enu_m[2])),
                wp.yaw_rad,
                wp.hold_s,
                wp.pass_through,
            )
            for wp in waypoints
        )
        yaws = _unwrapped_yaws(wps)
        for i in range(1, len(wps)):
            same = norm(sub(wps[i].pos_enu_m, wps[i - 1].pos_enu_m)) < _SAME_POS_M
            if same and (wps[i].pass_through or wps[i - 1].pass_through):
                raise TrajectoryError(
                    f"waypoints[{i}].pos_enu_m: a pass-through waypoint needs a position "
                    "different from its neighbours"
                )
            if same and wps[i - 1].hold_s == 0.0 and yaws[i] == yaws[i - 1]:
                raise TrajectoryError(
                    f"waypoints[{i}].pos_enu_m: same position as waypoints[{i - 1}] with no "
                    "hold or yaw change in between"
                )
        forced: dict[int, tuple[Vec3, float]] = {}
        if cruise:
            wps, yaws, forced = _with_cruise(
                wps, yaws, speed_max_mps, accel_max_mps2, yaw_rate_max_rad_s
            )
        self._waypoints = wps
        self._limits = (speed_max_mps, accel_max_mps2, yaw_rate_max_rad_s)
        durations, self._speeds, velocities = self._plan_durations(yaws, forced)
        self._build(yaws, durations, velocities)
        self._hint = 0

    # -- planning ----------------------------------------------------------------------------

    def _plan_durations(
        self, yaws: list[float], forced: dict[int, tuple[Vec3, float]]
    ) -> tuple[list[float], tuple[float, ...], list[Vec3]]:
        wps = self._waypoints
        vmax, amax, ymax = self._limits
        n = len(wps)
        dirs: list[Vec3] = [(0.0, 0.0, 0.0)] * n
        speeds = [0.0] * n
        for i in range(1, n - 1):
            if i in forced:
                dirs[i], speeds[i] = forced[i]
            elif wps[i].pass_through:
                dirs[i], speeds[i] = bisector_speed(
                    wps[i - 1].pos_enu_m, wps[i].pos_enu_m, wps[i + 1].pos_enu_m, vmax, amax
                )
        for round_ in range(_ROUNDS + 1):
            if round_ == _ROUNDS:
                speeds = [0.0] * n
            velocities = [scale(dirs[i], speeds[i]) for i in range(n)]
            durations: list[float] = []
            failed: set[int] = set()
            for i in range(n - 1):
                dp = sub(wps[i + 1].pos_enu_m, wps[i].pos_enu_m)
                dyaw = yaws[i + 1] - yaws[i]
                if norm(dp) < _SAME_POS_M and dyaw == 0.0:
                    durations.append(0.0)  # covered by the hold at waypoint i
                    continue
                T = segment_duration(dp, velocities[i], velocities[i + 1], dyaw, vmax, amax, ymax)
                if T is None:
                    failed.update((i, i + 1))
                    T = 0.0
                durations.append(T)
            if not failed:
                return durations, tuple(speeds), velocities
            for i in failed:
                speeds[i] *= _BACKOFF
        # Unreachable: rest-to-rest segments pass at their analytic duration.
        raise TrajectoryError("waypoints: no feasible plan within the limits")

    def _build(self, yaws: list[float], durations: list[float], velocities: list[Vec3]) -> None:
        wps = self._waypoints
        segments: list[_Segment] = []
        arrivals: list[float] = []
        t = 0.0
        zero = (0.0, 0.0, 0.0)
        for i, wp in enumerate(wps):
            arrivals.append(t)
            if wp.hold_s > 0.0:
                still = FlatReference.hold(wp.pos_enu_m, yaws[i])
                segments.append(
                    _Segment(
                        t, t + wp.hold_s, 0.0, wp.pos_enu_m, zero, zero, zero, yaws[i], 0.0, still
                    )
                )
                t += wp.hold_s
            if i == len(wps) - 1 or durations[i] == 0.0:
                continue
            T = durations[i]
            p0 = wp.pos_enu_m
            vt0 = scale(velocities[i], T)
            d = sub(sub(wps[i + 1].pos_enu_m, p0), vt0)
            e = scale(sub(velocities[i + 1], velocities[i]), T)
            segments.append(
                _Segment(t, t + T, 1.0 / T, p0, vt0, d, e, yaws[i], yaws[i + 1] - yaws[i], None)
            )
            t += T
        self._segments = tuple(segments)
        self._t0s = tuple(seg.t0_s for seg in segments)
        self._arrivals = tuple(arrivals)
        self._duration = t
        self._start = FlatReference.hold(wps[0].pos_enu_m, yaws[0])
        self._end = FlatReference.hold(wps[-1].pos_enu_m, yaws[-1])

    # -- queries -----------------------------------------------------------------------------

    @property
    def duration_s(self) -> float:
        """Time from the start to the end of the final hold (s)."""
        return self._duration

    @property
    def waypoints(self) -> tuple[Waypoint, ...]:
        """The waypoints flown: those given, with ``cruise``'s ramp ends among them."""
        return self._waypoints

    @property
    def speed_max_mps(self) -> float:
        return self._limits[0]

    @property
    def accel_max_mps2(self) -> float:
        return self._limits[1]

    @property
    def yaw_rate_max_rad_s(self) -> float:
        return self._limits[2]

    @property
    def arrival_times_s(self) -> tuple[float, ...]:
        """Time at which each waypoint is reached (s); a hold starts there."""
        return self._arrivals

    @property
    def waypoint_speeds_mps(self) -> tuple[float, ...]:
        """Planned speed through each waypoint (m/s): 0 at rest waypoints, after any back-off."""
        return self._speeds

    @property
    def segment_times_s(self) -> tuple[float, ...]:
        """Start of every hold and motion segment, then the end (s): where the pieces join."""
        return (*self._t0s, self._duration)

    def reference_at(self, t_s: float) -> FlatReference:
        """The reference at ``t_s`` (s); the start before 0, the end after the end."""
        if t_s >= self._duration:
            return self._end
        if t_s < 0.0:
            return self._start
        segments = self._segments
        i = self._hint
        seg = segments[i]
        if not (seg.t0_s <= t_s < seg.t1_s):
            i += 1
            if i < len(segments) and segments[i].t0_s <= t_s < segments[i].t1_s:
                seg = segments[i]
            else:
                i = bisect.bisect_right(self._t0s, t_s) - 1
                seg = segments[i]
            self._hint = i
        if seg.still is not None:
            return seg.still

        k1 = seg.k1
        tau = (t_s - seg.t0_s) * k1
        s0, s1, s2, s3, s4 = smoothstep_c4(tau)
        b0, b1, b2, b3, b4 = b_basis(tau)
        k2 = k1 * k1
        k3 = k2 * k1
        k4 = k2 * k2
        px, py, pz = seg.p0
        vx, vy, vz = seg.vt0
        dx, dy, dz = seg.d
        ex, ey, ez = seg.e
        dyaw = seg.dyaw_rad
        return FlatReference(
            (
                px + vx * tau + dx * s0 + ex * b0,
                py + vy * tau + dy * s0 + ey * b0,
                pz + vz * tau + dz * s0 + ez * b0,
            ),
            (
                (vx + dx * s1 + ex * b1) * k1,
                (vy + dy * s1 + ey * b1) * k1,
                (vz + dz * s1 + ez * b1) * k1,
            ),
            ((dx * s2 + ex * b2) * k2, (dy * s2 + ey * b2) * k2, (dz * s2 + ez * b2) * k2),
            ((dx * s3 + ex * b3) * k3, (dy * s3 + ey * b3) * k3, (dz * s3 + ez * b3) * k3),
            ((dx * s4 + ex * b4) * k4, (dy * s4 + ey * b4) * k4, (dz * s4 + ez * b4) * k4),
            seg.yaw0_rad + dyaw * s0,
            dyaw * s1 * k1,
            dyaw * s2 * k2,
        )
