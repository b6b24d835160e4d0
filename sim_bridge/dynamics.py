"""Model (1) of the paper with the corrected damping sign, integrated by RK4 (CONTROL.md §1).

x = [x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi] in world ENU with ZYX Euler
angles. Translational drag acts on the velocity relative to the air, so a wind v_w enters as
the disturbance d = c * v_w. Inputs and wind are held over each step (zero-order hold).
"""

from __future__ import annotations

import math

from sim_bridge.actuators import ActuatorCommands, AppliedInputs, unmix
from sim_bridge.state import Vec3, VehicleState
from sim_bridge.vehicle import VehicleParams


def derivatives(
    t_s: float,
    x: list[float],
    u: tuple[float, float, float, float],
    wind_enu_mps: Vec3,
    params: VehicleParams,
) -> list[float]:
    """x_dot of model (1) for inputs u = (u1, u2, u3, u4) and rotor-seen wind ``wind_enu_mps``."""
    del t_s  # time-invariant; kept for the plant call shape f(t, x, u, wind)
    u1, u2, u3, u4 = u
    phi, theta, psi = x[6], x[7], x[8]
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    cxy, cz = params.drag_xy_per_s, params.drag_z_per_s
    return [
        x[3],
        x[4],
        x[5],
        (cs * st * cp + ss * sp) * u1 - cxy * (x[3] - wind_enu_mps[0]),
        (ss * st * cp - cs * sp) * u1 - cxy * (x[4] - wind_enu_mps[1]),
        -params.gravity_mps2 + ct * cp * u1 - cz * (x[5] - wind_enu_mps[2]),
        x[9],
        x[10],
        x[11],
        u2 - params.damping_roll_per_s * x[9],
        u3 - params.damping_pitch_per_s * x[10],
        u4 - params.damping_yaw_per_s * x[11],
    ]


def rk4_step(
    x: list[float],
    u: tuple[float, float, float, float],
    wind_enu_mps: Vec3,
    dt_s: float,
    params: VehicleParams,
) -> list[float]:
    """One classical Runge-Kutta step of length ``dt_s`` with u and wind held."""
    k1 = derivatives(0.0, x, u, wind_enu_mps, params)
    h = 0.5 * dt_s
    k2 = derivatives(0.0, [a + h * b for a, b in zip(x, k1)], u, wind_enu_mps, params)
    k3 = derivatives(0.0, [a + h * b for a, b in zip(x, k2)], u, wind_enu_mps, params)
    k4 = derivatives(0.0, [a + dt_s * b for a, b in zip(x, k3)], u, wind_enu_mps, params)
    s = dt_s / 6.0
    return [a + s * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def trimmed_hover(
    params: VehicleParams, pos_enu_m: Vec3, yaw_rad: float, wind_enu_mps: Vec3, time_s: float = 0.0
) -> VehicleState:
    """At rest at ``pos_enu_m``, tilted so that thrust balances gravity and the wind's drag.

    Thrust per mass then points along (-d_x, -d_y, g_m - d_z) with d = c * v_w: the state
    in which model (1) has zero acceleration at this yaw.
    """
    fx = -params.drag_xy_per_s * wind_enu_mps[0]
    fy = -params.drag_xy_per_s * wind_enu_mps[1]
    fz = params.gravity_mps2 - params.drag_z_per_s * wind_enu_mps[2]
    # rotate the thrust direction into the yaw frame: there it is (s_theta c_phi, -s_phi, c c)
    s, c = math.sin(yaw_rad), math.cos(yaw_rad)
    f_fwd = c * fx + s * fy
    f_left = -s * fx + c * fy
    theta = math.atan2(f_fwd, fz)
    phi = math.atan2(-f_left, math.hypot(f_fwd, fz))
    return VehicleState(time_s, pos_enu_m, (0.0, 0.0, 0.0), (phi, theta, yaw_rad), (0.0, 0.0, 0.0))


class CoaxialPlant:
    """The simulated vehicle: rotor commands in, rigid-body motion out.

    Commands pass the simulator's mixer (saturating there), then the optional first-order lag
    of u2..u4 (``params.actuator_lag_s``, discretised exactly), then RK4 over one step.
    """

    def __init__(self, params: VehicleParams, initial: VehicleState) -> None:
        self.params = params
        self._x = initial.to_vector()
        self._time_s = initial.time_s
        self._lagged_acc: list[float] | None = None
        self.clipped_steps = 0
        self.rejected_commands = 0
        self.last_applied: AppliedInputs | None = None
        self._last_valid = ActuatorCommands.idle()

    @property
    def state(self) -> VehicleState:
        return VehicleState.from_vector(self._time_s, self._x)

    def translational_disturbance_mps2(self, wind_enu_mps: Vec3) -> Vec3:
        """The true lumped disturbance w = -c (v - v_w) of model (2) in the current state."""
        p = self.params
        return (
            -p.drag_xy_per_s * (self._x[3] - wind_enu_mps[0]),
            -p.drag_xy_per_s * (self._x[4] - wind_enu_mps[1]),
            -p.drag_z_per_s * (self._x[5] - wind_enu_mps[2]),
        )

    def step(self, commands: ActuatorCommands, wind_enu_mps: Vec3, dt_s: float) -> VehicleState:
        """Apply ``commands`` for ``dt_s`` seconds in the wind ``wind_enu_mps``."""
        x = self._x
        if all(
            map(
                math.isfinite,
                (
                    commands.upper_rotor,
                    commands.lower_rotor,
                    commands.cyclic_roll_frd,
                    commands.cyclic_pitch_frd,
                ),
            )
        ):
            self._last_valid = commands
        else:
            # a non-number never reaches a rotor: hold the last valid command and count it
            self.rejected_commands += 1
            commands = self._last_valid
        applied = unmix(commands, (x[6], x[7], x[8]), (x[9], x[10], x[11]), self.params)
        self.last_applied = applied
        if applied.clipped:
            self.clipped_steps += 1
        acc = applied.euler_acc_rad_s2
        lag_s = self.params.actuator_lag_s
        if lag_s > 0.0:
            if self._lagged_acc is None:
                self._lagged_acc = list(acc)
            # exact discretisation of tau y' = u - y with u held over the step
            blend = 1.0 - math.exp(-dt_s / lag_s)
            lagged = self._lagged_acc
            for i in range(3):
                lagged[i] += blend * (acc[i] - lagged[i])
            acc = (lagged[0], lagged[1], lagged[2])
        u = (applied.u1_mps2, acc[0], acc[1], acc[2])
        self._x = rk4_step(x, u, wind_enu_mps, dt_s, self.params)
        self._time_s += dt_s
        return self.state
