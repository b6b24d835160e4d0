"""The estimator's cost benchmark (sitl/bench/estimator_cost.py) runs end to end on a short
flight; it reports wall time, which the tests never judge."""

from __future__ import annotations

import math

from sitl.bench.estimator_cost import measure, record_flight


def test_the_benchmark_measures_both_figures_on_the_same_flight():
    flight = record_flight(seed=3, flight_s=2.0)
    cost = measure(flight, repeats=1)
    assert cost.steps == len(flight.observations) == flight.pad_steps + 800
    for us in (cost.estimator_us, cost.controller_us, cost.ratio):
        assert math.isfinite(us) and us > 0.0
