"""The flat inversion of CONTROL.md §3 for any yaw.

Horizontal acceleration is f_xy = T M(psi) eps with T = u1 cos(theta) cos(phi) (thrust per mass
projected on the vertical), eps = (tan theta, tan phi / cos theta) and
M(psi) = [[c, s], [s, -c]] (its own inverse). The virtual inputs tau = eps'' enter the snap as
p^(4) = B(psi) tau + d_known + w'', B = T M(psi). This module maps between tau and the Euler
accelerations, and computes the known part d_known from T, T', T'' and the attitude motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.common.fast_init import fast_init


@fast_init
@dataclass(frozen=True, slots=True)
class FlatAttitude:
    """eps and eps' of the current attitude, with the trigonometry the inversion reuses."""

    eps1: float
    eps2: float
    eps1_dot: float
    eps2_dot: float
    tan_phi: float
    tan_theta: float
    sec_phi2: float
    sec_theta: float
    cos_phi2: float
    cos_theta: float


def flat_attitude(phi: float, theta: float, dphi: float, dtheta: float) -> FlatAttitude:
    tp, tt = math.tan(phi), math.tan(theta)
    cp, ct = math.cos(phi), math.cos(theta)
    sec_t = 1.0 / ct
    sec_p2 = 1.0 / (cp * cp)
    eps1_dot = (1.0 + tt * tt) * dtheta
    eps2_dot = sec_p2 * sec_t * dphi + tp * tt * sec_t * dtheta
    return FlatAttitude(tt, tp * sec_t, eps1_dot, eps2_dot, tp, tt, sec_p2, sec_t, cp * cp, ct)


def _coupling(a: FlatAttitude, dphi: float, dtheta: float, theta_ddot: float) -> float:
    """The part of eps2'' that does not depend on phi'' (bracket of CONTROL.md §3)."""
    return (
        2.0 * a.tan_phi * a.sec_phi2 * a.sec_theta * dphi * dphi
        + 2.0 * a.tan_theta * a.sec_phi2 * a.sec_theta * dphi * dtheta
        + a.tan_phi * a.tan_theta * a.sec_theta * theta_ddot
        + a.tan_phi * a.sec_theta * (1.0 + 2.0 * a.tan_theta * a.tan_theta) * dtheta * dtheta
    )


def tau_to_euler_accel(
    a: FlatAttitude, dphi: float, dtheta: float, tau1: float, tau2: float
) -> tuple[float, float]:
    """(phi'', theta'') that give eps1'' = tau1 and eps2'' = tau2."""
    theta_ddot = a.cos_theta * a.cos_theta * tau1 - 2.0 * a.tan_theta * dtheta * dtheta
    phi_ddot = a.cos_phi2 * a.cos_theta * (tau2 - _coupling(a, dphi, dtheta, theta_ddot))
    return phi_ddot, theta_ddot


def euler_accel_to_tau(
    a: FlatAttitude, dphi: float, dtheta: float, phi_ddot: float, theta_ddot: float
) -> tuple[float, float]:
    """(eps1'', eps2'') produced by the Euler accelerations: the forward map."""
    tau1 = (theta_ddot + 2.0 * a.tan_theta * dtheta * dtheta) / (a.cos_theta * a.cos_theta)
    tau2 = phi_ddot / (a.cos_phi2 * a.cos_theta) + _coupling(a, dphi, dtheta, theta_ddot)
    return tau1, tau2


def known_snap(
    a: FlatAttitude,
    psi: float,
    dpsi: float,
    ddpsi: float,
    thrust: float,
    thrust_dot: float,
    thrust_ddot: float,
) -> tuple[float, float]:
    """d_known = T'' M eps + 2 T' (M' eps + M eps') + T (M'' eps + 2 M' eps') (CONTROL.md §3)."""
    s, c = math.sin(psi), math.cos(psi)
    e1, e2, d1, d2 = a.eps1, a.eps2, a.eps1_dot, a.eps2_dot
    # M eps, M eps', and M_prime eps, M_prime eps' with M_prime = [[-s, c], [c, s]]
    me = (c * e1 + s * e2, s * e1 - c * e2)
    med = (c * d1 + s * d2, s * d1 - c * d2)
    mpe = (-s * e1 + c * e2, c * e1 + s * e2)
    mped = (-s * d1 + c * d2, c * d1 + s * d2)
    out = []
    for i in range(2):
        m_dot_eps = dpsi * mpe[i]
        m_ddot_eps = ddpsi * mpe[i] - dpsi * dpsi * me[i]
        m_dot_eps_dot = dpsi * mped[i]
        out.append(
            thrust_ddot * me[i]
            + 2.0 * thrust_dot * (m_dot_eps + med[i])
            + thrust * (m_ddot_eps + 2.0 * m_dot_eps_dot)
        )
    return out[0], out[1]


def horizontal_jerk(
    a: FlatAttitude, psi: float, dpsi: float, thrust: float, thrust_dot: float
) -> tuple[float, float]:
    """f_xy' = T' M eps + T (M' eps + M eps'): the rate of the thrust's horizontal acceleration
    from the attitude's motion and T' (m/s^3, ENU), with M' = psi' dM/dpsi."""
    s, c = math.sin(psi), math.cos(psi)
    e1, e2, d1, d2 = a.eps1, a.eps2, a.eps1_dot, a.eps2_dot
    return (
        thrust_dot * (c * e1 + s * e2) + thrust * (dpsi * (-s * e1 + c * e2) + c * d1 + s * d2),
        thrust_dot * (s * e1 - c * e2) + thrust * (dpsi * (c * e1 + s * e2) + s * d1 - c * d2),
    )


def horizontal_acceleration(a: FlatAttitude, psi: float, thrust: float) -> tuple[float, float]:
    """f_xy = T M(psi) eps: the thrust's horizontal acceleration (m/s^2, ENU)."""
    s, c = math.sin(psi), math.cos(psi)
    return thrust * (c * a.eps1 + s * a.eps2), thrust * (s * a.eps1 - c * a.eps2)


def rotate_m(psi: float, vx: float, vy: float) -> tuple[float, float]:
    """M(psi) v; since M^2 = I this is also M^-1 v."""
    s, c = math.sin(psi), math.cos(psi)
    return c * vx + s * vy, s * vx - c * vy
