"""Simulator parameters: sensor noise, navigation error, stall timeout, simple wind and seed.

One parameter table (see :mod:`sim_bridge.common.params`), read and written by name through the
MAVLink parameter protocol of the simulator component.

The simple wind settings (``SIM_WIND_SPD``, ``SIM_WIND_DIR``, ``SIM_WIND_TURB``, as in
ArduPilot's SITL) act when one of them is *set*: the active gust profile is then replaced by the
steady profile the three describe
(:func:`sim_bridge.environment.gust_profile.steady_wind_profile`). At
start the ``--gusts`` profile flies whatever they say, and a later FTP upload replaces them
again, so they describe the wind only since they were last set.

``SIM_SEED`` starts at the ``--seed`` the simulator was launched with; setting it before
lift-off restarts every generator as a run launched with that seed (refused in flight).

The true plant's model errors (``SIM_MASS_SCL``, ``SIM_DAMP_SCL``: mass and roll/pitch/yaw rate
damping over the nominal model the FCU flies on) and the navigation error (``SIM_NAV_*``) are
*ground* parameters like the seed: set before lift-off (or at start, ``python -m sim_bridge
--param NAME=VALUE``) they give the flight of a run launched with them; in flight they are
refused, so a flight is one experiment from lift-off to touchdown. So are the IMU's bias
model and the rangefinder and visual odometry (``SENSOR_PARAMS``): their defaults come from the
figures of ../shared/reference/navigation.md (Garmin LIDAR-Lite v3, the 30 Hz camera feeding
MAVeN, the derived budget of its §6.2), and the IMU's bias rows default to 0 so that flights
without them keep their IMU samples bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from sim_bridge.common.params import param

WIND_SPEED_PARAM = "SIM_WIND_SPD"
WIND_FROM_PARAM = "SIM_WIND_DIR"
WIND_TURBULENCE_PARAM = "SIM_WIND_TURB"
WIND_PARAMS = (WIND_SPEED_PARAM, WIND_FROM_PARAM, WIND_TURBULENCE_PARAM)
SEED_PARAM = "SIM_SEED"
SEED_MAX = 2**31 - 1  # INT32 on the wire (MAV_PARAM_TYPE_INT32)
NAV_SIGMA_PARAM = "SIM_NAV_SIGMA"
NAV_BANDWIDTH_PARAM = "SIM_NAV_BW"
NAV_WHITE_PARAM = "SIM_NAV_WHITE"
NAV_PARAMS = (NAV_SIGMA_PARAM, NAV_BANDWIDTH_PARAM, NAV_WHITE_PARAM)
MASS_SCALE_PARAM = "SIM_MASS_SCL"
DAMPING_SCALE_PARAM = "SIM_DAMP_SCL"
PLANT_PARAMS = (MASS_SCALE_PARAM, DAMPING_SCALE_PARAM)
# the IMU's bias model and the rangefinder and visual odometry (SIM_RNG_*, SIM_VIO_*): each
# sensor keeps state (a bias, a drift, samples in flight through its latency), so a flight is
# flown with one set of them
SENSOR_PARAMS = (
    "SIM_ACC_BIAS",
    "SIM_ACC_BRW",
    "SIM_GYR_BIAS",
    "SIM_GYR_BRW",
    "SIM_RNG_NOISE",
    "SIM_RNG_MIN",
    "SIM_RNG_MAX",
    "SIM_RNG_RATE",
    "SIM_RNG_DELAY",
    "SIM_VIO_RATE",
    "SIM_VIO_DELAY",
    "SIM_VIO_POS",
    "SIM_VIO_VEL",
    "SIM_VIO_PRW",
    "SIM_VIO_YRW",
    "SIM_VIO_MIN_AGL",
    "SIM_VIO_DROP",
    "SIM_VIO_SLIP_T",
    "SIM_VIO_DSYNC_T",
    "SIM_VIO_DSYNC_MS",
    "SIM_VIO_DSYNC_RT",
)
# what a flight is flown with from lift-off to touchdown: refused in flight
GROUND_ONLY_PARAMS = (SEED_PARAM, *PLANT_PARAMS, *NAV_PARAMS, *SENSOR_PARAMS)


@dataclass(frozen=True, slots=True)
class SimParams:
    """What the simulator adds to the truth it sends, and how long it waits for the FCU."""

    accel_noise_mps2: float = param(
        0.05,
        name="SIM_ACC_RND",
        minimum=0.0,
        maximum=5.0,
        unit="m/s^2",
        description=(
            "accelerometer white noise std per sample and axis (order of the ADIS16448 model"
            " of PX4's Gazebo IMU, 0.004 m/s^2/sqrt(Hz): 0.06-0.08 at 250-400 Hz)"
        ),
    )
    gyro_noise_rad_s: float = param(
        0.005,
        name="SIM_GYR_RND",
        minimum=0.0,
        maximum=0.5,
        unit="rad/s",
        description=(
            "gyro white noise std per sample and axis (ADIS16448 model, 3.4e-4 rad/s/sqrt(Hz):"
            " 0.005-0.007 at 250-400 Hz)"
        ),
    )
    nav_sigma_m: float = param(
        0.0,
        name=NAV_SIGMA_PARAM,
        minimum=0.0,
        maximum=1.0,
        unit="m",
        description=(
            "navigation error: std of the smooth position error per axis (0 = none); before"
            " lift-off only"
        ),
    )
    nav_bandwidth_rad_s: float = param(
        2.0,
        name=NAV_BANDWIDTH_PARAM,
        minimum=0.01,
        maximum=100.0,
        unit="rad/s",
        description=(
            "navigation error: corner of the 3rd-order forming filter; before lift-off only"
        ),
    )
    nav_white_m: float = param(
        0.0,
        name=NAV_WHITE_PARAM,
        minimum=0.0,
        maximum=1.0,
        unit="m",
        description=(
            "navigation error: std of the white position error per axis and step (0 = none);"
            " before lift-off only"
        ),
    )
    stall_timeout_ms: float = param(
        1000.0,
        name="SIM_STALL_MS",
        minimum=10.0,
        maximum=60000.0,
        unit="ms",
        description=(
            "wall-clock wait for HIL_ACTUATOR_CONTROLS before a step counts as a stall"
            " (1000 ms as PX4 and its Gazebo plugin)"
        ),
        integer=True,
    )
    wind_speed_mps: float = param(
        0.0,
        name=WIND_SPEED_PARAM,
        minimum=0.0,
        maximum=50.0,
        unit="m/s",
        description=(
            "mean horizontal wind speed; setting any SIM_WIND_* replaces the gust profile by the"
            " steady wind they describe"
        ),
    )
    wind_from_deg: float = param(
        0.0,
        name=WIND_FROM_PARAM,
        minimum=0.0,
        maximum=360.0,
        unit="deg",
        description=(
            "direction the wind blows FROM, clockwise from north (meteorological, as ArduPilot's"
            " SIM_WIND_DIR): 90 = from the east, air moving west"
        ),
    )
    wind_turbulence_mps: float = param(
        0.0,
        name=WIND_TURBULENCE_PARAM,
        minimum=0.0,
        maximum=20.0,
        unit="m/s",
        description=(
            "turbulence std: Dryden sigma_u = sigma_v = SIM_WIND_TURB, sigma_w = half of it"
            " (CONTROL.md 8), scale lengths of 5 m height, V_ref = max(SIM_WIND_SPD, 1 m/s);"
            " 0 = steady"
        ),
    )
    seed: float = param(
        0,
        name=SEED_PARAM,
        minimum=0,
        maximum=SEED_MAX,
        unit="1",
        description=(
            "seed of the gust, navigation-error and IMU-noise generators; starts at --seed; set"
            " before lift-off it restarts them as a run launched with it would (refused in flight)"
        ),
        integer=True,
    )
    mass_scale: float = param(
        1.0,
        name=MASS_SCALE_PARAM,
        minimum=0.5,
        maximum=1.5,
        unit="1",
        description=(
            "true mass over the nominal VEH_MASS the FCU flies on (a model error); before"
            " lift-off only"
        ),
    )
    damping_scale: float = param(
        1.0,
        name=DAMPING_SCALE_PARAM,
        minimum=0.0,
        maximum=5.0,
        unit="1",
        description=(
            "true roll, pitch and yaw rate damping over the nominal VEH_DAMP_* (a model error);"
            " before lift-off only"
        ),
    )

    accel_bias_mps2: float = param(
        0.0,
        name="SIM_ACC_BIAS",
        minimum=0.0,
        maximum=2.0,
        unit="m/s^2",
        description=(
            "std of each accelerometer axis's turn-on bias, drawn once (0 = none; BMI-160 class:"
            " offset +-40 mg typ., 0.39 m/s^2); before lift-off only"
        ),
    )
    accel_bias_walk: float = param(
        0.0,
        name="SIM_ACC_BRW",
        minimum=0.0,
        maximum=0.1,
        unit="m/s^2/sqrt(s)",
        description=(
            "accelerometer bias random walk density per axis, in flight (0 = none; the BMI-160"
            " figures give none, a few 1e-4 is the MEMS class); before lift-off only"
        ),
    )
    gyro_bias_rad_s: float = param(
        0.0,
        name="SIM_GYR_BIAS",
        minimum=0.0,
        maximum=0.2,
        unit="rad/s",
        description=(
            "std of each gyro axis's turn-on bias, drawn once (0 = none; BMI-160 class: zero-rate"
            " offset +-3 deg/s typ., 0.052 rad/s); before lift-off only"
        ),
    )
    gyro_bias_walk: float = param(
        0.0,
        name="SIM_GYR_BRW",
        minimum=0.0,
        maximum=0.01,
        unit="rad/s/sqrt(s)",
        description=(
            "gyro bias random walk density per axis, in flight (0 = none; BMI-160 bias stability"
            " ~6 deg/h, of the order of 1e-5); before lift-off only"
        ),
    )
    range_noise_m: float = param(
        0.025,
        name="SIM_RNG_NOISE",
        minimum=0.0,
        maximum=1.0,
        unit="m",
        description=(
            "rangefinder white noise std (Garmin LIDAR-Lite v3: accuracy +-2.5 cm beyond 1 m,"
            " taken as one sigma); before lift-off only"
        ),
    )
    range_min_m: float = param(
        0.05,
        name="SIM_RNG_MIN",
        minimum=0.0,
        maximum=10.0,
        unit="m",
        description="rangefinder minimum distance (LIDAR-Lite v3: 5 cm); before lift-off only",
    )
    range_max_m: float = param(
        40.0,
        name="SIM_RNG_MAX",
        minimum=1.0,
        maximum=655.0,
        unit="m",
        description=(
            "rangefinder maximum distance, no reading beyond (LIDAR-Lite v3: 40 m); before"
            " lift-off only"
        ),
    )
    range_rate_hz: float = param(
        50.0,
        name="SIM_RNG_RATE",
        minimum=1.0,
        maximum=500.0,
        unit="Hz",
        description=(
            "rangefinder update rate on the step grid (LIDAR-Lite v3 reaches ~500 Hz; 50 Hz as"
            " the issue states); before lift-off only"
        ),
    )
    range_delay_ms: float = param(
        5.0,
        name="SIM_RNG_DELAY",
        minimum=0.0,
        maximum=500.0,
        unit="ms",
        description=(
            "rangefinder latency, rounded to whole steps (5 ms: the EKF2_RNG_DELAY default PX4"
            " assumes); before lift-off only"
        ),
    )
    vio_rate_hz: float = param(
        30.0,
        name="SIM_VIO_RATE",
        minimum=1.0,
        maximum=200.0,
        unit="Hz",
        description=(
            "visual odometry fix rate (Ingenuity's nav camera: 30 images/s in flight, flight-6"
            " post); before lift-off only"
        ),
    )
    vio_delay_ms: float = param(
        50.0,
        name="SIM_VIO_DELAY",
        minimum=0.0,
        maximum=1000.0,
        unit="ms",
        description=(
            "visual odometry latency from image capture to the fix's send time, rounded to whole"
            " steps (derived budget 30-100 ms, navigation.md 6.2); before lift-off only"
        ),
    )
    vio_pos_sigma_m: float = param(
        0.02,
        name="SIM_VIO_POS",
        minimum=0.0,
        maximum=5.0,
        unit="m",
        description=(
            "visual odometry white position noise std per axis and fix (a parameter, not a"
            " published figure: navigation.md 6.2); before lift-off only"
        ),
    )
    vio_vel_sigma_mps: float = param(
        0.03,
        name="SIM_VIO_VEL",
        minimum=0.0,
        maximum=5.0,
        unit="m/s",
        description=(
            "visual odometry white velocity noise std per axis and fix (derived budget 1-5 cm/s,"
            " navigation.md 6.2); before lift-off only"
        ),
    )
    vio_pos_walk: float = param(
        0.01,
        name="SIM_VIO_PRW",
        minimum=0.0,
        maximum=1.0,
        unit="m/sqrt(s)",
        description=(
            "visual odometry position random walk density per axis (drift without bound; the"
            " integral of 3 cm/s white velocity error at 30 Hz is 0.0055); before lift-off only"
        ),
    )
    vio_yaw_walk: float = param(
        0.0011,
        name="SIM_VIO_YRW",
        minimum=0.0,
        maximum=0.1,
        unit="rad/sqrt(s)",
        description=(
            "visual odometry heading random walk density (0.5 deg/sqrt(min), mid of the derived"
            " 0.2-1 deg/min of navigation.md 6.2; MAVeN does not observe yaw); before lift-off only"
        ),
    )
    vio_min_agl_m: float = param(
        1.0,
        name="SIM_VIO_MIN_AGL",
        minimum=0.0,
        maximum=20.0,
        unit="m",
        description=(
            "no visual odometry fix below this height above ground (Ingenuity's nav camera"
            " starts at about 1 m, against dust); before lift-off only"
        ),
    )
    vio_drop: float = param(
        0.0,
        name="SIM_VIO_DROP",
        minimum=0.0,
        maximum=1.0,
        unit="1",
        description=(
            "probability of losing a fix per camera frame over good texture (0 = none; derived"
            " 0-1 %, navigation.md 6.2); poor texture adds to it; before lift-off only"
        ),
    )
    # Ingenuity's two camera-timing incidents (navigation.md 1.4), on the flight clock
    vio_slip_t_s: float = param(
        0.0,
        name="SIM_VIO_SLIP_T",
        minimum=0.0,
        maximum=3600.0,
        unit="s",
        description=(
            "flight 6: the camera frame at this flight time is lost and every later image"
            " carries the timestamp of the frame before it (0 = off); before lift-off only"
        ),
    )
    vio_desync_t_s: float = param(
        0.0,
        name="SIM_VIO_DSYNC_T",
        minimum=0.0,
        maximum=3600.0,
        unit="s",
        description=(
            "flight 53: from this flight time on the camera's stamps are off the IMU's clock by"
            " SIM_VIO_DSYNC_MS + SIM_VIO_DSYNC_RT * (t - SIM_VIO_DSYNC_T) (0 = off); before"
            " lift-off only"
        ),
    )
    vio_desync_ms: float = param(
        0.0,
        name="SIM_VIO_DSYNC_MS",
        minimum=-1000.0,
        maximum=1000.0,
        unit="ms",
        description=(
            "flight 53: the step of the camera's stamp offset at SIM_VIO_DSYNC_T (> 0: stamped"
            " later than captured); before lift-off only"
        ),
    )
    vio_desync_rate: float = param(
        0.0,
        name="SIM_VIO_DSYNC_RT",
        minimum=-100.0,
        maximum=100.0,
        unit="ms/s",
        description=(
            "flight 53: how fast the camera's stamp offset grows after SIM_VIO_DSYNC_T; before"
            " lift-off only"
        ),
    )


def start_values(assignments: Iterable[tuple[str, float]], *, calm_start: bool) -> dict[str, float]:
    """The parameters a run starts with (``--param NAME=VALUE``, each already checked against
    its row), by name.

    ValueError (one sentence naming the parameter) for a name given twice, and for a
    ``SIM_WIND_*`` unless the run starts calm: their steady wind replaces the gust profile,
    which a ``--gusts`` profile would contradict.
    """
    values: dict[str, float] = {}
    for name, value in assignments:
        if name in values:
            raise ValueError(f"{name} is given twice")
        values[name] = value
    wind = [name for name in WIND_PARAMS if name in values]
    if wind and not calm_start:
        raise ValueError(
            f"{wind[0]} replaces the gust profile by a steady wind: it needs --gusts calm"
        )
    return values
