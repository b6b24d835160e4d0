"""The in-process runner: plant, gusts, navigation and controller stepped in one loop.

No MAVLink and no sockets: the same pure cores the SITL processes run, wired directly, for
fast tuning runs and sweeps. Simulated time is the only clock the flight code sees; the wall
clock is read here, at the edge, only to report speed.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fcu.control.control_types import Controller, ControlOutput
from fcu.control.controllers import make_controller
from fcu.control.flat_controller import FlatController
from fcu.control.flat_gains import FlatGains, estimator_navigation_gains
from fcu.control.loop import LoopOutput
from fcu.control.mixer import mix
from fcu.control.pid import PidGains
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.onboard import NAV_SOURCES
from fcu.guidance.reference import FlatReference, Trajectory
from fcu.telemetry.flight_log import FlightLog
from sim_bridge.common.frames import rates_frd_to_flu
from sim_bridge.common.rigid_body import body_rates_flu_to_euler_rates
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.common.tracking_metrics import TrackingAccumulator
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.environment.gusts import GustModel, WindSample
from sim_bridge.plant.actuators import ActuatorCommands, clamp_commands
from sim_bridge.plant.dynamics import CoaxialPlant, trimmed_hover
from sim_bridge.plant.vehicle import VehicleParams, model_error_plant
from sim_bridge.sensors.imu import Imu
from sim_bridge.sensors.measurement_noise import (
    MeasurementNoise,
    MeasurementNoiseParams,
    latency_steps,
)
from sim_bridge.sensors.navigation import ROBUST_BANDWIDTH_RAD_S, NavigationError
from sim_bridge.sim_core import USEC_PER_S
from sim_bridge.sim_params import SimParams
from sim_bridge.wire.truth_record import TruthSample
from sitl.onboard_navigation import InProcessNavigation

# The robustness case of CONTROL.md §9.
ROBUST_ACTUATOR_LAG_S = 0.020
ROBUST_ROTATIONAL_DAMPING_SCALE = 1.5


@dataclass(frozen=True, slots=True)
class SimulationConfig:
    controller: str
    trajectory: Trajectory
    gust_profile: GustProfile
    gust_profile_name: str
    duration_s: float = 60.0
    rate_hz: float = 400.0
    seed: int = 0
    robust: bool = False
    # model errors of a Monte Carlo draw (``mars-sitl sweep``); the defaults are the nominal
    # plant and ideal navigation, and leave the flight unchanged bit for bit
    mass_scale: float = 1.0  # true mass / nominal mass (the controller keeps the nominal)
    damping_scale: float = 1.0  # true / nominal roll, pitch and yaw rate damping
    nav_sigma_m: float = 0.0  # smooth navigation error per axis (not with ``robust``)
    # measurement noise of the fix on top of the navigation error
    # (sim_bridge.sensors.measurement_noise); the defaults are an instant, noise-free fix every
    # step and leave the flight unchanged bit for bit
    nav_pos_noise_sigma_m: float = 0.0  # white position noise per axis and fix
    nav_vel_noise_sigma_mps: float = 0.0  # white velocity noise per axis and fix
    nav_fix_rate_hz: float | None = None  # fixes per second, held between; None: every step
    nav_latency_s: float = 0.0  # the fix is of the state this long ago (whole steps)
    # the IMU's white noise (sim_bridge.sensors.imu, at the simulator's SIM_ACC_RND and
    # SIM_GYR_RND defaults) on the accelerometer the aided observers read and on the rates
    imu_noise: bool = False
    # the flat controllers' gains; None: the FlatGains defaults
    flat_gains: FlatGains | None = None
    pid_gains: PidGains | None = None  # the PID's gains; None: those of its name
    # the true plant's u2..u4 lag (s) instead of the nominal (or the robust case's 20 ms);
    # None leaves it as it is
    actuator_lag_s: float | None = None
    # what the controller flies on: "ideal" (the navigation solution above: truth plus the
    # error and noise fields) or "ekf" (the FCU's estimator on the simulator's IMU,
    # rangefinder and visual odometry of ``sensors``, sitl.onboard_navigation)
    nav: str = "ideal"
    sensors: SimParams | None = None  # the SIM_* sensor rows for "ekf"; None: the defaults

    def __post_init__(self) -> None:
        if self.nav not in NAV_SOURCES:
            raise ValueError(f"nav must be one of {NAV_SOURCES}, got {self.nav!r}")
        noise_fields = (self.nav_sigma_m, self.nav_pos_noise_sigma_m, self.nav_vel_noise_sigma_mps)
        if self.nav == "ekf" and (self.robust or any(noise_fields) or self.nav_fix_rate_hz):
            raise ValueError("the navigation error fields are the ideal path's: not with ekf")
        if self.robust and self.nav_sigma_m != 0.0:
            raise ValueError("nav_sigma_m cannot be combined with the robust case's own error")
        for name in ("mass_scale", "damping_scale", "nav_sigma_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if self.mass_scale == 0.0:
            raise ValueError("mass_scale must be > 0")
        lag = self.actuator_lag_s
        if lag is not None and not (math.isfinite(lag) and lag >= 0.0):
            raise ValueError(f"actuator_lag_s must be finite and >= 0, got {lag}")
        self.measurement_noise()  # validates the noise fields
        if self.nav_latency_s > 0.0 and self.rate_hz > 0.0:
            latency_steps(self.nav_latency_s, 1.0 / self.rate_hz)  # whole steps or ValueError

    def measurement_noise(self) -> MeasurementNoiseParams:
        """The measurement-noise settings of the ``nav_*_noise`` / ``nav_fix`` fields."""
        return MeasurementNoiseParams(
            pos_sigma_m=self.nav_pos_noise_sigma_m,
            vel_sigma_mps=self.nav_vel_noise_sigma_mps,
            update_rate_hz=self.nav_fix_rate_hz,
            latency_s=self.nav_latency_s,
        )


@dataclass(frozen=True, slots=True)
class SimulationReport:
    """The figures of one flight; ``to_json`` gives the report file's keys."""

    controller: str
    rmse_m: float
    rmse_xy_m: float
    rmse_z_m: float
    max_error_m: float
    disturbance_estimate_rel_rmse: float | None
    disturbance_estimate_rel_rmse_z: float | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    controller_us_per_step: float
    seed: int
    gust_profile: str
    robust: bool
    rate_hz: float
    steps: int
    diverged: bool
    saturated_steps: int
    actuator_activity_rad_s2: float
    nav: str = "ideal"
    # the navigation the controller flew on against the truth (nav_rmse_m) and the reference
    # against it (control_rmse_m); rmse_m is the truth against the reference
    nav_rmse_m: float = math.nan
    control_rmse_m: float = math.nan

    def to_json(self) -> dict[str, object]:
        """The report as JSON-ready values; a non-finite figure (a diverged flight) is null."""
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in dataclasses.asdict(self).items()
        }


