"""The parameter protocol (§2.7): PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET.

Answered with PARAM_VALUE by sim_bridge.wire.param_service over the node's ParameterServer:
after a set to every ground station, otherwise to the asker; a refused set is also said by
STATUSTEXT. A changed table is handed to the cores that use it (SYS_FAILURE_EN to the failure
injector). :func:`flight_guard` is the
rule of what may not change in flight.
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from fcu.control.flat_gains import FlatGains
from fcu.fcu_params import controller_name
from fcu.mission.fence.fence_params import GeofenceParams
from fcu.mission.nav_params import NavParams
from fcu.services.base import AUTOPILOT_COMPONENT_ID, NodeContext
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.wire.link import UdpLink
from sim_bridge.wire.param_service import PARAM_MESSAGES, addressed_to, handle_param_message


def flight_guard(node: NodeContext) -> Callable[[str, float], str | None]:
    """The ParameterServer's guard: why a set is refused now (None: it is not)."""

    def guard(name: str, value: float) -> str | None:
        del value
        if name == "CTRL_TYPE" and node.commander.armed and not node.navigator.on_ground:
            return "CTRL_TYPE can only change on the ground"
        return None

    return guard


class ParameterService:
    messages = PARAM_MESSAGES

    def __init__(self, node: NodeContext) -> None:
        self._node = node

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        del now_s
        node = self._node
        if not addressed_to(msg, node.system_id, AUTOPILOT_COMPONENT_ID):
            return
        reply = handle_param_message(node.params, msg)
        # PARAM_VALUE after a set goes to every ground station, others to the asker (§2.7)
        for out in reply.messages:
            if msg.get_type() == "PARAM_SET":
                node.send_ground(out)
            else:
                link.send(out)
        if reply.refusal is not None:
            node.status(mavlink2.MAV_SEVERITY_WARNING, reply.refusal)
        if reply.changed is not None:
            self.apply()

    def tick(self, now_s: float) -> None:
        del now_s

    def apply(self) -> None:
        """Hand the tables in force to the cores that use them."""
        node = self._node
        params = node.params
        fcu_params = node.fcu_params
        node.loop.vehicle = params.table(VehicleParams)
        node.loop.gains = params.table(FlatGains)
        node.loop.controller_name = controller_name(fcu_params)
        node.navigator.params = params.table(NavParams)
        node.navigator.fence_params = params.table(GeofenceParams)
        node.gcs_watch.timeout_s = fcu_params.gcs_timeout_s
        node.sim_watch.timeout_s = fcu_params.sim_timeout_s
        # SYS_FAILURE_EN = 0 clears the failures in force: each clearing is said
        for text in node.failures.set_enabled(fcu_params.failure_injection == 1):
            node.status(mavlink2.MAV_SEVERITY_INFO, text)
