"""Coaxial-rotor actuator commands and the simulator side of the mixer (CONTROL.md §2).

The command layout is that of HIL_ACTUATOR_CONTROLS.controls in ARCHITECTURE.md: upper and
lower rotor thrust as a fraction 0..1 of one rotor's maximum thrust, and cyclic roll and pitch
as a fraction -1..1 of the largest disc tilt, in the FRD sense of the wire (roll right-wing
down, pitch nose up positive). The simulator turns them back into collective thrust per mass
and Euler-angle accelerations with its own copy of the vehicle parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.frames import frd_to_flu
from sim_bridge.common.rigid_body import torque_flu_to_euler_accel
from sim_bridge.common.state import Vec3
from sim_bridge.plant.vehicle import VehicleParams


@fast_init
@dataclass(frozen=True, slots=True)
class ActuatorCommands:
    """Normalised coaxial commands (controls[0..3] of HIL_ACTUATOR_CONTROLS)."""

    upper_rotor: float  # 0..1 of rotor_thrust_max_n
    lower_rotor: float  # 0..1 of rotor_thrust_max_n
    cyclic_roll_frd: float  # -1..1 of cyclic_max_deg
    cyclic_pitch_frd: float  # -1..1 of cyclic_max_deg

    @staticmethod
    def idle() -> ActuatorCommands:
        return ActuatorCommands(0.0, 0.0, 0.0, 0.0)


def clamp(value: float, low: float, high: float) -> float:
    """``value`` limited to [low, high] (NaN gives ``low``; callers reject non-numbers first)."""
    if value >= high:
        return high
    if value >= low:
        return value
    return low


@fast_init
@dataclass(frozen=True, slots=True)
class AppliedInputs:
    """What the rotors really produce: u1 (thrust per mass) and Euler accelerations u2..u4."""

    u1_mps2: float
    euler_acc_rad_s2: Vec3
    thrust_n: float
    torque_flu_nm: Vec3
    clipped: bool  # a command was outside its range and was clamped


def clamp_commands(commands: ActuatorCommands) -> tuple[float, float, float, float]:
    """(upper, lower, cyclic roll, cyclic pitch) limited to their ranges, as the rotors see them."""
    return (
        clamp(commands.upper_rotor, 0.0, 1.0),
        clamp(commands.lower_rotor, 0.0, 1.0),
        clamp(commands.cyclic_roll_frd, -1.0, 1.0),
        clamp(commands.cyclic_pitch_frd, -1.0, 1.0),
    )


def unmix(
    commands: ActuatorCommands, euler_rad: Vec3, euler_rate_rad_s: Vec3, params: VehicleParams
) -> AppliedInputs:
    """Forces and moments of the rotors for ``commands`` at the given attitude and rates."""
    upper, lower, roll, pitch = clamp_commands(commands)
    clipped = (upper, lower, roll, pitch) != (
        commands.upper_rotor,
        commands.lower_rotor,
        commands.cyclic_roll_frd,
        commands.cyclic_pitch_frd,
    )
    thrust_upper_n = upper * params.rotor_thrust_max_n
    thrust_lower_n = lower * params.rotor_thrust_max_n
    thrust_n = thrust_upper_n + thrust_lower_n
    # The upper rotor turns counter-clockwise seen from above: its reaction torque is along -z.
    yaw_torque_nm = params.torque_per_thrust_m * (thrust_lower_n - thrust_upper_n)
    k_cyc = thrust_n * params.hub_height_m + params.hub_stiffness_nm_rad
    tilt_max_rad = params.cyclic_max_rad
    torque_frd = (k_cyc * roll * tilt_max_rad, k_cyc * pitch * tilt_max_rad, -yaw_torque_nm)
    torque_flu = frd_to_flu(torque_frd)
    inertia = (params.inertia_xx_kgm2, params.inertia_yy_kgm2, params.inertia_zz_kgm2)
    euler_acc = torque_flu_to_euler_accel(euler_rad, euler_rate_rad_s, torque_flu, inertia)
    return AppliedInputs(thrust_n / params.mass_kg, euler_acc, thrust_n, torque_flu, clipped)
