"""Unit reproductions of what the hostile-input test (tests/hostile/test_hostile_input.py) found.

Each test replays the input that crashed a handler or went uncounted, against the real
component on real loopback sockets where it has one.
"""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu import commander as cmd
from fcu.commander import ArmCheck, Commander, CommandRequest
from fcu.fcu_node import FcuLinks, FcuNode
from fcu.fcu_params import FcuParams
from fcu.mission.nav_params import NavParams
from fcu.mission.navigator import Navigator
from fcu.mission.protocol import MissionServer
from fcu.telemetry.messages import build_sys_status, comm_drop_rate_cpct
from fcu.telemetry.streams import StreamScheduler
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import VehicleState
from sim_bridge.environment.gust_profile import steady_wind_profile
from sim_bridge.hil_server import SIM_COMPONENT_ID, HilServer, RejectionCounts
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SimParams
from sim_bridge.wire.ftp_server import FtpPayload, FtpServer, Opcode
from sim_bridge.wire.link import UdpLink, bind_udp
from sim_bridge.wire.param_server import ParameterServer
from sim_bridge.wire.statustext import STATUSTEXT_CHARS

LTP = LocalTangentPlane()


def _link(name: str = "gcs") -> UdpLink:
    sock = bind_udp("127.0.0.1", 0, name)
    return UdpLink(name, sock, remote=None, source_system=1, source_component=1)


def _deliver(link: UdpLink, data: bytes) -> list[mavlink2.MAVLink_message]:
    """Send ``data`` as one datagram to ``link`` and return what it received (bounded)."""
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        before = link.counters.rx_datagrams
        sender.sendto(data, ("127.0.0.1", link.local_port))
        received: list[mavlink2.MAVLink_message] = []
        deadline = time.monotonic() + 2.0
        while link.counters.rx_datagrams == before and time.monotonic() < deadline:
            received += link.receive()
            time.sleep(0.001)
        assert link.counters.rx_datagrams == before + 1, "the datagram did not arrive in 2 s"
        return received
    finally:
        sender.close()


def _heartbeat_frame() -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=200, srcComponent=190)
    return bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav))


# ---- UdpLink: every refused datagram is counted ------------------------------------------------


def test_an_empty_datagram_is_counted_as_bad() -> None:
    link = _link()
    try:
        assert _deliver(link, b"") == []
        assert link.counters.rx_bad == 1, link.counters
    finally:
        link.close()


