"""The FCU process's MAVLink module: links, routing, and the services a ground station uses.

Everything that touches the wire in the flight stack is here; the behaviour lives in pure
cores (commander, navigator, mission server, parameter server, telemetry, control loop) that
this module feeds with decoded messages and whose answers it packs and sends.

Clocks (ARCHITECTURE.md "Time"): the control step, the navigator and the mission hold times
run on the simulator's ``time_usec``, counted from the step at which the vehicle was first
armed (the *flight clock*; 0 before), so that the same mission with the same seed computes
the same numbers however long it waited on the pad; heartbeats, telemetry rates, protocol
retries and the GCS-loss failsafe run on the wall clock. Telemetry stamps (``time_boot_ms``,
``time_usec``) are the simulator's own time.
"""

from __future__ import annotations

import math
import select
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import orjson
from pymavlink.dialects.v20 import common as mavlink2

from fcu import commander as cmd
from fcu.commander import ArmCheck, Commander, CommandOutcome, CommandRequest
from fcu.control.flat_gains import FlatGains
from fcu.control.loop import IDLE, ControlLoop, LoopOutput
from fcu.fcu_params import (
    GCS_ACTION_HOLD,
    GCS_ACTION_LAND,
    GCS_ACTION_RTL,
    FcuParams,
    controller_name,
)
from fcu.mission.failsafe import LinkWatch
from fcu.mission.flight_modes import FlightMode, base_mode, encode
from fcu.mission.items import MissionItem
from fcu.mission.nav_params import NavParams
from fcu.mission.navigator import (
    CurrentChanged,
    ItemReached,
    Navigator,
    NavigatorOutput,
    StatusText,
)
from fcu.mission.protocol import (
    MissionServer,
    Partner,
    SendAck,
    SendCount,
    SendCurrent,
    SendItem,
    SendRequestInt,
    SendStatusText,
)
from fcu.telemetry.flight_log import FlightLog
from fcu.telemetry.messages import TelemetrySnapshot, build_message
from fcu.telemetry.streams import StreamScheduler
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import VehicleState
from sim_bridge.common.step_costs import TURN_AROUND, StepCosts
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.wire import hil_codec
from sim_bridge.wire.codec import layout_of, pack_frame
from sim_bridge.wire.link import Router, UdpLink, message_target
from sim_bridge.wire.lockstep_wait import SpinWait
from sim_bridge.wire.param_server import ParameterServer
from sim_bridge.wire.param_service import PARAM_MESSAGES, addressed_to, handle_param_message
from sim_bridge.wire.signing import KEY_LEN_B
from sim_bridge.wire.statustext import StatusTexts

