"""Cost of the navigation estimator per 400 Hz step over a recorded flight, next to the FESO
controller's update cost measured in the same run (sitl/bench/estimator_cost.py).

Run from the repository root: ``python benchmarks/estimator_cost.py [--repeats N]``. The
target is at most 30 µs per step averaged over the flight, on the machine where the FESO
update costs what it costs here (compare the ratio on a loaded machine); this script only
reports, the tests never assert on wall time.
"""

from __future__ import annotations

import argparse

from sitl.bench.estimator_cost import FLIGHT_S, PAD_S, SEED, measure, record_flight


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="passes of each (the best is kept)")
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args()
    flight = record_flight(args.seed)
    cost = measure(flight, args.repeats)
    print(
        f"recorded flight: {PAD_S:g} s on the pad + {FLIGHT_S:g} s of waypoints, seed {args.seed},"
        f" {cost.steps} steps at 400 Hz"
    )
    print(f"estimator (push_imu/range/vision + estimate): {cost.estimator_us:7.1f} µs per step")
    print(f"FESO controller update (baseline):            {cost.controller_us:7.1f} µs per step")
    print(f"ratio estimator / controller:                 {cost.ratio:7.2f}")


if __name__ == "__main__":
    main()
