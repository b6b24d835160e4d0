"""Turning in place and flying circles: the references of CONDITION_YAW and NAV_LOITER_TURNS.

Both are built from the navigator's own move primitives, so they keep its C4 continuity and
its speed, acceleration and yaw-rate limits:

- :func:`turn_steps`: a heading change as rest-to-rest yaw moves in place, each less than half
  a turn, so that a move that goes "the short way" goes the way asked, even for a relative turn
  of more than 180 deg.
- :class:`OrbitTask`: circles about a centre in closed form, from rest at the still reference
  it starts at (on the circle, at its altitude) to rest where the turns end.

Angles on the wire are MAVLink's (deg, NED, clockwise from north); here yaw is ENU (rad from
east, counter-clockwise), so clockwise is a decreasing ENU yaw.
"""

from __future__ import annotations

import dataclasses
import math

from fcu.guidance.base import smoothstep_c4, smoothstep_c4_integral
from fcu.guidance.reference import FlatReference
from fcu.mission.flight_tasks import FlightTask, HoldTask, Step, TaskKind, goto_task, still
from fcu.mission.nav_params import NavParams
from sim_bridge.common.frames import euler_ned_frd_to_enu_flu
from sim_bridge.common.state import Vec3

_MAX_PART_RAD = 0.9 * math.pi  # each in-place yaw move stays clear of the half-turn ambiguity
_CLOCKWISE = 1.0
_COUNTER_CLOCKWISE = -1.0


def heading_change_rad(params: tuple[float, float, float, float], yaw_enu_rad: float) -> float:
    """The ENU yaw change (rad, signed) CONDITION_YAW's params ask for from ``yaw_enu_rad``.

    param1 angle (deg), param3 direction (1 clockwise, -1 counter-clockwise, 0 shortest),
    param4 1 relative to the heading now, 0 absolute (deg from north, clockwise).
    """
    angle_deg, _, direction, relative = params
    if relative == 1.0:
        # a relative angle turns clockwise unless asked counter-clockwise (common.xml)
        sign = _COUNTER_CLOCKWISE if direction == _COUNTER_CLOCKWISE else _CLOCKWISE
        return -sign * math.radians(angle_deg)
    target = euler_ned_frd_to_enu_flu((0.0, 0.0, math.radians(angle_deg)))[2]
    change = math.remainder(target - yaw_enu_rad, math.tau)
    if direction == _CLOCKWISE and change > 0.0:
        change -= math.tau
    elif direction == _COUNTER_CLOCKWISE and change < 0.0:
        change += math.tau
    return change


def turn_steps(params: tuple[float, float, float, float], nav: NavParams) -> list[Step]:
    """Steps that turn in place as CONDITION_YAW's params say, at most at param2 deg/s."""
    rate_deg_s = params[1]
    limits = nav
    if rate_deg_s > 0.0:
        limits = dataclasses.replace(
            nav, yaw_rate_rad_s=min(nav.yaw_rate_rad_s, math.radians(rate_deg_s))
        )
    plan: dict[str, float] = {}  # the parts and the end yaw, decided by the first part

    def part(index: int) -> Step:
        def build(t0_s: float, ref: FlatReference) -> FlightTask:
            if index == 0:  # the change is decided from the heading after the brake
                change = heading_change_rad(params, ref.yaw_rad)
                plan["parts"] = max(1, math.ceil(abs(change) / _MAX_PART_RAD))
                plan["end"] = ref.yaw_rad + change
            parts = int(plan["parts"])
            if index >= parts:
                return HoldTask(ref)
            remaining = plan["end"] - ref.yaw_rad
            yaw = ref.yaw_rad + remaining / (parts - index)
            return goto_task(t0_s, ref, ref.pos_enu_m, yaw, limits.speed_mps, limits)

        return build

    # an absolute heading is at most a full turn away (3 parts); a relative turn may be more
    angle_rad = abs(math.radians(params[0]))
    count = math.ceil(angle_rad / _MAX_PART_RAD) if params[3] == 1.0 else 3
    return [part(i) for i in range(count)]


