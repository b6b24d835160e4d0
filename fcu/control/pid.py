"""PX4-style cascaded PID baseline on model (1) (CONTROL.md §7(a)).

position P -> velocity PID -> thrust vector (tilt limit, vertical priority) -> desired roll and
pitch -> attitude P on the Euler angles -> rate PI on the Euler rates -> u1..u4.

Frames: world ENU, ZYX Euler angles as in :mod:`sim_bridge.common.state`. The controller reads
position, velocity, attitude and Euler rates from the navigation state, as PX4 does; it has no
disturbance observer. ``update`` works on plain floats only, because the whole step has to fit
in a few microseconds of the 2.5 ms control period (numpy is slower on 3-vectors).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcu.control.control_types import ControlOutput, ModelInputs
from fcu.guidance.reference import FlatReference
from sim_bridge.common.params import param, with_params
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.vehicle import VehicleParams

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class PidGains:
    """Gains and limits of the cascade; the defaults are the PX4 defaults of CONTROL.md §7(a).

    The rate loop acts on Euler-angle accelerations, so its gains are in rad/s² per rad/s
    (PX4's are in normalised torque per rad/s and cannot be copied numerically).
    """

    # one compact row per parameter reads as a table (as in sim_bridge/plant/vehicle.py)
    # fmt: off
    xy_pos_p_per_s: float = param(
        0.95, name="MPC_XY_P", minimum=0.0, maximum=20.0, unit="1/s",
        description="horizontal position error to velocity set-point (PX4 default)",
    )
    xy_vel_p_per_s: float = param(
        1.8, name="MPC_XY_VEL_P", minimum=0.0, maximum=50.0, unit="1/s",
        description="horizontal velocity error to acceleration (PX4 MPC_XY_VEL_P_ACC)",
    )
    xy_vel_i_per_s2: float = param(
        0.4, name="MPC_XY_VEL_I", minimum=0.0, maximum=50.0, unit="1/s^2",
        description="horizontal velocity-error integral to acceleration (PX4 MPC_XY_VEL_I_ACC)",
    )
    xy_vel_d: float = param(
        0.2, name="MPC_XY_VEL_D", minimum=0.0, maximum=10.0, unit="1",
        description="horizontal velocity-error derivative to acceleration (PX4 MPC_XY_VEL_D_ACC)",
    )
    z_pos_p_per_s: float = param(
        1.0, name="MPC_Z_P", minimum=0.0, maximum=20.0, unit="1/s",
        description="vertical position error to velocity set-point (PX4 default)",
    )
    z_vel_p_per_s: float = param(
        4.0, name="MPC_Z_VEL_P", minimum=0.0, maximum=50.0, unit="1/s",
        description="vertical velocity error to acceleration (PX4 MPC_Z_VEL_P_ACC)",
    )
    z_vel_i_per_s2: float = param(
        2.0, name="MPC_Z_VEL_I", minimum=0.0, maximum=50.0, unit="1/s^2",
        description="vertical velocity-error integral to acceleration (PX4 MPC_Z_VEL_I_ACC)",
    )
    roll_p_per_s: float = param(
        6.5, name="MC_ROLL_P", minimum=0.0, maximum=50.0, unit="1/s",
        description="roll error to roll-rate set-point (PX4 default)",
    )
    pitch_p_per_s: float = param(
        6.5, name="MC_PITCH_P", minimum=0.0, maximum=50.0, unit="1/s",
        description="pitch error to pitch-rate set-point (PX4 default)",
    )
    yaw_p_per_s: float = param(
        2.8, name="MC_YAW_P", minimum=0.0, maximum=50.0, unit="1/s",
        description="yaw error to yaw-rate set-point (PX4 default)",
    )
    roll_rate_p_per_s: float = param(
        20.0, name="MC_ROLLRATE_P", minimum=0.0, maximum=200.0, unit="1/s",
        description="roll-rate error to Euler acceleration u2, rad/s^2 per rad/s",
    )
    roll_rate_i_per_s2: float = param(
        10.0, name="MC_ROLLRATE_I", minimum=0.0, maximum=200.0, unit="1/s^2",
        description="roll-rate error integral to u2",
    )
    pitch_rate_p_per_s: float = param(
        20.0, name="MC_PITCHRATE_P", minimum=0.0, maximum=200.0, unit="1/s",
        description="pitch-rate error to Euler acceleration u3, rad/s^2 per rad/s",
    )
    pitch_rate_i_per_s2: float = param(
        10.0, name="MC_PITCHRATE_I", minimum=0.0, maximum=200.0, unit="1/s^2",
        description="pitch-rate error integral to u3",
    )
    yaw_rate_p_per_s: float = param(
        8.0, name="MC_YAWRATE_P", minimum=0.0, maximum=200.0, unit="1/s",
        description="yaw-rate error to Euler acceleration u4, rad/s^2 per rad/s",
    )
    yaw_rate_i_per_s2: float = param(
        4.0, name="MC_YAWRATE_I", minimum=0.0, maximum=200.0, unit="1/s^2",
        description="yaw-rate error integral to u4",
    )
    tilt_max_deg: float = param(
        35.0, name="MPC_TILTMAX_AIR", minimum=1.0, maximum=80.0, unit="deg",
        description="largest tilt of the thrust vector from the vertical (CONTROL.md §7(a))",
    )
    vel_d_lp_hz: float = param(
        5.0, name="MPC_VELD_LP", minimum=0.0, maximum=50.0, unit="Hz",
        description="low-pass corner of the velocity-error derivative (0 turns the D term off)",
    )
    xy_vel_max_mps: float = param(
        12.0, name="MPC_XY_VEL_MAX", minimum=0.1, maximum=50.0, unit="m/s",
        description="largest horizontal velocity set-point (PX4 default)",
    )
    z_vel_max_up_mps: float = param(
        3.0, name="MPC_Z_VEL_MAX_UP", minimum=0.1, maximum=20.0, unit="m/s",
        description="largest climb-rate set-point (PX4 default)",
    )
    z_vel_max_dn_mps: float = param(
        1.5, name="MPC_Z_VEL_MAX_DN", minimum=0.1, maximum=20.0, unit="m/s",
        description="largest sink-rate set-point",
    )
    xy_int_lim_mps2: float = param(
        2.5, name="MPC_XY_INT_LIM", minimum=0.0, maximum=20.0, unit="m/s^2",
        description="limit of each horizontal velocity integrator (g_m tan 35 deg = 2.6)",
    )
    z_int_lim_mps2: float = param(
        1.5, name="MPC_Z_INT_LIM", minimum=0.0, maximum=20.0, unit="m/s^2",
        description="limit of the vertical velocity integrator (climb margin is 1.1 m/s^2)",
    )
    roll_int_lim_rad_s2: float = param(
        3.0, name="MC_RR_INT_LIM", minimum=0.0, maximum=100.0, unit="rad/s^2",
        description="limit of the roll-rate integrator (0.3 of |u2| max, as PX4's 0.3)",
    )
    pitch_int_lim_rad_s2: float = param(
        3.0, name="MC_PR_INT_LIM", minimum=0.0, maximum=100.0, unit="rad/s^2",
        description="limit of the pitch-rate integrator (0.3 of |u3| max)",
    )
    yaw_int_lim_rad_s2: float = param(
        1.2, name="MC_YR_INT_LIM", minimum=0.0, maximum=100.0, unit="rad/s^2",
        description="limit of the yaw-rate integrator (0.3 of |u4| max)",
    )
    # fmt: on


PID_TUNED: PidGains = with_params(
    PidGains(),
    {
        # CONTROL.md §7(a) `pid_tuned`; the rate I gains stay at their defaults (not re-tuned).
        "MPC_XY_P": 2.0,
        "MPC_XY_VEL_P": 5.0,
        "MPC_XY_VEL_I": 4.0,
        "MPC_XY_VEL_D": 0.4,
        "MPC_Z_P": 2.0,
        "MPC_Z_VEL_P": 8.0,
        "MPC_Z_VEL_I": 5.0,
        "MC_ROLL_P": 8.0,
        "MC_PITCH_P": 8.0,
        "MC_YAW_P": 3.0,
        "MC_ROLLRATE_P": 25.0,
        "MC_PITCHRATE_P": 25.0,
        "MC_YAWRATE_P": 10.0,
    },
)


def _clip(value: float, limit: float) -> float:
    return limit if value > limit else (-limit if value < -limit else value)


def desired_roll_pitch(thrust_enu_mps2: Vec3, yaw_rad: float) -> tuple[float, float]:
    """ZYX roll and pitch (rad) whose body z axis points along ``thrust_enu_mps2`` at ``yaw_rad``.

    F is rotated by -yaw about z into the heading frame h; then theta = atan2(f_hx, f_hz) and
    phi = atan2(-f_hy, hypot(f_hx, f_hz)), the inverse of b3 = R_z(psi) R_y(theta) R_x(phi) e_z.
    A thrust toward +x (heading frame) gives positive pitch, toward +y negative roll.
    """
    fx, fy, fz = thrust_enu_mps2
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    fx_h = cy * fx + sy * fy
    fy_h = cy * fy - sy * fx
    return math.atan2(-fy_h, math.hypot(fx_h, fz)), math.atan2(fx_h, fz)


class CascadedPid:
    """The PX4-style cascade of CONTROL.md §7(a), stepped every ``dt_s`` seconds.

    Counters (nothing fails silently): ``rejected_inputs`` counts steps whose navigation state
    or reference held a non-finite number (the previous command was held);
    ``tilt_limited_steps`` counts steps whose horizontal thrust was cut by the tilt or thrust
    limit. For telemetry, ``thrust_sp_enu_mps2`` is the last limited thrust vector F (per mass)
    and ``attitude_sp_rad`` the last desired (roll, pitch, yaw).
    """

    __slots__ = (
        "_k",
        "_last",
        "_s",
        "attitude_sp_rad",
        "dt_s",
        "gains",
        "name",
        "rejected_inputs",
        "thrust_sp_enu_mps2",
        "tilt_limited_steps",
        "vehicle",
    )

    def __init__(
        self, gains: PidGains, vehicle: VehicleParams, dt_s: float, name: str = "pid"
    ) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"controller period dt_s must be positive and finite, got {dt_s}")
        self.name = name
        self.gains = gains
        self.vehicle = vehicle
        self.dt_s = dt_s
        self.rejected_inputs = 0
        self.tilt_limited_steps = 0
        g = gains
        # exact discretisation of the first-order low-pass y' = 2 pi f (u - y) over one period
        d_blend = 1.0 - math.exp(-_TWO_PI * g.vel_d_lp_hz * dt_s)
        # everything update() needs, in one tuple so that one unpacking loads it
        self._k = (
            g.xy_pos_p_per_s, g.z_pos_p_per_s,
            g.xy_vel_p_per_s, g.xy_vel_i_per_s2 * dt_s, g.xy_vel_d,
            g.z_vel_p_per_s, g.z_vel_i_per_s2 * dt_s,
            g.roll_p_per_s, g.pitch_p_per_s, g.yaw_p_per_s,
            g.roll_rate_p_per_s, g.roll_rate_i_per_s2 * dt_s,
            g.pitch_rate_p_per_s, g.pitch_rate_i_per_s2 * dt_s,
            g.yaw_rate_p_per_s, g.yaw_rate_i_per_s2 * dt_s,
            math.tan(math.radians(g.tilt_max_deg)), d_blend, 1.0 / dt_s,
            g.xy_vel_max_mps, g.z_vel_max_up_mps, g.z_vel_max_dn_mps,
            g.xy_int_lim_mps2, g.z_int_lim_mps2,
            g.roll_int_lim_rad_s2, g.pitch_int_lim_rad_s2, g.yaw_int_lim_rad_s2,
            vehicle.gravity_mps2, vehicle.u1_min_mps2, vehicle.u1_max_mps2,
            vehicle.ang_acc_max_rp_rad_s2, vehicle.ang_acc_max_yaw_rad_s2,
        )  # fmt: skip
        self._s: tuple[float, ...] | None = None
        self._last: ControlOutput = self.hover_output()
        self.thrust_sp_enu_mps2: Vec3 = (0.0, 0.0, vehicle.gravity_mps2)
        self.attitude_sp_rad: Vec3 = (0.0, 0.0, 0.0)

    def hover_output(self) -> ControlOutput:
        """Hover trim, u1 = g_m and no angular acceleration: what is held before any valid step."""
        trim = ModelInputs(self.vehicle.gravity_mps2, 0.0, 0.0, 0.0)
        return ControlOutput(trim, (False, False, False, False), None)

    def reset(self) -> None:
        """Forget integrators and the derivative filter; the next step starts without a kick."""
        self._s = None
        self._last = self.hover_output()

    @property
    def velocity_integrator_enu_mps2(self) -> Vec3:
        """The velocity-loop integrators (x, y, z): the acceleration they add to a_sp."""
        s = self._s
        return (0.0, 0.0, 0.0) if s is None else (s[0], s[1], s[2])

    @property
    def rate_integrator_rad_s2(self) -> Vec3:
        """The rate-loop integrators (roll, pitch, yaw): what they add to u2, u3, u4."""
        s = self._s
        return (0.0, 0.0, 0.0) if s is None else (s[9], s[10], s[11])

    def update(
        self,
        t_s: float,
        nav: VehicleState,
        ref: FlatReference,
        accel_frd_mps2: Vec3 | None = None,
    ) -> ControlOutput:
        """One control step: model inputs u1..u4 for the navigation state ``nav``.

        ``saturated[0]`` is set when either the vertical thrust demand or the collective
        F·b3 fell outside [u1_min, u1_max]. ``t_s`` is not needed: the rate group calls this
        every ``dt_s`` of simulated time. A step is rejected (nothing is updated, the previous
        output is returned and ``rejected_inputs`` counted) if ``nav`` or ``ref`` hold a
        non-finite number. The accelerometer sample is not used.
        """
        del t_s, accel_frd_mps2
        px, py, pz = nav.pos_enu_m
        vx, vy, vz = nav.vel_enu_mps
        phi, theta, psi = nav.euler_rad
        dphi, dtheta, dpsi = nav.euler_rate_rad_s
        rpx, rpy, rpz = ref.pos_enu_m
        rvx, rvy, rvz = ref.vel_enu_mps
        rax, ray, raz = ref.acc_enu_mps2
        yaw_r = ref.yaw_rad
        yaw_rate_r = ref.yaw_rate_rad_s
        # A NaN or inf anywhere makes the sum non-finite (so would finite values near 1e308,
        # which are garbage too): one check instead of 23.
        total = (
            px + py + pz + vx + vy + vz + phi + theta + psi + dphi + dtheta + dpsi
            + rpx + rpy + rpz + rvx + rvy + rvz + rax + ray + raz + yaw_r + yaw_rate_r
        )  # fmt: skip
        if not math.isfinite(total):
            self.rejected_inputs += 1
            return self._last

        (
            kxy, kz, kvxy, kixy, kdxy, kvz, kiz, katt_r, katt_p, katt_y,
            krr, kir, krp, kip, kry, kiy, tan_tilt, d_blend, inv_dt,
            vxy_max, vz_up, vz_dn, ixy_lim, iz_lim, ir_lim, ip_lim, iy_lim,
            g, u1_min, u1_max, aacc_rp, aacc_y,
        ) = self._k  # fmt: skip

        # --- position P -> velocity set-point (+ reference velocity feed-forward)
        vsp_x = kxy * (rpx - px) + rvx
        vsp_y = kxy * (rpy - py) + rvy
        vsp_z = kz * (rpz - pz) + rvz
        vsp_xy = math.hypot(vsp_x, vsp_y)
        if vsp_xy > vxy_max:
            scale = vxy_max / vsp_xy
            vsp_x *= scale
            vsp_y *= scale
        if vsp_z > vz_up:
            vsp_z = vz_up
        elif vsp_z < -vz_dn:
            vsp_z = -vz_dn

        # --- velocity PID -> acceleration set-point (+ reference acceleration feed-forward)
        evx = vsp_x - vx
        evy = vsp_y - vy
        evz = vsp_z - vz
        s = self._s
        if s is None:
            # first step: the previous error is this one and the filter is empty, so no kick
            ivx = ivy = ivz = dvx = dvy = dvz = ir = ip = iy = 0.0
            pevx, pevy, pevz = evx, evy, evz
        else:
            ivx, ivy, ivz, dvx, dvy, dvz, pevx, pevy, pevz, ir, ip, iy = s
        dvx += d_blend * ((evx - pevx) * inv_dt - dvx)
        dvy += d_blend * ((evy - pevy) * inv_dt - dvy)
        dvz += d_blend * ((evz - pevz) * inv_dt - dvz)
        ax = kvxy * evx + ivx + kdxy * dvx + rax
        ay = kvxy * evy + ivy + kdxy * dvy + ray
        az = kvz * evz + ivz + raz  # PX4 has no vertical D (MPC_Z_VEL_D_ACC is 0)

        # --- thrust vector F = a_sp + g e_z; vertical part first (vertical priority, as PX4)
        fz = az + g
        u1_sat = False
        z_wind_up = False  # the vertical demand is clipped in the direction of evz
        if fz > u1_max:
            fz = u1_max
            u1_sat = True
            z_wind_up = evz > 0.0
        elif fz < u1_min:
            fz = u1_min
            u1_sat = True
            z_wind_up = evz < 0.0
        # horizontal part: at most the tilt limit and what is left of the largest thrust
        fxy_max = min(fz * tan_tilt, math.sqrt(u1_max * u1_max - fz * fz))
        fxy = math.hypot(ax, ay)
        fx, fy = ax, ay
        tilt_limited = fxy > fxy_max
        if tilt_limited:
            scale = fxy_max / fxy
            fx *= scale
            fy *= scale

        # --- collective: projection of F on the current body z axis b3
        sp, cp = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        ss, cs = math.sin(psi), math.cos(psi)
        u1 = (
            fx * (cs * st * cp + ss * sp)
            + fy * (ss * st * cp - cs * sp)
            + fz * (ct * cp)
        )  # fmt: skip
        if u1 > u1_max:
            u1 = u1_max
            u1_sat = True
        elif u1 < u1_min:
            u1 = u1_min
            u1_sat = True

        # --- desired roll and pitch (ZYX) from the direction of F and the reference yaw
        thrust_sp = (fx, fy, fz)
        phi_d, theta_d = desired_roll_pitch(thrust_sp, yaw_r)

        # --- attitude P -> Euler-rate set-point; yaw error wrapped to (-pi, pi]
        e_yaw = math.remainder(yaw_r - psi, _TWO_PI)
        if e_yaw <= -math.pi:
            e_yaw += _TWO_PI
        erx = katt_r * (phi_d - phi) - dphi
        ery = katt_p * (theta_d - theta) - dtheta
        erz = katt_y * e_yaw + yaw_rate_r - dpsi

        # --- rate PI -> Euler-angle accelerations, clipped; integrate only when not winding up
        u2 = krr * erx + ir
        u3 = krp * ery + ip
        u4 = kry * erz + iy
        u2_sat = u2 > aacc_rp or u2 < -aacc_rp
        u3_sat = u3 > aacc_rp or u3 < -aacc_rp
        u4_sat = u4 > aacc_y or u4 < -aacc_y
        if u2_sat:
            u2 = aacc_rp if u2 > 0.0 else -aacc_rp
        if u3_sat:
            u3 = aacc_rp if u3 > 0.0 else -aacc_rp
        if u4_sat:
            u4 = aacc_y if u4 > 0.0 else -aacc_y

        if not math.isfinite(u1 + u2 + u3 + u4):  # only reachable by overflow of huge inputs
            self.rejected_inputs += 1
            return self._last

        if not (u2_sat and erx * u2 > 0.0):
            ir = _clip(ir + kir * erx, ir_lim)
        if not (u3_sat and ery * u3 > 0.0):
            ip = _clip(ip + kip * ery, ip_lim)
        if not (u4_sat and erz * u4 > 0.0):
            iy = _clip(iy + kiy * erz, iy_lim)
        # horizontal integrators stop on an axis whose error pushes further into the limit
        if not (tilt_limited and evx * ax > 0.0):
            ivx = _clip(ivx + kixy * evx, ixy_lim)
        if not (tilt_limited and evy * ay > 0.0):
            ivy = _clip(ivy + kixy * evy, ixy_lim)
        if not z_wind_up:
            ivz = _clip(ivz + kiz * evz, iz_lim)
        self._s = (ivx, ivy, ivz, dvx, dvy, dvz, evx, evy, evz, ir, ip, iy)
        if tilt_limited:
            self.tilt_limited_steps += 1
        self.thrust_sp_enu_mps2 = thrust_sp
        self.attitude_sp_rad = (phi_d, theta_d, yaw_r)

        out = ControlOutput(ModelInputs(u1, u2, u3, u4), (u1_sat, u2_sat, u3_sat, u4_sat), None)
        self._last = out
        return out
