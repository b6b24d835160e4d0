"""The ground station's MAVLink link: the one module of the GCS that sends and receives.

A :class:`GcsLink` is a pymavlink connection (``udpin:127.0.0.1:14550`` by default, where a
PX4-style SITL sends its GCS link) plus what every client of it needs:

* it heartbeats as a GCS (1 Hz wall clock, type GCS) while it waits, as QGroundControl does,
  so the FCU's GCS-loss failsafe sees a live ground station;
* it learns the vehicle's system id from the first autopilot heartbeat unless told one;
* it keeps the latest message of each kind from the autopilot, every STATUSTEXT (chunks
  joined, §2.9) and every MISSION_ITEM_REACHED, in a :class:`VehicleView`;
* :meth:`GcsLink.wait` returns the first matching message or raises :class:`GcsTimeoutError`,
  a sentence saying what did not arrive and the last such message seen;
* with a signing key it signs what it sends and ignores (counts) frames from the vehicle that
  are not signed with it (MAVLink 2 signing, mavlink-protocol.md §4.4; sim_bridge/wire/signing.py).

The protocol clients (commands, missions, parameters, FTP) build on :meth:`send` and
:meth:`wait`; none of them opens a socket of its own.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.wire.signing import KEY_LEN_B, LinkSigning, SigningCounters

DEFAULT_URL = "udpin:127.0.0.1:14550"
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER, as QGroundControl (§2.10)
AUTOPILOT_COMPONENT_ID = 1
SIM_COMPONENT_ID = 25
HEARTBEAT_PERIOD_S = 1.0
POLL_S = 0.05  # longest blocking read, so heartbeats and deadlines are kept to 50 ms

Message = mavlink2.MAVLink_message


class GcsError(Exception):
    """A ground-station operation failed; the message is one sentence for the operator."""


class GcsTimeoutError(GcsError):
    """Something the ground station waited for did not arrive in time."""


@dataclass
class VehicleView:
    """What the ground station has heard from the vehicle so far."""

    latest: dict[str, Message] = field(default_factory=dict)
    statustexts: list[str] = field(default_factory=list)
    reached: list[int] = field(default_factory=list)
    received: int = 0
    _chunk_id: int = 0

    def note(self, msg: Message, vehicle: int | None) -> None:
        self.received += 1
        kind = msg.get_type()
        if vehicle is not None and msg.get_srcSystem() != vehicle:
            return
        if msg.get_srcComponent() == AUTOPILOT_COMPONENT_ID:
            self.latest[kind] = msg
        if kind == "STATUSTEXT":
            text = msg.text
            if msg.id and self._chunk_id == msg.id and self.statustexts:
                self.statustexts[-1] += text
            else:
                self.statustexts.append(text)
            self._chunk_id = msg.id
        elif kind == "MISSION_ITEM_REACHED" and msg.get_srcComponent() == AUTOPILOT_COMPONENT_ID:
            self.reached.append(msg.seq)


class GcsLink:
    """A pymavlink connection to one vehicle, heartbeating as a GCS."""

    def __init__(
        self,
        url: str = DEFAULT_URL,
        *,
        target_system: int | None = None,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        signing_key: bytes | None = None,
    ) -> None:
        try:
            self.conn = mavutil.mavlink_connection(
                url,
                source_system=source_system,
                source_component=source_component,
                dialect="common",
                autoreconnect=False,
            )
        except (OSError, ValueError) as exc:
            raise GcsError(f"cannot open the MAVLink connection {url}: {exc}") from None
        self.url = url
        self.target_system = target_system
        self.target_component = AUTOPILOT_COMPONENT_ID
        self.view = VehicleView()
        self.heartbeats = True
        self.listeners: list[Callable[[Message], None]] = []
        self._next_heartbeat_s = 0.0
        self._last_seen: dict[str, Message] = {}
        self._components_heard: dict[int, Message] = {}
        self.signing = LinkSigning(self.conn.mav, SigningCounters(), link_id=0)
        if signing_key is not None:
            self.use_signing_key(signing_key)

    @property
    def mav(self) -> mavlink2.MAVLink:
        """The encoder: ``link.mav.<message>_send(...)`` sends one frame."""
        return self.conn.mav

    def close(self) -> None:
        self.conn.close()

    # ---- signing ------------------------------------------------------------------------

    def use_signing_key(self, key: bytes | None) -> None:
        """Sign with ``key`` and accept only frames signed with it (RADIO_STATUS excepted);
        None: neither sign nor check."""
        self.signing.install(key)

    def send_setup_signing(self, key: bytes | None) -> None:
        """Give the vehicle ``key`` with SETUP_SIGNING (None: remove its key), then use it here.

        Send it over a link the vehicle trusts (signed with its current key, or any link while
        it has none); there is no ACK: the vehicle answers with a STATUSTEXT.
        """
        system, component = self.target
        if key is None:
            secret, timestamp = bytes(KEY_LEN_B), 0
        else:
            secret, timestamp = key, self.signing.state.timestamp
        self.mav.setup_signing_send(system, component, secret, timestamp)
        self.use_signing_key(key)

    def __enter__(self) -> GcsLink:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ---- receiving ----------------------------------------------------------------------

    def _can_send(self) -> bool:
        # a udpin connection knows where to send only once it has heard from the vehicle
        clients = getattr(self.conn, "clients", None)
        return bool(clients) if clients is not None else True

    def _heartbeat_if_due(self) -> None:
        now = time.monotonic()
        if self.heartbeats and now >= self._next_heartbeat_s and self._can_send():
            self._next_heartbeat_s = now + HEARTBEAT_PERIOD_S
            self.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def receive(self, timeout_s: float) -> Message | None:
        """The next message within ``timeout_s`` (heartbeating meanwhile), or None."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._heartbeat_if_due()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            msg = self.conn.recv_match(blocking=True, timeout=min(remaining, POLL_S))
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if self.target_system is None and _is_autopilot_heartbeat(msg):
                self.target_system = msg.get_srcSystem()
            self.view.note(msg, self.target_system)
            for listener in self.listeners:
                listener(msg)
            return msg

    def wait(
        self,
        kind: str,
        predicate: Callable[[Message], bool] = lambda m: True,
        *,
        timeout_s: float,
        what: str,
        from_component: int | None = AUTOPILOT_COMPONENT_ID,
    ) -> Message:
        """The first ``kind`` message from the vehicle satisfying ``predicate``.

        Raises :class:`GcsTimeoutError` naming ``what`` and the last ``kind`` message seen.
        """
        msg = self.poll(kind, predicate, timeout_s=timeout_s, from_component=from_component)
        if msg is not None:
            return msg
        last = self._last_seen.get(kind)
        seen = f"; the last {kind} was {last}" if last is not None else f"; no {kind} at all"
        raise GcsTimeoutError(f"{what} did not arrive within {timeout_s:g} s{seen}")

    def poll(
        self,
        kind: str,
        predicate: Callable[[Message], bool] = lambda m: True,
        *,
        timeout_s: float,
        from_component: int | None = AUTOPILOT_COMPONENT_ID,
    ) -> Message | None:
        """Like :meth:`wait` but None on timeout (for loops that retry)."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            msg = self.receive(remaining)
            if msg is None or msg.get_type() != kind:
                continue
            if self.target_system is not None and msg.get_srcSystem() != self.target_system:
                continue
            if from_component is not None and msg.get_srcComponent() != from_component:
                continue
            self._last_seen[kind] = msg
            if predicate(msg):
                return msg

    def wait_vehicle(self, timeout_s: float = 10.0) -> Message:
        """The autopilot's heartbeat: the vehicle is there and its system id known."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.receive(deadline - time.monotonic())
            if (
                msg is not None
                and _is_autopilot_heartbeat(msg)
                and self.target_system in (None, msg.get_srcSystem())
            ):
                self.target_system = msg.get_srcSystem()
                return msg
        target = "any vehicle" if self.target_system is None else f"system {self.target_system}"
        raise GcsTimeoutError(
            f"no heartbeat from {target} on {self.url} within {timeout_s:g} s "
            f"({self.view.received} messages received); is mars-sitl running?"
        )

    def wait_armable(self, timeout_s: float = 10.0) -> Message:
        """SYS_STATUS with the pre-arm health bit set, as QGroundControl and MAVSDK wait for
        before arming: the vehicle has the simulator's data and its estimator has levelled
        on the pad. A ground station that arms on the FCU's first heartbeat can beat both
        and be refused. A
        SYS_STATUS already heard that says so is enough (it comes at 1 Hz)."""
        prearm = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
        latest = self.view.latest.get("SYS_STATUS")
        if latest is not None and latest.onboard_control_sensors_health & prearm:
            return latest
        return self.wait(
            "SYS_STATUS",
            lambda m: bool(m.onboard_control_sensors_health & prearm),
            timeout_s=timeout_s,
            what="the pre-arm checks passing",
        )

    def wait_component(self, component: int, timeout_s: float = 10.0) -> Message:
        """A heartbeat of ``component`` of the vehicle (the simulator is 25, forwarded by the
        FCU): until the FCU has heard it, messages addressed to it cannot be routed."""
        if component in self._components_heard:
            return self._components_heard[component]
        msg = self.wait(
            "HEARTBEAT",
            timeout_s=timeout_s,
            what=f"a heartbeat of component {component} of the vehicle",
            from_component=component,
        )
        self._components_heard[component] = msg
        return msg

    @property
    def target(self) -> tuple[int, int]:
        """(system, component) of the autopilot; GcsError before a heartbeat was heard."""
        if self.target_system is None:
            raise GcsError("no vehicle heard yet (wait for its heartbeat first)")
        return self.target_system, self.target_component


def _is_autopilot_heartbeat(msg: Message) -> bool:
    return (
        msg.get_type() == "HEARTBEAT"
        and msg.get_srcComponent() == AUTOPILOT_COMPONENT_ID
        and msg.type != mavlink2.MAV_TYPE_GCS
    )