class OrbitTask:
    """``turns`` circles about a centre, from and back to rest, heading kept (C4 closed form).

    The arc length travelled follows LandTask's speed profile along the circle: a C4
    smoothstep ramp of Tr = (315/128) V / a_t up to the orbit speed V, a cruise, the same ramp
    down, so it ends at rest exactly ``turns`` circles on. V = min(cruise speed, sqrt(a r / 2))
    keeps the centripetal acceleration V^2 / r within half the acceleration limit a, and the
    ramps use a_t = 0.85 a, so the total stays within the limit (at the ramp's peak, at about
    V / 2, sqrt(0.85^2 + 0.125^2) = 0.86 a). With the angle phi = s / r and its derivatives
    w, al, be, ga, the position c + r e(phi), with e = (cos, sin) and n = (-sin, cos), has the
    derivatives r w n; r (al n - w^2 e); r ((be - w^3) n - 3 w al e); and
    r ((ga - 6 w^2 al) n - (4 w be + 3 al^2 - w^4) e).
    """

    __slots__ = ("_centre", "_cruise_s", "_end", "_phase0", "_r", "_ramp_s", "_sign",
                 "_speed", "_start", "_t0_s", "duration_s")  # fmt: skip

    def __init__(
        self,
        t0_s: float,
        start: FlatReference,
        centre_enu_m: Vec3,
        turns: float,
        clockwise: bool,
        speed_mps: float,
        params: NavParams,
    ) -> None:
        self._t0_s = t0_s
        self._start = still(start)
        x0, y0, _ = self._start.pos_enu_m
        self._centre = (centre_enu_m[0], centre_enu_m[1])
        self._r = math.hypot(x0 - self._centre[0], y0 - self._centre[1])
        self._phase0 = math.atan2(y0 - self._centre[1], x0 - self._centre[0])
        self._sign = -1.0 if clockwise else 1.0  # clockwise seen from above: angle decreasing
        accel = params.accel_mps2
        self._speed = min(speed_mps, math.sqrt(0.5 * accel * self._r))
        self._ramp_s = (315.0 / 128.0) * self._speed / (_TANGENTIAL_SHARE * accel)
        self._cruise_s = abs(turns) * math.tau * self._r / self._speed
        self.duration_s = self._cruise_s + self._ramp_s
        self._end = FlatReference.hold(self._at(self.duration_s).pos_enu_m, self._start.yaw_rad)

    @property
    def kind(self) -> TaskKind:
        return TaskKind.MOVE

    def reference_at(self, t_s: float) -> FlatReference:
        t = t_s - self._t0_s
        if t <= 0.0:
            return self._start
        if t >= self.duration_s:
            return self._end
        return self._at(t)

    def arrived(self, t_s: float) -> bool:
        return t_s >= self._t0_s + self.duration_s

    def _at(self, t: float) -> FlatReference:
        ramp, cruise, speed, r = self._ramp_s, self._cruise_s, self._speed, self._r
        k = 1.0 / ramp
        up, down = smoothstep_c4(t * k), smoothstep_c4((t - cruise) * k)
        arc = (
            speed
            * ramp
            * (smoothstep_c4_integral(t * k) - smoothstep_c4_integral((t - cruise) * k))
        )
        sign = self._sign
        # the angle's rate, acceleration, jerk and snap: the arc's speed .. snap over r
        w, al, be, ga = (sign * speed * k**i * (up[i] - down[i]) / r for i in range(4))
        phi = self._phase0 + sign * arc / r
        e = (math.cos(phi), math.sin(phi))
        n = (-e[1], e[0])

        def combine(along_n: float, along_minus_e: float) -> Vec3:
            return (
                r * (along_n * n[0] - along_minus_e * e[0]),
                r * (along_n * n[1] - along_minus_e * e[1]),
                0.0,
            )

        return FlatReference(
            (self._centre[0] + r * e[0], self._centre[1] + r * e[1], self._start.pos_enu_m[2]),
            combine(w, 0.0),
            combine(al, w * w),
            combine(be - w**3, 3.0 * w * al),
            combine(ga - 6.0 * w * w * al, 4.0 * w * be + 3.0 * al * al - w**4),
            self._start.yaw_rad,
            0.0,
            0.0,
        )


# share of the acceleration limit the orbit's speed ramps use (the rest is centripetal)
_TANGENTIAL_SHARE = 0.85


def orbit_task(
    t0_s: float,
    start: FlatReference,
    centre_enu_m: Vec3,
    turns: float,
    clockwise: bool,
    speed_mps: float,
    params: NavParams,
) -> FlightTask:
    """``turns`` circles about ``centre_enu_m`` from the still ``start`` (on the circle)."""
    return OrbitTask(t0_s, start, centre_enu_m, turns, clockwise, speed_mps, params)
