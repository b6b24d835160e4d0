"""What every controller returns, and the call shape every controller has."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from fcu.guidance.reference import FlatReference
from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.state import Vec3, VehicleState


@fast_init
@dataclass(frozen=True, slots=True)
class ModelInputs:
    """Inputs of model (1): collective thrust per mass and Euler-angle accelerations."""

    u1_mps2: float
    u2_rad_s2: float
    u3_rad_s2: float
    u4_rad_s2: float


@fast_init
@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One controller step: the inputs after saturation and what the controller believes.

    ``saturated`` flags, per input u1..u4, that the unsaturated demand exceeded its limit.
    ``disturbance_acc_enu_mps2`` is the controller's estimate of the lumped disturbance at
    acceleration level (w_x, w_y, w_z of model (2)); None for controllers without an observer.
    """

    inputs: ModelInputs
    saturated: tuple[bool, bool, bool, bool]
    disturbance_acc_enu_mps2: Vec3 | None


class Controller(Protocol):
    """A flight controller stepped at a fixed rate with explicit simulated time."""

    name: str

    def update(
        self,
        t_s: float,
        nav: VehicleState,
        ref: FlatReference,
        accel_frd_mps2: Vec3 | None = None,
    ) -> ControlOutput:
        """One step at simulated time ``t_s`` on the navigation solution ``nav``, with this
        step's accelerometer sample (specific force, body FRD) when there is one."""
        ...
