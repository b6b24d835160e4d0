"""``simulate --nav ekf``: the simulator's sensors and the FCU's estimator, in process.

The same sensor models the simulator process steps (``sim_bridge.sensors``: the IMU with its
bias, the rangefinder and the visual odometry, from one :class:`SimParams`) and the same
estimator the FCU runs (:class:`fcu.estimation.onboard.OnboardNavigation`), without MAVLink:
the samples go straight from one to the other, in the order the HIL datagram carries them
(the slow sensors of the step, then the IMU).

The in-process flight starts in trimmed hover at the reference's first point (CONTROL.md §9),
not on a pad. The estimator levels and settles on that still hover before the clock starts
(``PREROLL_MAX_S`` at most, on the noise-free samples of the resting truth, as on the pad of a
SITL run) and is told the start position and heading, as the FCU is told the pad's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fcu.control.controllers import make_controller
from fcu.control.mixer import mix
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.onboard import OnboardNavigation
from fcu.guidance.waypoints import Waypoint, WaypointTrajectory
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sensors.imu import Imu, ImuBias, ImuSample
from sim_bridge.sensors.rangefinder import Rangefinder
from sim_bridge.sensors.texture_profile import TextureProfile
from sim_bridge.sensors.vio import Vio
from sim_bridge.sim_core import (
    GROUND_ALT_M,
    USEC_PER_S,
    Observation,
    SimCore,
    rangefinder_params,
    vio_params,
)
from sim_bridge.sim_params import SimParams

PREROLL_MAX_S = 10.0  # the estimator is ready after EKF2_ALIGN_T + SETTLE_S, 3 s by default


class InProcessNavigation:
    """Sensors of the true state and the estimator they feed, one step at a time.

    ``rngs`` are four generators: IMU white noise, IMU bias, rangefinder, odometry (two
    streams for the odometry: its noise and its losses come from the fourth's two children).
    """

    def __init__(
        self,
        sim: SimParams,
        ekf: EkfParams,
        gravity_mps2: float,
        dt_s: float,
        rngs: tuple[np.random.Generator, ...],
        start: VehicleState,
        start_acc_enu_mps2: Vec3,
        texture: TextureProfile | None = None,
    ) -> None:
        rng_imu, rng_bias, rng_range, rng_vio = rngs
        rng_vio_noise, rng_vio_loss = rng_vio.spawn(2)
        self.dt_s = dt_s
        self.imu = Imu(sim, rng_imu, gravity_mps2=gravity_mps2, bias=ImuBias(sim, dt_s, rng_bias))
        self.rangefinder = Rangefinder(
            rangefinder_params(sim), dt_s, rng_range, ground_alt_m=GROUND_ALT_M
        )
        self.vio = Vio(
            vio_params(sim),
            dt_s,
            rng_vio_noise,
            rng_vio_loss,
            texture=texture if texture is not None else TextureProfile(),
            ground_alt_m=GROUND_ALT_M,
        )
        self.onboard = OnboardNavigation(
            ekf,
            gravity_mps2,
            pad_enu_m=start.pos_enu_m,
            pad_yaw_rad=start.euler_rad[2],
            ground_alt_m=GROUND_ALT_M,
        )
        self._preroll_steps = 0
        for k in range(round(PREROLL_MAX_S / dt_s)):  # bounded: the estimator's pre-roll
            self.onboard.imu(
                self.imu.measure(start, start_acc_enu_mps2, self._stamp(k), noisy=False)
            )
            self._preroll_steps = k + 1
            if self.onboard.ready:
                break
        if not self.onboard.ready:
            raise RuntimeError(f"the estimator did not level in hover: {self.onboard.reason}")
        self.onboard.lift_off()
        self.last_imu: ImuSample | None = None

    def _stamp(self, k: int) -> int:
        return round(k * self.dt_s * USEC_PER_S)

    def step(self, k: int, truth: VehicleState, acc_enu_mps2: Vec3) -> VehicleState:
        """The sensors of step ``k`` of the flight read the true state; the estimate they
        give (the state the controller flies on)."""
        n = self._preroll_steps + k  # the estimator's clock runs on from the pre-roll
        t_us = self._stamp(n)
        onboard = self.onboard
        sample = self.rangefinder.measure(n, k, t_us, truth, noisy=True)
        if sample is not None:
            onboard.range(sample)
        fix = self.vio.measure(n, k, t_us, truth, noisy=True)
        if fix is not None:
            onboard.vision(fix)
        imu = self.imu.measure(truth, acc_enu_mps2, t_us, noisy=True)
        self.last_imu = imu
        onboard.imu(imu)
        state = onboard.state
        assert state is not None  # ready since the pre-roll
        return state


def fly_on_truth(
    waypoints: Sequence[Waypoint],
    *,
    pad_s: float,
    flight_s: float,
    seed: int,
    sim: SimParams | None = None,
    rate_hz: float = 400.0,
    speed_max_mps: float = 1.5,
    accel_max_mps2: float = 1.0,
) -> tuple[Observation, ...]:
    """Every step's observation of the simulator core (its IMU, rangefinder and odometry,
    seeded) for ``pad_s`` on the pad, then ``flight_s`` of FESO flying ``waypoints`` from the
    pad on the TRUE state: the sensors of a realistic flight, to judge an estimator open loop
    against the truth (the estimator's tests and benchmark)."""
    vehicle = VehicleParams()
    core = SimCore(vehicle, sim or SimParams(), GustProfile(), rate_hz, np.random.default_rng(seed))
    dt = 1.0 / rate_hz
    controller = make_controller("feso", vehicle, dt)
    trajectory = WaypointTrajectory(
        (Waypoint((0.0, 0.0, GROUND_ALT_M)), *waypoints),
        speed_max_mps=speed_max_mps,
        accel_max_mps2=accel_max_mps2,
    )
    idle = ActuatorCommands.idle()
    pad_steps = round(pad_s * rate_hz)
    observations = []
    for k in range(pad_steps + round(flight_s * rate_hz)):  # bounded: one step each
        obs = core.observe()
        observations.append(obs)
        if k < pad_steps:
            core.advance(idle)
            continue
        t = (k - pad_steps) * dt
        out = controller.update(t, obs.truth, trajectory.reference_at(t))
        core.advance(
            mix(out.inputs, obs.truth.euler_rad, obs.truth.euler_rate_rad_s, vehicle).commands
        )
    return tuple(observations)
