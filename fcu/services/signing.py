"""MAVLink 2 message signing on the ground links (mavlink-protocol.md §4.4).

Handles SETUP_SIGNING (on arrival, never logged nor forwarded; answered by STATUSTEXT, the
message has no ACK); reports the frames the ground links rejected by STATUSTEXT, at the first
at once and then at most every SIGNING_REPORT_PERIOD_S; gives the log its signing summary.
The HIL link is the private loopback link to our own simulator and stays unsigned; what the
FCU forwards from it to the ground is signed on the way out.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from fcu.services.base import AUTOPILOT_COMPONENT_ID, NodeContext
from sim_bridge.wire.link import UdpLink
from sim_bridge.wire.signing import KEY_LEN_B

SIGNING_REPORT_PERIOD_S = 10.0  # rejected-frame counts: at the first, then at most this often


class SigningService:
    messages = frozenset({"SETUP_SIGNING"})

    def __init__(self, node: NodeContext) -> None:
        self._node = node
        self._reported: dict[str, int] = {}  # rejected frames last reported, per link name
        self._next_report_s = 0.0

    def install(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Sign the ground links (GCS and API) with ``key`` and require it from their peers;
        None: no signing."""
        for link in self._node.links.ground():
            link.set_signing_key(key, initial_timestamp)

    @property
    def on(self) -> bool:
        return self._node.links.gcs.signing.active

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        """SETUP_SIGNING addressed to us over a trusted link (a correctly signed frame, or any
        ground link while no key is loaded, as PX4 without a key on USB) installs the key;
        an all-zero key with a zero timestamp removes it. The key is never logged, printed
        or forwarded."""
        del now_s
        node = self._node
        counters = node.counters
        if msg.target_system != node.system_id or msg.target_component not in (
            0,
            AUTOPILOT_COMPONENT_ID,
        ):
            counters.setup_signing_refused += 1
            return
        if link.signing.active and not msg.get_signed():
            counters.setup_signing_refused += 1  # only RADIO_STATUS gets here unsigned
            return
        key = bytes(msg.secret_key)
        if len(key) != KEY_LEN_B:
            counters.setup_signing_refused += 1
            node.status(mavlink2.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: bad key length")
            return
        removing = not any(key)
        if removing and msg.initial_timestamp != 0:
            counters.setup_signing_refused += 1
            node.status(
                mavlink2.MAV_SEVERITY_WARNING,
                "SETUP_SIGNING refused: an all-zero key needs a zero timestamp",
            )
            return
        counters.signing_changes += 1
        self.install(None if removing else key, msg.initial_timestamp)
        text = "signing disabled" if removing else "signing key installed"
        if node.flight_log is not None:
            node.flight_log.event(node.t_s, "signing", text=text)
        node.status(mavlink2.MAV_SEVERITY_NOTICE, text)

    def tick(self, now_s: float) -> None:
        """A STATUSTEXT when a ground link rejected frames: at once for the first, then at
        most every SIGNING_REPORT_PERIOD_S while the count grows."""
        if now_s < self._next_report_s:
            return
        node = self._node
        for link in node.links.ground():
            c = link.counters.signing
            rejected = c.rejected
            if rejected == self._reported.get(link.name, 0):
                continue
            self._reported[link.name] = rejected
            self._next_report_s = now_s + SIGNING_REPORT_PERIOD_S
            node.status(
                mavlink2.MAV_SEVERITY_WARNING,
                f"signing: {link.name} link rejected {rejected} frames"
                f" ({c.unsigned_rejected} unsigned, {c.bad_signature_rejected} bad signature,"
                f" {c.old_timestamp_rejected} old timestamp)",
            )

    def summary(self) -> dict[str, str]:
        """The signing counters of the ground links, for the log's metadata (no key)."""
        node = self._node
        summary = {"signing": "on" if self.on else "off"}
        for link in node.links.ground():
            for name, value in link.counters.signing.as_strings().items():
                summary[f"{link.name}_{name}"] = value
        summary["signing_changes"] = str(node.counters.signing_changes)
        summary["setup_signing_refused"] = str(node.counters.setup_signing_refused)
        return summary
