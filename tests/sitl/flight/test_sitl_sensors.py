"""The simulator's rangefinder and visual odometry on the HIL link, with a real process.

The simulator runs as ``mars-sitl run`` starts it (``python -m sim_bridge``, lockstep at
--speed max); a bare pymavlink HIL client answers every step, lifts off at once and climbs.
Over 4 s of simulated time it must see DISTANCE_SENSOR at 50 Hz and, above 1 m, the VIO's
ODOMETRY at 30 Hz, with the fields common.xml and PX4 expect.
"""

from __future__ import annotations

import itertools
import time

from sitl_harness import free_udp_ports
from test_sitl_lockstep import MiniFcu, start_module, stop

from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.wire import hil_codec

LIFT = ActuatorCommands(0.9, 0.9, 0.0, 0.0)  # passes 1 m about 1.4 s after lift-off
STEPS = 1600  # 4 s at 400 Hz
STEP_TIMEOUT_S = 2.0  # wall time per step; a lockstep turn takes well under a millisecond
VIO_WINDOW_S = (2.0, 4.0)  # well above 1 m (about 2.9 m at 2 s): every frame gives a fix


def test_rangefinder_and_vio_arrive_at_their_rates_with_their_fields() -> None:
    (port,) = free_udp_ports(1)
    sim = start_module("sim_bridge", f"--port={port}", "--speed=max")
    fcu = MiniFcu(port)
    ranges, fixes = [], []
    try:
        deadline = time.monotonic() + 120.0  # the whole run, on a loaded 2-core machine
        step_usec = None
        answered = 0
        while answered < STEPS:
            assert time.monotonic() < deadline, f"only {answered} of {STEPS} steps in 120 s"
            for msg in fcu.receive(STEP_TIMEOUT_S):
                kind = msg.get_type()
                if kind == "DISTANCE_SENSOR":
                    ranges.append(msg)
                elif kind == "ODOMETRY" and hil_codec.is_vio_odometry(msg):
                    fixes.append((step_usec, msg))
                elif kind == "HIL_SENSOR" and msg.time_usec != step_usec:
                    step_usec = msg.time_usec
                    fcu.answer(step_usec, LIFT)
                    answered += 1
    finally:
        stop(sim)
    # the first sample is the pad's, at t = 0; the grid restarts at the first step in flight
    # (2.5 ms): from there on 50 Hz over 4 s of simulated time, one sample every 8th step, 200
    # (the datagram after the last answer may add one)
    assert ranges[0].time_boot_ms == 0 and ranges[1].time_boot_ms == 2, ranges[1].time_boot_ms
    ranges = ranges[1:]
    assert len(ranges) in (200, 201), len(ranges)
    stamps_ms = [m.time_boot_ms for m in ranges]
    # stamps in whole ms of 2.5 + 20 j ms: 2, 22, 42 ...
    assert all(b - a == 20 for a, b in itertools.pairwise(stamps_ms)), stamps_ms[:9]
    for m in ranges:
        assert (m.orientation, m.type) == (25, 0)  # PITCH_270 (down), LASER
        assert (m.min_distance, m.max_distance, m.covariance) == (5, 4000, 6)
    in_range = [m for m in ranges if m.signal_quality == 100]
    assert in_range and max(m.current_distance for m in in_range) > 300  # it climbed past 3 m
    # 30 Hz in a 2 s window: 60 fixes (+-1 at the window's edges)
    lo, hi = (int(t * 1e6) for t in VIO_WINDOW_S)
    window = [m for _, m in fixes if lo <= m.time_usec < hi]
    assert 59 <= len(window) <= 61, len(window)
    for sent_usec, m in fixes:
        assert sent_usec - m.time_usec == 50_000 - 2500  # 50 ms latency: capture before send
        assert (m.frame_id, m.child_frame_id) == (20, 12)  # LOCAL_FRD, BODY_FRD
        assert m.quality == 100 and m.reset_counter == 0
        assert m.pose_covariance[0] > 0.0 and m.velocity_covariance[0] > 0.0
    # no fix below 1 m: the first one comes about 1.4 s after lift-off
    assert fixes and fixes[0][1].time_usec > 1_000_000
