"""MAVLink 2 over UDP (sim_bridge.wire.link): the link on real loopback sockets, and routing.

Every socket is a real one bound to an ephemeral loopback port; every wait for a datagram is
bounded by RECEIVE_TIMEOUT_S. Loopback delivers a datagram in microseconds, so 2 s is only
reached when something is broken.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.wire import link as mavlink_link
from sim_bridge.wire.link import (
    LOOPBACK,
    PortInUseError,
    Router,
    UdpLink,
    bind_udp,
    message_target,
)

RECEIVE_TIMEOUT_S = 2.0
QUIET_S = 0.1  # how long "nothing more arrives" is watched; loopback needs microseconds
FCU = (1, 1)
GCS = (255, 190)


def heartbeat() -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )


def frame_from(ids: tuple[int, int], msg: mavlink2.MAVLink_message) -> bytes:
    return msg.pack(mavlink2.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1]))


def decoded(ids: tuple[int, int], msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """``msg`` as received from ``ids``: packed and parsed back by a fresh codec."""
    parsed = mavlink2.MAVLink(None).parse_buffer(frame_from(ids, msg))
    assert parsed is not None and len(parsed) == 1
    return parsed[0]


def command_to(system: int, component: int) -> mavlink2.MAVLink_command_long_message:
    return mavlink2.MAVLink_command_long_message(
        system, component, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0
    )


@pytest.fixture
def sockets() -> Iterator[list[socket.socket]]:
    """Raw UDP sockets a test opens; all closed at the end."""
    opened: list[socket.socket] = []
    yield opened
    for sock in opened:
        sock.close()


@pytest.fixture
def links() -> Iterator[list[UdpLink]]:
    opened: list[UdpLink] = []
    yield opened
    for link in opened:
        link.close()


def new_link(
    links: list[UdpLink], name: str, remote: tuple[str, int] | None = None, ids=FCU
) -> UdpLink:
    link = UdpLink(
        name,
        bind_udp(LOOPBACK, 0, name),
        remote=remote,
        source_system=ids[0],
        source_component=ids[1],
    )
    links.append(link)
    return link


def raw_socket(sockets: list[socket.socket]) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOOPBACK, 0))
    sock.settimeout(RECEIVE_TIMEOUT_S)
    sockets.append(sock)
    return sock


def receive(link: UdpLink, count: int) -> list[mavlink2.MAVLink_message]:
    """Wait until ``link`` has delivered ``count`` messages, then watch QUIET_S for more."""
    got: list[mavlink2.MAVLink_message] = []
    deadline = time.monotonic() + RECEIVE_TIMEOUT_S
    while len(got) < count:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(
                f"{link.name}: {len(got)} of {count} messages within {RECEIVE_TIMEOUT_S} s; "
                f"counters {link.counters}"
            )
        select.select([link], [], [], remaining)
        got.extend(link.receive())
    select.select([link], [], [], QUIET_S)
    got.extend(link.receive())
    return got


def drain(link: UdpLink, datagrams: int) -> None:
    """Wait until ``link`` has read ``datagrams`` datagrams in all (good or bad)."""
    deadline = time.monotonic() + RECEIVE_TIMEOUT_S
    while link.counters.rx_datagrams < datagrams:
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"{link.name}: only {link.counters} within {RECEIVE_TIMEOUT_S} s"
        select.select([link], [], [], remaining)
        link.receive()


def bad_crc(frame: bytes) -> bytes:
    broken = bytearray(frame)
    broken[-1] ^= 0xFF  # the last byte is the high byte of the CRC
    return bytes(broken)


# ---- receiving ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad",
    [
        pytest.param(b"\x00not mavlink at all\xff" * 4, id="garbage"),
        pytest.param(frame_from(GCS, heartbeat())[:-5], id="truncated"),
        pytest.param(b"\xfd", id="a lone start byte"),
        pytest.param(bad_crc(frame_from(GCS, heartbeat())), id="wrong CRC"),
    ],
)
def test_a_bad_datagram_is_counted_and_the_next_good_one_still_arrives(
    links: list[UdpLink], sockets: list[socket.socket], bad: bytes
) -> None:
    """Given a link, when a datagram that does not parse arrives, then receive() raises
    nothing, returns no message and counts it in rx_bad as soon as it is read; and a good
    heartbeat in the next datagram is delivered intact (over UDP a frame never spans two
    datagrams, so a truncated tail must not swallow the next one)."""
    link = new_link(links, "fcu")
    sender = raw_socket(sockets)
    sender.sendto(bad, (LOOPBACK, link.local_port))
    drain(link, 1)
    assert link.counters.rx_messages == 0
    assert link.counters.rx_bad >= 1, link.counters  # garbage may count as several chunks

    sender.sendto(frame_from(GCS, heartbeat()), (LOOPBACK, link.local_port))
    got = receive(link, 1)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert (got[0].get_srcSystem(), got[0].get_srcComponent()) == GCS


def test_several_frames_in_one_datagram_all_arrive_in_order(
    links: list[UdpLink], sockets: list[socket.socket]
) -> None:
    link = new_link(links, "fcu")
    sender = raw_socket(sockets)
    frames = [frame_from(GCS, command_to(1, 1)) for _ in range(2)]
    datagram = frame_from(GCS, heartbeat()) + frames[0] + frames[1]
    sender.sendto(datagram, (LOOPBACK, link.local_port))
    got = receive(link, 3)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "COMMAND_LONG", "COMMAND_LONG"]
    assert link.counters.rx_datagrams == 1
    assert link.counters.rx_messages == 3
    assert link.counters.rx_bad == 0


# ---- peers and sending ----------------------------------------------------------------------


def test_send_reaches_the_remote_and_every_peer_that_wrote(
    links: list[UdpLink], sockets: list[socket.socket]
) -> None:
    """Given a link with a configured remote, when another sender writes to it, then that
    sender is remembered as a peer, and one send() reaches both the remote and the peer, with
    the link's own system and component ids."""
    remote = raw_socket(sockets)
    link = new_link(links, "fcu", remote=remote.getsockname())
    peer = raw_socket(sockets)
    peer.sendto(frame_from(GCS, heartbeat()), (LOOPBACK, link.local_port))
    receive(link, 1)
    assert link.peers == [peer.getsockname()]

    link.send(heartbeat())
    for sock in (remote, peer):
        data, addr = sock.recvfrom(65535)
        assert addr == (LOOPBACK, link.local_port)
        parsed = mavlink2.MAVLink(None).parse_buffer(data)
        assert parsed is not None and [m.get_type() for m in parsed] == ["HEARTBEAT"]
        assert (parsed[0].get_srcSystem(), parsed[0].get_srcComponent()) == FCU
    assert link.counters.tx_messages == 2


