"""The FCU process's MAVLink module: links, the run loop, the lockstep step and routing.

Everything that touches the wire in the flight stack is here and in the services it registers
(fcu.services: commands, missions, parameters, signing, heartbeat, telemetry, failsafes); the
behaviour lives in pure cores (commander, navigator, mission server, parameter server,
telemetry, control loop) that they feed with decoded messages and whose answers they pack and
send.

Clocks (ARCHITECTURE.md "Time"): the control step, the navigator and the mission hold times
run on the simulator's ``time_usec``, counted from the step at which the vehicle was first
armed (the *flight clock*; 0 before), so that the same mission with the same seed computes
the same numbers however long it waited on the pad; heartbeats, telemetry rates, protocol
retries and the GCS-loss failsafe run on the wall clock. Telemetry stamps (``time_boot_ms``,
``time_usec``) are the simulator's own time.
"""

from __future__ import annotations

import dataclasses
import math
import select
import sys
import time
import traceback
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from fcu.commander import ArmCheck, Commander
from fcu.control.flat_gains import FlatGains, estimator_navigation_gains
from fcu.control.loop import IDLE, ControlLoop, LoopOutput
from fcu.estimation.ekf_params import EkfParams
from fcu.estimation.health import EstimatorStatus
from fcu.estimation.onboard import NAV_SOURCES, OnboardNavigation
from fcu.fcu_params import NAV_ACTION_LAND, FcuParams, controller_name
from fcu.health.failure_injection import FailureInjector, failure_rng
from fcu.mission.failsafe import AttitudeFailure, LinkWatch, NavWatch
from fcu.mission.fence.fence_params import GF_ACTION_NONE, GeofenceParams
from fcu.mission.flight_modes import FlightMode
from fcu.mission.nav_params import NavParams
from fcu.mission.navigator import (
    CurrentChanged,
    HomeChanged,
    ItemReached,
    Navigator,
    NavigatorOutput,
    StatusText,
)
from fcu.mission.protocol import MissionServer
from fcu.offboard.signal import OffboardSignal
from fcu.services.base import (
    AUTOPILOT_COMPONENT_ID,
    ON_ARRIVAL_ONLY,
    FcuCounters,
    FcuLinks,
    Registry,
    Service,
)
from fcu.services.commands import CommandService
from fcu.services.failsafes import FailsafeService
from fcu.services.heartbeat import HeartbeatService, system_state
from fcu.services.missions import MissionService
from fcu.services.offboard import OffboardService
from fcu.services.parameters import ParameterService, flight_guard
from fcu.services.signing import SigningService
from fcu.services.telemetry import TelemetryService
from fcu.telemetry.flight_log import FlightLog
from fcu.telemetry.messages import TelemetrySnapshot, build_message
from fcu.telemetry.streams import StreamScheduler
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.common.step_costs import TURN_AROUND, StepCosts
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sensors.imu import ImuSample
from sim_bridge.sensors.vio import VioFrame
from sim_bridge.wire import hil_codec
from sim_bridge.wire.codec import layout_of, pack_frame
from sim_bridge.wire.link import Router, UdpLink, message_target
from sim_bridge.wire.lockstep_wait import SpinWait
from sim_bridge.wire.param_server import ParameterServer
from sim_bridge.wire.statustext import StatusTexts

__all__ = ["AUTOPILOT_COMPONENT_ID", "FcuCounters", "FcuLinks", "FcuNode"]

