"""The degree-9 Hermite segment of a waypoint path: its basis, limit check and duration search.

A segment from p0 (velocity v0) to p1 (velocity v1) over T seconds, with zero acceleration, jerk
and snap at both ends, is in normalised time τ = (t − t0)/T

    p(τ) = p0 + V0 τ + D s(τ) + E b(τ),   V0 = v0 T,  D = p1 − p0 − V0,  E = (v1 − v0) T,

with s the C4 smoothstep and b its companion (b(0) = b(1) = 0, b'(1) = 1, zero 2nd..4th
derivatives at both ends), found by solving the five end conditions on τ^5..τ^9:

    b(τ) = τ^5 (−56 + 196τ − 260τ² + 155τ³ − 35τ⁴).

In time, with c = (p1 − p0)/T − v0 and e = v1 − v0,

    v = v0 + c s'(τ) + e b'(τ),   a = (c s''(τ) + e b''(τ)) / T,

which is what the limit check samples on a fixed τ grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from fcu.guidance.base import (
    SMOOTHSTEP_D1_PEAK,
    SMOOTHSTEP_D2_PEAK,
    SMOOTHSTEP_D4_PEAK,
    Derivs5,
    smoothstep_c4,
)
from sim_bridge.common.state import Vec3

_B_COEFFS = (-56.0, 196.0, -260.0, 155.0, -35.0)  # of τ^5 .. τ^9


def _derivative_table(coeffs: tuple[float, ...]) -> tuple[tuple[float, ...], ...]:
    """Inner coefficients of d^k/dτ^k of Σ c_i τ^(5+i), k = 0..4: the k-th is τ^(5−k)·Σ c'_i τ^i."""
    return tuple(tuple(c * math.perm(5 + i, k) for i, c in enumerate(coeffs)) for k in range(5))


_B_TABLE = _derivative_table(_B_COEFFS)


def b_basis(tau: float) -> Derivs5:
    """b(τ) and d^k b/dτ^k, k = 1..4, for τ in [0, 1], by Horner on each derivative."""
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t2 * t2
    out = []
    for power, (c0, c1, c2, c3, c4) in zip((t4 * tau, t4, t3, t2, tau), _B_TABLE, strict=True):
        out.append(power * (c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * c4)))))
    return (out[0], out[1], out[2], out[3], out[4])


_SAMPLES = 200  # intervals per segment in the limit check (201 points, τ = 0.5 included)
_MARGIN = 1e-3  # plan to 0.1 % under each limit so the peak between samples stays under it
_GROW = 1.05  # duration growth per step while a limit is violated
_GROW_STEPS = 80  # 1.05^80 ≈ 50 times the first estimate, then give up (the caller slows down)
_REFINE_STEPS = 8  # bisection steps between the last failing and first passing duration
_T_MIN_S = 1e-3  # numerical floor on a segment's duration


def planned_limit(limit: float) -> float:
    """``limit`` less the margin every segment is planned to: the speed a constant-velocity
    segment may hold, or the yaw rate a segment may peak at, and still pass the checks."""
    return limit * (1.0 - _MARGIN)


# Snap of a short move: the flat controller feeds the reference snap forward to the cyclic
# (snap ~ g_m x angular acceleration), so a few-millimetre hop planned from the speed and
# acceleration limits alone (T grows as sqrt(L)) would ask for 10^6 m/s^4. 10 m/s^4 is
# 2.7 rad/s^2 of roll or pitch acceleration on Mars, a quarter of VEH_AACC_RP; the floor only
# binds for moves shorter than ~0.1 m.
SNAP_MAX_MPS4 = 10.0

# (s', s'', b', b'') on the check grid, computed once.
_GRID = tuple(
    (s[1], s[2], b[1], b[2])
    for s, b in ((smoothstep_c4(j / _SAMPLES), b_basis(j / _SAMPLES)) for j in range(_SAMPLES + 1))
)


# Small vector helpers on 3-tuples; plain floats beat numpy for vectors this short.


