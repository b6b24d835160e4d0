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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.environment.gusts import GustModel, WindSample
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.dynamics import CoaxialPlant
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sensors.imu import Imu, ImuSample
from sim_bridge.sensors.navigation import NavigationError
from sim_bridge.sim_params import SEED_PARAM, SimParams

USEC_PER_S = 1_000_000
GROUND_ALT_M = 0.0  # the landing site is flat and at home altitude (the ENU origin)
SEED_IN_FLIGHT = f"{SEED_PARAM} can only change before lift-off"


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
            vehicle, VehicleState.hover(start_enu_m, start_yaw_rad), ground_alt_m=GROUND_ALT_M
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

    def set_params(self, sim: SimParams) -> None:
        """New sensor settings (from PARAM_SET); the noise stream continues."""
        self.sim = sim
        self.imu = Imu(sim, self._rng_imu, gravity_mps2=self.vehicle.gravity_mps2)

    def param_refusal(self, name: str, value: float) -> str | None:
        """The parameter server's guard: why setting ``name`` is not allowed now, or None."""
        del value
        if name == SEED_PARAM and self.liftoff_step is not None:
            return SEED_IN_FLIGHT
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
            imu=self.imu.measure(truth, acc, time_usec),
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
