"""Faults of a running SITL, with real processes on loopback: a child killed, the GCS lost, a
second run on the same ports.

* The simulator SIGKILLed in flight: the FCU says CRITICAL (STATUSTEXT and HEARTBEAT) within
  1 s of wall time, stays armed in its mode (it can neither land nor fall without a plant), and
  its MCAP log is finished (summary written, the CRITICAL sentence on ``/log``).
* The FCU SIGKILLed in flight: the simulator reports its stall and stops by itself with one
  sentence and exit code 3; ``mars-sitl run`` exits non-zero naming the FCU. An FCU that hangs
  (port open, no answer) is given up after ``FCU_LOST_S`` (in-process, with that lowered).
* GCS loss: the timing and the switch to RTL are asserted by
  ``test_sitl_e2e.py::test_gcs_loss_triggers_rtl_after_timeout``, no failsafe without a GCS
  ever seen by ``test_sitl_lockstep.py::test_no_gcs_loss_failsafe_without_a_gcs_ever_seen``;
  here only what they leave out: the failsafe RTL really brings the vehicle home and lands it.
* A second ``mars-sitl run`` on the same ports: one sentence naming the port, non-zero, no
  traceback; the first run keeps its heartbeat, its lockstep and its command service.

The children of ``mars-sitl run`` are found from the launcher's process tree
(``/proc/<pid>/task/*/children``), so the kills hit the real run and the launcher's reaction
is tested too; only the simulator's exit code needs the children started by hand (with the
command lines ``launch_plan`` builds), since the launcher reaps them.

Timing: each run starts in ~2-3 s (two Python processes importing numpy); flights are at
``--speed max`` since the faults are detected on the wall clock, independent of sim speed.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import (
    START_TIMEOUT_S,
    GroundStation,
    Sitl,
    SitlPorts,
    children_of,
    mars_sitl_command,
    mission_item,
    running_sitl,
)
from test_sitl_e2e import ACCEPT_RADIUS_M, armed, in_mode, wait_altitude, wait_disarmed

from fcu.mission.flight_modes import FlightMode, decode
from logs import topics
from logs.foxglove_schemas import log_level_from_mav_severity
from logs.reader import open_log
from sim_bridge import hil_server
from sim_bridge.app import EXIT_FCU_LOST
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sim_bridge.hil_server import SIM_COMPONENT_ID, HilServer
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SimParams
from sim_bridge.wire.link import UdpLink, bind_udp
from sim_bridge.wire.param_server import ParameterServer
from sitl.cli import build_parser, launch_plan
from sitl.launcher import SURVIVOR_GRACE_S, Child, start_child, stop_child, wait_ready

CRITICAL_WITHIN_S = 1.0  # the issue: the FCU reports a dead simulator within a second
SIM_EXIT_WITHIN_S = 5.0  # SIM_STALL_MS (1 s) to the first stall, then the closed port at once
LAUNCHER_EXIT_WITHIN_S = SURVIVOR_GRACE_S + 10.0  # grace, then stopping the survivor (its log)
REFUSAL_WITHIN_S = 15.0  # "a few seconds": one Python start plus a bind, on a loaded machine
LOITER_UP_M = 2.0


def take_off_and_loiter(gcs: GroundStation, east_m: float = 0.0) -> None:
    """A mission that takes off, flies ``east_m`` east and loiters there for 120 s."""
    mission = [
        mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, LOITER_UP_M),
        mission_item(1, mavlink2.MAV_CMD_NAV_LOITER_TIME, east_m, 0.0, LOITER_UP_M, param1=120.0),
    ]
    assert gcs.upload_mission(mission) == mavlink2.MAV_MISSION_ACCEPTED
    ack = gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 1)
    if ack.result != mavlink2.MAV_RESULT_ACCEPTED:
        end = time.monotonic() + 1.0  # the refusal's STATUSTEXT follows the ACK
        while time.monotonic() < end:
            gcs.receive(0.05)
        raise AssertionError(f"MISSION_START result {ack.result}: {gcs.statustexts[-5:]}")
    wait_altitude(gcs, LOITER_UP_M, 0.2, timeout_s=30.0)
    if east_m:
        gcs.wait(
            "LOCAL_POSITION_NED",
            lambda m: abs(m.y - east_m) < ACCEPT_RADIUS_M and math.hypot(m.vx, m.vy) < 0.2,
            timeout_s=30.0,
            what=f"loitering {east_m} m east",
        )


def wait_exit(process: subprocess.Popen[str], timeout_s: float, what: str) -> float:
    """Seconds until ``process`` exits, failing with the limit."""
    start = time.monotonic()
    try:
        process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{what} still running after {timeout_s:g} s") from None
    return time.monotonic() - start


def wait_line(lines: list[str], fragment: str, timeout_s: float) -> str:
    """A line with ``fragment`` that a pump thread has appended or appends in time."""
    deadline = time.monotonic() + timeout_s
    while True:
        for line in lines:
            if fragment in line:
                return line
        if time.monotonic() >= deadline:
            raise AssertionError(f"no line with {fragment!r} within {timeout_s:g} s: {lines[-8:]}")
        time.sleep(0.02)


# ---- the simulator dies -----------------------------------------------------------------------


def test_simulator_killed_in_flight_is_critical_within_1s_and_the_log_is_complete(
    tmp_path: Path,
) -> None:
    with running_sitl(log_dir=tmp_path) as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        take_off_and_loiter(gcs)
        mode_before = decode(gcs.wait_heartbeat().custom_mode)
        heard: list[tuple[float, mavlink2.MAVLink_message]] = []
        gcs.listeners.append(lambda m: heard.append((time.monotonic(), m)))

        os.kill(children_of(sitl.process.pid)["sim_bridge"], signal.SIGKILL)
        killed_at = time.monotonic()

        def first(predicate) -> float | None:
            return next((t - killed_at for t, m in heard if predicate(m)), None)

        def critical_text(m: mavlink2.MAVLink_message) -> bool:
            return (
                m.get_type() == "STATUSTEXT"
                and m.get_srcComponent() == 1
                and m.severity == mavlink2.MAV_SEVERITY_CRITICAL
                and "simulator data lost" in m.text
            )

        def critical_heartbeat(m: mavlink2.MAVLink_message) -> bool:
            return (
                m.get_type() == "HEARTBEAT"
                and m.get_srcComponent() == 1
                and m.system_status == mavlink2.MAV_STATE_CRITICAL
            )

        while time.monotonic() < killed_at + 3.0:
            if first(critical_text) is not None and first(critical_heartbeat) is not None:
                break
            gcs.receive(0.02)
        text_s, heartbeat_s = first(critical_text), first(critical_heartbeat)
        assert text_s is not None and text_s < CRITICAL_WITHIN_S, (
            f"CRITICAL STATUSTEXT {text_s} s after the kill (limit {CRITICAL_WITHIN_S} s);"
            f" texts {gcs.statustexts[-5:]}"
        )
        assert heartbeat_s is not None and heartbeat_s < CRITICAL_WITHIN_S, (
            f"HEARTBEAT CRITICAL {heartbeat_s} s after the kill (limit {CRITICAL_WITHIN_S} s)"
        )
        print(f"sim killed: STATUSTEXT after {text_s:.3f} s, HEARTBEAT after {heartbeat_s:.3f} s")

        # Next: the FCU cannot land without a plant and must not disarm in the air; it stays
        # armed in its mode and keeps heartbeating CRITICAL (1 Hz) until the run is stopped.
        later = gcs.wait("HEARTBEAT", timeout_s=2.5, what="the heartbeat after the CRITICAL one")
        gap_s = time.monotonic() - killed_at - heartbeat_s
        assert 0.5 <= gap_s <= 2.0, f"next heartbeat {gap_s:.3f} s after the CRITICAL one"
        assert later.system_status == mavlink2.MAV_STATE_CRITICAL, later
        assert armed(later), f"disarmed in the air: {later}"
        assert decode(later.custom_mode) is mode_before, (mode_before, decode(later.custom_mode))
        assert not any("disarmed" in t for t in gcs.statustexts), gcs.statustexts[-5:]
        gcs.close()

        # the launcher stops by itself: the survivor's grace, then the FCU finishes its log
        wait_exit(sitl.process, LAUNCHER_EXIT_WITHIN_S, "mars-sitl run")
        exit_after_kill_s = time.monotonic() - killed_at
        assert sitl.process.returncode != 0
        sentence = wait_line(sitl.errors, "mars-sitl:", 2.0)
        assert sentence == "mars-sitl: the simulator died: killed by SIGKILL", sitl.errors[-5:]
        assert not any("Traceback" in line for line in sitl.errors), sitl.errors
        print(f"sim killed: mars-sitl exited {exit_after_kill_s:.3f} s after the kill")

    log = open_log(sitl.log_path)
    assert log.complete, f"{sitl.log_path}: no summary ({log.stop_reason})"
    entries = [json.loads(m.data) for m in log.iter_messages([topics.TOPIC_LOG])]
    lost = [e for e in entries if "simulator data lost" in e["message"]]
    assert lost, f"no 'simulator data lost' on /log: {[e['message'] for e in entries][-8:]}"
    assert lost[0]["level"] == log_level_from_mav_severity(mavlink2.MAV_SEVERITY_CRITICAL), lost


# ---- the FCU dies -----------------------------------------------------------------------------


def test_fcu_killed_in_flight_ends_the_run_with_one_sentence() -> None:
    with running_sitl() as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        take_off_and_loiter(gcs)
        pids = children_of(sitl.process.pid)
        os.kill(pids["fcu"], signal.SIGKILL)
        killed_at = time.monotonic()
        # the simulator's own report: its stall, then its reason to stop (the launcher echoes
        # its stderr); its STATUSTEXT cannot reach a GCS without the FCU
        stall = wait_line(sitl.errors, "sim_bridge: sim stall", SIM_EXIT_WITHIN_S)
        stall_s = time.monotonic() - killed_at
        stopped = wait_line(sitl.errors, "sim_bridge: stopped:", SIM_EXIT_WITHIN_S)
        sim_s = time.monotonic() - killed_at
        wait_exit(sitl.process, LAUNCHER_EXIT_WITHIN_S, "mars-sitl run")
        launcher_s = time.monotonic() - killed_at
        gcs.close()
    assert sitl.process.returncode != 0
    assert "the FCU is gone" in stopped, stopped
    assert sim_s < SIM_EXIT_WITHIN_S, f"the simulator stopped {sim_s:.3f} s after the kill"
    # the simulator ended by itself, before the launcher's grace ran out
    assert launcher_s < sim_s + SURVIVOR_GRACE_S, (launcher_s, sim_s)
    last = wait_line(sitl.errors, "mars-sitl:", 2.0)
    assert last == "mars-sitl: the FCU died: killed by SIGKILL", sitl.errors[-5:]
    assert sitl.errors[-1] == last, f"the launcher's sentence is not the last: {sitl.errors[-4:]}"
    assert not any("Traceback" in line for line in sitl.errors), sitl.errors
    print(
        f"FCU killed: stall line {stall_s:.3f} s, sim stopped {sim_s:.3f} s,"
        f" mars-sitl exited {launcher_s:.3f} s after the kill; {stall!r} / {stopped!r}"
    )


def test_simulator_alone_stops_with_exit_code_3_when_the_fcu_dies() -> None:
    """The same kill with the children started by hand (the command lines of ``launch_plan``),
    so the simulator's own exit code is seen; the launcher above reaps its children."""
    ports = SitlPorts.free()
    args = build_parser().parse_args(
        [
            "run",
            "--speed=max",
            "--no-log",
            f"--sim-port={ports.sim}",
            f"--gcs-bind-port={ports.gcs_bind}",
            f"--api-bind-port={ports.api_bind}",
            f"--gcs-port={ports.gcs_remote}",
            f"--api-port={ports.api_remote}",
        ]
    )
    plan = launch_plan(args)
    started: list[Child] = []
    try:
        sim = start_child("simulator", "sim_bridge", plan.sim_args)
        started.append(sim)
        wait_ready(sim, START_TIMEOUT_S)
        fcu = start_child("FCU", "fcu", plan.fcu_args)
        started.append(fcu)
        wait_ready(fcu, START_TIMEOUT_S)
        gcs = GroundStation(SimpleNamespace(ports=ports, sysid=plan.sysid))  # type: ignore[arg-type]
        gcs.wait_heartbeat()
        take_off_and_loiter(gcs)
        gcs.close()
        fcu.process.kill()
        sim_s = wait_exit(sim.process, SIM_EXIT_WITHIN_S, "the simulator")
        sim.drain()
    finally:
        for child in reversed(started):
            stop_child(child)
    assert sim.process.returncode == EXIT_FCU_LOST, (sim.process.returncode, sim.errors[-4:])
    sentence = sim.errors[-1]
    assert sentence.startswith("sim_bridge: stopped: the FCU is gone"), sim.errors[-4:]
    assert "Traceback" not in "\n".join(sim.errors), sim.errors
    stalls = [line for line in sim.errors if "sim stall" in line]
    assert len(stalls) == 1, f"stall lines: {stalls}"  # stops at the first: the port is closed
    print(f"FCU killed: simulator alone exited {EXIT_FCU_LOST} after {sim_s:.3f} s: {sentence}")


