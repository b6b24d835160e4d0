"""The rigid-body state of the vehicle, in the paper's z-up frames.

World frame ENU (x east, y north, z up); body frame FLU; ZYX Euler angles (roll phi, pitch
theta, yaw psi, psi from east counter-clockwise), as in model (1) of CONTROL.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.common.fast_init import fast_init

Vec3 = tuple[float, float, float]


@fast_init
@dataclass(frozen=True, slots=True)
class VehicleState:
    """Position, velocity, Euler angles and Euler-angle rates at ``time_s``."""

    time_s: float
    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    euler_rad: Vec3  # (roll phi, pitch theta, yaw psi), ZYX
    euler_rate_rad_s: Vec3  # (phi_dot, theta_dot, psi_dot)

    @staticmethod
    def from_vector(time_s: float, x: list[float] | tuple[float, ...]) -> VehicleState:
        """Build from the 12-vector [x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi]."""
        return VehicleState(
            time_s,
            (x[0], x[1], x[2]),
            (x[3], x[4], x[5]),
            (x[6], x[7], x[8]),
            (x[9], x[10], x[11]),
        )

    def to_vector(self) -> list[float]:
        return [*self.pos_enu_m, *self.vel_enu_mps, *self.euler_rad, *self.euler_rate_rad_s]

    @staticmethod
    def hover(pos_enu_m: Vec3, yaw_rad: float = 0.0, time_s: float = 0.0) -> VehicleState:
        """At rest at ``pos_enu_m`` with level attitude."""
        return VehicleState(
            time_s, pos_enu_m, (0.0, 0.0, 0.0), (0.0, 0.0, yaw_rad), (0.0, 0.0, 0.0)
        )