def robust_plant(vehicle: VehicleParams) -> VehicleParams:
    """The plant of the robustness case: 20 ms lag on u2..u4 and +50 % rotational damping."""
    s = ROBUST_ROTATIONAL_DAMPING_SCALE
    return dataclasses.replace(
        vehicle,
        actuator_lag_s=ROBUST_ACTUATOR_LAG_S,
        damping_roll_per_s=vehicle.damping_roll_per_s * s,
        damping_pitch_per_s=vehicle.damping_pitch_per_s * s,
        damping_yaw_per_s=vehicle.damping_yaw_per_s * s,
    )


def with_gyro_rates(nav: VehicleState, gyro_frd_rad_s: Vec3) -> VehicleState:
    """``nav`` with its Euler rates from the gyro's body rates (what the FCU's rates are)."""
    rates = body_rates_flu_to_euler_rates(nav.euler_rad, rates_frd_to_flu(gyro_frd_rad_s))
    return VehicleState(nav.time_s, nav.pos_enu_m, nav.vel_enu_mps, nav.euler_rad, rates)


def _navigation(config: SimulationConfig, dt: float, rng: np.random.Generator) -> NavigationError:
    if config.robust:
        return NavigationError.robust_case(dt, rng)
    if config.nav_sigma_m > 0.0:
        return NavigationError(config.nav_sigma_m, ROBUST_BANDWIDTH_RAD_S, 0.0, dt, rng)
    return NavigationError.ideal()


