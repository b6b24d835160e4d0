"""The failsafes: simulator data lost, GCS link lost and its action, the log stopped.

Handles no message: the links' watches are fed by the node as frames arrive (the simulator's
steps, a GCS's HEARTBEAT); this service acts, on the wall clock, when one falls silent. Says
each by STATUSTEXT (and the GCS action into the log).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from fcu.fcu_params import GCS_ACTION_HOLD, GCS_ACTION_LAND, GCS_ACTION_RTL
from fcu.mission.flight_modes import FlightMode
from fcu.services.base import NodeContext
from fcu.services.heartbeat import HeartbeatService
from sim_bridge.wire.link import UdpLink


class FailsafeService:
    messages: frozenset[str] = frozenset()

    def __init__(self, node: NodeContext, heartbeat: HeartbeatService) -> None:
        self._node = node
        self._heartbeat = heartbeat
        self._log_error_reported = False

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        del link, msg, now_s

    def tick(self, now_s: float) -> None:
        self._report_log_failure()
        node = self._node
        sim_watch = node.sim_watch
        silence = sim_watch.silence_s(now_s)
        timed_out = silence is not None and silence >= sim_watch.timeout_s
        sim_lost = (
            timed_out
            and not sim_watch.lost
            and not node.sim_data_waiting()
            and sim_watch.check(now_s)
        )
        if sim_lost:
            node.counters.sim_losses += 1
            node.status(
                mavlink2.MAV_SEVERITY_CRITICAL,
                f"simulator data lost for {sim_watch.timeout_s:g} s",
            )
        # In the air the vehicle stays armed in its mode: without a plant it can neither land
        # nor fall, and a disarm would be a crash on a real vehicle; it reports CRITICAL until
        # the simulator is back or the run is stopped.
        if sim_watch.lost and node.commander.armed and node.navigator.on_ground:
            node.commander.disarm()
            node.status(mavlink2.MAV_SEVERITY_CRITICAL, "no simulator data: disarmed on ground")
        if sim_lost:
            # the state is CRITICAL from now: say so at once, not at the next 1 Hz heartbeat
            self._heartbeat.send_now(now_s)
        if node.gcs_watch.check(now_s):
            self._gcs_lost()

    def _report_log_failure(self) -> None:
        """Once: the log stopped writing (a full disk); the vehicle flies on."""
        log = self._node.flight_log
        error = getattr(log.recorder, "error", None) if log is not None else None
        if error is not None and not self._log_error_reported:
            self._log_error_reported = True
            self._node.status(mavlink2.MAV_SEVERITY_ERROR, f"log writing stopped: {error}")

    def _gcs_lost(self) -> None:
        node = self._node
        action = int(node.fcu_params.gcs_action)
        silence = node.gcs_watch.timeout_s
        if not node.commander.armed or node.navigator.on_ground or node.nav is None:
            node.status(mavlink2.MAV_SEVERITY_WARNING, f"GCS link lost ({silence:g} s)")
            return
        mode = {
            GCS_ACTION_HOLD: FlightMode.HOLD,
            GCS_ACTION_RTL: FlightMode.RTL,
            GCS_ACTION_LAND: FlightMode.LAND,
        }.get(action)
        if mode is None:
            node.status(mavlink2.MAV_SEVERITY_CRITICAL, f"GCS link lost ({silence:g} s): no action")
            return
        node.counters.gcs_failsafes += 1
        refusal = node.navigator.request_mode(node.t_s, node.nav, mode, armed=True)
        if node.flight_log is not None:
            node.flight_log.event(node.t_s, "failsafe", text=f"GCS lost: {mode.px4_name}")
        node.status(
            mavlink2.MAV_SEVERITY_CRITICAL,
            f"failsafe: GCS link lost {silence:g} s, {mode.px4_name}"
            + (f" refused: {refusal}" if refusal else ""),
        )
