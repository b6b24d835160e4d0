"""HIGHRES_IMU at the rate a ground station asks for, end to end: MAVSDK's
``Telemetry.set_rate_imu(200)`` sends MAV_CMD_SET_MESSAGE_INTERVAL(105, 5000 us) and waits
for its ACK (the ``highres_imu`` example stopped there while it was UNSUPPORTED)."""

from __future__ import annotations

import itertools
import time

from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, running_sitl

from sim_bridge.plant.vehicle import VehicleParams

HIGHRES_IMU = mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU
WINDOW_S = 2.0  # wall seconds of stream counted
# The asked interval, read where load cannot move it: consecutive messages carry IMU samples
# 5 ms apart on the FCU's clock (two 400 Hz samples), so the median gap of their stamps is
# 5000 us however the machine schedules the processes (one sample of slack).
INTERVAL_US, INTERVAL_TOL_US = 5000, 2500
# On the wall clock the stream never bursts (no catch-up after a late slot: at most the asked
# 200 Hz); a descheduled FCU loses slots, 10-20 % of them on a 2-core machine running the
# suite on both cores and another SITL (160 Hz seen), so the count only shows it streams.
RATE_MIN_HZ, RATE_MAX_HZ = 100.0, 201.0
# on the pad the accelerometer reads the reaction to Mars gravity, -g_m along FRD z; the
# simulated BMI-160's noise and bias are a few hundredths of a m/s^2
PAD_ACCEL_TOL_MPS2 = 0.2


def count(gs: GroundStation, kind: str, window_s: float) -> list[mavlink2.MAVLink_message]:
    got = []
    end = time.monotonic() + window_s
    while (left := end - time.monotonic()) > 0:
        msg = gs.receive(min(left, 0.05))
        if msg is not None and msg.get_type() == kind and msg.get_srcComponent() == 1:
            got.append(msg)
    return got


def test_set_message_interval_streams_highres_imu_at_the_asked_rate() -> None:
    """Given SITL at --speed 1 (no HIGHRES_IMU by default), when 200 Hz is asked for, then it
    is ACCEPTED, MESSAGE_INTERVAL reports 5000 us, HIGHRES_IMU comes at 200 Hz carrying the
    pad's specific force with advancing stamps; -1 stops it."""
    with running_sitl(speed="1") as sitl, GroundStation(sitl) as gs:
        gs.wait_heartbeat()
        assert count(gs, "HIGHRES_IMU", 0.5) == []
        ack = gs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, HIGHRES_IMU, 5000)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED, ack
        gs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_MESSAGE_INTERVAL, 105)
        interval = gs.wait(
            "MESSAGE_INTERVAL",
            lambda m: m.message_id == HIGHRES_IMU,
            timeout_s=5.0,
            what="interval",
        )
        assert interval.interval_us == 5000, interval
        samples = count(gs, "HIGHRES_IMU", WINDOW_S)
        rate_hz = len(samples) / WINDOW_S
        assert RATE_MIN_HZ <= rate_hz <= RATE_MAX_HZ, f"HIGHRES_IMU at {rate_hz:.1f} Hz"
        g_m = VehicleParams().gravity_mps2
        worst = max(abs(m.zacc + g_m) for m in samples)
        assert worst < PAD_ACCEL_TOL_MPS2, f"zacc off -g_m by {worst:.3f} m/s^2"
        assert all(m.fields_updated == 0b111111 for m in samples)
        stamps = [m.time_usec for m in samples]
        # 2 s of simulated time at --speed 1; the stamps are the 400 Hz sample grid
        assert stamps == sorted(stamps) and stamps[-1] - stamps[0] > 1_500_000, stamps[::100]
        gaps = sorted(b - a for a, b in itertools.pairwise(stamps))
        median_gap = gaps[len(gaps) // 2]
        assert abs(median_gap - INTERVAL_US) <= INTERVAL_TOL_US, f"median gap {median_gap} us"
        ack = gs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, HIGHRES_IMU, -1)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED, ack
        count(gs, "HIGHRES_IMU", 0.1)  # what was on the way
        assert count(gs, "HIGHRES_IMU", 0.5) == []
