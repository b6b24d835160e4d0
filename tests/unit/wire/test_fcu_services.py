"""The FCU's MAVLink services (fcu.services): who handles which message, and plugging one in.

Every message type the FCU answers is claimed by exactly one service of a real FcuNode; a
type cannot be claimed twice; and a new service, registered from outside the node, gets its
message over a real loopback UdpLink through the node's own run loop.
"""

from __future__ import annotations

import time
from collections import Counter

import pytest
from fcu_loopback import loopback_link
from pymavlink.dialects.v20 import common as mavlink2

from fcu.fcu_node import FcuNode
from fcu.services.base import Registry
from fcu.services.commands import CommandService
from fcu.services.failsafes import FailsafeService
from fcu.services.heartbeat import HeartbeatService
from fcu.services.missions import MissionService
from fcu.services.offboard import OffboardService
from fcu.services.parameters import ParameterService
from fcu.services.signing import SigningService
from fcu.services.telemetry import TelemetryService
from sim_bridge.wire.link import LOOPBACK, UdpLink

DEADLINE_S = 2.0  # loopback delivers in microseconds: reached only when something is broken
# What the FCU handled before its protocols became services, and who handles it now.
HANDLED = {
    "COMMAND_LONG": CommandService,
    "COMMAND_INT": CommandService,
    "MISSION_COUNT": MissionService,
    "MISSION_ITEM_INT": MissionService,
    "MISSION_ITEM": MissionService,
    "MISSION_REQUEST_LIST": MissionService,
    "MISSION_REQUEST_INT": MissionService,
    "MISSION_REQUEST": MissionService,
    "MISSION_ACK": MissionService,
    "MISSION_CLEAR_ALL": MissionService,
    "MISSION_SET_CURRENT": MissionService,
    "PARAM_REQUEST_LIST": ParameterService,
    "PARAM_REQUEST_READ": ParameterService,
    "PARAM_SET": ParameterService,
    "SETUP_SIGNING": SigningService,
    "SET_POSITION_TARGET_LOCAL_NED": OffboardService,
    "SET_POSITION_TARGET_GLOBAL_INT": OffboardService,
    "SET_ATTITUDE_TARGET": OffboardService,
}


def test_every_message_handled_before_is_claimed_by_exactly_one_service(node: FcuNode) -> None:
    claims = Counter(kind for service in node.services.services for kind in service.messages)
    assert {kind: n for kind, n in claims.items() if n != 1} == {}
    assert set(claims) == set(HANDLED)
    for kind, cls in HANDLED.items():
        assert type(node.services.handlers[kind]) is cls, kind


def test_the_services_and_their_duty_order(node: FcuNode) -> None:
    """Heartbeat first, then SYS_STATUS and the streams, MISSION_CURRENT, the signing report,
    the failsafes: the order of the housekeeping the node did itself before."""
    assert [type(s) for s in node.services.services] == [
        HeartbeatService,
        TelemetryService,
        MissionService,
        SigningService,
        FailsafeService,
        CommandService,
        ParameterService,
        OffboardService,
    ]


class _Probe:
    """A tiny service: counts what it is handed and its ticks."""

    def __init__(self, messages: frozenset[str]) -> None:
        self.messages = messages
        self.handled: list[tuple[str, mavlink2.MAVLink_message]] = []
        self.ticks = 0

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        del now_s
        self.handled.append((link.name, msg))

    def tick(self, now_s: float) -> None:
        del now_s
        self.ticks += 1


def test_no_two_services_claim_one_message_type(node: FcuNode) -> None:
    with pytest.raises(ValueError, match="COMMAND_LONG by CommandService"):
        node.register(_Probe(frozenset({"DEBUG_VECT", "COMMAND_LONG"})))
    assert "DEBUG_VECT" not in node.services.handlers
    with pytest.raises(ValueError, match="PARAM_SET"):
        Registry([_Probe(frozenset({"PARAM_SET"})), _Probe(frozenset({"PARAM_SET"}))])


def _ping(target_system: int) -> mavlink2.MAVLink_ping_message:
    return mavlink2.MAVLink_ping_message(123, 7, target_system, 1)


def test_a_new_service_plugs_in_without_touching_the_node(node: FcuNode) -> None:
    """A service for a type no one handles, registered from outside, is handed that message
    when a ground station sends it over loopback, through the node's own run loop; one
    addressed to another vehicle is not handed to it."""
    probe = _Probe(frozenset({"PING"}))
    node.register(probe)
    ground = loopback_link("ground", (LOOPBACK, node.links.gcs.local_port), system=255)
    try:
        ground.send(_ping(target_system=7))  # not ours
        ground.send(_ping(target_system=1))
        deadline = time.monotonic() + DEADLINE_S
        node.run(lambda: bool(probe.handled and probe.ticks) or time.monotonic() > deadline)
    finally:
        ground.close()
    assert len(probe.handled) == 1, probe.handled
    link_name, msg = probe.handled[0]
    assert link_name == "gcs"
    assert msg.get_type() == "PING"
    assert (msg.target_system, msg.time_usec, msg.seq) == (1, 123, 7)
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (255, 190)
    assert probe.ticks >= 1
    assert node.counters.handler_errors == 0