def sub(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def add(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def scale(a: Sequence[float], k: float) -> Vec3:
    return (a[0] * k, a[1] * k, a[2] * k)


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm(a: Sequence[float]) -> float:
    return math.sqrt(dot(a, a))


def _feasible(dp: Vec3, v0: Vec3, v1: Vec3, T: float, vlim: float, alim: float) -> bool:
    """True if on the check grid |v| ≤ vlim, |a| ≤ alim and the leg never backs up."""
    kt = 1.0 / T
    cx, cy, cz = dp[0] * kt - v0[0], dp[1] * kt - v0[1], dp[2] * kt - v0[2]
    ex, ey, ez = v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]
    v0x, v0y, v0z = v0
    dpx, dpy, dpz = dp
    v2max = vlim * vlim * (1.0 + 1e-12)  # rounding slack so the analytic estimate passes
    a2max = alim * alim * T * T * (1.0 + 1e-12)  # compare T·a, saving a division per sample
    back = -1e-9 * vlim * norm(dp)
    for s1, s2, b1, b2 in _GRID:
        vx = v0x + cx * s1 + ex * b1
        vy = v0y + cy * s1 + ey * b1
        vz = v0z + cz * s1 + ez * b1
        if vx * vx + vy * vy + vz * vz > v2max or vx * dpx + vy * dpy + vz * dpz < back:
            return False
        ax = cx * s2 + ex * b2
        ay = cy * s2 + ey * b2
        az = cz * s2 + ez * b2
        if ax * ax + ay * ay + az * az > a2max:
            return False
    return True


def segment_duration(
    dp: Vec3, v0: Vec3, v1: Vec3, dyaw: float, vmax: float, amax: float, ymax: float
) -> float | None:
    """A duration (s) keeping the segment within the speed, acceleration and yaw-rate limits.

    Starts from an estimate (rest-to-rest from the smoothstep's peak derivatives; with moving
    ends the duration of a monotonic speed blend), grows by 5 % steps while the 201-point check
    fails and refines the last step by bisection. None if nothing up to ~50× the estimate works.
    ``dyaw`` is the segment's yaw change (rad); yaw follows the smoothstep, so its peak rate is
    exactly |dyaw|·(315/128)/T and needs no sampling.
    """
    vlim = vmax * (1.0 - _MARGIN)
    alim = amax * (1.0 - _MARGIN)
    length = norm(dp)
    t_rest = max(length * SMOOTHSTEP_D1_PEAK / vlim, math.sqrt(length * SMOOTHSTEP_D2_PEAK / alim))
    T = t_rest
    if length > 0.0:
        along = 0.5 * (dot(v0, dp) + dot(v1, dp)) / length
        if along > 0.0:
            # With mean speed (v0 + v1)/2 along the leg the speed blends monotonically from v0 to
            # v1; starting from the rest-to-rest estimate instead would make it back up mid-leg.
            T = min(T, length / along)
    t_snap = (length * SMOOTHSTEP_D4_PEAK / SNAP_MAX_MPS4) ** 0.25
    T = max(T, t_snap, abs(dyaw) * SMOOTHSTEP_D1_PEAK / (ymax * (1.0 - _MARGIN)), _T_MIN_S)
    if _feasible(dp, v0, v1, T, vlim, alim):
        return T
    for _ in range(_GROW_STEPS):
        longer = T * _GROW
        if _feasible(dp, v0, v1, longer, vlim, alim):
            for _ in range(_REFINE_STEPS):
                mid = 0.5 * (T + longer)
                if _feasible(dp, v0, v1, mid, vlim, alim):
                    longer = mid
                else:
                    T = mid
            return longer
        T = longer
    return None


def bisector_speed(
    p_prev: Vec3, p: Vec3, p_next: Vec3, vmax: float, amax: float
) -> tuple[Vec3, float]:
    """Unit bisector of the incoming and outgoing legs at ``p`` and the speed along it (m/s)."""
    leg_in = sub(p, p_prev)
    leg_out = sub(p_next, p)
    len_in, len_out = norm(leg_in), norm(leg_out)
    bis = add(scale(leg_in, 1.0 / len_in), scale(leg_out, 1.0 / len_out))
    bis_len = norm(bis)  # 2 cos(θ/2) for a turn of θ
    if bis_len < 1e-6:
        return (0.0, 0.0, 0.0), 0.0  # a reversal: the only sane crossing speed is zero
    # √(a·L/2): from rest, a smoothstep leg of length L reaching speed v needs about 1.2 v²/L of
    # acceleration, so this keeps the first guess near half the acceleration limit.
    speed = min(vmax, math.sqrt(0.5 * amax * min(len_in, len_out))) * 0.5 * bis_len
    return scale(bis, 1.0 / bis_len), speed
