"""Speed-up of ``mars-sitl sweep`` from 1 to 2 Dask workers (prints figures; asserts nothing).

The same campaign (3 controllers x 20 draws of 8 s of figure-eight at 400 Hz, drawn gusts and
model errors) is flown on a LocalCluster of 1 worker and then of 2, each into a fresh results
folder. The campaign time is timed from the first submit to the last row, on a cluster that is
already up and whose workers have imported the flight code: starting worker processes is a
fixed cost of a few seconds, printed apart. The tables of both runs must be equal (same seed).
Machines here are shared: run it when the other cores are idle, and read the load it prints
and the speed-up of two plain processes over one on a fixed workload, measured in the same run
(the ceiling any 2-worker campaign can reach on the machine as it is at that moment).

    python benchmarks/bench_sweep.py [--draws N] [--duration S]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import tempfile
import time
from pathlib import Path

from sitl.sweep.campaign import load_campaign
from sitl.sweep.results import ResultsFile
from sitl.sweep.runner import dask_client, run_campaign
from sitl.sweep.summary import format_summary, summarize

ISSUE_SPEEDUP_MIN = 1.7  # issue 8: 2 workers at least 1.7x faster than 1 on a 2-core machine


def campaign_doc(draws: int, duration_s: float) -> dict:
    return {
        "format": "mars-sweep-campaign",
        "version": 1,
        "name": "bench_sweep",
        "trajectory": "figure8",
        "duration_s": duration_s,
        "controllers": ["feso", "ladrc", "pid"],
        "draws": draws,
        "seed": 11,
        "ranges": {
            "wind_speed_mps": [0.0, 7.0],
            "wind_from_deg": [0.0, 360.0],
            "turbulence_sigma_mps": [0.3, 2.0],
            "gust_events": [0, 2],
            "gust_amp_mps": [2.0, 7.0],
            "gust_length_s": [1.0, 3.0],
            "mass_scale": [0.95, 1.05],
            "damping_scale": [0.7, 1.5],
            "nav_sigma_m": [0.0, 0.01],
        },
    }


def _spin(_: int) -> float:
    """A fixed pure-Python workload (about 0.5 s), timed inside its process."""
    t0 = time.perf_counter()
    acc = 0.0
    for i in range(1_500_000):
        acc += (i * 1e-6) ** 0.5
    return time.perf_counter() - t0


def machine_ceiling(units: int = 8) -> float:
    """What 2 plain processes give over 1 on this machine now (no Dask): the best a 2-worker
    campaign can reach. A shared or throttled host shows here, not in the sweep code."""
    walls = {}
    for processes in (1, 2):
        with multiprocessing.get_context("spawn").Pool(processes) as pool:
            pool.map(_spin, range(processes))  # processes up before the clock starts
            t0 = time.perf_counter()
            pool.map(_spin, range(units), chunksize=1)
            walls[processes] = time.perf_counter() - t0
    return walls[1] / walls[2]


def _warm_up() -> int:
    import sitl.simulation  # noqa: F401  (the import a worker's first task would pay)

    return os.getpid()


def timed_campaign(campaign_file: Path, workers: int, out: Path) -> tuple[float, float, float, str]:
    """(cluster start s, campaign s, busy share, table) for ``workers`` worker processes.

    The busy share is the flights' own time (measured in the workers) over workers x campaign
    time: 100 % means no worker ever waited for a task.
    """
    campaign = load_campaign(campaign_file)
    t0 = time.perf_counter()
    with dask_client(workers, None) as client:
        client.run(_warm_up)
        t1 = time.perf_counter()
        with ResultsFile(out, campaign) as results:
            run_campaign(campaign, results, client)
            t2 = time.perf_counter()
            rows = results.rows
    table = format_summary(campaign.name, summarize(rows, campaign.controllers))
    busy = sum(r.wall_time_s or 0.0 for r in rows) / (workers * (t2 - t1))
    return t1 - t0, t2 - t1, busy, table.replace(str(out), "DIR")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=20, help="draws per controller (20)")
    parser.add_argument("--duration", type=float, default=8.0, help="seconds per flight (8)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        root = Path(tmp)
        file = root / "campaign.json"
        file.write_text(json.dumps(campaign_doc(args.draws, args.duration)))
        print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        ceiling = machine_ceiling()
        print(f"plain processes, 2 vs 1: {ceiling:.2f}x (what this machine gives now)")
        figures = {}
        for workers in (1, 2):
            start, wall, busy, table = timed_campaign(file, workers, root / f"out{workers}")
            figures[workers] = (wall, table)
            print(
                f"{workers} worker(s): campaign {wall:6.2f} s for {3 * args.draws} runs,"
                f" workers busy {busy:.0%} (cluster start {start:.2f} s, not counted)"
            )
        print(f"load average after: {os.getloadavg()[0]:.2f}")
    speedup = figures[1][0] / figures[2][0]
    verdict = "meets" if speedup >= ISSUE_SPEEDUP_MIN else "MISSES"
    print(f"speed-up 2 vs 1 workers: {speedup:.2f}x ({verdict} the issue's {ISSUE_SPEEDUP_MIN}x)")
    print(f"  that is {speedup / ceiling:.0%} of the machine's own 2-process speed-up")
    print(f"same table with 1 and 2 workers: {figures[1][1] == figures[2][1]}")


if __name__ == "__main__":
    main()
