"""The estimate's velocity is the rate of its position: the output predictor's position
corrections are part of it (fcu.estimation.output_predictor). The controller flies both; a
velocity that leaves out the corrections disagrees with the position by the filter's position
error / EKF2_TAU_POS, which the controller holds as tracking error."""

from __future__ import annotations

import numpy as np
from synthetic_flight import PAD_S, RATE_HZ, record_flight
from test_estimator_flight import run

WINDOW_STEPS = 400  # 1 s: many filter steps (10 ms) and fusions (range 10 ms, odometry 33 ms)


def test_the_mean_velocity_over_a_second_is_the_change_of_the_position():
    _, _, _, estimates = run(record_flight(7))
    pad = round(PAD_S * RATE_HZ)
    pos = np.array([e[0] for e in estimates])[pad:]
    vel = np.array([e[1] for e in estimates])[pad:]
    n = (len(pos) - 1) // WINDOW_STEPS
    assert n >= 25, n  # the 30 s flight
    w = WINDOW_STEPS
    rate = (pos[w::w][:n] - pos[:-w:w][:n]) / (w / RATE_HZ)
    mean_vel = np.array([vel[i * w + 1 : (i + 1) * w + 1].mean(axis=0) for i in range(n)])
    gap = np.abs(rate - mean_vel).max(axis=0)
    # 2 mm/s: the trapezoidal integration against step-end velocities leaves about 1 mm/s over
    # a second of this flight; without the corrections' rate the gap is 12 mm/s at worst here
    # (5 mm/s RMS), the position error the output takes out at 1/EKF2_TAU_POS
    assert np.all(gap < 0.002), f"|position rate - mean velocity| E/N/U {gap.round(4)} m/s"
