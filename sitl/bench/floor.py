"""The floor of a lockstep step: two processes exchanging one step's frames and nothing else.

The simulator side packs ODOMETRY + HIL_STATE_QUATERNION + HIL_SENSOR with pymavlink's stock
codec (message objects, ``pack``) into one datagram; the FCU side parses it with
``parse_buffer`` and answers one HIL_ACTUATOR_CONTROLS, which the simulator parses. No
simulation and no control: what any Python lockstep over UDP costs on this machine. Each side
waits with a blocking ``recvfrom``, as a plain UDP program does; ``spin=True`` gives the same
exchange waiting as the stack does (sim_bridge/wire/lockstep_wait.py), for comparison.
"""

from __future__ import annotations

import multiprocessing as mp
import socket
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.sensors.imu import ImuSample
from sim_bridge.wire import hil_codec
from sim_bridge.wire.lockstep_wait import SpinWait

RATE_HZ = 400.0
_START_TIMEOUT_S = 30.0
_MAX_DATAGRAM = 65535


@dataclass(frozen=True, slots=True)
class FloorFigure:
    steps: int
    wall_s: float

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_s

    @property
    def real_time_factor(self) -> float:
        return self.steps_per_s / RATE_HZ


def _recv(sock: socket.socket, waiter: SpinWait | None) -> tuple[bytes, tuple[str, int]]:
    """One datagram: a blocking ``recvfrom`` (socket timeout set), or spin then block."""
    if waiter is not None and not waiter.wait((sock,), _START_TIMEOUT_S):
        raise TimeoutError(f"no frame within {_START_TIMEOUT_S:g} s")
    return sock.recvfrom(_MAX_DATAGRAM)


def _echo_fcu(port_queue: mp.Queue, steps: int, spin: bool) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(_START_TIMEOUT_S)
    port_queue.put(sock.getsockname()[1])
    waiter = SpinWait() if spin else None
    if spin:
        sock.setblocking(False)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    for _ in range(steps):
        data, addr = _recv(sock, waiter)
        sensor = mav.parse_buffer(data)[-1]
        fields = hil_codec.actuator_controls_fields(
            ActuatorCommands(0.5, 0.5, 0.0, 0.0), sensor.time_usec, True
        )
        sock.sendto(mavlink2.MAVLink_hil_actuator_controls_message(**fields).pack(mav), addr)


def ping_pong(steps: int, *, spin: bool = False) -> FloorFigure:
    """``steps`` lockstep exchanges between this process and a child; wall time measured."""
    queue: mp.Queue = mp.Queue()
    child = mp.Process(target=_echo_fcu, args=(queue, steps, spin), daemon=True)
    child.start()
    try:
        port = queue.get(timeout=_START_TIMEOUT_S)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(_START_TIMEOUT_S)
        waiter = SpinWait() if spin else None
        if spin:
            sock.setblocking(False)
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=25)
        ltp = LocalTangentPlane()
        state = VehicleState.hover((1.0, 2.0, 3.0))
        start = time.perf_counter()
        for k in range(steps):
            t_us = round(k * 1e6 / RATE_HZ)
            frame = b"".join(
                (
                    mavlink2.MAVLink_odometry_message(
                        **hil_codec.odometry_fields(state, t_us)
                    ).pack(mav),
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
            mav.parse_buffer(_recv(sock, waiter)[0])
        wall = time.perf_counter() - start
        sock.close()
    finally:
        child.join(_START_TIMEOUT_S)
        if child.is_alive():
            child.kill()
    return FloorFigure(steps, wall)
