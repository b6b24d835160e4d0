"""MAVLink 2 over UDP: the link and the router that both processes use.

A :class:`UdpLink` is one UDP socket bound on loopback (or an address the user gives), with its
own MAVLink 2 codec. It sends to a configured remote and also answers every peer that has sent
to it, as PX4's SITL links do (mavlink-protocol.md §1.2). Received bytes that do not parse
are counted, never raised: a malformed frame costs one counter increment, not the process.
Once :meth:`UdpLink.set_signing_key` gave it a key, a link signs everything it sends (frames
packed elsewhere and forwarded unsigned are signed on the way out) and drops, counted, every
frame that is not correctly signed (sim_bridge/wire/signing.py, mavlink-protocol.md §4.4).

Sequence numbers count frames per link and per sender (mavlink-protocol.md: a receiver counts
the gaps of each (system, component) as lost frames, as pymavlink, QGroundControl and MAVProxy
do). A link numbers the frames of its own component with its codec's ``mav.seq`` (pymavlink's
pack and :func:`~sim_bridge.wire.codec.pack_frame` both use it), and the frames it forwards
with a counter of its own per source (system, component): a ground station sees every
component numbered contiguously on its link, whichever other links the frames came from and
however many of them were not routed to it (:meth:`UdpLink.forward`).

:class:`Router` implements MAVLink routing for a component with several links: it remembers
on which link each (system, component) was seen and tells the caller where a targeted message
must be forwarded (ARCHITECTURE.md "the FCU is the MAVLink router of the vehicle").
"""

from __future__ import annotations

import errno
import socket
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.wire.codec import FrameHeader, parse_datagram
from sim_bridge.wire.signing import LinkSigning, SigningCounters

LOOPBACK = "127.0.0.1"
Address = tuple[str, int]
_MAX_DATAGRAM = 65535
_MAX_PEERS = 16  # a vehicle has a handful of ground stations; more is a scan or a bug
_SIGNATURE_REJECTED = "Invalid signature"  # pymavlink's BAD_DATA reason for a refused frame


class PortInUseError(OSError):
    """The port to bind is taken; the message is one sentence naming it."""


@dataclass(slots=True)
class LinkCounters:
    """What crossed a link, for telemetry and the log."""

    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0  # frames that failed to parse (bad CRC, truncated, unknown id, garbage)
    tx_messages: int = 0
    tx_errors: int = 0  # sends the OS refused (peer gone, buffer full)
    peers_refused: int = 0  # senders beyond _MAX_PEERS, not answered
    rx_foreign: int = 0  # datagrams from other senders on a link locked to one peer
    signing: SigningCounters = field(default_factory=SigningCounters)  # by reason

    @property
    def rejected(self) -> int:
        """Frames refused on this link: unparsable ones and those signing refused (the
        SYS_STATUS ``errors_comm`` of the ground links)."""
        return self.rx_bad + self.signing.rejected


