"""Speed of the in-process runner and of one controller step (prints figures; asserts nothing).

Figures: real-time factor of `mars-sitl simulate` on the 60 s figure-eight at 400 Hz under the
moderate gust profile, and microseconds per controller step, for every controller. Machines
here are shared and noisy, so a fixed pure-Python reference workload is timed in the same run
and each figure is also given relative to it.

    python benchmarks/bench_simulate.py [--repeat N]
"""

from __future__ import annotations

import argparse
import math
import time

from fcu.control.controllers import CONTROLLERS
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sitl.simulation import SimulationConfig, simulate
from sitl.trajectory_files import FigureEight

ISSUE_RTF_MIN = 20.0  # issue 2: simulate at least 20x faster than real time
ISSUE_FESO_US_MAX = 60.0  # issue 2: one FESO controller step at most 60 us


def reference_workload_us() -> float:
    """Microseconds for a fixed float workload the size of one controller step."""
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        acc = 0.0
        for i in range(20000):
            x = i * 1e-4
            acc += math.sin(x) * math.cos(x) + (x * x + 1e-12) ** 0.35
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / 20000 * 40  # 40 such lines are about one FESO step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per controller (best kept)")
    args = parser.parse_args()
    profile = resolve_gust_profile("S2_moderate")
    ref_us = reference_workload_us()
    print(f"reference workload (same run): {ref_us:.1f} us")
    print(
        f"{'controller':<10} {'RTF':>7} {'ctrl us/step':>13} {'loop us/step':>13} {'ctrl/ref':>9}"
    )
    for name in CONTROLLERS:
        best = None
        for _ in range(args.repeat):
            config = SimulationConfig(name, FigureEight(), profile, "S2_moderate", seed=22)
            report = simulate(config)
            if best is None or report.wall_time_s < best.wall_time_s:
                best = report
        assert best is not None
        loop_us = 1e6 * best.wall_time_s / best.steps
        print(
            f"{name:<10} {best.real_time_factor:7.1f} {best.controller_us_per_step:13.1f}"
            f" {loop_us:13.1f} {best.controller_us_per_step / ref_us:9.2f}"
        )
    print(f"targets: RTF >= {ISSUE_RTF_MIN:g} with gusts, FESO step <= {ISSUE_FESO_US_MAX:g} us")


if __name__ == "__main__":
    main()
