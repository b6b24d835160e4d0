"""Coloured Gaussian noise from forming filters, produced on the loop's fixed time grid.

A forming filter turns unit-intensity white noise w into a stationary Gaussian process
y = H(s) w. Both random processes of the simulator are built this way: the Dryden turbulence
(:mod:`sim_bridge.environment.gusts`) and the navigation error
(:mod:`sim_bridge.sensors.navigation`).

At set-up (numpy, once): :func:`forming_filter` scales the output row so that the stationary
std of y is exactly sigma (Lyapunov equation), discretises exactly with Van Loan's method and
factors the stationary covariance, so the series is stationary from the first sample.

At run time the processes are made a block of steps at a time. All realisations used here are
lag chains (:func:`lag_chain`), whose transition matrix is lower triangular, so each state is a
first-order recursion driven by the states before it; :func:`propagate_lower_triangular` adds
each state's inputs for the whole block with numpy and runs only the scalar recursion
y_m = u_m + p y_(m-1) as a loop over Python floats. That is the recursion x_{k+1} = Phi x_k + w_k
of a step-by-step loop, evaluated in the same order (the same bits as scipy.signal.lfilter, whose
import alone took 0.65 s of every simulator start), for well under a microsecond per step.
:class:`GridSeries` then hands the block out per step as precomputed Python objects, so the
400 Hz loop touches no numpy at all.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from sim_bridge.common.lti import noise_discretization, stationary_covariance

T = TypeVar("T")

BLOCK_STEPS = 4096  # steps made at once: ~10 s at 400 Hz, amortises the numpy call overhead
GRID_TOLERANCE = 1e-3  # a request may be off the grid by this fraction of a step (float noise)


def check_time_step(dt_s: float) -> float:
    """``dt_s`` as a float; ValueError unless it is finite and positive."""
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"time step must be finite and > 0 s, got {dt_s}")
    return float(dt_s)


def lag_chain(order: int, bandwidth_rad_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of (ω/(s+ω))^n realised as n first-order lags in series.

    x_1' = ω(u − x_1), x_i' = ω(x_{i−1} − x_i), y = x_n. Every state has unit DC gain from u,
    A is lower bidiagonal (so its exact discretisations are lower triangular), and for n ≥ 2
    the output has relative degree ≥ 2, so dy/dt = C A x exactly, without a feed-through term.
    """
    if order < 1:
        raise ValueError(f"lag chain order must be >= 1, got {order}")
    if not bandwidth_rad_s > 0.0:
        raise ValueError(f"lag chain bandwidth must be > 0 rad/s, got {bandwidth_rad_s}")
    w = float(bandwidth_rad_s)
    A = -w * np.eye(order) + w * np.eye(order, k=-1)
    B = np.zeros((order, 1))
    B[0, 0] = w
    C = np.zeros((1, order))
    C[0, -1] = 1.0
    return A, B, C


def lower_triangular(phi: np.ndarray) -> np.ndarray:
    """``phi`` with its rounding-level strictly-upper part set to zero; refuses a real one."""
    phi = np.array(phi, dtype=float)
    upper = np.triu(phi, 1)
    if np.max(np.abs(upper), initial=0.0) > 1e-12 * max(1.0, float(np.max(np.abs(phi)))):
        raise ValueError("transition matrix is not lower triangular (use a lag-chain realisation)")
    return phi - upper


def covariance_factor(Q: np.ndarray) -> np.ndarray:
    """F with F F' = Q for a symmetric positive semi-definite Q.

    The Cholesky factor, unique and so the same on every machine; the discrete noise covariance
    of a slow lag chain at 400 Hz spans ~10 decades, and should rounding leave it only
    semi-definite, the symmetric eigen-decomposition (small negative eigenvalues clipped) is used.
    """
    Q = 0.5 * (Q + Q.T)
    try:
        return np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        lam, V = np.linalg.eigh(Q)
        return V * np.sqrt(np.clip(lam, 0.0, None))


@dataclass(frozen=True, eq=False)
class FormingFilter:
    """Exact discrete form of a forming filter, scaled to a stationary output std.

    x_{k+1} = phi x_k + noise_factor z_k with z_k ~ N(0, I); y_k = out · x_k. ``out_rate`` · x_k is
    dy/dt at t_k (None when the output has a direct white-noise term in its derivative).
    """

    phi: np.ndarray  # (n, n), lower triangular
    noise_factor: np.ndarray  # (n, n): Q_d = F F'
    initial_factor: np.ndarray  # (n, n): P = S S', the stationary state covariance
    out: np.ndarray  # (n,)
    out_rate: np.ndarray | None  # (n,)

    @property
    def order(self) -> int:
        return self.phi.shape[0]


def forming_filter(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, sigma: float, dt_s: float
) -> FormingFilter:
    """Discretise y = C (sI − A)^{-1} B w (unit-intensity w) with std(y) = sigma exactly.

    The gain is put on the output row, so sigma = 0 gives an identically zero output from the
    same state sequence (the generator is consumed the same way whatever the intensities).
    """
    if not (math.isfinite(sigma) and sigma >= 0.0):
        raise ValueError(f"forming filter sigma must be finite and >= 0, got {sigma}")
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    C = np.asarray(C, dtype=float).reshape(-1)
    P = stationary_covariance(A, B)
    gain = sigma / math.sqrt(float(C @ P @ C))
    phi, Qd = noise_discretization(A, B, dt_s)
    feedthrough = float(np.abs(C @ B).max())
    out_rate = gain * (C @ A) if feedthrough <= 1e-12 * np.abs(C).max() else None
    return FormingFilter(
        phi=lower_triangular(phi),
        noise_factor=covariance_factor(Qd),
        initial_factor=covariance_factor(P),
        out=gain * C,
        out_rate=out_rate,
    )