def _record_step(
    flight_log: FlightLog,
    k: int,
    t: float,
    dt: float,
    plant: CoaxialPlant,
    truth: VehicleState,
    wind: WindSample,
    nav: VehicleState,
    ref: FlatReference,
    out: ControlOutput,
    commands: ActuatorCommands,
    controller: Controller,
) -> None:
    time_usec = round(k * dt * USEC_PER_S)
    flight_log.truth(
        time_usec,
        TruthSample(
            step=k,
            flight_time_s=t,
            state=truth,
            rotor_commands=clamp_commands(plant.last_commands),
            wind_enu_mps=wind.vel_enu_mps,
            wind_raw_enu_mps=wind.raw_vel_enu_mps,
            disturbance_acc_enu_mps2=plant.translational_disturbance_mps2(wind.vel_enu_mps),
        ),
    )
    loop_output = LoopOutput(commands, out, any(out.saturated))
    flight_log.step(t, time_usec, nav, ref, loop_output, controller.name, controller)


HOVER_STEP_ALT_M = 3.0


def wind_step_in_hover(
    controller_name: str,
    gains: FlatGains,
    wind_enu_mps: Vec3,
    duration_s: float,
    *,
    rate_hz: float = 400.0,
    plant_params: VehicleParams | None = None,
    pid_gains: PidGains | None = None,
) -> float:
    """The largest horizontal drift (m) when the steady wind ``wind_enu_mps`` hits the vehicle
    hovering level and still at 3 m (the skids' view of a take-off in that wind), flown for
    ``duration_s`` with an ideal IMU and navigation; the controller keeps the nominal model."""
    dt = 1.0 / rate_hz
    nominal = VehicleParams()
    controller = make_controller(controller_name, nominal, dt, gains, pid_gains)
    plant = CoaxialPlant(plant_params or nominal, VehicleState.hover((0.0, 0.0, HOVER_STEP_ALT_M)))
    ref = FlatReference.hold((0.0, 0.0, HOVER_STEP_ALT_M), 0.0)
    worst = 0.0
    for k in range(round(duration_s * rate_hz)):
        truth = plant.state
        out = controller.update(k * dt, truth, ref, plant.accelerometer_frd_mps2())
        drift = math.hypot(truth.pos_enu_m[0], truth.pos_enu_m[1])
        if not math.isfinite(drift):
            return math.inf
        worst = max(worst, drift)
        commands = mix(out.inputs, truth.euler_rad, truth.euler_rate_rad_s, nominal).commands
        try:
            plant.step(commands, wind_enu_mps, dt)
        except (ValueError, OverflowError):  # a tumbling vehicle's angles ran to infinity
            return math.inf
    return worst


