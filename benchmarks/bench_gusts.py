"""Time per 400 Hz step of the gust model (moderate profile) and of the navigation error.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_gusts.py``. Each run is
60 s of simulated time, block generation included (it is amortised over the steps); the best
and the median of several runs are printed, in µs per call.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from sim_bridge.common.state import VehicleState
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sim_bridge.environment.gusts import GustModel
from sim_bridge.sensors.navigation import NavigationError

DT_S = 1.0 / 400.0
STEPS = 24_000  # 60 s at 400 Hz, the length of the reference runs (CONTROL.md §9)
RUNS = 7


def time_wind_at(seed: int) -> float:
    """µs per wind_at call over one 60 s run (model construction not included)."""
    model = GustModel(resolve_gust_profile("S2_moderate"), DT_S, np.random.default_rng(seed))
    wind_at = model.wind_at
    pos = (0.0, 0.0, 5.0)
    start = time.perf_counter()
    for k in range(STEPS):
        wind_at(k * DT_S, pos)
    return (time.perf_counter() - start) / STEPS * 1e6


def time_measure(seed: int) -> float:
    """µs per NavigationError.measure call (robust case) over one 60 s run."""
    nav = NavigationError.robust_case(DT_S, np.random.default_rng(seed))
    measure = nav.measure
    state = VehicleState.hover((0.0, 0.0, 5.0))
    start = time.perf_counter()
    for k in range(STEPS):
        measure(k * DT_S, state)
    return (time.perf_counter() - start) / STEPS * 1e6


def time_construction(seed: int) -> float:
    """ms to build the moderate gust model (filter design, first block)."""
    profile = resolve_gust_profile("S2_moderate")
    start = time.perf_counter()
    GustModel(profile, DT_S, np.random.default_rng(seed))
    return (time.perf_counter() - start) * 1e3


def main() -> None:
    for label, bench, unit in (
        ("GustModel.wind_at, S2_moderate", time_wind_at, "µs/step"),
        ("NavigationError.measure, robust case", time_measure, "µs/step"),
        ("GustModel construction, S2_moderate", time_construction, "ms"),
    ):
        samples = [bench(seed) for seed in range(RUNS)]
        print(
            f"{label:40s} best {min(samples):7.2f}  median {statistics.median(samples):7.2f} {unit}"
        )


if __name__ == "__main__":
    main()
