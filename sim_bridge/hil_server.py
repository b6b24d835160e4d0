"""The simulator process's MAVLink module: the HIL lockstep server on UDP 4560+i.

Protocol (PX4's simulator MAVLink API, mavlink-protocol.md §1.1, over UDP with the roles of
ARCHITECTURE.md): the simulator binds the port and waits for the FCU's first HEARTBEAT. Then,
every step, it sends ``ODOMETRY`` (the navigation solution, estimator type MOCAP), the slow
sensors whose sample arrives at this step (``DISTANCE_SENSOR`` of the downward rangefinder at
50 Hz, a second ``ODOMETRY`` of estimator type VIO in LOCAL_FRD at 30 Hz, each stamped with its
capture time) and ``HIL_SENSOR`` (the IMU, whose ``time_usec`` is the FCU clock) in one
datagram, then ``HIL_STATE_QUATERNION`` (ground truth), and waits for the
``HIL_ACTUATOR_CONTROLS`` of that same ``time_usec``. Only then does it integrate.

An answer that does not come within ``SIM_STALL_MS`` of wall time is a *stall*: counted,
reported to the FCU by ``STATUSTEXT``, and the step's sensor data is sent again; simulated time
does not advance and no command is invented (ARCHITECTURE.md "Time"). The sensor frame of a
re-sent step carries the same ``time_usec``, which is how the FCU counts stalls too. Each
stall is also one line on stderr. An FCU that is gone ends the run instead of stalling for
ever: once a stall has been reported, the simulator stops (:attr:`HilServer.fcu_lost` says why)
if the FCU's port is closed (the ICMP port-unreachable of the re-sent step: the process died)
or if no answer came for ``FCU_LOST_S`` of wall time (a hung FCU).

The simulator is component 25 of the vehicle's system: it heartbeats at 1 Hz (wall clock) and
serves its own parameter table (``SIM_*``), reached by a GCS through the FCU's routing. Setting
a ``SIM_WIND_*`` parameter replaces the gust profile by the steady wind they describe;
``SIM_SEED`` restarts the generators, ``SIM_MASS_SCL`` / ``SIM_DAMP_SCL`` replace the true plant
and ``SIM_NAV_*`` the navigation error (all four refused in flight by the core's guard); each of
these is confirmed by a STATUSTEXT saying what now flies.
"""

from __future__ import annotations

import math
import select
import socket
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.step_costs import TURN_AROUND, StepCosts
from sim_bridge.environment.gust_profile import (
    GustProfileError,
    parse_gust_profile_json,
    steady_wind_profile,
)
from sim_bridge.plant.actuators import ActuatorCommands, clamp_commands
from sim_bridge.sim_core import Observation, SimCore
from sim_bridge.sim_params import NAV_PARAMS, PLANT_PARAMS, SEED_PARAM, WIND_PARAMS, SimParams
from sim_bridge.wire import hil_codec
from sim_bridge.wire.codec import layout_of, pack_frame
from sim_bridge.wire.ftp_server import FtpServer
from sim_bridge.wire.link import UdpLink
from sim_bridge.wire.lockstep_wait import SpinWait
from sim_bridge.wire.param_server import ParameterServer
from sim_bridge.wire.param_service import PARAM_MESSAGES, addressed_to, handle_param_message
from sim_bridge.wire.statustext import StatusTexts
from sim_bridge.wire.truth_record import TRUTH_ARRAY_ID, TRUTH_ARRAY_NAME, TruthSample, encode_truth

SIM_COMPONENT_ID = 25  # ARCHITECTURE.md: the simulator is component 25 behind the HIL link
HEARTBEAT_PERIOD_S = 1.0
_POLL_S = 0.2  # longest select() while idle, so a stop request is seen within this time
IP_RECVERR = getattr(socket, "IP_RECVERR", 11)  # Linux <linux/in.h>; Python does not export it
FCU_LOST_S = 10.0  # wall time without an answer after which a silent FCU is given up
REJECTION_REPORT_PERIOD_S = 5.0  # rejected-input counts: at the first, then at most this often
_ODOMETRY = layout_of(mavlink2.MAVLink_odometry_message)
_HIL_STATE_QUATERNION = layout_of(mavlink2.MAVLink_hil_state_quaternion_message)
_HIL_SENSOR = layout_of(mavlink2.MAVLink_hil_sensor_message)
_DISTANCE_SENSOR = layout_of(mavlink2.MAVLink_distance_sensor_message)
_DEBUG_FLOAT_ARRAY = layout_of(mavlink2.MAVLink_debug_float_array_message)
_TRUTH_NAME = TRUTH_ARRAY_NAME.encode()


