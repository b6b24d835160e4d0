"""Pieces shared by the trajectory generators: the C4 smoothstep and the error type.

The smoothstep is the degree-9 polynomial

    s(τ) = τ^5 (126 − 420τ + 540τ² − 315τ³ + 70τ⁴),   τ ∈ [0, 1],

the unique one going from 0 to 1 with zero 1st..4th derivatives at both ends. A step shaped by
it is therefore C4, which is what a flat-output reference needs: snap (the 4th derivative of
position) enters the controller's feedforward and must not jump.

With u = τ(1 − τ) the derivatives have short closed forms (u' = 1 − 2τ, u'² = 1 − 4u):

    s'    = 630 u⁴
    s''   = 2520 u³ u'
    s'''  = 2520 u² (3 − 14u)
    s'''' = 15120 u u' (1 − 7u)
"""

from __future__ import annotations

import math

Derivs5 = tuple[float, float, float, float, float]
"""A value and its first four derivatives."""


class TrajectoryError(ValueError):
    """A trajectory cannot be built: bad parameters, a bad waypoint or a bad trajectory file.

    The message is one sentence that names the offending field, e.g.
    ``waypoints[2].pos_enu_m: must be 3 finite numbers``.
    """


SMOOTHSTEP_D1_PEAK = 315.0 / 128.0
"""max s'(τ), at τ = 1/2 where u = 1/4: 630/256."""

SMOOTHSTEP_D2_PEAK = 2520.0 * (3.0 / 14.0) ** 3 / math.sqrt(7.0)
"""max |s''(τ)| ≈ 9.372: s''' = 0 where u = 3/14, i.e. |u'| = 1/√7."""

SMOOTHSTEP_D4_PEAK = 622.5327
"""max |s''''(τ)| ≈ 622.53, at τ ≈ 0.330 and 0.670 (by dense sampling; a test checks it)."""

_BEFORE: Derivs5 = (0.0, 0.0, 0.0, 0.0, 0.0)
_AFTER: Derivs5 = (1.0, 0.0, 0.0, 0.0, 0.0)


def _s_poly(tau: float) -> float:
    return tau**5 * (126.0 + tau * (-420.0 + tau * (540.0 + tau * (-315.0 + 70.0 * tau))))


def smoothstep_c4(tau: float) -> Derivs5:
    """s(τ) and its derivatives d^k s / dτ^k for k = 1..4; clamped to 0 / 1 outside [0, 1]."""
    if tau <= 0.0:
        return _BEFORE
    if tau >= 1.0:
        return _AFTER
    # s(τ) = 1 − s(1 − τ): evaluating the upper half from the near end keeps s close to 1
    # accurate to rounding instead of losing digits in the cancelling polynomial terms.
    s = _s_poly(tau) if tau <= 0.5 else 1.0 - _s_poly(1.0 - tau)
    u = tau * (1.0 - tau)
    du = 1.0 - 2.0 * tau
    u2 = u * u
    return (
        s,
        630.0 * u2 * u2,
        2520.0 * u2 * u * du,
        2520.0 * u2 * (3.0 - 14.0 * u),
        15120.0 * u * du * (1.0 - 7.0 * u),
    )


def smoothstep_c4_integral(tau: float) -> float:
    """∫₀^τ s(σ) dσ, continued as s = 0 before 0 and s = 1 after 1 (so τ − 1/2 for τ ≥ 1)."""
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return tau - 0.5
    return tau**6 * (21.0 + tau * (-60.0 + tau * (67.5 + tau * (-35.0 + 7.0 * tau))))


def c4_step(t_s: float, t0_s: float, t1_s: float, y0: float, y1: float) -> Derivs5:
    """A C4 step from ``y0`` at ``t0_s`` to ``y1`` at ``t1_s``: value and d^k/dt^k, k = 1..4.

    Units follow ``y`` (m gives m, m/s, m/s², m/s³, m/s⁴). Requires t1_s > t0_s.
    """
    if t_s <= t0_s:
        return (y0, 0.0, 0.0, 0.0, 0.0)
    if t_s >= t1_s:
        return (y1, 0.0, 0.0, 0.0, 0.0)
    k1 = 1.0 / (t1_s - t0_s)
    s0, s1, s2, s3, s4 = smoothstep_c4((t_s - t0_s) * k1)
    dy = y1 - y0
    k2 = k1 * k1
    return (y0 + dy * s0, dy * s1 * k1, dy * s2 * k2, dy * s3 * k2 * k1, dy * s4 * k2 * k2)
