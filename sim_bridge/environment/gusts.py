"""The Mars gust model of CONTROL.md §8: the wind the rotor sees, sampled at the loop rate.

raw wind = mean wind (piecewise linear in time) + Dryden turbulence (u along the mean horizontal
wind, v to its left, w up) + 1-cos gust events; the rotor sees the raw wind through the
rotor-disc filter ω^n/(s+ω)^n on each ENU axis (raw wind held over each step). The plant uses
``WindSample.vel_enu_mps``; ``acc_enu_mps2`` is its exact time derivative from the filter states.

The field is uniform in space: the turbulence is a time series at the vehicle, converted from
space with Taylor's frozen-field hypothesis (T = L / V_ref), so the position argument of
:meth:`GustModel.wind_at` is accepted for the wind call shape and not used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.lti import zoh
from sim_bridge.environment.colored_noise import (
    ColoredNoise,
    FormingFilter,
    GridSeries,
    check_time_step,
    combine,
    forming_filter,
    lag_chain,
    lower_triangular,
    propagate_lower_triangular,
)
from sim_bridge.environment.gust_profile import GustEvent, GustProfile, Turbulence

Vec3 = tuple[float, float, float]

CALM_WIND_MPS = 1e-6  # below this mean horizontal speed the turbulence u axis is east


@fast_init
@dataclass(frozen=True, slots=True)
class WindSample:
    """The wind at one step, ENU air velocity (the air moves toward +x for (5, 0, 0))."""

    vel_enu_mps: Vec3  # seen by the rotor (after the rotor-disc filter): what the plant uses
    acc_enu_mps2: Vec3  # d/dt of vel_enu_mps, exact from the filter states
    raw_vel_enu_mps: Vec3  # mean + turbulence + events, before the rotor-disc filter


class WindField(Protocol):
    """The wind role: ``wind_at(t, position) -> sample`` (STYLE.md practice 2)."""

    def wind_at(self, t_s: float, pos_enu_m: Vec3) -> WindSample: ...


def dryden_forming_filters(
    turbulence: Turbulence, dt_s: float
) -> tuple[FormingFilter, FormingFilter, FormingFilter]:
    """The u, v, w Dryden filters (MIL-F-8785C), scaled to std σ_u, σ_v, σ_w exactly.

    H_u = K_u/(1 + T_u s) and H_{v,w} = K(1 + √3 T s)/(1 + T s)², T = L/V_ref. The latter is a
    two-stage lag chain x_1, x_2 with output K(√3 x_1 + (1 − √3) x_2); K comes from the scaling.
    """
    filters = []
    for axis in range(3):
        bandwidth = turbulence.v_ref_mps / turbulence.scale_length_uvw_m[axis]  # 1/T
        if axis == 0:
            A, B, C = lag_chain(1, bandwidth)
        else:
            A, B, _ = lag_chain(2, bandwidth)
            C = np.array([math.sqrt(3.0), 1.0 - math.sqrt(3.0)])
        filters.append(forming_filter(A, B, C, turbulence.sigma_uvw_mps[axis], dt_s))
    return filters[0], filters[1], filters[2]


def one_minus_cosine(tau_s: np.ndarray, event: GustEvent) -> np.ndarray:
    """The unit envelope of a 1-cos event at times ``tau_s`` after its start."""
    rise, hold, fall = event.rise_s, event.hold_s, event.fall_s
    f = np.zeros_like(tau_s)
    rising = (tau_s >= 0.0) & (tau_s < rise)
    if rise > 0.0:  # rise = 0 is a step: no rising samples at all
        f[rising] = 0.5 * (1.0 - np.cos(np.pi * tau_s[rising] / rise))
    if fall is None:  # ramp-and-hold
        f[tau_s >= rise] = 1.0
        return f
    f[(tau_s >= rise) & (tau_s < rise + hold)] = 1.0
    falling = (tau_s >= rise + hold) & (tau_s < rise + hold + fall)
    if fall > 0.0:
        f[falling] = 0.5 * (1.0 + np.cos(np.pi * (tau_s[falling] - rise - hold) / fall))
    return f


class GustModel:
    """The wind of a gust profile on the grid t = k dt_s (k = 0, 1, 2, ...).

    Draws only from ``rng``: the same profile, dt and seed give the identical series. Calls must
    not go back in time; see :class:`sim_bridge.environment.colored_noise.GridSeries` for the rules.
    """

    def __init__(self, profile: GustProfile, dt_s: float, rng: np.random.Generator) -> None:
        self.profile = profile
        self.dt_s = check_time_step(dt_s)
        self._mean_t_s = np.array([p.t_s for p in profile.mean_wind])
        self._mean_vel = np.array([p.vel_enu_mps for p in profile.mean_wind]).T  # (3, points)
        self._turbulence = (
            None
            if profile.turbulence is None
            else ColoredNoise(dryden_forming_filters(profile.turbulence, self.dt_s), rng)
        )
        rotor = profile.rotor_filter
        A, B, C = lag_chain(rotor.order, rotor.bandwidth_rad_s)
        phi, gamma = zoh(A, B, self.dt_s)
        self._rotor_phi = lower_triangular(phi)
        self._rotor_gamma = gamma[:, 0]
        self._rotor_steady = -np.linalg.solve(A, B)[:, 0]  # state per unit constant input
        self._rotor_out = C[0]
        self._rotor_out_rate = (C @ A)[0]
        self._rotor_feedthrough = float((C @ B)[0, 0])  # nonzero for order 1 only
        self._rotor_state: np.ndarray | None = None  # (n, 3); set from the raw wind at t = 0
        self._series: GridSeries[WindSample] = GridSeries(self.dt_s, self._make_block)

    def wind_at(self, t_s: float, pos_enu_m: Vec3) -> WindSample:
        """The wind at ``t_s`` (on the grid, not before the previous call); position unused."""
        return self._series.at(t_s)

    def _raw_wind(self, t_s: np.ndarray) -> np.ndarray:
        """Mean + turbulence + events at the times ``t_s``, shape (3, len(t_s))."""
        raw = np.stack([np.interp(t_s, self._mean_t_s, v) for v in self._mean_vel])
        if self._turbulence is not None:
            (u, v, w), _ = self._turbulence.next_block(t_s.size)
            speed = np.hypot(raw[0], raw[1])
            calm = speed < CALM_WIND_MPS
            safe = np.where(calm, 1.0, speed)
            cos = np.where(calm, 1.0, raw[0] / safe)
            sin = np.where(calm, 0.0, raw[1] / safe)
            raw[0] += cos * u - sin * v  # v is 90° counter-clockwise (left) of u
            raw[1] += sin * u + cos * v
            raw[2] += w
        for event in self.profile.events:
            raw += np.asarray(event.amp_enu_mps)[:, np.newaxis] * one_minus_cosine(
                t_s - event.t0_s, event
            )
        return raw

    def _make_block(self, k0: int, steps: int) -> list[WindSample]:
        raw = self._raw_wind((k0 + np.arange(steps)) * self.dt_s)
        if self._rotor_state is None:
            # start at the steady state of the first raw wind: no start-up transient
            self._rotor_state = np.outer(self._rotor_steady, raw[:, 0])
        drive = self._rotor_gamma[:, np.newaxis, np.newaxis] * raw[np.newaxis]  # (n, 3, steps)
        x = propagate_lower_triangular(self._rotor_phi, drive, self._rotor_state)
        self._rotor_state = x[..., steps]
        x = x[..., :steps]
        vel = combine(self._rotor_out, x)
        acc = combine(self._rotor_out_rate, x) + self._rotor_feedthrough * raw
        return [
            WindSample(v, a, r)
            for v, a, r in zip(
                zip(*vel.tolist(), strict=True),
                zip(*acc.tolist(), strict=True),
                zip(*raw.tolist(), strict=True),
                strict=True,
            )
        ]
