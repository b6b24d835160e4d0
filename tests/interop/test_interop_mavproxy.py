"""Interoperability: MAVProxy 1.8 and pymavlink's ``mavftp`` against mars-sitl.

One ``mars-sitl run --speed 1`` serves the module (the vehicle stays on the ground). MAVProxy
runs as a real process on the FCU's GCS link (``--master=udpin:127.0.0.1:<gcs port>``, no
console, no map, ``--no-state`` so it writes no logs); our own library checks every step from
the vehicle side on the FCU's API link (only one process can bind the GCS port; the FCU serves
both links). MAVProxy reads its commands from a pipe on stdin, one at a time, and the test waits
for the line MAVProxy prints in answer: ``--cmd`` would run them all at start-up, before the
parameter list that ``param set`` needs has arrived.

What MAVProxy makes of a ``MAV_AUTOPILOT_GENERIC`` coaxial vehicle (mavlink-protocol.md §0 item
3, §2.5, §2.7): modes go through pymavlink's ArduCopter table, so ``mode LAND`` sends
``DO_SET_MODE(1, 9, 0)`` and ``mode <n>`` sends ``(1, n, 0)``, none of which is one of our PX4
modes (POSCTL (3, 0) is refused: no manual input). ``long DO_SET_MODE 1 4 <sub>`` sends the PX4
pair itself and is what works. Parameters are taken as C-cast floats (bytewise is only for
``MAV_AUTOPILOT_PX4``), so an INT32 shows as ``1.4e-45``.

pymavlink ``MAVFTP.cmd_put`` sends its WriteFile requests before the CreateFile ACK has arrived
(``__idle_task`` calls ``__send_more_writes`` as soon as ``write_list`` is set, and
``recv_match`` is non-blocking, so the first empty poll does it), with the session id it
predicts: 0 at first, +1 after every terminated operation. The late ACK is then discarded as
stale and its session never adopted. Against a server that allocates its own id (PX4: 0;
ours before this module: the lowest free slot) every put after the first operation therefore
fails with InvalidSession whenever the writes beat the ACK, however fast the server replies
(reproduced below with a fake peer that answers within milliseconds). MAVProxy 1.8.75's
``ftp put`` waits for the ACK (``write_open``) but routes replies by the random session id it
chose, so it dropped our ACK for session 0 every time. Our server now gives an opening request
the id it asks for when that id is free, as ArduPilot's does, which serves all three clients.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import pytest
from pymavlink import mavftp, mavutil
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import Sitl, free_udp_ports, running_sitl

from fcu.mission.flight_modes import FlightMode, encode
from fcu.mission.items import MissionItem
from fcu.mission.protocol import MissionServer, Partner, SendAck, SendCount, SendItem
from gcs.ftp_client import list_directory, read_file
from gcs.link import GcsLink
from gcs.mission_client import download_mission
from gcs.param_client import get_param
from sim_bridge.wire.ftp_server import FtpPayload, FtpServer, NakCode, Opcode

SIM_COMPONENT_ID = 25
# MAVProxy's modules for what the tests do; the default list adds terrain, rally, fence ...
MAVPROXY_MODULES = "wp,param,ftp,arm,mode,cmdlong,misc"
MAVPROXY_START_TIMEOUT_S = 60.0  # import + heartbeat + its param.pck FTP attempt + the list
REPLY_TIMEOUT_S = 15.0  # one MAVProxy command and its answer, on a loaded 2-core machine
HEARTBEAT_TIMEOUT_S = 10.0
PYMAVLINK_TIMEOUT_S = 20.0  # must exceed MAVFTP's idle detection (3.7 s)
STOP_TIMEOUT_S = 10.0

# QGC WPL 110 as MAVProxy writes it: INDEX 0 is the home line, uploaded as mission item 0
WPL_ROWS = [
    (0, 1, 0, 16, 0.0, 0.0, 0.0, 0.0, 18.4447, 77.4508, 0.0, 1),
    (1, 0, 3, 22, 0.0, 0.0, 0.0, 0.0, 18.4447, 77.4508, 5.0, 1),
    (2, 0, 3, 16, 2.0, 0.5, 0.0, 0.0, 18.44475, 77.45085, 5.0, 1),
    (3, 0, 3, 21, 0.0, 0.0, 0.0, 0.0, 18.44475, 77.45085, 0.0, 1),
]
PROFILE = {
    "format": "mars-gust-profile",
    "version": 1,
    "frame": "ENU",
    "description": "steady east wind for the MAVProxy and pymavlink FTP tests; " + "calm. " * 60,
    "mean_wind": [{"t": 0, "v": [2.0, 0.0, 0.0]}],
}
GOOD = json.dumps(PROFILE, indent=1).encode()


def wpl_text() -> str:
    lines = ["QGC WPL 110"]
    lines += ["\t".join(repr(v) for v in r) for r in WPL_ROWS]
    return "\n".join(lines) + "\n"


# ---- the server fix, without any client ---------------------------------------------------


def test_an_opening_request_gets_the_session_id_it_asks_for_when_free(tmp_path: Path) -> None:
    (tmp_path / "c.json").write_bytes(b"[]")
    server = FtpServer(tmp_path, max_sessions=2)
    seq = iter(range(100))

    def send(opcode: int, session: int, data: bytes = b"", offset: int = 0) -> FtpPayload:
        request = FtpPayload(next(seq), session, opcode, len(data), 0, 0, offset, data)
        return server.handle(request, (255, 230))

    # MAVProxy picks a random id per transfer and routes the replies by it
    created = send(Opcode.CREATE_FILE, 73, b"/gust/a.json")
    assert (created.opcode, created.session) == (Opcode.ACK, 73), created
    assert send(Opcode.WRITE_FILE, 73, b"{}").opcode == Opcode.ACK
    # an id already in use: the lowest free one, as before for clients that send 0
    other = send(Opcode.CREATE_FILE, 73, b"/gust/b.json")
    assert (other.opcode, other.session) == (Opcode.ACK, 0), other
    full = send(Opcode.OPEN_FILE_RO, 200, b"/gust/c.json")
    assert (full.opcode, full.data) == (Opcode.NAK, bytes([NakCode.NO_SESSIONS_AVAILABLE]))
    assert send(Opcode.TERMINATE_SESSION, 73).opcode == Opcode.ACK
    assert (tmp_path / "a.json").read_bytes() == b"{}"
    opened = send(Opcode.OPEN_FILE_RO, 200, b"/gust/a.json")
    assert (opened.opcode, opened.session) == (Opcode.ACK, 200), opened
    assert send(Opcode.READ_FILE, 200, offset=0).data == b"{}"
    assert send(Opcode.READ_FILE, 73).data == bytes([NakCode.INVALID_SESSION])


def test_a_download_never_acknowledged_does_not_lock_out_another_client() -> None:
    """MAVProxy's ``wp list`` sends no MISSION_ACK; the API client must not wait 9 s for it."""
    server = MissionServer()
    mavproxy, api = Partner(255, 230), Partner(255, 190)
    items = [
        MissionItem(
            seq=i,
            frame=6,
            command=16,
            current=int(i == 0),
            x=184_447_000 + 1000 * i,
            y=774_508_000,
            z=5.0,
        )
        for i in range(3)
    ]
    server.on_count(0.0, mavproxy, 3)
    for item in items:
        server.on_item_int(0.1, mavproxy, item)
    assert server.on_request_list(1.0, mavproxy) == (SendCount(mavproxy, 3),)
    server.on_request_int(1.1, mavproxy, 0)
    # part-way through, the other client is still refused
    assert server.on_request_list(1.2, api) == (SendAck(api, mavlink2.MAV_MISSION_DENIED),)
    for seq in (1, 2):
        (sent,) = server.on_request_int(1.3, mavproxy, seq)
        assert isinstance(sent, SendItem) and sent.item.seq == seq
    # every item out, no ACK: the other client reads at once
    assert server.on_request_list(1.4, api) == (SendCount(api, 3),)
    assert server.counters.downloads_unacknowledged == 1
    assert server.counters.denied == 1