def combine(weights: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Σ_i weights[i] x[i] over the first axis (an output row applied to a block of states)."""
    total = weights[0] * x[0]
    for w, xi in zip(weights[1:], x[1:], strict=True):
        total = total + w * xi
    return total


def propagate_lower_triangular(phi: np.ndarray, drive: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States x_0 .. x_N of x_{k+1} = phi x_k + drive_k for a lower-triangular ``phi``.

    ``drive`` has shape (n, ..., N) and ``x0`` shape (n, ...); the middle axes are independent
    channels sharing ``phi`` (e.g. the three wind axes). Returns shape (n, ..., N + 1).
    """
    n = phi.shape[0]
    steps = drive.shape[-1]
    x = np.empty((*drive.shape[:-1], steps + 1))
    for i in range(n):
        # the input of state i: its own drive plus the states before it, all known by now
        u = np.array(drive[i], dtype=float)
        for j in range(i):
            u += phi[i, j] * x[j, ..., :steps]
        x[i, ..., 0] = x0[i]
        x[i, ..., 1:] = first_order_recursion(float(phi[i, i]), u, x0[i])
    return x


def first_order_recursion(p: float, u: np.ndarray, y0: np.ndarray | float) -> np.ndarray:
    """y_m = u_m + p y_(m-1) along the last axis of ``u``, from y_(-1) = ``y0`` (shape
    ``u.shape[:-1]``): exactly x_{m+1} = p x_m + u_m, one float operation at a time."""
    series = u.reshape(-1, u.shape[-1])
    starts = np.broadcast_to(np.asarray(y0, dtype=float), u.shape[:-1]).reshape(-1)
    out = np.empty_like(series)
    for channel, (inputs, y) in enumerate(zip(series.tolist(), starts.tolist(), strict=True)):
        row = []
        append = row.append
        for v in inputs:
            y = v + p * y
            append(y)
        out[channel] = row
    return out.reshape(u.shape)


class ColoredNoise:
    """Independent forming-filter outputs, made a block of steps at a time.

    The initial states are drawn from their stationary distribution at construction; each block
    then draws ``(steps, total order)`` standard normals in one call, row by row in time, so the
    normals each step gets do not depend on where the blocks are cut.
    """

    def __init__(self, filters: Sequence[FormingFilter], rng: np.random.Generator) -> None:
        self._filters = tuple(filters)
        self._rng = rng
        orders = [f.order for f in self._filters]
        self._splits = np.cumsum(orders)[:-1]
        z0 = np.split(rng.standard_normal(sum(orders)), self._splits)
        self._states = [f.initial_factor @ z for f, z in zip(self._filters, z0, strict=True)]

    def next_block(self, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Outputs y and rates dy/dt of the next ``steps`` steps, each (filters, steps).

        The rate rows of filters without a defined derivative (``out_rate`` None) are NaN.
        """
        z = self._rng.standard_normal((steps, sum(f.order for f in self._filters)))
        y = np.empty((len(self._filters), steps))
        rates = np.full_like(y, np.nan)
        blocks = np.split(z, self._splits, axis=1)
        for j, (f, zj) in enumerate(zip(self._filters, blocks, strict=True)):
            x = propagate_lower_triangular(f.phi, f.noise_factor @ zj.T, self._states[j])
            self._states[j] = x[:, steps]
            y[j] = combine(f.out, x[:, :steps])
            if f.out_rate is not None:
                rates[j] = combine(f.out_rate, x[:, :steps])
        return y, rates


class GridSeries(Generic[T]):
    """Per-step samples of a process on the grid t_k = k dt_s, made a block at a time.

    ``make_block(k0, steps)`` returns the samples of steps k0 .. k0 + steps − 1. Requests must
    lie on the grid (within 1/1000 of a step) and never go back in time; a repeated time gives
    the same sample, and a jump forward makes every block in between, so the series is the same
    whatever the pattern of requests.
    """

    def __init__(
        self,
        dt_s: float,
        make_block: Callable[[int, int], Sequence[T]],
        block_steps: int = BLOCK_STEPS,
    ) -> None:
        self.dt_s = check_time_step(dt_s)
        self._tolerance_s = GRID_TOLERANCE * self.dt_s
        self._make_block = make_block
        self._block_steps = int(block_steps)
        self._k = 0
        self._start = 0
        self._samples: Sequence[T] = make_block(0, self._block_steps)

    def at(self, t_s: float) -> T:
        """The sample at ``t_s``; ValueError if ``t_s`` is off the grid or before the last one."""
        dt = self.dt_s
        if not math.isfinite(t_s):
            raise ValueError(f"time must be finite, got {t_s}")
        k = round(t_s / dt)
        if abs(t_s - k * dt) > self._tolerance_s:
            raise ValueError(f"t = {t_s} s is not on the {dt} s grid (nearest step {k * dt} s)")
        if k < self._k:
            raise ValueError(f"time went backwards: t = {t_s} s after t = {self._k * dt} s")
        self._k = k
        i = k - self._start
        while i >= self._block_steps:
            self._start += self._block_steps
            self._samples = self._make_block(self._start, self._block_steps)
            i -= self._block_steps
        return self._samples[i]