@pytest.mark.parametrize("bit", [59, 60, 65, 72, 79])
def test_a_flipped_msgid_bit_is_counted_and_not_delivered(bit: int) -> None:
    """Given a HEARTBEAT whose msgid bit was flipped (an id the dialect lacks: no CRC_EXTRA,
    so pymavlink cannot check the CRC and returns MAVLink_unknown), then the link counts it
    as bad and delivers nothing (before: delivered, logged and forwarded as UNKNOWN_<id>)."""
    frame = bytearray(_heartbeat_frame())
    frame[bit // 8] ^= 1 << (bit % 8)
    link = _link()
    try:
        assert _deliver(link, bytes(frame)) == []
        assert link.counters.rx_bad == 1, link.counters
        assert link.counters.rx_messages == 0
        assert _deliver(link, _heartbeat_frame())[0].get_type() == "HEARTBEAT"  # still parses
    finally:
        link.close()


def test_a_bad_datagram_is_counted_once() -> None:
    """A truncated frame: one datagram, one count (the partial-frame drop), not two."""
    link = _link()
    try:
        _deliver(link, _heartbeat_frame()[:7])
        assert link.counters.rx_bad == 1, link.counters
        assert link.counters.rejected == 1
    finally:
        link.close()


# ---- Commander: REQUEST_MESSAGE(MESSAGE_INTERVAL) of an id that is not a uint16 ----------------


def _commander() -> Commander:
    missions = MissionServer()
    return Commander(
        Navigator(NavParams(), LTP),
        missions,
        StreamScheduler(),
        LTP,
        lambda: ArmCheck(nav_ok=True, sim_ok=True),
    )


@pytest.mark.parametrize("about", [math.nan, math.inf, -5.0, 70_000.0, 1e30, 2.5])
def test_request_message_interval_of_an_impossible_id_is_denied(about: float) -> None:
    """Before: ACCEPTED, then MESSAGE_INTERVAL(message_id=about) failed to pack (uint16):
    struct.error, a traceback on the FCU's stderr and an ACK after the fact."""
    outcome = _commander().handle(
        0.0,
        VehicleState.hover((0.0, 0.0, 0.0)),
        CommandRequest(mavlink2.MAV_CMD_REQUEST_MESSAGE, (244.0, about, 0, 0, 0, 0, 0)),
    )
    assert outcome.result == cmd.DENIED, outcome
    assert outcome.send == ()


def test_request_message_interval_of_a_real_id_is_answered() -> None:
    outcome = _commander().handle(
        0.0,
        VehicleState.hover((0.0, 0.0, 0.0)),
        CommandRequest(mavlink2.MAV_CMD_REQUEST_MESSAGE, (244.0, 30.0, 0, 0, 0, 0, 0)),
    )
    assert outcome.result == cmd.ACCEPTED
    assert [s.param for s in outcome.send] == [30.0]


# ---- SYS_STATUS: errors_comm and drop_rate_comm -----------------------------------------------


@pytest.mark.parametrize(
    ("errors", "received", "cpct"),
    [(0, 0, 0), (0, 100, 0), (1, 3, 2500), (5, 0, 10_000), (1, 9_999, 1), (1, 39_999, 0)],
)
def test_drop_rate_is_refused_over_all_frames_in_centi_percent(
    errors: int, received: int, cpct: int
) -> None:
    assert comm_drop_rate_cpct(errors, received) == cpct


def test_fcu_sys_status_counts_refused_ground_frames() -> None:
    """Given garbage on the GCS link and a good frame on the API link of a real FcuNode,
    then its SYS_STATUS reports errors_comm 2 and drop_rate_comm 2/3."""
    links = FcuLinks(_link("hil"), _link("gcs"), _link("api"))
    try:
        node = FcuNode(
            links,
            system_id=1,
            rate_hz=400.0,
            fcu_params=FcuParams(),
            ltp=LTP,
        )
        _deliver(links.gcs, b"\xfd\x09garbage")
        _deliver(links.gcs, b"")
        _deliver(links.api, _heartbeat_frame())
        _deliver(links.hil, b"hil garbage is not a ground-link error")
        name, fields = build_sys_status(node.snapshot())
        assert name == "SYS_STATUS"
        assert fields["errors_comm"] == 2, fields
        assert fields["drop_rate_comm"] == 6667, fields
        mavlink2.MAVLink_sys_status_message(**fields).pack(mavlink2.MAVLink(None))
    finally:
        for link in links.all():
            link.close()


def test_sys_status_errors_comm_saturates_at_uint16() -> None:
    links = FcuLinks(_link("hil"), _link("gcs"), _link("api"))
    try:
        node = FcuNode(links, system_id=1, rate_hz=400.0, fcu_params=FcuParams(), ltp=LTP)
        links.gcs.counters.rx_bad = 70_000
        _, fields = build_sys_status(node.snapshot())
        assert fields["errors_comm"] == 0xFFFF
        assert fields["drop_rate_comm"] == 10_000
    finally:
        for link in links.all():
            link.close()


# ---- the simulator's summary of what it refused -----------------------------------------------


def test_rejection_summary_fits_one_statustext_each() -> None:
    big = RejectionCounts(999_999, 999_999, 999_999, 999_999, 999_999)
    for text in big.texts():
        assert len(text.encode()) <= STATUSTEXT_CHARS, text


def test_sim_reports_its_rejections_once_and_when_they_grow(tmp_path: Path) -> None:
    """A real HilServer whose link counted foreign datagrams says so by STATUSTEXT (at the
    first change at once, then at most every REJECTION_REPORT_PERIOD_S)."""
    sim_link = UdpLink(
        "hil",
        bind_udp("127.0.0.1", 0, "sim"),
        remote=None,
        source_system=1,
        source_component=SIM_COMPONENT_ID,
    )
    fcu = _link("fcu")
    try:
        params = SimParams()
        core = SimCore(
            VehicleParams(),
            params,
            steady_wind_profile(0.0, 0.0, 0.0),
            400.0,
            np.random.default_rng(0),
        )
        server = HilServer(
            core,
            sim_link,
            ParameterServer([params]),
            LTP,
            speed=None,
            system_id=1,
        )
        server.ftp = FtpServer(tmp_path)
        sim_link.lock_to(("127.0.0.1", fcu.local_port))

        def texts_after(now_s: float) -> list[str]:
            server._heartbeat_if_due(now_s)
            deadline = time.monotonic() + 1.0
            got: list[str] = []
            while time.monotonic() < deadline:
                got += [m.text for m in fcu.receive() if m.get_type() == "STATUSTEXT"]
                time.sleep(0.01)
            return got

        # a listing past its end is a NAK (EOF) of every normal transfer: nothing to report
        eof = FtpPayload(1, 0, Opcode.LIST_DIRECTORY, 1, offset=5, data=b"/")
        assert server.ftp.handle(eof).opcode == Opcode.NAK
        assert texts_after(90.0) == [], "a normal FTP EOF was reported as a rejection"
        sim_link.counters.rx_foreign = 12
        first = texts_after(100.0)
        assert "sim rejected: 12 foreign, 0 bad" in first, first
        sim_link.counters.rx_foreign = 13
        assert texts_after(101.0) == [], "reported again within the period"
        assert "sim rejected: 13 foreign, 0 bad" in texts_after(106.0)
        assert texts_after(112.0) == [], "reported although nothing changed"
    finally:
        sim_link.close()
        fcu.close()