@dataclass(slots=True)
class SimCounters:
    """What the lockstep loop counts; reported at exit and in STATUSTEXT."""

    steps: int = 0
    stalls: int = 0  # waits for HIL_ACTUATOR_CONTROLS that ran into SIM_STALL_MS
    stale_answers: int = 0  # HIL_ACTUATOR_CONTROLS for a step that is not the current one
    late_steps: int = 0  # paced runs: steps that started after their wall-clock time
    handler_errors: int = 0  # messages whose handling raised: reported, the loop goes on


@dataclass(frozen=True, slots=True)
class RejectionCounts:
    """Input the simulator refused since start: what its STATUSTEXT summary reports."""

    foreign: int = 0  # datagrams on the HIL port from someone other than the FCU
    bad_frames: int = 0  # frames from the FCU that failed to parse
    ftp_naks: int = 0  # FTP requests answered NAK (all reasons)
    ftp_malformed: int = 0  # FTP payloads that could not be decoded (size > 239, short)
    ftp_refused_paths: int = 0  # FTP paths outside the gust folder, with NUL, not UTF-8

    def refusals(self) -> tuple[int, int, int, int]:
        """The counts only hostile or broken input raises (an FTP NAK alone is also the
        normal end of a listing or a read: EOF)."""
        return (self.foreign, self.bad_frames, self.ftp_malformed, self.ftp_refused_paths)

    def texts(self) -> tuple[str, str]:
        """Two sentences of at most 50 characters each (one STATUSTEXT each) for counts
        below a million."""
        return (
            f"sim rejected: {self.foreign} foreign, {self.bad_frames} bad",
            f"sim FTP: {self.ftp_naks} NAK {self.ftp_malformed} malformed"
            f" {self.ftp_refused_paths} paths",
        )


def report_closed_port(sock: socket.socket, peer: tuple[str, int]) -> None:
    """Make the socket report the peer's closed port (ECONNREFUSED from the ICMP
    port-unreachable of a send) as a receive error, so a dead FCU is noticed at once.

    On Linux IP_RECVERR does that for an unconnected socket, which keeps receiving from
    other senders: the link counts and ignores them (``rx_foreign``), so an attack on the HIL
    port is visible. Elsewhere the socket is connected to the peer instead (the kernel then
    drops other senders' datagrams before they are counted).
    """
    if sys.platform.startswith("linux"):
        sock.setsockopt(socket.IPPROTO_IP, IP_RECVERR, 1)
    else:
        sock.connect(peer)


