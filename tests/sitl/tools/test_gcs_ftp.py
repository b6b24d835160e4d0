"""The ground station's FTP client (gcs.ftp_client): gust-profile upload, listing, read-back.

Two kinds of peer, both over real UDP on loopback:

* a fake vehicle (pymavlink ``udpout``) that heartbeats as autopilot component 1 and answers
  FTP as component 25 from the simulator's own :class:`FtpServer` on a temporary folder, losing
  the replies a test chooses and sending decoy replies that the client must ignore;
* one real SITL at speed 1 (the vehicle stays on the ground), shared by the module. Its last
  test stops it and reads the run's log: ``/sim/env/gust`` is the wind the simulator applied
  and ``/log`` its STATUSTEXTs, the evidence that a refused profile changed nothing.
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from fake_vehicle import FakeVehicle
from pymavlink import mavftp
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import Sitl, free_udp_ports, running_sitl

from gcs.ftp_client import (
    APPLIED_WAIT_S,
    MAX_PROFILE_BYTES,
    MAX_RETRIES,
    REPLY_TIMEOUT_S,
    DirEntry,
    FtpClient,
    FtpError,
    gust_remote_path,
    list_directory,
    read_file,
    upload,
    upload_gust_profile,
)
from gcs.link import GcsLink
from logs.reader import decode_json, open_log
from sim_bridge.wire.ftp_server import MAX_DATA_LEN, FtpPayload, FtpServer, NakCode, Opcode

STEADY_EAST = {
    "format": "mars-gust-profile",
    "version": 1,
    "frame": "ENU",
    # long enough for three WriteFile chunks, so offsets beyond the first are exercised
    "description": "steady east wind of 3 m/s for the FTP upload test; " + "calm otherwise. " * 20,
    "mean_wind": [{"t": 0, "v": [3.0, 0.0, 0.0]}],
}
GOOD = json.dumps(STEADY_EAST, indent=1).encode()
BAD = b'{"format": "mars-gust-profile", "version": 1, "mean_wind": "windy"}'
# every wait below is on loopback; these bound a failure, they are not expected durations
PYMAVLINK_TIMEOUT_S = 20.0  # process_ftp_reply must exceed its 3.7 s idle detection
GIVE_UP_S = (MAX_RETRIES + 1) * REPLY_TIMEOUT_S  # 11 sends x 0.5 s = 5.5 s


def test_good_profile_is_larger_than_two_chunks() -> None:
    assert 2 * MAX_DATA_LEN < len(GOOD) <= 3 * MAX_DATA_LEN


# ---- pure checks -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("..", "not a file name"),
        ("", "not a file name"),
        ("a\\b.json", "path separator"),
        ("a/b.json", "path separator"),
        ("x\0.json", "NUL"),
        ("wind.csv", "does not end in .json"),
    ],
)
def test_gust_names_that_are_not_plain_json_file_names_are_refused(name: str, problem: str) -> None:
    with pytest.raises(FtpError, match=problem):
        gust_remote_path(name)


def test_a_plain_name_goes_into_the_gust_folder() -> None:
    assert gust_remote_path("east.json") == "/gust/east.json"


# ---- a fake vehicle over real UDP --------------------------------------------------------------

DropRule = Callable[[FtpPayload], bool]


def never_drop(_request: FtpPayload) -> bool:
    return False


class FakeFtpVehicle(FakeVehicle):
    """Vehicle 1 at ``udpout`` to the link: autopilot heartbeats, FTP from component 25."""

    wanted = frozenset({"FILE_TRANSFER_PROTOCOL"})
    heartbeat_period_s = 0.25

    def __init__(
        self, port: int, root: Path, drop: DropRule = never_drop, answer: bool = True
    ) -> None:
        super().__init__(port)
        self.root = root
        self.drop = drop
        self.answer = answer
        self.requests: list[FtpPayload] = []
        self.dropped = 0
        self.server = FtpServer(self.root)
        self.sim = mavlink2.MAVLink(self.conn, srcSystem=1, srcComponent=25)

    def handle(self, msg: mavlink2.MAVLink_message) -> None:
        if (msg.target_system, msg.target_component) == (1, 25):
            self._serve(msg)

    def _serve(self, msg: mavlink2.MAVLink_message) -> None:
        request = FtpPayload.decode(msg.payload)
        self.requests.append(request)
        requester = (msg.get_srcSystem(), msg.get_srcComponent())
        reply = FtpPayload.decode(self.server.handle_payload(msg.payload, requester))
        if not self.answer:
            return
        if self.drop(request):
            self.dropped += 1
            return
        # decoys first, each a NAK Fail the client would report if it took it for the reply
        fail = FtpPayload(reply.seq_number, 0, Opcode.NAK, 1, request.opcode, 0, 0, b"\x01")
        stale = FtpPayload(request.seq_number, 0, Opcode.NAK, 1, request.opcode, 0, 0, b"\x01")
        other_op = FtpPayload(reply.seq_number, 0, Opcode.NAK, 1, Opcode.NONE, 0, 0, b"\x01")
        self.conn.mav.file_transfer_protocol_send(0, *requester, fail.encode())  # component 1
        self.sim.file_transfer_protocol_send(0, *requester, stale.encode())  # an old seq
        self.sim.file_transfer_protocol_send(0, *requester, other_op.encode())  # other opcode
        self.sim.file_transfer_protocol_send(0, requester[0], 191, fail.encode())  # another GCS
        self.sim.file_transfer_protocol_send(0, *requester, reply.encode())


def drop_first_reply_to(*keys: tuple[int, int]) -> DropRule:
    """Loses the first reply to each (opcode, offset) request listed."""
    pending = set(keys)

    def drop(request: FtpPayload) -> bool:
        key = (request.opcode, request.offset)
        if key in pending:
            pending.discard(key)
            return True
        return False

    return drop


@pytest.fixture
def fake_link() -> Iterator[GcsLink]:
    (port,) = free_udp_ports(1)
    with GcsLink(f"udpin:127.0.0.1:{port}") as link:
        yield link


def test_lost_replies_are_recovered_by_resending_the_same_request(
    fake_link: GcsLink, tmp_path: Path
) -> None:
    # given a peer that loses the first reply to CreateFile and to the second WriteFile
    drop = drop_first_reply_to((Opcode.CREATE_FILE, 0), (Opcode.WRITE_FILE, MAX_DATA_LEN))
    with FakeFtpVehicle(int(fake_link.url.rsplit(":", 1)[1]), tmp_path, drop=drop) as peer:
        fake_link.wait_vehicle(5.0)
        # when the profile is uploaded
        result = upload(fake_link, GOOD, "/gust/east.json")
    # then both losses cost one retry each, and the file is intact
    assert peer.dropped == 2
    assert result.retries == 2
    assert result.chunks == 3
    assert (tmp_path / "east.json").read_bytes() == GOOD
    # the resends carried the same sequence numbers: the server answered them from its cache
    assert peer.server.counters().repeated_requests == 2
    seqs = [r.seq_number for r in peer.requests]
    assert len(seqs) == len(set(seqs)) + 2
    # the fake peer has no on_written hook, so no STATUSTEXT confirms anything
    assert result.status_text is None
    # two timeouts of 0.5 s, the wait for a confirmation that this peer never sends, and
    # loopback round trips of well under a second in all
    floor_s = 2 * REPLY_TIMEOUT_S + APPLIED_WAIT_S
    assert floor_s <= result.duration_s < floor_s + 1.0, result.duration_s


def test_a_peer_that_never_answers_fails_in_bounded_time_with_the_retry_count(
    fake_link: GcsLink, tmp_path: Path
) -> None:
    with FakeFtpVehicle(int(fake_link.url.rsplit(":", 1)[1]), tmp_path, answer=False) as peer:
        fake_link.wait_vehicle(5.0)
        client = FtpClient(fake_link)
        start_s = time.monotonic()
        with pytest.raises(FtpError) as failure:
            client.upload(GOOD, "/gust/east.json")
        elapsed_s = time.monotonic() - start_s
    sentence = str(failure.value)
    assert "CreateFile /gust/east.json at offset 0" in sentence
    assert f"after {MAX_RETRIES} retries" in sentence
    assert client.retries == MAX_RETRIES
    assert len(peer.requests) == MAX_RETRIES + 1
    assert GIVE_UP_S - 0.1 <= elapsed_s < GIVE_UP_S + 1.5, elapsed_s


# ---- against a real SITL -----------------------------------------------------------------------


@dataclass
class Run:
    sitl: Sitl
    link: GcsLink


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    log_dir = tmp_path_factory.mktemp("ftp_log")
    with running_sitl(speed="1", log_dir=log_dir) as sitl:
        link = GcsLink(f"udpin:127.0.0.1:{sitl.ports.gcs_remote}")
        try:
            link.wait_vehicle(10.0)
            # the FCU routes to component 25 once it has heard the simulator
            link.wait("HEARTBEAT", timeout_s=5.0, what="the simulator", from_component=25)
            yield Run(sitl, link)
        finally:
            link.close()


@pytest.fixture(scope="module")
def good_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("profiles") / "east.json"
    path.write_bytes(GOOD)
    return path


def test_a_valid_profile_is_applied_listed_and_read_back(
    run: Run, good_file: Path, tmp_path: Path
) -> None:
    progress: list[tuple[int, int]] = []
    result = upload_gust_profile(run.link, good_file, progress=lambda *p: progress.append(p))
    assert result.status_text == "gust profile east.json applied"
    assert result.applied and result.remote_path == "/gust/east.json"
    assert progress[0] == (0, len(GOOD)) and progress[-1] == (len(GOOD), len(GOOD))
    entries = list_directory(run.link, "/gust")
    assert DirEntry("east.json", len(GOOD), is_dir=False) in entries
    assert "active.json" in {e.name for e in entries}  # the profile the run started with
    assert read_file(run.link, "/gust/east.json") == GOOD

    # acceptance: pymavlink's MAVFTP lists and reads back the uploaded profile (it consumes
    # the connection's messages while it waits, so it comes after the checks that need them)
    ftp = mavftp.MAVFTP(run.link.conn, target_system=run.link.target[0], target_component=25)
    listed = pymavlink_list(ftp, "/gust")
    assert listed.get("east.json") == len(GOOD), listed
    back = tmp_path / "back.json"
    assert pymavlink_get(ftp, "/gust/east.json", back) == GOOD


# pymavlink re-sends neither a ListDirectory nor an OpenFileRO whose reply is lost: it reports
# the truncated listing or the failure. On a loaded 2-core machine we saw a request forwarded
# to the simulator go unanswered (about 3 in 20 in one run, none in most), so the acceptance
# check allows pymavlink the retries it does not make itself.
PYMAVLINK_ATTEMPTS = 3


def pymavlink_list(ftp: mavftp.MAVFTP, folder: str) -> dict[str, int]:
    listed: dict[str, int] = {}
    for _ in range(PYMAVLINK_ATTEMPTS):
        if ftp.cmd_list([folder]).error_code == 0:
            listed = {entry.name: entry.size_b for entry in ftp.list_result}
            if "east.json" in listed:
                break
    return listed


def pymavlink_get(ftp: mavftp.MAVFTP, remote: str, local: Path) -> bytes | None:
    for _ in range(PYMAVLINK_ATTEMPTS):
        ftp.cmd_get([remote, str(local)])
        if ftp.process_ftp_reply("OpenFileRO", timeout=PYMAVLINK_TIMEOUT_S).error_code == 0:
            return local.read_bytes()
    return None


def test_an_invalid_profile_is_refused_with_the_simulators_reason(run: Run) -> None:
    # upload() sends raw bytes: the local check of upload_gust_profile is bypassed
    with pytest.raises(FtpError) as refusal:
        upload(run.link, BAD, "/gust/bad.json")
    assert refusal.value.nak == NakCode.FAIL
    assert "gusts refused: gust profile bad.json: mean_wind" in str(refusal.value)


@pytest.mark.parametrize("template", ["../../etc/{}", "/gust/../../{}", "/gust/../{}"])
def test_paths_out_of_the_gust_folder_are_refused(run: Run, template: str) -> None:
    name = f"escape-{uuid.uuid4().hex}.json"
    with pytest.raises(FtpError, match="FileProtected: the path leaves the gust folder"):
        upload(run.link, GOOD, template.format(name))
    # the simulator's gust folder is a mkdtemp() folder in /tmp: its parents are / and /tmp
    for folder in (Path("/"), Path("/etc"), Path("/tmp")):
        assert not (folder / name).exists()
    assert name not in {e.name for e in list_directory(run.link, "/gust")}


def test_an_invalid_local_profile_is_refused_before_anything_is_sent(
    run: Run, tmp_path: Path
) -> None:
    bad = tmp_path / "bad_local.json"
    bad.write_bytes(BAD)
    with pytest.raises(FtpError, match=r"bad_local.json: mean_wind: must be a list.*nothing"):
        upload_gust_profile(run.link, bad)
    huge = tmp_path / "huge.json"
    huge.write_bytes(b" " * (MAX_PROFILE_BYTES + 1))  # one byte over what the simulator keeps
    with pytest.raises(FtpError, match="-byte limit; nothing was sent"):
        upload_gust_profile(run.link, huge)
    with pytest.raises(FtpError, match="cannot be read"):
        upload_gust_profile(run.link, tmp_path / "missing.json")
    names = {e.name for e in list_directory(run.link, "/gust")}
    assert not names & {"bad_local.json", "huge.json", "missing.json"}


def test_the_run_log_shows_the_valid_profile_still_blowing(run: Run, good_file: Path) -> None:
    """Last in the module: stops the shared SITL to read its log."""
    # given the valid profile applied, then an invalid one and an escape attempt refused
    assert upload_gust_profile(run.link, good_file).applied
    with pytest.raises(FtpError, match="gusts refused"):
        upload(run.link, BAD, "/gust/bad.json")
    with pytest.raises(FtpError, match="FileProtected"):
        upload(run.link, BAD, "/gust/../../bad.json")
    time.sleep(0.5)  # a few logged steps after the last refusal
    run.link.close()
    assert run.sitl.stop() == 0, run.sitl.errors[-5:]
    log = open_log(run.sitl.log_path)
    winds: list[list[float]] = []
    texts: list[str] = []
    for message in log.iter_messages(["/sim/env/gust", "/log"]):
        record = decode_json(message.data)
        if message.topic == "/log":
            texts.append(record["message"])
        else:
            winds.append(record["wind_raw_enu_mps"])
    assert winds[0] == [0.0, 0.0, 0.0]  # the run starts calm
    assert winds[-1] == [3.0, 0.0, 0.0]  # the refused uploads left the valid profile blowing
    assert any("gust profile east.json applied" in t for t in texts), texts
    assert not any("bad" in t and "applied" in t for t in texts), texts
    assert any(t.startswith("gusts refused: gust profile bad.json") for t in texts), texts
