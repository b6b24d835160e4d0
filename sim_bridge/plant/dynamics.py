"""Model (1) of the paper with the corrected damping sign, integrated by RK4 (CONTROL.md §1).

x = [x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi] in world ENU with ZYX Euler
angles. Translational drag acts on the velocity relative to the air, so a wind v_w enters as
the disturbance d = c * v_w. Inputs and wind are held over each step (zero-order hold).

``CoaxialPlant`` can stand on a flat ground: landed on its skids, friction and the ground
reaction hold it still until the rotor thrust exceeds its weight.
"""

from __future__ import annotations

import math

from sim_bridge.common.frames import specific_force_frd_mps2
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.actuators import ActuatorCommands, AppliedInputs, unmix
from sim_bridge.plant.vehicle import VehicleParams

# Touchdowns faster than this count as hard landings. PX4's automatic final descent
# (MPC_LAND_SPEED, 0.7 m/s) and ArduPilot's (LAND_SPEED, 0.5 m/s) stay below it, so a normal
# landing never counts; twice those speeds is a fall rather than a landing.
HARD_LANDING_MPS = 1.0

# A return to the ground counts as a touchdown only after the skids were this far clear of
# it: a lift-off of 1e-16 m (thrust a hair over the weight while the vehicle starts to tilt,
# which takes that hair back) is the skids unloading, not a flight, and its re-contact is not
# a landing. A millimetre is far below any hop a controller could be blamed for.
TOUCHDOWN_CLEARANCE_M = 1e-3
# How fast the skids bring a tilted vehicle level on touchdown (rad/s per axis): the landing
# gear's spring-back, a few tens of milliseconds for the few degrees of a landing in gusts.
SKID_LEVEL_RAD_S = 2.0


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

    With ``ground_alt_m`` (ENU z of a flat ground, m) the vehicle cannot sink below it: after
    a step that ends at or below the ground while not climbing, it rests there with zero
    velocity, roll, pitch and rates; yaw and horizontal position are kept and then held (skids
    with friction). ``on_ground`` says whether it rests, ``touchdowns`` and ``hard_landings``
    count its arrivals after flights that cleared the ground by TOUCHDOWN_CLEARANCE_M (the
    latter faster than HARD_LANDING_MPS). It lifts off when the
    thrust exceeds its weight, because the step from rest then ends above the ground. ``None``
    (the default) means free flight with no ground, step for step the same numbers as without
    this feature.
    """

    def __init__(
        self,
        params: VehicleParams,
        initial: VehicleState,
        *,
        ground_alt_m: float | None = None,
    ) -> None:
        self.params = params
        self._x = initial.to_vector()
        self._time_s = initial.time_s
        self._lagged_acc: list[float] | None = None
        self.clipped_steps = 0
        self.rejected_commands = 0
        self.last_applied: AppliedInputs | None = None
        self._last_valid = ActuatorCommands.idle()
        # mean ENU acceleration over the last step, (v_end - v_start) / dt: what an
        # accelerometer's delta-velocity integrates; before the first step, unaccelerated
        self.last_acc_enu_mps2: Vec3 = (0.0, 0.0, 0.0)
        self.ground_alt_m = ground_alt_m
        self.on_ground = False
        self.touchdowns = 0
        self.hard_landings = 0  # touchdowns faster than HARD_LANDING_MPS
        self.last_touchdown_mps = 0.0  # sink rate at the latest touchdown
        self._cleared = False  # the skids got TOUCHDOWN_CLEARANCE_M clear since the last rest
        if ground_alt_m is not None:
            if not math.isfinite(ground_alt_m):
                raise ValueError(f"ground altitude must be finite, got {ground_alt_m}")
            if self._x[2] < ground_alt_m:
                raise ValueError(
                    f"initial altitude {self._x[2]:g} m is below the ground at {ground_alt_m:g} m"
                )
            self.on_ground = self._x[2] == ground_alt_m

    @property
    def last_commands(self) -> ActuatorCommands:
        """The commands the last step flew (the last valid ones: non-numbers are held off)."""
        return self._last_valid

    @property
    def state(self) -> VehicleState:
        return VehicleState.from_vector(self._time_s, self._x)

    def accelerometer_frd_mps2(self) -> Vec3:
        """What an ideal accelerometer reads now: the specific force of the last step's mean
        acceleration, in body FRD at the current attitude (as the simulator's IMU)."""
        x = self._x
        return specific_force_frd_mps2(
            (x[6], x[7], x[8]), self.last_acc_enu_mps2, self.params.gravity_mps2
        )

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
        x_next = rk4_step(x, u, wind_enu_mps, dt_s, self.params)
        if self.ground_alt_m is not None:
            self._contact(x, x_next, self.ground_alt_m, dt_s)
        self.last_acc_enu_mps2 = (
            (x_next[3] - x[3]) / dt_s,
            (x_next[4] - x[4]) / dt_s,
            (x_next[5] - x[5]) / dt_s,
        )
        self._x = x_next
        self._time_s += dt_s
        return self.state

    def _contact(
        self, x_prev: list[float], x: list[float], ground_alt_m: float, dt_s: float
    ) -> None:
        """Put ``x`` (the state after a step from ``x_prev``, changed in place) to rest on the
        ground if the step ended below it, or on it while not climbing; count the touchdown."""
        z, vz = x[2], x[5]
        if z > ground_alt_m or (z == ground_alt_m and vz > 0.0):
            self.on_ground = False
            if z - ground_alt_m >= TOUCHDOWN_CLEARANCE_M:
                self._cleared = True
            return
        if self.on_ground:
            # friction holds the skids where they stand, against wind drag and yaw torque
            x[0], x[1], x[8] = x_prev[0], x_prev[1], x_prev[8]
        elif self._cleared:
            sink_mps = max(-vz, 0.0)
            self.touchdowns += 1
            self.last_touchdown_mps = sink_mps
            if sink_mps > HARD_LANDING_MPS:
                self.hard_landings += 1
        self._cleared = False
        self.on_ground = True
        x[2] = ground_alt_m
        x[3] = x[4] = x[5] = 0.0
        # the skids level it, yaw kept: at most SKID_LEVEL_RAD_S per axis, and the rates are
        # those of the levelling, so a gyro sees the rotation (the attitude never jumps)
        step = SKID_LEVEL_RAD_S * dt_s
        for i in (6, 7):
            x[i] = x_prev[i] - max(-step, min(step, x_prev[i]))
            x[i + 3] = (x[i] - x_prev[i]) / dt_s
        x[11] = 0.0