class HilServer:
    """Runs the lockstep loop of one simulated vehicle against one FCU."""

    def __init__(
        self,
        core: SimCore,
        link: UdpLink,
        params: ParameterServer,
        ltp: LocalTangentPlane,
        *,
        speed: float | None,
        system_id: int,
    ) -> None:
        self.core = core
        self.link = link
        self._status_texts = StatusTexts()
        self.params = params
        self.ltp = ltp
        self.speed = speed  # None: as fast as the FCU answers
        self.system_id = system_id
        self.counters = SimCounters()
        self._next_heartbeat_s = 0.0
        self._wall0_s = 0.0
        self._last_step_wall_s = 0.0
        self._liftoff_wall_s: float | None = None
        self.truth_rows: list[tuple[float, ...]] | None = None  # set to a list to record
        self.send_truth = False  # send SIM_TRUTH after every step's datagram (the run is logged)
        self.ftp: FtpServer | None = None  # the gust folder, when the process serves one
        self.fcu_lost: str | None = None  # why the loop stopped because the FCU was gone
        self._reported_rejections = RejectionCounts()
        self._next_rejection_report_s = 0.0
        self._readers = (link,)
        self.waiter = SpinWait()  # the FCU's answer comes within a fraction of a millisecond
        self.costs = StepCosts()  # wall time per section of the step, printed at exit
        self._answered_s: float | None = None  # when the wait for the last answer ended

    def _record(self) -> None:
        """One ground-truth row per integrated step: step, time, flight time, 12 states."""
        if self.truth_rows is None:
            return
        obs = self.core.observe()
        row = (obs.step, obs.time_usec, self.core.flight_time_s(obs.step), *obs.truth.to_vector())
        self.truth_rows.append(row)

    # ---- outgoing ---------------------------------------------------------------------------

    def _truth_frame(self, obs: Observation) -> bytes:
        plant = self.core.plant
        sample = TruthSample(
            step=obs.step,
            flight_time_s=self.core.flight_time_s(obs.step),
            state=obs.truth,
            rotor_commands=clamp_commands(plant.last_commands),
            wind_enu_mps=obs.wind.vel_enu_mps,
            wind_raw_enu_mps=obs.wind.raw_vel_enu_mps,
            disturbance_acc_enu_mps2=plant.translational_disturbance_mps2(obs.wind.vel_enu_mps),
        )
        fields = {
            "time_usec": obs.time_usec,
            "name": _TRUTH_NAME,
            "array_id": TRUTH_ARRAY_ID,
            "data": encode_truth(sample),
        }
        return pack_frame(self.link.mav, _DEBUG_FLOAT_ARRAY, fields)

    def _sensor_frame(self, obs: Observation) -> bytes:
        """The step's datagram: navigation (ODOMETRY), the rangefinder and visual odometry
        samples that arrive at this step, and last the IMU (HIL_SENSOR, whose ``time_usec`` is
        the step the FCU answers: everything of the step is read when it comes)."""
        mav = self.link.mav
        frame = pack_frame(mav, _ODOMETRY, hil_codec.odometry_fields(obs.nav, obs.time_usec))
        if obs.range is not None:
            sim = self.core.sim
            fields = hil_codec.distance_sensor_fields(
                obs.range, min_range_m=sim.range_min_m, max_range_m=sim.range_max_m
            )
            frame += pack_frame(mav, _DISTANCE_SENSOR, fields)
        if obs.vio is not None:
            fields = hil_codec.vio_odometry_fields(obs.vio, self.core.vio_frame)
            frame += pack_frame(mav, _ODOMETRY, fields)
        return frame + pack_frame(mav, _HIL_SENSOR, hil_codec.hil_sensor_fields(obs.imu))

    def _ground_truth_frame(self, obs: Observation) -> bytes:
        """HIL_STATE_QUATERNION of the step: ground truth only, which the FCU does not fly on
        (as in PX4), so it travels after the step's datagram, off the lockstep's path."""
        vehicle = self.core.vehicle
        return pack_frame(
            self.link.mav,
            _HIL_STATE_QUATERNION,
            hil_codec.hil_state_fields(
                obs.truth,
                obs.acc_enu_mps2,
                self.ltp,
                obs.time_usec,
                gravity_mps2=vehicle.gravity_mps2,
                wind_enu_mps=obs.wind.vel_enu_mps,
                air_density_kgpm3=vehicle.air_density_kgpm3,
            ),
        )

    def _heartbeat_if_due(self, now_s: float) -> None:
        if now_s < self._next_heartbeat_s:
            return
        self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S
        # autopilot INVALID: a GCS must not take the simulator for the vehicle (§2.1)
        self.link.send(
            mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_GENERIC,
                mavlink2.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink2.MAV_STATE_ACTIVE,
                3,
            )
        )
        self._report_rejections(now_s)

    def rejections(self) -> RejectionCounts:
        link = self.link.counters
        ftp = self.ftp.counters() if self.ftp is not None else None
        return RejectionCounts(
            foreign=link.rx_foreign,
            bad_frames=link.rx_bad,
            ftp_naks=ftp.naks if ftp else 0,
            ftp_malformed=ftp.malformed_requests if ftp else 0,
            ftp_refused_paths=ftp.refused_paths if ftp else 0,
        )

    def _report_rejections(self, now_s: float) -> None:
        """STATUSTEXT the rejected-input counts when a refusal count grew: at once for the
        first, then at most every REJECTION_REPORT_PERIOD_S (the FCU forwards them to the
        ground and logs them), so an attack on the HIL port or the FTP service is never
        silent while a normal flight (whose FTP transfers end on a NAK EOF) says nothing."""
        if now_s < self._next_rejection_report_s:
            return
        counts = self.rejections()
        if counts.refusals() == self._reported_rejections.refusals():
            return
        self._reported_rejections = counts
        self._next_rejection_report_s = now_s + REJECTION_REPORT_PERIOD_S
        for text in counts.texts():
            self.status(mavlink2.MAV_SEVERITY_WARNING, text)

    def status(self, severity: int, text: str) -> None:
        for msg in self._status_texts.messages(severity, text):
            self.link.send(msg)

    # ---- incoming ---------------------------------------------------------------------------

    def _handle(self, msg: mavlink2.MAVLink_message) -> None:
        """Services other than lockstep; a failure is counted and reported, never fatal."""
        try:
            self._serve(msg)
        except Exception as exc:  # a bug in a service must not stop the plant
            self.counters.handler_errors += 1
            traceback.print_exception(exc, file=sys.stderr)
            self.status(mavlink2.MAV_SEVERITY_ERROR, f"sim error on {msg.get_type()}")

    def _serve(self, msg: mavlink2.MAVLink_message) -> None:
        """Parameters of the SIM_* table and the gust folder's FTP service."""
        kind = msg.get_type()
        if kind == "FILE_TRANSFER_PROTOCOL":
            self._ftp(msg)
            return
        if kind not in PARAM_MESSAGES:
            return
        if not addressed_to(msg, self.system_id, SIM_COMPONENT_ID):
            return
        reply = handle_param_message(self.params, msg)
        for out in reply.messages:
            self.link.send(out)
        if reply.refusal is not None:
            self.status(mavlink2.MAV_SEVERITY_WARNING, f"sim: {reply.refusal}")
        if reply.changed is not None:
            self._apply_param(reply.changed)

    def _apply_param(self, name: str) -> None:
        """Hand a SIM_* parameter that was set to the core: the wind, the seed, the true plant,
        the navigation error or the sensors; the first four are confirmed by STATUSTEXT (one
        decimal or three at most, so each fits one 50-character STATUSTEXT)."""
        sim = self.params.table(SimParams)
        if name in WIND_PARAMS:
            speed, from_deg, turb = sim.wind_speed_mps, sim.wind_from_deg, sim.wind_turbulence_mps
            self.core.set_gust_profile(steady_wind_profile(speed, from_deg, turb))
            # one decimal at most keeps the longest values within one 50-character STATUSTEXT
            spd, frm, trb = (f"{round(v, 1):g}" for v in (speed, from_deg, turb))
            self.status(
                mavlink2.MAV_SEVERITY_INFO, f"SIM_WIND: {spd} m/s from {frm} deg, turb {trb} m/s"
            )
        elif name == SEED_PARAM:
            self.core.set_params(sim)
            self.status(
                mavlink2.MAV_SEVERITY_INFO, f"sim: seed {int(sim.seed)}, generators restarted"
            )
        elif name in PLANT_PARAMS:
            self.core.set_params(sim)
            self.status(
                mavlink2.MAV_SEVERITY_INFO,
                f"sim: true plant mass x{sim.mass_scale:.3f}, damping x{sim.damping_scale:.3f}",
            )
        elif name in NAV_PARAMS:
            self.core.set_params(sim)
            sigma, white = (f"{round(1e3 * v, 1):g}" for v in (sim.nav_sigma_m, sim.nav_white_m))
            bw = f"{round(sim.nav_bandwidth_rad_s, 2):g}"
            self.status(
                mavlink2.MAV_SEVERITY_INFO, f"sim: nav {sigma} mm at {bw} rad/s + {white} mm white"
            )
        else:
            self.core.set_params(sim)

    def _ftp(self, msg: mavlink2.MAVLink_message) -> None:
        """FTP for the gust folder; the reply goes to the requester's own ids (§4.2)."""
        if self.ftp is None or msg.target_component != SIM_COMPONENT_ID:
            return
        if msg.target_system not in (0, self.system_id):
            return
        requester = (msg.get_srcSystem(), msg.get_srcComponent())
        reply = self.ftp.handle_payload(msg.payload, requester, time.monotonic())
        self.link.send(
            mavlink2.MAVLink_file_transfer_protocol_message(0, requester[0], requester[1], reply)
        )

    def gust_file_written(self, path: Path, data: bytes) -> str | None:
        """A file closed in the gust folder: a ``.json`` profile is validated and applied."""
        if path.suffix.lower() != ".json":
            return None  # stored as it is (notes, CSV); only profiles change the wind
        try:
            profile = parse_gust_profile_json(data, path.name)
        except GustProfileError as exc:
            self.status(mavlink2.MAV_SEVERITY_WARNING, f"gusts refused: {exc}")
            return str(exc)
        self.core.set_gust_profile(profile)
        self.status(mavlink2.MAV_SEVERITY_INFO, f"gust profile {path.name} applied")
        return None

    # ---- the loop ---------------------------------------------------------------------------

    def _stall_timeout_s(self) -> float:
        return self.params.table(SimParams).stall_timeout_ms * 1e-3

    def wait_for_fcu(self, stop: Callable[[], bool]) -> bool:
        """Block until an autopilot's HEARTBEAT arrives (True) or ``stop()`` (False)."""
        while not stop():
            ready, _, _ = select.select([self.link], [], [], _POLL_S)
            if ready:
                for msg, sender in self.link.receive_with_senders():
                    if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                        # lockstep is point to point: only this autopilot drives the plant
                        self.link.lock_to(sender)
                        report_closed_port(self.link.sock, sender)
                        return True
        return False

    def run(self, stop: Callable[[], bool], max_steps: int | None = None) -> SimCounters:
        """Step until ``stop()`` is true (checked at least every 0.2 s) or ``max_steps``
        steps in all; a second call goes on with the FCU the first one found."""
        if not self.link.locked and not self.wait_for_fcu(stop):
            return self.counters
        self._wall0_s = time.perf_counter()
        dt_s = self.core.dt_s
        costs = self.costs
        clock = time.perf_counter
        while not stop() and (max_steps is None or self.counters.steps < max_steps):
            commands = self._exchange(stop)
            if commands is None:
                break
            self._record()
            t0 = clock()
            crashed = self.core.crash
            self.core.advance(commands)
            self.counters.steps += 1
            if crashed is None and self.core.crash is not None:
                self.status(mavlink2.MAV_SEVERITY_CRITICAL, f"sim: {self.core.crash}")
                print(f"simulator: {self.core.crash}", file=sys.stderr, flush=True)
            self._last_step_wall_s = t1 = clock()
            costs.add("plant", t1 - t0)
            if self._liftoff_wall_s is None and self.core.liftoff_step is not None:
                self._liftoff_wall_s = self._last_step_wall_s
            if self.speed is not None:
                paced_from = clock()
                self._pace(self._wall0_s + self.core.step * dt_s / self.speed, stop)
                if self._answered_s is not None:  # the pacing's wait is no part of the turn
                    self._answered_s += clock() - paced_from
        return self.counters

    def _exchange(self, stop: Callable[[], bool]) -> ActuatorCommands | None:
        """Send this step's sensors and wait for its answer; re-send on a stall."""
        costs = self.costs
        clock = time.perf_counter
        t0 = clock()
        obs = self.core.observe()  # gusts, navigation error and IMU of this step
        t1 = clock()
        frame = self._sensor_frame(obs)
        t2 = clock()
        expected_usec = obs.time_usec
        self.link.send_bytes(frame)
        t3 = clock()
        costs.add("gusts+navigation+IMU", t1 - t0)  # and the slow sensors
        costs.add("MAVLink pack", t2 - t1)
        costs.add("send", t3 - t2)
        if self._answered_s is not None:  # overlaps the sections above: not summed with them
            costs.add(TURN_AROUND, t3 - self._answered_s)
            self._answered_s = None
        # then the step's ground truth in its own datagram, packed while the FCU computes its
        # answer (and, when the run is logged, the truth array the FCU logs after answering);
        # not repeated if the step is re-sent
        truth = self._ground_truth_frame(obs)
        if self.send_truth:
            truth += self._truth_frame(obs)
        self.link.send_bytes(truth)
        costs.add("ground truth", clock() - t3)
        timeout_s = self._stall_timeout_s()
        now = time.perf_counter()
        deadline = now + timeout_s
        first_sent_s = now
        errors_before = self.link.counters.tx_errors
        stalled = False
        while not stop():
            self._heartbeat_if_due(now)
            wait = max(0.0, min(deadline, self._next_heartbeat_s) - now)
            t0 = clock()
            ready = self.waiter.wait(self._readers, min(wait, _POLL_S))
            t1 = clock()
            costs.add("waiting for the FCU", t1 - t0)
            if ready:
                # one datagram at a time (the FCU's answer comes alone); anything else the FCU
                # sent (a forwarded PARAM_SET ...) is read and served at the next poll
                answer = None
                received = self.link.receive(1)
                costs.add("MAVLink parse", clock() - t1)
                for msg in received:
                    if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
                        self._handle(msg)
                    elif msg.time_usec != expected_usec:
                        self.counters.stale_answers += 1
                    elif answer is None:  # a repeat of it (after a stall) says nothing new
                        answer = hil_codec.actuator_controls_to_commands(msg)
                if answer is not None:
                    self._answered_s = t1
                    return answer
            now = time.perf_counter()
            if stalled and self.link.counters.tx_errors > errors_before:
                self.fcu_lost = (
                    f"the FCU is gone (its port is closed), no answer for"
                    f" {now - first_sent_s:.1f} s at t={expected_usec * 1e-6:.3f} s"
                )
                return None
            if now >= deadline:
                self.counters.stalls += 1
                stalled = True
                text = f"sim stall {self.counters.stalls}: no answer, t={expected_usec * 1e-6:.3f}"
                self.status(mavlink2.MAV_SEVERITY_WARNING, text)
                print(f"sim_bridge: {text}", file=sys.stderr, flush=True)
                if now - first_sent_s >= FCU_LOST_S:
                    self.fcu_lost = (
                        f"the FCU stopped answering, no answer for {now - first_sent_s:.1f} s"
                        f" at t={expected_usec * 1e-6:.3f} s"
                    )
                    return None
                frame = self._sensor_frame(obs)  # packed again: a repeat has its own seq
                self.link.send_bytes(frame)
                deadline = now + timeout_s
        return None

    def _pace(self, target_s: float, stop: Callable[[], bool]) -> None:
        """Serve messages until the wall clock reaches ``target_s`` (speed-factor pacing)."""
        now = time.perf_counter()
        if now > target_s:
            self.counters.late_steps += 1
            return
        while now < target_s and not stop():
            self._heartbeat_if_due(now)
            ready, _, _ = select.select([self.link], [], [], min(target_s - now, _POLL_S))
            if ready:
                for msg in self.link.receive():
                    if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                        self.counters.stale_answers += 1
                    else:
                        self._handle(msg)
            now = time.perf_counter()

    def real_time_factor(self) -> float:
        """Simulated over wall time from the FCU's connection to the last step."""
        wall = self._last_step_wall_s - self._wall0_s
        return self.core.step * self.core.dt_s / wall if wall > 0 else math.nan

    def flight_real_time_factor(self) -> tuple[float, float] | None:
        """(simulated seconds, real-time factor) from lift-off to the last step, if flown."""
        liftoff = self.core.liftoff_step
        if liftoff is None or self._liftoff_wall_s is None:
            return None
        sim_s = (self.core.step - liftoff - 1) * self.core.dt_s
        wall = self._last_step_wall_s - self._liftoff_wall_s
        return (sim_s, sim_s / wall if wall > 0 else math.nan)