AUTOPILOT_COMPONENT_ID = 1  # QGC and MAVSDK only take component 1 for the autopilot (§2.1)
HEARTBEAT_PERIOD_S = 1.0
MISSION_CURRENT_PERIOD_S = 1.0  # §2.6: streamed at 1 Hz and on change
SIGNING_REPORT_PERIOD_S = 10.0  # rejected-frame counts: at the first, then at most this often
FLIGHT_SW_VERSION = (0, 1, 0)
FIRMWARE_VERSION_TYPE_DEV = 0
CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_HIL_ACTUATOR_CONTROLS = layout_of(mavlink2.MAVLink_hil_actuator_controls_message)
_POLL_S = 0.005  # longest select(): telemetry (50 Hz streams) is then at most 5 ms late
# Telemetry, mission-protocol timeouts and failsafes run at most this often (wall time), as
# PX4's MAVLink module does; at --speed max the loop itself turns several times as fast.
HOUSEKEEPING_PERIOD_S = 0.001
# Messages of the lockstep exchange: never forwarded to a GCS (ARCHITECTURE.md routing).
_HIL_MESSAGES = frozenset(
    {"HIL_SENSOR", "HIL_STATE_QUATERNION", "ODOMETRY", "HIL_GPS", "DEBUG_FLOAT_ARRAY"}
)
_MISSION_MESSAGES = frozenset(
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


@dataclass(slots=True)
class FcuCounters:
    steps: int = 0
    stalls: int = 0  # sensor frames the simulator re-sent: our answer did not reach it in time
    sim_losses: int = 0
    gcs_failsafes: int = 0
    commands: int = 0
    forwarded: int = 0
    rejected_nav: int = 0  # ODOMETRY that could not be read or was not finite: not flown on
    handler_errors: int = 0  # messages whose handling raised: reported, the process goes on
    signing_changes: int = 0  # keys installed or removed by SETUP_SIGNING
    setup_signing_refused: int = 0  # SETUP_SIGNING not for us, untrusted, or malformed


@dataclass(frozen=True, slots=True)
class FcuLinks:
    hil: UdpLink
    gcs: UdpLink
    api: UdpLink

    def ground(self) -> tuple[UdpLink, UdpLink]:
        return (self.gcs, self.api)

    def all(self) -> tuple[UdpLink, UdpLink, UdpLink]:
        return (self.hil, self.gcs, self.api)


class FcuNode:
    """One flight-control unit: wires the cores to three MAVLink links."""

    def __init__(
        self,
        links: FcuLinks,
        *,
        system_id: int,
        rate_hz: float,
        fcu_params: FcuParams,
        ltp: LocalTangentPlane,
        flight_log: FlightLog | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.links = links
        # ground truth: logged, never flown on (PX4 only publishes it as *_groundtruth); the
        # log reads the SIM_TRUTH array from its frame
        links.hil.undecoded = frozenset(
            {
                mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
                mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY,
            }
        )
        self.system_id = system_id
        self.ltp = ltp
        self.dt_s = 1.0 / rate_hz
        self.params = ParameterServer(
            [fcu_params, VehicleParams(), FlatGains(), NavParams()], guard=self._param_guard
        )
        self.missions = MissionServer()
        self.navigator = Navigator(NavParams(), ltp)
        self.streams = StreamScheduler()
        self.commander = Commander(
            self.navigator, self.missions, self.streams, ltp, self._arm_check
        )
        self.loop = ControlLoop(
            VehicleParams(), FlatGains(), controller_name(fcu_params), self.dt_s
        )
        self.router = Router()
        self.counters = FcuCounters()
        self.costs = StepCosts()  # wall time per section of the loop, printed at exit
        self.waiter = SpinWait()  # at --speed max the simulator's next step comes within 0.2 ms
        # the lockstep link's frames (received, sent), collected as they cross it and logged
        # after the step's answer has gone out
        self._hil_frames: tuple[list[bytes], list[bytes]] = ([], [])
        self._reported_landed_state = mavlink2.MAV_LANDED_STATE_ON_GROUND
        self._sys_status_due = False  # SYS_STATUS out of its 1 Hz turn (the health changed)
        self._log_error_reported = False
        self.gcs_watch = LinkWatch(fcu_params.gcs_timeout_s)
        self.sim_watch = LinkWatch(fcu_params.sim_timeout_s)
        self.nav: VehicleState | None = None
        self.nav_out: NavigatorOutput | None = None
        self.last_output = LoopOutput(IDLE, None, False)
        self.time_usec = 0
        self._epoch_usec: int | None = None
        self._stepped_usec: int | None = None
        self._pending_usec: int | None = None
        self._last_answer: dict[str, object] | None = None  # the fields of the last answer
        self._next_heartbeat_s = 0.0
        self._next_mission_current_s = 0.0
        self._last_mission_current: tuple[int, int, int] | None = None
        self._status_texts = StatusTexts()
        self._signing_reported: dict[str, int] = {}
        self._next_signing_report_s = 0.0
        self.set_signing_key(signing_key)
        self.flight_log = flight_log
        if flight_log is not None:
            self.loop.tracing = True
            for link in links.all():
                if link is links.hil:
                    link.tap_rx, link.tap_tx = (frames.append for frames in self._hil_frames)
                else:
                    link.tap_rx = self._tap(flight_log, link.name, received=True)
                    link.tap_tx = self._tap(flight_log, link.name, received=False)

    @staticmethod
    def _tap(flight_log: FlightLog, link: str, *, received: bool) -> Callable[[bytes], None]:
        def tap(frame: bytes) -> None:
            flight_log.frame(link, frame, received=received)

        return tap

    # ---- state the cores ask for ------------------------------------------------------------

    @property
    def fcu_params(self) -> FcuParams:
        return self.params.table(FcuParams)

    @property
    def t_s(self) -> float:
        """The flight clock: simulated seconds since the first arming, 0 before."""
        if self._epoch_usec is None:
            return 0.0
        return (self.time_usec - self._epoch_usec) * 1e-6

    def _arm_check(self) -> ArmCheck:
        now = time.perf_counter()
        fresh = self.sim_watch.last_seen_s is not None and not self.sim_watch.lost
        recent = now - (self.sim_watch.last_seen_s or 0.0) < self.sim_watch.timeout_s
        # a step read but not answered yet, or one waiting in the socket: the simulator is
        # waiting for us, any silence measured is this process's own (descheduled)
        owed = self._pending_usec is not None
        fresh = fresh and (recent or owed or self._sim_data_waiting())
        return ArmCheck(nav_ok=self.nav is not None and fresh, sim_ok=fresh)

    def _sim_data_waiting(self) -> bool:
        """Something from the simulator is in the HIL socket, not read yet: when this process
        was descheduled after its last select(), the silence it measures is its own."""
        ready, _, _ = select.select([self.links.hil], [], [], 0.0)
        return bool(ready)

    def _param_guard(self, name: str, value: float) -> str | None:
        del value
        if name == "CTRL_TYPE" and self.commander.armed and not self.navigator.on_ground:
            return "CTRL_TYPE can only change on the ground"
        return None

    def _apply_params(self) -> None:
        """Hand the tables in force to the cores that use them."""
        fcu_params = self.fcu_params
        self.loop.vehicle = self.params.table(VehicleParams)
        self.loop.gains = self.params.table(FlatGains)
        self.loop.controller_name = controller_name(fcu_params)
        self.navigator.params = self.params.table(NavParams)
        self.gcs_watch.timeout_s = fcu_params.gcs_timeout_s
        self.sim_watch.timeout_s = fcu_params.sim_timeout_s

    # ---- sending ------------------------------------------------------------------------

    def send_ground(self, msg: mavlink2.MAVLink_message) -> None:
        """``msg`` to every ground link, packed by each: each numbers (and signs) its frames
        itself, so a ground station sees no gap in the FCU's sequence numbers."""
        for link in self.links.ground():
            link.send(msg)
        if self.flight_log is not None:
            self.flight_log.message(msg)

    def status(self, severity: int, text: str) -> None:
        """STATUSTEXT to the ground links; longer texts go in 50-character chunks (§2.9)."""
        if self.flight_log is not None:
            self.flight_log.status(severity, text, "fcu")
        for msg in self._status_texts.messages(severity, text):
            self.send_ground(msg)

    def _heartbeat(self) -> mavlink2.MAVLink_heartbeat_message:
        mode = self.navigator.mode
        if self.sim_watch.lost:
            state = mavlink2.MAV_STATE_CRITICAL
        elif self.commander.armed:
            state = mavlink2.MAV_STATE_ACTIVE
        else:
            state = mavlink2.MAV_STATE_STANDBY
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_COAXIAL,
            mavlink2.MAV_AUTOPILOT_GENERIC,
            base_mode(self.commander.armed),
            encode(mode),
            state,
            3,
        )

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
            self.system_id,
            [0] * 18,
        )

    def snapshot(self) -> TelemetrySnapshot:
        nav_out = self.nav_out
        nav = self.nav or VehicleState.hover((0.0, 0.0, 0.0))
        control = self.last_output.control
        return TelemetrySnapshot(
            time_usec=self.time_usec,
            nav=nav,
            reference=nav_out.reference if nav_out else None,
            ltp=self.ltp,
            armed=self.commander.armed,
            mode=self.navigator.mode,
            landed_state=nav_out.landed_state if nav_out else mavlink2.MAV_LANDED_STATE_ON_GROUND,
            actuators=self.last_output.commands,
            disturbance_acc_enu_mps2=control.disturbance_acc_enu_mps2 if control else None,
            nav_ok=self._arm_check().nav_ok,
            sim_link_ok=not self.sim_watch.lost and self.sim_watch.last_seen_s is not None,
            imu_ok=self.sim_watch.last_seen_s is not None,
            arming_checks_ok=True,
            stalls=self.counters.stalls,
            system_status=self._heartbeat().system_status,
            comm_errors=self.comm_errors(),
            comm_received=sum(link.counters.rx_messages for link in self.links.ground()),
        )

    def comm_errors(self) -> int:
        """SYS_STATUS ``errors_comm``: frames the ground links refused (unparsable, or by
        signing) plus SETUP_SIGNING requests refused, since boot."""
        refused = sum(link.counters.rejected for link in self.links.ground())
        return refused + self.counters.setup_signing_refused

    def _send_message_by_id(self, link: UdpLink, message_id: int, param: float) -> None:
        if message_id == cmd.AUTOPILOT_VERSION_ID:
            link.send(self._autopilot_version())
        elif message_id == cmd.HEARTBEAT_ID:
            link.send(self._heartbeat())
        elif message_id == cmd.MESSAGE_INTERVAL_ID:
            wanted = int(param) if math.isfinite(param) else 0
            link.send(
                mavlink2.MAVLink_message_interval_message(wanted, self.streams.interval_us(wanted))
            )
        else:
            link.send(build_message(message_id, self.snapshot()))

    # ---- the loop -----------------------------------------------------------------------

    def run(self, stop: Callable[[], bool]) -> FcuCounters:
        """Serve until ``stop()`` is true (checked at least every 50 ms)."""
        links = self.links.all()
        hil = self.links.hil
        waiter = self.waiter
        costs = self.costs
        clock = time.perf_counter
        log = self.flight_log
        next_housekeeping_s = clock()
        while not stop():
            now = clock()
            ready = waiter.wait(links, self._wait_s(now))
            t0 = woke = clock()
            costs.add("waiting", t0 - now)
            for link in ready:
                # one lockstep datagram at a time: a step is answered before the ground truth
                # that follows it is read
                for msg in link.receive(1 if link is hil else None):
                    try:
                        self.dispatch(link, msg)
                    except Exception as exc:  # a bug must not take the vehicle down
                        self._internal_error(msg.get_type(), exc)
                t1 = clock()
                costs.add("MAVLink parse" if link is hil else "routing", t1 - t0)
                t0 = t1
            if self._pending_usec is not None:
                self._control_step(self._pending_usec, woke)
                self._pending_usec = None
            t0 = clock()
            if t0 >= next_housekeeping_s:
                next_housekeeping_s = t0 + HOUSEKEEPING_PERIOD_S
                self.housekeeping(t0)
                t1 = clock()
                costs.add("telemetry", t1 - t0)
                t0 = t1
            if log is not None and (self._hil_frames[0] or self._hil_frames[1]):
                self._log_hil_frames()
                costs.add("logging", clock() - t0)
        return self.counters

    def _log_hil_frames(self) -> None:
        """The lockstep link's frames collected since the last call, and the ground truth
        that some of them carry, into the log."""
        assert self.flight_log is not None
        received, sent = self._hil_frames
        self.flight_log.frames("hil", received, received=True)
        self.flight_log.truth_frames(received)
        self.flight_log.frames("hil", sent, received=False)
        received.clear()
        sent.clear()

    def _report_log_failure(self) -> None:
        """Once: the log stopped writing (a full disk); the vehicle flies on."""
        log = self.flight_log
        error = getattr(log.recorder, "error", None) if log is not None else None
        if error is not None and not self._log_error_reported:
            self._log_error_reported = True
            self.status(mavlink2.MAV_SEVERITY_ERROR, f"log writing stopped: {error}")

    def _internal_error(self, kind: str, exc: Exception) -> None:
        """Count and report a failure (with its traceback on stderr); the FCU goes on."""
        self.counters.handler_errors += 1
        traceback.print_exception(exc, file=sys.stderr)
        self.status(mavlink2.MAV_SEVERITY_ERROR, f"internal error on {kind}: {type(exc).__name__}")

    def _wait_s(self, now: float) -> float:
        due = min(self._next_heartbeat_s, self._next_mission_current_s)
        return max(0.0, min(due - now, _POLL_S))

    def dispatch(self, link: UdpLink, msg: mavlink2.MAVLink_message) -> None:
        kind = msg.get_type()
        if link is self.links.hil:
            self._from_sim(kind, msg)
            return
        self.router.learn(msg, link)
        if kind == "SETUP_SIGNING":
            self._setup_signing(link, msg)  # never logged, never forwarded
            return
        if self.flight_log is not None:
            self.flight_log.message(msg)
        now = time.perf_counter()
        gcs_heartbeat = kind == "HEARTBEAT" and msg.type == mavlink2.MAV_TYPE_GCS
        if gcs_heartbeat and self.gcs_watch.seen(now):
            self.status(mavlink2.MAV_SEVERITY_INFO, "GCS link regained")
        self._forward(link, msg)
        target_system, target_component = message_target(msg)
        if target_system not in (0, self.system_id) or target_component not in (
            0,
            AUTOPILOT_COMPONENT_ID,
        ):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(link, kind, msg)
        elif kind in _MISSION_MESSAGES:
            self._mission(link, kind, msg, now)
        elif kind in PARAM_MESSAGES and addressed_to(msg, self.system_id, AUTOPILOT_COMPONENT_ID):
            self._param(link, msg)

    def _forward(self, came_from: UdpLink, msg: mavlink2.MAVLink_message) -> None:
        if msg.get_type() == "SETUP_SIGNING":
            return  # a key travels one trusted hop only (§4.4)
        targets = self.router.forward_targets(msg, came_from, self.links.all())
        if not targets:
            return
        target_system, target_component = message_target(msg)
        ours = target_system == self.system_id and target_component == AUTOPILOT_COMPONENT_ID
        if ours:
            return
        frame = bytes(msg.get_msgbuf())
        # a signed frame was checked on arrival when the link it came by signs (the ground
        # links share one key): then a signing link numbers and signs it anew. (RADIO_STATUS,
        # which a signing link accepts unsigned or badly signed, is signed on the way out as
        # any unsigned frame is.)
        checked = came_from.signing.active
        for link in targets:
            if link is self.links.hil and target_system == 0:
                continue  # GCS broadcasts (heartbeats ...) stay off the lockstep link
            link.forward(frame, signature_checked=checked)
            self.counters.forwarded += 1

    def _from_sim(self, kind: str, msg: mavlink2.MAVLink_message) -> None:
        if kind == "ODOMETRY":
            try:
                nav = hil_codec.odometry_to_state(msg)
            except hil_codec.HilCodecError:
                self.counters.rejected_nav += 1
                return
            if not all(map(math.isfinite, nav.to_vector())):
                self.counters.rejected_nav += 1
                return
            if self.nav is None:
                self._sys_status_due = True  # the pre-arm checks can pass from now on
            self.nav = nav
        elif kind == "HIL_SENSOR":
            if self._stepped_usec is None:
                self.router.learn(msg, self.links.hil)  # the simulator, reachable from now on
            now = time.perf_counter()
            if self.sim_watch.seen(now):
                self.status(mavlink2.MAV_SEVERITY_NOTICE, "simulator data regained")
                self._sys_status_due = True
            if msg.time_usec == self._stepped_usec:
                # the simulator re-sent a step: our answer was lost or late; answer again
                self.counters.stalls += 1
                if self._last_answer is not None:  # packed again: a repeat has its own seq
                    self.links.hil.send_bytes(
                        pack_frame(self.links.hil.mav, _HIL_ACTUATOR_CONTROLS, self._last_answer)
                    )
            else:
                self._pending_usec = msg.time_usec
        elif kind not in _HIL_MESSAGES:
            self.router.learn(msg, self.links.hil)
            self._forward(self.links.hil, msg)
            if self.flight_log is not None:
                self.flight_log.message(msg)
                if kind == "STATUSTEXT":
                    self.flight_log.status(msg.severity, msg.text, "sim")

    def _control_step(self, time_usec: int, woke_s: float) -> None:
        """Answer the step of ``time_usec``, whose datagram this loop turn read after its
        wait ended at ``woke_s`` (wall clock), then log it."""
        self.time_usec = time_usec
        t_s = self.t_s
        nav = self.nav
        armed = self.commander.armed
        nav_out = None
        costs = self.costs
        clock = time.perf_counter
        t0 = clock()
        if nav is None:
            out = LoopOutput(IDLE, None, False)
        else:
            nav_out = self.navigator.update(t_s, nav, armed=armed)
            self.nav_out = nav_out
            t1 = clock()
            costs.add("navigator", t1 - t0)
            t0 = t1
            out = self.loop.step(t_s, nav, nav_out.reference, armed)
        self.last_output = out
        t1 = clock()
        costs.add("controller", t1 - t0)
        fields = hil_codec.actuator_controls_fields(out.commands, time_usec, self.commander.armed)
        answer = pack_frame(self.links.hil.mav, _HIL_ACTUATOR_CONTROLS, fields)
        self._last_answer = fields
        self._stepped_usec = time_usec
        t2 = clock()
        self.links.hil.send_bytes(answer)  # first: the simulator integrates while we go on
        t3 = clock()
        costs.add("MAVLink pack", t2 - t1)
        costs.add("send", t3 - t2)
        costs.add(TURN_AROUND, t3 - woke_s)  # overlaps the sections above: not summed with them
        # the simulator owes the next step from now: its silence is counted from our answer,
        # not from its last frame (a slow step of ours is not a silent simulator)
        self.sim_watch.seen(time.perf_counter())
        self.counters.steps += 1
        log = self.flight_log
        if log is not None:
            self._log_hil_frames()
            if nav is not None and nav_out is not None:
                log.step(
                    t_s,
                    time_usec,
                    nav,
                    nav_out.reference,
                    out,
                    self.loop.controller_name,
                    self.loop.controller,
                )
                log.mode(t_s, armed, nav_out.mode.px4_name, nav_out.landed_state)
            costs.add("logging", clock() - t3)
        if nav_out is not None:
            self._navigator_events(nav_out)

    def _navigator_events(self, nav_out: NavigatorOutput) -> None:
        if nav_out.landed_state != self._reported_landed_state:
            # on change as well as at its stream rate: at --speed max a whole take-off can
            # fit between two 1 Hz (wall clock) samples, and a GCS would never see IN_AIR
            self._reported_landed_state = nav_out.landed_state
            extended = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
            self.send_ground(build_message(extended, self.snapshot()))
        for event in nav_out.events:
            if isinstance(event, ItemReached):
                self.send_ground(mavlink2.MAVLink_mission_item_reached_message(event.seq))
                if self.flight_log is not None and self.nav is not None:
                    self.flight_log.event(
                        self.t_s, "item_reached", seq=event.seq, pos_enu_m=self.nav.pos_enu_m
                    )
            elif isinstance(event, CurrentChanged):
                self.missions.current_seq = event.seq
                self._send_mission_current()
                if self.flight_log is not None:
                    self.flight_log.event(self.t_s, "current", seq=event.seq)
            elif isinstance(event, StatusText):
                self.status(event.severity, event.text)
        if nav_out.request_disarm and self.commander.armed:
            self.commander.disarm()
            self.status(mavlink2.MAV_SEVERITY_INFO, "landed: disarmed")

    # ---- services -----------------------------------------------------------------------

    def _command(self, link: UdpLink, kind: str, msg: mavlink2.MAVLink_message) -> None:
        self.counters.commands += 1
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
        nav = self.nav or VehicleState.hover((0.0, 0.0, 0.0))
        try:
            outcome = self.commander.handle(self.t_s, nav, request)
        except Exception as exc:  # the GCS is told FAILED instead of waiting for a timeout
            self._internal_error(kind, exc)
            outcome = CommandOutcome(cmd.FAILED)
        if self.commander.armed and self._epoch_usec is None:
            self._epoch_usec = self.time_usec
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
            severity = (
                mavlink2.MAV_SEVERITY_INFO
                if outcome.result == cmd.ACCEPTED
                else mavlink2.MAV_SEVERITY_WARNING
            )
            self.status(severity, outcome.text)
        for wanted in outcome.send:
            self._send_message_by_id(link, wanted.message_id, wanted.param)

    def _mission(self, link: UdpLink, kind: str, msg: mavlink2.MAVLink_message, now: float) -> None:
        partner = Partner(msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", mavlink2.MAV_MISSION_TYPE_MISSION)
        before = self.missions.mission
        server = self.missions
        if kind == "MISSION_COUNT":
            out = server.on_count(now, partner, msg.count, mission_type)
        elif kind == "MISSION_ITEM_INT":
            out = server.on_item_int(now, partner, MissionItem.from_fields(**msg.to_dict()))
        elif kind == "MISSION_ITEM":
            # the float form is deprecated (§2.6): refuse it so the client switches to INT
            out = (SendAck(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type),)
        elif kind == "MISSION_REQUEST_LIST":
            out = server.on_request_list(now, partner, mission_type)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            out = server.on_request_int(now, partner, msg.seq, mission_type)
        elif kind == "MISSION_ACK":
            out = server.on_ack(now, partner, msg.type, mission_type)
        elif kind == "MISSION_CLEAR_ALL":
            out = server.on_clear_all(now, partner, mission_type)
        else:  # MISSION_SET_CURRENT
            refusal = self.navigator.set_mission_current(msg.seq)
            out = server.on_set_current(now, partner, msg.seq)
            if refusal is not None:
                self.status(mavlink2.MAV_SEVERITY_WARNING, refusal)
        if server.mission is not before:
            nav = self.nav or VehicleState.hover((0.0, 0.0, 0.0))
            self.navigator.set_mission(server.mission, server.current_seq, self.t_s, nav)
            if self.flight_log is not None:
                self.flight_log.attach(
                    f"mission-{server.counters.uploads_accepted}.json",
                    orjson.dumps([item.to_fields() for item in server.mission]),
                    "application/json",
                )
        self._send_mission(out, link)

    def _send_mission(self, out: Iterable[object], link: UdpLink | None) -> None:
        for item in out:
            if isinstance(item, SendStatusText):
                self.status(mavlink2.MAV_SEVERITY_WARNING, item.text)
                continue
            if isinstance(item, SendCurrent):
                self._send_mission_current()
                continue
            target = item.target  # type: ignore[attr-defined]
            dest = link or self.router.link_of(target.system_id, target.component_id)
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

    def _send_mission_current(self) -> None:
        nav_out = self.nav_out
        total = len(self.missions.mission)
        state = nav_out.mission_state if nav_out else mavlink2.MISSION_STATE_NO_MISSION
        if total == 0:
            state = mavlink2.MISSION_STATE_NO_MISSION
        in_mission = 1 if self.navigator.mode is FlightMode.MISSION else 0
        seq = self.missions.current_seq
        self._last_mission_current = (seq, total, state)
        self.send_ground(mavlink2.MAVLink_mission_current_message(seq, total, state, in_mission))

    def _param(self, link: UdpLink, msg: mavlink2.MAVLink_message) -> None:
        reply = handle_param_message(self.params, msg)
        # PARAM_VALUE after a set goes to every ground station, others to the asker (§2.7)
        for out in reply.messages:
            if msg.get_type() == "PARAM_SET":
                self.send_ground(out)
            else:
                link.send(out)
        if reply.refusal is not None:
            self.status(mavlink2.MAV_SEVERITY_WARNING, reply.refusal)
        if reply.changed is not None:
            self._apply_params()

    # ---- message signing (mavlink-protocol.md §4.4) -------------------------------------

    def set_signing_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Sign the ground links (GCS and API) with ``key`` and require it from their peers;
        None: no signing. The HIL link is the private loopback link to our own simulator and
        stays unsigned; what the FCU forwards from it to the ground is signed on the way out."""
        for link in self.links.ground():
            link.set_signing_key(key, initial_timestamp)

    @property
    def signing_on(self) -> bool:
        return self.links.gcs.signing.active

    def _setup_signing(self, link: UdpLink, msg: mavlink2.MAVLink_message) -> None:
        """SETUP_SIGNING addressed to us over a trusted link (a correctly signed frame, or any
        ground link while no key is loaded, as PX4 without a key on USB) installs the key;
        an all-zero key with a zero timestamp removes it. Answered by a STATUSTEXT (the
        message has no ACK); the key is never logged, printed or forwarded."""
        if msg.target_system != self.system_id or msg.target_component not in (
            0,
            AUTOPILOT_COMPONENT_ID,
        ):
            self.counters.setup_signing_refused += 1
            return
        if link.signing.active and not msg.get_signed():
            self.counters.setup_signing_refused += 1  # only RADIO_STATUS gets here unsigned
            return
        key = bytes(msg.secret_key)
        if len(key) != KEY_LEN_B:
            self.counters.setup_signing_refused += 1
            self.status(mavlink2.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: bad key length")
            return
        removing = not any(key)
        if removing and msg.initial_timestamp != 0:
            self.counters.setup_signing_refused += 1
            self.status(
                mavlink2.MAV_SEVERITY_WARNING,
                "SETUP_SIGNING refused: an all-zero key needs a zero timestamp",
            )
            return
        self.counters.signing_changes += 1
        self.set_signing_key(None if removing else key, msg.initial_timestamp)
        text = "signing disabled" if removing else "signing key installed"
        if self.flight_log is not None:
            self.flight_log.event(self.t_s, "signing", text=text)
        self.status(mavlink2.MAV_SEVERITY_NOTICE, text)

    def _report_signing(self, now: float) -> None:
        """A STATUSTEXT when a ground link rejected frames: at once for the first, then at
        most every SIGNING_REPORT_PERIOD_S while the count grows."""
        if now < self._next_signing_report_s:
            return
        for link in self.links.ground():
            c = link.counters.signing
            rejected = c.rejected
            if rejected == self._signing_reported.get(link.name, 0):
                continue
            self._signing_reported[link.name] = rejected
            self._next_signing_report_s = now + SIGNING_REPORT_PERIOD_S
            self.status(
                mavlink2.MAV_SEVERITY_WARNING,
                f"signing: {link.name} link rejected {rejected} frames"
                f" ({c.unsigned_rejected} unsigned, {c.bad_signature_rejected} bad signature,"
                f" {c.old_timestamp_rejected} old timestamp)",
            )

    def signing_summary(self) -> dict[str, str]:
        """The signing counters of the ground links, for the log's metadata (no key)."""
        summary = {"signing": "on" if self.signing_on else "off"}
        for link in self.links.ground():
            for name, value in link.counters.signing.as_strings().items():
                summary[f"{link.name}_{name}"] = value
        summary["signing_changes"] = str(self.counters.signing_changes)
        summary["setup_signing_refused"] = str(self.counters.setup_signing_refused)
        return summary

    # ---- wall-clock duties --------------------------------------------------------------

    def housekeeping(self, now: float) -> None:
        self._heartbeat_if_due(now)
        if self._sys_status_due:
            # on change as well as at 1 Hz: a ground station waiting for the pre-arm health
            # bit before arming (QGroundControl, MAVSDK, mars-gcs fly) need not wait a second
            self._sys_status_due = False
            self.send_ground(build_message(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, self.snapshot()))
        due = self.streams.due(now)
        if due:
            snap = self.snapshot()
            for message_id in due:
                self.send_ground(build_message(message_id, snap))
        if now >= self._next_mission_current_s:
            self._next_mission_current_s = now + MISSION_CURRENT_PERIOD_S
            self._send_mission_current()
        elif self.nav_out is not None:
            current = (self.missions.current_seq, len(self.missions.mission))
            last = self._last_mission_current
            if last is None or current != last[:2] or self.nav_out.mission_state != last[2]:
                self._send_mission_current()
        self._send_mission(self.missions.tick(now), None)
        self._report_signing(now)
        self._report_log_failure()
        self._failsafes(now)
        if self.flight_log is not None:
            self.flight_log.clock(now, self.counters.stalls)

    def _heartbeat_if_due(self, now: float) -> None:
        """The 1 Hz HEARTBEAT (wall clock), to the ground and, until it answers, the simulator."""
        if now < self._next_heartbeat_s:
            return
        self._next_heartbeat_s = now + HEARTBEAT_PERIOD_S
        heartbeat = self._heartbeat()
        self.send_ground(heartbeat)
        if self.sim_watch.last_seen_s is None or self.sim_watch.lost:
            self.links.hil.send(heartbeat)  # the simulator starts on our first heartbeat

    def _failsafes(self, now: float) -> None:
        silence = self.sim_watch.silence_s(now)
        timed_out = silence is not None and silence >= self.sim_watch.timeout_s
        sim_lost = (
            timed_out
            and not self.sim_watch.lost
            and not self._sim_data_waiting()
            and self.sim_watch.check(now)
        )
        if sim_lost:
            self.counters.sim_losses += 1
            self.status(
                mavlink2.MAV_SEVERITY_CRITICAL,
                f"simulator data lost for {self.sim_watch.timeout_s:g} s",
            )
        # In the air the vehicle stays armed in its mode: without a plant it can neither land
        # nor fall, and a disarm would be a crash on a real vehicle; it reports CRITICAL until
        # the simulator is back or the run is stopped.
        if self.sim_watch.lost and self.commander.armed and self.navigator.on_ground:
            self.commander.disarm()
            self.status(mavlink2.MAV_SEVERITY_CRITICAL, "no simulator data: disarmed on ground")
        if sim_lost:
            # the state is CRITICAL from now: say so at once, not at the next 1 Hz heartbeat
            self._next_heartbeat_s = now
            self._heartbeat_if_due(now)
        if self.gcs_watch.check(now):
            self._gcs_lost()

    def _gcs_lost(self) -> None:
        action = int(self.fcu_params.gcs_action)
        silence = self.gcs_watch.timeout_s
        if not self.commander.armed or self.navigator.on_ground or self.nav is None:
            self.status(mavlink2.MAV_SEVERITY_WARNING, f"GCS link lost ({silence:g} s)")
            return
        mode = {
            GCS_ACTION_HOLD: FlightMode.HOLD,
            GCS_ACTION_RTL: FlightMode.RTL,
            GCS_ACTION_LAND: FlightMode.LAND,
        }.get(action)
        if mode is None:
            self.status(mavlink2.MAV_SEVERITY_CRITICAL, f"GCS link lost ({silence:g} s): no action")
            return
        self.counters.gcs_failsafes += 1
        refusal = self.navigator.request_mode(self.t_s, self.nav, mode, armed=True)
        if self.flight_log is not None:
            self.flight_log.event(self.t_s, "failsafe", text=f"GCS lost: {mode.px4_name}")
        self.status(
            mavlink2.MAV_SEVERITY_CRITICAL,
            f"failsafe: GCS link lost {silence:g} s, {mode.px4_name}"
            + (f" refused: {refusal}" if refusal else ""),
        )
