"""MAVLink FTP server core: upload, listing, read-back, sequence rules and path confinement."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest
from pymavlink.mavftp_op import FTP_OP

from sim_bridge.wire.ftp_server import (
    MAX_DATA_LEN,
    PAYLOAD_LEN,
    FtpPayload,
    FtpServer,
    NakCode,
    Opcode,
)

GCS = (255, 190)


class Client:
    """Issues requests with increasing sequence numbers and checks the reply rules."""

    def __init__(self, server: FtpServer, requester: tuple[int, int] = GCS) -> None:
        self.server = server
        self.requester = requester
        self.seq = 0
        self.last: FtpPayload | None = None

    def send(
        self,
        opcode: int,
        *,
        session: int = 0,
        offset: int = 0,
        data: bytes = b"",
        size: int | None = None,
    ) -> FtpPayload:
        self.seq += 1
        request = FtpPayload(self.seq, session, opcode, len(data), 0, 0, offset, data)
        if size is not None:  # a ReadFile asks for ``size`` bytes while carrying no data
            request = FtpPayload.decode(_with_size(request.encode(), size))
        self.last = request
        wire = self.server.handle_payload(request.encode(), self.requester)
        assert len(wire) == PAYLOAD_LEN
        reply = FtpPayload.decode(wire)
        assert reply.seq_number == self.seq + 1
        assert reply.req_opcode == opcode
        assert reply.offset == offset
        return reply

    def resend(self) -> FtpPayload:
        assert self.last is not None
        return FtpPayload.decode(self.server.handle_payload(self.last.encode(), self.requester))


def _with_size(payload: list[int], size: int) -> list[int]:
    payload = list(payload)
    payload[4] = size
    return payload


def nak_code(reply: FtpPayload) -> NakCode:
    assert reply.opcode == Opcode.NAK, f"expected a NAK, got opcode {reply.opcode}"
    return NakCode(reply.data[0])


def upload(client: Client, path: str, content: bytes, chunk: int = MAX_DATA_LEN) -> FtpPayload:
    reply = client.send(Opcode.CREATE_FILE, data=path.encode())
    assert reply.opcode == Opcode.ACK, reply
    session = reply.session
    for offset in range(0, len(content), chunk):
        ack = client.send(
            Opcode.WRITE_FILE, session=session, offset=offset, data=content[offset : offset + chunk]
        )
        assert ack.opcode == Opcode.ACK, ack
    return client.send(Opcode.TERMINATE_SESSION, session=session)


@pytest.fixture
def root(tmp_path: Path) -> Path:
    folder = tmp_path / "gust"
    folder.mkdir()
    return folder


@pytest.fixture
def written() -> list[tuple[Path, bytes]]:
    return []


@pytest.fixture
def server(root: Path, written: list[tuple[Path, bytes]]) -> FtpServer:
    def accept(path: Path, data: bytes) -> str | None:
        written.append((path, data))
        return None

    return FtpServer(root, on_written=accept)


CONTENT = bytes(range(256)) * 2 + b"tail-of-profile"  # 527 bytes: 239 + 239 + 49


def test_codec_round_trip_and_pymavlink_layout() -> None:
    given = FtpPayload(65535, 3, Opcode.WRITE_FILE, 5, 0, 1, 0xDEADBEEF, b"hello")
    wire = given.encode()
    assert len(wire) == PAYLOAD_LEN
    assert FtpPayload.decode(wire) == given
    theirs = FTP_OP(65535, 3, Opcode.WRITE_FILE, 5, 0, 1, 0xDEADBEEF, bytearray(b"hello")).pack()
    assert bytes(wire[: len(theirs)]) == bytes(theirs)


@pytest.mark.parametrize(
    "payload",
    [
        _with_size(FtpPayload(1, 0, 7).encode(), MAX_DATA_LEN + 1),
        bytes(FtpPayload(1, 0, 7).encode()[:20])[:4] + bytes([16]) + bytes(15),  # 16 > 8 present
        b"\x01\x00",
    ],
)
def test_malformed_payload_raises_value_error(payload: bytes | list[int]) -> None:
    with pytest.raises(ValueError):
        FtpPayload.decode(payload)


def test_malformed_payload_is_answered_with_invalid_data_size(server: FtpServer) -> None:
    wire = _with_size(FtpPayload(41, 0, Opcode.WRITE_FILE).encode(), 250)
    reply = FtpPayload.decode(server.handle_payload(wire, GCS))
    assert reply.seq_number == 42
    assert nak_code(reply) == NakCode.INVALID_DATA_SIZE
    assert server.counters().malformed_requests == 1


def test_upload_writes_exact_bytes_and_reports_once(
    server: FtpServer, root: Path, written: list[tuple[Path, bytes]]
) -> None:
    client = Client(server)
    reply = upload(client, "/gust/profile.json", CONTENT)
    assert reply.opcode == Opcode.ACK
    assert (root / "profile.json").read_bytes() == CONTENT
    assert written == [((root / "profile.json"), CONTENT)]
    assert server.counters().files_accepted == 1


def test_repeated_write_returns_cached_reply_and_is_idempotent(
    server: FtpServer, root: Path, written: list[tuple[Path, bytes]]
) -> None:
    client = Client(server)
    session = client.send(Opcode.CREATE_FILE, data=b"x.json").session
    first = client.send(Opcode.WRITE_FILE, session=session, offset=0, data=b"abcdef")
    again = client.resend()
    assert again == first
    assert server.counters().repeated_requests == 1
    # An older block resent with its original sequence number (pymavlink) rewrites the same bytes.
    client.send(Opcode.WRITE_FILE, session=session, offset=6, data=b"ghi")
    client.send(Opcode.WRITE_FILE, session=session, offset=0, data=b"abcdef")
    client.send(Opcode.TERMINATE_SESSION, session=session)
    assert client.resend().opcode == Opcode.ACK  # repeated terminate: cached, not re-run
    assert (root / "x.json").read_bytes() == b"abcdefghi"
    assert written == [(root / "x.json", b"abcdefghi")]


def test_list_directory_shows_size_and_pages_to_eof(server: FtpServer, root: Path) -> None:
    client = Client(server)
    upload(client, "/gust/profile.json", CONTENT)
    (root / "sub").mkdir()
    for i in range(20):
        (root / f"extra_{i:02d}_with_a_long_name.json").write_bytes(b"x" * i)
    entries: list[bytes] = []
    offset = 0
    while True:
        reply = client.send(Opcode.LIST_DIRECTORY, offset=offset, data=b"/gust")
        if reply.opcode == Opcode.NAK:
            assert nak_code(reply) == NakCode.EOF
            break
        page = [e for e in reply.data.split(b"\0") if e]
        assert page, "a non-EOF page must hold at least one entry"
        entries += page
        offset += len(page)
    assert len(entries) == 22
    assert f"Fprofile.json\t{len(CONTENT)}".encode() in entries
    assert b"Dsub" in entries
    assert b"Fextra_07_with_a_long_name.json\t7" in entries


def test_open_and_read_back_exactly(server: FtpServer) -> None:
    client = Client(server)
    upload(client, "profile.json", CONTENT)
    opened = client.send(Opcode.OPEN_FILE_RO, data=b"/gust/profile.json")
    assert opened.opcode == Opcode.ACK
    assert struct.unpack("<I", opened.data) == (len(CONTENT),)
    received = b""
    while True:
        reply = client.send(
            Opcode.READ_FILE, session=opened.session, offset=len(received), size=MAX_DATA_LEN
        )
        if reply.opcode == Opcode.NAK:
            assert nak_code(reply) == NakCode.EOF
            break
        received += reply.data
    assert received == CONTENT
    crc = client.send(Opcode.CALC_FILE_CRC32, data=b"profile.json")
    assert struct.unpack("<I", crc.data) == (zlib.crc32(CONTENT),)
    assert client.send(Opcode.TERMINATE_SESSION, session=opened.session).opcode == Opcode.ACK
    assert (
        nak_code(client.send(Opcode.READ_FILE, session=opened.session)) == NakCode.INVALID_SESSION
    )


def test_remove_file(server: FtpServer, root: Path) -> None:
    client = Client(server)
    upload(client, "old.json", b"{}")
    assert client.send(Opcode.REMOVE_FILE, data=b"/gust/old.json").opcode == Opcode.ACK
    assert not (root / "old.json").exists()
    assert nak_code(client.send(Opcode.REMOVE_FILE, data=b"old.json")) == NakCode.FILE_NOT_FOUND


@pytest.mark.parametrize(
    ("path", "expected"),
    [
        (b"../../etc/x", NakCode.FILE_PROTECTED),
        (b"/gust/../../x", NakCode.FILE_PROTECTED),
        (b"../x", NakCode.FILE_PROTECTED),
        (b"a\0b", NakCode.FILE_PROTECTED),
        (b"\xff\xfe", NakCode.FILE_PROTECTED),
        (b"/etc/passwd", NakCode.FILE_NOT_FOUND),  # taken as <root>/etc/passwd, which has no parent
        (b"link/escaped.json", NakCode.FILE_PROTECTED),
    ],
)
def test_path_tricks_are_refused_and_nothing_escapes(
    server: FtpServer, root: Path, path: bytes, expected: NakCode
) -> None:
    outside = root.parent
    (root / "link").symlink_to(outside, target_is_directory=True)
    before = sorted(p.name for p in outside.iterdir())
    client = Client(server)
    reply = client.send(Opcode.CREATE_FILE, data=path)
    assert nak_code(reply) == expected
    if expected == NakCode.FILE_PROTECTED:
        assert server.counters().refused_paths == 1
    assert sorted(p.name for p in outside.iterdir()) == before
    for op in (Opcode.OPEN_FILE_RO, Opcode.REMOVE_FILE, Opcode.LIST_DIRECTORY):
        assert client.send(op, data=path).opcode == Opcode.NAK


def test_unknown_opcode_is_nakked(server: FtpServer) -> None:
    reply = Client(server).send(99)
    assert nak_code(reply) == NakCode.UNKNOWN_COMMAND
    assert server.counters().naks == 1


def test_too_large_file_is_refused_with_a_counter(
    root: Path, written: list[tuple[Path, bytes]]
) -> None:
    server = FtpServer(root, on_written=lambda p, d: written.append((p, d)), max_file_bytes=300)
    client = Client(server)
    session = client.send(Opcode.CREATE_FILE, data=b"big.json").session
    assert client.send(Opcode.WRITE_FILE, session=session, data=b"a" * 239).opcode == Opcode.ACK
    reply = client.send(Opcode.WRITE_FILE, session=session, offset=239, data=b"b" * 239)
    assert nak_code(reply) == NakCode.FAIL
    assert server.counters().oversize_refusals == 1
    assert "300-byte file limit" in (server.last_refusal or "")
    # the upload is staged: nothing of it reached the folder, nothing was applied
    assert not (root / "big.json").exists()
    assert written == []


def test_refused_profile_nak_on_terminate(root: Path) -> None:
    server = FtpServer(root, on_written=lambda path, data: "mean wind above the limit")
    reply = upload(Client(server), "bad.json", b"{}")
    assert nak_code(reply) == NakCode.FAIL
    assert server.counters().files_refused == 1
    assert server.last_refusal == "bad.json: mean wind above the limit"


def test_a_refused_upload_leaves_the_older_file_of_that_name(root: Path) -> None:
    old = b'{"old": true}'
    (root / "p.json").write_bytes(old)
    server = FtpServer(root, on_written=lambda path, data: "not a profile")
    assert nak_code(upload(Client(server), "p.json", b"junk")) == NakCode.FAIL
    assert (root / "p.json").read_bytes() == old
    assert sorted(p.name for p in root.iterdir()) == ["p.json"]  # no staging file left


def test_the_file_appears_only_when_its_upload_is_closed_and_accepted(root: Path) -> None:
    seen_on_disk: list[bool] = []
    server = FtpServer(
        root, on_written=lambda path, data: seen_on_disk.append(path.exists()) or None
    )
    client = Client(server)
    session = client.send(Opcode.CREATE_FILE, data=b"new.json").session
    client.send(Opcode.WRITE_FILE, session=session, data=b"{}")
    assert not (root / "new.json").exists()
    assert client.send(Opcode.TERMINATE_SESSION, session=session).opcode == Opcode.ACK
    assert seen_on_disk == [False]  # validated before it replaces anything
    assert (root / "new.json").read_bytes() == b"{}"


def test_a_retry_is_replayed_but_a_restarted_client_is_answered_afresh(root: Path) -> None:
    server = FtpServer(root)
    listing = FtpPayload(1, 0, Opcode.LIST_DIRECTORY, 1, 0, 0, 0, b"/")
    first = server.handle(listing, GCS, now_s=0.0)
    assert nak_code(first) == NakCode.EOF  # the folder is empty
    (root / "a.json").write_bytes(b"{}")
    server.handle(FtpPayload(2, 0, Opcode.NONE, 0, 0, 0, 0, b""), GCS, now_s=1.0)
    # a late copy of an older request, within the window of its first answer: replayed
    assert server.handle(listing, GCS, now_s=1.5) == first
    assert server.counters().repeated_requests == 1
    # long after, the same seq and bytes come from a new client that started again at 1
    fresh = server.handle(listing, GCS, now_s=40.0)
    assert fresh.opcode == Opcode.ACK and b"a.json" in fresh.data
    # and that client's retry of its last request is replayed however late it comes
    assert server.handle(listing, GCS, now_s=100.0) == fresh
    assert server.counters().repeated_requests == 2


def test_sessions_run_out_and_reset_frees_them(
    server: FtpServer, written: list[tuple[Path, bytes]]
) -> None:
    client = Client(server)
    ids = [client.send(Opcode.CREATE_FILE, data=f"f{i}".encode()).session for i in range(4)]
    assert ids == [0, 1, 2, 3]
    assert nak_code(client.send(Opcode.CREATE_FILE, data=b"f4")) == NakCode.NO_SESSIONS_AVAILABLE
    assert client.send(Opcode.RESET_SESSIONS).opcode == Opcode.ACK
    # uploads the client abandoned are dropped, never applied (pymavlink resets at start)
    assert written == []
    assert server.counters().uploads_discarded == 4
    assert not any(server.root.iterdir())
    assert client.send(Opcode.CREATE_FILE, data=b"f4").session == 0
    assert nak_code(client.send(Opcode.WRITE_FILE, session=7, data=b"x")) == NakCode.INVALID_SESSION


def test_burst_read_answers_one_packet_per_request(server: FtpServer) -> None:
    client = Client(server)
    upload(client, "profile.json", CONTENT)
    session = client.send(Opcode.OPEN_FILE_RO, data=b"profile.json").session
    received = b""
    while True:
        reply = client.send(Opcode.BURST_READ_FILE, session=session, offset=len(received), size=80)
        if reply.opcode == Opcode.NAK:
            assert nak_code(reply) == NakCode.EOF
            break
        assert reply.burst_complete == 1
        assert len(reply.data) <= 80
        received += reply.data
    assert received == CONTENT
