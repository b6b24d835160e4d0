"""Over UDP a MAVLink frame never spans datagrams: a truncated frame must not eat the next one."""

from __future__ import annotations

import select
import socket

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.wire.link import UdpLink, bind_udp


def test_a_truncated_frame_does_not_swallow_the_next_datagram() -> None:
    # given a link and a sender
    link = UdpLink(
        "test", bind_udp("127.0.0.1", 0, "test"), remote=None, source_system=1, source_component=1
    )
    sender = mavlink2.MAVLink(None, srcSystem=200, srcComponent=1)
    heartbeat = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    frame = heartbeat.pack(sender)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        # when a frame cut short arrives, then a whole one in the next datagram
        raw.sendto(frame[:-3], ("127.0.0.1", link.local_port))
        raw.sendto(heartbeat.pack(sender), ("127.0.0.1", link.local_port))
        received = []
        for _ in range(20):  # bounded: at most 20 polls of 50 ms
            if len(received) >= 1 and link.counters.rx_datagrams >= 2:
                break
            select.select([link], [], [], 0.05)
            received.extend(link.receive())
    link.close()
    # then the whole frame is decoded and the cut one is counted as bad
    assert [m.get_type() for m in received] == ["HEARTBEAT"]
    assert link.counters.rx_bad == 1
