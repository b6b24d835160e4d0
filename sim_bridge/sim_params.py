"""Simulator parameters: sensor noise, navigation error and the lockstep stall timeout.

One parameter table (see :mod:`sim_bridge.params`), read and written by name through the
MAVLink parameter protocol of the simulator component. The random seed is not a parameter: it
is the ``--seed`` command-line flag, fixed for the whole run.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.params import param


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
