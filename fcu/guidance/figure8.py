"""The benchmark reference of CONTROL.md §9: a figure-eight with a climb and a yaw step.

Horizontal path: the Gerono lemniscate x = A sin φ, y = (A/2) sin 2φ in world ENU, centred on
the origin and starting there (φ = 0). The phase rate φ̇ rises from 0 to 2π/period through the
C4 smoothstep, so φ = ∫φ̇ is analytic and the start is at rest with every derivative zero. At the
full rate the peak horizontal speed is √2·A·2π/period (at the crossing, φ = kπ), 2.96 m/s with
the defaults. Altitude climbs by a C4 step, yaw turns by a C4 step.

Every derivative is analytic: for x = f(φ(t)), Faà di Bruno's formula gives

    ẋ    = f' φ̇
    ẍ    = f'' φ̇² + f' φ̈
    x⃛    = f''' φ̇³ + 3 f'' φ̇ φ̈ + f' φ⃛
    x⁽⁴⁾ = f'''' φ̇⁴ + 6 f''' φ̇² φ̈ + f'' (3 φ̈² + 4 φ̇ φ⃛) + f' φ⁽⁴⁾
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcu.guidance.base import c4_step, smoothstep_c4, smoothstep_c4_integral
from fcu.guidance.reference import FlatReference


@dataclass(frozen=True, slots=True)
class FigureEight:
    """Figure-eight reference (implements :class:`fcu.guidance.reference.Trajectory`).

    Defaults are the §9 benchmark. The climb window (6–16 s) is our choice, not the paper's: it
    starts once the phase ramp has ended and finishes well before the yaw step, so the three
    manoeuvres do not overlap. After ``duration_s`` the reference holds the final point, which
    is a step in velocity (the path is still moving at ``duration_s``); the benchmark flight
    stops at ``duration_s``, so it never sees that step.
    """

    amplitude_m: float = 8.0  # A: x spans ±A, y spans ±A/2
    period_s: float = 24.0  # one full figure at the full phase rate
    phase_ramp_s: float = 6.0  # φ̇ goes 0 → 2π/period over [0, phase_ramp_s]
    alt_start_m: float = 3.0
    alt_end_m: float = 5.0
    climb_start_s: float = 6.0
    climb_end_s: float = 16.0
    yaw_start_rad: float = 0.0
    yaw_step_rad: float = math.radians(30.0)  # from east counter-clockwise
    yaw_step_start_s: float = 30.0
    yaw_step_end_s: float = 36.0
    duration_s: float = 60.0

    def __post_init__(self) -> None:
        for name in (
            "amplitude_m",
            "period_s",
            "phase_ramp_s",
            "alt_start_m",
            "alt_end_m",
            "climb_start_s",
            "climb_end_s",
            "yaw_start_rad",
            "yaw_step_rad",
            "yaw_step_start_s",
            "yaw_step_end_s",
            "duration_s",
        ):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"FigureEight.{name}: must be finite")
        for name in ("amplitude_m", "period_s", "phase_ramp_s", "duration_s"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"FigureEight.{name}: must be positive")
        if self.climb_end_s <= self.climb_start_s:
            raise ValueError("FigureEight.climb_end_s: must be later than climb_start_s")
        if self.yaw_step_end_s <= self.yaw_step_start_s:
            raise ValueError("FigureEight.yaw_step_end_s: must be later than yaw_step_start_s")

    @property
    def peak_speed_mps(self) -> float:
        """Horizontal speed at the crossing at the full phase rate, √2·A·2π/period (m/s)."""
        return math.sqrt(2.0) * self.amplitude_m * 2.0 * math.pi / self.period_s

    def reference_at(self, t_s: float) -> FlatReference:
        """The reference at ``t_s`` (s); the start before 0, the end after the end."""
        if t_s >= self.duration_s:
            end = self._evaluate(self.duration_s)
            return FlatReference.hold(end.pos_enu_m, end.yaw_rad)
        return self._evaluate(t_s)

    def _evaluate(self, t_s: float) -> FlatReference:
        omega = 2.0 * math.pi / self.period_s
        ramp = self.phase_ramp_s
        if t_s <= 0.0:
            phi = p1 = p2 = p3 = p4 = 0.0
        elif t_s < ramp:
            tau = t_s / ramp
            s0, s1, s2, s3, _ = smoothstep_c4(tau)
            # φ̇ = Ω s(t/Tr), so φ = Ω Tr ∫s and φ^(k+1) = Ω s^(k) / Tr^k.
            phi = omega * ramp * smoothstep_c4_integral(tau)
            p1 = omega * s0
            p2 = omega * s1 / ramp
            p3 = omega * s2 / (ramp * ramp)
            p4 = omega * s3 / (ramp * ramp * ramp)
        else:
            # Past the ramp the phase lags a constant-rate start by half the ramp (∫₀¹ s = 1/2).
            phi = omega * (t_s - 0.5 * ramp)
            p1 = omega
            p2 = p3 = p4 = 0.0

        a = self.amplitude_m
        sn = math.sin(phi)
        cs = math.cos(phi)
        sn2 = 2.0 * sn * cs
        cs2 = 1.0 - 2.0 * sn * sn
        # Faà di Bruno products of the phase derivatives, shared by x and y.
        q1 = p1
        q2 = p1 * p1
        q3 = q2 * p1
        q4 = q2 * q2
        m3 = 3.0 * p1 * p2
        m4a = 6.0 * q2 * p2
        m4b = 3.0 * p2 * p2 + 4.0 * p1 * p3
        # x = A sin φ: f' = A cos, f'' = −A sin, f''' = −A cos, f'''' = A sin.
        fx1, fx2 = a * cs, -a * sn
        # y = (A/2) sin 2φ: g' = A cos 2φ, g'' = −2A sin 2φ, g''' = −4A cos 2φ, g'''' = 8A sin 2φ.
        fy1, fy2 = a * cs2, -2.0 * a * sn2
        fy3, fy4 = -4.0 * a * cs2, 8.0 * a * sn2

        z0, z1, z2, z3, z4 = c4_step(
            t_s, self.climb_start_s, self.climb_end_s, self.alt_start_m, self.alt_end_m
        )
        yaw0 = self.yaw_start_rad
        psi, psi1, psi2, _, _ = c4_step(
            t_s, self.yaw_step_start_s, self.yaw_step_end_s, yaw0, yaw0 + self.yaw_step_rad
        )
        return FlatReference(
            (a * sn, 0.5 * a * sn2, z0),
            (fx1 * q1, fy1 * q1, z1),
            (fx2 * q2 + fx1 * p2, fy2 * q2 + fy1 * p2, z2),
            (-fx1 * q3 + fx2 * m3 + fx1 * p3, fy3 * q3 + fy2 * m3 + fy1 * p3, z3),
            (
                -fx2 * q4 - fx1 * m4a + fx2 * m4b + fx1 * p4,
                fy4 * q4 + fy3 * m4a + fy2 * m4b + fy1 * p4,
                z4,
            ),
            psi,
            psi1,
            psi2,
        )