def test_simulator_gives_up_an_fcu_that_hangs(monkeypatch: pytest.MonkeyPatch) -> None:
    """An FCU whose port stays open but that never answers (hung, not dead): the simulator
    stops after FCU_LOST_S of stalls instead of waiting for ever. In-process, with
    FCU_LOST_S lowered from its 10 s so that the first stall (SIM_STALL_MS, 1 s) ends it."""
    monkeypatch.setattr(hil_server, "FCU_LOST_S", 0.5)
    sim_sock = bind_udp("127.0.0.1", 0, "simulator HIL")
    link = UdpLink("hil", sim_sock, remote=None, source_system=1, source_component=SIM_COMPONENT_ID)
    params = SimParams()
    core = SimCore(
        VehicleParams(), params, resolve_gust_profile("calm"), 400.0, np.random.default_rng(0)
    )
    server = HilServer(
        core,
        link,
        ParameterServer([params], guard=core.param_refusal),
        LocalTangentPlane(),
        speed=None,
        system_id=1,
    )
    hung = bind_udp("127.0.0.1", 0, "hung FCU")
    try:
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        hung.sendto(
            mavlink2.MAVLink_heartbeat_message(3, 0, 0, 0, 3, 3).pack(mav),
            ("127.0.0.1", link.local_port),
        )
        start = time.monotonic()
        counters = server.run(lambda: time.monotonic() - start > 10.0)
        stopped_s = time.monotonic() - start
    finally:
        hung.close()
        link.close()
    assert server.fcu_lost is not None, f"still waiting after {stopped_s:.1f} s"
    assert "the FCU stopped answering" in server.fcu_lost, server.fcu_lost
    assert counters.stalls == 1 and counters.steps == 0, counters
    assert 0.9 <= stopped_s < 5.0, f"gave up after {stopped_s:.3f} s (stall 1 s, limit 0.5 s)"


