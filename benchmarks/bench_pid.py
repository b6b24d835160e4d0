"""Time one CascadedPid.update, in µs, on a realistic off-trim state (every branch live).

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_pid.py``. The target is
< 15 µs per update (CONTROL.md §9 measured 11 µs for its PID step); this script only reports,
the tests never assert on wall time.
"""

from __future__ import annotations

import argparse
import timeit

from fcu.control.pid import PID_TUNED, CascadedPid, PidGains
from fcu.guidance.reference import FlatReference
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.vehicle import VehicleParams

CONTROL_PERIOD_S = 1.0 / 400.0  # the FCU rate of CONTROL.md §9


def time_update_us(gains: PidGains, updates: int, repeats: int) -> float:
    """Best-of-``repeats`` mean time of one update over ``updates`` calls, in µs."""
    vehicle = VehicleParams()
    ctrl = CascadedPid(gains, vehicle, CONTROL_PERIOD_S)
    # off the reference in every axis, tilted and rotating, so no branch is trivially skipped
    nav = VehicleState(
        0.0, (0.3, -0.2, 2.9), (0.1, 0.05, -0.02), (0.02, -0.03, 0.4), (0.01, 0.02, -0.01)
    )
    ref = FlatReference(
        (0.5, 0.0, 3.0), (0.2, 0.1, 0.0), (0.05, 0.0, 0.01), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
        0.5, 0.1, 0.0,
    )  # fmt: skip
    ctrl.update(0.0, nav, ref)  # leave the first-step branch
    timer = timeit.Timer(lambda: ctrl.update(0.0, nav, ref))
    best_s = min(timer.repeat(repeat=repeats, number=updates))
    return best_s / updates * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=50_000, help="calls per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats (the best is kept)")
    args = parser.parse_args()
    for label, gains in (("PX4 defaults", PidGains()), ("tuned", PID_TUNED)):
        us = time_update_us(gains, args.updates, args.repeats)
        print(f"CascadedPid.update ({label}): {us:.2f} µs per update")


if __name__ == "__main__":
    main()
