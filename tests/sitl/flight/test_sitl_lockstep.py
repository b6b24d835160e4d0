"""Lockstep, determinism and process lifecycle of the SITL, with real processes on loopback.

* The simulator alone against a minimal FCU written here with pymavlink: it integrates only
  after the answer of the same ``time_usec``, and a missing answer is a counted, reported stall
  with the step's sensors sent again, never a step with an invented command.
* The FCU alone against a simulator that is frozen (SIGSTOP): the loss is reported CRITICAL
  and the landed vehicle is disarmed.
* ``mars-sitl run``: SIGTERM stops both children; a dying child ends the run with one
  sentence. (Same seed, same flight: tests/sitl/flight/test_sitl_logging.py compares two runs'
  --truth-csv and logs, tests/sitl/flight/test_determinism.py against recorded flights.)
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time

from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import (
    START_TIMEOUT_S,
    GroundStation,
    SitlPorts,
    free_udp_ports,
    mission_item,
    running_sitl,
    start_sitl,
)

from fcu.fcu_params import FcuParams
from fcu.mission.flight_modes import FlightMode, decode
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.wire import hil_codec
from sitl.launcher import Child, start_child, stop_child, wait_ready


def start_module(module: str, *args: str) -> Child:
    """Start ``python -m module`` the way ``mars-sitl run`` does, once it has printed ready."""
    child = start_child(module, module, args)
    wait_ready(child, START_TIMEOUT_S)
    return child


def stop(child: Child) -> str:
    """Stop the child (also when frozen) and return everything it printed."""
    child.process.send_signal(signal.SIGCONT)
    stop_child(child)
    child.drain()  # the output pumps read to the end
    return "\n".join(child.lines)


class MiniFcu:
    """A bare HIL client: answers HIL_SENSOR with HIL_ACTUATOR_CONTROLS of the same time."""

    def __init__(self, sim_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.sim = ("127.0.0.1", sim_port)
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.sock.sendto(
            mavlink2.MAVLink_heartbeat_message(3, 0, 0, 0, 3, 3).pack(self.mav), self.sim
        )

    def receive(self, timeout_s: float) -> list[mavlink2.MAVLink_message]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            return [m for m in self.mav.parse_buffer(data) or () if m.get_type() != "BAD_DATA"]
        return []

    def next_sensor(self, timeout_s: float) -> mavlink2.MAVLink_message:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for msg in self.receive(deadline - time.monotonic()):
                if msg.get_type() == "HIL_SENSOR":
                    return msg
        raise AssertionError(f"no HIL_SENSOR within {timeout_s:g} s")

    def answer(self, time_usec: int, commands: ActuatorCommands) -> None:
        fields = hil_codec.actuator_controls_fields(commands, time_usec, True)
        self.sock.sendto(
            mavlink2.MAVLink_hil_actuator_controls_message(**fields).pack(self.mav), self.sim
        )


def test_simulator_waits_for_the_answer_and_reports_stalls() -> None:
    (port,) = free_udp_ports(1)
    sim = start_module("sim_bridge", f"--port={port}", "--speed=max")
    fcu = MiniFcu(port)
    try:
        stamps = []
        for _ in range(20):  # answer 20 steps: time advances one step per answer
            sensor = fcu.next_sensor(2.0)
            stamps.append(sensor.time_usec)
            fcu.answer(sensor.time_usec, ActuatorCommands.idle())
        assert stamps == [2500 * k for k in range(20)], stamps  # 400 Hz, exact microseconds
        # stop answering: the same step comes again after SIM_STALL_MS (1 s) with a STATUSTEXT,
        # and time does not move on
        t0 = time.monotonic()
        seen: list[mavlink2.MAVLink_message] = []
        while time.monotonic() - t0 < 2.6:
            seen.extend(fcu.receive(0.1))
        resent = [m.time_usec for m in seen if m.get_type() == "HIL_SENSOR"]
        texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
        next_usec = 2500 * 20
        # 2.6 s of silence with a 1 s stall timeout: the first send and two re-sends
        assert resent == [next_usec] * 3, resent
        assert len(texts) == 2 and all("stall" in t for t in texts), texts
        # answering again lets time continue from exactly where it stopped
        fcu.answer(next_usec, ActuatorCommands.idle())
        assert fcu.next_sensor(2.0).time_usec == next_usec + 2500
    finally:
        out = stop(sim)
    assert "2 stalls" in out, out


def test_fcu_reports_simulator_loss_and_disarms_on_the_ground() -> None:
    ports = SitlPorts.free()
    sim = start_module("sim_bridge", f"--port={ports.sim}", "--speed=1")
    fcu = start_module(
        "fcu",
        f"--sim-port={ports.sim}",
        f"--gcs-bind-port={ports.gcs_bind}",
        f"--api-bind-port={ports.api_bind}",
        f"--gcs-port={ports.gcs_remote}",
        f"--api-port={ports.api_remote}",
    )

    class Ports:  # what GroundStation needs of a Sitl
        pass

    handle = Ports()
    handle.ports, handle.sysid = ports, 1  # type: ignore[attr-defined]
    gcs = GroundStation(handle)  # type: ignore[arg-type]
    try:
        gcs.wait_heartbeat()
        # as QGroundControl and MAVSDK: arm once the pre-arm health bit says the simulator's
        # data has come (the FCU's first heartbeat can come before the first step)
        gcs.wait_armable()
        assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        sim.process.send_signal(signal.SIGSTOP)
        frozen_at = time.monotonic()
        hb = gcs.wait(
            "HEARTBEAT",
            lambda m: m.system_status == mavlink2.MAV_STATE_CRITICAL,
            timeout_s=5.0,
            what="system_status CRITICAL",
        )
        gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout_s=5.0, what="disarm")
        silent_s = time.monotonic() - frozen_at
        # not before FS_SIM_TIMEOUT of wall clock (the FCU must not declare the loss early)
        assert silent_s >= FcuParams().sim_timeout_s, silent_s
        gcs.wait_statustext("simulator data lost")
        assert hb.get_srcComponent() == 1
        # arming is refused while the simulator is silent, with the reason
        ack = gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1, when_armable=False)
        assert ack.result == mavlink2.MAV_RESULT_DENIED
        gcs.wait_statustext("arm refused")
    finally:
        gcs.close()
        stop(fcu)
        stop(sim)


def test_sigterm_stops_both_processes() -> None:
    sitl = start_sitl(speed="1")
    code = sitl.stop()
    assert code == 0, sitl.errors
    time.sleep(0.5)
    leftover = subprocess.run(
        ["pgrep", "-f", f"--port={sitl.ports.sim}"], capture_output=True, text=True
    )
    assert leftover.stdout.strip() == "", f"children left running: {leftover.stdout}"


def test_a_dying_child_ends_the_run_with_one_sentence() -> None:
    sitl = start_sitl(speed="1")
    try:
        found = subprocess.run(
            ["pgrep", "-f", f"sim_bridge.*--port={sitl.ports.sim}"],
            capture_output=True,
            text=True,
        )
        pids = [int(p) for p in found.stdout.split()]
        assert pids, "simulator child not found"
        os.kill(pids[0], signal.SIGKILL)
        code = sitl.process.wait(15)
    finally:
        sitl.stop()
    assert code != 0
    time.sleep(0.2)
    assert any("the simulator died" in line for line in sitl.errors), sitl.errors
    assert not any("Traceback" in line for line in sitl.errors)


def test_no_gcs_loss_failsafe_without_a_gcs_ever_seen() -> None:
    """Without any GCS heartbeat ever, the GCS-loss failsafe never fires (PX4: link first)."""
    with running_sitl(speed="max") as sitl:
        gcs = GroundStation(sitl)
        gcs.heartbeats = False
        gcs.wait_heartbeat()
        mission = [mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 2.0)]
        assert gcs.upload_mission(mission) == mavlink2.MAV_MISSION_ACCEPTED
        assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 0).result == 0
        end = time.monotonic() + 1.0  # keep reading: a full socket buffer would drop the ACK
        while time.monotonic() < end:
            gcs.receive(0.1)
        assert gcs.set_mode(4, 3).result == 0
        end = time.monotonic() + 7.0  # beyond FS_GCS_TIMEOUT (5 s) of wall time
        while time.monotonic() < end:
            gcs.receive(0.1)
        hb = gcs.wait_heartbeat()
        assert decode(hb.custom_mode) is FlightMode.HOLD
        assert not any("GCS link lost" in t for t in gcs.statustexts)
        gcs.close()


def test_children_stop_when_the_launcher_is_killed() -> None:
    """A SIGKILLed ``mars-sitl run`` cannot stop its children; they notice and stop."""
    sitl = start_sitl(speed="max")
    pattern = f"--sim-port={sitl.ports.sim}|--port={sitl.ports.sim}"
    try:
        os.kill(sitl.process.pid, signal.SIGKILL)
        sitl.process.wait(10)
        deadline = time.monotonic() + 5.0  # they poll their parent at least every 0.2 s
        left = "?"
        while time.monotonic() < deadline:
            found = subprocess.run(["pgrep", "-f", "--", pattern], capture_output=True, text=True)
            left = found.stdout.strip()
            if not left:
                break
            time.sleep(0.1)
        assert not left, f"children still running after 5 s: {left}"
    finally:
        subprocess.run(["pkill", "-f", "--", pattern], capture_output=True)
