"""The UDP ports of one SITL vehicle (ARCHITECTURE.md, as PX4 SITL, mavlink-protocol.md §1.2).

Instance ``i`` shifts every port by ``i``; the API remote is capped at 14549 as in PX4.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

HIL_BASE_PORT = 4560  # simulator binds 4560+i; the FCU sends to it
GCS_BIND_BASE = 18570  # FCU GCS link binds 18570+i ...
GCS_REMOTE_DEFAULT = 14550  # ... and sends to 14550
API_BIND_BASE = 14580  # FCU API link binds 14580+i ...
API_REMOTE_BASE = 14540  # ... and sends to 14540+i
API_REMOTE_MAX = 14549


@dataclass(frozen=True, slots=True)
class VehiclePorts:
    """Every port of one vehicle."""

    sim: int
    gcs_bind: int
    gcs_remote: int
    api_bind: int
    api_remote: int


def instance_ports(instance: int) -> VehiclePorts:
    """The default ports of SITL instance ``instance``."""
    return VehiclePorts(
        sim=HIL_BASE_PORT + instance,
        gcs_bind=GCS_BIND_BASE + instance,
        gcs_remote=GCS_REMOTE_DEFAULT,
        api_bind=API_BIND_BASE + instance,
        api_remote=min(API_REMOTE_BASE + instance, API_REMOTE_MAX),
    )


def free_udp_ports(count: int) -> list[int]:
    """``count`` distinct UDP ports free on 127.0.0.1 right now (the OS picks them): for
    benchmarks and tests that run beside other SITL instances without colliding."""
    socks = []
    try:
        for _ in range(count):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()
