"""A MAVLink FTP server over one folder (pure core, no I/O beyond that folder).

The simulator serves its gust-profile folder through this class so that MAVSDK, pymavlink
``mavftp`` and MAVProxy can upload a profile (``CreateFile`` -> ``WriteFile`` x N ->
``TerminateSession``). The process's MAVLink module unpacks FILE_TRANSFER_PROTOCOL, passes the
251-byte payload and the requester's (sysid, compid) here, and sends the returned payload back
addressed to that requester (MAVProxy drops FTP replies addressed to anyone else).

Wire rules (mavlink-protocol.md §4.1-4.2):

* the reply's ``seq_number`` is the request's plus one (MAVSDK rejects anything else), the reply
  echoes ``req_opcode`` and ``offset`` (pymavlink maps WriteFile ACKs to blocks by offset);
* a client that times out resends with the same sequence number. When a request is identical
  to the last one from the same requester, the cached reply is sent again and the request is not
  executed a second time. WriteFile is idempotent anyway (it writes the same bytes at the same
  offset), because pymavlink resends older in-flight blocks that are not the last request;
* every path is confined to ``root``; anything that would leave it is refused (FileProtected)
  and counted;
* BurstReadFile is answered with one packet per request, marked ``burst_complete`` (pymavlink
  and MAVProxy download with it; they ask again from the next offset). OpenFileRO reads the
  file once, so a download sees the content as it was when it was opened.

An upload is staged in memory. When its session is closed by TerminateSession,
``on_written`` is called with the file's path and bytes; it returns None when it accepts the
file, which is then written to the folder, or a sentence saying why not, answered with NAK
Fail so the uploading client reports an error; a refused file never reaches the folder (an
older file of that name stays as it was). ResetSessions drops unclosed uploads unapplied.
"""

from __future__ import annotations

import collections
import errno as errno_codes
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import IntEnum
from pathlib import Path

PAYLOAD_LEN = 251
HEADER_LEN = 12
MAX_DATA_LEN = PAYLOAD_LEN - HEADER_LEN  # 239 bytes
MAX_FILE_BYTES = 64 * 1024  # a file written over FTP; gust profiles are < 1 kB
_HEADER = struct.Struct("<HBBBBBxI")


class Opcode(IntEnum):
    NONE = 0
    TERMINATE_SESSION = 1
    RESET_SESSIONS = 2
    LIST_DIRECTORY = 3
    OPEN_FILE_RO = 4
    READ_FILE = 5
    CREATE_FILE = 6
    WRITE_FILE = 7
    REMOVE_FILE = 8
    CREATE_DIRECTORY = 9
    CALC_FILE_CRC32 = 14
    BURST_READ_FILE = 15
    ACK = 128
    NAK = 129


class NakCode(IntEnum):
    NONE = 0
    FAIL = 1
    FAIL_ERRNO = 2
    INVALID_DATA_SIZE = 3
    INVALID_SESSION = 4
    NO_SESSIONS_AVAILABLE = 5
    EOF = 6
    UNKNOWN_COMMAND = 7
    FILE_EXISTS = 8
    FILE_PROTECTED = 9
    FILE_NOT_FOUND = 10


@dataclass(frozen=True, slots=True)
class FtpPayload:
    """The FILE_TRANSFER_PROTOCOL.payload[251] fields; ``data`` holds exactly ``size`` bytes."""

    seq_number: int
    session: int
    opcode: int
    size: int = 0
    req_opcode: int = 0
    burst_complete: int = 0
    offset: int = 0
    data: bytes = b""

    @classmethod
    def decode(cls, payload: bytes | bytearray | list[int]) -> FtpPayload:
        """Parse a payload; raises ValueError when it is shorter than the header or ``size``
        exceeds 239 or the bytes present."""
        raw = bytes(payload)
        if len(raw) < HEADER_LEN:
            raise ValueError(f"FTP payload of {len(raw)} bytes is shorter than its 12-byte header")
        seq, session, opcode, size, req_opcode, burst, offset = _HEADER.unpack_from(raw)
        if size > MAX_DATA_LEN:
            raise ValueError(f"FTP size {size} exceeds the {MAX_DATA_LEN}-byte data field")
        if HEADER_LEN + size > len(raw):
            raise ValueError(f"FTP size {size} exceeds the {len(raw) - HEADER_LEN} bytes present")
        data = raw[HEADER_LEN : HEADER_LEN + size]
        return cls(seq, session, opcode, size, req_opcode, burst, offset, data)

    def encode(self) -> list[int]:
        """The 251 payload bytes (zero-padded), as pymavlink's uint8[251] field wants them."""
        if len(self.data) > MAX_DATA_LEN or self.size != len(self.data):
            raise ValueError(f"FTP size {self.size} does not match {len(self.data)} data bytes")
        header = _HEADER.pack(
            self.seq_number & 0xFFFF,
            self.session,
            self.opcode,
            self.size,
            self.req_opcode,
            self.burst_complete,
            self.offset & 0xFFFFFFFF,
        )
        return list((header + self.data).ljust(PAYLOAD_LEN, b"\0"))


