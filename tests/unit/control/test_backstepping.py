"""Backstepping gains of CONTROL.md §4: the corrected k3 gives the closed loop the gains promise."""

from __future__ import annotations

import numpy as np
import pytest

from fcu.control.backstepping import (
    backstepping_k,
    chain_gains,
    closed_loop_polynomial,
    predicted_polynomial,
)

GAIN_SETS = [(2.0, 2.0, 2.0, 2.0), (1.5, 2.0, 3.0, 2.5), (0.7, 1.3, 0.4, 4.0), (3.0, 1.0, 2.2, 0.5)]


def test_default_gains_give_the_documented_state_feedback() -> None:
    """Given c1 = c2 = c3 = k5 = 2, when the law is written on e, then K = [29, 44, 27, 8]."""
    gains = chain_gains(2.0, 2.0, 2.0, 2.0)
    assert gains.e_gains == pytest.approx((29.0, 44.0, 27.0, 8.0), abs=1e-12)


def test_equal_gains_place_the_poles_of_the_golden_pattern() -> None:
    """Given all gains equal to c, then the poles are -c +- 0.618j and -c +- 1.618j."""
    poles = np.roots(closed_loop_polynomial(chain_gains(2.0, 2.0, 2.0, 2.0)))
    poles = poles[np.argsort(poles.imag)]
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    expected = np.array(
        [-2 - 1j * (1 + golden), -2 - 1j * golden, -2 + 1j * golden, -2 + 1j * (1 + golden)]
    )
    # roots of a quartic with distinct roots are accurate to ~1e-12; 1e-9 leaves room
    assert np.allclose(poles, expected, atol=1e-9)


@pytest.mark.parametrize(("c1", "c2", "c3", "k5"), GAIN_SETS)
def test_corrected_k3_closed_loop_has_the_predicted_polynomial(c1, c2, c3, k5) -> None:
    """Given any positive gains, when the corrected law closes the loop, then its
    characteristic polynomial equals det(sI - A_w) of the backstepping error dynamics."""
    actual = closed_loop_polynomial(chain_gains(c1, c2, c3, k5))
    assert np.allclose(actual, predicted_polynomial(c1, c2, c3, k5), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("c1", "c2", "c3", "k5"), [g for g in GAIN_SETS if g[2] != 1.0])
def test_paper_k3_misses_the_polynomial_when_c3_is_not_one(c1, c2, c3, k5) -> None:
    """Given c3 != 1, when the paper's literal k3 is used, then the closed loop differs from
    the one the design promises, by c3 (c3 - 1) in the w3 coefficient."""
    paper = closed_loop_polynomial(chain_gains(c1, c2, c3, k5, paper_k3=True))
    predicted = predicted_polynomial(c1, c2, c3, k5)
    assert not np.allclose(paper, predicted, rtol=1e-6)
    k3_paper = backstepping_k(c1, c2, c3, paper_k3=True)[2]
    k3_fixed = backstepping_k(c1, c2, c3)[2]
    assert k3_paper - k3_fixed == pytest.approx(c3 * (c3 - 1.0), abs=1e-12)


def test_paper_k3_is_right_only_at_c3_equal_one() -> None:
    """Given c3 = 1, then the paper's k3 and the corrected one coincide."""
    assert backstepping_k(1.7, 2.1, 1.0, paper_k3=True) == backstepping_k(1.7, 2.1, 1.0)
