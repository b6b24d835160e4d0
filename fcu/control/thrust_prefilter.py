"""Thrust prefilter (dynamic extension) of CONTROL.md §3.

T'' = omega_f^2 (T_cmd - T) - 2 omega_f T', critically damped, discretised exactly with the
command held over the sample. T, T' and T'' are then known exactly in the FCU, which makes the
snap-level disturbance differentiable and lets d_known be fed forward.
"""

from __future__ import annotations

import numpy as np

from sim_bridge.common.lti import zoh


class ThrustPrefilter:
    """State (T, T') in m/s^2 and m/s^3 (thrust per mass projected on the vertical)."""

    def __init__(self, bandwidth_rad_s: float, dt_s: float, initial_mps2: float) -> None:
        w = bandwidth_rad_s
        A = np.array([[0.0, 1.0], [-w * w, -2.0 * w]])
        B = np.array([[0.0], [w * w]])
        Phi, Gamma = zoh(A, B, dt_s)
        self._w = w
        self._phi = tuple(float(v) for v in Phi.ravel())
        self._gamma = (float(Gamma[0, 0]), float(Gamma[1, 0]))
        self.thrust = initial_mps2
        self.thrust_dot = 0.0

    def reset(self, thrust_mps2: float) -> None:
        """Start again at rest at ``thrust_mps2``."""
        self.thrust = thrust_mps2
        self.thrust_dot = 0.0

    def second_derivative(self, command: float) -> float:
        """T'' at the start of the sample for the command ``command``."""
        w = self._w
        return w * w * (command - self.thrust) - 2.0 * w * self.thrust_dot

    def advance(self, command: float) -> None:
        """Propagate (T, T') one sample with ``command`` held."""
        p, g = self._phi, self._gamma
        t, td = self.thrust, self.thrust_dot
        self.thrust = p[0] * t + p[1] * td + g[0] * command
        self.thrust_dot = p[2] * t + p[3] * td + g[1] * command
