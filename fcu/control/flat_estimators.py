"""What the flat controllers' channel laws see of the vehicle: their two estimators.

Both give each step, per channel, the estimates the laws of CONTROL.md §4-§6 are written on:
x and y: position, velocity, acceleration, jerk and the snap-level disturbance w''; z:
altitude, climb rate and the acceleration-level disturbance w_z; yaw: angle, rate and the
angular-acceleration disturbance. ``FLT_OBS_SRC`` picks one:

* **0, position only** (:class:`PositionOnlyEstimator`, the paper): one extended state
  observer per channel on the measured position (yaw angle) alone, chains of 5 (x, y) and
  3 (z, yaw) states. Every derivative and the disturbance are reconstructed from the fix, so
  the fix's noise reaches the disturbance through up to four differentiations at omega_o.
* **1, aided** (:class:`AidedEstimator`, beyond the paper): the FCU also measures velocity,
  attitude, rates and the accelerometer's specific force, and uses them:

  - acceleration and jerk come from the flat map: p'' = f + w and p''' = f' + w', where the
    thrust's acceleration f = T M(psi) eps and its rate f' follow from the measured attitude
    and rates and the thrust prefilter's T, T' (:mod:`fcu.control.flatness`);
  - the disturbance is measured: the accelerometer gives the vehicle's acceleration (specific
    force rotated to ENU by the measured attitude, plus gravity), and the acceleration minus
    the modelled thrust acceleration over the same step is w. A second-order (z) or third-order
    (x, y: w, w', w'') extended state observer on that measurement, FESO or linear, gives w and
    the derivatives the snap-level law needs; the FESO keeps its finite-time injection on this
    innovation (its reference scale ESO_EREF_ACC in m/s^2). An attitude error of 1 degree is
    g_m sin(1 deg) = 0.065 m/s^2 of false disturbance; the thrust model's errors (mass, lag)
    are part of w, which is what the observer is for;
  - position and velocity are the fix blended with the inertial path: predicted with the
    estimated acceleration f + w, pulled toward the fix with first-order bandwidths FLT_POS_W
    and FLT_VEL_W (a complementary filter: the fix's noise above those bandwidths is left out,
    the inertial path's drift below them is corrected);
  - yaw: the angle is measured; a second-order observer on the measured yaw rate with the
    applied u4 gives the rate and the yaw disturbance.

Each step is a current estimator, as the observers are: correct with this step's
measurements, let the laws use the corrected estimate, then predict with what was applied.
"""

from __future__ import annotations

import math
from collections import deque

from fcu.control.flat_gains import FlatGains
from fcu.control.observer import ExtendedStateObserver, design_observer
from sim_bridge.common.state import Vec3, VehicleState

Chain5 = tuple[float, float, float, float, float]  # p, v, a, j and the snap disturbance w''
Chain3 = tuple[float, float, float]


def _observer(
    order: int,
    bandwidth_rad_s: float,
    gains: FlatGains,
    dt_s: float,
    *,
    error_ref: float,
    delta_min: float,
    fractional: bool,
) -> ExtendedStateObserver:
    design = design_observer(
        order,
        bandwidth_rad_s,
        dt_s,
        alpha=gains.eso_alpha,
        error_ref_m=error_ref,
        delta_min=delta_min,
        fractional=fractional,
    )
    return ExtendedStateObserver(design)


def _innovations(
    *observers: ExtendedStateObserver,
) -> tuple[float, float, float, float]:
    x, y, z, yaw = (o.innovation for o in observers)
    return x, y, z, yaw