# ---- pymavlink's put race, against a fake peer that answers at once ------------------------


@dataclass(frozen=True)
class Served:
    t_s: float  # monotonic time the request arrived
    opcode: int
    session: int
    reply_opcode: int
    reply_session: int


class ServerPicksTheId(FtpServer):
    """The allocation of PX4 (and ours before): the requested session id is ignored."""

    def handle(
        self, request: FtpPayload, requester: tuple[int, int] = (0, 0), now_s: float | None = None
    ) -> FtpPayload:
        if request.opcode in (Opcode.CREATE_FILE, Opcode.OPEN_FILE_RO):
            request = replace(request, session=0)
        return super().handle(request, requester, now_s)


class InstantFtpPeer(threading.Thread):
    """Vehicle 1 at ``udpout``: heartbeats, and FTP from component 25 answered as soon as a
    request arrives, except the CreateFile ACK, held ``create_ack_delay_s`` (a routed link)."""

    def __init__(self, port: int, server: FtpServer, create_ack_delay_s: float) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="common"
        )
        self.sim = mavlink2.MAVLink(self.conn, srcSystem=1, srcComponent=SIM_COMPONENT_ID)
        self.server = server
        self.delay_s = create_ack_delay_s
        self.served: list[Served] = []
        self.create_acks_sent: list[float] = []
        self.stop = threading.Event()
        self.deadline_s = time.monotonic() + 60.0  # never outlives a broken test

    def run(self) -> None:
        held: list[tuple[float, tuple[int, int], list[int]]] = []
        next_beat_s = 0.0
        while not self.stop.is_set() and time.monotonic() < self.deadline_s:
            now = time.monotonic()
            if now >= next_beat_s:
                next_beat_s = now + 0.2
                self.conn.mav.heartbeat_send(mavlink2.MAV_TYPE_COAXIAL, 0, 0, 0, 0)
            msg = self.conn.recv_match(
                type=["FILE_TRANSFER_PROTOCOL"], blocking=True, timeout=0.002
            )
            if msg is not None and (msg.target_system, msg.target_component) == (1, 25):
                requester = (msg.get_srcSystem(), msg.get_srcComponent())
                request = FtpPayload.decode(msg.payload)
                raw = self.server.handle_payload(msg.payload, requester, now)
                reply = FtpPayload.decode(raw)
                self.served.append(
                    Served(now, request.opcode, request.session, reply.opcode, reply.session)
                )
                due = now + (self.delay_s if request.opcode == Opcode.CREATE_FILE else 0.0)
                held.append((due, requester, raw))
            while held and held[0][0] <= time.monotonic():
                _, requester, raw = held.pop(0)
                if FtpPayload.decode(raw).req_opcode == Opcode.CREATE_FILE:
                    self.create_acks_sent.append(time.monotonic())
                self.sim.file_transfer_protocol_send(0, *requester, raw)


