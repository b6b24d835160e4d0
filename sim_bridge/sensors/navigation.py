"""Navigation error of the robustness case (CONTROL.md §9): what the controller is told.

position error = smooth part + white part, per ENU axis:
* smooth: 3rd-order Gauss-Markov process, white noise through the forming filter ω³/(s+ω)³,
  stationary std ``sigma_m`` exactly, started from its stationary distribution;
* white: independent N(0, white_sigma_m²) each step.

The velocity error is the exact time derivative of the smooth part (from the filter states: a
3rd-order filter has relative degree 3, so the derivative carries no white noise). Attitude and
rates are passed through. √3 σ is then the 3D RMS floor no controller can remove (≈ 17 mm at
the defaults).
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.common.state import VehicleState
from sim_bridge.environment.colored_noise import (
    ColoredNoise,
    GridSeries,
    check_time_step,
    forming_filter,
    lag_chain,
)

ROBUST_SIGMA_M = 0.01  # 1 cm σ smooth error per axis (CONTROL.md §9)
ROBUST_BANDWIDTH_RAD_S = 2.0  # corner of the 3rd-order forming filter
ROBUST_WHITE_SIGMA_M = 5e-5  # 0.05 mm white error per axis
FORMING_FILTER_ORDER = 3  # smooth enough that the velocity error exists (relative degree 3)

Row = tuple[float, float, float, float, float, float]  # position error (3), velocity error (3)


class NavigationError:
    """Adds the navigation error to the true state, on the grid t = k dt_s.

    Draws only from ``rng`` (none is needed when both intensities are 0); calls must not go back
    in time (see :class:`sim_bridge.environment.colored_noise.GridSeries`).
    """

    def __init__(
        self,
        sigma_m: float,
        bandwidth_rad_s: float,
        white_sigma_m: float,
        dt_s: float,
        rng: np.random.Generator | None,
    ) -> None:
        for name, value in (("sigma_m", sigma_m), ("white_sigma_m", white_sigma_m)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"navigation error {name} must be finite and >= 0, got {value}")
        if not (math.isfinite(bandwidth_rad_s) and bandwidth_rad_s > 0.0):
            raise ValueError(f"navigation error bandwidth must be > 0 rad/s, got {bandwidth_rad_s}")
        self.sigma_m = float(sigma_m)
        self.bandwidth_rad_s = float(bandwidth_rad_s)
        self.white_sigma_m = float(white_sigma_m)
        self.dt_s = check_time_step(dt_s)
        self._series: GridSeries[Row] | None = None
        if self.sigma_m == 0.0 and self.white_sigma_m == 0.0:
            return  # ideal navigation: measure() is the identity and nothing is drawn
        if rng is None:
            raise ValueError("a navigation error with nonzero sigma needs a numpy Generator")
        self._rng = rng
        self._smooth = None
        if self.sigma_m > 0.0:
            A, B, C = lag_chain(FORMING_FILTER_ORDER, self.bandwidth_rad_s)
            f = forming_filter(A, B, C, self.sigma_m, self.dt_s)
            self._smooth = ColoredNoise((f, f, f), rng)  # east, north, up
        self._series = GridSeries(self.dt_s, self._make_block)

    @classmethod
    def ideal(cls) -> NavigationError:
        """Perfect navigation: the state is returned unchanged."""
        return cls(0.0, ROBUST_BANDWIDTH_RAD_S, 0.0, 1.0, None)

    @classmethod
    def robust_case(cls, dt_s: float, rng: np.random.Generator) -> NavigationError:
        """The navigation error of the robustness case: 1 cm σ at 2 rad/s plus 0.05 mm white."""
        return cls(ROBUST_SIGMA_M, ROBUST_BANDWIDTH_RAD_S, ROBUST_WHITE_SIGMA_M, dt_s, rng)

    @property
    def is_ideal(self) -> bool:
        return self._series is None

    def measure(self, t_s: float, state: VehicleState) -> VehicleState:
        """``state`` with the navigation error at ``t_s`` added to its position and velocity."""
        if self._series is None:
            return state
        ex, ey, ez, evx, evy, evz = self._series.at(t_s)
        px, py, pz = state.pos_enu_m
        vx, vy, vz = state.vel_enu_mps
        return VehicleState(
            state.time_s,
            (px + ex, py + ey, pz + ez),
            (vx + evx, vy + evy, vz + evz),
            state.euler_rad,
            state.euler_rate_rad_s,
        )

    def _make_block(self, k0: int, steps: int) -> list[Row]:
        if self._smooth is None:
            pos, vel = np.zeros((3, steps)), np.zeros((3, steps))
        else:
            pos, vel = self._smooth.next_block(steps)
        if self.white_sigma_m > 0.0:
            pos = pos + self.white_sigma_m * self._rng.standard_normal((steps, 3)).T
        return list(zip(*pos.tolist(), *vel.tolist(), strict=True))