class PositionOnlyEstimator:
    """FLT_OBS_SRC = 0: extended state observers on position and yaw alone (the paper)."""

    def __init__(self, gains: FlatGains, dt_s: float, *, fractional: bool) -> None:
        def chain(order: int, bandwidth: float) -> ExtendedStateObserver:
            return _observer(
                order,
                bandwidth,
                gains,
                dt_s,
                error_ref=gains.eso_err_ref_m,
                delta_min=gains.eso_delta_min_m,
                fractional=fractional,
            )

        self.obs_x = chain(5, gains.eso_xy_rad_s)
        self.obs_y = chain(5, gains.eso_xy_rad_s)
        self.obs_z = chain(3, gains.eso_z_rad_s)
        self.obs_yaw = chain(3, gains.eso_yaw_rad_s)

    def start(self, nav: VehicleState) -> None:
        (x, y, z), (vx, vy, vz) = nav.pos_enu_m, nav.vel_enu_mps
        self.obs_x.reset([x, vx, 0.0, 0.0, 0.0])
        self.obs_y.reset([y, vy, 0.0, 0.0, 0.0])
        self.obs_z.reset([z, vz, 0.0])
        self.obs_yaw.reset([nav.euler_rad[2], nav.euler_rate_rad_s[2], 0.0])

    def innovations(self) -> tuple[float, float, float, float]:
        """This step's x, y, z, yaw innovations: fix minus prediction (m, m, m, rad)."""
        return _innovations(self.obs_x, self.obs_y, self.obs_z, self.obs_yaw)

    def yaw(self, nav: VehicleState) -> Chain3:
        q = self.obs_yaw.correct(nav.euler_rad[2])
        return q[0], q[1], q[2]

    def yaw_applied(self, u4: float) -> None:
        self.obs_yaw.predict(u4)

    def z(self, nav: VehicleState, acc_enu_mps2: Vec3 | None, thrust_acc_z_mps2: float) -> Chain3:
        del acc_enu_mps2, thrust_acc_z_mps2  # position only
        q = self.obs_z.correct(nav.pos_enu_m[2])
        return q[0], q[1], q[2]

    def z_applied(self, thrust_acc_z_mps2: float) -> None:
        """``thrust_acc_z_mps2``: the applied vertical thrust acceleration minus gravity."""
        self.obs_z.predict(thrust_acc_z_mps2)

    def xy(
        self,
        nav: VehicleState,
        acc_enu_mps2: Vec3 | None,
        f_xy: tuple[float, float],
        f_dot_xy: tuple[float, float],
    ) -> tuple[Chain5, Chain5]:
        del acc_enu_mps2, f_xy, f_dot_xy  # position only
        px = self.obs_x.correct(nav.pos_enu_m[0])
        py = self.obs_y.correct(nav.pos_enu_m[1])
        return (px[0], px[1], px[2], px[3], px[4]), (py[0], py[1], py[2], py[3], py[4])

    def xy_applied(
        self,
        snap_input: tuple[float, float],
        f_xy: tuple[float, float],
        f_dot_xy: tuple[float, float],
    ) -> None:
        """``snap_input``: B tau + d_known as applied; ``f_xy``, ``f_dot_xy``: the thrust's
        horizontal acceleration and its rate now (unused here)."""
        del f_xy, f_dot_xy
        self.obs_x.predict(snap_input[0])
        self.obs_y.predict(snap_input[1])


