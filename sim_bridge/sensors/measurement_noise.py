"""Measurement noise of the position/velocity fix, applied on top of the navigation error.

The navigation error (:mod:`sim_bridge.sensors.navigation`) is what the estimator gets wrong
slowly; this is how its output reaches the control loop:

* **latency**: the fix handed over at step k is of the state ``latency_s`` ago, i.e. exactly
  ``round(latency_s / dt_s)`` loop steps ago;
* **update rate**: a new fix every ``1 / update_rate_hz`` s, held between fixes (sample and
  hold, as a 30 Hz camera solution is seen by a 400 Hz loop). Fix j is taken at the first loop
  step k with k dt >= j / rate; a rate at or above the loop rate gives a fix every step;
* **white noise**: each fix gets independent N(0, sigma²) on each ENU axis of position
  (``pos_sigma_m``) and of velocity (``vel_sigma_mps``), held with the fix.

Attitude and rates are passed through undelayed: they come from the IMU at the loop rate.
At the defaults (no noise, a fix every step, no latency) :meth:`MeasurementNoise.measure` is
the identity and draws nothing, so flights without it are unchanged bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim_bridge.common.state import VehicleState
from sim_bridge.environment.colored_noise import check_time_step

# A fix boundary j / rate that lies within this fraction of a step after a grid point is taken
# at that grid point: 400 Hz / 30 Hz style ratios are rational, and the floor of k * rate * dt
# must not drop a fix to a rounding error of 1e-16 relative.
FIX_GRID_TOLERANCE = 1e-9
# A latency must be a whole number of loop steps to within this fraction of a step (the fix is
# a sampled state; a latency between two steps would need an interpolation nobody asked for).
LATENCY_GRID_TOLERANCE = 1e-6

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class MeasurementNoiseParams:
    """The measurement-noise settings; the defaults are a perfect, every-step, instant fix.

    ``update_rate_hz`` None means a fix every loop step.
    """

    pos_sigma_m: float = 0.0
    vel_sigma_mps: float = 0.0
    update_rate_hz: float | None = None
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("pos_sigma_m", "vel_sigma_mps", "latency_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"measurement noise {name} must be finite and >= 0, got {value}")
        rate = self.update_rate_hz
        if rate is not None and not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"measurement noise update_rate_hz must be finite and > 0, got {rate}")

    @property
    def is_identity(self) -> bool:
        return (
            self.pos_sigma_m == 0.0
            and self.vel_sigma_mps == 0.0
            and self.update_rate_hz is None
            and self.latency_s == 0.0
        )


def latency_steps(latency_s: float, dt_s: float) -> int:
    """``latency_s`` in loop steps; ValueError if it is not a whole number of steps."""
    steps = round(latency_s / dt_s)
    if abs(latency_s - steps * dt_s) > LATENCY_GRID_TOLERANCE * dt_s:
        raise ValueError(f"latency {latency_s} s is not a whole number of {dt_s} s steps")
    return steps


def fix_index(k: int, update_rate_hz: float | None, dt_s: float) -> int:
    """Index of the latest fix taken at or before loop step ``k`` (k itself at or above the
    loop rate): fix j is taken at the first step with k dt >= j / rate."""
    if update_rate_hz is None or update_rate_hz * dt_s >= 1.0:
        return k
    return math.floor(k * update_rate_hz * dt_s + FIX_GRID_TOLERANCE)


class MeasurementNoise:
    """Delays, samples and holds, and adds white noise to the measured state, step by step.

    Call :meth:`measure` once per loop step k = 0, 1, 2, ... in order (the state it is given is
    that step's navigation output); draws only from ``rng``, one position and one velocity
    triple per fix (none for an intensity of 0).
    """

    def __init__(
        self, params: MeasurementNoiseParams, dt_s: float, rng: np.random.Generator | None
    ) -> None:
        self.params = params
        self.dt_s = check_time_step(dt_s)
        self._delay = latency_steps(params.latency_s, self.dt_s)
        if (params.pos_sigma_m > 0.0 or params.vel_sigma_mps > 0.0) and rng is None:
            raise ValueError("measurement noise with nonzero sigma needs a numpy Generator")
        self._rng = rng
        self._past: deque[tuple[Vec3, Vec3]] = deque(maxlen=self._delay + 1)
        self._k = 0
        self._fix = -1
        self._held: tuple[Vec3, Vec3] | None = None

    @property
    def is_identity(self) -> bool:
        return self.params.is_identity

    def measure(self, state: VehicleState) -> VehicleState:
        """The fix the loop sees at this step: position and velocity of ``delay`` steps ago,
        as sampled at the latest fix, plus its white noise; attitude and rates of now."""
        if self.params.is_identity:
            return state
        k = self._k
        self._k += 1
        self._past.append((state.pos_enu_m, state.vel_enu_mps))
        # before the first delayed sample exists, the oldest one is what has arrived: the
        # flight starts at rest in trimmed hover, so this is the state at t = 0
        delayed_k = max(k - self._delay, 0)
        fix = fix_index(delayed_k, self.params.update_rate_hz, self.dt_s)
        if fix != self._fix or self._held is None:
            self._fix = fix
            self._held = self._noisy(self._past[0])
        pos, vel = self._held
        return VehicleState(state.time_s, pos, vel, state.euler_rad, state.euler_rate_rad_s)

    def _noisy(self, sample: tuple[Vec3, Vec3]) -> tuple[Vec3, Vec3]:
        pos, vel = sample
        p = self.params
        if p.pos_sigma_m > 0.0:
            assert self._rng is not None
            e = self._rng.standard_normal(3) * p.pos_sigma_m
            pos = (pos[0] + float(e[0]), pos[1] + float(e[1]), pos[2] + float(e[2]))
        if p.vel_sigma_mps > 0.0:
            assert self._rng is not None
            e = self._rng.standard_normal(3) * p.vel_sigma_mps
            vel = (vel[0] + float(e[0]), vel[1] + float(e[1]), vel[2] + float(e[2]))
        return pos, vel
