"""Ingenuity-class coaxial helicopter: the one parameter table of the vehicle and its environment.

Values and their basis are those of CONTROL.md §1 and §2. The simulator builds the true plant
from this table (possibly with deliberate errors); the flight stack uses the defaults as its
nominal model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from sim_bridge.common.params import param


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Physical parameters of the vehicle and of the Martian environment it flies in."""

    mass_kg: float = param(
        1.8,
        name="VEH_MASS",
        minimum=0.5,
        maximum=5.0,
        unit="kg",
        description="vehicle mass (Ingenuity, NASA/JPL press kit)",
    )
    gravity_mps2: float = param(
        3.711,
        name="ENV_GRAVITY",
        minimum=0.1,
        maximum=30.0,
        unit="m/s^2",
        description="surface gravity g_m (Mars mean, Britannica)",
    )
    air_density_kgpm3: float = param(
        0.017,
        name="ENV_RHO",
        minimum=0.005,
        maximum=1.5,
        unit="kg/m^3",
        description="air density rho (Ingenuity design range 0.0145-0.0185)",
    )
    drag_xy_per_s: float = param(
        0.15,
        name="VEH_DRAG_XY",
        minimum=0.0,
        maximum=5.0,
        unit="1/s",
        description="horizontal drag c_x = c_y on air-relative velocity (rho A v_i / m)",
    )
    drag_z_per_s: float = param(
        0.12,
        name="VEH_DRAG_Z",
        minimum=0.0,
        maximum=5.0,
        unit="1/s",
        description="heave damping c_z on air-relative velocity (blade-element estimate)",
    )
    damping_roll_per_s: float = param(
        0.8,
        name="VEH_DAMP_ROLL",
        minimum=0.0,
        maximum=10.0,
        unit="1/s",
        description="roll-rate damping c_phi (order-of-magnitude rotor damping)",
    )
    damping_pitch_per_s: float = param(
        0.8,
        name="VEH_DAMP_PITCH",
        minimum=0.0,
        maximum=10.0,
        unit="1/s",
        description="pitch-rate damping c_theta",
    )
    damping_yaw_per_s: float = param(
        0.3,
        name="VEH_DAMP_YAW",
        minimum=0.0,
        maximum=10.0,
        unit="1/s",
        description="yaw-rate damping c_psi",
    )
    inertia_xx_kgm2: float = param(
        0.05,
        name="VEH_JXX",
        minimum=1e-3,
        maximum=1.0,
        unit="kg m^2",
        description="roll inertia (fuselage box + rotor/mast estimate)",
    )
    inertia_yy_kgm2: float = param(
        0.05,
        name="VEH_JYY",
        minimum=1e-3,
        maximum=1.0,
        unit="kg m^2",
        description="pitch inertia",
    )
    inertia_zz_kgm2: float = param(
        0.03,
        name="VEH_JZZ",
        minimum=1e-3,
        maximum=1.0,
        unit="kg m^2",
        description="yaw inertia",
    )
    thrust_weight_max: float = param(
        1.3,
        name="VEH_TW_MAX",
        minimum=1.01,
        maximum=3.0,
        unit="1",
        description="maximum collective thrust over weight: u1 <= TW_MAX g_m",
    )
    thrust_weight_min: float = param(
        0.2,
        name="VEH_TW_MIN",
        minimum=0.0,
        maximum=0.99,
        unit="1",
        description="minimum collective thrust over weight when flying: u1 >= TW_MIN g_m",
    )
    ang_acc_max_rp_rad_s2: float = param(
        10.0,
        name="VEH_AACC_RP",
        minimum=0.1,
        maximum=100.0,
        unit="rad/s^2",
        description="limit of |u2|, |u3| (8 deg disc tilt times K_cyc over J)",
    )
    ang_acc_max_yaw_rad_s2: float = param(
        4.0,
        name="VEH_AACC_YAW",
        minimum=0.1,
        maximum=100.0,
        unit="rad/s^2",
        description="limit of |u4| (differential rotor torque)",
    )
    rotor_kt_m4: float = param(
        2.78e-3,
        name="ROT_KT",
        minimum=1e-5,
        maximum=1.0,
        unit="m^4",
        description="rotor thrust coefficient: T_i = k_T rho Omega_i^2 (calibrated at hover)",
    )
    rotor_kq_m5: float = param(
        3.02e-4,
        name="ROT_KQ",
        minimum=1e-6,
        maximum=1.0,
        unit="m^5",
        description="rotor torque coefficient: Q_i = k_Q rho Omega_i^2",
    )
    rotor_thrust_max_n: float = param(
        5.2,
        name="ROT_THR_MAX",
        minimum=0.5,
        maximum=50.0,
        unit="N",
        description="thrust of one rotor at full command (half of TW_MAX weight plus yaw margin)",
    )
    hub_height_m: float = param(
        0.25,
        name="ROT_HUB_H",
        minimum=0.0,
        maximum=1.0,
        unit="m",
        description="rotor hub height above the centre of mass (cyclic moment arm)",
    )
    hub_stiffness_nm_rad: float = param(
        2.0,
        name="ROT_HUB_K",
        minimum=0.0,
        maximum=50.0,
        unit="N m/rad",
        description="hub spring stiffness K_hub (K_cyc = T h_hub + K_hub)",
    )
    cyclic_max_deg: float = param(
        8.0,
        name="ROT_CYC_MAX",
        minimum=0.5,
        maximum=20.0,
        unit="deg",
        description="largest rotor-disc tilt the swashplates give",
    )
    actuator_lag_s: float = param(
        0.0,
        name="SIM_ACT_LAG",
        minimum=0.0,
        maximum=0.5,
        unit="s",
        description="first-order lag of the angular-acceleration inputs u2..u4 (0 = none)",
    )

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_mps2

    @property
    def u1_min_mps2(self) -> float:
        return self.thrust_weight_min * self.gravity_mps2

    @property
    def u1_max_mps2(self) -> float:
        return self.thrust_weight_max * self.gravity_mps2

    @property
    def torque_per_thrust_m(self) -> float:
        """Reaction torque of a rotor per newton of its thrust, k_Q / k_T (fixed-pitch model)."""
        return self.rotor_kq_m5 / self.rotor_kt_m4

    @property
    def cyclic_max_rad(self) -> float:
        return math.radians(self.cyclic_max_deg)


def model_error_plant(
    vehicle: VehicleParams, mass_scale: float, damping_scale: float
) -> VehicleParams:
    """``vehicle`` with its mass and rotational damping scaled; unchanged at scales of 1.

    The true plant of a model-error experiment (the simulator's ``SIM_MASS_SCL`` and
    ``SIM_DAMP_SCL``, a sweep draw's ``mass_scale`` and ``damping_scale``): the mass and the
    roll, pitch and yaw rate damping differ from the nominal model the flight stack flies on.
    """
    if mass_scale == 1.0 and damping_scale == 1.0:
        return vehicle
    s = damping_scale
    return dataclasses.replace(
        vehicle,
        mass_kg=vehicle.mass_kg * mass_scale,
        damping_roll_per_s=vehicle.damping_roll_per_s * s,
        damping_pitch_per_s=vehicle.damping_pitch_per_s * s,
        damping_yaw_per_s=vehicle.damping_yaw_per_s * s,
    )
