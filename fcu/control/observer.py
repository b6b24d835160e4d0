"""Discrete extended state observers: the FESO of the paper and the linear ESO (CONTROL.md §5).

The observer of an m-state chain (m - 1 integrators from the measured output to the input,
plus one extended state for the lumped disturbance) is designed in discrete time:

* Phi, Gamma: exact discretisation of the chain;
* L_d by Ackermann so that eig(Phi - L_d C) = z_o = exp(-omega_o dt), m-fold ("pole-mapped");
* N_d from the first m Markov parameters so that the nonlinear injection sees
  C (zI - Phi + L_d C)^-1 N_d = beta_d / (z - z_o), the discrete image of beta / (s + omega_o);
* the fractional term sig(e) = |e|^alpha sign(e) is regularised as e (e^2 + delta^2)^((alpha-1)/2),
  with delta chosen so that its largest slope moves the fastest pole at most to z = 0.

Each sample is a "current estimator": correct with the new measurement, use the corrected
estimate, then predict with the input that was really applied (this is the anti-windup).
beta = 0 gives the linear ESO of the LADRC baseline with the same poles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.common.lti import zoh


def sig(x: float, power: float) -> float:
    """|x|^power sign(x); exactly 0 at 0 (never NaN for power > 0)."""
    return math.copysign(abs(x) ** power, x)


def sig_regularised(x: float, power: float, delta: float) -> float:
    """x (x^2 + delta^2)^((power - 1) / 2): odd, smooth, 0 at 0, slope delta^(power-1) there."""
    return x * (x * x + delta * delta) ** (0.5 * (power - 1.0))


def chain_matrices(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the extended chain: x_i' = x_{i+1}, input into x_{m-1}, output x_1."""
    A = np.diag(np.ones(order - 1), 1)
    B = np.zeros((order, 1))
    B[order - 2, 0] = 1.0
    C = np.zeros((1, order))
    C[0, 0] = 1.0
    return A, B, C


@dataclass(frozen=True, slots=True)
class ObserverDesign:
    """Discrete gains of one observer channel (all arrays have the chain's order)."""

    order: int
    dt_s: float
    pole_z: float
    Phi: np.ndarray
    Gamma: np.ndarray
    L_d: np.ndarray
    N_d: np.ndarray
    alpha: float
    delta: float

    @property
    def L_c(self) -> np.ndarray:
        return np.linalg.solve(self.Phi, self.L_d)

    @property
    def N_c(self) -> np.ndarray:
        return np.linalg.solve(self.Phi, self.N_d)


def design_observer(
    order: int,
    bandwidth_rad_s: float,
    dt_s: float,
    *,
    alpha: float = 0.7,
    error_ref_m: float = 1e-3,
    delta_min: float = 0.0,
    fractional: bool = True,
) -> ObserverDesign:
    """Pole-mapped discrete FESO (``fractional``) or linear ESO for a chain of ``order`` states."""
    if order < 2:
        raise ValueError("an extended state observer needs at least two states")
    if not (bandwidth_rad_s > 0 and dt_s > 0 and 0 < alpha < 1):
        raise ValueError("observer bandwidth and dt must be positive and alpha in (0, 1)")
    A, B, C = chain_matrices(order)
    Phi, Gamma = zoh(A, B, dt_s)
    z_o = math.exp(-bandwidth_rad_s * dt_s)
    # Ackermann: L_d = phi(Phi) O^-1 e_m with phi(z) = (z - z_o)^m
    obsv = np.vstack([C @ np.linalg.matrix_power(Phi, k) for k in range(order)])
    char = np.linalg.matrix_power(Phi - z_o * np.eye(order), order)
    e_last = np.zeros(order)
    e_last[-1] = 1.0
    L_d = char @ np.linalg.solve(obsv, e_last)
    if not fractional:
        return ObserverDesign(
            order, dt_s, z_o, Phi, Gamma.ravel(), L_d, np.zeros(order), alpha, 1.0
        )
    beta = bandwidth_rad_s * error_ref_m ** (1.0 - alpha)
    beta_d = z_o * beta * dt_s
    A_o = Phi - np.outer(L_d, C)
    markov = np.vstack([C @ np.linalg.matrix_power(A_o, k) for k in range(order)])
    N_d = np.linalg.solve(markov, beta_d * z_o ** np.arange(order))
    # largest slope of sig_regularised is delta^(alpha-1); K_max beta_d = z_o keeps |z| <= 1
    delta = max((z_o / beta_d) ** (1.0 / (alpha - 1.0)), delta_min)
    return ObserverDesign(order, dt_s, z_o, Phi, Gamma.ravel(), L_d, N_d, alpha, delta)


