"""Parameter table of the navigation estimator (EKF2_* rows, navigation.md §2.3).

The names and defaults are PX4 EKF2's where it has the row (file and meaning in
navigation.md §2.3); the rows PX4 has no counterpart for (alignment, zero-velocity fusion on
the pad, the buffer sizes) say so in their description. Noise rows are standard deviations
per sample, as EKF2's are (not densities: sigma = N / sqrt(dt)).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.common.params import param


@dataclass(frozen=True, slots=True)
class EkfParams:
    """Noise, delays, gates and time constants of the estimator."""

    # The IMU noises are the simulated part's with a factor 4 of margin, not PX4's defaults
    # (0.015, 0.35: for vibration on a small multirotor). SIM_GYR_RND / SIM_ACC_RND are 0.005
    # rad/s and 0.05 m/s^2 per 400 Hz sample, 0.0025 and 0.025 as the mean over one 10 ms
    # filter step (a BMI-160's 0.007 deg/s/sqrt(Hz) and 180 ug/sqrt(Hz) give 0.0012 and
    # 0.018, navigation.md §1.2). PX4's values tell the filter that the inertial path is 6 and
    # 14 times worse than it is, so it follows the odometry's 3 cm/s noise and the rangefinder's
    # tilt reading: 0.3 deg of tilt error, 13 mm/s of velocity error on the S2 figure eight,
    # which the controller flies (docs/gain_design.md, "Flying on the estimator"). Margins of
    # 1, 2 and 4 fly within 0.7 mm of each other; 4 covers the IMU's turn-on biases and walks
    # (SIM_ACC_BIAS, SIM_GYR_BIAS), the first-order coning and sculling within a step and
    # vibration the simulator does not model.
    gyro_noise_rad_s: float = param(
        0.01,
        name="EKF2_GYR_NOISE",
        minimum=0.0001,
        maximum=0.1,
        unit="rad/s",
        description="gyro noise for covariance prediction (4 x SIM_GYR_RND's 10 ms mean)",
    )
    accel_noise_mps2: float = param(
        0.1,
        name="EKF2_ACC_NOISE",
        minimum=0.01,
        maximum=1.0,
        unit="m/s^2",
        description=(
            "accelerometer noise for covariance prediction (4 x SIM_ACC_RND's 10 ms mean;"
            " PX4's 0.35 is 20 x a BMI-160's 0.018 m/s^2 at 100 Hz, for vibration)"
        ),
    )
    gyro_bias_noise: float = param(
        0.001,
        name="EKF2_GYR_B_NOISE",
        minimum=0.0,
        maximum=0.01,
        unit="rad/s^2",
        description="gyro bias process noise (PX4 default, params_gyro_bias.yaml)",
    )
    accel_bias_noise: float = param(
        0.003,
        name="EKF2_ACC_B_NOISE",
        minimum=0.0,
        maximum=0.01,
        unit="m/s^3",
        description="accelerometer bias process noise (PX4 default, params_accel_bias.yaml)",
    )
    gyro_bias_init_rad_s: float = param(
        0.1,
        name="EKF2_GBIAS_INIT",
        minimum=0.0,
        maximum=0.2,
        unit="rad/s",
        description="1-sigma gyro bias at switch-on (PX4 default)",
    )
    accel_bias_init_mps2: float = param(
        0.2,
        name="EKF2_ABIAS_INIT",
        minimum=0.0,
        maximum=0.5,
        unit="m/s^2",
        description="1-sigma accelerometer bias at switch-on (PX4 default)",
    )
    gyro_bias_limit_rad_s: float = param(
        0.15,
        name="EKF2_GYR_B_LIM",
        minimum=0.0,
        maximum=0.4,
        unit="rad/s",
        description="gyro bias state clamp (PX4 default)",
    )
    accel_bias_limit_mps2: float = param(
        0.4,
        name="EKF2_ABL_LIM",
        minimum=0.0,
        maximum=0.8,
        unit="m/s^2",
        description="accelerometer bias state clamp (PX4 default)",
    )
    tilt_init_rad: float = param(
        0.1,
        name="EKF2_ANGERR_INIT",
        minimum=0.0,
        maximum=0.5,
        unit="rad",
        description="1-sigma tilt after alignment (PX4 default)",
    )
    # the LIDAR-Lite v3's +-2.5 cm (navigation.md §1), the simulator's SIM_RNG_NOISE; PX4's
    # defaults (0.1 m + 5 % of the range) are for cheaper sensors and, 0.3 m at 4 m, let the
    # odometry's height drift pull the estimate 10-15 cm off the ground
    range_noise_m: float = param(
        0.025,
        name="EKF2_RNG_NOISE",
        minimum=0.01,
        maximum=1.0,
        unit="m",
        description="rangefinder noise, base (LIDAR-Lite v3; range noise = base + SFE x range)",
    )
    range_noise_scale: float = param(
        0.0,
        name="EKF2_RNG_SFE",
        minimum=0.0,
        maximum=0.2,
        unit="m/m",
        description="rangefinder noise growth with range (LIDAR-Lite v3: none within 40 m)",
    )
    range_delay_ms: float = param(
        5.0,
        name="EKF2_RNG_DELAY",
        minimum=0.0,
        maximum=300.0,
        unit="ms",
        description=(
            "range delay: subtracted from a sample's stamp when it is the arrival time, not"
            " the capture time (PX4 default 5)"
        ),
    )
    range_gate_sd: float = param(
        5.0,
        name="EKF2_RNG_GATE",
        minimum=1.0,
        maximum=10.0,
        unit="SD",
        description="range innovation gate (PX4 default)",
    )
    # the odometry's white noise, SIM_VIO_POS / SIM_VIO_VEL (navigation.md §6.2); its drift
    # is the EKF2_EV_PRW / EKF2_EV_YRW states'. PX4's 0.1 m and 0.1 m/s are for a generic
    # external vision system. The velocity's 3 cm/s gets a margin to 5 cm/s: the fix is also
    # turned by the heading drift (1.5 cm/s at 1.5 m/s and 10 mrad), which the filter models
    # only through its heading state, and at 3 cm/s the reported position accuracy covered the
    # true error 80 % of the time on a flight with the IMU's turn-on biases (seed 11 of
    # tests/unit/estimation/test_estimator_flight.py), not 95 %. The position's 2 cm gets a
    # margin to 3 cm for a capture stamp off by a frame (Ingenuity's flight 6: 33 ms, 13 cm at
    # 4 m/s), which at 2 cm the 5-sigma gate refuses, so that the vehicle gave up its vision
    # over a slip it can fly through; 4 cm and more inflate the filter's accuracy past its
    # error (93-95 % coverage on seed 11), and the control error is the same (6.9 mm, S2)
    vision_pos_noise_m: float = param(
        0.03,
        name="EKF2_EVP_NOISE",
        minimum=0.01,
        maximum=10.0,
        unit="m",
        description="vision position noise (SIM_VIO_POS and a frame of stamp error; the"
        " message's variance above it, mode 0)",
    )
    vision_vel_noise_mps: float = param(
        0.05,
        name="EKF2_EVV_NOISE",
        minimum=0.01,
        maximum=2.0,
        unit="m/s",
        description="vision velocity noise (SIM_VIO_VEL, margin; message variance above, mode 0)",
    )
    vision_yaw_noise_rad: float = param(
        0.1,
        name="EKF2_EVA_NOISE",
        minimum=0.01,
        maximum=1.0,
        unit="rad",
        description="vision yaw noise floor (PX4 default; message variance used above it)",
    )
    vision_delay_ms: float = param(
        0.0,
        name="EKF2_EV_DELAY",
        minimum=0.0,
        maximum=300.0,
        unit="ms",
        description=(
            "vision delay, subtracted from an arrival-time stamp (PX4 default 0: ODOMETRY's"
            " time_usec is the image capture time here, so nothing is subtracted from it)"
        ),
    )
    vision_noise_mode: float = param(
        1.0,
        name="EKF2_EV_NOISE_MD",
        minimum=0.0,
        maximum=1.0,
        unit="",
        description=(
            "vision noise: 0 the message's variance floored by EKF2_EVP/EVV/EVA_NOISE, 1 the"
            " parameters only (PX4's row, default 0 there; 1 here because the odometry's message"
            " variance includes the drift grown since its first fix, which EKF2_EV_PRW and"
            " EKF2_EV_YRW model as states: counting it as white noise too would count it twice)"
        ),
        integer=True,
    )
    vision_pos_walk: float = param(
        0.01,
        name="EKF2_EV_PRW",
        minimum=0.0,
        maximum=1.0,
        unit="m/sqrt(s)",
        description=(
            "random walk density of the odometry frame's position offset per axis, the drift"
            " state's process noise (no PX4 row; default SIM_VIO_PRW's, sim_bridge/sim_params.py:"
            " the simulated MAVeN-like drift, navigation.md 1.3 and 6.2)"
        ),
    )
    vision_yaw_walk: float = param(
        0.0011,
        name="EKF2_EV_YRW",
        minimum=0.0,
        maximum=0.1,
        unit="rad/sqrt(s)",
        description=(
            "random walk density of the odometry frame's heading offset, the drift state's"
            " process noise (no PX4 row; default SIM_VIO_YRW's, 0.5 deg/sqrt(min),"
            " sim_bridge/sim_params.py and navigation.md 6.2)"
        ),
    )
    vision_timeout_s: float = param(
        0.5,
        name="EKF2_EV_TOUT",
        minimum=0.05,
        maximum=10.0,
        unit="s",
        description=(
            "no vision fused for this long: vision lost, and in the air dead reckoning (PX4's"
            " EKF2_NOAID_TOUT is 5 s for GNSS at 5-10 Hz; 0.5 s is 15 frames of a 30 Hz VIO:"
            " a few dropped frames do not trip it, and a dead-reckoned 0.05 m/s velocity error"
            " has moved the position by only 2.5 cm when the failsafe hears of it)"
        ),
    )
    vision_reject_s: float = param(
        0.3,
        name="EKF2_EV_REJ_T",
        minimum=0.03,
        maximum=10.0,
        unit="s",
        description=(
            "vision fixes rejected (innovation gate, or older than the fusion horizon) one after"
            " another for this long: vision rejected, the camera and the IMU out of sync (no"
            " PX4 row; 9 frames at 30 Hz, so one outlier or a dropped frame does not trip it)"
        ),
    )
    imu_timeout_s: float = param(
        0.05,
        name="EKF2_IMU_TOUT",
        minimum=0.005,
        maximum=1.0,
        unit="s",
        description=(
            "no valid IMU sample for this long, or in the air the same sample repeated for this"
            " long (a noisy MEMS part never repeats): IMU lost (no PX4 row; 20 samples at"
            " 400 Hz, a quarter of the fusion horizon)"
        ),
    )
    vision_pos_gate_sd: float = param(
        5.0,
        name="EKF2_EVP_GATE",
        minimum=1.0,
        maximum=10.0,
        unit="SD",
        description="vision position innovation gate (PX4 default)",
    )
    vision_vel_gate_sd: float = param(
        3.0,
        name="EKF2_EVV_GATE",
        minimum=1.0,
        maximum=10.0,
        unit="SD",
        description="vision velocity innovation gate (PX4 default)",
    )
    heading_gate_sd: float = param(
        2.6,
        name="EKF2_HDG_GATE",
        minimum=1.0,
        maximum=10.0,
        unit="SD",
        description="heading (vision yaw) innovation gate (PX4 default)",
    )
    # height from the rangefinder only (as PX4's EKF2_HGT_REF = range, and as Ingenuity flew):
    # the odometry's height drifts without bound, the range does not
    vision_control: float = param(
        13.0,
        name="EKF2_EV_CTRL",
        minimum=0.0,
        maximum=15.0,
        unit="bitmask",
        description=(
            "vision aiding: bit 0 horizontal pos, 1 vertical pos, 2 velocity, 3 yaw (PX4's"
            " layout; PX4's default 0 has vision off, here it is the main aid, height from range)"
        ),
        integer=True,
    )
    predict_us: float = param(
        10000.0,
        name="EKF2_PREDICT_US",
        minimum=1000.0,
        maximum=20000.0,
        unit="us",
        description=(
            "covariance prediction period: IMU samples are summed into delta angles and"
            " velocities over it (PX4 default, 100 Hz)"
        ),
        integer=True,
    )
    tau_vel_s: float = param(
        0.25,
        name="EKF2_TAU_VEL",
        minimum=0.01,
        maximum=1.0,
        unit="s",
        description="output predictor velocity time constant (PX4 default)",
    )
    # The output's position correction moves it by the filter's position error / EKF2_TAU_POS
    # per second; the output reports that rate in its velocity (output_predictor), and the
    # slower correction still flies better: on the default S2 mission the control error is
    # 5.8 mm at 0.25 s (PX4's default) and 4.8 mm at 1 s (without the rate in the velocity,
    # 10.1 and 6.9 mm on the S2 figure eight). The price is that the output takes 1 s to
    # follow a position correction
    tau_pos_s: float = param(
        1.0,
        name="EKF2_TAU_POS",
        minimum=0.1,
        maximum=1.0,
        unit="s",
        description="output predictor position time constant (PX4's is 0.25; see the source)",
    )
    delay_max_ms: float = param(
        200.0,
        name="EKF2_DELAY_MAX",
        minimum=0.0,
        maximum=1000.0,
        unit="ms",
        description="lag of the fusion horizon behind the IMU (PX4 default; >= every delay)",
    )
    align_time_s: float = param(
        1.0,
        name="EKF2_ALIGN_T",
        minimum=0.05,
        maximum=30.0,
        unit="s",
        description="accelerometer averaging window for levelling on the ground (no PX4 row)",
    )
    align_accel_tol_mps2: float = param(
        0.2,
        name="EKF2_ALIGN_ATOL",
        minimum=0.01,
        maximum=2.0,
        unit="m/s^2",
        description=(
            "largest spread of |specific force| about gravity in the window for the vehicle"
            " to count as still (no PX4 row)"
        ),
    )
    zero_vel_noise_mps: float = param(
        0.05,
        name="EKF2_ZVEL_NOISE",
        minimum=0.001,
        maximum=1.0,
        unit="m/s",
        description=(
            "noise of the zero-velocity and pad-position fusion on the ground before the"
            " first range or vision fix, which lets the biases settle (no PX4 row)"
        ),
    )
    buffer_len: float = param(
        64.0,
        name="EKF2_OBS_BUF",
        minimum=4.0,
        maximum=1024.0,
        unit="samples",
        description="measurements waiting per sensor for the fusion horizon (no PX4 row)",
        integer=True,
    )

    @property
    def delay_max_usec(self) -> int:
        return round(self.delay_max_ms * 1000.0)
