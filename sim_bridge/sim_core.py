"""The simulator's step, without I/O: plant, ground, gusts, navigation error and IMU.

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
"""

from __future__ import annotations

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
from sim_bridge.sensors.imu import Imu, ImuSample
from sim_bridge.sensors.navigation import NavigationError
from sim_bridge.sim_params import GROUND_ONLY_PARAMS, PLANT_PARAMS, SEED_PARAM, SimParams

USEC_PER_S = 1_000_000
GROUND_ALT_M = 0.0  # the landing site is flat and at home altitude (the ENU origin)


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
    ) -> None:
        self.rate_hz = rate_hz
        self.dt_s = 1.0 / rate_hz
        self.vehicle = vehicle
        self.sim = sim
        self.gust_profile = gust_profile
        self._gust_origin_step: int | None = None  # a profile applied in flight starts here
        self._start_generators(rng)
        self.plant = CoaxialPlant(
            self.true_vehicle,
            VehicleState.hover(start_enu_m, start_yaw_rad),
            ground_alt_m=GROUND_ALT_M,
        )
        self.step = 0
        self.liftoff_step: int | None = None  # origin of the flight clock
        self._observation: Observation | None = None

    def _start_generators(self, rng: np.random.Generator) -> None:
        """Split ``rng`` per source and build the sources that draw from it."""
        self._rng_gusts, rng_nav, self._rng_imu = rng.spawn(3)
        self.gusts = GustModel(self.gust_profile, self.dt_s, self._rng_gusts)
        sim = self.sim
        self.navigation = NavigationError(
            sim.nav_sigma_m, sim.nav_bandwidth_rad_s, sim.nav_white_m, self.dt_s, rng_nav
        )
        self.imu = Imu(sim, self._rng_imu, gravity_mps2=self.vehicle.gravity_mps2)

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
        else:
            self.imu = Imu(sim, self._rng_imu, gravity_mps2=self.vehicle.gravity_mps2)

    def param_refusal(self, name: str, value: float) -> str | None:
        """The parameter server's guard: why setting ``name`` is not allowed now, or None."""
        del value
        if name in GROUND_ONLY_PARAMS and self.liftoff_step is not None:
            return in_flight_refusal(name)
        return None

    def reseed(self, seed: int) -> None:
        """Restart the gust, navigation-error and IMU-noise generators from ``seed``.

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
            imu=self.imu.measure(truth, acc, time_usec, noisy=self.liftoff_step is not None),
            acc_enu_mps2=acc,
            wind=wind,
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
        self.plant.step(commands, obs.wind.vel_enu_mps, self.dt_s)
        self.step += 1
