"""A fake vehicle over real UDP for the ground station's protocol clients.

The ground station listens (``udpin``); the fake vehicle is a pymavlink ``udpout`` connection
to that port, system 1 component 1, heartbeating as an autopilot from a thread of its own. A
subclass answers one protocol in :meth:`FakeVehicle.handle`, for the message types it names in
``wanted``. The thread polls in short waits and stops when the ``with`` block ends or after
``lifetime_s`` in any case, so a test that goes wrong cannot leave it running.
"""

from __future__ import annotations

import threading
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

JOIN_TIMEOUT_S = 5.0  # the thread ends within one poll; this bounds a handler that hangs


class FakeVehicle:
    """Vehicle 1, component 1, at ``udpout:127.0.0.1:<port>``: heartbeats, then ``handle``."""

    wanted: frozenset[str] | None = None  # the message types handed to handle(); None: all
    heartbeat_period_s = 0.2
    poll_s = 0.05  # longest wait for one message, so heartbeats keep their cadence
    mav_type = mavlink2.MAV_TYPE_COAXIAL
    system_status = 0  # MAV_STATE_UNINIT

    def __init__(self, port: int, *, lifetime_s: float = 15.0) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="common"
        )
        self.lifetime_s = lifetime_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> FakeVehicle:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(JOIN_TIMEOUT_S)
        self.conn.close()

    def beat(self) -> None:
        """Sent every ``heartbeat_period_s``; a subclass may add its own periodic messages."""
        self.conn.mav.heartbeat_send(
            self.mav_type, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, self.system_status
        )

    def handle(self, msg: mavlink2.MAVLink_message) -> None:
        """Answers one received message of a ``wanted`` type (called on the vehicle's thread)."""
        raise NotImplementedError

    def _run(self) -> None:
        deadline_s = time.monotonic() + self.lifetime_s
        # recv_match takes a list or a set of types, not a frozenset
        types = sorted(self.wanted) if self.wanted is not None else None
        next_beat_s = 0.0
        while not self._stop.is_set() and time.monotonic() < deadline_s:
            if time.monotonic() >= next_beat_s:
                next_beat_s = time.monotonic() + self.heartbeat_period_s
                self.beat()
            msg = self.conn.recv_match(type=types, blocking=True, timeout=self.poll_s)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.handle(msg)
