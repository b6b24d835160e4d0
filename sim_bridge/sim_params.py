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
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.common.params import param

WIND_SPEED_PARAM = "SIM_WIND_SPD"
WIND_FROM_PARAM = "SIM_WIND_DIR"
WIND_TURBULENCE_PARAM = "SIM_WIND_TURB"
WIND_PARAMS = (WIND_SPEED_PARAM, WIND_FROM_PARAM, WIND_TURBULENCE_PARAM)
SEED_PARAM = "SIM_SEED"
SEED_MAX = 2**31 - 1  # INT32 on the wire (MAV_PARAM_TYPE_INT32)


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
        name="SIM_NAV_SIGMA",
        minimum=0.0,
        maximum=1.0,
        unit="m",
        description="navigation error: std of the smooth position error per axis (0 = none)",
    )
    nav_bandwidth_rad_s: float = param(
        2.0,
        name="SIM_NAV_BW",
        minimum=0.01,
        maximum=100.0,
        unit="rad/s",
        description="navigation error: corner of the 3rd-order forming filter",
    )
    nav_white_m: float = param(
        0.0,
        name="SIM_NAV_WHITE",
        minimum=0.0,
        maximum=1.0,
        unit="m",
        description="navigation error: std of the white position error per axis (0 = none)",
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