def test_the_remote_is_not_also_a_peer(links: list[UdpLink], sockets: list[socket.socket]) -> None:
    """A message from the configured remote does not add it again (it would get each send
    twice)."""
    remote = raw_socket(sockets)
    link = new_link(links, "fcu", remote=remote.getsockname())
    remote.sendto(frame_from(GCS, heartbeat()), (LOOPBACK, link.local_port))
    receive(link, 1)
    assert link.peers == []
    assert list(link.destinations()) == [remote.getsockname()]


def test_senders_beyond_the_peer_limit_are_counted_and_not_answered(
    links: list[UdpLink], sockets: list[socket.socket]
) -> None:
    """Given a link, when one more sender than the peer limit writes to it, then the first
    ones become peers in arrival order, the last is refused and counted, and its message is
    still received."""
    limit = mavlink_link._MAX_PEERS
    link = new_link(links, "fcu")
    senders = [raw_socket(sockets) for _ in range(limit + 1)]
    for sender in senders:
        sender.sendto(frame_from(GCS, heartbeat()), (LOOPBACK, link.local_port))
        drain(link, senders.index(sender) + 1)  # one at a time, so the order is known
    assert link.counters.rx_messages == limit + 1
    assert link.peers == [s.getsockname() for s in senders[:limit]]
    assert link.counters.peers_refused == 1


