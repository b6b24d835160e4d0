"""SITL speed: lockstep real-time factor against a bare ping-pong baseline measured in the same run.

1. Baseline: two processes exchange the frames of one lockstep step (ODOMETRY +
   HIL_STATE_QUATERNION + HIL_SENSOR one way, HIL_ACTUATOR_CONTROLS back) with pymavlink's codec
   and nothing else, 8000 times: the ceiling any lockstep SITL in Python has on this machine.
2. ``mars-sitl run --speed max --no-log``: a mission of about 75 s (take-off, a 10 m square
   with 1 s holds, land) in gusts S2, flown through the GCS link; the figure is the
   simulator's real-time factor from lift-off to the last step.
3. The same mission with the MCAP log on and off, alternately: the step time the log adds
   (issue target: at most 30 %).
4. ``mars-sitl run --speed 1`` and ``--speed 2``: 20 s including a take-off; the figure is
   simulated over wall time, which should be the speed within 1 %.

Run: ``python benchmarks/bench_sitl.py``. Prints one line per figure.
"""

from __future__ import annotations

import multiprocessing as mp
import re
import socket
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, mission_item, running_sitl

from sim_bridge import hil_codec
from sim_bridge.actuators import ActuatorCommands
from sim_bridge.geodesy import LocalTangentPlane
from sim_bridge.imu import ImuSample
from sim_bridge.state import VehicleState

RATE_HZ = 400.0
PING_PONG_STEPS = 8000


def _echo_fcu(port_queue: mp.Queue, steps: int) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port_queue.put(sock.getsockname()[1])
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    for _ in range(steps):
        data, addr = sock.recvfrom(65535)
        msgs = mav.parse_buffer(data)
        sensor = msgs[-1]
        fields = hil_codec.actuator_controls_fields(
            ActuatorCommands(0.5, 0.5, 0.0, 0.0), sensor.time_usec, True
        )
        sock.sendto(mavlink2.MAVLink_hil_actuator_controls_message(**fields).pack(mav), addr)


def ping_pong_rtf() -> float:
    queue: mp.Queue = mp.Queue()
    child = mp.Process(target=_echo_fcu, args=(queue, PING_PONG_STEPS))
    child.start()
    port = queue.get(timeout=20)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=25)
    ltp = LocalTangentPlane()
    state = VehicleState.hover((1.0, 2.0, 3.0))
    start = time.perf_counter()
    for k in range(PING_PONG_STEPS):
        t_us = round(k * 1e6 / RATE_HZ)
        frame = b"".join(
            (
                mavlink2.MAVLink_odometry_message(**hil_codec.odometry_fields(state, t_us)).pack(
                    mav
                ),
                mavlink2.MAVLink_hil_state_quaternion_message(
                    **hil_codec.hil_state_fields(
                        state, (0.0, 0.0, 0.0), ltp, t_us, gravity_mps2=3.711
                    )
                ).pack(mav),
                mavlink2.MAVLink_hil_sensor_message(
                    **hil_codec.hil_sensor_fields(
                        ImuSample(t_us, (0.0, 0.0, -3.711), (0.0, 0.0, 0.0))
                    )
                ).pack(mav),
            )
        )
        sock.sendto(frame, ("127.0.0.1", port))
        data, _ = sock.recvfrom(65535)
        mav.parse_buffer(data)
    wall = time.perf_counter() - start
    child.join(10)
    return PING_PONG_STEPS / RATE_HZ / wall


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
    baseline = ping_pong_rtf()
    print(f"baseline ping-pong (pymavlink codec, 2 processes): {baseline:.2f}x real time")
    line, rtf = sitl_flight("max", None)
    print(
        f"mars-sitl run --speed max, 10 m square mission in gusts S2, no log: {line} "
        f"({rtf / baseline:.0%} of the baseline); target >= 5x"
    )
    # logging on and off alternately, twice each, so that machine noise hits both alike
    with tempfile.TemporaryDirectory() as scratch:
        off, on = [], []
        for _ in range(3):
            on.append(sitl_flight("max", None, Path(scratch))[1])
            off.append(sitl_flight("max", None)[1])
    on_rtf, off_rtf = statistics.median(on), statistics.median(off)
    step_off_us, step_on_us = 1e6 / (RATE_HZ * off_rtf), 1e6 / (RATE_HZ * on_rtf)
    print(
        f"logging: {on_rtf:.2f}x real time with the MCAP log, {off_rtf:.2f}x without"
        f" (median of 3 each, alternating): step {step_on_us:.0f} us vs {step_off_us:.0f} us,"
        f" logging costs {step_on_us / step_off_us - 1:.0%} of the step; target <= 30 %"
    )
    for speed, seconds in ((1.0, 20.0), (2.0, 20.0)):
        line, rtf = sitl_flight(f"{speed:g}", seconds)
        print(
            f"mars-sitl run --speed {speed:g}, {seconds:g} s simulated: {rtf:.4f}x real time"
            f" (error {abs(rtf / speed - 1):.2%})"
        )


if __name__ == "__main__":
    main()
