"""The ground station's MAVLink FTP client: gust-profile upload to the simulator (§4, §0 item 6).

The simulator (component 25) serves its gust folder as ``/gust`` (``sim_bridge.wire.ftp_server``).
This client is strictly stop-and-wait, as MAVSDK's: one request outstanding; a reply counts
only when it comes from component 25 of the vehicle, is addressed to our own ids, carries the
request's ``seq_number + 1`` and echoes its opcode. Anything else (telemetry, stale or
duplicated replies, replies to another ground station) is ignored. A request that gets no reply
within :data:`REPLY_TIMEOUT_S` is sent again, byte for byte (same sequence number: the server
answers a repeat from its cache instead of executing it twice), at most :data:`MAX_RETRIES`
times. pymavlink's ``mavftp`` put pipelines WriteFile ahead of the CreateFile ACK and drops
that ACK as stale when other traffic interleaves, failing about one upload in three on a
telemetry-rich link; this client does not.

An upload is ``CreateFile`` -> ``WriteFile`` x N (239-byte chunks) -> ``TerminateSession``.
When the session of a ``.json`` file closes the simulator validates and applies it and says so
in a STATUSTEXT ("gust profile NAME applied"); it refuses an invalid one with NAK Fail and
"gusts refused: ...", which :class:`FtpError` quotes.

The payload codec is the server's own (:class:`sim_bridge.wire.ftp_server.FtpPayload`), so both
ends share one layout. Every failure is an :class:`FtpError` whose message is one sentence.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from gcs.link import SIM_COMPONENT_ID, GcsError, GcsLink, Message
from sim_bridge.environment.gust_profile import GustProfileError, parse_gust_profile_json
from sim_bridge.wire.ftp_server import MAX_DATA_LEN, MAX_FILE_BYTES, FtpPayload, NakCode, Opcode

REPLY_TIMEOUT_S = 0.5  # MAVSDK's FTP timeout (its system timeout, §4.3), wall clock
# MAVSDK makes 10 FTP retries (§0 item 5); a request and its reply both get through a link
# losing 30 % each way with 0.7^2 = 0.49, so 11 sends all fail with 0.51^11 = 6e-4 per request.
# 18 sends fail with 0.51^18 = 5.5e-6, and a dead link is declared after 9 s.
MAX_RETRIES = 17
GUST_FOLDER = "/gust"  # how the simulator's FtpServer names its served folder
MAX_PROFILE_BYTES = MAX_FILE_BYTES  # the simulator stores no larger file (profiles are < 1 kB)
APPLIED_WAIT_S = 2.0  # "applied" is sent from the simulator's loop around the close
REFUSAL_WAIT_S = 1.0  # the reason for a refusal is sent with the NAK
CLOSE_RETRIES = 1  # closing a failed transfer's session is best effort

Progress = Callable[[int, int], None]

_NAK_MEANINGS = {
    NakCode.NONE: ("None", "the request failed without a reason"),
    NakCode.FAIL: ("Fail", "the simulator refused the request"),
    NakCode.FAIL_ERRNO: ("FailErrno", "the simulator's file system failed"),
    NakCode.INVALID_DATA_SIZE: ("InvalidDataSize", "the request's size field was refused"),
    NakCode.INVALID_SESSION: ("InvalidSession", "the session is not open (reset meanwhile?)"),
    NakCode.NO_SESSIONS_AVAILABLE: (
        "NoSessionsAvailable",
        "all the simulator's FTP sessions are in use (reset_sessions frees them)",
    ),
    NakCode.EOF: ("EOF", "past the end"),
    NakCode.UNKNOWN_COMMAND: ("UnknownCommand", "the simulator does not implement it"),
    NakCode.FILE_EXISTS: ("FileExists", "it exists already"),
    NakCode.FILE_PROTECTED: ("FileProtected", "the path leaves the gust folder"),
    NakCode.FILE_NOT_FOUND: ("FileNotFound", "no such file or folder"),
}


class FtpError(GcsError):
    """An FTP operation failed; ``nak`` is the server's NAK code when it sent one."""

    def __init__(self, sentence: str, nak: NakCode | None = None) -> None:
        super().__init__(sentence)
        self.nak = nak


