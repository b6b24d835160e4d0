"""FCU side of the coaxial mixer: model inputs u1..u4 to normalised rotor and cyclic commands.

The inverse of :func:`sim_bridge.plant.actuators.unmix` for the FCU's nominal vehicle parameters,
using the attitude and rates the FCU believes. Commands beyond their range are clamped and
reported.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.control.control_types import ModelInputs
from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.frames import flu_to_frd
from sim_bridge.common.rigid_body import euler_accel_to_torque_flu
from sim_bridge.common.state import Vec3
from sim_bridge.plant.actuators import ActuatorCommands, clamp
from sim_bridge.plant.vehicle import VehicleParams


@fast_init
@dataclass(frozen=True, slots=True)
class MixerOutput:
    commands: ActuatorCommands
    saturated: tuple[bool, bool, bool, bool]  # upper, lower, cyclic roll, cyclic pitch


def mix(
    inputs: ModelInputs, euler_rad: Vec3, euler_rate_rad_s: Vec3, params: VehicleParams
) -> MixerOutput:
    """Rotor and cyclic commands that produce ``inputs`` at the given attitude and rates."""
    inertia = (params.inertia_xx_kgm2, params.inertia_yy_kgm2, params.inertia_zz_kgm2)
    euler_acc = (inputs.u2_rad_s2, inputs.u3_rad_s2, inputs.u4_rad_s2)
    torque_frd = flu_to_frd(
        euler_accel_to_torque_flu(euler_rad, euler_rate_rad_s, euler_acc, inertia)
    )
    thrust_n = inputs.u1_mps2 * params.mass_kg
    # yaw torque (FLU z) = k (T_lower - T_upper) and T = T_upper + T_lower
    differential_n = -torque_frd[2] / params.torque_per_thrust_m
    upper = 0.5 * (thrust_n - differential_n) / params.rotor_thrust_max_n
    lower = 0.5 * (thrust_n + differential_n) / params.rotor_thrust_max_n
    k_cyc = thrust_n * params.hub_height_m + params.hub_stiffness_nm_rad
    tilt_max_rad = params.cyclic_max_rad
    roll = torque_frd[0] / (k_cyc * tilt_max_rad)
    pitch = torque_frd[1] / (k_cyc * tilt_max_rad)
    raw = (upper, lower, roll, pitch)
    cmd = ActuatorCommands(
        clamp(upper, 0.0, 1.0),
        clamp(lower, 0.0, 1.0),
        clamp(roll, -1.0, 1.0),
        clamp(pitch, -1.0, 1.0),
    )
    applied = (cmd.upper_rotor, cmd.lower_rotor, cmd.cyclic_roll_frd, cmd.cyclic_pitch_frd)
    saturated = tuple(a != r for a, r in zip(applied, raw, strict=True))
    return MixerOutput(cmd, saturated)  # type: ignore[arg-type]
