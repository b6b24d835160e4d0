"""The command protocol: COMMAND_LONG and COMMAND_INT in, COMMAND_ACK out (§2.3).

The meaning is fcu.commander's; this service decodes the request, answers it with one
COMMAND_ACK to its sender, says why by STATUSTEXT when the commander gives a sentence, and
sends the messages the command asks for: AUTOPILOT_VERSION, HEARTBEAT, MESSAGE_INTERVAL, or
any telemetry message by id.

MAV_CMD_INJECT_FAILURE is answered by the failure injector (``node.failures``,
fcu.health.failure_injection) instead: one COMMAND_ACK with its result, a WARNING STATUSTEXT
with the reason when it is refused or when a failure is injected, INFO when one is cleared.
param1 (unit) and param2 (type) are rounded to whole numbers as PX4 does (``lroundf``); an
unset (NaN) param3 means instance 0, all.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from fcu import commander as cmd
from fcu.commander import CommandOutcome, CommandRequest
from fcu.health.failure_injection import FailureInjector, FailureType, FailureUnit, MavResult
from fcu.services.base import NodeContext
from fcu.services.heartbeat import heartbeat_message
from fcu.telemetry.messages import build_message
from sim_bridge.common.state import VehicleState
from sim_bridge.wire.link import UdpLink

FLIGHT_SW_VERSION = (0, 1, 0)
FIRMWARE_VERSION_TYPE_DEV = 0
CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)


class CommandService:
    messages = frozenset({"COMMAND_LONG", "COMMAND_INT"})

    def __init__(self, node: NodeContext) -> None:
        self._node = node

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        del now_s
        node = self._node
        kind = msg.get_type()
        node.counters.commands += 1
        if kind == "COMMAND_INT":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            request = CommandRequest(msg.command, tuple(map(float, params)), msg.frame)
        else:
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                msg.param5,
                msg.param6,
                msg.param7,
            )
            request = CommandRequest(msg.command, tuple(map(float, params)))
        nav = node.nav or VehicleState.hover((0.0, 0.0, 0.0))
        severity = None
        try:
            if request.command == mavlink2.MAV_CMD_INJECT_FAILURE:
                outcome, severity = inject_failure(node.failures, request.params)
            else:
                outcome = node.commander.handle(node.t_s, nav, request)
        except Exception as exc:  # the GCS is told FAILED instead of waiting for a timeout
            node.internal_error(kind, exc)
            outcome = CommandOutcome(cmd.FAILED)
        if node.commander.armed:
            node.start_flight_clock()
        link.send(
            mavlink2.MAVLink_command_ack_message(
                msg.command,
                outcome.result,
                0,
                0,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
            )
        )
        if outcome.text:
            if severity is None:
                severity = (
                    mavlink2.MAV_SEVERITY_INFO
                    if outcome.result == cmd.ACCEPTED
                    else mavlink2.MAV_SEVERITY_WARNING
                )
            node.status(severity, outcome.text)
        for wanted in outcome.send:
            self._send_message_by_id(link, wanted.message_id, wanted.param)

    def tick(self, now_s: float) -> None:
        del now_s

    def _send_message_by_id(self, link: UdpLink, message_id: int, param: float) -> None:
        node = self._node
        if message_id == cmd.AUTOPILOT_VERSION_ID:
            link.send(self._autopilot_version())
        elif message_id == cmd.HEARTBEAT_ID:
            link.send(heartbeat_message(node))
        elif message_id == cmd.MESSAGE_INTERVAL_ID:
            wanted = int(param) if math.isfinite(param) else 0
            link.send(
                mavlink2.MAVLink_message_interval_message(wanted, node.streams.interval_us(wanted))
            )
        else:
            link.send(build_message(message_id, node.snapshot()))

    def _autopilot_version(self) -> mavlink2.MAVLink_autopilot_version_message:
        major, minor, patch = FLIGHT_SW_VERSION
        version = (major << 24) | (minor << 16) | (patch << 8) | FIRMWARE_VERSION_TYPE_DEV
        return mavlink2.MAVLink_autopilot_version_message(
            CAPABILITIES,
            version,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            self._node.system_id,
            [0] * 18,
        )


def _whole(value: float) -> int | None:
    """A command parameter as the whole number PX4 reads (``lroundf``); None when unset."""
    return round(value) if math.isfinite(value) else None


def inject_failure(
    failures: FailureInjector, params: tuple[float, ...]
) -> tuple[CommandOutcome, int]:
    """MAV_CMD_INJECT_FAILURE: the injector's answer, and the severity of its STATUSTEXT
    (WARNING for a refusal or an injected failure, INFO for a clearing)."""
    unit, failure_type, instance = (_whole(p) for p in params[:3])
    if failures.enabled and (unit is None or failure_type is None):
        return (
            CommandOutcome(
                cmd.DENIED, "failure refused: param1 (unit) and param2 (type) must be numbers"
            ),
            mavlink2.MAV_SEVERITY_WARNING,
        )
    answer = failures.command(
        -1 if unit is None else unit,
        -1 if failure_type is None else failure_type,
        0 if instance is None else instance,
    )
    if answer.result is not MavResult.ACCEPTED:
        severity = mavlink2.MAV_SEVERITY_WARNING
    elif failures.mode(FailureUnit(unit)) is FailureType.OK:  # cleared
        severity = mavlink2.MAV_SEVERITY_INFO
    else:
        severity = mavlink2.MAV_SEVERITY_WARNING
    return CommandOutcome(int(answer.result), answer.text), severity
