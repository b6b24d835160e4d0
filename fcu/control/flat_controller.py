"""The flatness-based controllers: FESO + backstepping/sliding mode, and the LADRC baseline.

Both share the flat inversion, the thrust prefilter, the d_known feed-forward, the saturation
handling (CONTROL.md §3-§7), the estimator (``flat_estimators``: position-only or aided, by
FLT_OBS_SRC) and the linear law with its closed-loop poles (``flat_gains``: one control
bandwidth per channel); they differ only in the finite-time terms, the observers' fractional
injection and the law's sliding term. Channels are stepped yaw first (its acceleration enters
d_known), then z (it sets the thrust), then xy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcu.control.backstepping import chain_gains, second_order_gains
from fcu.control.control_types import ControlOutput, ModelInputs
from fcu.control.flat_estimators import make_estimator
from fcu.control.flat_gains import FlatGains
from fcu.control.flatness import (
    euler_accel_to_tau,
    flat_attitude,
    horizontal_acceleration,
    horizontal_jerk,
    known_snap,
    rotate_m,
    tau_to_euler_accel,
)
from fcu.control.thrust_prefilter import ThrustPrefilter
from fcu.guidance.reference import FlatReference
from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.frames import enu_acceleration_mps2
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.vehicle import VehicleParams

SLIDING_DELTA = 1e-6  # regularisation of sig(w) in the sliding term (CONTROL.md §4)
THRUST_FLOOR_MPS2 = 1e-3  # B = T M(psi) is inverted; T never gets near 0 with u1_min > 0


@dataclass(frozen=True, slots=True)
class ChannelLaw:
    """u = sum K_i e_i + k_s sig(sliding . e) - d_hat + r^(n), with e_i = r^(i-1) - x_i_hat."""

    e_gains: tuple[float, ...]
    sliding_row: tuple[float, ...]
    sliding_gain: float
    sliding_power: float

    def __call__(self, errors: tuple[float, ...]) -> float:
        u = 0.0
        s = 0.0
        for k, r, e in zip(self.e_gains, self.sliding_row, errors):
            u += k * e
            s += r * e
        if self.sliding_gain:
            u += (
                self.sliding_gain
                * s
                * (s * s + SLIDING_DELTA * SLIDING_DELTA) ** (0.5 * (self.sliding_power - 1.0))
            )
        return u


def backstepping_laws(gains: FlatGains) -> tuple[ChannelLaw, ChannelLaw, ChannelLaw]:
    """(xy, z, yaw) laws of the FESO controller: (12) with corrected k3, and §6, with every
    c_i and k5 of a channel equal to its control bandwidth (:class:`FlatGains`)."""
    chain = chain_gains(*gains.xy_backstepping)
    xy = ChannelLaw(chain.e_gains, chain.T[3], gains.xy_ks, gains.sliding_power)

    def second(c1: float, k5: float, ks: float) -> ChannelLaw:
        a, b = second_order_gains(c1, k5)
        # u = a v1 + b v2 with v1 = e1, v2 = c1 e1 + e2
        return ChannelLaw((a + b * c1, b), (c1, 1.0), ks, gains.sliding_power)

    wz, wyaw = gains.z_control_rad_s, gains.yaw_control_rad_s
    return (
        xy,
        second(wz, wz, gains.z_ks),
        second(wyaw, wyaw, gains.yaw_ks),
    )


def ladrc_laws(gains: FlatGains) -> tuple[ChannelLaw, ChannelLaw, ChannelLaw]:
    """(xy, z, yaw) laws of the LADRC baseline: the FESO's linear part, no sliding term.

    The gains on the errors are exactly those of :func:`backstepping_laws` (the same
    closed-loop poles), so LADRC and FESO differ only in the finite-time terms: the sliding
    term of the law and the fractional injection of the observers.
    """
    linear = tuple(
        ChannelLaw(law.e_gains, (0.0,) * len(law.e_gains), 0.0, law.sliding_power)
        for law in backstepping_laws(gains)
    )
    return linear[0], linear[1], linear[2]


def _limited(x: float, y: float, limit: float) -> tuple[float, float]:
    """(x, y) scaled down to the length ``limit`` if longer (the direction is kept)."""
    norm = math.hypot(x, y)
    if norm <= limit:
        return x, y
    scale = limit / norm
    return x * scale, y * scale


def _clamp(value: float, limit_low: float, limit_high: float) -> tuple[float, bool]:
    if value > limit_high:
        return limit_high, True
    if value < limit_low:
        return limit_low, True
    return value, False


@fast_init
@dataclass(frozen=True, slots=True)
class FlatTrace:
    """What one step of the flat controller computed, for the log (built only when tracing).

    Errors are reference minus the observer's estimate (w1..w4 of CONTROL.md: position, velocity,
    acceleration, jerk per horizontal axis; position and velocity for z and yaw). Virtual
    controls are the channel laws' outputs: snap for x/y, acceleration for z and yaw.
    """

    error_x: tuple[float, float, float, float]
    error_y: tuple[float, float, float, float]
    error_z: tuple[float, float]
    error_yaw: tuple[float, float]
    virtual_xy_mps4: tuple[float, float]
    known_snap_mps4: tuple[float, float]
    virtual_z_mps2: float
    thrust_cmd_mps2: float
    thrust_mps2: float
    virtual_yaw_rad_s2: float


class FlatController:
    """Flat inversion + extended state observers + a per-channel tracking law.

    ``kind`` is "feso" (fractional observers, backstepping with sliding mode) or "ladrc"
    (linear observers, bandwidth-parameterised linear law).
    """

    def __init__(self, kind: str, vehicle: VehicleParams, gains: FlatGains, dt_s: float) -> None:
        if kind not in ("feso", "ladrc"):
            raise ValueError(f"unknown flat controller {kind!r} (known: feso, ladrc)")
        self.name = kind
        self.vehicle = vehicle
        self.gains = gains
        self.dt_s = dt_s
        fractional = kind == "feso"
        self.law_xy, self.law_z, self.law_yaw = (
            backstepping_laws(gains) if fractional else ladrc_laws(gains)
        )

        self.estimator = make_estimator(gains, dt_s, fractional=fractional)
        self._pos_err_max_m, self._vel_err_max_mps = gains.xy_error_limits(vehicle.gravity_mps2)
        self.prefilter = ThrustPrefilter(gains.prefilter_rad_s, dt_s, vehicle.gravity_mps2)
        self._feedforward = gains.feedforward >= 0.5
        self._started = False
        self._last_output: ControlOutput | None = None
        self.rejected_inputs = 0  # steps whose navigation or reference held a non-number
        self.numeric_faults = 0  # steps whose arithmetic failed or gave a non-number
        self.tracing = False  # set by a logging caller: then ``trace`` is filled every step
        self.trace: FlatTrace | None = None
        # the channels' estimates of the last step (x, y: p..w''; z, yaw: value, rate, w)
        self.channel_estimates: tuple[tuple[float, ...], ...] | None = None

    def _start(self, nav: VehicleState) -> None:
        self.estimator.start(nav)
        self._started = True

    def update(
        self,
        t_s: float,
        nav: VehicleState,
        ref: FlatReference,
        accel_frd_mps2: Vec3 | None = None,
    ) -> ControlOutput:
        """One control step at simulated time ``t_s`` (the controller keeps no other clock).

        ``accel_frd_mps2`` is this step's accelerometer sample (specific force, body FRD), used
        by the aided estimator; None: no sample this step. No exception leaves this method:
        a non-finite input is rejected and a step whose arithmetic fails (a runaway estimate
        in a diverging flight) is counted; both return the last good output.
        """
        del t_s  # the rate group calls this every dt_s of simulated time
        # a NaN or inf anywhere makes the sum non-finite (so do finite values near 1e308,
        # which are garbage too): one check instead of thirty
        if not math.isfinite(
            sum(nav.pos_enu_m) + sum(nav.vel_enu_mps) + sum(nav.euler_rad)
            + sum(nav.euler_rate_rad_s) + sum(ref.pos_enu_m) + sum(ref.vel_enu_mps)
            + sum(ref.acc_enu_mps2) + sum(ref.jerk_enu_mps3) + sum(ref.snap_enu_mps4)
            + ref.yaw_rad + ref.yaw_rate_rad_s + ref.yaw_acc_rad_s2
        ):  # fmt: skip
            self.rejected_inputs += 1
            return self._held()
        try:
            out = self._step(nav, ref, accel_frd_mps2)
        except (ArithmeticError, ValueError):  # math.tan/cos/pow of a runaway estimate
            out = None
        inputs = out.inputs if out is not None else None
        if inputs is None or not math.isfinite(
            inputs.u1_mps2 + inputs.u2_rad_s2 + inputs.u3_rad_s2 + inputs.u4_rad_s2
        ):
            # the estimates ran away (a diverging flight): hold the last command, count it,
            # and start the estimators again from the next fix
            self.numeric_faults += 1
            self._started = False
            self.prefilter.reset(self.vehicle.gravity_mps2)
            return self._held()
        self._last_output = out
        return out

    def _held(self) -> ControlOutput:
        """The last good output; before the first, level hover thrust."""
        if self._last_output is not None:
            return self._last_output
        return ControlOutput(
            ModelInputs(self.vehicle.gravity_mps2, 0.0, 0.0, 0.0), (False,) * 4, None
        )

    def _step(
        self, nav: VehicleState, ref: FlatReference, accel_frd_mps2: Vec3 | None
    ) -> ControlOutput:
        if not self._started:
            self._start(nav)
        veh = self.vehicle
        g = veh.gravity_mps2
        phi, theta, psi = nav.euler_rad
        dphi, dtheta, dpsi = nav.euler_rate_rad_s
        est = self.estimator
        acc = None
        if accel_frd_mps2 is not None and all(map(math.isfinite, accel_frd_mps2)):
            acc = enu_acceleration_mps2(nav.euler_rad, accel_frd_mps2, g)

        # yaw channel: psi'' = u4 + w_psi
        q = est.yaw(nav)
        u4 = (
            self.law_yaw((ref.yaw_rad - q[0], ref.yaw_rate_rad_s - q[1]))
            - q[2]
            + ref.yaw_acc_rad_s2
        )
        lim = veh.ang_acc_max_yaw_rad_s2
        u4, sat4 = _clamp(u4, -lim, lim)
        est.yaw_applied(u4)
        ddpsi = u4 + q[2]

        # z channel: z'' = tau_z + w_z, thrust through the prefilter
        qz = est.z(nav, acc, self.prefilter.thrust - g)
        tau_z = (
            self.law_z((ref.pos_enu_m[2] - qz[0], ref.vel_enu_mps[2] - qz[1]))
            - qz[2]
            + ref.acc_enu_mps2[2]
        )
        tilt = math.cos(theta) * math.cos(phi)
        thrust_cmd, sat_cmd = _clamp(tau_z + g, veh.u1_min_mps2 * tilt, veh.u1_max_mps2 * tilt)
        pre = self.prefilter
        thrust, thrust_dot = pre.thrust, pre.thrust_dot
        thrust_ddot = pre.second_derivative(thrust_cmd)
        u1, sat_out = _clamp(thrust / tilt, veh.u1_min_mps2, veh.u1_max_mps2)
        # the demand is limited before the prefilter, so its output alone never shows it
        sat1 = sat_cmd or sat_out
        thrust = max(u1 * tilt, THRUST_FLOOR_MPS2)  # what the rotors really give, vertically
        est.z_applied(thrust - g)
        pre.advance(thrust_cmd)

        # xy channel: p'''' = T M(psi) tau + d_known + w''
        att = flat_attitude(phi, theta, dphi, dtheta)
        if self._feedforward:
            dk = known_snap(att, psi, dpsi, ddpsi, thrust, thrust_dot, thrust_ddot)
        else:
            dk = (0.0, 0.0)
        f_xy = horizontal_acceleration(att, psi, thrust)
        f_dot_xy = horizontal_jerk(att, psi, dpsi, thrust, thrust_dot)
        px, py = est.xy(nav, acc, f_xy, f_dot_xy)
        r0, r1, r2, r3, r4 = (
            ref.pos_enu_m,
            ref.vel_enu_mps,
            ref.acc_enu_mps2,
            ref.jerk_enu_mps3,
            ref.snap_enu_mps4,
        )
        law = self.law_xy
        ex, ey = _limited(r0[0] - px[0], r0[1] - py[0], self._pos_err_max_m)
        evx, evy = _limited(r1[0] - px[1], r1[1] - py[1], self._vel_err_max_mps)
        vx = law((ex, evx, r2[0] - px[2], r3[0] - px[3])) - px[4] + r4[0] - dk[0]
        vy = law((ey, evy, r2[1] - py[2], r3[1] - py[3])) - py[4] + r4[1] - dk[1]
        mvx, mvy = rotate_m(psi, vx, vy)
        phi_dd, theta_dd = tau_to_euler_accel(att, dphi, dtheta, mvx / thrust, mvy / thrust)
        lim = veh.ang_acc_max_rp_rad_s2
        u2, sat2 = _clamp(phi_dd + veh.damping_roll_per_s * dphi, -lim, lim)
        u3, sat3 = _clamp(theta_dd + veh.damping_pitch_per_s * dtheta, -lim, lim)
        # anti-windup: the observers are driven by the input that is really applied
        tau1, tau2 = euler_accel_to_tau(
            att,
            dphi,
            dtheta,
            u2 - veh.damping_roll_per_s * dphi,
            u3 - veh.damping_pitch_per_s * dtheta,
        )
        bx, by = rotate_m(psi, thrust * tau1, thrust * tau2)
        est.xy_applied((bx + dk[0], by + dk[1]), f_xy, f_dot_xy)

        fx, fy = f_xy
        out = ControlOutput(
            ModelInputs(u1, u2, u3, u4),
            (sat1, sat2, sat3, sat4),
            (px[2] - fx, py[2] - fy, qz[2]),
        )
        if self.tracing:
            self.channel_estimates = (px, py, qz, q)
            self.trace = FlatTrace(
                (r0[0] - px[0], r1[0] - px[1], r2[0] - px[2], r3[0] - px[3]),
                (r0[1] - py[0], r1[1] - py[1], r2[1] - py[2], r3[1] - py[3]),
                (ref.pos_enu_m[2] - qz[0], ref.vel_enu_mps[2] - qz[1]),
                (ref.yaw_rad - q[0], ref.yaw_rate_rad_s - q[1]),
                (vx, vy),
                (dk[0], dk[1]),
                tau_z,
                thrust_cmd,
                thrust,
                u4,
            )
        return out
