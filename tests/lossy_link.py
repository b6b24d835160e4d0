"""A test-only loss and delay injector on the GCS link: a UDP proxy on 127.0.0.1.

``mars-sitl run --gcs-port P`` makes the FCU send its GCS link to P; the FCU binds its own
port B (``--gcs-bind-port``) and answers whoever sends to it. The ground station is a
``udpin:127.0.0.1:G`` :class:`gcs.link.GcsLink`, which replies to the address it last heard
from. The proxy sits between them with two sockets::

    FCU (B) --> [fcu_sock bound on P] --down--> [gcs_sock, any port] --> GCS (G)
    FCU (B) <-- [fcu_sock bound on P] <--up---- [gcs_sock, any port] <-- GCS (G)

Uplink datagrams go to B *from* the socket bound on P, the FCU's configured remote, so the
FCU does not learn a second peer (it would send everything twice); downlink datagrams go to G
from ``gcs_sock``, so the ground station's replies come back to the socket that forwards them.

Each direction drops a datagram with probability ``loss`` and delays the rest by ``delay_s``
plus a uniform jitter in [0, ``jitter_s``] (which may reorder them, as a radio link does),
drawn from its own seeded :class:`random.Random`, so one direction's draws do not depend on
the other's traffic. Every datagram is counted (seen, dropped, delayed, forwarded) and the
MAVLink messages in it by name, seen and delivered, so a test can state how many requests a
client re-sent. The proxy runs in one daemon thread whose lifetime is bounded by
``lifetime_s``; :meth:`LossyLink.close` stops it.
"""

from __future__ import annotations

import heapq
import os
import random
import select
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, field, replace

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2

LOCALHOST = "127.0.0.1"
MAX_DATAGRAM = 65535
POLL_S = 0.05  # longest wait in the thread, so close() and the lifetime are kept to 50 ms
DEFAULT_LIFETIME_S = 600.0  # a forgotten proxy dies on its own


@dataclass(frozen=True, slots=True)
class Impairment:
    """What one direction does to datagrams: drop with probability ``loss``, delay the rest
    by ``delay_s`` + U(0, ``jitter_s``) seconds."""

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss must be in [0, 1], not {self.loss}")
        if self.delay_s < 0 or self.jitter_s < 0:
            raise ValueError(f"delay {self.delay_s} s and jitter {self.jitter_s} s must be >= 0")


@dataclass(slots=True)
class DirectionCounters:
    """Counted events of one direction; ``seen_msgs``/``delivered_msgs`` by MAVLink name."""

    seen: int = 0
    dropped: int = 0
    delayed: int = 0
    forwarded: int = 0
    send_errors: int = 0
    seen_msgs: Counter[str] = field(default_factory=Counter)
    delivered_msgs: Counter[str] = field(default_factory=Counter)

    def minus(self, before: DirectionCounters) -> DirectionCounters:
        """What happened between the snapshot ``before`` and this one."""
        return DirectionCounters(
            self.seen - before.seen,
            self.dropped - before.dropped,
            self.delayed - before.delayed,
            self.forwarded - before.forwarded,
            self.send_errors - before.send_errors,
            self.seen_msgs - before.seen_msgs,
            self.delivered_msgs - before.delivered_msgs,
        )

    def lost(self, name: str) -> int:
        """Messages ``name`` seen but not delivered."""
        return self.seen_msgs[name] - self.delivered_msgs[name]

    @property
    def loss_fraction(self) -> float:
        return self.dropped / self.seen if self.seen else 0.0

    def summary(self) -> str:
        return (
            f"{self.dropped} of {self.seen} datagrams dropped ({100 * self.loss_fraction:.1f} %),"
            f" {self.delayed} delayed"
        )


class _Direction:
    """One direction's impairment, generator, counters and MAVLink parser."""

    def __init__(self, name: str, impairment: Impairment, rng: random.Random) -> None:
        self.name = name
        self.impairment = impairment
        self.rng = rng
        self.counters = DirectionCounters()
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True

    def names(self, data: bytes) -> list[str]:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except mavlink2.MAVError:
            msgs = []
        # over UDP a frame never spans datagrams: forget a truncated tail
        self._parser.buf = bytearray()
        self._parser.buf_index = 0
        self._parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return [m.get_type() for m in msgs if m.get_type() != "BAD_DATA"]

    def decide(self, data: bytes) -> tuple[float | None, list[str]]:
        """(delay in s, or None to drop; the message names in ``data``)."""
        c = self.counters
        c.seen += 1
        names = self.names(data)
        c.seen_msgs.update(names)
        imp = self.impairment
        # draw both numbers for every datagram, so the drop sequence depends on the count only
        drop = self.rng.random() < imp.loss
        delay_s = imp.delay_s + imp.jitter_s * self.rng.random()
        if drop:
            c.dropped += 1
            return None, names
        if delay_s > 0:
            c.delayed += 1
        return delay_s, names