@dataclass(frozen=True, slots=True)
class FtpCounters:
    """Counted events of an FtpServer (nothing is refused silently)."""

    requests: int
    naks: int
    repeated_requests: int
    malformed_requests: int
    refused_paths: int
    oversize_refusals: int
    files_accepted: int
    files_refused: int
    uploads_discarded: int  # write sessions dropped unclosed by ResetSessions


class _NakError(Exception):
    """A request that is answered with a NAK."""

    def __init__(self, code: NakCode, errno: int = 0) -> None:
        super().__init__(code.name)
        self.code = code
        self.errno = errno


@dataclass(slots=True)
class _Session:
    path: Path
    writable: bool
    content: bytearray = field(default_factory=bytearray)


Requester = tuple[int, int]
WrittenHook = Callable[[Path, bytes], str | None]


_RECENT_REQUESTS = 16  # per requester: more than any client keeps in flight (pymavlink 5)
REPLAY_WINDOW_S = 2.0  # a late copy is a retry in flight: clients resend after 0.5-1 s


class FtpServer:
    """Answers MAVLink FTP requests for the files under ``root``.

    At most ``max_sessions`` sessions are open at once; files written through FTP are limited
    to ``max_file_bytes``. An opening request (CreateFile, OpenFileRO) gets the session id it
    carries when that id is free, else the lowest free id (0-255). Clients that send 0 and use
    the id of the ACK (pymavlink, MAVSDK, gcs.ftp_client) get 0, 1, 2 ... as from PX4; MAVProxy
    1.8.7x picks a random id per transfer and routes replies by it, as ArduPilot's server
    adopts the requested id (it dropped our CreateFile ACK for session 0 when we ignored it).
    """

    def __init__(
        self,
        root: Path,
        *,
        on_written: WrittenHook | None = None,
        max_sessions: int = 4,
        max_file_bytes: int = MAX_FILE_BYTES,
    ) -> None:
        self._root = Path(root).resolve(strict=True)
        self._on_written = on_written
        self._sessions: dict[int, _Session] = {}
        self._max_sessions = max_sessions
        self._max_file_bytes = max_file_bytes
        # The last few requests of each requester and our replies. A client re-sends a request
        # it got no reply to with the same sequence number (§4.1); over a routed UDP link the
        # copy can arrive after the client has moved on, and re-executing it (a late
        # ResetSessions after CreateFile) would break the transfer in progress.
        self._recent: dict[
            Requester, collections.OrderedDict[int, tuple[FtpPayload, FtpPayload, float]]
        ] = {}
        self._requests = 0
        self._naks = 0
        self._repeats = 0
        self._malformed = 0
        self._refused_paths = 0
        self._oversize = 0
        self._accepted = 0
        self._refused_files = 0
        self._discarded = 0
        self.last_refusal: str | None = None

    @property
    def root(self) -> Path:
        return self._root

    def counters(self) -> FtpCounters:
        return FtpCounters(
            requests=self._requests,
            naks=self._naks,
            repeated_requests=self._repeats,
            malformed_requests=self._malformed,
            refused_paths=self._refused_paths,
            oversize_refusals=self._oversize,
            files_accepted=self._accepted,
            files_refused=self._refused_files,
            uploads_discarded=self._discarded,
        )

    # -- entry points --------------------------------------------------------------------------

    def handle_payload(
        self, payload: bytes | list[int], requester: Requester = (0, 0), now_s: float | None = None
    ) -> list[int]:
        """Answer one raw payload; a malformed one is counted and answered NAK InvalidDataSize."""
        try:
            request = FtpPayload.decode(payload)
        except ValueError:
            self._malformed += 1
            self._requests += 1
            raw = bytes(payload).ljust(HEADER_LEN, b"\0")
            seq, session, opcode = struct.unpack_from("<HBB", raw)
            return self._nak(FtpPayload(seq, session, opcode), NakCode.INVALID_DATA_SIZE).encode()
        return self.handle(request, requester, now_s).encode()

    def handle(
        self, request: FtpPayload, requester: Requester = (0, 0), now_s: float | None = None
    ) -> FtpPayload:
        """Answer one request from ``requester`` (sysid, compid) at ``now_s`` (wall seconds).

        A request identical to one of the requester's recent ones is answered from the cache
        without running it again when it repeats the last request (a client's retry) or, for
        older ones, when it is at most :data:`REPLAY_WINDOW_S` old (a late copy over a routed
        link). An older identical request is a new client that restarted its sequence numbers
        (pymavlink starts every MAVFTP at 0) and is executed.
        """
        self._requests += 1
        recent = self._recent.setdefault(requester, collections.OrderedDict())
        seen = recent.get(request.seq_number)
        if seen is not None and seen[0] == request:
            last = next(reversed(recent))
            fresh = now_s is None or now_s - seen[2] <= REPLAY_WINDOW_S
            if last == request.seq_number or fresh:
                self._repeats += 1
                return seen[1]
        try:
            reply = self._execute(request)
        except _NakError as refusal:
            reply = self._nak(request, refusal.code, refusal.errno)
        except OSError as exc:
            reply = self._nak(request, NakCode.FAIL_ERRNO, exc.errno or errno_codes.EIO)
        recent[request.seq_number] = (request, reply, 0.0 if now_s is None else now_s)
        recent.move_to_end(request.seq_number)
        while len(recent) > _RECENT_REQUESTS:
            recent.popitem(last=False)
        return reply

    # -- opcodes -------------------------------------------------------------------------------

    def _execute(self, req: FtpPayload) -> FtpPayload:
        op = req.opcode
        if op == Opcode.NONE:
            return self._ack(req)
        if op == Opcode.TERMINATE_SESSION:
            session = self._session(req)
            del self._sessions[req.session]
            refusal = self._close(session)
            if refusal is not None:
                raise _NakError(NakCode.FAIL)
            return self._ack(req)
        if op == Opcode.RESET_SESSIONS:
            # a client that resets has abandoned its transfers: unclosed uploads are dropped,
            # not applied (pymavlink's MAVFTP resets when it starts)
            self._discarded += sum(1 for session in self._sessions.values() if session.writable)
            self._sessions = {}
            return self._ack(req)
        if op == Opcode.LIST_DIRECTORY:
            return self._list(req)
        if op == Opcode.OPEN_FILE_RO:
            path = self._path(req)
            if not path.is_file():
                raise _NakError(NakCode.FILE_NOT_FOUND)
            content = bytearray(path.read_bytes())
            session_id = self._open(req, _Session(path, writable=False, content=content))
            return self._ack(req, struct.pack("<I", len(content)), session=session_id)
        if op in (Opcode.READ_FILE, Opcode.BURST_READ_FILE):
            # A burst is answered with one packet marked burst_complete; the client asks for
            # the next one (pymavlink and MAVProxy treat a short last packet as EOF).
            session = self._session(req)
            if req.offset >= len(session.content):
                raise _NakError(NakCode.EOF)
            count = min(req.size or MAX_DATA_LEN, MAX_DATA_LEN)
            chunk = bytes(session.content[req.offset : req.offset + count])
            reply = self._ack(req, chunk)
            if op == Opcode.BURST_READ_FILE:
                reply = replace(reply, burst_complete=1)
            return reply
        if op == Opcode.CREATE_FILE:
            path = self._path(req)
            if not path.parent.is_dir():
                raise _NakError(NakCode.FILE_NOT_FOUND)
            if path.is_dir():
                raise _NakError(NakCode.FAIL)
            # the bytes are staged in memory and reach the disk only when the session closes
            # and the file is accepted: a refused upload leaves the folder as it was
            session_id = self._open(req, _Session(path, writable=True))
            return self._ack(req, session=session_id)
        if op == Opcode.WRITE_FILE:
            return self._write(req)
        if op == Opcode.REMOVE_FILE:
            path = self._path(req)
            if not path.is_file():
                raise _NakError(NakCode.FILE_NOT_FOUND)
            path.unlink()
            return self._ack(req)
        if op == Opcode.CREATE_DIRECTORY:
            path = self._path(req)
            if path.exists():
                raise _NakError(NakCode.FILE_EXISTS)
            if not path.parent.is_dir():
                raise _NakError(NakCode.FILE_NOT_FOUND)
            path.mkdir()
            return self._ack(req)
        if op == Opcode.CALC_FILE_CRC32:
            path = self._path(req)
            if not path.is_file():
                raise _NakError(NakCode.FILE_NOT_FOUND)
            return self._ack(req, struct.pack("<I", zlib.crc32(path.read_bytes())))
        raise _NakError(NakCode.UNKNOWN_COMMAND)

    def _list(self, req: FtpPayload) -> FtpPayload:
        path = self._path(req)
        if not path.is_dir():
            raise _NakError(NakCode.FILE_NOT_FOUND)
        entries = sorted(path.iterdir(), key=lambda p: p.name)
        if req.offset >= len(entries):
            raise _NakError(NakCode.EOF)
        data = bytearray()
        for entry in entries[req.offset :]:
            encoded = self._entry(entry)
            if len(data) + len(encoded) > MAX_DATA_LEN:
                break
            data += encoded
        return self._ack(req, bytes(data))

    def _entry(self, entry: Path) -> bytes:
        """One listing entry; symlinks, other file kinds and over-long names are 'S'kipped."""
        name = entry.name.encode("utf-8", errors="replace")
        if entry.is_symlink():
            text = b"S"
        elif entry.is_dir():
            text = b"D" + name
        elif entry.is_file():
            text = b"F" + name + b"\t" + str(entry.stat().st_size).encode()
        else:
            text = b"S"
        if len(text) + 1 > MAX_DATA_LEN:
            text = b"S"
        return text + b"\0"

    def _write(self, req: FtpPayload) -> FtpPayload:
        session = self._session(req)
        if not session.writable:
            raise _NakError(NakCode.INVALID_SESSION)
        end = req.offset + len(req.data)
        if end > self._max_file_bytes:
            self._oversize += 1
            self.last_refusal = (
                f"{session.path.name}: write up to byte {end} exceeds the"
                f" {self._max_file_bytes}-byte file limit"
            )
            raise _NakError(NakCode.FAIL)
        content = session.content
        if end > len(content):
            content.extend(bytes(end - len(content)))
        content[req.offset : end] = req.data
        return self._ack(req, struct.pack("<I", len(req.data)))

    # -- helpers -------------------------------------------------------------------------------

    def _path(self, req: FtpPayload) -> Path:
        """The path named in ``req.data``, resolved under root; FileProtected when it escapes."""
        raw = req.data.rstrip(b"\0")
        try:
            if b"\0" in raw:
                raise ValueError("NUL inside the path")
            text = raw.decode("utf-8")
        except ValueError as exc:
            raise self._refuse_path() from exc
        parts = [part for part in text.split("/") if part not in ("", ".")]
        if text.startswith("/") and parts and parts[0] == "gust":
            parts = parts[1:]  # MAVSDK-style "/gust/<file>" names the served folder
        if any(part == ".." or "\\" in part for part in parts):
            raise self._refuse_path()
        candidate = self._root.joinpath(*parts).resolve()
        if not candidate.is_relative_to(self._root):
            raise self._refuse_path()
        return candidate

    def _refuse_path(self) -> _NakError:
        self._refused_paths += 1
        return _NakError(NakCode.FILE_PROTECTED)

    def _session(self, req: FtpPayload) -> _Session:
        session = self._sessions.get(req.session)
        if session is None:
            raise _NakError(NakCode.INVALID_SESSION)
        return session

    def _open(self, req: FtpPayload, session: _Session) -> int:
        """The id of the newly opened ``session``: the requested one if free (see the class)."""
        if len(self._sessions) >= self._max_sessions:
            raise _NakError(NakCode.NO_SESSIONS_AVAILABLE)
        index = req.session
        if index in self._sessions:
            index = min(set(range(256)) - self._sessions.keys())
        self._sessions[index] = session
        return index

    def _close(self, session: _Session) -> str | None:
        """Hands a written file to ``on_written`` and, when accepted, writes it to disk;
        returns the refusal sentence, if any (the file on disk, if any, is left as it was)."""
        if not session.writable:
            return None
        data = bytes(session.content)
        # written beside the target first: a full disk fails the upload before it is applied
        part = session.path.with_name(f".{session.path.name}.part")
        part.write_bytes(data)
        try:
            refusal = None if self._on_written is None else self._on_written(session.path, data)
        except BaseException:
            part.unlink(missing_ok=True)
            raise
        if refusal is None:
            part.replace(session.path)
            self._accepted += 1
        else:
            part.unlink()
            self._refused_files += 1
            self.last_refusal = f"{session.path.name}: {refusal}"
        return refusal

    @staticmethod
    def _ack(req: FtpPayload, data: bytes = b"", *, session: int | None = None) -> FtpPayload:
        return FtpPayload(
            seq_number=(req.seq_number + 1) & 0xFFFF,
            session=req.session if session is None else session,
            opcode=Opcode.ACK,
            size=len(data),
            req_opcode=req.opcode,
            offset=req.offset,
            data=data,
        )

    def _nak(self, req: FtpPayload, code: NakCode, errno: int = 0) -> FtpPayload:
        self._naks += 1
        data = bytes([code, errno & 0xFF]) if code == NakCode.FAIL_ERRNO else bytes([code])
        return FtpPayload(
            seq_number=(req.seq_number + 1) & 0xFFFF,
            session=req.session,
            opcode=Opcode.NAK,
            size=len(data),
            req_opcode=req.opcode,
            offset=req.offset,
            data=data,
        )
