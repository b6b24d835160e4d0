"""SITL pacing: ``mars-sitl run --speed 1`` and ``--speed 2`` keep to the wall clock.

20 s including a take-off each; the figure is simulated over wall time, which should be the
speed within 1 %. The lockstep speed figures (floor, --speed max with the log on and off,
costs per component) are ``mars-sitl bench``.

Run: ``python benchmarks/bench_pacing.py``. Prints one line per speed.
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, mission_item, running_sitl

RATE_HZ = 400.0


def minute_mission() -> list[dict[str, float]]:
    wp = mavlink2.MAV_CMD_NAV_WAYPOINT
    return [
        mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 3),
        mission_item(1, wp, 10, 0, 3, param1=1.0, param2=0.5),
        mission_item(2, wp, 10, 10, 3, param1=1.0, param2=0.5),
        mission_item(3, wp, 0, 10, 3, param1=1.0, param2=0.5),
        mission_item(4, wp, 0, 0, 3, param1=1.0, param2=0.5),
        mission_item(5, mavlink2.MAV_CMD_NAV_LAND, 0, 0, 0),
    ]


def sitl_flight(
    speed: str, duration_s: float | None, log_dir: Path | None = None
) -> tuple[str, float]:
    extra = () if duration_s is None else (f"--duration={duration_s:g}",)
    with running_sitl(
        speed=speed, gusts="S2_moderate", seed=1, extra=extra, log_dir=log_dir
    ) as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        if gcs.upload_mission(minute_mission()) != mavlink2.MAV_MISSION_ACCEPTED:
            raise SystemExit("mission upload refused")
        gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 5)
        deadline = time.monotonic() + 300.0
        while sitl.process.poll() is None and time.monotonic() < deadline:
            msg = gcs.receive(0.5)
            landed_and_disarmed = (
                msg is not None
                and msg.get_type() == "HEARTBEAT"
                and msg.get_srcComponent() == 1
                and not msg.base_mode & 128
                and bool(gcs.reached)
            )
            if landed_and_disarmed and duration_s is None:
                break
        gcs.close()
    text = "\n".join(sitl.lines)
    flight = re.search(r"in flight ([\d.]+) s simulated at ([\d.]+)x", text)
    overall = re.search(r"([\d.]+)x real time", text)
    if flight is None or overall is None:
        raise SystemExit(f"no speed figures in the output:\n{text}")
    return flight.group(0), float(flight.group(2) if duration_s is None else overall.group(1))


def main() -> None:
    for speed, seconds in ((1.0, 20.0), (2.0, 20.0)):
        _, rtf = sitl_flight(f"{speed:g}", seconds)
        print(
            f"mars-sitl run --speed {speed:g}, {seconds:g} s simulated: {rtf:.4f}x real time"
            f" (error {abs(rtf / speed - 1):.2%})"
        )


if __name__ == "__main__":
    main()