# ---- the GCS is lost --------------------------------------------------------------------------


def test_gcs_loss_failsafe_rtl_flies_home_lands_and_disarms() -> None:
    """What the GCS-loss tests elsewhere leave out (see the module docstring): the default
    FS_GCS_ACTION (RTL) really ends on the ground at home, disarmed."""
    away_m = 5.0
    with running_sitl() as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        timeout_s = 2.0  # the smallest FS_GCS_TIMEOUT; the action is left at its default
        gcs.param_set("FS_GCS_TIMEOUT", timeout_s, mavlink2.MAV_PARAM_TYPE_REAL32)
        take_off_and_loiter(gcs, east_m=away_m)
        away = gcs.latest["LOCAL_POSITION_NED"]
        gcs.heartbeats = False
        silent_since = time.monotonic()
        gcs.wait("HEARTBEAT", in_mode(FlightMode.RTL), timeout_s=10.0, what="failsafe RTL")
        fired_s = time.monotonic() - silent_since
        gcs.wait_statustext("failsafe: GCS link lost")
        wait_disarmed(gcs, timeout_s=60.0)
        home = gcs.wait("LOCAL_POSITION_NED", timeout_s=3.0, what="position after landing")
        landed = gcs.wait("EXTENDED_SYS_STATE", timeout_s=3.0, what="landed state")
        gcs.close()
    distance = math.hypot(home.x, home.y)
    assert distance < ACCEPT_RADIUS_M, (
        f"landed at N {home.x:.4f} E {home.y:.4f} m, {distance:.4f} m from home; it was at"
        f" N {away.x:.3f} E {away.y:.3f} m when the GCS fell silent"
    )
    assert -home.z < 0.05, f"disarmed at {-home.z:.3f} m up"
    assert landed.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND, landed
    print(
        f"GCS lost: RTL after {fired_s:.3f} s of silence, from E {away.y:.3f} m back to"
        f" N {home.x:.4f} E {home.y:.4f} m ({distance:.4f} m from home)"
    )