class KinematicFilter:
    """Position and velocity of one axis: the inertial path corrected toward the fix.

    predict: p += v dt + a dt^2 / 2, v += a dt with the estimated acceleration a. A fix is
    fused when it is new (a fix held between updates repeats its values bit for bit, so a
    repeat is not fused again), against the estimate of ``delay_steps`` steps ago (the fix's
    latency, FLT_FIX_DELAY, as EKF2 fuses on a delayed horizon): p += k_p (p_fix - p_then),
    v += k_v (v_fix - v_then), k = 1 - exp(-omega T) with T the time since the last fix.
    The correction moves the whole stored track with the estimate, so the next fix is
    compared with what the estimate is now believed to have been. The error dynamics are
    triangular, so any positive bandwidths are stable.
    """

    def __init__(self, pos_rad_s: float, vel_rad_s: float, dt_s: float, delay_steps: int) -> None:
        self._wp = pos_rad_s
        self._wv = vel_rad_s
        self._dt = dt_s
        self._delay = delay_steps
        self.pos = 0.0
        self.vel = 0.0
        # the track before corrections (estimate minus the corrections summed so far), newest
        # last: the estimate of j steps ago is _track[-1 - j] plus the corrections of now
        self._track: deque[tuple[float, float]] = deque(maxlen=delay_steps + 1)
        self._sum_dp = 0.0
        self._sum_dv = 0.0
        self._last_fix: tuple[float, float] | None = None
        self._steps_since_fix = 0

    def reset(self, pos: float, vel: float) -> None:
        self.pos, self.vel = pos, vel
        self._track.clear()
        self._sum_dp = self._sum_dv = 0.0
        self._last_fix = (pos, vel)
        self._steps_since_fix = 0

    def correct(self, pos_fix: float, vel_fix: float) -> tuple[float, float]:
        self._steps_since_fix += 1
        self._track.append((self.pos - self._sum_dp, self.vel - self._sum_dv))
        fix = (pos_fix, vel_fix)
        if fix == self._last_fix:
            return self.pos, self.vel
        self._last_fix = fix
        span = self._steps_since_fix * self._dt
        self._steps_since_fix = 0
        then_p, then_v = self._track[0]
        dp = (1.0 - math.exp(-self._wp * span)) * (pos_fix - then_p - self._sum_dp)
        dv = (1.0 - math.exp(-self._wv * span)) * (vel_fix - then_v - self._sum_dv)
        self.pos += dp
        self.vel += dv
        self._sum_dp += dp
        self._sum_dv += dv
        return self.pos, self.vel

    def predict(self, acc: float) -> None:
        dt = self._dt
        self.pos += dt * (self.vel + 0.5 * dt * acc)
        self.vel += dt * acc