def pymavlink_puts(server: FtpServer, local: Path, count: int) -> tuple[list, InstantFtpPeer]:
    (port,) = free_udp_ports(1)
    client = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
    )
    peer = InstantFtpPeer(port, server, create_ack_delay_s=0.3)
    peer.start()
    try:
        assert client.wait_heartbeat(timeout=5.0) is not None, "the fake peer did not heartbeat"
        ftp = mavftp.MAVFTP(client, target_system=1, target_component=SIM_COMPONENT_ID)
        # only shortens the quiet period that ends each put; the race is in its first ms
        ftp.ftp_settings.idle_detection_time = 1.5  # > read_retry_time 1.0
        results = []
        for index in range(count):
            session = ftp.session
            ftp.cmd_put([str(local), f"/gust/put{index}.json"])
            ret = ftp.process_ftp_reply("CreateFile", timeout=PYMAVLINK_TIMEOUT_S)
            results.append((session, ret.error_code))
        return results, peer
    finally:
        peer.stop.set()
        peer.join(5.0)
        client.close()
        peer.conn.close()


def writes_before_create_ack(peer: InstantFtpPeer) -> list[int]:
    """For each CreateFile: how many WriteFile requests arrived before its ACK was sent."""
    creates = [s.t_s for s in peer.served if s.opcode == Opcode.CREATE_FILE]
    return [
        sum(1 for s in peer.served if s.opcode == Opcode.WRITE_FILE and start < s.t_s < ack)
        for start, ack in zip(creates, peer.create_acks_sent)
    ]


