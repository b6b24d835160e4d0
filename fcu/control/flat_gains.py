"""Parameter table of the flat controllers (FESO backstepping and LADRC), CONTROL.md §11."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from sim_bridge.common.params import param


@dataclass(frozen=True, slots=True)
class FlatGains:
    """Gains of the flatness-based controllers; defaults are the recommended ones of §11."""

    prefilter_rad_s: float = param(
        25.0,
        name="FLT_PREF_W",
        minimum=1.0,
        maximum=200.0,
        unit="rad/s",
        description="thrust prefilter (dynamic extension) natural frequency omega_f",
    )
    feedforward: float = param(
        1.0,
        name="FLT_FF",
        minimum=0.0,
        maximum=1.0,
        unit="bool",
        description="1: feed d_known forward (mode ff); 0: leave it to the observer (lumped)",
        integer=True,
    )
    xy_c1: float = param(
        2.0,
        name="BS_XY_C1",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="xy backstepping gain c1",
    )
    xy_c2: float = param(
        2.0,
        name="BS_XY_C2",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="xy backstepping gain c2",
    )
    xy_c3: float = param(
        2.0,
        name="BS_XY_C3",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="xy backstepping gain c3",
    )
    xy_k5: float = param(
        2.0,
        name="BS_XY_K5",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="xy backstepping gain k5 (last step)",
    )
    xy_ks: float = param(
        0.5,
        name="BS_XY_KS",
        minimum=0.0,
        maximum=50.0,
        unit="m/s^4",
        description="xy sliding-mode gain k_s",
    )
    sliding_power: float = param(
        0.6,
        name="BS_GAMMA",
        minimum=0.05,
        maximum=0.99,
        unit="1",
        description="power gamma of the sliding term sig(w4)",
    )
    z_c1: float = param(
        2.0,
        name="BS_Z_C1",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="z backstepping gain c1",
    )
    z_k5: float = param(
        2.0,
        name="BS_Z_K5",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="z backstepping gain k5",
    )
    z_ks: float = param(
        0.2,
        name="BS_Z_KS",
        minimum=0.0,
        maximum=50.0,
        unit="m/s^2",
        description="z sliding-mode gain k_s",
    )
    yaw_c1: float = param(
        2.0,
        name="BS_YAW_C1",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="yaw backstepping gain c1",
    )
    yaw_k5: float = param(
        2.0,
        name="BS_YAW_K5",
        minimum=0.01,
        maximum=50.0,
        unit="1/s",
        description="yaw backstepping gain k5",
    )
    yaw_ks: float = param(
        0.2,
        name="BS_YAW_KS",
        minimum=0.0,
        maximum=50.0,
        unit="rad/s^2",
        description="yaw sliding-mode gain k_s",
    )
    eso_alpha: float = param(
        0.7,
        name="ESO_ALPHA",
        minimum=0.05,
        maximum=0.99,
        unit="1",
        description="power alpha of the FESO fractional term",
    )
    eso_err_ref_m: float = param(
        1e-3,
        name="ESO_EREF",
        minimum=1e-6,
        maximum=1.0,
        unit="m",
        description="error where the fractional and linear injections match",
    )
    eso_delta_min_m: float = param(
        0.0,
        name="ESO_DELTA_MIN",
        minimum=0.0,
        maximum=0.1,
        unit="m",
        description="floor of the fractional-term regularisation delta",
    )
    eso_xy_rad_s: float = param(
        30.0,
        name="ESO_XY_W",
        minimum=1.0,
        maximum=200.0,
        unit="rad/s",
        description="xy observer bandwidth omega_o (5th order)",
    )
    eso_z_rad_s: float = param(
        30.0,
        name="ESO_Z_W",
        minimum=1.0,
        maximum=200.0,
        unit="rad/s",
        description="z observer bandwidth omega_o (3rd order)",
    )
    eso_yaw_rad_s: float = param(
        15.0,
        name="ESO_YAW_W",
        minimum=1.0,
        maximum=200.0,
        unit="rad/s",
        description="yaw observer bandwidth (3rd order)",
    )
    ladrc_xy_rad_s: float = param(
        29.0**0.25,
        name="LADRC_XY_WC",
        minimum=0.1,
        maximum=50.0,
        unit="rad/s",
        description="LADRC xy control bandwidth (matches K1 = 29)",
    )
    ladrc_z_rad_s: float = param(
        5.0**0.5,
        name="LADRC_Z_WC",
        minimum=0.1,
        maximum=50.0,
        unit="rad/s",
        description="LADRC z control bandwidth (sqrt 5)",
    )
    ladrc_yaw_rad_s: float = param(
        5.0**0.5,
        name="LADRC_YAW_WC",
        minimum=0.1,
        maximum=50.0,
        unit="rad/s",
        description="LADRC yaw control bandwidth",
    )


def noisy_navigation_gains(gains: FlatGains) -> FlatGains:
    """The §11 setting for noisy navigation: omega_o = 15 on every channel, delta_min 0.5 mm."""
    return dataclasses.replace(
        gains, eso_xy_rad_s=15.0, eso_z_rad_s=15.0, eso_yaw_rad_s=15.0, eso_delta_min_m=5e-4
    )