def simulate(
    config: SimulationConfig,
    flight_log: FlightLog | None = None,
    on_step: Callable[[VehicleState, ActuatorCommands], None] | None = None,
) -> SimulationReport:
    """Fly ``config.trajectory`` for ``config.duration_s`` and report the tracking figures.

    With ``flight_log`` every step's reference, controller internals, truth and gust are
    recorded (the topics of the SITL's log, without the MAVLink ones). ``on_step(truth,
    commands)`` sees every step's true state and the commands applied over it.
    """
    dt = 1.0 / config.rate_hz
    steps = round(config.duration_s * config.rate_hz)
    nominal = VehicleParams()
    plant_params = robust_plant(nominal) if config.robust else nominal
    plant_params = model_error_plant(plant_params, config.mass_scale, config.damping_scale)
    if config.actuator_lag_s is not None:
        plant_params = dataclasses.replace(plant_params, actuator_lag_s=config.actuator_lag_s)
    # on the estimator the flat controllers fly its profile, unless the config names gains
    gains = config.flat_gains or (
        estimator_navigation_gains(FlatGains()) if config.nav == "ekf" else FlatGains()
    )
    # a third child leaves the first two as they were: flights without the noise are unchanged
    # (spawn(n) begins with the children of spawn(4): the ekf path's sensors leave them as
    # they were)
    children = np.random.default_rng(config.seed).spawn(7)
    rng_gusts, rng_nav, rng_fix, rng_imu = children[:4]
    controller = make_controller(config.controller, nominal, dt, gains, config.pid_gains)
    if flight_log is not None and hasattr(controller, "tracing"):
        controller.tracing = True
    ref0 = config.trajectory.reference_at(0.0)
    gusts = GustModel(config.gust_profile, dt, rng_gusts)
    # the flight starts in trimmed hover at p_r(0) in the wind of t = 0 (CONTROL.md §9)
    wind0 = gusts.wind_at(0.0, ref0.pos_enu_m).vel_enu_mps
    plant = CoaxialPlant(
        plant_params, trimmed_hover(plant_params, ref0.pos_enu_m, ref0.yaw_rad, wind0)
    )
    navigation = _navigation(config, dt, rng_nav)
    fix_noise = MeasurementNoise(config.measurement_noise(), dt, rng_fix)
    noisy_fix = not fix_noise.is_identity
    imu = Imu(
        SimParams() if config.imu_noise else SimParams(accel_noise_mps2=0.0, gyro_noise_rad_s=0.0),
        rng_imu,
        gravity_mps2=plant_params.gravity_mps2,
    )
    reads_imu = isinstance(controller, FlatController) and controller.gains.aided
    onboard = None
    if config.nav == "ekf":
        onboard = InProcessNavigation(
            config.sensors or SimParams(),
            EkfParams(),
            plant_params.gravity_mps2,
            dt,
            (rng_imu, *children[4:]),
            plant.state,
            plant.last_acc_enu_mps2,
        )
    nav_sq = control_sq = 0.0

    tracking = TrackingAccumulator()
    ctrl_s = 0.0
    wall0 = time.perf_counter()
    truth = plant.state
    for k in range(steps):
        t = k * dt
        wind = gusts.wind_at(t, truth.pos_enu_m)
        ref = config.trajectory.reference_at(t)
        accel = None
        if onboard is not None:
            nav = onboard.step(k, truth, plant.last_acc_enu_mps2)
            assert onboard.last_imu is not None
            accel = onboard.onboard.corrected_accel_frd_mps2(onboard.last_imu.accel_frd_mps2)
        else:
            nav = navigation.measure(t, truth)
            if noisy_fix:
                nav = fix_noise.measure(nav)
        if onboard is None and (reads_imu or config.imu_noise):
            sample = imu.measure(truth, plant.last_acc_enu_mps2, round(k * dt * USEC_PER_S))
            accel = sample.accel_frd_mps2
            if config.imu_noise:
                nav = with_gyro_rates(nav, sample.gyro_frd_rad_s)
        c0 = time.perf_counter()
        out = controller.update(t, nav, ref, accel)
        ctrl_s += time.perf_counter() - c0
        commands = mix(out.inputs, nav.euler_rad, nav.euler_rate_rad_s, nominal).commands

        if not tracking.add_error(truth.pos_enu_m, ref.pos_enu_m):
            break
        nav_sq += _squared_distance(nav.pos_enu_m, truth.pos_enu_m)
        control_sq += _squared_distance(nav.pos_enu_m, ref.pos_enu_m)
        if out.disturbance_acc_enu_mps2 is not None:
            tracking.add_disturbance(
                out.disturbance_acc_enu_mps2,
                plant.translational_disturbance_mps2(wind.vel_enu_mps),
            )
        tracking.add_controls(any(out.saturated), out.inputs.u2_rad_s2, out.inputs.u3_rad_s2)
        if flight_log is not None:
            _record_step(
                flight_log, k, t, dt, plant, truth, wind, nav, ref, out, commands, controller
            )
        if on_step is not None:
            on_step(truth, commands)
        try:
            truth = plant.step(commands, wind.vel_enu_mps, dt)
        except (ValueError, OverflowError):  # a tumbling vehicle's angles ran to infinity
            tracking.add_error((math.nan, math.nan, math.nan), ref.pos_enu_m)
            break
    wall = time.perf_counter() - wall0

    figures = tracking.figures()
    done = figures.steps
    return SimulationReport(
        controller=config.controller,
        rmse_m=figures.rmse_m,
        rmse_xy_m=figures.rmse_xy_m,
        rmse_z_m=figures.rmse_z_m,
        max_error_m=figures.max_error_m,
        disturbance_estimate_rel_rmse=figures.disturbance_estimate_rel_rmse,
        disturbance_estimate_rel_rmse_z=figures.disturbance_estimate_rel_rmse_z,
        sim_time_s=done * dt,
        wall_time_s=wall,
        real_time_factor=done * dt / wall if wall > 0 else math.inf,
        controller_us_per_step=1e6 * ctrl_s / max(done, 1),
        seed=config.seed,
        gust_profile=config.gust_profile_name,
        robust=config.robust,
        rate_hz=config.rate_hz,
        steps=done,
        diverged=figures.diverged,
        saturated_steps=figures.saturated_steps,
        actuator_activity_rad_s2=figures.actuator_activity_rad_s2,
        nav=config.nav,
        nav_rmse_m=math.sqrt(nav_sq / done) if done else math.nan,
        control_rmse_m=math.sqrt(control_sq / done) if done else math.nan,
    )


def _squared_distance(a: Vec3, b: Vec3) -> float:
    return (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2
