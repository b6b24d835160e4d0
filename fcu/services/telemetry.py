"""The telemetry streams (SET_MESSAGE_INTERVAL rates) and SYS_STATUS on a change of health.

Handles no message: the rates are set by command (fcu.services.commands, through the stream
scheduler); this service sends what is due, built by fcu.telemetry.messages.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from fcu.services.base import NodeContext
from fcu.telemetry.messages import build_message
from sim_bridge.wire.link import UdpLink


class TelemetryService:
    messages: frozenset[str] = frozenset()

    def __init__(self, node: NodeContext) -> None:
        self._node = node

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        del link, msg, now_s

    def tick(self, now_s: float) -> None:
        node = self._node
        if node.sys_status_due:
            # on change as well as at 1 Hz: a ground station waiting for the pre-arm health
            # bit before arming (QGroundControl, MAVSDK, mars-gcs fly) need not wait a second
            node.sys_status_due = False
            node.send_ground(build_message(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, node.snapshot()))
        due = node.streams.due(now_s)
        if due:
            snap = node.snapshot()
            for message_id in due:
                node.send_ground(build_message(message_id, snap))
