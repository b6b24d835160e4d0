"""The discrete FESO and LESO of CONTROL.md §5 against known answers."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from fcu.control.observer import (
    ExtendedStateObserver,
    design_observer,
    propagate_chain,
    sig,
    sig_regularised,
)

DT = 1.0 / 400.0


def test_xy_design_reproduces_the_documented_gains() -> None:
    """Given omega_o = 30 rad/s at 400 Hz, the pole-mapped gains are those of CONTROL.md §5."""
    d = design_observer(5, 30.0, DT)
    assert d.pole_z == pytest.approx(0.9277, abs=1e-4)
    # the design document prints three significant figures: half a unit of the last digit
    # is at most 0.05 / 20.1 = 2.5e-3 relative
    assert d.L_d == pytest.approx([0.361, 20.1, 582, 8534, 50423], rel=2.5e-3)
    assert d.N_d == pytest.approx([0.00876, 0.960, 41.8, 823, 6113], rel=2.5e-3)
    assert d.delta == pytest.approx(1.8e-7, rel=0.02)


@pytest.mark.parametrize(("order", "bandwidth"), [(5, 30.0), (5, 15.0), (3, 30.0), (3, 15.0)])
def test_linear_part_has_the_m_fold_pole(order: int, bandwidth: float) -> None:
    """Given any order and bandwidth, the characteristic polynomial of Phi - L_d C is
    (z - z_o)^m (a repeated root, so the polynomial and not the eigenvalues is compared)."""
    d = design_observer(order, bandwidth, DT)
    C = np.zeros((1, order))
    C[0, 0] = 1.0
    actual = np.poly(d.Phi - np.outer(d.L_d, C))
    expected = np.poly(np.full(order, d.pole_z))
    assert np.allclose(actual, expected, atol=1e-9)


def test_fractional_injection_sees_first_order_transfer_function() -> None:
    """The first m Markov parameters of C (zI - Phi + L_d C)^-1 N_d are beta_d z_o^(k-1)."""
    d = design_observer(5, 30.0, DT)
    C = np.zeros(5)
    C[0] = 1.0
    A_o = d.Phi - np.outer(d.L_d, C)
    beta_d = d.N_d[0]
    for k in range(8):  # beyond m the identity continues: the map is exactly beta_d / (z - z_o)
        markov = C @ np.linalg.matrix_power(A_o, k) @ d.N_d
        assert markov == pytest.approx(beta_d * d.pole_z**k, rel=1e-6)


def _run_chain(fractional: bool, steps: int, disturbance, initial_error_m: float = 0.3):
    """A true 4th-order chain x'''' = u + d(t) (exact discrete), observed from x alone."""
    design = design_observer(5, 30.0, DT, fractional=fractional)
    obs = ExtendedStateObserver(design, [initial_error_m, 0.0, 0.0, 0.0, 0.0])
    Phi, Gamma = design.Phi, design.Gamma
    x = np.zeros(5)
    x[4] = disturbance(0.0)
    errors = []
    for k in range(steps):
        t = k * DT
        x[4] = disturbance(t)
        est = obs.correct(float(x[0]))
        errors.append(np.array(est) - x)
        u = -2.0 * x[0]  # any known input; the observer is told it exactly
        obs.predict(u)
        x = Phi @ x + Gamma * u
    return np.array(errors)


def test_leso_converges_at_the_rate_of_its_poles() -> None:
    """Given a constant disturbance and a 0.3 m initial error, when the linear ESO runs, then
    its error decays like k^4 z_o^k (a 5-fold pole): the slope of log|e_k| - 4 log k over
    k = 200..400 equals log z_o."""
    errors = _run_chain(False, 401, lambda t: 1.5)
    k1, k2 = 200, 400

    def envelope(k: int) -> float:
        return math.log(np.linalg.norm(errors[k])) - 4.0 * math.log(k)

    slope = (envelope(k2) - envelope(k1)) / (k2 - k1)
    # the subdominant Jordan terms are O(1/k) relative: 10 % covers them at k >= 200
    assert slope == pytest.approx(math.log(math.exp(-30.0 * DT)), rel=0.10)


def test_feso_converges_faster_than_leso_at_small_errors() -> None:
    """Given the demo of CONTROL.md §5 (d = 2 sin 3t + step, 0.3 m initial error), after 1 s
    the FESO's position error is far below the LESO's (3e-11 vs 2e-7 m in the design)."""

    def d(t: float) -> float:
        return 2.0 * math.sin(3.0 * t) + (1.0 if t >= 0.5 else 0.0)

    leso = _run_chain(False, 401, d)
    feso = _run_chain(True, 401, d)
    assert abs(leso[400][0]) < 1e-5, f"LESO did not converge: {leso[400][0]:.3g} m"
    # an order of magnitude is the claim we rely on (the design shows four)
    assert abs(feso[400][0]) < abs(leso[400][0]) / 10, (feso[400][0], leso[400][0])


def test_leso_disturbance_error_matches_linear_theory() -> None:
    """Given d = 2 sin 3t, the LESO's d-error amplitude is 2 |1 - (1 + j 3/30)^-5| = 0.975."""
    errors = _run_chain(False, 4000, lambda t: 2.0 * math.sin(3.0 * t))
    amplitude = np.max(np.abs(errors[2000:, 4]))
    expected = 2.0 * abs(1.0 - (1.0 + 1j * 3.0 / 30.0) ** -5)
    # discretisation at 400 Hz shifts the continuous figure by well under 2 %
    assert amplitude == pytest.approx(expected, rel=0.02)


def test_zero_error_never_gives_nan() -> None:
    """Given an observer that already knows the state exactly, the innovation is 0 and every
    estimate stays finite (sig(0) = 0, no 0 ** negative power)."""
    obs = ExtendedStateObserver(design_observer(5, 30.0, DT), [0.0] * 5)
    for _ in range(100):
        est = obs.correct(0.0)
        obs.predict(0.0)
    assert all(math.isfinite(v) and v == 0.0 for v in est)
    assert sig(0.0, 0.7) == 0.0
    assert sig_regularised(0.0, 0.7, 1e-7) == 0.0
    assert sig(-8.0, 1.0 / 3.0) == pytest.approx(-2.0)


def test_fractional_slope_is_capped_at_the_dead_beat_limit() -> None:
    """delta makes the largest slope of the fractional term K_max with K_max beta_d = z_o."""
    d = design_observer(5, 30.0, DT)
    k_max = d.delta ** (d.alpha - 1.0)
    assert k_max * d.N_d[0] == pytest.approx(d.pole_z, rel=1e-9)
    floored = design_observer(5, 15.0, DT, delta_min=5e-4)
    assert floored.delta == 5e-4


@pytest.mark.parametrize("order", [3, 5])
def test_written_out_prediction_is_the_loop_bit_for_bit(order: int) -> None:
    # the controllers' observers use the written-out forms; a flight is reproducible only if
    # they are the reference loop's operations in its order (compared as bytes, no tolerance)
    design = design_observer(order, 12.0, DT, alpha=0.7, error_ref_m=0.05)
    observer = ExtendedStateObserver(design)
    assert observer._propagate is not propagate_chain
    rng = np.random.default_rng(order)
    c, g = observer._phi_diag, observer._gamma
    for _ in range(200):
        x = list(rng.standard_normal(order) * 10.0 ** rng.integers(-6, 3))
        u = float(rng.standard_normal()) * 10.0 ** int(rng.integers(-3, 3))
        got = observer._propagate(c, g, x, u)
        expected = propagate_chain(c, g, x, u)
        assert struct.pack(f"{order}d", *got) == struct.pack(f"{order}d", *expected)