@dataclass(frozen=True, slots=True)
class DirEntry:
    """One entry of a remote folder listing (``size_b`` is 0 for folders)."""

    name: str
    size_b: int
    is_dir: bool


@dataclass(frozen=True, slots=True)
class UploadResult:
    """A completed upload. ``status_text`` is the simulator's confirmation ("gust profile NAME
    applied"), None for a file it only stores (not ``.json``) or when none arrived in time
    (a STATUSTEXT is sent once: a lossy link may lose it)."""

    remote_path: str
    size_b: int
    chunks: int
    retries: int
    duration_s: float
    status_text: str | None

    @property
    def applied(self) -> bool:
        """The simulator applied the profile: it ACKs the close of a ``.json`` file only once it
        has validated and applied it (an invalid one gets NAK Fail and no result), so this
        holds even when the confirming STATUSTEXT was lost."""
        return self.remote_path.lower().endswith(".json")

    def summary(self) -> str:
        """One line for the operator."""
        name = PurePosixPath(self.remote_path).name
        what = f"gust profile {name} applied" if self.applied else f"{self.remote_path} stored"
        return f"{what} ({self.size_b} bytes, {self.retries} retries)"


# ---- pure helpers ----------------------------------------------------------------------------


def operation_name(opcode: int) -> str:
    """The spec's name of an opcode (``CreateFile``)."""
    try:
        name = Opcode(opcode).name
    except ValueError:
        return f"opcode {opcode}"
    return "".join(word.capitalize() for word in name.split("_")).replace("Crc32", "CRC32")


def nak_sentence(reply: FtpPayload) -> tuple[NakCode | None, str]:
    """The NAK code of a reply and ``"Name: meaning"`` (``FileProtected: the path leaves...``)."""
    if not reply.data:
        return None, "NAK without an error code"
    try:
        code = NakCode(reply.data[0])
    except ValueError:
        return None, f"NAK with the unknown error code {reply.data[0]}"
    name, meaning = _NAK_MEANINGS[code]
    if code == NakCode.FAIL_ERRNO and len(reply.data) >= 2:
        errno = reply.data[1]
        meaning = f"{os.strerror(errno)} (errno {errno})"
    return code, f"{name}: {meaning}"


def parse_listing(data: bytes) -> tuple[list[DirEntry], int]:
    """The entries of one ListDirectory ACK and how many it counted (skipped ones included,
    since the next request's offset counts them): ``F<name>\\t<size>``, ``D<name>``, ``S``."""
    entries: list[DirEntry] = []
    count = 0
    for raw in data.split(b"\0"):
        if not raw:
            continue
        count += 1
        kind, text = raw[:1], raw[1:].decode("utf-8", errors="replace")
        if kind == b"F":
            name, _, size = text.rpartition("\t")
            entries.append(DirEntry(name, int(size) if size.isdigit() else 0, is_dir=False))
        elif kind == b"D" and text not in (".", ".."):
            entries.append(DirEntry(text, 0, is_dir=True))
    return entries, count


def path_bytes(path: str) -> bytes:
    """A remote path as the request's data; FtpError if it cannot be sent as one."""
    if "\0" in path:
        raise FtpError(f"the remote path {path!r} contains a NUL character")
    encoded = path.encode("utf-8")
    if not encoded or len(encoded) > MAX_DATA_LEN:
        raise FtpError(
            f"the remote path {path!r} is {len(encoded)} bytes; it must be 1 to"
            f" {MAX_DATA_LEN} bytes"
        )
    return encoded


