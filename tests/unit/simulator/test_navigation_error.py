"""The navigation error of the robustness case (CONTROL.md §9) against its stated statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.common.state import VehicleState
from sim_bridge.sensors.navigation import (
    ROBUST_BANDWIDTH_RAD_S,
    ROBUST_SIGMA_M,
    ROBUST_WHITE_SIGMA_M,
    NavigationError,
)

DT = 1.0 / 400.0
TRUTH = VehicleState(0.0, (1.0, -2.0, 5.0), (0.3, 0.2, -0.1), (0.05, -0.02, 0.7), (0.1, 0.2, 0.3))


def errors(nav: NavigationError, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity errors (steps, 3) of a run against the fixed true state."""
    measured = [nav.measure(k * DT, TRUTH) for k in range(round(seconds / DT))]
    pos = np.array([m.pos_enu_m for m in measured]) - np.array(TRUTH.pos_enu_m)
    vel = np.array([m.vel_enu_mps for m in measured]) - np.array(TRUTH.vel_enu_mps)
    return pos, vel


def test_smooth_error_has_the_stated_std_in_position_and_velocity() -> None:
    """Given the robust case (1 cm σ, 2 rad/s, 0.05 mm white), when 1000 s are sampled at
    400 Hz, then each axis has position std σ and velocity std σ ω/√3 (the known answer for
    ω³/(s+ω)³: ∫ν²|H|² / ∫|H|² = ω²/3)."""
    pos, vel = errors(NavigationError.robust_case(DT, np.random.default_rng(17)), 1000.0)
    sigma_total = math.hypot(ROBUST_SIGMA_M, ROBUST_WHITE_SIGMA_M)  # white adds 1.25e-5 relative
    sigma_vel = ROBUST_SIGMA_M * ROBUST_BANDWIDTH_RAD_S / math.sqrt(3.0)
    # relative sd of a sample std is sqrt(∫ρ²dτ / (2 T_run)); ∫ρ²dτ = 1.75 s for the position
    # (3rd-order chain at 2 rad/s) and 0.75 s for the velocity, so 3.0 % and 1.9 % over
    # 1000 s: 10 % is more than 3 of them
    for axis in range(3):
        assert abs(pos[:, axis].std() / sigma_total - 1.0) < 0.10, f"position axis {axis}"
        assert abs(vel[:, axis].std() / sigma_vel - 1.0) < 0.10, f"velocity axis {axis}"


def test_velocity_error_is_the_derivative_of_the_position_error() -> None:
    """Given the smooth part only (no white part), then over every step the change of the
    position error equals the trapezoidal integral of the velocity error to the rule's error.

    The third derivative of ω³/(s+ω)³ output is white, so the rule's error per step is
    ∫(1/2 − r/h) B(r) dr for a Brownian B of intensity q = 16 σ² ω⁵ / 3: its sd is
    sqrt(q h³ / 120) = 1.5e-6 m/s at σ = 1 cm, ω = 2 rad/s, h = 2.5 ms.
    """
    nav = NavigationError(ROBUST_SIGMA_M, ROBUST_BANDWIDTH_RAD_S, 0.0, DT, np.random.default_rng(4))
    pos, vel = errors(nav, 300.0)
    rule_error = (pos[1:] - pos[:-1]) / DT - 0.5 * (vel[1:] + vel[:-1])
    sd = math.sqrt(16.0 / 3.0 * ROBUST_SIGMA_M**2 * ROBUST_BANDWIDTH_RAD_S**5 * DT**3 / 120.0)
    # the largest of 360 000 Gaussian samples stays below ~5 sd; 10 sd leaves room, and a wrong
    # velocity (missing gain, other state) would be off by its own size, ~1e-2 m/s
    assert np.abs(rule_error).max() < 10.0 * sd
    assert vel.std() > 1e3 * sd  # the comparison is not between two zeros


def test_white_part_alone_is_white_with_its_std() -> None:
    """Given only the white part (σ = 0), then the position error has the white std with no
    correlation from step to step, and the velocity is passed through unchanged."""
    white = 1e-3
    pos, vel = errors(NavigationError(0.0, 2.0, white, DT, np.random.default_rng(9)), 100.0)
    # 40 000 samples: the sample std is within 1/sqrt(2 n) = 0.35 % (10 % is very safe) and a
    # lag-1 correlation of white noise has an sd of 1/sqrt(n) = 0.005 (0.03 is 6 of them)
    assert pos.std(axis=0) / white == pytest.approx([1.0, 1.0, 1.0], rel=0.10)
    for axis in range(3):
        assert abs(np.corrcoef(pos[1:, axis], pos[:-1, axis])[0, 1]) < 0.03
    assert np.all(vel == 0.0)


def test_attitude_rates_and_time_are_passed_through() -> None:
    """Given the robust case, then only position and velocity change."""
    nav = NavigationError.robust_case(DT, np.random.default_rng(1))
    for k in range(100):
        measured = nav.measure(k * DT, TRUTH)
        assert measured.time_s == TRUTH.time_s
        assert measured.euler_rad == TRUTH.euler_rad
        assert measured.euler_rate_rad_s == TRUTH.euler_rate_rad_s
        assert measured.pos_enu_m != TRUTH.pos_enu_m


@pytest.mark.parametrize(
    "nav", [NavigationError.ideal(), NavigationError(0.0, 2.0, 0.0, DT, None)], ids=["ideal", "0"]
)
def test_ideal_navigation_is_the_identity(nav: NavigationError) -> None:
    """Given ideal navigation (or both intensities 0), then the state comes back unchanged,
    whatever the time, and no generator is needed."""
    assert nav.is_ideal
    for t_s in (0.0, 1.0, 0.3333, 0.5):
        assert nav.measure(t_s, TRUTH) is TRUTH


def test_same_seed_gives_the_identical_series_and_another_seed_does_not() -> None:
    """Given the robust case, when two runs of 20 s (crossing block boundaries) share a seed,
    then they are identical; another seed changes them."""
    first = errors(NavigationError.robust_case(DT, np.random.default_rng(3)), 20.0)
    again = errors(NavigationError.robust_case(DT, np.random.default_rng(3)), 20.0)
    other = errors(NavigationError.robust_case(DT, np.random.default_rng(4)), 20.0)
    assert np.array_equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    assert not np.array_equal(first[0], other[0])


def test_time_going_backwards_is_refused() -> None:
    """Given a measurement at 1 s, then 1 s again gives the same error and an earlier time
    raises ValueError."""
    nav = NavigationError.robust_case(DT, np.random.default_rng(3))
    assert nav.measure(1.0, TRUTH) == nav.measure(1.0, TRUTH)
    with pytest.raises(ValueError, match="time went backwards"):
        nav.measure(0.5, TRUTH)


@pytest.mark.parametrize(
    ("sigma_m", "bandwidth", "white"), [(-0.01, 2.0, 0.0), (0.01, 0.0, 0.0), (0.0, 2.0, math.nan)]
)
def test_bad_parameters_are_refused(sigma_m: float, bandwidth: float, white: float) -> None:
    """Given a negative σ, a zero bandwidth or a NaN white σ, then construction raises."""
    with pytest.raises(ValueError):
        NavigationError(sigma_m, bandwidth, white, DT, np.random.default_rng(0))
