"""The block recursion behind the simulator's coloured noise is the step-by-step one, bit for bit.

Gusts and navigation errors are made a block of steps at a time; a flight is reproducible only
if a block gives exactly the states a step-by-step loop x_{k+1} = Phi x_k + w_k would, and the
reference flights of tests/sitl/flight/test_determinism.py were recorded when the scalar
recursion ran in scipy.signal.lfilter. Both are compared on the bytes of every float, not with
a tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from sim_bridge.environment.colored_noise import first_order_recursion, propagate_lower_triangular


@pytest.mark.parametrize("shape", [(4096,), (3, 257), (2, 3, 64)])
@pytest.mark.parametrize("p", [0.999, 0.3, 0.99999123, -0.5, 0.0])
def test_first_order_recursion_gives_lfilters_bits(shape: tuple[int, ...], p: float) -> None:
    rng = np.random.default_rng(7)
    u = rng.standard_normal(shape) * 1e-3
    y0 = rng.standard_normal(shape[:-1])
    zi = (p * np.asarray(y0, dtype=float))[..., np.newaxis]
    expected = lfilter([1.0], [1.0, -p], u, axis=-1, zi=zi)[0]
    got = first_order_recursion(p, u, y0)
    assert got.shape == u.shape
    assert got.tobytes() == expected.tobytes(), np.abs(got - expected).max()


def test_propagation_is_the_step_by_step_loop() -> None:
    rng = np.random.default_rng(11)
    n, channels, steps = 3, 2, 300
    phi = np.tril(rng.uniform(-0.5, 0.99, (n, n)))
    drive = rng.standard_normal((n, channels, steps))
    x0 = rng.standard_normal((n, channels))
    got = propagate_lower_triangular(phi, drive, x0)
    # the loop a step-by-step simulator runs: each state's inputs in index order, then its own
    x = [[float(v) for v in x0[i]] for i in range(n)]
    expected = np.empty((n, channels, steps + 1))
    expected[:, :, 0] = x0
    for k in range(steps):
        nxt = []
        for i in range(n):
            row = []
            for c in range(channels):
                u = float(drive[i, c, k])
                for j in range(i):
                    u += float(phi[i, j]) * x[j][c]
                row.append(u + float(phi[i, i]) * x[i][c])
            nxt.append(row)
        x = nxt
        expected[:, :, k + 1] = x
    assert got.tobytes() == expected.tobytes(), np.abs(got - expected).max()
