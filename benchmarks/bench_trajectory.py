"""Time per reference_at call of the figure-eight and of a waypoint path, and waypoint planning.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_trajectory.py``. Each run
queries 60 s of simulated time at 400 Hz in time order, as the flight loop does; the best and the
median of several runs are printed, in µs per call (planning in ms per trajectory).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from fcu.guidance.reference import Trajectory
from sitl.trajectory_files import (
    FigureEight,
    bundled_trajectory_path,
    load_trajectory,
    resolve_trajectory,
)

DT_S = 1.0 / 400.0
STEPS = 24_000  # 60 s at 400 Hz, the length of the reference runs (CONTROL.md §9)
RUNS = 7


def time_reference_at(trajectory: Trajectory) -> float:
    """µs per reference_at call over one 60 s run at 400 Hz (wrapping round for shorter paths)."""
    reference_at = trajectory.reference_at
    period = trajectory.duration_s
    times = [(k * DT_S) % period for k in range(STEPS)]
    start = time.perf_counter()
    for t in times:
        reference_at(t)
    return (time.perf_counter() - start) / STEPS * 1e6


def time_planning() -> float:
    """ms to load and plan the bundled jezero_survey (7 waypoints)."""
    path = bundled_trajectory_path("jezero_survey")
    start = time.perf_counter()
    load_trajectory(path)
    return (time.perf_counter() - start) * 1e3


def main() -> None:
    cases: list[tuple[str, Callable[[], float], str]] = [
        ("FigureEight.reference_at", lambda: time_reference_at(FigureEight()), "µs/call"),
        (
            "WaypointTrajectory.reference_at (jezero_survey)",
            lambda: time_reference_at(resolve_trajectory("jezero_survey")),
            "µs/call",
        ),
        ("WaypointTrajectory load + plan (jezero_survey)", time_planning, "ms"),
    ]
    for label, bench, unit in cases:
        samples = [bench() for _ in range(RUNS)]
        print(
            f"{label:48s} best {min(samples):7.2f}  median {statistics.median(samples):7.2f} {unit}"
        )


if __name__ == "__main__":
    main()