def test_a_locked_link_ignores_other_senders(
    links: list[UdpLink], sockets: list[socket.socket]
) -> None:
    """Given a link locked to one address, a datagram from any other sender is counted as
    foreign, not parsed and not remembered as a peer."""
    partner = raw_socket(sockets)
    stranger = raw_socket(sockets)
    link = new_link(links, "hil")
    link.lock_to(partner.getsockname())
    stranger.sendto(frame_from(GCS, heartbeat()), (LOOPBACK, link.local_port))
    drain(link, 1)
    assert link.counters.rx_foreign == 1
    assert link.counters.rx_messages == 0
    partner.sendto(frame_from(GCS, heartbeat()), (LOOPBACK, link.local_port))
    assert len(receive(link, 1)) == 1
    assert list(link.destinations()) == [partner.getsockname()]


def test_binding_a_taken_port_names_it(sockets: list[socket.socket]) -> None:
    taken = raw_socket(sockets)
    port = taken.getsockname()[1]
    with pytest.raises(PortInUseError) as raised:
        bind_udp(LOOPBACK, port, "GCS")
    assert str(raised.value) == f"GCS port {LOOPBACK}:{port} is already in use"
    assert isinstance(raised.value, OSError)


# ---- routing --------------------------------------------------------------------------------


class Topology:
    """Three links of an FCU: the simulator, a ground station, an onboard computer."""

    def __init__(self, links: list[UdpLink]) -> None:
        self.sim = new_link(links, "sim")
        self.gcs = new_link(links, "gcs")
        self.companion = new_link(links, "companion")
        self.all = [self.sim, self.gcs, self.companion]
        self.router = Router()
        # system 2 has its autopilot behind the simulator link and a camera behind the
        # companion link; the ground station is (255, 190)
        self.router.learn(decoded((2, 1), heartbeat()), self.sim)
        self.router.learn(decoded((2, 100), heartbeat()), self.companion)
        self.router.learn(decoded(GCS, heartbeat()), self.gcs)

    def targets(self, msg: mavlink2.MAVLink_message, came_from: UdpLink) -> list[str]:
        return [link.name for link in self.router.forward_targets(msg, came_from, self.all)]


def test_a_message_for_a_known_component_goes_to_its_link_only(links: list[UdpLink]) -> None:
    net = Topology(links)
    assert net.targets(decoded(GCS, command_to(2, 100)), net.gcs) == ["companion"]
    assert net.router.link_of(2, 100) is net.companion


def test_a_message_for_an_unknown_component_goes_nowhere(links: list[UdpLink]) -> None:
    net = Topology(links)
    assert net.targets(decoded(GCS, command_to(2, 42)), net.gcs) == []
    assert net.targets(decoded(GCS, command_to(9, 1)), net.gcs) == []


def test_a_message_for_a_whole_system_goes_wherever_that_system_was_seen(
    links: list[UdpLink],
) -> None:
    net = Topology(links)
    assert sorted(net.targets(decoded(GCS, command_to(2, 0)), net.gcs)) == ["companion", "sim"]


def test_a_broadcast_goes_to_every_other_link(links: list[UdpLink]) -> None:
    net = Topology(links)
    for came_from in net.all:
        expected = [link.name for link in net.all if link is not came_from]
        assert net.targets(decoded(GCS, heartbeat()), came_from) == expected
        assert net.targets(decoded(GCS, command_to(0, 0)), came_from) == expected


def test_nothing_is_sent_back_to_the_link_it_came_from(links: list[UdpLink]) -> None:
    """A message targeted at a component behind the very link it arrived on is not echoed
    back; for a whole system, only the other links of that system remain."""
    net = Topology(links)
    assert net.targets(decoded((2, 1), command_to(2, 100)), net.companion) == []
    assert net.targets(decoded((2, 1), command_to(2, 0)), net.sim) == ["companion"]


def test_message_target_of_an_untargeted_message_is_broadcast() -> None:
    assert message_target(decoded(GCS, heartbeat())) == (0, 0)
    assert message_target(decoded(GCS, command_to(2, 100))) == (2, 100)
