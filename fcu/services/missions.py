"""The mission protocol (§2.6) and MISSION_CURRENT, on change and at 1 Hz (wall clock).

Handles MISSION_COUNT, MISSION_ITEM_INT, MISSION_ITEM (refused: the float form is
deprecated), MISSION_REQUEST_LIST, MISSION_REQUEST_INT, MISSION_REQUEST, MISSION_ACK,
MISSION_CLEAR_ALL and MISSION_SET_CURRENT; sends MISSION_COUNT, MISSION_ITEM_INT,
MISSION_REQUEST_INT, MISSION_ACK and MISSION_CURRENT. The state machine is the pure
fcu.mission.protocol.MissionServer; its retries run in :meth:`MissionService.tick`. An
accepted upload goes to the navigator and, as JSON, into the log. The FENCE and RALLY plans
are validated by fcu.mission.fence.fence_items and go to the navigator as its fence and rally
points; a mission must also stay inside the fence in force (the navigator's check).
"""

from __future__ import annotations

from collections.abc import Iterable

import orjson
from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.distance_limits import first_waypoint_check
from fcu.mission.fence.fence_items import validate_fence, validate_rally
from fcu.mission.flight_modes import FlightMode
from fcu.mission.items import MissionItem, MissionResult
from fcu.mission.protocol import (
    Partner,
    SendAck,
    SendCount,
    SendCurrent,
    SendItem,
    SendRequestInt,
    SendStatusText,
)
from fcu.services.base import NodeContext
from sim_bridge.common.state import VehicleState
from sim_bridge.wire.link import UdpLink

MISSION_CURRENT_PERIOD_S = 1.0  # §2.6: streamed at 1 Hz and on change


