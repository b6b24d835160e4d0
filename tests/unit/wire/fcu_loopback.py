"""A link on a free loopback port, for the tests that drive the FCU's services in one
process (the ``node`` fixture of conftest.py is built of them)."""

from __future__ import annotations

from sim_bridge.wire.link import LOOPBACK, UdpLink, bind_udp


def loopback_link(name: str, remote: tuple[str, int] | None = None, system: int = 1) -> UdpLink:
    """A link on a free loopback port: the FCU's own (system 1, component 1) or a ground
    station's (component 190)."""
    sock = bind_udp(LOOPBACK, 0, name)
    component = 1 if system == 1 else 190
    return UdpLink(name, sock, remote=remote, source_system=system, source_component=component)