def gust_remote_path(name: str) -> str:
    """``/gust/<name>`` for a profile's base name; FtpError for a name that is not one."""
    if "/" in name or "\\" in name:
        raise FtpError(f"gust profile name {name!r} contains a path separator")
    if "\0" in name:
        raise FtpError(f"gust profile name {name!r} contains a NUL character")
    if name in ("", ".", ".."):
        raise FtpError(f"gust profile name {name!r} is not a file name")
    if not name.lower().endswith(".json"):
        raise FtpError(
            f"gust profile name {name!r} does not end in .json; the simulator applies only"
            " .json files"
        )
    return f"{GUST_FOLDER}/{name}"


def applied_text(remote_path: str) -> str:
    """The STATUSTEXT with which the simulator confirms a profile."""
    return f"gust profile {PurePosixPath(remote_path).name} applied"


# ---- the client ------------------------------------------------------------------------------


class FtpClient:
    """Stop-and-wait MAVLink FTP over a :class:`GcsLink` to (vehicle, ``component``).

    ``retries`` counts every re-send this client made. The first sequence number is random
    unless given: the server answers a request identical to one of its recent ones (same
    requester, sequence and content) from its cache, so a new client must not replay the
    sequence numbers an earlier client of the same ids used.
    """

    def __init__(
        self,
        link: GcsLink,
        *,
        component: int = SIM_COMPONENT_ID,
        reply_timeout_s: float = REPLY_TIMEOUT_S,
        max_retries: int = MAX_RETRIES,
        first_seq: int | None = None,
    ) -> None:
        self.link = link
        self.component = component
        self.reply_timeout_s = reply_timeout_s
        self.max_retries = max_retries
        self.retries = 0
        self._seq = secrets.randbelow(0x10000) if first_seq is None else first_seq & 0xFFFF

    # -- one request, one reply --------------------------------------------------------------

    def request(
        self,
        opcode: Opcode,
        *,
        path: str,
        session: int = 0,
        offset: int = 0,
        data: bytes = b"",
        max_retries: int | None = None,
    ) -> FtpPayload:
        """Send one request until its reply arrives; FtpError after the last retry."""
        retries = self.max_retries if max_retries is None else max_retries
        seq = self._seq
        self._seq = (seq + 1) & 0xFFFF
        wire = FtpPayload(seq, session, opcode, len(data), 0, 0, offset, data).encode()
        system = self.link.target[0]
        mav = self.link.mav
        expected_seq = (seq + 1) & 0xFFFF
        replies: list[FtpPayload] = []

        def is_reply(msg: Message) -> bool:
            if (msg.target_system, msg.target_component) != (mav.srcSystem, mav.srcComponent):
                return False  # addressed to another ground station
            try:
                reply = FtpPayload.decode(msg.payload)
            except ValueError:
                return False
            if reply.seq_number != expected_seq or reply.req_opcode != opcode:
                return False  # a stale or duplicated reply to an earlier request
            replies.append(reply)
            return True

        start_s = time.monotonic()
        for attempt in range(retries + 1):
            if attempt:
                self.retries += 1
            mav.file_transfer_protocol_send(0, system, self.component, wire)
            self.link.poll(
                "FILE_TRANSFER_PROTOCOL",
                is_reply,
                timeout_s=self.reply_timeout_s,
                from_component=self.component,
            )
            if replies:
                return replies[0]
        raise FtpError(
            f"{operation_name(opcode)} {path} at offset {offset}: no reply from component"
            f" {self.component} of system {system} after {retries} retries"
            f" ({retries + 1} sends in {time.monotonic() - start_s:.1f} s)"
        )

    def _ack(
        self, opcode: Opcode, *, path: str, session: int = 0, offset: int = 0, data: bytes = b""
    ) -> FtpPayload:
        """A request whose reply must be an ACK; a NAK is an FtpError naming it."""
        reply = self.request(opcode, path=path, session=session, offset=offset, data=data)
        if reply.opcode != Opcode.ACK:
            code, why = nak_sentence(reply)
            offset = f" at offset {reply.offset}" if opcode == Opcode.WRITE_FILE else ""
            raise FtpError(f"{operation_name(opcode)} {path}{offset} was refused: {why}", code)
        return reply

    def _close_quietly(self, session: int, path: str) -> None:
        """Free a failed transfer's session on the server (best effort, errors ignored)."""
        with contextlib.suppress(FtpError):
            self.request(
                Opcode.TERMINATE_SESSION, path=path, session=session, max_retries=CLOSE_RETRIES
            )

    def _wait_text(self, since: int, match: Callable[[str], bool], timeout_s: float) -> str | None:
        """The first STATUSTEXT after index ``since`` that matches, waiting up to timeout_s."""
        deadline = time.monotonic() + timeout_s
        while True:
            for text in self.link.view.statustexts[since:]:
                if match(text):
                    return text
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self.link.receive(remaining)

    # -- operations --------------------------------------------------------------------------

    def upload(
        self, data: bytes, remote_path: str, *, progress: Progress | None = None
    ) -> UploadResult:
        """Write ``data`` to ``remote_path`` (created or truncated) and close it."""
        start_s = time.monotonic()
        retries_before = self.retries
        encoded = path_bytes(remote_path)
        session = self._ack(Opcode.CREATE_FILE, path=remote_path, data=encoded).session
        total = len(data)
        if progress is not None:
            progress(0, total)
        chunks = 0
        try:
            for offset in range(0, total, MAX_DATA_LEN):
                chunk = data[offset : offset + MAX_DATA_LEN]
                self._ack(
                    Opcode.WRITE_FILE, path=remote_path, session=session, offset=offset, data=chunk
                )
                chunks += 1
                if progress is not None:
                    progress(offset + len(chunk), total)
        except FtpError as exc:
            if exc.nak is not None:  # the server is there: do not leave its session open
                self._close_quietly(session, remote_path)
            raise
        texts_before = len(self.link.view.statustexts)
        reply = self.request(Opcode.TERMINATE_SESSION, path=remote_path, session=session)
        if reply.opcode != Opcode.ACK:
            code, why = nak_sentence(reply)
            if code == NakCode.FAIL:
                reason = self._wait_text(
                    texts_before, lambda t: t.startswith("gusts refused"), REFUSAL_WAIT_S
                )
                said = (
                    f"({reason})"
                    if reason is not None
                    else f"(NAK Fail; no reason arrived within {REFUSAL_WAIT_S:g} s)"
                )
                raise FtpError(
                    f"upload of {remote_path}: the simulator refused the file when its session"
                    f" closed {said}",
                    code,
                )
            raise FtpError(f"TerminateSession {remote_path} was refused: {why}", code)
        status = None
        if remote_path.lower().endswith(".json"):
            expected = applied_text(remote_path)
            status = self._wait_text(texts_before, lambda t: t.startswith(expected), APPLIED_WAIT_S)
        return UploadResult(
            remote_path=remote_path,
            size_b=total,
            chunks=chunks,
            retries=self.retries - retries_before,
            duration_s=time.monotonic() - start_s,
            status_text=status,
        )

    def list_directory(self, path: str) -> list[DirEntry]:
        """The entries of a remote folder, requested from offset 0 until the EOF NAK."""
        encoded = path_bytes(path)
        entries: list[DirEntry] = []
        offset = 0
        while True:
            reply = self.request(Opcode.LIST_DIRECTORY, path=path, offset=offset, data=encoded)
            if reply.opcode != Opcode.ACK:
                code, why = nak_sentence(reply)
                if code == NakCode.EOF:
                    return entries
                raise FtpError(f"ListDirectory {path} at entry {offset} was refused: {why}", code)
            found, count = parse_listing(reply.data)
            if count == 0:
                return entries  # an empty ACK would repeat forever: it is the end too
            entries += found
            offset += count

    def read_file(self, path: str, *, progress: Progress | None = None) -> bytes:
        """The content of a remote file: OpenFileRO -> ReadFile x N -> TerminateSession."""
        opened = self._ack(Opcode.OPEN_FILE_RO, path=path, data=path_bytes(path))
        if len(opened.data) < 4:
            raise FtpError(f"OpenFileRO {path}: the ACK did not carry the file size")
        (size_b,) = struct.unpack_from("<I", opened.data)
        session = opened.session
        content = bytearray()
        try:
            while len(content) < size_b:
                # ReadFile asks for ``size`` bytes and carries none; 239 zero data bytes put
                # the same 251 bytes on the wire, which the codec (size == len(data)) accepts.
                reply = self.request(
                    Opcode.READ_FILE,
                    path=path,
                    session=session,
                    offset=len(content),
                    data=bytes(MAX_DATA_LEN),
                )
                if reply.opcode != Opcode.ACK:
                    code, why = nak_sentence(reply)
                    if code == NakCode.EOF:
                        break
                    raise FtpError(
                        f"ReadFile {path} at offset {len(content)} was refused: {why}", code
                    )
                if not reply.data:
                    break
                content += reply.data
                if progress is not None:
                    progress(len(content), size_b)
        except FtpError as exc:
            if exc.nak is not None:
                self._close_quietly(session, path)
            raise
        self._ack(Opcode.TERMINATE_SESSION, path=path, session=session)
        if len(content) != size_b:
            raise FtpError(f"read of {path} got {len(content)} bytes of the {size_b} announced")
        return bytes(content)

    def remove_file(self, path: str) -> None:
        self._ack(Opcode.REMOVE_FILE, path=path, data=path_bytes(path))

    def reset_sessions(self) -> None:
        """Close every session on the server (a written file is handed over as on close)."""
        self._ack(Opcode.RESET_SESSIONS, path="(all sessions)")


