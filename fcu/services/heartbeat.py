"""HEARTBEAT: sent at 1 Hz (wall clock) to the ground and, until it answers, the simulator.

Handles no message; the HEARTBEAT a command asks for (fcu.services.commands) is built here
too, and the node's SYS_STATUS takes its ``system_status`` from :func:`system_state`.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.flight_modes import base_mode, encode
from fcu.services.base import NodeContext
from sim_bridge.wire.link import UdpLink

HEARTBEAT_PERIOD_S = 1.0


def system_state(armed: bool, sim_lost: bool) -> int:
    """HEARTBEAT ``system_status``: CRITICAL without the simulator, ACTIVE armed, else STANDBY."""
    if sim_lost:
        return mavlink2.MAV_STATE_CRITICAL
    if armed:
        return mavlink2.MAV_STATE_ACTIVE
    return mavlink2.MAV_STATE_STANDBY


def heartbeat_message(node: NodeContext) -> mavlink2.MAVLink_heartbeat_message:
    armed = node.commander.armed
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_COAXIAL,
        mavlink2.MAV_AUTOPILOT_GENERIC,
        base_mode(armed),
        encode(node.navigator.mode),
        system_state(armed, node.sim_watch.lost),
        3,
    )


class HeartbeatService:
    messages: frozenset[str] = frozenset()

    def __init__(self, node: NodeContext) -> None:
        self._node = node
        self.next_s = 0.0  # wall clock of the next heartbeat

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        del link, msg, now_s

    def tick(self, now_s: float) -> None:
        if now_s < self.next_s:
            return
        self.next_s = now_s + HEARTBEAT_PERIOD_S
        node = self._node
        heartbeat = heartbeat_message(node)
        node.send_ground(heartbeat)
        if node.sim_watch.last_seen_s is None or node.sim_watch.lost:
            node.links.hil.send(heartbeat)  # the simulator starts on our first heartbeat

    def send_now(self, now_s: float) -> None:
        """A heartbeat out of turn (the state changed), the next one a period later."""
        self.next_s = now_s
        self.tick(now_s)
