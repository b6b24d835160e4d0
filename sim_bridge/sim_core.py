"""The simulator's step, without I/O: plant, ground, gusts, navigation error and sensors.

The HIL server (:mod:`sim_bridge.hil_server`) calls :meth:`SimCore.observe` to get what it
sends for the current step and :meth:`SimCore.advance` with the FCU's answer. Simulated time
is ``step * dt``; ``time_usec`` of the observation is the FCU's clock (ARCHITECTURE.md "Time").
All randomness comes from one seeded generator, split per source, so the same seed gives the
same flight whatever the wall clock does.

The environment (gust profile, navigation error) runs on the *flight clock*: it starts at the
first step the FCU commands the rotors (lift-off), and stands at t = 0 before. So a profile's
gust at t = 10 s hits 10 s into the flight however long the vehicle waited on the pad for its
ground station, and two runs of the same mission with the same seed fly the same flight even
though a GCS's commands arrive at wall-clock-dependent steps.

:meth:`SimCore.reseed` (SIM_SEED) restarts the generators before lift-off exactly as a core
built with that seed: a flight flown after it is the flight of a run launched with that seed.
The true plant is the nominal vehicle with the model errors of ``SIM_MASS_SCL`` and
``SIM_DAMP_SCL`` (:func:`sim_bridge.plant.vehicle.model_error_plant`); the FCU keeps flying on
the nominal model. Those two, the navigation error (``SIM_NAV_*``) and the seed are ground
settings: :meth:`SimCore.set_params` applies them before lift-off only (the parameter server's
guard, :meth:`SimCore.param_refusal`, refuses them in flight).

The sensors are the IMU (every step), the rangefinder (``SIM_RNG_*``, 50 Hz) and the visual
odometry (``SIM_VIO_*``, 30 Hz, over the ground of a texture profile): each slow sensor's
sample is in the observation of the step it reaches the FCU, None on the other steps. Their
capture grid and their noise run on the flight clock (:mod:`sim_bridge.sensors.sample_schedule`):
the same seed gives the same samples in flight whatever the pad time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.params import param_values, with_params
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.environment.gusts import GustModel, WindSample
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.dynamics import CoaxialPlant
from sim_bridge.plant.vehicle import VehicleParams, model_error_plant
from sim_bridge.sensors.imu import Imu, ImuBias, ImuSample
from sim_bridge.sensors.navigation import NavigationError
from sim_bridge.sensors.rangefinder import Rangefinder, RangefinderParams, RangeSample
from sim_bridge.sensors.texture_profile import TextureProfile
from sim_bridge.sensors.vio import Vio, VioFrame, VioParams, VioSample
from sim_bridge.sim_params import GROUND_ONLY_PARAMS, PLANT_PARAMS, SEED_PARAM, SimParams

USEC_PER_S = 1_000_000
GROUND_ALT_M = 0.0  # the landing site is flat and at home altitude (the ENU origin)
# A crash ends the flight: the vehicle upside down (its up axis below the horizon) or turning
# faster than 30 rad/s (five turns a second; the controllers command under 3 rad/s). The plant's
# Euler angles are singular at 90 deg of pitch: integrated through a roll-over they grow
# without bound (1e50 rad within 0.2 s of the flip), so the wreck is put at rest on the ground
# under where it was and the plant is no longer stepped.
CRASH_RATE_RAD_S = 30.0


def crash_reason(state: VehicleState) -> str | None:
    """Why ``state`` is a crashed vehicle, or None. It runs every simulator step: the flying
    case is three comparisons (a sum is finite only if every term is; NaN fails them all)."""
    roll, pitch, _ = state.euler_rad
    rate = max(map(abs, state.euler_rate_rad_s))
    upright = math.cos(roll) * math.cos(pitch)
    if (
        upright >= 0.0
        and rate <= CRASH_RATE_RAD_S
        and math.isfinite(
            sum(state.pos_enu_m)
            + sum(state.vel_enu_mps)
            + sum(state.euler_rad)
            + sum(state.euler_rate_rad_s)
        )
    ):
        return None
    values = (*state.pos_enu_m, *state.vel_enu_mps, *state.euler_rad, *state.euler_rate_rad_s)
    if not all(map(math.isfinite, values)):
        return "its state is not finite"
    if upright < 0.0:
        return f"rolled over (roll {math.degrees(roll):.0f}, pitch {math.degrees(pitch):.0f} deg)"
    return f"tumbling at {rate:.0f} rad/s"


def in_flight_refusal(name: str) -> str:
    """Why the ground parameter ``name`` is refused in flight: one sentence naming it."""
    return f"{name} can only change before lift-off"


SEED_IN_FLIGHT = in_flight_refusal(SEED_PARAM)


def ground_changes(before: SimParams, after: SimParams) -> tuple[str, ...]:
    """The ground parameters (seed, true plant, navigation error) that differ, in table order."""
    old, new = param_values(before), param_values(after)
    return tuple(name for name in GROUND_ONLY_PARAMS if old[name] != new[name])


@fast_init
@dataclass(frozen=True, slots=True)
class Observation:
    """What the simulator knows at the start of one step."""

    step: int
    time_usec: int
    truth: VehicleState
    nav: VehicleState
    imu: ImuSample
    acc_enu_mps2: Vec3
    wind: WindSample
    range: RangeSample | None = None  # a rangefinder sample arrives at this step
    vio: VioSample | None = None  # a visual odometry fix arrives at this step


def rangefinder_params(sim: SimParams) -> RangefinderParams:
    """The rangefinder of the SIM_RNG_* rows."""
    return RangefinderParams(
        noise_m=sim.range_noise_m,
        min_range_m=sim.range_min_m,
        max_range_m=sim.range_max_m,
        rate_hz=sim.range_rate_hz,
        latency_s=sim.range_delay_ms * 1e-3,
    )


def vio_params(sim: SimParams) -> VioParams:
    """The visual odometry of the SIM_VIO_* rows."""
    return VioParams(
        rate_hz=sim.vio_rate_hz,
        latency_s=sim.vio_delay_ms * 1e-3,
        pos_sigma_m=sim.vio_pos_sigma_m,
        vel_sigma_mps=sim.vio_vel_sigma_mps,
        pos_walk=sim.vio_pos_walk,
        yaw_walk=sim.vio_yaw_walk,
        min_agl_m=sim.vio_min_agl_m,
        drop=sim.vio_drop,
        slip_t_s=sim.vio_slip_t_s,
        desync_t_s=sim.vio_desync_t_s,
        desync_ms=sim.vio_desync_ms,
        desync_rate_ms_per_s=sim.vio_desync_rate,
    )


class SimCore:
    """One simulated vehicle on the ground at ``start_enu_m``, stepped at ``rate_hz``."""

    def __init__(
        self,
        vehicle: VehicleParams,
        sim: SimParams,
        gust_profile: GustProfile,
        rate_hz: float,
        rng: np.random.Generator,
        *,
        start_enu_m: Vec3 = (0.0, 0.0, GROUND_ALT_M),
        start_yaw_rad: float = 0.0,
        texture: TextureProfile | None = None,
    ) -> None:
        self.rate_hz = rate_hz
        self.dt_s = 1.0 / rate_hz
        self.vehicle = vehicle
        self.sim = sim
        self.gust_profile = gust_profile
        self.texture = texture if texture is not None else TextureProfile()
        self.vio_frame = VioFrame(start_yaw_rad)  # the odometry starts aligned on the pad
        self._gust_origin_step: int | None = None  # a profile applied in flight starts here
        self._start_generators(rng)
        self.plant = CoaxialPlant(
            self.true_vehicle,
            VehicleState.hover(start_enu_m, start_yaw_rad),
            ground_alt_m=GROUND_ALT_M,
        )
        self.step = 0
        self.liftoff_step: int | None = None  # origin of the flight clock
        self.crash: str | None = None  # why the flight ended in a crash (the wreck lies still)
        self._observation: Observation | None = None

    def _start_generators(self, rng: np.random.Generator) -> None:
        """Split ``rng`` per source and build the sources that draw from it.

        The first three children are those of the flights before the bias, rangefinder and
        visual odometry existed (``spawn(n)`` starts with the children of ``spawn(3)``), so
        their streams, and the flights, are unchanged."""
        children = rng.spawn(7)
        self._rng_gusts, rng_nav, self._rng_imu, rng_bias = children[:4]
        rng_range, rng_vio, rng_vio_loss = children[4:]
        self.gusts = GustModel(self.gust_profile, self.dt_s, self._rng_gusts)
        sim = self.sim
        self.navigation = NavigationError(
            sim.nav_sigma_m, sim.nav_bandwidth_rad_s, sim.nav_white_m, self.dt_s, rng_nav
        )
        self._imu_bias = ImuBias(sim, self.dt_s, rng_bias)
        self.imu = Imu(
            sim, self._rng_imu, gravity_mps2=self.vehicle.gravity_mps2, bias=self._imu_bias
        )
        self.rangefinder = Rangefinder(
            rangefinder_params(sim), self.dt_s, rng_range, ground_alt_m=GROUND_ALT_M
        )
        self.vio = Vio(
            vio_params(sim),
            self.dt_s,
            rng_vio,
            rng_vio_loss,
            texture=self.texture,
            ground_alt_m=GROUND_ALT_M,
        )

    @property
    def true_vehicle(self) -> VehicleParams:
        """The plant flown: the nominal ``vehicle`` with SIM_MASS_SCL and SIM_DAMP_SCL applied."""
        return model_error_plant(self.vehicle, self.sim.mass_scale, self.sim.damping_scale)

    def set_params(self, sim: SimParams) -> None:
        """New settings (from PARAM_SET).

        Sensor noise changes at once and its stream continues. The ground settings only change
        before lift-off (ValueError in flight; the parameter server's guard refuses them
        first): a new true plant (SIM_MASS_SCL, SIM_DAMP_SCL) replaces the one resting on the
        pad, and a new seed or navigation error (SIM_SEED, SIM_NAV_*) restarts every generator
        from SIM_SEED as :meth:`reseed` does, so the flight is that of a run launched with
        these parameters.
        """
        changed = ground_changes(self.sim, sim)
        if changed and self.liftoff_step is not None:
            raise ValueError(in_flight_refusal(changed[0]))
        self.sim = sim
        if any(name in PLANT_PARAMS for name in changed):
            # at rest before lift-off: the same state, flown from now on by the new plant
            self.plant = CoaxialPlant(
                self.true_vehicle, self.plant.state, ground_alt_m=GROUND_ALT_M
            )
        if any(name not in PLANT_PARAMS for name in changed):
            self._start_generators(np.random.default_rng(int(sim.seed)))
        else:  # the white noise changes, its stream and the bias go on
            self.imu = Imu(
                sim, self._rng_imu, gravity_mps2=self.vehicle.gravity_mps2, bias=self._imu_bias
            )

    def param_refusal(self, name: str, value: float) -> str | None:
        """The parameter server's guard: why setting ``name`` is not allowed now, or None."""
        del value
        if name in GROUND_ONLY_PARAMS and self.liftoff_step is not None:
            return in_flight_refusal(name)
        return None

    def reseed(self, seed: int) -> None:
        """Restart the gust, navigation-error and sensor generators from ``seed``.

        From the next observation on they draw exactly what a core built with
        ``np.random.default_rng(seed)`` (the ``--seed`` of app.py), the current parameters and
        the current gust profile would; this step's observation may already be out. Only
        before lift-off: the flight clock would already run (ValueError in flight).
        """
        if self.liftoff_step is not None:
            raise ValueError(SEED_IN_FLIGHT)
        self.sim = with_params(self.sim, {SEED_PARAM: seed})  # SIM_SEED says what flies
        self._start_generators(np.random.default_rng(seed))

    def set_gust_profile(self, profile: GustProfile) -> None:
        """Fly in ``profile`` from the next step on.

        Before lift-off it simply replaces the bundled one (its clock still starts at lift-off,
        so the flight stays reproducible); in flight its t = 0 is the next step, so its events
        happen that long after the upload. Its turbulence draws continue the gust stream.
        """
        self.gusts = GustModel(profile, self.dt_s, self._rng_gusts)
        self.gust_profile = profile
        # this step's observation (and wind) may already be out: the new profile starts next
        self._gust_origin_step = self.step + 1 if self.liftoff_step is not None else None

    def gust_time_s(self, step: int) -> float:
        """The gust profile's clock: the flight clock, or time since an in-flight upload."""
        if self._gust_origin_step is None:
            return self.flight_time_s(step)
        return max(0, step - self._gust_origin_step) * self.dt_s

    def flight_time_s(self, step: int) -> float:
        """The environment's clock at ``step``: 0 until lift-off, then seconds since."""
        if self.liftoff_step is None:
            return 0.0
        return (step - self.liftoff_step) * self.dt_s

    def time_usec(self, step: int) -> int:
        """The stamp of ``step``: exact integer microseconds, no accumulated rounding."""
        return round(step * USEC_PER_S / self.rate_hz)

    def observe(self) -> Observation:
        """The sensor data of the current step (computed once per step)."""
        if self._observation is not None and self._observation.step == self.step:
            return self._observation
        t_s = self.flight_time_s(self.step)
        time_usec = self.time_usec(self.step)
        truth = self.plant.state
        wind = self.gusts.wind_at(self.gust_time_s(self.step), truth.pos_enu_m)
        acc = self.plant.last_acc_enu_mps2  # of the step that led here (the IMU's last sample)
        flying = self.liftoff_step is not None
        # the grid index of the slow sensors: steps on the pad, flight steps from the first
        # noisy step (the one after the lift-off step) on
        grid = self.step if self.liftoff_step is None else self.step - self.liftoff_step - 1
        obs = Observation(
            step=self.step,
            time_usec=time_usec,
            truth=truth,
            nav=self.navigation.measure(t_s, truth),
            # the IMU's noise runs on the flight clock, as the gusts do: the steps spent on the
            # pad before lift-off depend on the wall clock (how soon the mission starts), so
            # noise drawn there would shift every later draw and the same seed would not give
            # the same flight; the controller that reads the accelerometer flies only from the
            # lift-off on. On the pad the samples are the truth.
            imu=self.imu.measure(truth, acc, time_usec, noisy=flying),
            acc_enu_mps2=acc,
            wind=wind,
            # the slow sensors follow the IMU's rule, and their capture grid restarts at the
            # first step in flight (sensors.sample_schedule): the same seed, the same samples
            range=self.rangefinder.measure(self.step, grid, time_usec, truth, noisy=flying),
            vio=self.vio.measure(self.step, grid, time_usec, truth, noisy=flying),
        )
        self._observation = obs
        return obs

    def advance(self, commands: ActuatorCommands) -> None:
        """Integrate one step with the FCU's ``commands`` (held over the step)."""
        obs = self.observe()
        if self.liftoff_step is None and (
            commands.upper_rotor != 0.0 or commands.lower_rotor != 0.0
        ):
            self.liftoff_step = self.step
        if self.crash is None:
            self.plant.step(commands, obs.wind.vel_enu_mps, self.dt_s)
            reason = crash_reason(self.plant.state)
            if reason is not None:
                self._wreck(reason)
        self.step += 1

    def _wreck(self, reason: str) -> None:
        """The flight ends in a crash: the wreck lies level and still on the ground under the
        last finite position (the FCU then sees a landed vehicle), and ``crash`` says why."""
        state = self.plant.state
        t_s = self.step * self.dt_s
        x, y = (v if math.isfinite(v) else 0.0 for v in state.pos_enu_m[:2])
        yaw = state.euler_rad[2]
        yaw = math.remainder(yaw, math.tau) if math.isfinite(yaw) and abs(yaw) < 1e6 else 0.0
        wreck = VehicleState.hover((x, y, GROUND_ALT_M), yaw, state.time_s)
        self.plant = CoaxialPlant(self.true_vehicle, wreck, ground_alt_m=GROUND_ALT_M)
        self.crash = f"the vehicle crashed at {t_s:.2f} s: {reason}"