class ExtendedStateObserver:
    """One observer channel stepped with plain floats.

    ``correct(y)`` returns the corrected estimate [x_1 .. x_m] (x_m is the lumped
    disturbance); ``predict(u)`` propagates it one sample with the applied input ``u``.
    """

    def __init__(self, design: ObserverDesign, initial: list[float] | None = None) -> None:
        m = design.order
        self.design = design
        self._L = [float(v) for v in design.L_c]
        self._N = [float(v) for v in design.N_c]
        self._fractional = any(self._N)
        self._alpha = design.alpha
        self._delta = design.delta
        # Phi is upper-triangular Toeplitz: Phi[i][j] = dt^(j-i)/(j-i)!
        self._phi_diag = [float(design.Phi[0, k]) for k in range(m)]
        self._gamma = [float(v) for v in design.Gamma]
        self._propagate = _PROPAGATE_WRITTEN_OUT.get(m, propagate_chain)
        self.predicted = list(initial) if initial is not None else [0.0] * m
        self.estimate = list(self.predicted)
        self.innovation = 0.0

    def reset(self, initial: list[float]) -> None:
        self.predicted = list(initial)
        self.estimate = list(initial)

    def correct(self, y: float) -> list[float]:
        e = y - self.predicted[0]
        self.innovation = e
        if self._fractional:
            s = e * (e * e + self._delta * self._delta) ** (0.5 * (self._alpha - 1.0))
            self.estimate = [
                p + lc * e + nc * s for p, lc, nc in zip(self.predicted, self._L, self._N)
            ]
        else:
            self.estimate = [p + lc * e for p, lc in zip(self.predicted, self._L)]
        return self.estimate

    def coast(self) -> list[float]:
        """No measurement this sample: the estimate is the prediction."""
        self.innovation = 0.0
        self.estimate = list(self.predicted)
        return self.estimate

    def predict(self, u: float) -> None:
        self.predicted = self._propagate(self._phi_diag, self._gamma, self.estimate, u)


def propagate_chain(c: list[float], g: list[float], x: list[float], u: float) -> list[float]:
    """Phi x + Gamma u for the chain's Phi, upper-triangular Toeplitz with first row ``c``:
    row i is Gamma_i u + c_0 x_i + c_1 x_(i+1) + ..., added in that order."""
    m = len(x)
    out = [0.0] * m
    for i in range(m):
        acc = g[i] * u
        for k in range(m - i):
            acc += c[k] * x[i + k]
        out[i] = acc
    return out


def _propagate_chain_2(c: list[float], g: list[float], x: list[float], u: float) -> list[float]:
    """:func:`propagate_chain` written out for order 2 (the aided observers' z and yaw)."""
    c0, c1 = c
    x0, x1 = x
    return [g[0] * u + c0 * x0 + c1 * x1, g[1] * u + c0 * x1]


def _propagate_chain_3(c: list[float], g: list[float], x: list[float], u: float) -> list[float]:
    """:func:`propagate_chain` written out for order 3 (z and yaw): the same operations in the
    same order, without the loops' overhead."""
    c0, c1, c2 = c
    x0, x1, x2 = x
    return [
        g[0] * u + c0 * x0 + c1 * x1 + c2 * x2,
        g[1] * u + c0 * x1 + c1 * x2,
        g[2] * u + c0 * x2,
    ]


def _propagate_chain_5(c: list[float], g: list[float], x: list[float], u: float) -> list[float]:
    """:func:`propagate_chain` written out for order 5 (x and y)."""
    c0, c1, c2, c3, c4 = c
    x0, x1, x2, x3, x4 = x
    return [
        g[0] * u + c0 * x0 + c1 * x1 + c2 * x2 + c3 * x3 + c4 * x4,
        g[1] * u + c0 * x1 + c1 * x2 + c2 * x3 + c3 * x4,
        g[2] * u + c0 * x2 + c1 * x3 + c2 * x4,
        g[3] * u + c0 * x3 + c1 * x4,
        g[4] * u + c0 * x4,
    ]


# the controllers' orders, written out: a fifth of the loops' time per prediction (order 5)
_PROPAGATE_WRITTEN_OUT = {2: _propagate_chain_2, 3: _propagate_chain_3, 5: _propagate_chain_5}