_HIL_ACTUATOR_CONTROLS = layout_of(mavlink2.MAVLink_hil_actuator_controls_message)
_POLL_S = 0.005  # longest select(): telemetry (50 Hz streams) is then at most 5 ms late
# Telemetry, mission-protocol timeouts and failsafes run at most this often (wall time), as
# PX4's MAVLink module does; at --speed max the loop itself turns several times as fast.
HOUSEKEEPING_PERIOD_S = 0.001
# The estimator's faults are checked at 10 Hz of simulated time: within a tenth of a second
# of the estimator's own timeouts (0.05 s IMU, 0.3-0.5 s vision), on the same steps every run.
NAV_CHECK_PERIOD_USEC = 100_000
# The odometry's frame as the FCU knows it: aligned with the pad's heading (east) at home.
_VIO_FRAME = VioFrame()
# Height above which a missing odometry is a fault: MAVeN's 1 m floor (navigation.md §1, the
# simulator's SIM_VIO_MINAGL) and half a metre for the estimate's height error and the
# descent's last fixes arriving late.
VISION_FLOOR_M = 1.5
# Messages of the lockstep exchange: never forwarded to a GCS (ARCHITECTURE.md routing).
_HIL_MESSAGES = frozenset(
    {
        "HIL_SENSOR",
        "HIL_STATE_QUATERNION",
        "ODOMETRY",
        "HIL_GPS",
        "DEBUG_FLOAT_ARRAY",
        "DISTANCE_SENSOR",
    }
)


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
        nav_source: str = "ideal",
    ) -> None:
        if nav_source not in NAV_SOURCES:
            raise ValueError(f"navigation source {nav_source!r} is not one of {NAV_SOURCES}")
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
        # on the estimator the flat controllers follow its estimate closely (it is already the
        # fix blended with the inertial path): the gains profile of fcu.control.flat_gains
        gains = estimator_navigation_gains(FlatGains()) if nav_source == "ekf" else FlatGains()
        self.params = ParameterServer(
            [fcu_params, VehicleParams(), gains, NavParams(), EkfParams(), GeofenceParams()],
            guard=flight_guard(self),
        )
        self.nav_source = nav_source
        # the estimator (--nav ekf): built from the EKF2_* rows at start; the pad, home and
        # the odometry's frame are the simulator's conventions (home is the ENU origin on the
        # landing site, the vehicle faces east on the pad, the odometry starts aligned with it)
        self.onboard: OnboardNavigation | None = None
        self._estimator_status: EstimatorStatus | None = None
        self.nav_watch = NavWatch()
        self.attitude_failure = AttitudeFailure()
        self._nav_ready = False  # the estimator's pre-arm state last reported
        self._next_nav_check_usec = 0
        self._estimator_resets = 0  # the estimator resets already said
        if nav_source == "ekf":
            self.onboard = OnboardNavigation(
                self.params.table(EkfParams), VehicleParams().gravity_mps2
            )
        self.missions = MissionServer()
        self.navigator = Navigator(NavParams(), ltp)
        self.streams = StreamScheduler()
        self.offboard_signal = OffboardSignal()
        self.commander = Commander(
            self.navigator,
            self.missions,
            self.streams,
            ltp,
            self._arm_check,
            offboard_available=lambda: self.offboard_signal.available(
                time.perf_counter(), self.fcu_params.offboard_loss_s
            ),
        )
        self.loop = ControlLoop(VehicleParams(), gains, controller_name(fcu_params), self.dt_s)
        self.router = Router()
        self.counters = FcuCounters()
        self.costs = StepCosts()  # wall time per section of the loop, printed at exit
        self.waiter = SpinWait()  # at --speed max the simulator's next step comes within 0.2 ms
        # the lockstep link's frames (received, sent), collected as they cross it and logged
        # after the step's answer has gone out
        self._hil_frames: tuple[list[bytes], list[bytes]] = ([], [])
        self._reported_landed_state = mavlink2.MAV_LANDED_STATE_ON_GROUND
        self.sys_status_due = False  # SYS_STATUS out of its 1 Hz turn (the health changed)
        self.gcs_watch = LinkWatch(fcu_params.gcs_timeout_s)
        self.sim_watch = LinkWatch(fcu_params.sim_timeout_s)
        self.failures = FailureInjector(
            failure_rng(system_id), enabled=fcu_params.failure_injection == 1
        )
        self.nav: VehicleState | None = None
        self.accel_frd_mps2: Vec3 | None = None  # the step's accelerometer sample (HIL_SENSOR)
        self.imu_sample: ImuSample | None = None  # the last IMU sample taken in (HIGHRES_IMU)
        self.nav_out: NavigatorOutput | None = None
        self.last_output = LoopOutput(IDLE, None, False)
        self.time_usec = 0
        self._epoch_usec: int | None = None
        self._stepped_usec: int | None = None
        self._pending_usec: int | None = None
        self._last_answer: dict[str, object] | None = None  # the fields of the last answer
        self._status_texts = StatusTexts()
        self.flight_log = flight_log
        if flight_log is not None:
            self.loop.tracing = True
            for link in links.all():
                if link is links.hil:
                    link.tap_rx, link.tap_tx = (frames.append for frames in self._hil_frames)
                else:
                    link.tap_rx = self._tap(flight_log, link.name, received=True)
                    link.tap_tx = self._tap(flight_log, link.name, received=False)
        # The services, one per protocol (fcu.services): each claims its message types, no
        # type twice; their wall-clock duties run in this order.
        self.heartbeat = HeartbeatService(self)
        self.mission_service = MissionService(self)
        self.signing = SigningService(self)
        self.services = Registry(
            [
                self.heartbeat,
                TelemetryService(self),
                self.mission_service,
                self.signing,
                FailsafeService(self, self.heartbeat),
                CommandService(self),
                ParameterService(self),
                OffboardService(self, self.offboard_signal, self.heartbeat),
            ]
        )
        self.signing.install(signing_key)

    def register(self, service: Service) -> None:
        """One more service: its messages are handed to it, its duties ticked after the
        others'. A message type another service claims is refused (ValueError)."""
        self.services.add(service)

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
        fresh = fresh and (recent or owed or self.sim_data_waiting())
        onboard = self.onboard
        if onboard is None:
            return ArmCheck(nav_ok=self.nav is not None and fresh, sim_ok=fresh)
        return ArmCheck(nav_ok=onboard.ready and fresh, sim_ok=fresh, nav_reason=onboard.reason)

    def start_flight_clock(self) -> None:
        """The vehicle is armed: the flight clock counts from this step if it is not running."""
        if self._epoch_usec is None:
            self._epoch_usec = self.time_usec

    def sim_data_waiting(self) -> bool:
        """Something from the simulator is in the HIL socket, not read yet: when this process
        was descheduled after its last select(), the silence it measures is its own."""
        ready, _, _ = select.select([self.links.hil], [], [], 0.0)
        return bool(ready)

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

    def snapshot(self) -> TelemetrySnapshot:
        nav_out = self.nav_out
        fence_params = self.navigator.fence_params
        fence_present = self.navigator.fence_monitor.active(fence_params)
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
            # PX4: the pre-arm bit is the current mode's; OFFBOARD arms only with its signal
            arming_checks_ok=self.navigator.mode is not FlightMode.OFFBOARD
            or self.commander.offboard_available(),
            stalls=self.counters.stalls,
            system_status=system_state(self.commander.armed, self.sim_watch.lost),
            comm_errors=self.comm_errors(),
            comm_received=sum(link.counters.rx_messages for link in self.links.ground()),
            estimator=self.estimator_status(),
            imu=self.imu_sample,
            home_enu_m=self.navigator.home_enu_m,
            geofence_present=fence_present,
            geofence_enabled=fence_present and int(fence_params.action) != GF_ACTION_NONE,
            geofence_breached=self.navigator.fence_monitor.outside,
        )

    def estimator_status(self) -> EstimatorStatus | None:
        """The onboard estimator's health at this step (None on the ideal path); computed
        once per step however many messages ask."""
        onboard = self.onboard
        if onboard is None:
            return None
        cached = self._estimator_status
        if cached is None or cached.time_usec != self.time_usec:
            cached = self._estimator_status = onboard.estimator.status(self.time_usec)
        return cached

    def comm_errors(self) -> int:
        """SYS_STATUS ``errors_comm``: frames the ground links refused (unparsable, or by
        signing) plus SETUP_SIGNING requests refused, since boot."""
        refused = sum(link.counters.rejected for link in self.links.ground())
        return refused + self.counters.setup_signing_refused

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
                        self.internal_error(msg.get_type(), exc)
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

    def internal_error(self, kind: str, exc: Exception) -> None:
        """Count and report a failure (with its traceback on stderr); the FCU goes on."""
        self.counters.handler_errors += 1
        traceback.print_exception(exc, file=sys.stderr)
        self.status(mavlink2.MAV_SEVERITY_ERROR, f"internal error on {kind}: {type(exc).__name__}")

    def _wait_s(self, now: float) -> float:
        due = min(self.heartbeat.next_s, self.mission_service.next_current_s)
        return max(0.0, min(due - now, _POLL_S))

    def dispatch(self, link: UdpLink, msg: mavlink2.MAVLink_message) -> None:
        kind = msg.get_type()
        if link is self.links.hil:
            self._from_sim(kind, msg)
            return
        self.router.learn(msg, link)
        handlers = self.services.handlers
        if kind in ON_ARRIVAL_ONLY:  # SETUP_SIGNING: never logged, never forwarded
            service = handlers.get(kind)
            if service is not None:
                service.handle(link, msg, time.perf_counter())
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
        service = handlers.get(kind)
        if service is not None:
            service.handle(link, msg, now)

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
        onboard = self.onboard
        if kind == "ODOMETRY" and hil_codec.is_vio_odometry(msg):
            # the visual odometry is a raw sensor, not the navigation solution
            self.counters.vio_fixes += 1
            if self.flight_log is not None:
                self.flight_log.sensor_message(msg)
            if onboard is not None:
                try:
                    fix = hil_codec.vio_odometry_to_sample(msg, _VIO_FRAME)
                except hil_codec.HilCodecError:
                    self.counters.rejected_nav += 1
                    return
                for each in self.failures.filter_vision(fix, now_usec=self.time_usec):
                    onboard.vision(each)
        elif kind == "DISTANCE_SENSOR":
            self.counters.range_samples += 1
            if self.flight_log is not None:
                self.flight_log.sensor_message(msg)
            if onboard is not None:
                sample = hil_codec.distance_sensor_to_sample(msg)
                sample = dataclasses.replace(sample, time_usec=self._on_step_grid(sample.time_usec))
                for each in self.failures.filter_range(sample, now_usec=self.time_usec):
                    onboard.range(each)
        elif kind == "ODOMETRY":
            if onboard is not None:
                return  # the simulator's solution: not flown on with the estimator

            try:
                nav = hil_codec.odometry_to_state(msg)
            except hil_codec.HilCodecError:
                self.counters.rejected_nav += 1
                return
            if not all(map(math.isfinite, nav.to_vector())):
                self.counters.rejected_nav += 1
                return
            if self.nav is None:
                self.sys_status_due = True  # the pre-arm checks can pass from now on
            self.nav = nav
        elif kind == "HIL_SENSOR":
            if self._stepped_usec is None:
                self.router.learn(msg, self.links.hil)  # the simulator, reachable from now on
            now = time.perf_counter()
            if self.sim_watch.seen(now):
                self.status(mavlink2.MAV_SEVERITY_NOTICE, "simulator data regained")
                self.sys_status_due = True
            if msg.time_usec == self._stepped_usec:
                # the simulator re-sent a step: our answer was lost or late; answer again
                self.counters.stalls += 1
                if self._last_answer is not None:  # packed again: a repeat has its own seq
                    self.links.hil.send_bytes(
                        pack_frame(self.links.hil.mav, _HIL_ACTUATOR_CONTROLS, self._last_answer)
                    )
            else:
                self._pending_usec = msg.time_usec
                if onboard is None:
                    self.accel_frd_mps2 = hil_codec.hil_sensor_accel(msg)
                    self.imu_sample = hil_codec.hil_sensor_to_imu(msg) or self.imu_sample
                else:
                    self._estimate_step(onboard, msg)
        elif kind not in _HIL_MESSAGES:
            self.router.learn(msg, self.links.hil)
            self._forward(self.links.hil, msg)
            if self.flight_log is not None:
                self.flight_log.message(msg)
                if kind == "STATUSTEXT":
                    self.flight_log.status(msg.severity, msg.text, "sim")

    def _on_step_grid(self, ms_stamp_usec: int) -> int:
        """The simulator's step time within the millisecond a ``time_boot_ms`` stamp names
        (DISTANCE_SENSOR's capture time): the capture is on the step grid, at most one step
        of which falls in a millisecond up to 1 kHz; else the stamp itself. Without this the
        lost fraction of a millisecond would depend on the lift-off's phase, and the same
        seed would not give the same flight."""
        rate_hz = 1.0 / self.dt_s
        k = math.ceil(ms_stamp_usec * rate_hz / 1e6 - 1e-9)
        grid_usec = round(k * 1e6 / rate_hz)
        return grid_usec if 0 <= grid_usec - ms_stamp_usec < 1000 else ms_stamp_usec

    def _estimate_step(self, onboard: OnboardNavigation, msg: mavlink2.MAVLink_message) -> None:
        """The step's IMU sample (through any injected failure) into the estimator, and its
        accelerometer less the estimated bias to the controller; the estimator's current
        state is what flies."""
        sample = hil_codec.hil_sensor_to_imu(msg)
        self.accel_frd_mps2 = None
        for each in self.failures.filter_imu(sample) if sample is not None else ():
            onboard.imu(each)
            self.imu_sample = each
            self.accel_frd_mps2 = onboard.corrected_accel_frd_mps2(each.accel_frd_mps2)
        if onboard.ready != self._nav_ready:
            self._nav_ready = onboard.ready
            self.sys_status_due = True  # the pre-arm checks pass from now on
        self.nav = onboard.state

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
            out = self.loop.step(t_s, nav, nav_out.reference, armed, self.accel_frd_mps2)
        self.last_output = out
        if self.onboard is not None and (
            out.commands.upper_rotor != 0.0 or out.commands.lower_rotor != 0.0
        ):
            self.onboard.lift_off()  # the simulator's lift-off rule (sim_core.advance)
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
            if self.onboard is not None:
                self._log_estimator(log, self.onboard, time_usec)
            costs.add("logging", clock() - t3)
        if nav_out is not None:
            self._navigator_events(nav_out)
            self._check_attitude(t_s, nav)
        # on the flight clock (from the first arming), so the checks fall on the same steps of
        # the flight whenever it started
        flight_usec = round(t_s * 1e6)
        if self.onboard is not None and flight_usec >= self._next_nav_check_usec:
            self._next_nav_check_usec = flight_usec + NAV_CHECK_PERIOD_USEC
            self._nav_failsafe()

    def _check_attitude(self, t_s: float, nav: VehicleState) -> None:
        """PX4's failure detector on the estimated attitude in the air (FD_FAIL_R/P and
        their _TTRI): a vehicle past it has rolled over or is about to, and is disarmed, as
        ArduPilot's crash check does, rather than left to drive its rotors along the ground."""
        if not self.commander.armed or self.navigator.on_ground:
            self.attitude_failure.reset()
            return
        p = self.fcu_params
        failed = self.attitude_failure.check(
            t_s,
            nav.euler_rad[0],
            nav.euler_rad[1],
            (p.fail_roll_deg, p.fail_pitch_deg),
            (p.fail_roll_time_s, p.fail_pitch_time_s),
        )
        if failed is None:
            return
        self.commander.disarm()
        text = f"attitude failure: {failed}: disarmed"
        if self.flight_log is not None:
            self.flight_log.event(t_s, "failsafe", text=text)
        self.status(mavlink2.MAV_SEVERITY_CRITICAL, text)

    @staticmethod
    def _log_estimator(log: FlightLog, onboard: OnboardNavigation, time_usec: int) -> None:
        """The step's estimate and the innovations tested since the last step."""
        estimate = onboard.estimate
        if estimate is not None:
            log.estimator_state(time_usec, estimate)
        tested = onboard.estimator.innovations
        if tested:
            log.innovations(tested)
            tested.clear()

    def _nav_failsafe(self) -> None:
        """Act on the estimator's faults in the air (fcu.mission.failsafe.NavWatch): an IMU
        fault lands at once; a lost or rejected position aid dead-reckons on the IMU and the
        rangefinder and lands where it is, or only warns, as FS_NAV_ACTION says."""
        estimator = self.onboard.estimator if self.onboard is not None else None
        if estimator is not None and estimator.resets != self._estimator_resets:
            self._estimator_resets = estimator.resets
            self.status(
                mavlink2.MAV_SEVERITY_CRITICAL,
                f"estimator reset after a {estimator.reset_reason}: no navigation until it"
                " has levelled again",
            )
        status = self.estimator_status()
        nav = self.nav
        if status is None or nav is None:
            return
        in_air = self.commander.armed and not self.navigator.on_ground
        # the odometry gives no fixes below its floor (take-off, the last metre of a landing)
        seeing = nav.pos_enu_m[2] - self.loop.ground_alt_enu_m > VISION_FLOOR_M
        fault = self.nav_watch.check(
            in_air=in_air,
            imu_lost=status.imu_lost,
            vision_lost=status.vision_lost and seeing,
            vision_rejected=status.vision_rejected and seeing,
        )
        if fault is None:
            return
        self.counters.nav_failsafes += 1
        land = fault == "imu" or int(self.fcu_params.nav_action) == NAV_ACTION_LAND
        what = {
            "imu": "IMU lost",
            "vision lost": "visual odometry lost",
            "vision rejected": "visual odometry rejected (camera and IMU out of sync?)",
        }[fault]
        refusal = None
        if land and self.navigator.mode is not FlightMode.LAND:
            refusal = self.navigator.request_mode(self.t_s, nav, FlightMode.LAND, armed=True)
        action = "landing" if land else "no action (FS_NAV_ACTION 0)"
        if fault != "imu" and land:
            action += " on dead reckoning"
        if self.flight_log is not None:
            self.flight_log.event(self.t_s, "failsafe", text=f"{what}: {action}")
        self.status(
            mavlink2.MAV_SEVERITY_CRITICAL,
            f"failsafe: {what}, {action}" + (f" refused: {refusal}" if refusal else ""),
        )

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
                self.mission_service.send_current()
                if self.flight_log is not None:
                    self.flight_log.event(self.t_s, "current", seq=event.seq)
            elif isinstance(event, StatusText):
                self.status(event.severity, event.text)
            elif isinstance(event, HomeChanged):  # at once, as PX4 publishes a new home
                self.send_ground(
                    build_message(mavlink2.MAVLINK_MSG_ID_HOME_POSITION, self.snapshot())
                )
        if nav_out.request_disarm and self.commander.armed:
            self.commander.disarm()
            self.status(mavlink2.MAV_SEVERITY_INFO, "landed: disarmed")

    # ---- wall-clock duties --------------------------------------------------------------

    def housekeeping(self, now: float) -> None:
        """The services' duties, in their order, then the log's wall-clock sample."""
        self.services.tick(now)
        if self.flight_log is not None:
            self.flight_log.clock(now, self.counters.stalls)