# ---- a second run on the same ports -----------------------------------------------------------


def second_run(ports: SitlPorts) -> tuple[subprocess.CompletedProcess[str], float]:
    start = time.monotonic()
    done = subprocess.run(
        mars_sitl_command(
            "run",
            "--no-log",
            f"--sim-port={ports.sim}",
            f"--gcs-bind-port={ports.gcs_bind}",
            f"--api-bind-port={ports.api_bind}",
            f"--gcs-port={ports.gcs_remote}",
            f"--api-port={ports.api_remote}",
        ),
        capture_output=True,
        text=True,
        timeout=REFUSAL_WITHIN_S + 30.0,
    )
    return done, time.monotonic() - start


def assert_first_still_serves(first: Sitl, gcs: GroundStation, after: str) -> None:
    assert first.process.poll() is None, f"the first run ended {after}: {first.errors[-4:]}"
    hb = gcs.wait_heartbeat(timeout_s=3.0)
    # its simulator still steps: the FCU would report CRITICAL 0.5 s after a stolen HIL port
    assert hb.system_status != mavlink2.MAV_STATE_CRITICAL, f"{after}: {hb}"
    before = gcs.wait("SYSTEM_TIME", timeout_s=3.0, what="SYSTEM_TIME")
    gcs.wait(
        "SYSTEM_TIME",
        lambda m: m.time_boot_ms > before.time_boot_ms,
        timeout_s=3.0,
        what=f"simulated time moving on {after}",
    )
    ack = gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED, f"{after}: {ack}"