class LossyLink:
    """The proxy; see the module docstring. Use as a context manager or call :meth:`close`.

    ``fcu_port`` (P) is bound here (0 picks a free port, see :attr:`fcu_port`), ``fcu_bind_port``
    (B) is where the FCU listens, ``gcs_port`` (G) where the ground station listens. ``rng``
    seeds the two directions' generators.
    """

    def __init__(
        self,
        *,
        fcu_port: int,
        fcu_bind_port: int,
        gcs_port: int,
        rng: random.Random,
        up: Impairment = Impairment(),
        down: Impairment = Impairment(),
        lifetime_s: float = DEFAULT_LIFETIME_S,
    ) -> None:
        self.fcu_addr = (LOCALHOST, fcu_bind_port)
        self.gcs_addr = (LOCALHOST, gcs_port)
        self.fcu_sock = self._socket(fcu_port)
        self.gcs_sock = self._socket(0)
        self.lifetime_s = lifetime_s
        self._lock = threading.Lock()
        self._up, self._down = self._directions(rng, up, down)
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int], _Direction]] = []
        self._order = 0
        self._stop = threading.Event()
        self.expired = False  # True if the thread ended because its lifetime ran out
        self._thread = threading.Thread(target=self._run, name="lossy-link", daemon=True)
        self._thread.start()

    @staticmethod
    def _socket(port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.bind((LOCALHOST, port))
        sock.setblocking(False)
        return sock

    @property
    def fcu_port(self) -> int:
        """P: the port the FCU must send its GCS link to."""
        return self.fcu_sock.getsockname()[1]

    @property
    def up(self) -> DirectionCounters:
        """GCS -> FCU."""
        return self._up.counters

    @property
    def down(self) -> DirectionCounters:
        """FCU -> GCS."""
        return self._down.counters

    def reseed(
        self,
        rng: random.Random,
        *,
        up: Impairment | None = None,
        down: Impairment | None = None,
    ) -> None:
        """New generators (split from ``rng``), impairments if given, and zeroed counters: each
        test of a shared proxy draws its own reproducible loss sequence and counts its own."""
        with self._lock:
            self._up, self._down = self._directions(
                rng,
                up if up is not None else self._up.impairment,
                down if down is not None else self._down.impairment,
            )

    @staticmethod
    def _directions(
        rng: random.Random, up: Impairment, down: Impairment
    ) -> tuple[_Direction, _Direction]:
        return (
            _Direction("up", up, random.Random(rng.getrandbits(64))),
            _Direction("down", down, random.Random(rng.getrandbits(64))),
        )

    def snapshot(self) -> tuple[DirectionCounters, DirectionCounters]:
        """Copies of (up, down) counters, taken consistently with the thread."""
        with self._lock:
            return tuple(  # type: ignore[return-value]
                replace(
                    d.counters,
                    seen_msgs=Counter(d.counters.seen_msgs),
                    delivered_msgs=Counter(d.counters.delivered_msgs),
                )
                for d in (self._up, self._down)
            )

    def summary(self) -> str:
        return f"FCU->GCS: {self.down.summary()}; GCS->FCU: {self.up.summary()}"

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.fcu_sock.close()
        self.gcs_sock.close()

    def __enter__(self) -> LossyLink:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ---- the thread ---------------------------------------------------------------------

    def _run(self) -> None:
        end_s = time.monotonic() + self.lifetime_s
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= end_s:
                self.expired = True
                return
            self._flush(now)
            wait_s = POLL_S if not self._queue else min(POLL_S, max(0.0, self._queue[0][0] - now))
            try:
                ready, _, _ = select.select([self.fcu_sock, self.gcs_sock], [], [], wait_s)
            except (OSError, ValueError):
                return  # closed under us
            for sock in ready:
                self._drain(sock)

    def _drain(self, sock: socket.socket) -> None:
        for _ in range(1000):  # bounded: the next select comes round soon anyway
            try:
                data, addr = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue  # ICMP port unreachable from an earlier send
            with self._lock:
                if sock is self.fcu_sock:
                    if addr != self.fcu_addr:
                        continue  # not the FCU: a stray sender on P
                    direction, out, dest = self._down, self.gcs_sock, self.gcs_addr
                else:
                    if addr != self.gcs_addr:
                        continue
                    direction, out, dest = self._up, self.fcu_sock, self.fcu_addr
                delay_s, names = direction.decide(data)
                if delay_s is None:
                    continue
                direction.counters.delivered_msgs.update(names)
            due = time.monotonic() + delay_s
            self._order += 1
            heapq.heappush(self._queue, (due, self._order, out, data, dest, direction))
        self._flush(time.monotonic())

    def _flush(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, out, data, dest, direction = heapq.heappop(self._queue)
            try:
                out.sendto(data, dest)
                direction.counters.forwarded += 1
            except OSError:
                direction.counters.send_errors += 1
