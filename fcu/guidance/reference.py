"""Flat-output references: position with four derivatives and yaw with two.

Every trajectory generator implements :class:`Trajectory`; every controller consumes
:class:`FlatReference`. Frames: world ENU, yaw from east counter-clockwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.state import Vec3


@fast_init
@dataclass(frozen=True, slots=True)
class FlatReference:
    """Reference at one instant: p_r, its derivatives up to snap, and yaw up to acceleration."""

    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    acc_enu_mps2: Vec3
    jerk_enu_mps3: Vec3
    snap_enu_mps4: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float
    yaw_acc_rad_s2: float

    @staticmethod
    def hold(pos_enu_m: Vec3, yaw_rad: float = 0.0) -> FlatReference:
        """Stand still at ``pos_enu_m`` with heading ``yaw_rad``."""
        zero = (0.0, 0.0, 0.0)
        return FlatReference(pos_enu_m, zero, zero, zero, zero, yaw_rad, 0.0, 0.0)


class Trajectory(Protocol):
    """A reference defined on [0, duration_s]; after its end it holds the final point."""

    @property
    def duration_s(self) -> float: ...

    def reference_at(self, t_s: float) -> FlatReference: ...