def bind_udp(host: str, port: int, what: str) -> socket.socket:
    """A non-blocking UDP socket bound to ``(host, port)``; :class:`PortInUseError` if taken."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise PortInUseError(f"{what} port {host}:{port} is already in use") from None
        raise PortInUseError(f"cannot bind the {what} port {host}:{port}: {exc.strerror}") from None
    sock.setblocking(False)
    return sock


class UdpLink:
    """One MAVLink 2 endpoint on a UDP socket."""

    def __init__(
        self,
        name: str,
        sock: socket.socket,
        *,
        remote: Address | None,
        source_system: int,
        source_component: int,
        link_id: int = 0,
    ) -> None:
        self.name = name
        self.sock = sock
        self.remote = remote
        self.peers: list[Address] = []
        self.locked = False
        # Optional observers of every good frame received and every frame sent (the log).
        self.tap_rx: Callable[[bytes], None] | None = None
        self.tap_tx: Callable[[bytes], None] | None = None
        # Message ids this end never reads: counted, checked and tapped, but not decoded nor
        # returned (on an unsigned link; a signed one decodes everything to check it).
        self.undecoded: frozenset[int] = frozenset()
        self.mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        self.counters = LinkCounters()
        self.signing = LinkSigning(self.mav, self.counters.signing, link_id=link_id)
        # the next sequence number of each other component whose frames this link forwards
        self._forwarded_seq: dict[tuple[int, int], int] = {}

    def set_signing_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Sign with ``key`` and accept only frames signed with it; None: no signing."""
        self.signing.install(key, initial_timestamp)

    def fileno(self) -> int:
        return self.sock.fileno()

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    def receive(self, max_datagrams: int | None = None) -> list[mavlink2.MAVLink_message]:
        """Every message waiting on the socket (non-blocking), or those of the first
        ``max_datagrams`` datagrams; bad frames are counted."""
        return [msg for msg, _ in self.receive_with_senders(max_datagrams)]

    def receive_with_senders(
        self, max_datagrams: int | None = None
    ) -> list[tuple[mavlink2.MAVLink_message, Address]]:
        """Like :meth:`receive`, with the address each message came from."""
        messages: list[tuple[mavlink2.MAVLink_message, Address]] = []
        counters = self.counters
        datagrams = 0
        while max_datagrams is None or datagrams < max_datagrams:
            try:
                data, addr = self.sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return messages
            except OSError:
                # ICMP port-unreachable from an earlier send surfaces here on Linux
                counters.tx_errors += 1
                continue
            datagrams += 1
            counters.rx_datagrams += 1
            if self.locked and addr != self.remote:
                counters.rx_foreign += 1
                continue
            signing = self.signing.active
            if not signing:
                self._remember(addr)
            bad_before = counters.rx_bad + counters.signing.rejected
            fast = None if signing else parse_datagram(data, self.undecoded)
            if fast is not None:
                # whole, valid, unsigned frames: what pymavlink would give, several times faster
                counters.rx_messages += len(fast)
                for msg in fast:
                    if type(msg) is bytes:  # one of ``undecoded``: only seen by the tap
                        if self.tap_rx is not None:
                            self.tap_rx(msg)
                        continue
                    messages.append((msg, addr))
                    if self.tap_rx is not None:
                        self.tap_rx(msg.get_msgbuf())
                continue
            try:
                parsed = self.mav.parse_buffer(data) or ()
            except mavlink2.MAVError:
                parsed = ()
                counters.rx_bad += 1
            accepted = False
            if self._drop_partial_frame():
                counters.rx_bad += 1
            for msg in parsed:
                if msg.get_type() == "BAD_DATA":
                    # a signing rejection is counted by its reason in counters.signing
                    if msg.reason != _SIGNATURE_REJECTED:
                        counters.rx_bad += 1
                elif isinstance(msg, mavlink2.MAVLink_unknown):
                    # an id this dialect lacks has no CRC_EXTRA, so its CRC cannot be checked:
                    # one flipped msgid bit passes as such; refused as PX4's parser does
                    counters.rx_bad += 1
                else:
                    accepted = True
                    counters.rx_messages += 1
                    messages.append((msg, addr))
                    if self.tap_rx is not None:
                        self.tap_rx(msg.get_msgbuf())
            if not accepted and counters.rx_bad + counters.signing.rejected == bad_before:
                # nothing in it parsed and nothing was counted yet (an empty datagram, bytes
                # pymavlink skipped silently): still one rejected datagram, never a silent one
                counters.rx_bad += 1
            if signing and accepted:
                self._remember(addr)  # a sender without the key is not answered
        return messages

    def _drop_partial_frame(self) -> bool:
        """Forget bytes left over from this datagram: over UDP a frame never spans datagrams,
        so a tail is a truncated frame and must not swallow the start of the next datagram."""
        mav = self.mav
        if mav.buf_len() == 0:
            return False
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return True

    def lock_to(self, addr: Address) -> None:
        """Talk to ``addr`` only: a point-to-point link (the HIL link once the FCU is known)."""
        self.remote = addr
        self.peers.clear()
        self.locked = True

    def _remember(self, addr: Address) -> None:
        if addr == self.remote or addr in self.peers:
            return
        if len(self.peers) >= _MAX_PEERS:
            self.counters.peers_refused += 1
            return
        self.peers.append(addr)

    def destinations(self) -> Iterable[Address]:
        if self.remote is not None:
            yield self.remote
        yield from self.peers

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        """Pack ``msg`` with this link's ids and next sequence number and send it to the
        remote and every peer."""
        frame = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF  # pymavlink's pack leaves that to send()
        self.send_bytes(frame)

    def forward(self, frame: bytes, *, signature_checked: bool = False) -> None:
        """Send ``frame``, another component's (routed through this end), numbered with this
        link's counter of its source (system, component) and, on a signing link, signed.

        A signed frame's signature covers its sequence number. When this end checked that
        signature on arrival (``signature_checked``: with the key this link signs with) and
        this link signs, the frame is renumbered and signed again, by this link (its link id
        and timestamp): it vouches for nothing this end had not verified. Any other signed
        frame goes unchanged, its origin's numbering and signature kept: this end cannot
        vouch for it, and renumbering it would break it.
        """
        header = FrameHeader.of(frame)
        if header is not None and (
            not header.signed or (signature_checked and self.signing.active)
        ):
            frame = header.renumbered(frame, self._next_seq(header.source))
        self.send_bytes(frame)

    def _next_seq(self, source: tuple[int, int]) -> int:
        """The next sequence number of ``source``'s frames on this link; this link's own
        component shares its codec's counter (a sender that claims our ids)."""
        mav = self.mav
        if source == (mav.srcSystem, mav.srcComponent):
            seq = mav.seq
            mav.seq = (seq + 1) & 0xFF
            return seq
        seq = self._forwarded_seq.get(source, 0)
        self._forwarded_seq[source] = (seq + 1) & 0xFF
        return seq

    def send_bytes(self, frame: bytes) -> None:
        """Send a frame as it is: one of this link's component numbered with this link's
        ``mav`` (:func:`~sim_bridge.wire.codec.pack_frame`, the lockstep's path), or one
        :meth:`forward` numbered. On a signing link an unsigned one is signed here, so that
        all this link sends is signed."""
        if self.signing.active:
            signed = self.signing.sign_frame(frame)
            if signed is None:
                self.counters.signing.tx_unsignable += 1
                return
            frame = signed
        if self.tap_tx is not None:
            self.tap_tx(frame)
        for addr in self.destinations():
            try:
                self.sock.sendto(frame, addr)
                self.counters.tx_messages += 1
            except OSError:
                self.counters.tx_errors += 1

    def close(self) -> None:
        self.sock.close()


