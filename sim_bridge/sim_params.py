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
refused, so a flight is one experiment from lift-off to touchdown.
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
# what a flight is flown with from lift-off to touchdown: refused in flight
GROUND_ONLY_PARAMS = (SEED_PARAM, *PLANT_PARAMS, *NAV_PARAMS)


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
