"""Euler-angle kinematics of the rigid body (ZYX, body FLU), shared by both mixer sides.

omega_flu = W(eta) eta_dot. The body torque that produces the Euler accelerations eta_ddot is
tau = J (W eta_ddot + W_dot eta_dot) + omega x J omega (CONTROL.md §2.1); its inverse recovers
eta_ddot from a torque. Both directions live here so they stay exact inverses.
"""

from __future__ import annotations

import math

from sim_bridge.common.state import Vec3


def euler_rates_to_body_rates_flu(euler_rad: Vec3, euler_rate_rad_s: Vec3) -> Vec3:
    """Body angular rate omega (FLU, rad/s) from ZYX Euler angles and their rates (rad/s).

    omega = W(eta) eta_dot with W = [[1, 0, -s_theta], [0, c_phi, s_phi c_theta],
    [0, -s_phi, c_phi c_theta]]; yaw does not enter W.
    """
    phi, theta, _ = euler_rad
    dphi, dtheta, dpsi = euler_rate_rad_s
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return (
        dphi - st * dpsi,
        cp * dtheta + sp * ct * dpsi,
        -sp * dtheta + cp * ct * dpsi,
    )


def body_rates_flu_to_euler_rates(euler_rad: Vec3, omega_flu_rad_s: Vec3) -> Vec3:
    """ZYX Euler-angle rates (rad/s) from the body angular rate omega (FLU, rad/s).

    eta_dot = W(eta)^-1 omega, the inverse of ``euler_rates_to_body_rates_flu``; singular at
    theta = +-pi/2 (gimbal lock), where psi_dot is not defined.
    """
    phi, theta, _ = euler_rad
    wx, wy, wz = omega_flu_rad_s
    sp, cp = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    tt = math.sin(theta) / ct
    return (
        wx + sp * tt * wy + cp * tt * wz,
        cp * wy - sp * wz,
        (sp * wy + cp * wz) / ct,
    )


def euler_accel_to_torque_flu(
    euler_rad: Vec3, euler_rate_rad_s: Vec3, euler_acc_rad_s2: Vec3, inertia_kgm2: Vec3
) -> Vec3:
    """Body torque (FLU, N m) that gives the Euler-angle accelerations ``euler_acc_rad_s2``."""
    phi, theta, _ = euler_rad
    dphi, dtheta, dpsi = euler_rate_rad_s
    a1, a2, a3 = euler_acc_rad_s2
    jx, jy, jz = inertia_kgm2
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    wx, wy, wz = euler_rates_to_body_rates_flu(euler_rad, euler_rate_rad_s)
    # W eta_ddot + W_dot eta_dot
    ax = a1 - st * a3 - ct * dtheta * dpsi
    ay = cp * a2 + sp * ct * a3 - sp * dphi * dtheta + (cp * ct * dphi - sp * st * dtheta) * dpsi
    az = -sp * a2 + cp * ct * a3 - cp * dphi * dtheta - (sp * ct * dphi + cp * st * dtheta) * dpsi
    # J alpha + omega x (J omega)
    return (
        jx * ax + (jz - jy) * wy * wz,
        jy * ay + (jx - jz) * wz * wx,
        jz * az + (jy - jx) * wx * wy,
    )


def torque_flu_to_euler_accel(
    euler_rad: Vec3, euler_rate_rad_s: Vec3, torque_flu_nm: Vec3, inertia_kgm2: Vec3
) -> Vec3:
    """Euler-angle accelerations produced by the body torque ``torque_flu_nm`` (no damping)."""
    phi, theta, _ = euler_rad
    dphi, dtheta, dpsi = euler_rate_rad_s
    jx, jy, jz = inertia_kgm2
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    wx, wy, wz = euler_rates_to_body_rates_flu(euler_rad, euler_rate_rad_s)
    # body angular acceleration alpha = J^-1 (tau - omega x J omega)
    alx = (torque_flu_nm[0] - (jz - jy) * wy * wz) / jx
    aly = (torque_flu_nm[1] - (jx - jz) * wz * wx) / jy
    alz = (torque_flu_nm[2] - (jy - jx) * wx * wy) / jz
    # subtract W_dot eta_dot, then apply W^-1
    bx = alx + ct * dtheta * dpsi
    by = aly + sp * dphi * dtheta - (cp * ct * dphi - sp * st * dtheta) * dpsi
    bz = alz + cp * dphi * dtheta + (sp * ct * dphi + cp * st * dtheta) * dpsi
    tt = st / ct
    return (
        bx + sp * tt * by + cp * tt * bz,
        cp * by - sp * bz,
        (sp * by + cp * bz) / ct,
    )