def test_pymavlink_put_writes_before_the_create_ack_and_our_server_survives_it(
    tmp_path: Path,
) -> None:
    root = tmp_path / "gust"
    root.mkdir()
    local = tmp_path / "east.json"
    local.write_bytes(GOOD)
    results, peer = pymavlink_puts(FtpServer(root), local, 2)
    early = writes_before_create_ack(peer)
    # pymavlink's race: every put sent its writes before it could have seen the ACK
    assert len(early) == 2 and all(n >= 1 for n in early), (early, peer.served)
    # its predicted ids (0, then 1 after the first put's TerminateSession) were adopted
    assert [r[0] for r in results] == [0, 1], results
    create_sessions = [s.reply_session for s in peer.served if s.opcode == Opcode.CREATE_FILE]
    assert create_sessions == [0, 1], peer.served
    assert [r[1] for r in results] == [mavftp.FtpError.Success] * 2, results
    assert (root / "put0.json").read_bytes() == GOOD
    assert (root / "put1.json").read_bytes() == GOOD


def test_pymavlink_put_fails_against_a_server_that_picks_the_session_id(tmp_path: Path) -> None:
    """The race documented, not papered over: a PX4-style allocation loses the second put."""
    root = tmp_path / "gust"
    root.mkdir()
    local = tmp_path / "east.json"
    local.write_bytes(GOOD)
    results, peer = pymavlink_puts(ServerPicksTheId(root), local, 2)
    assert results[0] == (0, mavftp.FtpError.Success), results
    # the second put wrote to its predicted session 1, the server had opened session 0
    assert results[1] == (1, mavftp.FtpError.InvalidSession), results
    refused = [s for s in peer.served if s.opcode == Opcode.WRITE_FILE and s.session == 1]
    assert refused and all(s.reply_opcode == Opcode.NAK for s in refused), peer.served
    assert not (root / "put1.json").exists()


# ---- MAVProxy on a live SITL ---------------------------------------------------------------