class MissionService:
    messages = frozenset(
        {
            "MISSION_COUNT",
            "MISSION_ITEM_INT",
            "MISSION_ITEM",
            "MISSION_REQUEST_LIST",
            "MISSION_REQUEST_INT",
            "MISSION_REQUEST",
            "MISSION_ACK",
            "MISSION_CLEAR_ALL",
            "MISSION_SET_CURRENT",
        }
    )

    def __init__(self, node: NodeContext) -> None:
        self._node = node
        self.next_current_s = 0.0  # wall clock of the next 1 Hz MISSION_CURRENT
        self._last_current: tuple[int, int, int] | None = None  # (seq, total, state) sent
        server = node.missions
        server.validators[mavlink2.MAV_MISSION_TYPE_FENCE] = lambda items: validate_fence(
            items, node.navigator.ltp, max_items=server.max_items
        )
        server.validators[mavlink2.MAV_MISSION_TYPE_RALLY] = lambda items: validate_rally(
            items, max_items=server.max_items
        )
        server.mission_check = self._check_mission

    def _check_mission(self, items: tuple[MissionItem, ...]) -> MissionResult:
        """A valid mission against the vehicle: its first waypoint within MIS_DIST_1WP of where
        the vehicle is now (home before the first fix), then the fence."""
        node = self._node
        here = (node.nav or VehicleState.hover((0.0, 0.0, 0.0))).pos_enu_m
        nav = node.navigator
        result = first_waypoint_check(items, here, nav.ltp, nav.params.first_wp_dist_max_m)
        return nav.check_mission(items) if result.accepted else result

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        node = self._node
        kind = msg.get_type()
        partner = Partner(msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", mavlink2.MAV_MISSION_TYPE_MISSION)
        server = node.missions
        before = server.mission
        fence_before = server.plans[mavlink2.MAV_MISSION_TYPE_FENCE]
        rally_before = server.plans[mavlink2.MAV_MISSION_TYPE_RALLY]
        if kind == "MISSION_COUNT":
            out = server.on_count(now_s, partner, msg.count, mission_type)
        elif kind == "MISSION_ITEM_INT":
            out = server.on_item_int(now_s, partner, MissionItem.from_fields(**msg.to_dict()))
        elif kind == "MISSION_ITEM":
            # the float form is deprecated (§2.6): refuse it so the client switches to INT
            out = (SendAck(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type),)
        elif kind == "MISSION_REQUEST_LIST":
            out = server.on_request_list(now_s, partner, mission_type)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            out = server.on_request_int(now_s, partner, msg.seq, mission_type)
        elif kind == "MISSION_ACK":
            out = server.on_ack(now_s, partner, msg.type, mission_type)
        elif kind == "MISSION_CLEAR_ALL":
            out = server.on_clear_all(now_s, partner, mission_type)
        else:  # MISSION_SET_CURRENT
            refusal = node.navigator.set_mission_current(msg.seq)
            out = server.on_set_current(now_s, partner, msg.seq)
            if refusal is not None:
                node.status(mavlink2.MAV_SEVERITY_WARNING, refusal)
        if server.mission is not before:
            nav = node.nav or VehicleState.hover((0.0, 0.0, 0.0))
            node.navigator.set_mission(server.mission, server.current_seq, node.t_s, nav)
            if node.flight_log is not None:
                node.flight_log.attach(
                    f"mission-{server.counters.uploads_accepted}.json",
                    orjson.dumps([item.to_fields() for item in server.mission]),
                    "application/json",
                )
        self._plans_changed(fence_before, rally_before)
        self._send(out, link)

    def _plans_changed(
        self, fence_before: tuple[MissionItem, ...], rally_before: tuple[MissionItem, ...]
    ) -> None:
        """Hand a new fence or new rally points to the navigator, and log them."""
        node = self._node
        server = node.missions
        for kind, before, name in (
            (mavlink2.MAV_MISSION_TYPE_FENCE, fence_before, "fence"),
            (mavlink2.MAV_MISSION_TYPE_RALLY, rally_before, "rally"),
        ):
            items = server.plans[kind]
            if items is before:
                continue
            if kind == mavlink2.MAV_MISSION_TYPE_FENCE:
                node.navigator.set_fence(items)
            else:
                node.navigator.set_rally_points(items)
            if node.flight_log is not None:
                node.flight_log.attach(
                    f"{name}-{server.counters.uploads_accepted}.json",
                    orjson.dumps([item.to_fields() for item in items]),
                    "application/json",
                )

    def tick(self, now_s: float) -> None:
        node = self._node
        if now_s >= self.next_current_s:
            self.next_current_s = now_s + MISSION_CURRENT_PERIOD_S
            self.send_current()
        elif node.nav_out is not None:
            current = (node.missions.current_seq, len(node.missions.mission))
            last = self._last_current
            if last is None or current != last[:2] or node.nav_out.mission_state != last[2]:
                self.send_current()
        self._send(node.missions.tick(now_s), None)

    def send_current(self) -> None:
        """MISSION_CURRENT to the ground links."""
        node = self._node
        nav_out = node.nav_out
        total = len(node.missions.mission)
        state = nav_out.mission_state if nav_out else mavlink2.MISSION_STATE_NO_MISSION
        if total == 0:
            state = mavlink2.MISSION_STATE_NO_MISSION
        in_mission = 1 if node.navigator.mode is FlightMode.MISSION else 0
        seq = node.missions.current_seq
        self._last_current = (seq, total, state)
        node.send_ground(mavlink2.MAVLink_mission_current_message(seq, total, state, in_mission))

    def _send(self, out: Iterable[object], link: UdpLink | None) -> None:
        """The mission server's answers: to ``link``, or (None: its retries) to where the
        partner was last heard."""
        node = self._node
        for item in out:
            if isinstance(item, SendStatusText):
                node.status(mavlink2.MAV_SEVERITY_WARNING, item.text)
                continue
            if isinstance(item, SendCurrent):
                self.send_current()
                continue
            target = item.target  # type: ignore[attr-defined]
            dest = link or node.router.link_of(target.system_id, target.component_id)
            if dest is None:
                continue
            if isinstance(item, SendRequestInt):
                message = mavlink2.MAVLink_mission_request_int_message(
                    target.system_id, target.component_id, item.seq, item.mission_type
                )
            elif isinstance(item, SendAck):
                message = mavlink2.MAVLink_mission_ack_message(
                    target.system_id, target.component_id, item.result, item.mission_type
                )
            elif isinstance(item, SendCount):
                message = mavlink2.MAVLink_mission_count_message(
                    target.system_id, target.component_id, item.count, item.mission_type
                )
            elif isinstance(item, SendItem):
                fields = item.item.to_fields()
                message = mavlink2.MAVLink_mission_item_int_message(
                    target_system=target.system_id, target_component=target.component_id, **fields
                )
            else:
                continue
            dest.send(message)
