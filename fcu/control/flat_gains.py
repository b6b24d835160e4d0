"""Parameter table of the flat controllers (FESO backstepping and LADRC), CONTROL.md §11."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from sim_bridge.common.params import param


@dataclass(frozen=True, slots=True)
class FlatGains:
    """Gains of the flatness-based controllers. The defaults come from ``benchmarks/tune.py``
    (docs/gain_design.md); the paper's configuration of CONTROL.md §11 is
    :func:`position_only_gains`."""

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
    observer_source: float = param(
        1.0,
        name="FLT_OBS_SRC",
        minimum=0.0,
        maximum=1.0,
        unit="enum",
        description=(
            "observers' measurements: 0 position only (the paper), 1 position, velocity,"
            " attitude, rates and the accelerometer (aided)"
        ),
        integer=True,
    )
    xy_control_rad_s: float = param(
        5.0,
        name="FLT_XY_WC",
        minimum=0.1,
        maximum=30.0,
        unit="rad/s",
        description="xy control bandwidth: c1 = c2 = c3 = k5 (backstepping) and the LADRC poles",
    )
    z_control_rad_s: float = param(
        2.0,
        name="FLT_Z_WC",
        minimum=0.1,
        maximum=30.0,
        unit="rad/s",
        description="z control bandwidth: c1 = k5 (backstepping) and the LADRC poles",
    )
    yaw_control_rad_s: float = param(
        2.0,
        name="FLT_YAW_WC",
        minimum=0.1,
        maximum=30.0,
        unit="rad/s",
        description="yaw control bandwidth: c1 = k5 (backstepping) and the LADRC poles",
    )
    xy_sliding_ratio: float = param(
        3.0,
        name="BS_XY_KSR",
        minimum=0.0,
        maximum=10.0,
        unit="m/s^4/(rad/s)",
        description="xy sliding-mode gain per unit of control bandwidth: k_s = ratio * FLT_XY_WC",
    )
    sliding_power: float = param(
        0.6,
        name="BS_GAMMA",
        minimum=0.05,
        maximum=0.99,
        unit="1",
        description="power gamma of the sliding term sig(w4)",
    )
    z_sliding_ratio: float = param(
        0.1,
        name="BS_Z_KSR",
        minimum=0.0,
        maximum=10.0,
        unit="m/s^2/(rad/s)",
        description="z sliding-mode gain per unit of control bandwidth: k_s = ratio * FLT_Z_WC",
    )
    yaw_sliding_ratio: float = param(
        0.1,
        name="BS_YAW_KSR",
        minimum=0.0,
        maximum=10.0,
        unit="rad/s^2/(rad/s)",
        description="yaw sliding-mode gain per unit of control bandwidth: ratio * FLT_YAW_WC",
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
        10.0,
        name="ESO_XY_W",
        minimum=1.0,
        maximum=200.0,
        unit="rad/s",
        description="xy observer bandwidth omega_o (5th order)",
    )
    eso_z_rad_s: float = param(
        15.0,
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
    eso_err_ref_mps2: float = param(
        0.02,
        name="ESO_EREF_ACC",
        minimum=1e-6,
        maximum=10.0,
        unit="m/s^2",
        description=(
            "aided observers: disturbance innovation where the fractional and linear"
            " injections match"
        ),
    )
    fusion_pos_rad_s: float = param(
        2.0,
        name="FLT_POS_W",
        minimum=0.01,
        maximum=1000.0,
        unit="rad/s",
        description="aided observers: bandwidth of the position fix against the inertial path",
    )
    fusion_vel_rad_s: float = param(
        5.0,
        name="FLT_VEL_W",
        minimum=0.01,
        maximum=1000.0,
        unit="rad/s",
        description="aided observers: bandwidth of the velocity fix against the inertial path",
    )
    fix_delay_s: float = param(
        0.0,
        name="FLT_FIX_DELAY",
        minimum=0.0,
        maximum=0.3,
        unit="s",
        description=(
            "aided observers: latency of the position/velocity fix (fused on a delayed"
            " horizon, as EKF2_EV_DELAY)"
        ),
    )
    tilt_max_deg: float = param(
        30.0,
        name="FLT_TILT_MAX",
        minimum=5.0,
        maximum=60.0,
        unit="deg",
        description=(
            "tilt the xy law may ask for from a position or velocity error: the errors are"
            " limited to g tan(tilt) / omega_c^2 * FLT_ERR_SCL and g tan(tilt) / omega_c"
        ),
    )
    error_scale: float = param(
        3.0,
        name="FLT_ERR_SCL",
        minimum=0.5,
        maximum=100.0,
        unit="1",
        description="xy error limits in units of the tilt limit's acceleration (see FLT_TILT_MAX)",
    )

    def xy_error_limits(self, gravity_mps2: float) -> tuple[float, float]:
        """(position, velocity) error lengths beyond which the xy law sees them limited."""
        acc = gravity_mps2 * math.tan(math.radians(self.tilt_max_deg))
        w = self.xy_control_rad_s
        return self.error_scale * acc / (w * w), self.error_scale * acc / w

    @property
    def aided(self) -> bool:
        """The observers use every measurement (FLT_OBS_SRC = 1), not the position alone."""
        return self.observer_source >= 0.5

    @property
    def xy_backstepping(self) -> tuple[float, float, float, float]:
        """(c1, c2, c3, k5) of the xy law: all equal to the control bandwidth, which puts the
        closed-loop poles at -omega_c +- 0.618j and -omega_c +- 1.618j (CONTROL.md §4)."""
        w = self.xy_control_rad_s
        return w, w, w, w

    @property
    def xy_ks(self) -> float:
        return self.xy_sliding_ratio * self.xy_control_rad_s

    @property
    def z_ks(self) -> float:
        return self.z_sliding_ratio * self.z_control_rad_s

    @property
    def yaw_ks(self) -> float:
        return self.yaw_sliding_ratio * self.yaw_control_rad_s


def position_only_gains() -> FlatGains:
    """The paper's configuration as CONTROL.md §11 recommends it: observers on the position
    alone (FLT_OBS_SRC = 0), every control bandwidth 2 rad/s, omega_o = 30 / 30 / 15 rad/s,
    k_s = 0.5 (xy) and 0.2 (z, yaw). Kept for comparison with the aided default."""
    return dataclasses.replace(
        FlatGains(),
        observer_source=0.0,
        xy_control_rad_s=2.0,
        z_control_rad_s=2.0,
        yaw_control_rad_s=2.0,
        xy_sliding_ratio=0.25,
        z_sliding_ratio=0.1,
        yaw_sliding_ratio=0.1,
        eso_xy_rad_s=30.0,
        eso_z_rad_s=30.0,
        eso_yaw_rad_s=15.0,
    )


ESTIMATOR_FUSION_RAD_S = 100.0  # FLT_POS_W = FLT_VEL_W on the estimator's output


def estimator_navigation_gains(gains: FlatGains) -> FlatGains:
    """The profile for flying on the FCU's own estimator (``--nav ekf``): the aided
    observers' kinematic filter follows the estimate at 100 rad/s (a 10 ms lag) instead of
    blending it at FLT_POS_W 2 and FLT_VEL_W 5 rad/s. The estimate is already the fix blended
    with the inertial path at IMU rate (the output predictor); blending it again lags its
    position by about 0.5 s and its velocity by 0.2 s behind what the estimate says, and the
    control error is measured on the estimate. On the S2 figure eight this halves the control
    error (docs/gain_design.md, "Flying on the estimator"). The rest of ``gains`` is kept."""
    return dataclasses.replace(
        gains, fusion_pos_rad_s=ESTIMATOR_FUSION_RAD_S, fusion_vel_rad_s=ESTIMATOR_FUSION_RAD_S
    )


def noisy_navigation_gains(gains: FlatGains) -> FlatGains:
    """The §11 setting for noisy navigation: omega_o = 15 on every channel, delta_min 0.5 mm."""
    return dataclasses.replace(
        gains, eso_xy_rad_s=15.0, eso_z_rad_s=15.0, eso_yaw_rad_s=15.0, eso_delta_min_m=5e-4
    )