# ---- one-call functions ----------------------------------------------------------------------


def upload(
    link: GcsLink, data: bytes, remote_path: str, *, progress: Progress | None = None
) -> UploadResult:
    """Upload ``data`` to ``remote_path`` on the simulator (see :meth:`FtpClient.upload`)."""
    return FtpClient(link).upload(data, remote_path, progress=progress)


def upload_gust_profile(
    link: GcsLink, local_path: str | os.PathLike[str], *, progress: Progress | None = None
) -> UploadResult:
    """Check a local gust profile, then upload it as ``/gust/<base name>`` and apply it.

    Nothing is sent for a file that cannot be read, is over the simulator's file limit or is
    not a valid profile: the FtpError names the problem (the parser's sentence, with the
    field's path).
    """
    path = Path(local_path)
    shown = os.fspath(local_path)
    remote_path = gust_remote_path(path.name)
    try:
        size_b = path.stat().st_size
        if path.is_dir():
            raise FtpError(f"gust profile {shown} is a folder, not a file; nothing was sent")
        if size_b > MAX_PROFILE_BYTES:
            raise FtpError(
                f"gust profile {shown} is {size_b} bytes, over the simulator's"
                f" {MAX_PROFILE_BYTES}-byte limit; nothing was sent"
            )
        data = path.read_bytes()
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise FtpError(
            f"gust profile {shown} cannot be read ({reason}); nothing was sent"
        ) from None
    if len(data) > MAX_PROFILE_BYTES:  # it grew between stat and read
        raise FtpError(f"gust profile {shown} grew over the limit; nothing was sent")
    try:
        parse_gust_profile_json(data, shown)
    except GustProfileError as exc:
        raise FtpError(f"{exc}; nothing was sent") from None
    return upload(link, data, remote_path, progress=progress)


def list_directory(link: GcsLink, path: str = GUST_FOLDER) -> list[DirEntry]:
    return FtpClient(link).list_directory(path)


def read_file(link: GcsLink, path: str, *, progress: Progress | None = None) -> bytes:
    return FtpClient(link).read_file(path, progress=progress)


def remove_file(link: GcsLink, path: str) -> None:
    FtpClient(link).remove_file(path)


def reset_sessions(link: GcsLink) -> None:
    FtpClient(link).reset_sessions()
