"""Backstepping with a sliding-mode term: gains and error coordinates (CONTROL.md §4, §6).

For the fourth-order xy chain the virtual errors w1..w4 are linear in the tracking errors
e_i = p_r^(i-1) - p_i, w = T e, and the law (12) is

    B tau = k1 w1 + k2 w2 + k3 w3 + (k4 + k5) w4 + k_s sig(w4) - p5_hat + p_r^(4) - d_known

with the corrected k3 = 3 - c1^2 - c2^2 - c3^2 - c1 c2 - c2 c3 - c1 c3 (the paper prints -c3
where -c3^2 belongs). The second-order z and yaw channels use the same procedure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class ChainGains:
    """Gains of the fourth-order backstepping law, precomputed for the stepping loop."""

    k: tuple[float, float, float, float]  # k1, k2, k3, k4 + k5 (coefficients of w1..w4)
    T: tuple[tuple[float, ...], ...]  # w = T e (lower triangular, unit diagonal)
    e_gains: tuple[float, float, float, float]  # the same linear law written on e: sum K_i e_i


def backstepping_k(c1: float, c2: float, c3: float, *, paper_k3: bool = False) -> tuple[float, ...]:
    """(k1, k2, k3, k4) of the law (12); ``paper_k3`` gives the paper's literal (wrong) k3."""
    k1 = -(c1**4) + 3 * c1**2 + c2**2 + 2 * c1 * c2 - 2
    k2 = c1**3 + c2**3 + c1**2 * c2 + c1 * c2**2 - 3 * c1 - 4 * c2 - c3
    c3_term = c3 if paper_k3 else c3**2
    k3 = 3 - c1**2 - c2**2 - c3_term - c1 * c2 - c2 * c3 - c1 * c3
    k4 = c1 + c2 + c3
    return k1, k2, k3, k4


def error_transform(c1: float, c2: float, c3: float) -> np.ndarray:
    """T with w = T e, from w1 = e1, w_{i+1} = alpha_i - p_{i+1} and the alpha recursion."""

    # Each w_i and alpha_i is kept as a row of coefficients on (e1, e2, e3, e4) plus the
    # reference derivative that cancels against p_{i+1}; d/dt shifts e_j -> e_{j+1}.
    def shift(row: np.ndarray) -> np.ndarray:
        return np.concatenate(([0.0], row[:-1]))

    w1 = np.array([1.0, 0.0, 0.0, 0.0])
    w2 = c1 * w1 + shift(w1)  # alpha1 - p2 = c1 w1 + (p_r' - p2)
    w3 = w1 + c2 * w2 + shift(w2)  # alpha2 - p3 = w1 + c2 w2 + d/dt(alpha1) - p3
    w4 = w2 + c3 * w3 + shift(w3)
    return np.vstack([w1, w2, w3, w4])


def chain_gains(
    c1: float, c2: float, c3: float, k5: float, *, paper_k3: bool = False
) -> ChainGains:
    k1, k2, k3, k4 = backstepping_k(c1, c2, c3, paper_k3=paper_k3)
    k = np.array([k1, k2, k3, k4 + k5])
    T = error_transform(c1, c2, c3)
    e_gains = k @ T
    return ChainGains(
        tuple(float(v) for v in k),  # type: ignore[arg-type]
        tuple(tuple(float(v) for v in row) for row in T),
        tuple(float(v) for v in e_gains),  # type: ignore[arg-type]
    )


def closed_loop_polynomial(gains: ChainGains) -> np.ndarray:
    """Characteristic polynomial of the linear closed loop e^(4) = -sum K_i e^(i-1)."""
    K = gains.e_gains
    return np.array([1.0, K[3], K[2], K[1], K[0]])


def predicted_polynomial(c1: float, c2: float, c3: float, k5: float) -> np.ndarray:
    """det(sI - A_w) with A_w = tridiag(-1; -c1, -c2, -c3, -k5; +1): what the gains promise."""
    A_w = np.array(
        [
            [-c1, 1.0, 0.0, 0.0],
            [-1.0, -c2, 1.0, 0.0],
            [0.0, -1.0, -c3, 1.0],
            [0.0, 0.0, -1.0, -k5],
        ]
    )
    return np.poly(A_w)


def second_order_gains(c1: float, k5: float) -> tuple[float, float]:
    """Coefficients (on v1, v2) of the z / yaw law u = (1 - c1^2) v1 + (c1 + k5) v2 + ..."""
    return 1.0 - c1 * c1, c1 + k5
