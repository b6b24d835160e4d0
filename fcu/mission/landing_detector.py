"""Landed detector from the navigation solution: near the ground, still, for a while.

The vehicle counts as landed once its altitude has stayed within ``ALT_MARGIN_M`` of the
ground altitude and its speed below ``SPEED_MAX_MPS`` for ``NAV_LAND_T`` seconds of simulated
time without a break. It uses the navigation state only, so it works the same whether the
simulated plant has ground contact (the skids stop the vehicle) or not (the controller stops it
in hover at ground altitude).

Thresholds:

- ``ALT_MARGIN_M`` = 0.10 m: the navigation error of the robustness case is 1 cm (1 sigma) and
  the FESO controller tracks to a few millimetres, so a vehicle at the ground reads well inside
  10 cm; a hover at 10 cm is not a landing worth waiting for either, since the descent reference
  reaches the ground at rest.
- ``SPEED_MAX_MPS`` = 0.10 m/s: a fifth of the default landing speed (0.5 m/s), so a vehicle
  still sinking through the margin at cruise descent rate is not taken as landed; on the ground
  the measured speed is the navigation noise, millimetres per second.
"""

from __future__ import annotations

import math

from sim_bridge.common.state import VehicleState

ALT_MARGIN_M = 0.10
SPEED_MAX_MPS = 0.10


class LandingDetector:
    """Counts how long the navigation state has looked landed, in simulated time."""

    __slots__ = ("_since_s", "ground_alt_enu_m", "hold_s")

    def __init__(self, ground_alt_enu_m: float, hold_s: float) -> None:
        self.ground_alt_enu_m = ground_alt_enu_m
        self.hold_s = hold_s  # NAV_LAND_T (s)
        self._since_s: float | None = None

    def reset(self) -> None:
        """Forget the time spent looking landed (e.g. at the start of a new descent)."""
        self._since_s = None

    @staticmethod
    def looks_landed(nav: VehicleState, ground_alt_enu_m: float) -> bool:
        """True if ``nav`` is within the altitude margin of the ground and nearly still."""
        vx, vy, vz = nav.vel_enu_mps
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        return abs(nav.pos_enu_m[2] - ground_alt_enu_m) <= ALT_MARGIN_M and speed <= SPEED_MAX_MPS

    def update(self, t_s: float, nav: VehicleState) -> bool:
        """Feed the state at ``t_s`` (s); True once it has looked landed for ``hold_s``."""
        if not self.looks_landed(nav, self.ground_alt_enu_m):
            self._since_s = None
            return False
        if self._since_s is None:
            self._since_s = t_s
        return t_s - self._since_s >= self.hold_s