def message_target(msg: mavlink2.MAVLink_message) -> tuple[int, int]:
    """``(target_system, target_component)``; 0 stands for broadcast / absent."""
    return (getattr(msg, "target_system", 0) or 0, getattr(msg, "target_component", 0) or 0)


class Router:
    """Where each (system, component) was last heard, and where a message must go."""

    def __init__(self) -> None:
        self._seen: dict[tuple[int, int], UdpLink] = {}

    def learn(self, msg: mavlink2.MAVLink_message, link: UdpLink) -> None:
        self._seen[(msg.get_srcSystem(), msg.get_srcComponent())] = link

    def link_of(self, system: int, component: int) -> UdpLink | None:
        return self._seen.get((system, component))

    def forward_targets(
        self, msg: mavlink2.MAVLink_message, came_from: UdpLink, links: Iterable[UdpLink]
    ) -> list[UdpLink]:
        """The other links ``msg`` must be forwarded to (MAVLink routing rules).

        Targeted at a known component: the link it was seen on. Targeted at a whole system
        (component 0): every link where a component of that system was seen. Broadcast: every
        other link. Never back to the link it came from.
        """
        system, component = message_target(msg)
        if system == 0:
            return [link for link in links if link is not came_from]
        if component != 0:
            link = self._seen.get((system, component))
            return [link] if link is not None and link is not came_from else []
        found: list[UdpLink] = []
        for (sys_id, _), link in self._seen.items():
            if sys_id == system and link is not came_from and link not in found:
                found.append(link)
        return found