def test_second_run_on_the_same_ports_is_refused_and_the_first_keeps_running() -> None:
    with running_sitl(speed="1") as first:
        gcs = GroundStation(first)
        gcs.wait_heartbeat()
        ports = first.ports
        # every port the same (the case): the simulator's HIL port is the first bound
        # the FCU's ports only (another simulator port): the second FCU is the one refused
        other_sim = SitlPorts(SitlPorts.free().sim, *list(vars(ports).values())[1:])
        for case, tried, port in (
            ("same ports", ports, ports.sim),
            ("same FCU ports", other_sim, ports.gcs_bind),
        ):
            done, elapsed_s = second_run(tried)
            lines = done.stderr.strip().splitlines()
            assert done.returncode != 0, f"{case}: exit {done.returncode}, {lines}"
            assert elapsed_s < REFUSAL_WITHIN_S, f"{case}: refused after {elapsed_s:.1f} s"
            assert "Traceback" not in done.stderr, done.stderr
            assert len(lines) == 1, f"{case}: {lines}"
            assert f"127.0.0.1:{port} is already in use" in lines[0], f"{case}: {lines}"
            print(f"{case}: refused in {elapsed_s:.3f} s: {lines[0]}")
            assert_first_still_serves(first, gcs, f"after the refused second run ({case})")
        gcs.close()


# ---- the attitude failure -------------------------------------------------------------------

# The leg east asks for NAV_ACCEL, 1 m/s^2: 15 deg of pitch at Mars gravity. With FD_FAIL_P
# lowered to 5 deg that is a failure after FD_FAIL_P_TTRI (0.3 s); at the default 60 deg only
# a vehicle rolling over meets it.
FAIL_PITCH_TEST_DEG = 5.0


def test_an_attitude_past_the_failure_detector_disarms_in_the_air() -> None:
    """Given FD_FAIL_P = 5 deg, when the vehicle pitches into a leg, then the FCU says
    "attitude failure: pitch ..." (CRITICAL) and disarms in the air, as ArduPilot's crash
    check does, instead of flying its rotors on."""
    with running_sitl() as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        gcs.param_set("FD_FAIL_P", FAIL_PITCH_TEST_DEG, mavlink2.MAV_PARAM_TYPE_REAL32)
        mission = [
            mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, LOITER_UP_M),
            mission_item(1, mavlink2.MAV_CMD_NAV_LOITER_TIME, 20.0, 0.0, LOITER_UP_M, param1=5.0),
        ]
        assert gcs.upload_mission(mission) == mavlink2.MAV_MISSION_ACCEPTED
        ack = gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 1)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED, gcs.statustexts[-5:]
        wait_altitude(gcs, LOITER_UP_M, 0.2, timeout_s=30.0)
        text = gcs.wait_statustext("attitude failure: pitch", timeout_s=30.0)
        where = gcs.latest["LOCAL_POSITION_NED"]  # the last one sent before the sentence
        wait_disarmed(gcs, timeout_s=5.0)
        gcs.close()
    assert text.endswith(f"> {FAIL_PITCH_TEST_DEG:g}: disarmed"), text
    assert -where.z > 1.0, f"disarmed at {-where.z:.2f} m: not in the air"
    print(f"{text!r} at {-where.z:.2f} m up, {where.y:.2f} m east")
