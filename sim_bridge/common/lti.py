"""Linear time-invariant helpers: exact discretisation and stationary statistics.

Used wherever a continuous linear model is stepped at the loop rate: the Dryden forming
filters, the rotor-disc filter, the navigation-error process, the thrust prefilter and the
observers. Matrices are numpy arrays at set-up time only; the stepping loops use plain floats.
scipy.linalg is imported by the first call that needs it: the SITL launcher and the command
line import this module (through the controllers' table) without discretising anything, and
the import alone is 0.17 s of each start.
"""

from __future__ import annotations

import numpy as np


def zoh(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: x_{k+1} = Phi x_k + Gamma u_k."""
    from scipy.linalg import expm

    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A * dt_s
    block[:n, n:] = B * dt_s
    E = expm(block)
    return E[:n, :n], E[:n, n:]


def noise_discretization(
    A: np.ndarray, G: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Van Loan's method for dx = A x dt + G dW (unit-intensity white noise W).

    Returns (Phi, Q_d) with x_{k+1} = Phi x_k + w_k, w_k ~ N(0, Q_d), exact at the samples.
    """
    from scipy.linalg import expm

    A = np.atleast_2d(np.asarray(A, dtype=float))
    G = np.asarray(G, dtype=float).reshape(A.shape[0], -1)
    n = A.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -A * dt_s
    block[:n, n:] = G @ G.T * dt_s
    block[n:, n:] = A.T * dt_s
    E = expm(block)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def stationary_covariance(A: np.ndarray, G: np.ndarray) -> np.ndarray:
    """P solving A P + P A' + G G' = 0 (A Hurwitz): the stationary covariance of the state."""
    from scipy.linalg import solve_continuous_lyapunov

    A = np.atleast_2d(np.asarray(A, dtype=float))
    G = np.asarray(G, dtype=float).reshape(A.shape[0], -1)
    return solve_continuous_lyapunov(A, -G @ G.T)


def as_rows(M: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """A matrix as nested tuples of Python floats, for allocation-free stepping loops."""
    return tuple(tuple(float(v) for v in row) for row in np.atleast_2d(M))