class MavProxy:
    """``mavproxy.py`` as a process: commands on stdin, its stdout collected line by line."""

    def __init__(self, gcs_port: int, cwd: Path) -> None:
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "MAVProxy.mavproxy",
                f"--master=udpin:127.0.0.1:{gcs_port}",
                "--no-state",
                f"--default-modules={MAVPROXY_MODULES}",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            cwd=cwd,
            # unbuffered, else its prints sit in a buffer; HOME in the scratch folder, else it
            # runs the user's own ~/.mavinit.scr and ~/.mavproxy/mavinit.scr inside the test
            env={**os.environ, "PYTHONUNBUFFERED": "1", "HOME": str(cwd)},
        )
        self.lines: list[str] = []
        self.last_mark = 0  # where the output stood when the last command was typed
        self._changed = threading.Condition()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()

    def send(self, command: str) -> int:
        """Type ``command``; returns the output position to wait from."""
        assert self.process.stdin is not None
        with self._changed:
            mark = len(self.lines)
        self.last_mark = mark
        self.process.stdin.write(command + "\n")
        self.process.stdin.flush()
        return mark

    def expect(
        self, pattern: str, *, since: int, what: str, count: int = 1, timeout_s: float
    ) -> list[re.Match[str]]:
        """The first ``count`` output lines after ``since`` that match ``pattern``."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                found = [m for m in map(regex.search, self.lines[since:]) if m]
                if len(found) >= count:
                    return found[:count]
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.process.poll() is not None:
                    break
                self._changed.wait(min(remaining, 0.2))
            seen = self.lines[since:][-15:]
        raise AssertionError(
            f"MAVProxy: {what}: {len(found)} of {count} lines matching {pattern!r} within "
            f"{timeout_s:g} s (exit code {self.process.poll()}); it printed {seen}"
        )

    def run(self, command: str, pattern: str, *, what: str, count: int = 1) -> list[str]:
        """Type ``command`` and wait for its answer; returns the matching lines."""
        mark = self.send(command)
        found = self.expect(
            pattern,
            since=mark,
            what=f"{what} ({command!r})",
            count=count,
            timeout_s=REPLY_TIMEOUT_S,
        )
        return [m.group(0) for m in found]

    def stop(self) -> int:
        """End of input is MAVProxy's exit; terminate it if that does not work."""
        if self.process.poll() is None:
            try:
                assert self.process.stdin is not None
                self.process.stdin.close()
                self.process.wait(STOP_TIMEOUT_S)
            except (OSError, subprocess.TimeoutExpired):
                self.process.terminate()
                try:
                    self.process.wait(STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait(STOP_TIMEOUT_S)
        return self.process.returncode


@dataclass
class Session:
    sitl: Sitl
    mavproxy: MavProxy
    api: GcsLink  # the library on the FCU's API link: the vehicle-side view


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    with running_sitl(speed="1") as sitl:
        api = GcsLink(f"udpin:127.0.0.1:{sitl.ports.api_remote}", target_system=sitl.sysid)
        mavproxy = MavProxy(sitl.ports.gcs_remote, tmp_path_factory.mktemp("mavproxy"))
        try:
            api.wait_vehicle(HEARTBEAT_TIMEOUT_S)
            api.wait_component(SIM_COMPONENT_ID, HEARTBEAT_TIMEOUT_S)
            # MAVProxy first asks component 0 for @PARAM/param.pck by FTP; nothing answers
            # that (see the report), so the parameter list follows its FTP timeout
            mavproxy.expect(
                r"Received (\d+) parameters",
                since=0,
                what="the parameter list at start-up",
                timeout_s=MAVPROXY_START_TIMEOUT_S,
            )
            yield Session(sitl, mavproxy, api)
        finally:
            mavproxy.stop()
            api.close()


def heartbeat(api: GcsLink, ok: object, what: str) -> mavlink2.MAVLink_message:
    return api.wait("HEARTBEAT", ok, timeout_s=HEARTBEAT_TIMEOUT_S, what=what)  # type: ignore[arg-type]


LISTED = re.compile(
    r"(\d+) (\d+) (-?[\d.]+) (-?[\d.]+) (-?[\d.]+) p1=(\S+) p2=(\S+) p3=(\S+) p4=(\S+)"
    r" cur=(\d) auto=(\d)$"
)


def test_mavproxy_loads_a_wpl_mission_and_reads_it_back(session: Session, tmp_path: Path) -> None:
    path = tmp_path / "mission.waypoints"
    path.write_text(wpl_text())
    mp = session.mavproxy
    mp.run(f"wp load {path}", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", what="the upload")
    listed = [
        LISTED.search(line)
        for line in mp.run("wp list", LISTED.pattern, what="the list", count=len(WPL_ROWS))
    ]
    # MAVProxy's read-back, line for line against the file (it prints 10 decimals)
    for row, match in zip(WPL_ROWS, listed):
        assert match is not None
        command, frame, lat, lon, alt = (float(g) for g in match.groups()[:5])
        params = tuple(float(g) for g in match.groups()[5:9])
        assert (command, frame, alt, params) == (row[3], row[2], row[10], row[4:8]), match[0]
        assert abs(lat - row[8]) <= 1.5e-7 and abs(lon - row[9]) <= 1.5e-7, (row, match[0])
        assert (int(match[11]), int(match[10])) == (row[11], row[1]), match[0]
    # the vehicle's copy, downloaded on the API link by our own client
    items = download_mission(session.api)
    assert len(items) == len(WPL_ROWS), items
    for row, item in zip(WPL_ROWS, items):
        assert (item.seq, item.frame, item.command, item.autocontinue) == (
            row[0],
            row[2],
            row[3],
            row[11],
        ), item
        assert (item.param1, item.param2, item.param3, item.param4, item.z) == (
            *row[4:8],
            row[10],
        ), item
        # MAVProxy converts degrees with int(deg * 1e7): a truncation, up to 1 degE7 low
        for got, deg in ((item.x, row[8]), (item.y, row[9])):
            assert 0 <= deg * 1e7 - got < 1.0 + 1e-6, (item, deg)
    assert [item.current for item in items] == [1, 0, 0, 0], items


def test_mavproxy_sets_a_float_and_an_int_parameter(session: Session) -> None:
    mp = session.mavproxy
    before = get_param(session.api, "NAV_TKO_ALT").value
    assert before != 3.5, before
    mp.send("param set NAV_TKO_ALT 3.5")
    # MAVProxy prints nothing on success: the vehicle side shows the set arrived ...
    values = [get_param(session.api, "NAV_TKO_ALT").value]
    deadline = time.monotonic() + REPLY_TIMEOUT_S
    while values[-1] != 3.5 and time.monotonic() < deadline and len(values) < 100:
        time.sleep(0.1)
        values.append(get_param(session.api, "NAV_TKO_ALT").value)
    assert values[-1] == 3.5, f"NAV_TKO_ALT read {len(values)} times: {sorted(set(values))}"
    # ... and MAVProxy's own copy was updated from the FCU's PARAM_VALUE echo
    mp.run("param show NAV_TKO_ALT", r"NAV_TKO_ALT\s+3\.5$", what="the float read back")
    # INT32: MAVProxy sends PARAM_SET(1.0, type REAL32), which the FCU decodes by the type it
    # carries, so it holds 1; but MAVProxy reads the bytewise echo as the float 1.4e-45 and
    # reports a failure: it decodes bytewise only for MAV_AUTOPILOT_PX4 (mavproxy_param.py)
    assert get_param(session.api, "FS_GCS_ACTION").value == 2
    lines = mp.run(
        "param set FS_GCS_ACTION 1",
        r"Failed to set FS_GCS_ACTION to 1 \(invalid returned value 1\.40?1\d*e-45\)",
        what="the INT32 set, seen as a float",
    )
    value = get_param(session.api, "FS_GCS_ACTION").value
    assert value == 1, (value, lines)


def test_mavproxy_switches_mode_arms_and_disarms(session: Session) -> None:
    mp, api = session.mavproxy, session.api
    armed = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    # by name MAVProxy uses ArduCopter numbers (LAND = 9): refused with the FCU's reason
    mp.run("mode LAND", r"DO_SET_MODE: DENIED", what="the ArduCopter-numbered mode")
    mp.expect(
        r"AP: set mode refused: mode 9\.0 unsupported",
        since=mp.last_mark,
        what="the FCU's reason",
        timeout_s=REPLY_TIMEOUT_S,
    )
    # DO_SET_MODE with the PX4 (main, sub) pair works: AUTO.LAND, then AUTO.LOITER (Hold)
    for mode in (FlightMode.LAND, FlightMode.HOLD):
        command = f"long DO_SET_MODE 1 {mode.main_mode} {mode.sub_mode}"
        mp.run(command, r"DO_SET_MODE: ACCEPTED", what=f"the switch to {mode.px4_name}")
        mp.expect(
            rf"Mode\({encode(mode)}\)",
            since=mp.last_mark,
            what="its mode display",
            timeout_s=REPLY_TIMEOUT_S,
        )
        heartbeat(api, lambda m, mode=mode: m.custom_mode == encode(mode), f"{mode.px4_name}")
    assert not heartbeat(api, lambda m: True, "a heartbeat").base_mode & armed
    mp.run("arm throttle", r"COMPONENT_ARM_DISARM: ACCEPTED", what="the arm")
    beat = heartbeat(api, lambda m: m.base_mode & armed, "an armed heartbeat")
    assert beat.custom_mode == encode(FlightMode.HOLD), beat
    mp.run("disarm", r"COMPONENT_ARM_DISARM: ACCEPTED", what="the disarm")
    heartbeat(api, lambda m: not m.base_mode & armed, "a disarmed heartbeat")


def test_mavproxy_ftp_puts_lists_and_gets_a_gust_profile(session: Session, tmp_path: Path) -> None:
    mp = session.mavproxy
    local, back = tmp_path / "mavproxy_east.json", tmp_path / "back.json"
    local.write_bytes(GOOD)
    # MAVProxy's ftp talks to the global target component
    mp.run("set target_component 25", r"change target_component 25", what="the FTP target")
    try:
        mp.run(
            f"ftp put {local} /gust/mavproxy_east.json",
            rf"Sent file of length {len(GOOD)}",
            what="the upload",
        )
        mp.expect(
            r"AP: gust profile mavproxy_east\.json applied",
            since=mp.last_mark,
            what="the simulator's confirmation",
            timeout_s=REPLY_TIMEOUT_S,
        )
        mp.run("ftp list /gust", rf"mavproxy_east\.json\t{len(GOOD)}$", what="the listing")
        mp.run(
            f"ftp get /gust/mavproxy_east.json {back}",
            rf"Wrote {len(GOOD)} bytes",
            what="the download",
        )
    finally:
        mp.run("set target_component 1", r"change target_component 1", what="the target back")
    assert back.read_bytes() == GOOD
    assert read_file(session.api, "/gust/mavproxy_east.json") == GOOD


def test_pymavlink_mavftp_lists_puts_and_gets_on_the_live_sitl(
    session: Session, tmp_path: Path
) -> None:
    """On the API link; MAVFTP consumes the connection's messages while it waits."""
    ftp = mavftp.MAVFTP(
        session.api.conn, target_system=session.sitl.sysid, target_component=SIM_COMPONENT_ID
    )
    listed = ftp.cmd_list(["/gust"])
    names = {entry.name: entry.size_b for entry in ftp.list_result}
    assert listed.error_code == mavftp.FtpError.Success and "active.json" in names, names
    local, back = tmp_path / "pymavlink_east.json", tmp_path / "back.json"
    local.write_bytes(GOOD)
    session_id = ftp.session  # the id it predicts, and our server now grants
    ftp.cmd_put([str(local), "/gust/pymavlink_east.json"])
    put = ftp.process_ftp_reply("CreateFile", timeout=PYMAVLINK_TIMEOUT_S)
    assert put.error_code == mavftp.FtpError.Success, (put.error_code, session_id)
    ftp.cmd_get(["/gust/pymavlink_east.json", str(back)])
    got = ftp.process_ftp_reply("OpenFileRO", timeout=PYMAVLINK_TIMEOUT_S)
    assert got.error_code == mavftp.FtpError.Success, got.error_code
    assert back.read_bytes() == GOOD
    entries = {e.name: e.size_b for e in list_directory(session.api, "/gust")}
    assert entries.get("pymavlink_east.json") == len(GOOD), entries