class AidedEstimator:
    """FLT_OBS_SRC = 1: position, velocity, attitude, rates and the accelerometer (module doc).

    ``acc_enu_mps2`` None (no accelerometer sample this step) leaves the disturbance observers
    on their prediction.
    """

    def __init__(self, gains: FlatGains, dt_s: float, *, fractional: bool) -> None:
        def disturbance(order: int, bandwidth: float) -> ExtendedStateObserver:
            return _observer(
                order,
                bandwidth,
                gains,
                dt_s,
                error_ref=gains.eso_err_ref_mps2,
                delta_min=0.0,
                fractional=fractional,
            )

        wp, wv = gains.fusion_pos_rad_s, gains.fusion_vel_rad_s
        delay = round(gains.fix_delay_s / dt_s)
        self.kin = (
            KinematicFilter(wp, wv, dt_s, delay),
            KinematicFilter(wp, wv, dt_s, delay),
            KinematicFilter(wp, wv, dt_s, delay),
        )
        self.dist_x = disturbance(3, gains.eso_xy_rad_s)
        self.dist_y = disturbance(3, gains.eso_xy_rad_s)
        self.dist_z = disturbance(2, gains.eso_z_rad_s)
        # the yaw observer's innovation is a rate: its scale is ESO_EREF read as rad/s
        self.obs_yaw = _observer(
            2,
            gains.eso_yaw_rad_s,
            gains,
            dt_s,
            error_ref=gains.eso_err_ref_m,
            delta_min=0.0,
            fractional=fractional,
        )
        self._dt = dt_s
        # the modelled thrust acceleration (ENU, gravity included in z) over the step that
        # ends at the next sample; None before the first step was applied
        self._thrust_acc: Vec3 | None = None
        self._thrust_z = 0.0

    def start(self, nav: VehicleState) -> None:
        for kin, p, v in zip(self.kin, nav.pos_enu_m, nav.vel_enu_mps):
            kin.reset(p, v)
        self.dist_x.reset([0.0, 0.0, 0.0])
        self.dist_y.reset([0.0, 0.0, 0.0])
        self.dist_z.reset([0.0, 0.0])
        self.obs_yaw.reset([nav.euler_rate_rad_s[2], 0.0])
        self._thrust_acc = None

    def _measured(
        self, obs: ExtendedStateObserver, acc: Vec3 | None, axis: int, thrust_acc_now: float
    ) -> list[float]:
        """Correct ``obs`` with the disturbance the accelerometer shows on ``axis``.

        The sample is the mean acceleration over the step that ended now, so it measures the
        mean of w over that step, w - w' dt / 2 + w'' dt^2 / 6 in the observer's prediction:
        the difference is added back before the point correction. At the first sample no
        step has been applied yet: the disturbance starts at the acceleration minus this
        step's thrust acceleration ``thrust_acc_now`` (the vehicle starts unaccelerated in a
        trimmed hover, or on the ground, where this is the ground's reaction).
        """
        if acc is None:
            return obs.coast()
        if self._thrust_acc is None:
            obs.reset([acc[axis] - thrust_acc_now] + [0.0] * (obs.design.order - 1))
            return obs.coast()
        pred = obs.predicted
        dt = self._dt
        to_point = 0.5 * dt * pred[1]
        if len(pred) > 2:
            to_point -= (dt * dt / 6.0) * pred[2]
        return obs.correct(acc[axis] - self._thrust_acc[axis] + to_point)

    def innovations(self) -> tuple[float, float, float, float]:
        """This step's x, y, z disturbance innovations (measured minus predicted w, m/s^2)
        and the yaw-rate innovation (rad/s)."""
        return _innovations(self.dist_x, self.dist_y, self.dist_z, self.obs_yaw)

    def yaw(self, nav: VehicleState) -> Chain3:
        q = self.obs_yaw.correct(nav.euler_rate_rad_s[2])
        return nav.euler_rad[2], q[0], q[1]

    def yaw_applied(self, u4: float) -> None:
        self.obs_yaw.predict(u4)

    def z(self, nav: VehicleState, acc_enu_mps2: Vec3 | None, thrust_acc_z_mps2: float) -> Chain3:
        """``thrust_acc_z_mps2``: this step's vertical thrust acceleration minus gravity as
        the prefilter holds it (used at the first sample only)."""
        z, vz = self.kin[2].correct(nav.pos_enu_m[2], nav.vel_enu_mps[2])
        w = self._measured(self.dist_z, acc_enu_mps2, 2, thrust_acc_z_mps2)[0]
        return z, vz, w

    def z_applied(self, thrust_acc_z_mps2: float) -> None:
        """``thrust_acc_z_mps2``: the applied vertical thrust acceleration minus gravity."""
        self.kin[2].predict(thrust_acc_z_mps2 + self.dist_z.estimate[0])
        self.dist_z.predict(0.0)
        self._thrust_z = thrust_acc_z_mps2

    def xy(
        self,
        nav: VehicleState,
        acc_enu_mps2: Vec3 | None,
        f_xy: tuple[float, float],
        f_dot_xy: tuple[float, float],
    ) -> tuple[Chain5, Chain5]:
        out = []
        for axis, obs in ((0, self.dist_x), (1, self.dist_y)):
            p, v = self.kin[axis].correct(nav.pos_enu_m[axis], nav.vel_enu_mps[axis])
            w = self._measured(obs, acc_enu_mps2, axis, f_xy[axis])
            out.append((p, v, f_xy[axis] + w[0], f_dot_xy[axis] + w[1], w[2]))
        return out[0], out[1]

    def xy_applied(
        self,
        snap_input: tuple[float, float],
        f_xy: tuple[float, float],
        f_dot_xy: tuple[float, float],
    ) -> None:
        """Predict with the thrust's horizontal acceleration ``f_xy`` and its rate ``f_dot_xy``
        as applied now (the snap-level ``snap_input`` is not needed: f carries it)."""
        del snap_input
        half = 0.5 * self._dt
        mid = []
        for axis, obs in ((0, self.dist_x), (1, self.dist_y)):
            f_mid = f_xy[axis] + half * f_dot_xy[axis]
            w, w_dot = obs.estimate[0], obs.estimate[1]
            self.kin[axis].predict(f_mid + w + half * w_dot)
            mid.append(f_mid)
        self.dist_x.predict(0.0)
        self.dist_y.predict(0.0)
        self._thrust_acc = (mid[0], mid[1], self._thrust_z)


FlatEstimator = PositionOnlyEstimator | AidedEstimator


def make_estimator(gains: FlatGains, dt_s: float, *, fractional: bool) -> FlatEstimator:
    """The estimator ``gains.observer_source`` selects."""
    if gains.aided:
        return AidedEstimator(gains, dt_s, fractional=fractional)
    return PositionOnlyEstimator(gains, dt_s, fractional=fractional)
