"""The flat inversion of CONTROL.md §3: maps and their inverses agree for any attitude and yaw."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fcu.control.flatness import (
    euler_accel_to_tau,
    flat_attitude,
    horizontal_acceleration,
    known_snap,
    rotate_m,
    tau_to_euler_accel,
)

ROUND_TRIP_TOL = 1e-9  # acceptance figure of the issue; double precision gives ~1e-14


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20260214)


def test_euler_accel_and_tau_round_trip(rng: np.random.Generator) -> None:
    """Given random attitudes up to 60 deg, rates and accelerations, when (phi'', theta'') is
    mapped to tau = eps'' and back, then the original accelerations return to 1e-9."""
    for _ in range(500):
        phi, theta = rng.uniform(-1.05, 1.05, 2)
        dphi, dtheta = rng.uniform(-3, 3, 2)
        acc = rng.uniform(-10, 10, 2)
        att = flat_attitude(phi, theta, dphi, dtheta)
        tau = euler_accel_to_tau(att, dphi, dtheta, *acc)
        back = tau_to_euler_accel(att, dphi, dtheta, *tau)
        assert back == pytest.approx(tuple(acc), abs=ROUND_TRIP_TOL)


def test_m_psi_is_its_own_inverse(rng: np.random.Generator) -> None:
    """Given any yaw, M(psi) applied twice is the identity (so B^-1 = M / T)."""
    for psi, vx, vy in rng.uniform(-7, 7, (200, 3)):
        assert rotate_m(psi, *rotate_m(psi, vx, vy)) == pytest.approx((vx, vy), abs=1e-12)


def _motion(t: float, c: np.ndarray) -> tuple[float, ...]:
    """A smooth test motion: phi, theta, psi, T and their first two derivatives."""
    vals = []
    for a, b, w in c:
        vals.append(
            (a + b * math.sin(w * t), b * w * math.cos(w * t), -b * w * w * math.sin(w * t))
        )
    return tuple(v for triple in vals for v in triple)


def test_snap_equals_b_tau_plus_d_known_along_a_motion(rng: np.random.Generator) -> None:
    """Given a smooth attitude, yaw and thrust history, when f_xy = T M(psi) eps is
    differentiated twice numerically, then it equals B(psi) eps'' + d_known (the exact
    general-yaw form of eq. (5) with the paper's errors corrected)."""
    for _ in range(20):
        # rows: (offset, amplitude, frequency) of phi, theta, psi, T
        c = np.column_stack(
            [
                rng.uniform([-0.3, -0.3, -3, 3.5], [0.3, 0.3, 3, 4.0]),
                rng.uniform([0.05, 0.05, 0.1, 0.1], [0.3, 0.3, 1.0, 0.5]),
                rng.uniform(0.5, 2.0, 4),
            ]
        )
        t0, h = rng.uniform(0, 5), 1e-3

        def f(t: float, c: np.ndarray = c) -> np.ndarray:
            phi, _, _, theta, _, _, psi, _, _, thrust, _, _ = _motion(t, c)
            att = flat_attitude(phi, theta, 0.0, 0.0)
            return np.array(horizontal_acceleration(att, psi, thrust))

        # fourth-order central second difference: error O(h^4 * f^(6)) ~ 1e-11
        f_ddot = (-f(t0 + 2 * h) + 16 * f(t0 + h) - 30 * f(t0) + 16 * f(t0 - h) - f(t0 - 2 * h)) / (
            12 * h * h
        )
        phi, dphi, ddphi, theta, dtheta, ddtheta, psi, dpsi, ddpsi, thr, dthr, ddthr = _motion(
            t0, c
        )
        att = flat_attitude(phi, theta, dphi, dtheta)
        tau1, tau2 = euler_accel_to_tau(att, dphi, dtheta, ddphi, ddtheta)
        b_tau = rotate_m(psi, thr * tau1, thr * tau2)
        dk = known_snap(att, psi, dpsi, ddpsi, thr, dthr, ddthr)
        predicted = np.array(b_tau) + np.array(dk)
        # 1e-6 m/s^4 bounds the finite-difference round-off (~eps * |f| / h^2 = 1e-9)
        assert np.allclose(f_ddot, predicted, atol=1e-6), (f_ddot, predicted)


def test_eps_derivatives_match_finite_differences(rng: np.random.Generator) -> None:
    """Given an attitude moving at constant rates, eps' from flat_attitude is d(eps)/dt."""
    for phi, theta, dphi, dtheta in rng.uniform(-0.8, 0.8, (100, 4)):
        h = 1e-6
        ahead = flat_attitude(phi + h * dphi, theta + h * dtheta, 0, 0)
        behind = flat_attitude(phi - h * dphi, theta - h * dtheta, 0, 0)
        att = flat_attitude(phi, theta, dphi, dtheta)
        # central difference error O(h^2) ~ 1e-12, round-off ~1e-10
        assert (ahead.eps1 - behind.eps1) / (2 * h) == pytest.approx(att.eps1_dot, abs=1e-7)
        assert (ahead.eps2 - behind.eps2) / (2 * h) == pytest.approx(att.eps2_dot, abs=1e-7)


def test_level_hover_gives_no_horizontal_acceleration() -> None:
    """Given level attitude at any yaw, the thrust has no horizontal component."""
    att = flat_attitude(0.0, 0.0, 0.0, 0.0)
    assert horizontal_acceleration(att, 1.234, 3.711) == (0.0, 0.0)


def test_positive_roll_tilts_thrust_toward_minus_y_at_zero_yaw() -> None:
    """Given psi = 0 and a small positive roll, the thrust pushes toward -y in ENU (B0 =
    diag(T, -T))."""
    att = flat_attitude(0.1, 0.0, 0.0, 0.0)
    fx, fy = horizontal_acceleration(att, 0.0, 3.711)
    assert fx == pytest.approx(0.0, abs=1e-15)
    assert fy < 0.0
